"""Experiments on the detector as cached stages: collect, label, fine-tune, evaluate (``lookaround-table1``
and ``detector.compare`` are grids of them).

A ``Task`` is a stage's name and parameters; its directory under ``ROOT/cache/<stage>/<key>`` is named by a
hash of everything that determines its output (the parameters whose names do not start with ``_``: those say
where things are, not what they are; file contents enter as their sha256). A stage is done when its
``result.json`` exists (written last, atomically); one cut short starts again in the same directory and
resumes what its tool resumes (exploration per home, fine-tunes from their checkpoints). ``Runner`` runs a
phase of independent tasks on a local process pool or as Ray tasks; a failed task is an error in its result,
never the end of the grid.

The stages:

- ``dataset``: a detector dataset of one split in domain B (``detector.dataset``), the evaluation set;
- ``collect``: exploration sessions in domain-B training homes with the learned detector in the loop
  (``detector.explore``: ``lookaround-detect`` -> ``lookaround run --policy ...`` -> ``lookaround sim``);
- ``label``: ``lookaround reconcile`` of exactly the sessions explore finished, ``frames`` keyframes kept
  (spread evenly), and the simulator's truth of exactly those keyframes;
- ``finetune``: ``lookaround-finetune`` by one method (``METHODS``, ``LOSS_VARIANTS``) and seed;
- ``evaluate``: box and mask AP@50 of weights on the evaluation sets;
- ``cell``: a fine-tune and its evaluation, one task (one worker from labels to numbers).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

METHODS = ("self-training", "seal", "ours", "ground-truth")
#: Table 2's loss ablation: method variant -> lookaround-finetune flags on top of ``--method ours``.
LOSS_VARIANTS = {
    "ours-no-im": {"triplet_weight": 0.0},
    "ours-a0": {"alpha": 0.0},
    "ours-a0.1": {"alpha": 0.1},
    "ours-a1": {"alpha": 1.0},
}

#: ``lookaround-finetune``'s defaults when the cache's keys were fixed (2026-12-21). A fine-tune's key holds
#: the arguments of its run that differ from these, among those its method reads (``finetune_params``), and
#: the run starts from these, not from today's defaults: so a changed default changes exactly the keys of
#: the cells it changes, and a flag added at its old behaviour changes none.
FINETUNE_REFERENCE = {
    "alpha": 0.7,
    "triplet_weight": 1.0,
    "margin": 0.3,
    "projector_dim": 128,
    "normalize_triplet": True,
    "triplet_on": "rois",
    "distil_over": "foreground",
    "distil_background": True,
    "self_training_threshold": 0.5,
    "lr": 1e-3,
    "momentum": 0.9,
    "weight_decay": 1e-5,
    "grad_clip": 10.0,
    "train_backbone": True,
    "flip": True,
    "shuffle_labels": False,
    "min_support": 0.0,
    "class_from": "map",
}
#: Every method a grid cell can run: the perception methods and the loss-ablation variants.
ALL_METHODS = (*METHODS, *LOSS_VARIANTS)
#: The reference's fields only the methods on map labels read (ours, seal and the loss variants).
MAP_LABELS_ONLY = ("min_support", "class_from")
#: The reference's fields only ``--method ours`` reads.
OURS_ONLY = (
    "alpha",
    "triplet_weight",
    "margin",
    "projector_dim",
    "normalize_triplet",
    "triplet_on",
    "distil_over",
    "distil_background",
)

#: Fields a run reads only while its gate (a loss's weight) is not zero: the triplet's without ``L_im``
#: (no projector is built), the distillation's at ``alpha = 0``.
GATED = {
    "triplet_weight": ("margin", "projector_dim", "normalize_triplet", "triplet_on"),
    "alpha": ("distil_over", "distil_background"),
}


def _base_method(method: str) -> tuple[str, dict]:
    """The ``lookaround-finetune`` method a grid method runs and the flags it adds."""
    if method == "ground-truth":  # the simulator's labels, SEAL's losses: the upper bound
        return "seal", {}
    if method in LOSS_VARIANTS:
        return "ours", LOSS_VARIANTS[method]
    return method, {}


def variant(text: str) -> tuple[str, dict]:
    """``METHOD[:FIELD=VALUE...]`` -> the method and its ``lookaround-finetune`` flags (values parsed as JSON,
    else kept as strings, then typed as their fields); an unknown method or field, or a value of the wrong
    type, is a clear error before anything runs."""
    method, *fields = text.split(":")
    if method not in ALL_METHODS:
        raise SystemExit(f"variant {text!r}: method {method!r}, expected one of {', '.join(ALL_METHODS)}")
    flags = {}
    for f in fields:
        key, _, value = f.partition("=")
        if key not in FINETUNE_REFERENCE:
            raise SystemExit(
                f"variant {text!r}: field {key!r}, expected one of {', '.join(FINETUNE_REFERENCE)}"
            )
        try:
            flags[key] = _typed(key, json.loads(value))
        except json.JSONDecodeError:
            flags[key] = _typed(key, value)
    return method, flags


def same_runs(variants: list[str], finetunes: list[dict]) -> None:
    """Stops with a clear error where two variants of one label and seed are one fine-tune (``finetunes``,
    their ``finetune_params``, one per variant, have one key): a field its method does not read
    (``self-training:min_support=0.1``) or that it fixes (``ours-a0:alpha=0.5``) would print the same cell
    twice under two names."""
    seen: dict[str, str] = {}
    for v, k in zip(variants, (stage_key("finetune", f) for f in finetunes), strict=True):
        if k in seen:
            raise SystemExit(
                f"variants {seen[k]!r} and {v!r} are the same fine-tune (a field the method does not read, "
                "or fixes)"
            )
        seen[k] = v


def _typed(field: str, value):
    """A fine-tune flag's value as the type of its field (1 and 1.0 are one run; "false" is not a bool)."""
    kind = type(FINETUNE_REFERENCE[field])
    if kind is bool:
        if not isinstance(value, bool):
            raise SystemExit(f"fine-tune flag {field}={value!r}: expected true or false (a JSON bool)")
        return value
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, kind):
        raise SystemExit(f"fine-tune flag {field}={value!r}: expected a {kind.__name__}")
    return value


