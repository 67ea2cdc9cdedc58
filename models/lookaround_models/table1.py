"""Table 1 of the paper in one command: every exploration policy x every perception method, with seeds.

    lookaround-table1 --scale small                  # this two-core machine (about two hours)
    lookaround-table1 --scale full --jobs 16         # a bigger machine
    lookaround-table1 --scale full --ray-address auto  # a Ray cluster (`ray start --head` on it first)
    lookaround-table1 --scale ci                     # a handful of frames: the table's shape in a minute

The protocol, the same for every cell (`../shared/paper`, Sec. 4 and Table 1):

1. **Collect**: per policy and seed, ``detector.explore`` runs the robot in domain-B *training* homes with the
   learned off-the-shelf detector in the loop (``lookaround-detect`` -> ``lookaround run --policy ...`` ->
   ``lookaround sim --walk goals``): the daemon's frame queue holds the keyframes by the end. Seed ``r``
   explores homes ``r*H .. r*H+H-1`` (the same homes for every policy: the policies are compared paired).
2. **Label**: ``lookaround reconcile`` labels that queue from its map; the same ``frames`` keyframes (spread
   evenly over the session, the same number for every policy, as the paper) are kept for every method; the
   simulator's truth of the same keyframes is the ground-truth labels.
3. **Fine-tune**: per method, ``lookaround-finetune`` from the off-the-shelf weights, fine-tune seed ``r``:
   ``self-training`` (its own detections >= 0.5), ``seal`` (SEAL perception: the map's hard class and mask),
   ``ours`` (Disagreement Reconciliation: + L_im + alpha L_distil), ``ground-truth`` (the simulator's labels,
   SEAL's losses: the upper bound). Hyper-parameters are ``lookaround-finetune``'s defaults (chosen on
   val-B, `models/eval/perception.md`); nothing here is chosen on the test homes.
4. **Evaluate**: box and mask AP@50 (faster-coco-eval) on the domain-B *test* homes (``detector.dataset``),
   once per cell, and the off-the-shelf detector once.

Every stage is cached under ``--out-dir``/cache/<stage>/<key>, the key a hash of everything that determines
its output (its parameters, the content of the files it reads, the keys of the stages it reads from); a stage
is done when its ``result.json`` exists, and one cut short resumes (exploration per home, fine-tunes from
their checkpoints). So a grid completes over several runs, and a changed input reruns only what depends on it.
The stages of one phase are independent: they run on a local process pool (``--jobs``) or, given
``--ray-address``, as Ray tasks (``local`` starts a one-machine Ray instance; on a cluster, ``--out-dir`` and
the checkout must be on a filesystem every node shares: the stages read each other's files).

Writes ``table1.md`` (the table beside the paper's, mean ± standard deviation over seeds, the paired
differences of Look Around + Disagreement Reconciliation to every other cell with a 95 % t-interval over the
seeds, the ablations), ``table1.png`` (mAP per policy x method with error bars) and ``results.json``.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.stages import (
    LOSS_VARIANTS,
    METHODS,
    Runner,
    Task,
    digest,
    finetune_params,
    label_quality,
    mean_sd,
    paired,
)

MODELS_DIR = Path(__file__).resolve().parents[1]

#: Table 1's rows: name -> (the paper's row name, the daemon's --policy, its ONNX model or None).
POLICIES = {
    "random": ("Random", "random", None),
    "frontier": ("Frontier Exploration", "frontier", None),
    "coverage": ("NeuralSLAM (coverage)", "onnx", "coverage.onnx"),
    "curiosity": ("SemCur", "onnx", "curiosity.onnx"),
    "seal": ("SEAL", "onnx", "seal.onnx"),
    "informative": ("Inform", "onnx", "informative.onnx"),
    "lookaround-entropy": ("Look Around (entropy)", "onnx", "lookaround-entropy.onnx"),
    "lookaround-cosine": ("Look Around (cosine)", "onnx", "lookaround-cosine.onnx"),
    "lookaround-euclidean": ("Look Around (euclidean)", "onnx", "lookaround-euclidean.onnx"),
    "lookaround-count": ("Look Around (count)", "onnx", "lookaround-count.onnx"),
}
MAIN_POLICIES = ("random", "frontier", "coverage", "curiosity", "seal", "informative", "lookaround-entropy")
SCORE_POLICIES = ("lookaround-entropy", "lookaround-cosine", "lookaround-euclidean", "lookaround-count")
METHOD_NAMES = {
    "self-training": "Self-training",
    "seal": "SEAL perc.",
    "ours": "Disag. reconc.",
    "ground-truth": "GT",
}
#: The paper's Table 1 (mAP@50 on its test set; off-the-shelf 40.33), by our policy names.
PAPER_TABLE1 = {
    "random": (39.67, 41.19, 41.88, 47.20),
    "frontier": (40.18, 41.98, 43.09, 45.06),
    "coverage": (39.98, 39.56, 40.32, 44.86),
    "curiosity": (40.23, 41.06, 41.37, 44.67),
    "seal": (39.33, 43.01, 42.38, 44.57),
    "informative": (40.25, 44.15, 43.70, 45.49),
    "lookaround-entropy": (38.66, 45.90, 46.60, 48.01),
}
PAPER_OFF_THE_SHELF = 40.33
PAPER_SCORES = {
    "lookaround-entropy": 46.60,
    "lookaround-cosine": 45.65,
    "lookaround-euclidean": 42.44,
    "lookaround-count": 40.58,
}
#: Table 2, the Look Around row: without L_im 44.19; alpha 0 / 0.1 / 0.7 / 1: 41.09 / 44.55 / 46.60 / 41.45.
PAPER_LOSSES = {"ours-no-im": 44.19, "ours-a0": 41.09, "ours-a0.1": 44.55, "ours": 46.60, "ours-a1": 41.45}


@dataclass(frozen=True)
class Scale:
    """How big a grid is: everything that sets its cost."""

    homes: int
    """Training homes explored per collection."""
    steps: int
    """Simulator steps per home (the paper: 300)."""
    frames: int
    """Keyframes per collection every method trains on (fewer if a policy collects fewer: reported)."""
    policies: tuple[str, ...] = MAIN_POLICIES
    seeds: int = 3
    epochs: float = 4.0
    batch_size: int = 16
    test_homes: int = 10
    test_stride: int = 6
    val_homes: int = 0
    """0 = no validation column (choices are not made here; it is for the record)."""
    test_steps: int = 300
    """Simulator steps per test home."""
    score_ablation: bool = True
    """The other three Look Around scores, with Disagreement Reconciliation."""
    loss_policies: tuple[str, ...] = ()
    """Policies whose frames also get the loss ablation (Table 2)."""
    rate_hz: float = 2.0
    """Simulator steps per second while collecting (the node keeps up with ~2-4 Hz per core)."""
    finetune_flags: dict = field(default_factory=dict)


SCALES = {
    # A handful of frames: the table's shape, every stage run once (the CI tier).
    "ci": Scale(
        homes=1,
        steps=10,
        frames=3,
        policies=("random", "lookaround-entropy"),
        seeds=1,
        epochs=1.0,
        batch_size=3,
        test_homes=1,
        test_stride=5,
        test_steps=20,
        score_ablation=False,
        loss_policies=("lookaround-entropy",),
        rate_hz=4.0,
    ),
    # This two-core machine: 7 policies x 4 methods x 3 seeds = 84 cells (fine-tunes of 64 frames, ~2 min of a
    # core each) and 21 collections (~2 min each) in about two hours; then the score ablation's 9 more of each
    # (~25 min). The loss ablation is the full scale's (perception.md has it at 704 frames on frontier's).
    "small": Scale(homes=1, steps=200, frames=64),
    # Several homes per collection, so that a fine-tune sees more than one home's handful of objects (at
    # `small` the ground-truth column does not beat the off-the-shelf detector): ~5 hours on this machine,
    # resumable over sessions (84 cells of ~5 min of a core, 21 collections of ~6 min).
    "medium": Scale(homes=3, steps=200, frames=200, loss_policies=("lookaround-entropy",)),
    # The paper's protocol on a bigger machine: 5 homes x 300 steps per collection (frontier: ~700 keyframes),
    # 600 kept; the paper kept 7,500 frames per policy. val: 20 homes, as detector.val_cells (perception.md).
    "full": Scale(homes=5, steps=300, frames=600, val_homes=20, loss_policies=MAIN_POLICIES),
}


@dataclass
class Args:
    """Arguments of one Table-1 run (every field is a ``--flag``)."""

    scale: str = "small"
    """ci, small, medium or full (see SCALES in this module: homes, steps, frames, epochs per cell)."""
    weights: str = "models/detector/offtheshelf.pt"
    """The off-the-shelf detector: in the loop while collecting, and where every fine-tune starts."""
    out_dir: str = "out/table1"
    """Cache and results (a run started again with the same directory resumes)."""
    jobs: int = 2
    """Stages at once on the local process pool (each takes one core)."""
    ray_address: str = ""
    """Run the stages as Ray tasks on this cluster ('auto', 'ray://host:10001', or 'local' for a one-machine
    instance started here); '' = the local process pool."""
    port_base: int = 7700
    """First UDP port of the collections' private loopback groups (collection i uses port_base + i)."""
    only: str = ""
    """Only these phases, comma-separated (datasets, collect, label, finetune), and OUT_DIR's report; or
    'report': run nothing, write the report of what the cache holds to --report too (it counts the cells
    done). '' = every phase, then the report."""
    report: str = "models/eval/table1.md"
    """Where the Markdown goes ('' = only OUT_DIR/table1.md); the figure goes beside it as .png."""
    policies_dir: str = "models/policies/learned-b"
    """The learned policies, one ``<policy>.onnx`` each: by default those trained on the synthetic
    detector calibrated to the learned one in domain B (models/README.md); ``models/policies`` holds the
    ones trained on the default synthetic detector."""


