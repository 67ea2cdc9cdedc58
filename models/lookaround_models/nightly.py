"""The nightly self-training job: the frames the robot queued by day in, maybe a better detector out.

    lookaround-nightly run --queue-dir /var/lib/lookaround/queue --val /var/lib/lookaround/val
    lookaround-nightly rollback            # current -> previous (then SIGHUP the node)
    lookaround-nightly status              # what is deployed, what the last runs decided

One run, in order, each step recorded:

1. ``lookaround queue verify``: its verdict goes in the record (a damaged file is reported, and reconciliation
   skips what it cannot read; the rest of the queue still counts);
2. the sessions not used by a deployed model yet with no unfinished file (a session still being recorded,
   or one a crash cut that the daemon has not recovered yet, is left for the next night), newest first up
   to ``--max-sessions`` → ``lookaround reconcile`` → one pseudo-label dataset; with fewer than
   ``--min-objects`` labelled objects the run stops there;
3. ``lookaround-finetune`` (a child process) from the deployed weights, given the wall time left;
4. the candidate and the deployed weights on the same validation set (``--val``, a COCO directory: in the
   simulator its ground truth; on a robot a labelled set of its own home);
5. the gate: deploy only if the candidate's box AP50 beats the deployed one's by at least ``--margin`` and a
   paired bootstrap over the validation images puts the 5th percentile of the difference above 0;
6. deploy: the candidate into ``versions/<run>/`` (written, then renamed into place), ``previous`` → the old
   target, ``current`` → the new one (each an atomic rename of a symlink), then the node is told to reload
   (``--reload-command``, by default a SIGHUP through systemd);
7. the disk budget: the oldest datasets and versions go first; never ``current``'s or ``previous``'s.

Every run leaves ``runs/<run>.json`` (sessions, label counts, losses, both evaluations, the decision, wall
time) and prints one journal line. A lock file keeps runs apart; a run that dies (a crash, ``kill -9``)
leaves its work under ``work/``, which the next run deletes (so does a run that did not deploy: its
candidate stays there for a look until the next run starts); the deployed model is only ever replaced by the
final rename, so it stays loadable whatever moment the job died at. A wall-time budget stops the fine-tune
cleanly and keeps the deployed model.

Layout under ``--detector-dir`` (what ``lookaround-detect --weights <detector-dir>/current/detector.pt``
loads) and ``--state-dir``::

    detector/versions/<version>/detector.pt    detector/current -> versions/<v>   detector/previous -> ...
    nightly/runs/<run>.json   nightly/datasets/<run>/   nightly/used_sessions.json
    nightly/work/<run>/ (a run in progress)   nightly/lock
"""

import fcntl
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

WEIGHTS_NAME = "detector.pt"


@dataclass
class Args:
    """Arguments of the nightly job (every field is a ``--flag``)."""

    detector_dir: str = "/var/lib/lookaround/detector"
    """Versions of the detector and the current/previous symlinks."""
    state_dir: str = "/var/lib/lookaround/nightly"
    """Run records, datasets, the sessions used, the lock."""
    queue_dir: str = "/var/lib/lookaround/queue"
    """The daemon's frame queue."""
    val: str = "/var/lib/lookaround/val"
    """Validation set (COCO directory) both models are scored on."""
    lookaround_bin: str = "lookaround"
    """The lookaround binary (queue verify/list, reconcile)."""
    config: str = ""
    """The daemon's configuration file, given to ``lookaround reconcile --config`` (its ``[map]`` must be the
    one the sessions were recorded with; its ``[reconcile]`` holds the label rules); '' = the defaults."""
    reload_command: str = "systemctl kill --signal=SIGHUP lookaround-detect.service"
    """Run after a swap or rollback so the node reloads ('' = none)."""
    method: str = "ours"
    """Fine-tune method (lookaround-finetune --method)."""
    epochs: float = 4.0
    batch_size: int = 16
    finetune_flags: str = ""
    """More lookaround-finetune flags as one shell-quoted string (e.g. "--lr 5e-4 --train-backbone false")."""
    seed: int = 0
    threads: int = 1
    """torch threads of the fine-tune and the evaluation."""
    max_sessions: int = 8
    """Use at most this many sessions (the newest)."""
    min_objects: int = 20
    """Fewer pseudo-labelled objects than this: no fine-tune."""
    margin: float = 0.005
    """The candidate's box AP50 must beat the deployed one's by this much (0.005 = half a point)."""
    bootstrap: int = 300
    """Paired bootstrap draws over the validation images (0 = the margin alone decides)."""
    budget_s: float = 4 * 3600.0
    """Wall time of the whole run; the fine-tune gets what is left after a reserve for the evaluation."""
    eval_reserve_s: float = 600.0
    """Wall time kept back from the fine-tune for evaluation and deployment."""
    disk_budget_mb: float = 4000.0
    """Datasets and versions together; the oldest go first, never current's or previous'."""


