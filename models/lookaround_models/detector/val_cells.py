"""Fine-tune variants of the Table-1 grid's label stages, evaluated on val-B: where a choice is made.

    python -m lookaround_models.detector.val_cells --seeds 0,1 \\
        --variants self-training,seal,ours,seal:min_support=0.1:class_from=detections,ours:min_support=0.1

``lookaround-table1`` evaluates its cells on the test homes only, where nothing may be chosen. This runs the
same cells (the label stages of the main table's policies in ``--out-dir``/cache, each fine-tuned with the
cell's settings and the label's seed) with an evaluation on the validation homes instead, in the same cache:
a fine-tune the grid already ran is found there, and one run here is found by the grid when its flags become
the default. It may run beside the grid: a stage both need is run by one and waited for by the other.
A variant is a method, then ``:field=value`` for ``lookaround-finetune`` fields. Prints each
variant's mean and its paired difference (by label stage, 95 % t-interval) to the first variant.
"""

import json
import statistics
from dataclasses import dataclass
from pathlib import Path

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.stages import (
    Runner,
    Task,
    digest,
    finetune_params,
    paired,
    same_runs,
    variant,
)
from lookaround_models.table1 import MODELS_DIR, SCALES


@dataclass
class Args:
    """Arguments of one run (every field is a ``--flag``)."""

    out_dir: str = "out/table1"
    """The grid's directory (its cache/ holds the label stages and gets the cells)."""
    scale: str = "small"
    """The grid's scale (its epochs and batch size are the cells')."""
    seeds: str = "0,1"
    """The grid seeds whose label stages are fine-tuned."""
    variants: str = "self-training,seal,ours"
    """Comma-separated variants, the first the reference: METHOD[:FIELD=VALUE...]."""
    weights: str = "models/detector/offtheshelf.pt"
    """The off-the-shelf detector the grid's cells start from."""
    val_homes: int = 20
    """The validation set: this many val homes, every 6th frame of 300 steps. 20 homes (1,000 frames; 50
    toilet and 60 dining-table annotations) since 2026-12-22: the 6 of perception.md's earlier val-B hold 4
    and 15, and mAP weighs each class alike, so a class's handful of instances swung a choice."""
    port: int = 8650
    """UDP port of the validation set's recording (loopback)."""


def main(argv: list[str] | None = None) -> None:
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    if args.scale not in SCALES:
        raise SystemExit(f"--scale {args.scale!r}: expected one of {', '.join(SCALES)}")
    s = SCALES[args.scale]
    names = args.variants.split(",")
    parsed = [variant(v) for v in names]  # a bad variant is named before the validation set is built
    root = str(Path(args.out_dir).resolve())
    weights = Path(args.weights).resolve()
    if not weights.is_file():
        raise SystemExit(f"--weights {args.weights}: no such file")
    wdigest = digest(weights)
    runner = Runner(1, "", "val-cells")
    val = Task(
        "dataset",
        {"split": "val", "homes": args.val_homes, "stride": 6, "steps": 300,
         "appearance": digest(MODELS_DIR / "detector_b.toml"), "_port": args.port},
        root,
    )  # fmt: skip
    if "_error" in runner.map([val], "val-B")[0]:
        raise SystemExit(f"val-cells: the validation set failed: {runner.errors}")
    vroot = val.result()["root"]
    evaluate = {"datasets": {"val": digest(Path(vroot) / "annotations.json")}, "_datasets": {"val": vroot}}
    seeds = {int(x) for x in args.seeds.split(",")}
    labels = []
    for d in sorted((Path(root) / "cache" / "label").glob("*/result.json")):
        t = Task("label", json.loads((d.parent / "params.json").read_text()), root)
        collect_params = Path(t.params.get("_collect_dir", "")) / "params.json"
        if t.key != d.parent.name or not collect_params.exists():  # not a grid's label stage
            continue
        c = json.loads(collect_params.read_text())
        seed = c["first_home"] // s.homes
        ours = (c["homes"], c["steps"], t.params["frames"], c["weights_digest"]) == (
            s.homes,
            s.steps,
            s.frames,
            wdigest,
        )
        if ours and c["policy"] in s.policies and seed in seeds:  # this scale's main table, this detector
            labels.append((t, seed))
    if not labels:
        raise SystemExit(f"val-cells: no label stage of seeds {sorted(seeds)} in {root}/cache/label")
    tasks = []
    for t, seed in labels:
        finetunes = [
            finetune_params(
                t, method, seed, s.epochs, s.batch_size, (weights, wdigest), {**s.finetune_flags, **flags}
            )
            for method, flags in parsed
        ]
        same_runs(names, finetunes)
        tasks += [
            Task("cell", {"finetune": ft, "evaluate": evaluate, "_root": root}, root) for ft in finetunes
        ]
    results = runner.map(tasks, f"{len(labels)} label stages x {len(names)} variants on val-B")
    runner.close()
    box: dict[str, dict[int, float]] = {v: {} for v in names}
    for i, r in enumerate(results):
        if "val" in r:  # a failed cell is left out of its variant's pairs (runner.errors says why)
            box[names[i % len(names)]][i // len(names)] = 100 * r["val"]["box_ap50"]
    print(
        f"\n{len(labels)} label stages (seeds {args.seeds}); val-B ({args.val_homes} homes) box AP@50; "
        f"paired against {names[0]}:\n"
    )
    print("| variant | cells | mean | against the first, 95 % t-interval |\n|---|---:|---:|---:|")
    for v in names:
        diff = "—" if v == names[0] else paired(box[v], box[names[0]])
        mean = f"{statistics.fmean(box[v].values()):.2f}" if box[v] else "—"
        print(f"| {v} | {len(box[v])} | {mean} | {diff} |")


if __name__ == "__main__":
    main()
