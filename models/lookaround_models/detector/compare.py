"""The perception methods side by side on sessions already recorded: one policy's row of Table 1, by hand.

    python -m lookaround_models.detector.compare --sessions out/explore/train-B-frontier --seeds 0,1,2 \\
        --val out/det-data/val-B --test out/det-data/test-B --out-dir out/compare/frontier

From the sessions ``detector.explore`` recorded (the learned detector in the loop, domain-B training homes),
with ``lookaround-table1``'s stages and cache (``lookaround_models.table1``): ``label`` reconciles the queue
once and takes the simulator's truth of the same keyframes as the ground-truth labels; then, per seed, the
off-the-shelf detector is fine-tuned by each method (``ours`` = Disagreement Reconciliation, ``seal``,
``self-training``, ``ground-truth``, and the loss-ablation variants ``ours-no-im``, ``ours-a0``,
``ours-a0.1``, ``ours-a1``) and every result, with the off-the-shelf weights, is evaluated on ``--val``
and ``--test``.

Every stage is cached in ``--out-dir``/cache by the hash of its inputs, so the comparison completes over
several runs. Selection: nothing is chosen on ``--test``; the epochs, alpha and thresholds are
``lookaround-finetune``'s defaults or ``--finetune-flags``, and ``--val`` is reported beside it so that
choices can be made there. Writes ``results.json`` and ``results.md`` (mean ± sample standard deviation
over seeds, and each method's paired difference to the off-the-shelf detector).
"""

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.stages import (
    Runner,
    Task,
    digest,
    finetune_params,
    mean_sd,
    paired,
    same_runs,
    variant,
)


@dataclass
class Args:
    """Arguments of one comparison (every field is a ``--flag``)."""

    sessions: str = "out/explore/train-B-frontier"
    """A detector.explore output directory (its queue/ is reconciled, its truth/ is the ground truth)."""
    weights: str = "models/detector/offtheshelf.pt"
    """The off-the-shelf detector every fine-tune starts from."""
    val: str = "out/det-data/val-B"
    """Validation set (choices are made here)."""
    test: str = "out/det-data/test-B"
    """Test set (reported, never chosen on)."""
    methods: str = "self-training,seal,ours,ground-truth"
    """Comma-separated methods (also: ours-no-im, ours-a0, ours-a0.1, ours-a1), each optionally a variant
    METHOD:FIELD=VALUE... of lookaround-finetune fields over --finetune-flags (e.g.
    ours:min_support=0.1:class_from=detections): a method with and without a rule in one comparison."""
    seeds: str = "0,1,2"
    """Comma-separated fine-tune seeds."""
    frames: int = 100_000
    """Keyframes kept, spread evenly over the sessions (default: all)."""
    epochs: float = 4.0
    batch_size: int = 16
    finetune_flags: str = "{}"
    """More lookaround-finetune fields as JSON, e.g. '{"triplet_weight": 0.1}' (a cell's key holds
    the run's differences from stages.FINETUNE_REFERENCE among the fields its method reads)."""
    jobs: int = 1
    """Fine-tunes at once (one core each)."""
    out_dir: str = "out/compare/frontier"


def markdown(results: dict, args: Args, wall_s: float) -> str:
    base = results["off-the-shelf"]
    flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in asdict(args).items())
    lines = [
        "# Perception methods on one set of exploration sessions",
        "",
        f"`python -m lookaround_models.detector.compare {flags}` ({wall_s / 60:.0f} min of this run).",
        "Box / mask AP@50 in %, mean ± sample standard deviation over fine-tune seeds; Δ = the paired",
        "difference to the off-the-shelf detector (mean over seeds, 95 % t-interval).",
        "",
        "| method | seeds | val box AP50 | test box AP50 | Δ test box | test mask AP50 | Δ test mask |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| off-the-shelf | - | {100 * base['val']['box_ap50']:.2f} | {100 * base['test']['box_ap50']:.2f} "
        f"| - | {100 * base['test']['mask_ap50']:.2f} | - |",
    ]
    for method, runs in results["methods"].items():
        if not runs:
            continue

        def v(split: str, key: str, runs=runs) -> dict:
            return {seed: 100 * r[split][key] for seed, r in runs.items()}

        def off(split: str, key: str, runs=runs) -> dict:
            return {seed: 100 * base[split][key] for seed in runs}

        cells = [mean_sd(v("val", "box_ap50")), mean_sd(v("test", "box_ap50"))]
        cells += [paired(v("test", "box_ap50"), off("test", "box_ap50")), mean_sd(v("test", "mask_ap50"))]
        cells += [paired(v("test", "mask_ap50"), off("test", "mask_ap50"))]
        lines.append(f"| {method} | {len(runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def compare(args: Args) -> Path:
    methods = [m for m in args.methods.split(",") if m]
    variants = {m: variant(m) for m in methods}  # a bad method is named before anything runs
    sessions = Path(args.sessions)
    if not (sessions / "sessions.json").is_file():
        raise SystemExit(f"--sessions {sessions}: no sessions.json (a detector.explore output directory)")
    weights = Path(args.weights).resolve()
    flags = json.loads(args.finetune_flags)
    out = Path(args.out_dir).resolve()
    root = str(out)
    t0 = time.monotonic()
    datasets = {"val": str(Path(args.val).resolve()), "test": str(Path(args.test).resolve())}
    evaluate = {"datasets": {k: digest(Path(v) / "annotations.json") for k, v in datasets.items()},
                "_datasets": datasets}  # fmt: skip
    wdigest = digest(weights)
    collect = {"sessions": digest(sessions / "sessions.json")}
    label = Task("label", {"collect": collect, "frames": args.frames, "_collect_dir": str(sessions)}, root)
    off = Task("evaluate", {**evaluate, "weights": wdigest, "_weights": str(weights)}, root)
    runner = Runner(args.jobs, "", "compare")
    try:
        runner.map([label, off], "label and the off-the-shelf detector")
        if label.result() is None or off.result() is None:
            raise SystemExit(f"compare: {'; '.join(runner.errors)}")
        cells = {}
        for seed in [int(s) for s in args.seeds.split(",")]:
            for method in methods:
                base, vflags = variants[method]
                ft = finetune_params(
                    label, base, seed, args.epochs, args.batch_size, (weights, wdigest), {**flags, **vflags}
                )
                cells[method, seed] = Task(
                    "cell", {"finetune": ft, "evaluate": evaluate, "_root": root}, root
                )
            same_runs(methods, [cells[m, seed].params["finetune"] for m in methods])
        runner.map(list(cells.values()), "fine-tune and evaluate")
    finally:
        runner.close()
    results: dict = {
        "off-the-shelf": off.result(),
        "labels": label.result(),
        "methods": {m: {} for m in methods},
    }
    for (method, seed), t in cells.items():
        if (r := t.result()) is not None:
            results["methods"][method][seed] = r
    doc = {"args": asdict(args), "results": results, "errors": runner.errors}
    (out / "results.json").write_text(json.dumps(doc, indent=1))
    text = markdown(results, args, time.monotonic() - t0)
    if runner.errors:
        text += f"\n**{len(runner.errors)} stage(s) failed** (run again to retry them):\n\n"
        text += "".join(f"- {e}\n" for e in runner.errors)
    (out / "results.md").write_text(text)
    print((out / "results.md").read_text())
    return out


def main(argv: list[str] | None = None) -> None:
    compare(Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv))))


if __name__ == "__main__":
    main()
