"""Look Around and Learn on one home, in one command: explore with the off-the-shelf detector, run the nightly
job, and compare the two detectors on frames of that home the robot did not train on.

    lookaround-selftrain-demo                          # test-B home 0, ~15 min on two cores
    lookaround-selftrain-demo --home 3 --steps 200 --out-dir out/selftrain-demo-3

1. **Frames with truth** of the home (``detector.dataset``: the simulator's ground truth along a planned
   trajectory, every ``--frame-stride``-th frame), split in two by image: ``gate/`` (what the nightly job's
   gate is scored on, as a robot's labelled set of its own home would be) and ``held-out/`` (reported here,
   never used for a decision);
2. **one exploration session** (``detector.explore``): the simulated robot in the home's domain-B appearance,
   the off-the-shelf weights in a ``lookaround-detect`` node, the daemon fusing its detections and queueing
   keyframes;
3. **the nightly job** (``lookaround-nightly run``) over that queue: reconcile, fine-tune, score both models
   on ``gate/``, deploy or keep;
4. **both detectors on ``held-out/``**: box and mask AP@50, the paired bootstrap of the difference, and
   ``before-after.png`` (truth | off-the-shelf | fine-tuned on the same images).

Everything goes under ``--out-dir``; a step whose output exists is not run again. The fine-tuned weights are
the candidate whatever the gate decided (the gate's decision and reason are printed beside the figures).
"""

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from lookaround_models.cli import dataclass_parser

ROOT = Path(__file__).resolve().parents[3]


@dataclass
class Args:
    """Arguments of the demo (every field is a ``--flag``)."""

    weights: str = str(ROOT / "models" / "detector" / "offtheshelf.pt")
    """The off-the-shelf detector (deployed before the night)."""
    split: str = "test"
    """Which split the home is from (train, val, test)."""
    home: int = 0
    """Index of the home in the split."""
    steps: int = 300
    """Exploration steps (paper: 300)."""
    frame_stride: int = 6
    """Every n-th frame of the truth trajectory is kept."""
    epochs: float = 4.0
    """Fine-tune epochs."""
    threads: int = 1
    """torch threads (the node, the fine-tune, the evaluation)."""
    out_dir: str = "out/selftrain-demo"


def split_by_image(root: Path, out: Path) -> tuple[Path, Path]:
    """``root``'s COCO dataset as two datasets of alternate images (images linked, not copied)."""
    coco = json.loads((root / "annotations.json").read_text())
    dirs = (out / "gate", out / "held-out")
    for k, d in enumerate(dirs):
        d.mkdir(parents=True, exist_ok=True)
        keep = {im["id"] for i, im in enumerate(coco["images"]) if i % 2 == k}
        doc = {
            **coco,
            "images": [im for im in coco["images"] if im["id"] in keep],
            "annotations": [a for a in coco["annotations"] if a["image_id"] in keep],
        }
        (d / "annotations.json").write_text(json.dumps(doc))
        if not (d / "images").exists():
            (d / "images").symlink_to((root / "images").resolve())
    return dirs


def demo(args: Args) -> dict:
    import torch

    from lookaround_models import nightly
    from lookaround_models.detector import dataset, explore
    from lookaround_models.detector.data import DetectionDataset, load_coco
    from lookaround_models.detector.evaluate import coco_metrics, paired_bootstrap, picture, predict
    from lookaround_models.detector.model import load_weights
    from lookaround_models.gym_env import find_binary

    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)
    seed = dataset.SPLIT_BASE[args.split] + args.home
    print(f"selftrain-demo: home {seed} ({args.split} split, domain B) in {out}", flush=True)

    truth = dataset.build(
        dataset.Args(
            split=args.split, domain="B", homes=1, first_home=args.home,
            frame_stride=args.frame_stride, jobs=1, out_dir=str(out / "truth"),
        )
    )  # fmt: skip
    gate_set, held_out = split_by_image(truth, out)

    sessions = out / "explore" / "sessions.json"
    if not sessions.exists():
        explore.explore(
            explore.Args(
                weights=args.weights, split=args.split, domain="B", homes=1, first_home=args.home,
                steps=args.steps, node_threads=args.threads, out_dir=str(out / "explore"),
            )
        )  # fmt: skip

    detector_dir, state = out / "detector", out / "nightly"
    if nightly.deployed(detector_dir) is None:
        nightly.swap(
            detector_dir,
            nightly.install_version(detector_dir, "offtheshelf", Path(args.weights), {"run": None}),
        )
    runs = sorted((state / "runs").glob("*.json")) if (state / "runs").is_dir() else []
    if runs:
        record = json.loads(runs[-1].read_text())
    else:
        record = nightly.run(
            nightly.Args(
                detector_dir=str(detector_dir), state_dir=str(state),
                queue_dir=str(out / "explore" / "queue"), val=str(gate_set),
                lookaround_bin=str(find_binary()), reload_command="",
                epochs=args.epochs, threads=args.threads, min_objects=5,
            )
        )  # fmt: skip
    if record["decision"] == "deployed":
        candidate = nightly.deployed(detector_dir) / nightly.WEIGHTS_NAME
    else:
        candidate = state / "work" / record["run"] / "finetune" / "finetuned.pt"
    if not candidate.exists():
        raise SystemExit(f"selftrain-demo: no candidate: {record['decision']}: {record['detail']}")

    coco = load_coco(held_out)
    ids = [im["id"] for im in coco["images"]]
    results, figures = {}, {}
    for name, path in (("off-the-shelf", Path(args.weights)), ("fine-tuned", candidate)):
        model, _, _ = load_weights(path)
        results[name], _ = predict(model, DetectionDataset(held_out, ids))
        m = coco_metrics(coco, results[name], ids)
        figures[name] = {"box_ap50": m["box"]["ap50"], "mask_ap50": m["mask"]["ap50"]}
    boot = paired_bootstrap(coco, results["off-the-shelf"], results["fine-tuned"], ids, 300, seed=0)
    picture(held_out, results, ids, out / "before-after.png", n=3)
    summary = {
        "home": seed,
        "held_out_images": len(ids),
        "labels": record.get("labels", {}).get("objects"),
        "night": {"decision": record["decision"], "detail": record["detail"], "wall_s": record["wall_s"]},
        **figures,
        "bootstrap": boot,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"\nhome {seed}, {len(ids)} held-out frames (truth from the simulator):")
    print("                 box AP@50  mask AP@50")
    for name, f in figures.items():
        print(f"  {name:14s} {100 * f['box_ap50']:8.1f}  {100 * f['mask_ap50']:9.1f}")
    print(
        f"  difference {100 * boot['difference']:+.1f} box AP@50 "
        f"(bootstrap 5th-95th percentile {100 * boot['p05']:+.1f} .. {100 * boot['p95']:+.1f})"
    )
    print(f"  the night: {record['decision']}: {record['detail']} ({record['wall_s']:.0f} s)")
    print(f"  picture: {out / 'before-after.png'}", flush=True)
    return summary


def main(argv: list[str] | None = None) -> None:
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    if not Path(args.weights).is_file():
        sys.exit(f"--weights {args.weights}: no such file")
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    demo(args)


if __name__ == "__main__":
    main()