# ---------------------------------------------------------------------------------------------------------
# The grid


def grid(args: Args) -> dict:
    """Runs (or finds cached) every stage of the grid; returns the results by cell."""
    if args.scale not in SCALES:
        raise SystemExit(f"--scale {args.scale!r}: expected one of {', '.join(SCALES)}")
    s = SCALES[args.scale]
    weights = Path(args.weights).resolve()
    if not weights.is_file():
        raise SystemExit(f"--weights {args.weights}: no such file")
    root = str(Path(args.out_dir).resolve())
    phases = (
        set(args.only.split(",")) - {"", "report"}
        if args.only
        else {"datasets", "collect", "label", "finetune"}
    )
    if unknown := phases - {"datasets", "collect", "label", "finetune"}:
        raise SystemExit(f"--only {sorted(unknown)}: expected datasets, collect, label, finetune or report")
    score_only = [p for p in SCORE_POLICIES if s.score_ablation and p not in s.policies]
    policies = list(s.policies) + score_only
    policy_dir = Path(args.policies_dir).resolve()
    if missing := [
        POLICIES[p][2] for p in policies if POLICIES[p][2] and not (policy_dir / POLICIES[p][2]).exists()
    ]:
        raise SystemExit(f"--policies-dir {args.policies_dir}: no {', '.join(missing)}")
    model_digest = {p: digest(policy_dir / POLICIES[p][2]) if POLICIES[p][2] else "" for p in policies}
    wdigest = digest(weights)
    # The binary is not in the keys (every rebuild would void the cache): a changed daemon, simulator or
    # reconcile wants a new --out-dir. The appearance domain's config is.
    appearance = digest(MODELS_DIR / "detector_b.toml")
    runner = Runner(args.jobs, args.ray_address, "table1")
    results: dict = {"scale": asdict(s), "cells": {}, "collections": {}, "stages_run": 0, "stages_cached": 0}
    results["errors"] = runner.errors
    results["cells_planned"] = s.seeds * (
        len(s.policies) * len(METHODS) + len(score_only) + len(s.loss_policies) * len(LOSS_VARIANTS)
    )
    try:
        # Datasets: the test homes (and the validation homes, at a scale that has them).
        splits = {"test": s.test_homes} | ({"val": s.val_homes} if s.val_homes else {})
        ds_tasks = [
            Task(
                "dataset",
                {
                    "split": sp,
                    "homes": n,
                    "stride": s.test_stride,
                    "steps": s.test_steps,
                    "appearance": appearance,
                    "_port": args.port_base + 900 + i,
                },
                root,
            )
            for i, (sp, n) in enumerate(splits.items())
        ]
        if "datasets" not in phases and any(t.result() is None for t in ds_tasks):
            return results

        def collections(seed: int, which: list[str]) -> dict[str, Task]:
            return {
                policy: Task(
                    "collect",
                    {
                        "policy": policy,
                        "model": model_digest[policy],
                        "_daemon_policy": POLICIES[policy][1],
                        "_model_path": str(policy_dir / POLICIES[policy][2]) if POLICIES[policy][2] else "",
                        "appearance": appearance,
                        "_weights": str(weights),
                        "weights_digest": wdigest,
                        "homes": s.homes,
                        "first_home": seed * s.homes,
                        "steps": s.steps,
                        "rate_hz": s.rate_hz,
                        "_port": args.port_base + seed * len(policies) + i,
                    },
                    root,
                )
                for i, policy in enumerate(policies)
                if policy in which
            }

        # The evaluation sets and seed 0's collections are one phase: none needs another.
        first = collections(0, list(s.policies))
        if "collect" in phases:
            built = runner.map([*ds_tasks, *first.values()], "datasets and seed 0: collect")[: len(ds_tasks)]
        else:
            built = runner.map(ds_tasks, "datasets")
        if any("_error" in r for r in built):
            raise SystemExit(f"table1: the evaluation datasets failed: {'; '.join(runner.errors)}")
        datasets = {sp: r["root"] for sp, r in zip(splits, built, strict=True)}
        ds_digest = {sp: digest(Path(r) / "annotations.json") for sp, r in datasets.items()}
        evaluate = {"datasets": ds_digest, "_datasets": datasets}
        off = Task("evaluate", {**evaluate, "weights": wdigest, "_weights": str(weights)}, root)
        # The main table seed after seed (collect, label, fine-tune, evaluate), then the ablations seed after
        # seed: a grid cut short has whole seeds of the main table first.
        ablated = list(dict.fromkeys(score_only + list(s.loss_policies)))
        passes = [("main", seed) for seed in range(s.seeds)]
        passes += [("ablations", seed) for seed in range(s.seeds) if ablated]
        for what, seed in passes:
            which = list(s.policies) if what == "main" else ablated
            collect = first if (what, seed) == ("main", 0) else collections(seed, which)
            if "collect" in phases and (what, seed) != ("main", 0):
                runner.map(list(collect.values()), f"{what}, seed {seed}: collect")
            label = {
                p: Task("label", {"collect": t.key, "frames": s.frames, "_collect_dir": str(t.dir)}, root)
                for p, t in collect.items()
                if t.result() is not None
            }
            # The off-the-shelf detector's evaluation goes with the first labels (both are short).
            extra = [off] if (what, seed) == ("main", 0) and "finetune" in phases else []
            if "label" in phases or extra:
                todo = [*label.values(), *extra] if "label" in phases else extra
                runner.map(todo, f"{what}, seed {seed}: label")
            if (r := off.result()) is not None:
                results["cells"]["off-the-shelf"] = {k: v for k, v in r.items() if k != "wall_s"}
            tasks, names = [], []
            for policy, lt in label.items():
                if (r := lt.result()) is None:
                    continue
                results["collections"].setdefault(f"{policy}/{seed}", dict(r))
                if what == "main":
                    methods = list(METHODS)
                else:
                    methods = ["ours"] if policy not in s.policies else []
                    methods += list(LOSS_VARIANTS) if policy in s.loss_policies else []
                for method in methods:
                    ft = finetune_params(
                        lt, method, seed, s.epochs, s.batch_size, (weights, wdigest), s.finetune_flags
                    )
                    tasks.append(Task("cell", {"finetune": ft, "evaluate": evaluate, "_root": root}, root))
                    names.append(f"{policy}/{method}/{seed}")
            if "finetune" in phases:
                runner.map(tasks, f"{what}, seed {seed}: fine-tune and evaluate")
            for name, t in zip(names, tasks, strict=True):
                if (r := t.result()) is not None:
                    results["cells"][name] = {k: v for k, v in r.items() if k != "wall_s"}
                # What the labels were worth: the map's and self-training's against the truth of the frames.
                policy, method, _ = name.split("/")
                if what == "main" and method == "self-training":
                    results["collections"][f"{policy}/{seed}"]["quality"] = labels_worth(t, label[policy])
    finally:
        runner.close()
    results["stages_run"], results["stages_cached"] = runner.ran, runner.cached
    return results


