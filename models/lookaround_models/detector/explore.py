"""Exploration sessions with the learned detector in the loop: what the robot's frame queue holds by morning.

    python -m lookaround_models.detector.explore --weights models/detector/offtheshelf.pt \\
        --split train --domain B --homes 5 --out-dir out/explore/train-B-frontier
    python -m lookaround_models.detector.explore --policy onnx \\
        --model models/policies/lookaround-entropy.onnx ...

Per home, three real programs on a private loopback multicast group, as on a robot: ``lookaround-detect``
(the weights given, detections from the RGB-D it receives), ``lookaround run`` (the daemon: the map fused
from those detections, goals from ``--policy``, keyframes and map snapshots into its frame queue) and
``lookaround sim --walk goals`` (the simulated robot in the home's appearance domain, following the goals,
publishing RGB-D and odometry; its own synthetic detections go to a channel nobody reads). Stopping the
daemon (SIGTERM) closes the session with its session-end map snapshot.

Under ``--out-dir``: ``queue/`` (the daemon's frame queue, one session per home), ``truth/<seed>/`` (the
simulator's per-frame instance ids and what is in view: the pseudo-labels' quality can be measured against
it), ``logs/<seed>/`` and ``sessions.json`` (per session: home seed, domain, policy, weights, keyframes, wall
time). Homes already in ``sessions.json`` are not run again, so an interrupted run resumes.

The simulator runs at ``--rate-hz`` steps per second of wall time: the node takes ~0.2-0.5 s per 320x240
frame on one core and the daemon pairs a frame with its detections within ``[sync] deadline_ns`` (raised
here to 5 s), so a rate the node cannot follow costs frames, not correctness (frames it skipped are counted
``dropped_behind`` by the node and dropped by the daemon's synchroniser).
"""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.dataset import SPLIT_BASE, _wait_for_status, sim_config, write_toml
from lookaround_models.gym_env import find_binary


@dataclass
class Args:
    """Arguments of one set of exploration sessions (every field is a ``--flag``)."""

    weights: str = "models/detector/offtheshelf.pt"
    """Detector weights the node runs."""
    split: str = "train"
    """Which homes: train, val or test."""
    domain: str = "B"
    """Appearance domain: A or B (models/detector_<domain>.toml)."""
    homes: int = 5
    """Number of homes."""
    first_home: int = 0
    """Index of the first home in the split (home i is seed SPLIT_BASE + first_home + i)."""
    steps: int = 300
    """Simulator steps per home (paper: 300)."""
    rate_hz: float = 2.0
    """Simulator steps per second of wall time."""
    policy: str = "frontier"
    """The daemon's policy: frontier, random or onnx (then --model)."""
    model: str = ""
    """ONNX policy for --policy onnx."""
    node_threads: int = 1
    """torch threads of the detector node."""
    score_threshold: float = 0.5
    """The node's score threshold (paper: 0.5 while exploring)."""
    port: int = 7950
    """UDP port of the private loopback group."""
    out_dir: str = "out/explore/train-B-frontier"
    """Where queue/, truth/, logs/ and sessions.json go."""


def _stop(child: subprocess.Popen, sig: int = signal.SIGTERM, wait_s: float = 30.0) -> int:
    if child.poll() is None:
        child.send_signal(sig)
        try:
            child.wait(wait_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    return child.returncode


def _session_names(queue: Path) -> set[str]:
    return {p.name.rsplit("-", 1)[0] for p in queue.glob("session-*.mcap*")}


def explore_home(seed: int, args: Args, out: Path, binary: Path) -> dict:
    url = f"udpm://239.255.76.67:{args.port}?ttl=0&recv_buf_size=16777216"
    logs = out / "logs" / str(seed)
    logs.mkdir(parents=True, exist_ok=True)
    queue = out / "queue"
    queue.mkdir(parents=True, exist_ok=True)
    sim_toml, run_toml = logs / "sim.toml", logs / "run.toml"
    sim = sim_config(args.domain, url)
    sim["ports"] = {"detections": {"carrier": "lcm", "channel": "LOOKAROUND_SIM_DETECTIONS"}}
    write_toml(sim, sim_toml)
    # The daemon sees what the simulator's camera sees (same config), plus its queue and a patient sync.
    run = {
        **sim_config(args.domain, url),
        "sync": {"deadline_ns": 5_000_000_000},
        "queue": {"dir": str(queue)},
    }
    if args.policy == "onnx":
        run["daemon"] = {"model_path": str(Path(args.model).resolve())}
    write_toml(run, run_toml)
    run_cmd = [str(binary), "run", "--config", str(run_toml), "--policy", args.policy]
    before = _session_names(queue)
    t0 = time.monotonic()
    node_log, daemon_log = open(logs / "node.log", "w"), open(logs / "daemon.log", "w")
    node = subprocess.Popen(
        [sys.executable, "-m", "lookaround_models.detector.node", "--weights", args.weights, "--url", url,
         "--threads", str(args.node_threads), "--score-threshold", str(args.score_threshold)],
        stdout=node_log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    daemon = subprocess.Popen(run_cmd, stdout=daemon_log, stderr=subprocess.STDOUT)
    try:
        _wait_for_status(url, "LOOKAROUND_STATUS", 60.0, daemon)
        _wait_for_status(url, "LOOKAROUND_DETECTOR_STATUS", 600.0, node)  # torch's import is slow under load
        sim_cmd = [str(binary), "sim", "--config", str(sim_toml), "--scene-seed", str(seed)]
        sim_cmd += ["--steps", str(args.steps), "--walk", "goals", "--rate-hz", str(args.rate_hz)]
        sim_cmd += ["--truth-dir", str(out / "truth" / str(seed))]
        subprocess.run(sim_cmd, check=True, stdout=subprocess.DEVNULL, stderr=open(logs / "sim.log", "w"))
        time.sleep(2.0)  # the node's last detections are still in flight
    finally:
        daemon_rc = _stop(daemon)
        _stop(node)
    new = sorted(_session_names(queue) - before)
    if len(new) != 1:
        raise RuntimeError(f"home {seed}: expected one new session in {queue}, found {new} (see {logs})")
    return {
        "session": new[0],
        "seed": seed,
        "split": args.split,
        "domain": args.domain,
        "policy": args.policy,
        "model": args.model,
        "weights": args.weights,
        "steps": args.steps,
        "daemon_exit": daemon_rc,
        "wall_s": round(time.monotonic() - t0, 1),
    }


def explore(args: Args) -> Path:
    if args.split not in SPLIT_BASE:
        raise SystemExit(f"--split {args.split!r}: expected one of {sorted(SPLIT_BASE)}")
    if args.policy == "onnx" and not args.model:
        raise SystemExit("--policy onnx needs --model")
    if not Path(args.weights).is_file():
        raise SystemExit(f"--weights {args.weights}: no such file")
    binary = find_binary()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / "sessions.json"
    done = json.loads(manifest.read_text()) if manifest.exists() else {"args": asdict(args), "sessions": []}
    seeds_done = {s["seed"] for s in done["sessions"]}
    for i in range(args.homes):
        seed = SPLIT_BASE[args.split] + args.first_home + i
        if seed in seeds_done:
            continue
        info = explore_home(seed, args, out, binary)
        done["sessions"].append(info)
        tmp = manifest.with_suffix(".tmp")
        tmp.write_text(json.dumps(done, indent=1))
        os.replace(tmp, manifest)
        print(f"explore: home {seed}: session {info['session']} in {info['wall_s']:.0f} s", flush=True)
    return out


def main(argv: list[str] | None = None) -> None:
    explore(Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv))))


if __name__ == "__main__":
    main()