def finetune_params(
    label: Task,
    method: str,
    seed: int,
    epochs: float,
    batch_size: int,
    weights: tuple[Path, str],
    flags: dict,
) -> dict:
    """A fine-tune stage's parameters: ``method`` on ``label``'s labels from ``weights`` (path, digest), with
    ``flags`` (``lookaround-finetune`` fields) over today's defaults; in the key, the run's differences from
    ``FINETUNE_REFERENCE`` among the fields the method reads."""
    from lookaround_models.detector.finetune import Args as FinetuneArgs

    base, variant = _base_method(method)
    today = FinetuneArgs()
    defaults = {k: getattr(today, k) for k in FINETUNE_REFERENCE}
    if unknown := set(flags) - set(FINETUNE_REFERENCE):
        raise SystemExit(
            f"fine-tune flags {sorted(unknown)}: expected some of {', '.join(FINETUNE_REFERENCE)}"
        )
    run = {**defaults, **{k: _typed(k, v) for k, v in flags.items()}, **variant}
    reads = [
        k
        for k in FINETUNE_REFERENCE
        if (base == "ours" or k not in OURS_ONLY)
        and (base == "self-training" or k != "self_training_threshold")
        and (method in ("ours", "seal", *LOSS_VARIANTS) or k not in MAP_LABELS_ONLY)  # map labels
        and k not in variant  # the variant sets it whatever the flags say
        and not any(k in gated and run[gate] == 0 for gate, gated in GATED.items())
    ]
    return {
        "label": label.key,
        "method": method,
        "seed": seed,
        "epochs": epochs,
        "batch_size": batch_size,
        "_weights": str(weights[0]),
        "weights_digest": weights[1],
        "flags": {k: run[k] for k in reads if run[k] != FINETUNE_REFERENCE[k]},
        "_label_dir": str(label.dir),
    }


# ---------------------------------------------------------------------------------------------------------
# The cache