# ---------------------------------------------------------------------------------------------------------
# The report


def values(results: dict, policy: str, method: str, split: str = "test", key: str = "box_ap50") -> dict:
    """Seed -> value in % of one cell."""
    out = {}
    for name, r in results["cells"].items():
        p, m, seed = name.rsplit("/", 2) if name.count("/") == 2 else (None, None, None)
        if p == policy and m == method and split in r:
            out[int(seed)] = 100 * r[split][key]
    return out


def truth_per_frame(results: dict) -> float:
    """True (non-crowd) objects per kept frame over every collection."""
    frames = sum(c["frames"] for c in results["collections"].values())
    return sum(c["truth_labels"] for c in results["collections"].values()) / max(frames, 1)


def labels_worth(cell: Task, label: Task) -> dict:
    """``label_quality`` of the map's labels and of self-training's (made by its fine-tune) on ``label``'s
    frames; self-training's only once its fine-tune has made them."""
    truth = json.loads((label.dir / "truth" / "annotations.json").read_text())
    out = {"map": label_quality(json.loads((label.dir / "pseudo" / "annotations.json").read_text()), truth)}
    st = Task("finetune", cell.params["finetune"], cell.root).dir / "run" / "self-training-labels"
    if (st / "annotations.json").exists():
        out["self-training"] = label_quality(json.loads((st / "annotations.json").read_text()), truth)
    return out


