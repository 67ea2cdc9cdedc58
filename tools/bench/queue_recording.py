"""Recording cost, measured: `lookaround demo` (simulator + daemon in lockstep, release build) pinned to one
core, with and without `--record`, keyframing every frame (no motion or rate threshold) so the queue writes
every 640x480 RGB-D frame. Runs alternate; prints MB/s written, the compression ratio and the daemon's frame
latencies (fuse, arrival to fused) side by side.

    cargo build --release -p lookaround && .venv/bin/python tools/bench/queue_recording.py
"""

import argparse
import json
import statistics
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
CONFIG = """\
[queue]
[queue.keyframe]
travelled_m = 0.0
turned_deg = 0.0
max_rate_hz = 1000.0
"""


def run(binary, steps, core, record, out):
    cmd = [
        "taskset",
        "-c",
        str(core),
        str(binary),
        "demo",
        "--steps",
        str(steps),
        "--carrier",
        "memq",
        "--out-dir",
        str(out),
    ]
    if record:
        config = out.parent / "record.toml"
        config.write_text(CONFIG)
        cmd += ["--record", "--config", str(config)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads((out / "summary.json").read_text())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--binary", default=ROOT / "target" / "release" / "lookaround")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--core", type=int, default=1)
    args = parser.parse_args()
    rows = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            for record in (False, True):
                rows[record].append(
                    run(args.binary, args.steps, args.core, record, Path(tmp) / f"{i}-{record}")
                )

    def med(record, key, p):
        return statistics.median(r[key][p] for r in rows[record])

    print(f"{args.steps} steps x {args.repeats} runs each, pinned to core {args.core}; medians over runs")
    print("| | fuse p50 | fuse p99 | arrival→fused p50 | arrival→fused p99 | steps/s |")
    print("|---|---|---|---|---|---|")
    for record in (False, True):
        sps = statistics.median(r["frames_fused"] / r["seconds"] for r in rows[record])
        print(
            f"| {'recording' if record else 'not recording'} | {med(record, 'fuse_ms', 'p50'):.2f} ms | "
            f"{med(record, 'fuse_ms', 'p99'):.2f} ms | {med(record, 'arrival_to_fused_ms', 'p50'):.2f} ms | "
            f"{med(record, 'arrival_to_fused_ms', 'p99'):.2f} ms | {sps:.1f} |"
        )
    q = [r["queue"] for r in rows[True]]
    mb_s = statistics.median(
        x["bytes_written"] / 1e6 / r["seconds"] for x, r in zip(q, rows[True], strict=True)
    )
    ratio = statistics.median(x["message_bytes"] / max(1, x["bytes_written"]) for x in q)
    kept = statistics.median(x["keyframes"] for x in q)
    dropped = statistics.median(x["keyframes_dropped_busy"] for x in q)
    print(
        f"recording: {kept:.0f} keyframes kept, {dropped:.0f} dropped while the writer was busy; "
        f"{mb_s:.2f} MB/s written to disk; compression {ratio:.1f}x (LCM bytes / bytes on disk)"
    )


if __name__ == "__main__":
    main()