def digest(path: str | Path) -> str:
    """sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _public(v):
    """``v`` without the keys that start with ``_`` (where things are, not what they are), at any depth."""
    if isinstance(v, dict):
        return {k: _public(x) for k, x in v.items() if not k.startswith("_")}
    return v


def stage_key(stage: str, params: dict) -> str:
    blob = json.dumps({"stage": stage, **_public(params)}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Task:
    """One stage to run: ``run(params, stage_dir)`` writes its files there and returns its result."""

    stage: str
    params: dict
    root: str

    @property
    def key(self) -> str:
        return stage_key(self.stage, self.params)

    @property
    def dir(self) -> Path:
        return Path(self.root) / "cache" / self.stage / self.key

    def result(self) -> dict | None:
        path = self.dir / "result.json"
        return json.loads(path.read_text()) if path.exists() else None


WAITING = "another process is running it; waiting"
"""What a stage prints (stderr) while another process holds its lock."""
_UNLOCKED_WARNED = False


def _warn_unlocked(where: Path, e: OSError) -> None:
    global _UNLOCKED_WARNED
    if not _UNLOCKED_WARNED:
        _UNLOCKED_WARNED = True
        print(f"stages: no flock on {where} ({e}): stages run unlocked here", file=sys.stderr, flush=True)


def execute(task: Task) -> dict:
    """Runs ``task`` unless its result is cached; its prints go to its ``log``. The stage's directory is
    locked while it runs (``flock`` on its ``lock`` file, released by the kernel if the process dies), so a
    second process that needs the same stage (``val_cells`` or ``compare`` beside ``lookaround-table1`` on one
    cache) waits for the first and takes its result instead of writing the same directory. Across machines
    that needs a shared filesystem with ``flock``; where it has none, stages run unlocked (one warning). The
    tools' own summary files (``results.json``, ``table1.md``) are written by whichever process ends last."""
    done = task.result()
    if done is not None:
        return {**done, "_cached": True}
    task.dir.mkdir(parents=True, exist_ok=True)
    with open(task.dir / "lock", "a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"{task.stage} {task.key}: {WAITING}", file=sys.stderr, flush=True)
            fcntl.flock(lock, fcntl.LOCK_EX)
        except OSError as e:  # a filesystem without flock (ENOLCK, EOPNOTSUPP): run as before the lock
            if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                raise
            _warn_unlocked(task.dir, e)
        done = task.result()  # the other process's, if it finished
        if done is not None:
            return {**done, "_cached": True}
        (task.dir / "params.json").write_text(json.dumps(task.params, indent=1, sort_keys=True, default=str))
        t0 = time.monotonic()
        with (
            open(task.dir / "log", "a") as log,
            contextlib.redirect_stdout(log),
            contextlib.redirect_stderr(log),
        ):
            result = STAGES[task.stage](task.params, task.dir)
        result = {**result, "wall_s": round(time.monotonic() - t0, 1)}
        tmp = task.dir / "result.json.tmp"
        tmp.write_text(json.dumps(result, indent=1))
        os.replace(tmp, task.dir / "result.json")
    return {**result, "_cached": False}


def execute_or_error(task: Task) -> dict:
    """``execute``, a failure returned as ``{"_error": ...}`` so that one broken cell does not stop a grid
    (``SystemExit`` included: the stages' tools raise it for bad input; Ctrl-C still stops the run)."""
    try:
        return execute(task)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # reported per stage, with its log
        return {"_error": f"{type(e).__name__}: {e} (log: {task.dir / 'log'})", "_cached": False}


def _lost(task: Task, e: BaseException) -> dict:
    return {
        "_error": f"the worker running it was lost ({type(e).__name__}: {e})",
        "_cached": False,
        "_lost": True,
    }


PR_SET_PDEATHSIG = 1
"""prctl(2): the signal a process gets when its parent dies (Linux)."""
_GRID_PROCESS: int | None = None
"""In a pool worker, the process id of the grid that started it."""


def _worker_start(parent: int) -> None:
    """A pool worker's start: SIGTERM when the grid's process dies (Linux's parent-death signal), so a grid
    that is stopped stops its workers (a fine-tune at its next step, its checkpoint kept) instead of leaving
    them to run the tasks already queued to them."""
    global _GRID_PROCESS
    _GRID_PROCESS = parent
    # The signal is armed for the death of the thread that spawned this worker: ``Runner.map`` on the main
    # thread (ProcessPoolExecutor starts spawn workers in ``submit``; its manager thread would start some only
    # for ``max_tasks_per_child``, which the Runner does not set). Elsewhere than Linux ``_pool_execute``
    # still checks.
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
            print(f"prctl(PR_SET_PDEATHSIG) failed: errno {ctypes.get_errno()}", file=sys.stderr)
    _exit_if_orphaned()  # the grid died before the signal was armed


def _exit_if_orphaned() -> None:
    if _GRID_PROCESS is not None and os.getppid() != _GRID_PROCESS:
        os._exit(1)


def _pool_execute(task: Task) -> dict:
    """``execute_or_error`` in a pool worker, unless the grid's process is gone: before the task (queued
    before the grid stopped: nobody is left to read its result) and after it (a fine-tune stops cleanly on
    the parent-death signal and returns; the worker would then wait for a task forever)."""
    _exit_if_orphaned()
    result = execute_or_error(task)
    _exit_if_orphaned()
    return result


class Runner:
    """Runs phases of independent tasks on a local process pool or on Ray."""

    def __init__(self, jobs: int, ray_address: str, name: str):
        self.jobs, self.ray, self.name = max(1, jobs), None, name
        if ray_address:
            import ray

            env = {k: os.environ[k] for k in ("LOOKAROUND_BIN", "OMP_NUM_THREADS") if k in os.environ}
            runtime_env = {"env_vars": env} if env else None
            if ray_address == "local":
                ray.init(
                    num_cpus=self.jobs, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env
                )
            else:
                ray.init(address=ray_address, log_to_driver=False, runtime_env=runtime_env)
            self.ray = ray
            self.remote = ray.remote(num_cpus=1, max_retries=0)(execute_or_error)
        self.pool: ProcessPoolExecutor | None = None
        self.ran = self.cached = 0
        self.errors: list[str] = []

    def map(self, tasks: list[Task], what: str) -> list[dict]:
        todo = [t for t in tasks if t.result() is None]
        print(f"{self.name}: {what}: {len(tasks)} stages, {len(tasks) - len(todo)} cached", flush=True)
        t0 = time.monotonic()
        if self.ray is not None:
            results = []
            for t, ref in [(t, self.remote.remote(t)) for t in tasks]:
                try:
                    results.append(self.ray.get(ref))
                except Exception as e:  # a worker killed (OOM, node lost): that task fails, not the grid
                    results.append(_lost(t, e))
        elif self.jobs == 1 or len(todo) <= 1:
            results = [execute_or_error(t) for t in tasks]
        else:
            # One pool for the whole grid (a worker imports torch once); spawn, not fork: a worker starts
            # clean rather than as a copy of this process.
            if self.pool is None:
                self.pool = ProcessPoolExecutor(
                    self.jobs,
                    mp_context=get_context("spawn"),
                    initializer=_worker_start,
                    initargs=(os.getpid(),),
                )
            futures = [(t, self.pool.submit(_pool_execute, t)) for t in tasks]
            results = []
            for t, f in futures:
                try:
                    results.append(f.result())
                except BrokenProcessPool as e:  # a worker died (OOM kill): its tasks fail, a new pool follows
                    results.append(_lost(t, e))
            if any("_lost" in r for r in results):
                self.pool.shutdown(wait=False, cancel_futures=True)
                self.pool = None
        for t, r in zip(tasks, results, strict=True):
            if "_error" in r:
                self.errors.append(f"{t.stage} {t.key}: {r['_error']}")
                print(f"{self.name}: {what}: FAILED {r['_error']}", flush=True)
        ran = sum(1 for r in results if not r["_cached"] and "_error" not in r)
        self.ran += ran
        self.cached += len(results) - ran
        if ran:
            print(f"{self.name}: {what}: {ran} run in {time.monotonic() - t0:.0f} s", flush=True)
        return results

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
        if self.ray is not None:
            self.ray.shutdown()


# ---------------------------------------------------------------------------------------------------------
# The stages (each runs in a worker: imports of torch and friends happen here)


def run_dataset(p: dict, out: Path) -> dict:
    from lookaround_models.detector.dataset import Args as DatasetArgs
    from lookaround_models.detector.dataset import build

    args = DatasetArgs(
        split=p["split"],
        domain="B",
        homes=p["homes"],
        steps=p["steps"],
        frame_stride=p["stride"],
        jobs=1,
        port_base=p["_port"],
        out_dir=str(out),
    )
    root = build(args)
    coco = json.loads((root / "annotations.json").read_text())
    return {"root": str(root), "images": len(coco["images"])}


def run_collect(p: dict, out: Path) -> dict:
    from lookaround_models.detector.explore import Args as ExploreArgs
    from lookaround_models.detector.explore import explore

    # The daemon's --policy and its ONNX model (a path: the model's content is the key's "model").
    policy, model = p["_daemon_policy"], p["_model_path"]
    args = ExploreArgs(
        weights=p["_weights"],
        split="train",
        domain="B",
        homes=p["homes"],
        first_home=p["first_home"],
        steps=p["steps"],
        rate_hz=p["rate_hz"],
        policy=policy,
        model=model,
        port=p["_port"],
        out_dir=str(out),
    )
    explore(args)
    sessions = json.loads((out / "sessions.json").read_text())["sessions"]
    return {"sessions": [s["session"] for s in sessions], "homes": [s["seed"] for s in sessions]}


def _link_images(dst: Path, images: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    link = dst / "images"
    if not link.exists():
        link.symlink_to(images.resolve())


def spread(n: int, k: int) -> list[int]:
    """``k`` indices of ``range(n)`` spread evenly, first and last included (all of them if ``k >= n``)."""
    if k >= n:
        return list(range(n))
    if k == 1:
        return [0]
    return sorted({round(i * (n - 1) / (k - 1)) for i in range(k)})


def keyframe_truth(collect_dir: Path) -> Callable[[dict], tuple[dict, np.ndarray]]:
    """Image record (``session``, ``sequence``, ``width``, ``height``) of a keyframe of the collection in
    ``collect_dir`` -> its home's truth line at that sequence and the instance ids image, checked."""
    sessions = json.loads((collect_dir / "sessions.json").read_text())["sessions"]
    seed_of = {s["session"]: s["seed"] for s in sessions}
    truth: dict[int, dict[int, dict]] = {}

    def of(im: dict) -> tuple[dict, np.ndarray]:
        seed = seed_of[im["session"]]
        if seed not in truth:
            lines = (collect_dir / "truth" / str(seed) / "truth.jsonl").read_text().splitlines()
            truth[seed] = {(t := json.loads(line))["sequence"]: t for line in lines if line}
        line = truth[seed].get(im["sequence"])
        if line is None:
            raise ValueError(f"{collect_dir}: home {seed} has no truth for keyframe {im['sequence']}")
        ids = np.load(collect_dir / "truth" / str(seed) / line["instance_ids"])
        if ids.shape != (im["height"], im["width"]):
            raise ValueError(f"{collect_dir}: truth {ids.shape} for a {im['width']}x{im['height']} keyframe")
        return line, ids

    return of


def truth_labels(coco: dict, collect_dir: Path) -> dict:
    """The simulator's labels of ``coco``'s images (keyframes of the collection in ``collect_dir``): per image
    the instance ids and objects in view its home's truth recorded at the frame's sequence."""
    from lookaround_models.detector.dataset import Args as DatasetArgs
    from lookaround_models.detector.dataset import annotate_frame

    truth_of = keyframe_truth(collect_dir)
    annotations = []
    for im in coco["images"]:
        line, ids = truth_of(im)
        annotations += annotate_frame(line, ids, DatasetArgs(), im["id"])
    for i, a in enumerate(annotations, start=1):
        a["id"] = i
    return {**coco, "annotations": annotations}


def run_label(p: dict, out: Path) -> dict:
    from lookaround_models.gym_env import find_binary

    collect = Path(p["_collect_dir"])
    reconciled = out / "reconciled"
    if not (reconciled / "annotations.json").exists():
        # Exactly the sessions explore finished (a home cut short may have left one in the queue), into a
        # directory renamed only when every one of them was labelled.
        names = [s["session"] for s in json.loads((collect / "sessions.json").read_text())["sessions"]]
        partial = out / "reconciled.partial"
        shutil.rmtree(partial, ignore_errors=True)
        cmd = [str(find_binary()), "reconcile", "--queue", str(collect / "queue"), "--out", str(partial)]
        subprocess.run(
            [*cmd, "--sessions", ",".join(names)], check=True, stdout=sys.stdout, stderr=sys.stdout
        )
        failed = json.loads((partial / "annotations.json").read_text())["reconcile"].get("sessions_failed")
        if failed:
            raise RuntimeError(f"{partial}: sessions not labelled: {failed}")
        os.replace(partial, reconciled)
    coco = json.loads((reconciled / "annotations.json").read_text())
    images = sorted(coco["images"], key=lambda im: (im["session"], im["sequence"]))
    kept = [images[i] for i in spread(len(images), p["frames"])]
    ids = {im["id"] for im in kept}
    pseudo = {**coco, "images": kept, "annotations": [a for a in coco["annotations"] if a["image_id"] in ids]}
    truth = truth_labels(pseudo, collect)
    for name, doc in (("pseudo", pseudo), ("truth", truth)):
        _link_images(out / name, reconciled / "images")
        (out / name / "annotations.json").write_text(json.dumps(doc))
    pseudo_detections(out)
    return {
        "keyframes": len(images),
        "frames": len(kept),
        "pseudo_labels": len(pseudo["annotations"]),
        "truth_labels": sum(1 for a in truth["annotations"] if not a["iscrowd"]),
    }


def pseudo_detections(label_dir: Path) -> None:
    """``pseudo/detections.json``: the raw detections of the pseudo-labels' frames (``--min-support`` reads
    them); written by the label stage, and here for a label stage cached before it did."""
    path = label_dir / "pseudo" / "detections.json"
    if path.exists():
        return
    ids = {im["id"] for im in json.loads((label_dir / "pseudo" / "annotations.json").read_text())["images"]}
    detections = json.loads((label_dir / "reconciled" / "detections.json").read_text())
    tmp = path.with_name(f"detections.{os.getpid()}.tmp")  # two cells of one label stage may write it at once
    tmp.write_text(json.dumps([d for d in detections if d["image_id"] in ids]))
    os.replace(tmp, path)


def run_finetune(p: dict, out: Path) -> dict:
    from lookaround_models.detector.finetune import Args as FinetuneArgs
    from lookaround_models.detector.finetune import finetune

    method = p["method"]
    base, variant = _base_method(method)
    flags = {**FINETUNE_REFERENCE, **p["flags"], **variant}
    labels = Path(p["_label_dir"]) / ("truth" if method == "ground-truth" else "pseudo")
    if flags["min_support"] > 0 or flags["class_from"] == "detections":
        pseudo_detections(Path(p["_label_dir"]))
    args = FinetuneArgs(
        weights=p["_weights"],
        labels=str(labels),
        out_dir=str(out / "run"),
        method=base,
        seed=p["seed"],
        epochs=p["epochs"],
        batch_size=p["batch_size"],
        threads=1,
        **flags,
    )
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        weights = finetune(args)
    finally:  # finetune installs its own (stop at the next step); a grid run in this process keeps Ctrl-C
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    if weights is None:
        raise RuntimeError(f"{out}: the fine-tune stopped before its last step (see {out / 'log'})")
    from lookaround_models.curves import Curves

    Curves.at(out / "run").close()
    return {"weights": str(weights), "digest": digest(weights)}


def run_evaluate(p: dict, out: Path) -> dict:
    import torch

    from lookaround_models.detector.evaluate import evaluate_dataset
    from lookaround_models.detector.model import load_weights

    torch.set_num_threads(1)
    model, _, _ = load_weights(Path(p["_weights"]))
    result = {}
    for name, root in p["_datasets"].items():
        m, _, _ = evaluate_dataset(model, Path(root))
        result[name] = {"box_ap50": m["box"]["ap50"], "mask_ap50": m["mask"]["ap50"], "images": m["images"]}
    return result


def run_cell(p: dict, out: Path) -> dict:
    """A fine-tune and its evaluation: one task, so a cell runs on one worker from labels to numbers."""
    ft = execute(Task("finetune", p["finetune"], p["_root"]))
    ev = execute(
        Task("evaluate", {**p["evaluate"], "weights": ft["digest"], "_weights": ft["weights"]}, p["_root"])
    )
    return {k: v for k, v in ev.items() if not k.startswith("_") and k != "wall_s"}


STAGES: dict[str, Callable[[dict, Path], dict]] = {
    "dataset": run_dataset,
    "collect": run_collect,
    "label": run_label,
    "finetune": run_finetune,
    "evaluate": run_evaluate,
    "cell": run_cell,
}


# ---------------------------------------------------------------------------------------------------------
# Summaries over seeds

#: Two-sided 95 % Student t quantiles by degrees of freedom.
T95 = {
    1: 12.706,
    2: 4.303,
    3: 3.182,
    4: 2.776,
    5: 2.571,
    6: 2.447,
    7: 2.365,
    8: 2.306,
    9: 2.262,
    10: 2.228,
    12: 2.179,
    15: 2.131,
    20: 2.086,
    30: 2.042,
}


def mean_sd(v: dict, seeds: int = 0) -> str:
    """Mean ± sample standard deviation of a cell's seeds; "(n = k)" when it has fewer than ``seeds``."""
    if not v:
        return "—"
    a = np.array(list(v.values()))
    text = f"{a.mean():.2f} ± {a.std(ddof=1):.2f}" if len(a) > 1 else f"{a.mean():.2f}"
    return text + (f" (n = {len(a)})" if len(a) < seeds else "")


def paired(a: dict, b: dict) -> str:
    """Mean of a - b over the seeds both have, with its 95 % t-interval."""
    seeds = sorted(set(a) & set(b))
    if not seeds:
        return "—"
    d = np.array([a[s] - b[s] for s in seeds])
    if len(d) == 1:
        return f"{d[0]:+.2f} (1 seed)"
    dof = len(d) - 1
    t = T95[max(k for k in T95 if k <= dof)] if dof <= 30 else 1.96  # the nearest tabled dof below: wider
    half = t * d.std(ddof=1) / math.sqrt(len(d))
    return f"{d.mean():+.2f} [{d.mean() - half:+.2f}, {d.mean() + half:+.2f}]"


# ---------------------------------------------------------------------------------------------------------
# Label quality (what a row's labels were worth, against the simulator's truth of the same frames)


def label_quality(labels: dict, truth: dict, iou: float = 0.5) -> dict:
    """``labels`` (a COCO dataset's annotations over some images) against ``truth`` (the same images): per
    image, labels and non-crowd truth objects are paired one to one, greedily by mask IoU (largest first),
    a pair counting at IoU >= ``iou``; a label overlapping a crowd (ignored) truth object by ``iou`` is left
    out. Returns labels per image, precision and recall of the pairs, and the share of pairs of the same
    class (the label's class is right where its mask is), and the counts they are made of."""
    from faster_coco_eval.core import mask as mask_util

    by_image: dict[str, dict[int, list[dict]]] = {"l": {}, "t": {}}
    for key, doc in (("l", labels), ("t", truth)):
        for a in doc["annotations"]:
            by_image[key].setdefault(a["image_id"], []).append(a)
    n_labels = n_truth = pairs = same_class = 0
    for im in truth["images"]:
        ls, ts = by_image["l"].get(im["id"], []), by_image["t"].get(im["id"], [])
        crowd = [t for t in ts if t["iscrowd"]]
        ts = [t for t in ts if not t["iscrowd"]]
        if crowd and ls:
            m = np.asarray(mask_util.iou([a["segmentation"] for a in ls], [t["segmentation"] for t in crowd],
                                         [1] * len(crowd)))  # fmt: skip
            ls = [a for a, row in zip(ls, m.reshape(len(ls), len(crowd)), strict=True) if row.max() < iou]
        n_labels, n_truth = n_labels + len(ls), n_truth + len(ts)
        if not ls or not ts:
            continue
        m = np.asarray(mask_util.iou([a["segmentation"] for a in ls], [t["segmentation"] for t in ts],
                                     [0] * len(ts))).reshape(len(ls), len(ts))  # fmt: skip
        while m.size and m.max() >= iou:
            i, j = np.unravel_index(np.argmax(m), m.shape)
            pairs += 1
            same_class += ls[i]["category_id"] == ts[j]["category_id"]
            m[i, :], m[:, j] = -1.0, -1.0
    return {
        "labels_per_image": n_labels / max(len(truth["images"]), 1),
        "precision": pairs / n_labels if n_labels else float("nan"),
        "recall": pairs / n_truth if n_truth else float("nan"),
        "class_accuracy": same_class / pairs if pairs else float("nan"),
        "counts": {
            "images": len(truth["images"]),
            "labels": n_labels,
            "truth": n_truth,
            "pairs": pairs,
            "same_class": same_class,
        },
    }