def by_method(first: str) -> list[str]:
    """The header lines of a table whose columns after ``first`` are the methods."""
    return [
        f"| {first} | " + " | ".join(METHOD_NAMES[m] for m in METHODS) + " |",
        "|---|" + "---:|" * len(METHODS),
    ]


def markdown(results: dict, args: Args, wall_s: float, commit: str) -> str:
    s = SCALES[args.scale]
    off = results["cells"].get("off-the-shelf", {})
    off_test = 100 * off["test"]["box_ap50"] if "test" in off else float("nan")
    main = list(s.policies)
    lines = [
        "# Table 1: exploration policy x perception method (box mAP@50 on the domain-B test homes)",
        "",
        f"`lookaround-table1 --scale {args.scale}` at commit {commit}. This run: {wall_s / 60:.1f} min,",
        f"{results['stages_run']} stages run, {results['stages_cached']} cached; all",
        f"{results['runs']['count']} run(s) of this grid: {results['runs']['wall_s'] / 60:.0f} min of wall",
        f"time, the stages' {results['stage_core_s'] / 3600:.1f} core-hours (one core each).",
        f"Scale `{args.scale}`: per collection {s.homes} training home(s) x {s.steps} steps,",
        f"{s.frames} keyframes kept per collection; fine-tune {s.epochs:g} epochs, batch {s.batch_size};",
        f"{s.seeds} seed(s) (seed r: homes r*{s.homes}.., fine-tune seed r); test: {s.test_homes} homes,",
        f"every {s.test_stride}th frame. Off-the-shelf detector: **{off_test:.2f}** (the paper:",
        f"{PAPER_OFF_THE_SHELF}). Learned policies: `{args.policies_dir}`. Cells: mean ± sample standard",
        "deviation over seeds; the paper's number in",
        "parentheses. Nothing here was chosen on the test homes: the fine-tune's settings are",
        "`lookaround-finetune`'s defaults, chosen on val-B.",
        "",
    ]
    done = len(results["cells"]) - ("off-the-shelf" in results["cells"])
    if done < results["cells_planned"]:
        lines += [
            f"**Partial: {done} of {results['cells_planned']} cells are done** (the main table's seeds",
            "first; `lookaround-table1` again completes it from the cache); a cell with fewer seeds than the",
            "scale's says how many it has (n = ...).",
            "",
        ]
    lines += [
        "| policy | frames | " + " | ".join(METHOD_NAMES[m] for m in METHODS) + " |",
        "|---|---:|" + "---:|" * len(METHODS),
    ]
    for p in main:
        frames = [r["frames"] for k, r in results["collections"].items() if k.split("/")[0] == p]
        paper = PAPER_TABLE1.get(p, (None,) * 4)
        cells = [
            f"{mean_sd(values(results, p, m), s.seeds)} ({pp})" for m, pp in zip(METHODS, paper, strict=True)
        ]
        lines.append(
            f"| {POLICIES[p][0]} | {'/'.join(map(str, frames)) or '—'} | " + " | ".join(cells) + " |"
        )
    ours = values(results, "lookaround-entropy", "ours")
    lines += [
        "",
        "Look Around + Disagreement Reconciliation minus each other cell (box mAP@50 points; mean over "
        "seeds, paired by seed, 95 % t-interval):",
        "",
        *by_method("policy"),
    ]
    for p in main:
        cells = [
            "—" if (p, m) == ("lookaround-entropy", "ours") else paired(ours, values(results, p, m))
            for m in METHODS
        ]
        lines.append(f"| {POLICIES[p][0]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Look Around + Disagreement Reconciliation minus the off-the-shelf detector: "
        f"{paired(ours, {k: off_test for k in ours})} (the paper: "
        f"+{PAPER_TABLE1['lookaround-entropy'][2] - PAPER_OFF_THE_SHELF:.2f}).",
    ]
    lines += [
        "",
        "Mask mAP@50, same cells:",
        "",
        *by_method("policy"),
    ]
    for p in main:
        lines.append(
            f"| {POLICIES[p][0]} | "
            + " | ".join(mean_sd(values(results, p, m, key="mask_ap50"), s.seeds) for m in METHODS)
            + " |"
        )
    lines += [
        "",
        "What the labels were worth, against the simulator's truth of the same frames (mean over seeds):",
        "labels per frame; precision and recall of labels paired one to one with true objects at mask IoU",
        "≥ 0.5; the share of those pairs whose class is right. Truth has "
        f"{truth_per_frame(results):.2f} objects per frame.",
        "",
        "| policy | keyframes | map: per frame | precision | recall | class | self-training: per frame "
        "| precision | recall | class |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for p in main:
        cs = [c for k, c in results["collections"].items() if k.split("/")[0] == p]
        cells = [f"{np.mean([c['keyframes'] for c in cs]):.0f}" if cs else "—"]
        for src in ("map", "self-training"):
            q = [c["quality"][src] for c in cs if src in c.get("quality", {})]
            for k in ("labels_per_image", "precision", "recall", "class_accuracy"):
                v = [x[k] for x in q if not math.isnan(x[k])]
                cells.append(f"{np.mean(v):.2f}" if v else "—")
        lines.append(f"| {POLICIES[p][0]} | " + " | ".join(cells) + " |")
    if s.score_ablation:
        lines += [
            "",
            "Score ablation (Look Around policies, Disagreement Reconciliation):",
            "",
            "| score | box mAP@50 | the paper |",
            "|---|---:|---:|",
        ]
        for p in SCORE_POLICIES:
            lines.append(
                f"| {POLICIES[p][0]} | {mean_sd(values(results, p, 'ours'), s.seeds)} | {PAPER_SCORES[p]} |"
            )
    if s.loss_policies:
        cols = ["ours-no-im", "ours-a0", "ours-a0.1", "ours", "ours-a1"]
        lines += [
            "",
            "Loss ablation (Disagreement Reconciliation; the paper's Look Around row in parentheses):",
            "",
            "| policy | without L_im | alpha = 0 | alpha = 0.1 | alpha = 0.7 (ours) | alpha = 1 |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for p in s.loss_policies:
            paper = PAPER_LOSSES if p == "lookaround-entropy" else {}
            lines.append(
                f"| {POLICIES[p][0]} | "
                + " | ".join(
                    f"{mean_sd(values(results, p, c), s.seeds)}" + (f" ({paper[c]})" if c in paper else "")
                    for c in cols
                )
                + " |"
            )
    if results["errors"]:
        lines += ["", f"**{len(results['errors'])} stage(s) failed** (run again to retry them):", ""]
        lines += [f"- {e}" for e in results["errors"]]
    return "\n".join(lines) + "\n"


def figure(results: dict, args: Args, path: Path) -> None:
    """Grouped bars: box mAP@50 per policy and method, ± one standard deviation over seeds."""
    from PIL import Image, ImageDraw

    s = SCALES[args.scale]
    colours = [(120, 120, 120), (0, 130, 200), (230, 25, 75), (60, 180, 75)]
    w, h, left, bottom, top = 140 * len(s.policies) + 80, 420, 60, 60, 40
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    vals = [np.array(list(values(results, p, m).values()) or [0.0]) for p in s.policies for m in METHODS]
    hi = max(10.0, math.ceil(max(v.mean() + (v.std(ddof=1) if len(v) > 1 else 0) for v in vals) / 10) * 10)

    def y(v: float) -> float:
        return h - bottom - (h - bottom - top) * v / hi

    for t in range(0, int(hi) + 1, 10):
        d.line([(left, y(t)), (w - 10, y(t))], fill=(225, 225, 225))
        d.text((10, y(t) - 6), f"{t}", fill="black")
    off = results["cells"].get("off-the-shelf", {}).get("test", {}).get("box_ap50")
    if off is not None:
        d.line([(left, y(100 * off)), (w - 10, y(100 * off))], fill=(0, 0, 0), width=2)
        d.text((w - 200, y(100 * off) - 14), "off-the-shelf", fill="black")
    for i, p in enumerate(s.policies):
        x0 = left + 20 + i * 140
        for j, m in enumerate(METHODS):
            v = np.array(list(values(results, p, m).values()))
            if not len(v):
                continue
            xa = x0 + j * 28
            d.rectangle([xa, y(v.mean()), xa + 24, y(0)], fill=colours[j])
            if len(v) > 1:
                sd = v.std(ddof=1)
                d.line([(xa + 12, y(v.mean() - sd)), (xa + 12, y(v.mean() + sd))], fill="black", width=2)
        d.text((x0, h - bottom + 8), POLICIES[p][0][:20], fill="black")
    for j, m in enumerate(METHODS):
        d.rectangle([left + j * 150, 10, left + j * 150 + 14, 24], fill=colours[j])
        d.text((left + j * 150 + 20, 12), METHOD_NAMES[m], fill="black")
    d.text(
        (10, h - 20),
        f"box mAP@50 (%) on the test homes, ± 1 s.d. over seeds; lookaround-table1 --scale {args.scale}",
        fill="black",
    )
    img.save(path)


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=MODELS_DIR,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def table1(args: Args) -> dict:
    t0 = time.monotonic()
    commit = _commit()  # the code the stages run (imported now), not HEAD when they end
    results = grid(args)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if (now := _commit()) != commit:
        commit = f"{commit} (HEAD {now} at the end)"
    wall_s = time.monotonic() - t0
    with open(out / "runs.jsonl", "a") as f:  # every run of this grid: the wall time it took to complete
        row = {"ended": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "wall_s": round(wall_s, 1)}
        f.write(json.dumps({**row, "commit": commit, "stages_run": results["stages_run"]}) + "\n")
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line]
    results["runs"] = {"count": len(runs), "wall_s": round(sum(r["wall_s"] for r in runs), 1)}
    # The stages' own time (one core each), the cell stages left out: they are their fine-tune + evaluation.
    results["stage_core_s"] = round(
        sum(
            json.loads(r.read_text()).get("wall_s", 0.0)
            for r in (out / "cache").glob("*/*/result.json")
            if r.parent.parent.name != "cell"
        ),
        1,
    )
    (out / "results.json").write_text(json.dumps({"args": asdict(args), **results}, indent=1))
    text = markdown(results, args, wall_s, commit)
    (out / "table1.md").write_text(text)
    figure(results, args, out / "table1.png")
    if args.report and args.only in ("", "report"):  # a run of some phases does not overwrite the table
        report = Path(args.report)
        report.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "table1.md", report)
        shutil.copyfile(out / "table1.png", report.with_suffix(".png"))
    print(text)
    return results


def main(argv: list[str] | None = None) -> None:
    table1(Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv))))


if __name__ == "__main__":
    main()