def utc_now() -> str:
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")


def atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def repoint(link: Path, target: Path) -> None:
    """``link`` -> ``target`` (relative), replacing any old link in one rename."""
    tmp = link.with_name(link.name + ".tmp")
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    tmp.symlink_to(os.path.relpath(target, link.parent))
    tmp.replace(link)


def deployed(detector_dir: Path, which: str = "current") -> Path | None:
    """The version directory ``which`` points at, if any."""
    link = detector_dir / which
    return link.resolve() if link.is_symlink() and link.resolve().is_dir() else None


def install_version(detector_dir: Path, version: str, weights: Path, record: dict) -> Path:
    """``weights`` as ``versions/<version>/detector.pt`` (copied into a temporary directory, synced, then
    renamed into place: a version directory exists only when complete)."""
    versions = detector_dir / "versions"
    versions.mkdir(parents=True, exist_ok=True)
    final = versions / version
    tmp = versions / f".{version}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    shutil.copyfile(weights, tmp / WEIGHTS_NAME)
    with open(tmp / WEIGHTS_NAME, "rb") as f:
        os.fsync(f.fileno())
    atomic_write(tmp / "version.json", json.dumps(record, indent=1))
    tmp.rename(final)
    return final


def swap(detector_dir: Path, new_version: Path) -> None:
    """previous -> the old current, current -> ``new_version``. Killed between the two renames, both links
    still name complete versions."""
    old = deployed(detector_dir)
    if old is not None:
        repoint(detector_dir / "previous", old)
    repoint(detector_dir / "current", new_version)


def reload_node(command: str) -> dict:
    if not command:
        return {"command": "", "returncode": None}
    done = subprocess.run(shlex.split(command), capture_output=True, text=True, timeout=60)
    return {"command": command, "returncode": done.returncode, "stderr": done.stderr[-500:]}


def dir_mb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file() and not f.is_symlink()) / 1e6


def prune(args: Args) -> list[str]:
    """Deletes the oldest datasets and versions until both fit ``--disk-budget-mb``; never what current or
    previous names."""
    detector_dir, state = Path(args.detector_dir), Path(args.state_dir)
    keep = {p for p in (deployed(detector_dir), deployed(detector_dir, "previous")) if p is not None}
    candidates = []
    for parent in (state / "datasets", detector_dir / "versions"):
        if parent.is_dir():
            candidates += [p for p in parent.iterdir() if p.is_dir() and not p.name.startswith(".")]
    sizes = {p: dir_mb(p) for p in candidates}
    total = sum(sizes.values())
    removed = []
    for p in sorted(candidates, key=lambda p: p.stat().st_mtime):
        if total <= args.disk_budget_mb:
            break
        if p.resolve() in keep:
            continue
        shutil.rmtree(p)
        total -= sizes[p]
        removed.append(str(p))
    return removed


