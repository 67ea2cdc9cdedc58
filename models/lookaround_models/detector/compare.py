"""The perception methods side by side on one set of exploration sessions: does the map make better labels?

    python -m lookaround_models.detector.compare --sessions out/explore/train-B-frontier \\
        --gt out/det-data/train-B --seeds 0,1,2 --out-dir out/compare/frontier

From the sessions ``detector.explore`` recorded (the learned detector in the loop, domain-B training homes):
``lookaround reconcile`` labels their keyframes once; then, per seed, the off-the-shelf detector is fine-tuned
by each method (``lookaround-finetune``: ``ours`` = Disagreement Reconciliation, ``seal``, ``self-training``;
and ``ground-truth``, the upper bound: the simulator's labels of frames from the same homes, trained like
``seal``) and every result, with the off-the-shelf weights, is evaluated on ``--val`` and ``--test``.

Every stage is cached in ``--out-dir`` (a fine-tune with its ``finetuned.pt`` is not run again; one cut short
resumes), so the comparison completes over several runs. Selection: nothing is chosen on ``--test``; the
epochs, alpha and thresholds are ``lookaround-finetune``'s defaults or the flags given here, and ``--val`` is
reported beside it so that choices can be made there. Writes ``results.json`` and ``results.md`` (mean ±
standard deviation over seeds, and each method's paired difference to the off-the-shelf detector).
"""

import json
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lookaround_models.cli import dataclass_parser
from lookaround_models.gym_env import find_binary

METHODS = ("ours", "seal", "self-training", "ground-truth")


@dataclass
class Args:
    """Arguments of one comparison (every field is a ``--flag``)."""

    sessions: str = "out/explore/train-B-frontier"
    """A detector.explore output directory (its queue/ is reconciled)."""
    gt: str = "out/det-data/train-B"
    """Ground-truth dataset of the same homes for the upper bound ('' = no ground-truth row)."""
    weights: str = "models/detector/offtheshelf.pt"
    """The off-the-shelf detector every fine-tune starts from."""
    val: str = "out/det-data/val-B"
    """Validation set (choices are made here)."""
    test: str = "out/det-data/test-B"
    """Test set (reported, never chosen on)."""
    methods: str = ",".join(METHODS)
    """Comma-separated methods."""
    seeds: str = "0,1,2"
    """Comma-separated fine-tune seeds."""
    epochs: float = 4.0
    batch_size: int = 16
    threads: int = 1
    out_dir: str = "out/compare/frontier"


def _run(cmd: list[str], log: Path) -> None:
    with open(log, "a") as f:
        done = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:4])} ... failed (exit {done.returncode}); see {log}")


def reconcile(args: Args, out: Path) -> Path:
    labels = out / "reconciled"
    if (labels / "annotations.json").exists():
        return labels
    queue = Path(args.sessions) / "queue"
    _run(
        [str(find_binary()), "reconcile", "--queue", str(queue), "--out", str(labels)],
        out / "reconcile.log",
    )
    return labels


def finetune(args: Args, method: str, seed: int, labels: Path, out: Path) -> Path:
    run = out / f"{method}-s{seed}"
    weights = run / "finetuned.pt"
    if weights.exists():
        return weights
    run.mkdir(parents=True, exist_ok=True)
    ft_method, ft_labels = ("seal", Path(args.gt)) if method == "ground-truth" else (method, labels)
    cmd = [
        sys.executable, "-m", "lookaround_models.detector.finetune", "--weights", args.weights,
        "--labels", str(ft_labels), "--out-dir", str(run), "--method", ft_method, "--seed", str(seed),
        "--epochs", str(args.epochs), "--batch-size", str(args.batch_size), "--threads", str(args.threads),
    ]  # fmt: skip
    t0 = time.monotonic()
    _run(cmd, run / "finetune.log")
    (run / "wall_s").write_text(f"{time.monotonic() - t0:.0f}\n")
    return weights


def evaluate(weights: Path, datasets: dict[str, str], cache: Path) -> dict:
    if cache.exists():
        return json.loads(cache.read_text())
    import torch

    from lookaround_models.detector.evaluate import evaluate_dataset
    from lookaround_models.detector.model import load_weights

    torch.set_num_threads(1)
    model, _, _ = load_weights(weights)
    result = {}
    for name, root in datasets.items():
        m, _, _ = evaluate_dataset(model, Path(root))
        result[name] = {"box_ap50": m["box"]["ap50"], "mask_ap50": m["mask"]["ap50"], "images": m["images"]}
    cache.write_text(json.dumps(result))
    return result


def markdown(results: dict, args: Args, wall_s: float) -> str:
    base = results["off-the-shelf"]
    flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in asdict(args).items())
    lines = [
        "# Perception methods on one set of exploration sessions",
        "",
        f"`python -m lookaround_models.detector.compare {flags}` ({wall_s / 60:.0f} min of this run).",
        "Box / mask AP@50 in %, mean ± standard deviation over fine-tune seeds; Δ = the paired difference",
        "to the off-the-shelf detector.",
        "",
        "| method | seeds | val box AP50 | test box AP50 | Δ test box | test mask AP50 | Δ test mask |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| off-the-shelf | - | {100 * base['val']['box_ap50']:.2f} | {100 * base['test']['box_ap50']:.2f} "
        f"| - | {100 * base['test']['mask_ap50']:.2f} | - |",
    ]
    for method, runs in results.items():
        if method == "off-the-shelf" or not runs:
            continue

        def stat(split: str, key: str, delta: bool = False, runs=runs) -> str:
            v = np.array([100 * r[split][key] for r in runs.values()])
            if delta:
                v = v - 100 * base[split][key]
            sign = "+" if delta and v.mean() >= 0 else ""
            return f"{sign}{v.mean():.2f} ± {v.std():.2f}"

        cells = [stat("val", "box_ap50"), stat("test", "box_ap50"), stat("test", "box_ap50", True)]
        cells += [stat("test", "mask_ap50"), stat("test", "mask_ap50", True)]
        lines.append(f"| {method} | {len(runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def compare(args: Args) -> Path:
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    datasets = {"val": args.val, "test": args.test}
    results: dict = {"off-the-shelf": evaluate(Path(args.weights), datasets, out / "off-the-shelf.eval.json")}
    methods = [m for m in args.methods.split(",") if m]
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise SystemExit(f"--methods {sorted(unknown)}: expected some of {', '.join(METHODS)}")
    labels = reconcile(args, out) if set(methods) - {"ground-truth"} else None
    methods = [m for m in methods if m != "ground-truth" or args.gt]
    results.update({m: {} for m in methods})
    # Seed after seed, every method within a seed: a comparison cut short still compares the methods.
    for seed in [int(s) for s in args.seeds.split(",")]:
        for method in methods:
            weights = finetune(args, method, seed, labels, out)
            results[method][seed] = evaluate(weights, datasets, out / f"{method}-s{seed}" / "eval.json")
            print(f"compare: {method} seed {seed}: {results[method][seed]}", flush=True)
            doc = {"args": asdict(args), "results": results}
            (out / "results.json").write_text(json.dumps(doc, indent=1))
            (out / "results.md").write_text(markdown(results, args, time.monotonic() - t0))
    print((out / "results.md").read_text())
    return out


def main(argv: list[str] | None = None) -> None:
    compare(Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv))))


if __name__ == "__main__":
    main()
