"""`lookaround-realsense` at 640x480 and 30 fps from a recording made here with pyrealsense2's software
device: the driver's own `publish` stage (frame set out of librealsense → rgbd_frame_t on the wire), and
frame arrival at an LCM receiver against the frame's own stamp (host clock, the recording's spacing mapped
onto it).

    .venv/bin/python tools/bench/realsense_latency.py [--frames 90]
"""

import argparse
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import lcm
import lookaround_lcm_types
import numpy as np
from lookaround_drivers.realsense_recording import record

W, H = 640, 480
URL = "udpm://239.255.76.67:7690?ttl=0&recv_buf_size=16777216"


def _record(path: Path, frames: int) -> None:
    rng = np.random.default_rng(0)
    images = [
        (rng.integers(500, 4000, (H, W), dtype=np.uint16), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        for _ in range(4)
    ]
    # A D4xx-like 15 mm depth-to-colour baseline, so the driver runs rs.align.
    record(
        path,
        (images[k % 4] for k in range(frames)),
        fx=390.0,
        fy=390.0,
        cx=319.5,
        cy=239.5,
        depth_to_color_m=(0.015, 0.0, 0.0),
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=90)
    n = ap.parse_args().frames
    types = lookaround_lcm_types.load()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.db3"
        _record(path, n)
        lc = lcm.LCM(URL)
        arrivals, statuses = [], []
        lc.subscribe(
            "LOOKAROUND_RGBD", lambda _c, d: arrivals.append((time.time_ns(), types.rgbd_frame_t.decode(d)))
        )
        lc.subscribe("LOOKAROUND_REALSENSE_STATUS", lambda _c, d: statuses.append(types.status_t.decode(d)))
        driver = subprocess.Popen(
            [str(Path(sys.executable).parent / "lookaround-realsense"), "--file", str(path), "--url", URL],
            stderr=subprocess.PIPE,
            text=True,
        )
        while driver.poll() is None:
            if select.select([lc.fileno()], [], [], 0.05)[0]:
                lc.handle()
        for _ in range(10):
            if select.select([lc.fileno()], [], [], 0.05)[0]:
                lc.handle()
        err = driver.stderr.read()
    stage = [s.stages[0] for s in statuses if s.stages and s.stages[0].samples]
    delays_ms = sorted((t - m.stamp_ns) / 1e6 for t, m in arrivals[1:])
    print(err.strip().splitlines()[0])
    p50 = statistics.median(s.p50_ns for s in stage) / 1e6
    p99 = max(s.p99_ns for s in stage) / 1e6
    d50, d99 = delays_ms[len(delays_ms) // 2], delays_ms[int(len(delays_ms) * 0.99)]
    print(
        f"{len(arrivals)} of {n} 640x480 frames published; driver's publish stage p50 {p50:.1f} ms, "
        f"worst p99 {p99:.1f} ms; stamp to receiver p50 {d50:.1f} ms, p99 {d99:.1f} ms"
    )


if __name__ == "__main__":
    main()
