"""Two builds of `lookaround demo` side by side on the same scenes: the daemon's latencies of each, and
whether they explored alike (the same goals, explored map and objects, to the byte).

For a speed change that must not change behaviour (issue 18): build the old binary, copy it aside, build the
new one, then

    python tools/bench/demo_vs.py --a /tmp/lookaround-old --b target/release/lookaround --runs 3

Runs alternate a, b, a, b … so both see the same machine load; the figures printed are the median over the
runs of each latency's p50 and p99 (and the largest p99). The demo runs in lockstep over `memq` (simulator
and daemon in one process, no frame lost to scheduling), so two builds that decide alike explore alike.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

# (label, demo arguments): the demo's default home and the largest of the first 30 test homes (7 rooms).
SCENES = [
    ("test scene 0, 300 steps", ["--test-scene", "0", "--steps", "300"]),
    ("test scene 1 (7 rooms), 1000 steps", ["--test-scene", "1", "--steps", "1000"]),
]
LATENCIES = ["replan_ms", "fuse_ms", "arrival_to_fused_ms"]
SAME = ["goals", "explored_m2", "objects_in_map", "targets_found", "replans", "goals_reached"]


def run(binary: str, args: list[str], out: Path) -> dict:
    subprocess.run(
        [binary, "demo", "--carrier", "memq", "--out-dir", str(out), *args],
        check=True,
        capture_output=True,
        timeout=600,
    )
    summary = json.loads((out / "summary.json").read_text())
    summary["_files"] = {
        name: (out / "snapshot" / name).read_bytes() for name in ("explored.npy", "objects.json")
    }
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--a", required=True, help="the reference binary")
    parser.add_argument("--b", required=True, help="the binary measured against it")
    parser.add_argument("--runs", type=int, default=3, help="runs of each binary per scene")
    args = parser.parse_args()
    differ = False
    with tempfile.TemporaryDirectory() as tmp:
        for label, demo_args in SCENES:
            runs: dict[str, list[dict]] = {"a": [], "b": []}
            for i in range(args.runs):
                for key in ("a", "b"):
                    binary = getattr(args, key)
                    runs[key].append(run(binary, demo_args, Path(tmp) / f"{key}{i}"))
            print(f"{label}:")
            for key in ("a", "b"):
                figures = []
                for name in LATENCIES:
                    p50 = statistics.median(r[name]["p50"] for r in runs[key])
                    p99 = statistics.median(r[name]["p99"] for r in runs[key])
                    worst = max(r[name]["p99"] for r in runs[key])
                    figures.append(f"{name[:-3]} p50 {p50:.1f} / p99 {p99:.1f} (worst {worst:.1f}) ms")
                rate = statistics.median(r["steps"] / r["seconds"] for r in runs[key])
                figures.append(f"{rate:.1f} steps/s")
                print(f"  {key} {getattr(args, key)}: " + "; ".join(figures))
            a, b = runs["a"][0], runs["b"][0]
            diffs = [k for k in SAME if a[k] != b[k]]
            diffs += [f for f in a["_files"] if a["_files"][f] != b["_files"][f]]
            print(
                f"  same exploration: {'yes' if not diffs else 'NO, differs in ' + ', '.join(diffs)} "
                f"(explored {a['explored_m2']:.1f} / {b['explored_m2']:.1f} m², objects "
                f"{a['objects_in_map']} / {b['objects_in_map']}, replans {a['replans']} / {b['replans']})"
            )
            differ |= bool(diffs)
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
