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
import pyrealsense2 as rs

W, H = 640, 480
URL = "udpm://239.255.76.67:7690?ttl=0&recv_buf_size=16777216"


def record(path: Path, frames: int) -> None:
    device = rs.software_device()
    sensors, profiles = {}, {}
    for name, stream, fmt, bpp, uid in (
        ("Depth", rs.stream.depth, rs.format.z16, 2, 0),
        ("Color", rs.stream.color, rs.format.rgb8, 3, 1),
    ):
        intr = rs.intrinsics()
        intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = W, H, 390.0, 390.0, 319.5, 239.5
        intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = (
            stream,
            0,
            uid,
            W,
            H,
            30,
            bpp,
            fmt,
        )
        vs.intrinsics = intr
        sensors[name] = device.add_sensor(name)
        profiles[name] = sensors[name].add_video_stream(vs)
    sensors["Depth"].add_read_only_option(rs.option.depth_units, 0.001)
    ext = rs.extrinsics()
    ext.rotation, ext.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0.015, 0, 0]  # a D4xx-like 15 mm baseline
    profiles["Depth"].register_extrinsics_to(profiles["Color"], ext)
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue(100)
    for name in sensors:
        sensors[name].open(profiles[name])
        sensors[name].start(queue)
    rng = np.random.default_rng(0)
    images = [
        (rng.integers(500, 4000, (H, W), dtype=np.uint16), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        for _ in range(4)
    ]
    started = time.monotonic()
    for k in range(frames):
        depth, color = images[k % len(images)]
        for name, pixels, bpp in (("Depth", depth, 2), ("Color", color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pixels, W * bpp, bpp
            f.timestamp, f.domain, f.frame_number = k * 1000 / 30, rs.timestamp_domain.hardware_clock, k
            f.profile = profiles[name].as_video_stream_profile()
            sensors[name].on_video_frame(f)
        time.sleep(max(0.0, started + (k + 1) / 30 - time.monotonic()))  # recorded at the stamps' pace
    for s in sensors.values():
        s.stop()
        s.close()
    del recorder


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=90)
    n = ap.parse_args().frames
    types = lookaround_lcm_types.load()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.db3"
        record(path, n)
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
