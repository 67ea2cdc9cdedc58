"""A RealSense recording of frames given as arrays, written through pyrealsense2's software device and
recorder: what `lookaround-realsense --file` plays, for its test and its benchmark, with no camera."""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyrealsense2 as rs


def record(
    path: Path,
    frames: Iterable[tuple[np.ndarray, np.ndarray]],
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    fps: int = 30,
    depth_units_m: float = 0.001,
    depth_to_color_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> None:
    """Writes each ``(depth, color)`` pair (``uint16`` HxW, ``uint8`` HxWx3) to the recording ``path`` (a
    ``.db3``), stamped ``k / fps`` on the device's hardware clock and recorded at that pace. Depth and colour
    share the intrinsics; ``depth_to_color_m`` is the depth-to-colour translation (zero: registered)."""
    frames = iter(frames)
    first = next(frames)
    h, w = first[0].shape
    device = rs.software_device()
    sensors, profiles = {}, {}
    for name, stream, fmt, bpp, uid in (
        ("Depth", rs.stream.depth, rs.format.z16, 2, 0),
        ("Color", rs.stream.color, rs.format.rgb8, 3, 1),
    ):
        intr = rs.intrinsics()
        intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = w, h, fx, fy, cx, cy
        intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.fps, vs.bpp, vs.fmt = stream, 0, uid, fps, bpp, fmt
        vs.width, vs.height, vs.intrinsics = w, h, intr
        sensors[name] = device.add_sensor(name)
        profiles[name] = sensors[name].add_video_stream(vs)
    sensors["Depth"].add_read_only_option(rs.option.depth_units, depth_units_m)
    ext = rs.extrinsics()
    ext.rotation, ext.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], list(depth_to_color_m)
    profiles["Depth"].register_extrinsics_to(profiles["Color"], ext)
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue(100)
    for name in sensors:
        sensors[name].open(profiles[name])
        sensors[name].start(queue)
    started = time.monotonic()
    for k, (depth, color) in enumerate([first, *frames]):
        for name, pixels, bpp in (("Depth", depth, 2), ("Color", color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pixels, w * bpp, bpp
            f.timestamp, f.domain, f.frame_number = k * 1000 / fps, rs.timestamp_domain.hardware_clock, k
            f.profile = profiles[name].as_video_stream_profile()
            sensors[name].on_video_frame(f)
        time.sleep(max(0.0, started + (k + 1) / fps - time.monotonic()))  # recorded at the stamps' pace
    for s in sensors.values():
        s.stop()
        s.close()
    del recorder  # the recording is complete once the recorder is gone