def eligible_sessions(args: Args, used: set[str]) -> list[str]:
    listing = subprocess.run(
        [args.lookaround_bin, "queue", "list", "--dir", args.queue_dir, "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if listing.returncode != 0:
        raise RuntimeError(f"lookaround queue list failed: {listing.stderr.strip()[-500:]}")
    doc = json.loads(listing.stdout)
    sessions = doc["sessions"] if isinstance(doc, dict) else doc
    fresh = [
        s["session"]
        for s in sessions
        if s["session"] not in used
        and s.get("keyframes", 0) > 0
        and not any(f.get("state") == "part" for f in s.get("files", []))
    ]
    return sorted(fresh)[-args.max_sessions :] if args.max_sessions else sorted(fresh)


def evaluate_pair(args: Args, deployed_weights: Path, candidate: Path) -> dict:
    """Both detectors on --val, and the paired bootstrap of their box AP50."""
    import torch

    from lookaround_models.detector.data import DetectionDataset, load_coco
    from lookaround_models.detector.evaluate import coco_metrics, paired_bootstrap, predict
    from lookaround_models.detector.model import load_weights

    torch.set_num_threads(args.threads)
    root = Path(args.val)
    coco = load_coco(root)
    ids = [im["id"] for im in coco["images"]]
    out = {}
    results = {}
    for name, path in (("deployed", deployed_weights), ("candidate", candidate)):
        model, _, _ = load_weights(path)
        results[name], ms = predict(model, DetectionDataset(root, ids))
        m = coco_metrics(coco, results[name], ids)
        out[name] = {"box_ap50": m["box"]["ap50"], "mask_ap50": m["mask"]["ap50"], "ms_per_image": ms}
    out["bootstrap"] = paired_bootstrap(
        coco, results["deployed"], results["candidate"], ids, args.bootstrap, seed=args.seed
    )
    out["images"] = len(ids)
    return out


def gate(evaluation: dict, args: Args) -> tuple[bool, str]:
    b = evaluation["bootstrap"]
    if b["difference"] < args.margin:
        return False, (
            f"candidate box AP50 {100 * b['b']:.1f} vs deployed {100 * b['a']:.1f}: "
            f"not better by the margin {100 * args.margin:.1f}"
        )
    if args.bootstrap and b["p05"] <= 0:
        return False, (
            f"candidate +{100 * b['difference']:.1f} box AP50, but the bootstrap's 5th percentile is "
            f"{100 * b['p05']:.1f}: not reliably better"
        )
    return True, f"candidate box AP50 {100 * b['b']:.1f} vs deployed {100 * b['a']:.1f}: deployed"


def count_labels(labels: Path) -> dict:
    doc = json.loads((labels / "annotations.json").read_text())
    return {
        "images": len(doc["images"]),
        "objects": len(doc["annotations"]),
        "reconcile": doc.get("reconcile", {}),
    }


def run(args: Args) -> dict:
    state, detector_dir = Path(args.state_dir), Path(args.detector_dir)
    for d in (state / "runs", state / "datasets", state / "work"):
        d.mkdir(parents=True, exist_ok=True)
    lock = open(state / "lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SystemExit(f"lookaround-nightly: another run holds {state / 'lock'}") from None
    started = time.monotonic()
    run_id = utc_now()
    record: dict = {"run": run_id, "args": asdict(args), "decision": None, "steps": {}}

    def finish(decision: str, detail: str) -> dict:
        record["decision"], record["detail"] = decision, detail
        record["wall_s"] = round(time.monotonic() - started, 1)
        record["removed"] = prune(args)
        current = deployed(detector_dir)
        record["current"] = current.name if current else None
        atomic_write(state / "runs" / f"{run_id}.json", json.dumps(record, indent=1))
        print(f"lookaround-nightly {run_id}: {decision}: {detail} ({record['wall_s']:.0f} s)", flush=True)
        return record

    # What a run that died left behind.
    for leftover in (state / "work").iterdir():
        shutil.rmtree(leftover, ignore_errors=True)
    for leftover in (
        (detector_dir / "versions").glob(".*.tmp") if (detector_dir / "versions").is_dir() else []
    ):
        shutil.rmtree(leftover, ignore_errors=True)
    current = deployed(detector_dir)
    if current is None or not (current / WEIGHTS_NAME).is_file():
        return finish("error", f"{detector_dir / 'current'} names no deployed weights: nothing to start from")
    record["deployed_before"] = current.name
    work = state / "work" / run_id
    work.mkdir()

    verify = subprocess.run(
        [args.lookaround_bin, "queue", "verify", "--dir", args.queue_dir],
        capture_output=True,
        text=True,
        timeout=3600,
    )
    record["steps"]["verify"] = {"returncode": verify.returncode, "output": verify.stdout[-2000:]}

    used_path = state / "used_sessions.json"
    used = set(json.loads(used_path.read_text())) if used_path.exists() else set()
    sessions = eligible_sessions(args, used)
    record["sessions"] = sessions
    if not sessions:
        return finish("skipped", "no new complete sessions in the queue")
    labels = work / "labels"
    rec = subprocess.run(
        [args.lookaround_bin, "reconcile", "--queue", args.queue_dir, "--sessions", ",".join(sessions),
         "--out", str(labels), *(["--config", args.config] if args.config else [])],
        capture_output=True,
        text=True,
        timeout=3600,
    )  # fmt: skip
    record["steps"]["reconcile"] = {
        "returncode": rec.returncode,
        "output": rec.stdout[-2000:] + rec.stderr[-2000:],
    }
    # Exit 2: some sessions failed (listed in the dataset); the others are labelled.
    if rec.returncode not in (0, 2) or not (labels / "annotations.json").exists():
        return finish("error", f"lookaround reconcile failed (exit {rec.returncode})")
    counts = count_labels(labels)
    record["labels"] = counts
    if counts["objects"] < args.min_objects:
        return finish(
            "skipped", f"{counts['objects']} pseudo-labelled objects, fewer than {args.min_objects}"
        )

    left_s = args.budget_s - (time.monotonic() - started) - args.eval_reserve_s
    if left_s <= 0:
        return finish("budget", "no wall time left for a fine-tune")
    ft_dir = work / "finetune"
    cmd = [
        sys.executable, "-m", "lookaround_models.detector.finetune",
        "--weights", str(current / WEIGHTS_NAME), "--labels", str(labels), "--out-dir", str(ft_dir),
        "--method", args.method, "--epochs", str(args.epochs), "--batch-size", str(args.batch_size),
        "--seed", str(args.seed), "--threads", str(args.threads), "--max-wall-s", str(left_s),
        *shlex.split(args.finetune_flags),
    ]  # fmt: skip
    ft = subprocess.run(cmd, capture_output=True, text=True)
    progress = ft_dir / "progress.csv"
    record["steps"]["finetune"] = {
        "returncode": ft.returncode,
        "output": ft.stdout[-1500:] + ft.stderr[-1500:],
        "progress": progress.read_text().splitlines()[-1] if progress.exists() else None,
    }
    if ft.returncode == 3:
        return finish("budget", f"the fine-tune ran out of wall time ({left_s:.0f} s); deployed model kept")
    if ft.returncode != 0:
        return finish("error", f"lookaround-finetune failed (exit {ft.returncode}); deployed model kept")
    candidate = ft_dir / "finetuned.pt"

    evaluation = evaluate_pair(args, current / WEIGHTS_NAME, candidate)
    record["evaluation"] = evaluation
    better, why = gate(evaluation, args)
    if not better:
        return finish("kept", why)
    new = install_version(
        detector_dir,
        run_id,
        candidate,
        {"run": run_id, "from": current.name, "sessions": sessions, "evaluation": evaluation},
    )
    swap(detector_dir, new)
    shutil.move(str(labels), str(state / "datasets" / run_id))
    atomic_write(used_path, json.dumps(sorted(used | set(sessions))))
    record["reload"] = reload_node(args.reload_command)
    shutil.rmtree(work, ignore_errors=True)  # the candidate is in versions/ now
    return finish("deployed", why)


def rollback(args: Args) -> None:
    detector_dir = Path(args.detector_dir)
    current, previous = deployed(detector_dir), deployed(detector_dir, "previous")
    if previous is None:
        raise SystemExit(f"lookaround-nightly: {detector_dir / 'previous'} names no version to roll back to")
    repoint(detector_dir / "current", previous)
    if current is not None:
        repoint(detector_dir / "previous", current)
    print(f"lookaround-nightly: current -> {previous.name} (was {current.name if current else None})")
    print(json.dumps(reload_node(args.reload_command)))


def status(args: Args) -> None:
    detector_dir, state = Path(args.detector_dir), Path(args.state_dir)
    for which in ("current", "previous"):
        v = deployed(detector_dir, which)
        print(f"{which}: {v.name if v else '-'}")
    runs = sorted((state / "runs").glob("*.json"))[-5:] if (state / "runs").is_dir() else []
    for r in runs:
        doc = json.loads(r.read_text())
        print(f"{doc['run']}: {doc['decision']}: {doc.get('detail', '')}")


def main(argv: list[str] | None = None) -> None:
    from lookaround_models.cli import dataclass_parser

    argv = list(sys.argv[1:] if argv is None else argv)
    verb = argv.pop(0) if argv and not argv[0].startswith("-") else "run"
    actions = {"run": run, "rollback": rollback, "status": status}
    if verb not in actions:
        raise SystemExit(f"lookaround-nightly {verb}: expected one of {', '.join(actions)}")
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    result = actions[verb](args)
    if verb == "run" and result["decision"] == "error":
        sys.exit(1)


if __name__ == "__main__":
    main()
