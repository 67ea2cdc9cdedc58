"""``lookaround-realsense``: an Intel RealSense camera, or a recording of one, published as
``LOOKAROUND_RGBD`` exactly as the simulator publishes it.

Source: the attached device (``[camera] serial``, empty for the first one) streaming depth (z16) and colour
(rgb8) at ``width`` x ``height`` and ``fps``, or a recording (``--file``: the rosbag2 ``.db3`` that
pyrealsense2 2.59 records, or a ``.bag`` of older versions) played at its recorded pace. Depth is aligned to
the colour image (``rs.align``), so one set of intrinsics, the colour stream's as the device reports them
(distortion model and coefficients included), describes both (depth whose stream already has the colour
camera's intrinsics and an identity extrinsic to it is used as it is: ``rs.align`` would only leave holes
where its rounding skips pixels); the depth scale is the depth sensor's own (``get_depth_scale``). The
camera's pose on the base is ``[extrinsics]`` (base_from_camera of the optical frame: x right, y down, z
forward).

Clock: librealsense stamps each frame in one of three domains (``get_frame_timestamp_domain``):
``global_time`` is the device's clock already mapped to the host's by librealsense, used as it is;
``system_time`` is the host's time of arrival, used as it is; ``hardware_clock`` is the device's own clock,
mapped with one offset, the host time minus the frame's time at the first frame (so the stamps keep the
device's spacing; the offset holds the first frame's transport latency). A recording's frames are mapped the
same way as ``hardware_clock`` whatever their domain (they are from another day).

Frames it cannot keep up with: on a device each sensor keeps one frame (``frames_queue_size`` 1), so a slow
consumer drops the older ones there; each gap in the colour frame numbers is counted as ``dropped_upstream``.
A frame set comes again each time either stream's frame arrives: each colour frame is published once, with the
depth of its own moment (within half a frame period; a set pairing it with another moment's depth is skipped
and counted as ``unpaired``). What it publishes is numbered ``sequence`` 0, 1, 2, … in capture order. Status:
``status_t`` on ``[status] channel`` (frames in, published, dropped upstream, the ``publish`` stage's latency
from frame arrival to the message sent).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from lookaround_drivers.config import ConfigError, check_channel, load_sections

REPO = Path(__file__).resolve().parents[3]
DEFAULT_CONFIG = REPO / "config" / "realsense.toml"
DISTORTION_NAMES = {
    "none": "none",
    "brown_conrady": "brown_conrady",
    "inverse_brown_conrady": "inverse_brown_conrady",
    "modified_brown_conrady": "brown_conrady",  # RealSense's own variant of the same five coefficients
    "kannala_brandt4": "kannala_brandt4",
}


@dataclasses.dataclass(frozen=True)
class CameraSection:
    serial: str = ""
    width: int = 640
    height: int = 480
    fps: int = 30


@dataclasses.dataclass(frozen=True)
class ExtrinsicsSection:
    translation_m: list = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.88])
    rotation_xyzw: list = dataclasses.field(default_factory=lambda: [-0.5, 0.5, -0.5, 0.5])


@dataclasses.dataclass(frozen=True)
class LcmSection:
    url: str = ""
    channel: str = "LOOKAROUND_RGBD"
    frame_id: str = "camera_color_optical_frame"
    base_frame_id: str = "base_link"


@dataclasses.dataclass(frozen=True)
class StatusSection:
    channel: str = "LOOKAROUND_REALSENSE_STATUS"
    period_s: float = 1.0


SECTIONS = {
    "camera": CameraSection,
    "extrinsics": ExtrinsicsSection,
    "lcm": LcmSection,
    "status": StatusSection,
}


@dataclasses.dataclass(frozen=True)
class Config:
    """The driver's file (``config/realsense.toml`` documents every key)."""

    camera: CameraSection = dataclasses.field(default_factory=CameraSection)
    extrinsics: ExtrinsicsSection = dataclasses.field(default_factory=ExtrinsicsSection)
    lcm: LcmSection = dataclasses.field(default_factory=LcmSection)
    status: StatusSection = dataclasses.field(default_factory=StatusSection)

    @staticmethod
    def load(path: Path | None) -> Config:
        config = Config(**load_sections(path, SECTIONS))
        c = config.camera
        for key, value in (("width", c.width), ("height", c.height), ("fps", c.fps)):
            if value <= 0:
                raise ConfigError(f"camera.{key} = {value}: expected a positive integer")
        t, q = config.extrinsics.translation_m, config.extrinsics.rotation_xyzw
        if len(t) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in t):
            raise ConfigError(f"extrinsics.translation_m = {t!r}: expected [x, y, z], metres")
        if len(q) != 4 or abs(math.hypot(*q) - 1) > 1e-6:
            raise ConfigError(f"extrinsics.rotation_xyzw = {q!r}: expected a unit quaternion [x, y, z, w]")
        check_channel(config.lcm.channel)
        check_channel(config.status.channel)
        if not (math.isfinite(config.status.period_s) and config.status.period_s > 0):
            raise ConfigError(f"status.period_s = {config.status.period_s}: expected a number above 0")
        return config


class Clock:
    """A frame's timestamp (milliseconds, in its domain) → nanoseconds on the host clock (module doc)."""

    def __init__(self, recording: bool):
        self.recording = recording
        self.offset_ns: int | None = None

    def host_ns(self, timestamp_ms: float, domain: str) -> int:
        frame_ns = round(timestamp_ms * 1e6)
        if not self.recording and domain in ("global_time", "system_time"):
            return frame_ns
        if self.offset_ns is None:
            self.offset_ns = time.time_ns() - frame_ns
        return frame_ns + self.offset_ns


class Publisher:
    """Aligned frame sets in, ``rgbd_frame_t`` out, and the counters."""

    def __init__(self, config: Config, lc, types, depth_scale_m: float, recording: bool):
        self.config, self.lc, self.types = config, lc, types
        self.depth_scale_m = depth_scale_m
        self.clock = Clock(recording)
        self.sequence = 0
        self.last_number: int | None = None
        self.counters = {
            "frames_in": 0,
            "published": 0,
            "dropped_upstream": 0,
            "unpaired": 0,
            "publish_errors": 0,
        }
        self.latencies_ns: list[int] = []

    def take(self, color, depth, arrived_ns: int) -> None:
        """One aligned pair (pyrealsense2 ``video_frame``s of the same size)."""
        number = color.get_frame_number()
        if number == self.last_number:
            return  # the syncer sends a set again when the other stream's frame arrives: seen already
        # A set whose depth is not of the colour frame's moment (the syncer pairs with the newest frame of
        # the other stream) waits for the set that pairs them.
        half_period_ms = 500.0 / max(1, color.profile.fps())
        if abs(depth.get_timestamp() - color.get_timestamp()) > half_period_ms:
            self.counters["unpaired"] += 1
            return
        self.counters["frames_in"] += 1
        if self.last_number is not None and number > self.last_number + 1:
            self.counters["dropped_upstream"] += number - self.last_number - 1
        self.last_number = number
        t = self.types
        m = t.rgbd_frame_t()
        m.stamp_ns = self.clock.host_ns(color.get_timestamp(), color.get_frame_timestamp_domain().name)
        m.sequence = self.sequence
        m.frame_id = self.config.lcm.frame_id
        intr = color.profile.as_video_stream_profile().get_intrinsics()
        m.width, m.height = intr.width, intr.height
        m.fx_px, m.fy_px, m.cx_px, m.cy_px = intr.fx, intr.fy, intr.ppx, intr.ppy
        model = DISTORTION_NAMES.get(intr.model.name, intr.model.name)
        coeffs = [float(v) for v in intr.coeffs]
        if model == "none" or not any(coeffs):
            model, coeffs = "none", []
        m.distortion_model, m.distortion, m.num_distortion = model, coeffs, len(coeffs)
        m.depth_scale_m = self.depth_scale_m
        m.base_frame_id = self.config.lcm.base_frame_id
        m.base_from_camera = t.pose3_t()
        m.base_from_camera.position_m = [float(v) for v in self.config.extrinsics.translation_m]
        m.base_from_camera.orientation_xyzw = [float(v) for v in self.config.extrinsics.rotation_xyzw]
        rgb = np.asanyarray(color.get_data())
        z16 = np.asanyarray(depth.get_data())
        if rgb.shape != (intr.height, intr.width, 3) or z16.shape != (intr.height, intr.width):
            raise ValueError(
                f"colour {rgb.shape} and depth {z16.shape} are not one {intr.width}x{intr.height} pair"
            )
        m.color_rgb8 = rgb.tobytes()
        m.color_size = len(m.color_rgb8)
        m.depth_z16 = z16.astype("<u2", copy=False).tobytes()
        m.depth_size = len(m.depth_z16)
        try:
            self.lc.publish(self.config.lcm.channel, m.encode())
        except OSError:
            self.counters["publish_errors"] += 1
            return
        self.sequence += 1
        self.counters["published"] += 1
        self.latencies_ns.append(time.monotonic_ns() - arrived_ns)

    def status(self) -> None:
        t = self.types
        s = t.status_t()
        s.stamp_ns = time.time_ns()
        problems = [f"{k} {v}" for k, v in self.counters.items() if k in ("publish_errors",) and v]
        s.health = s.HEALTH_DEGRADED if problems else s.HEALTH_OK
        s.health_detail = "; ".join(problems) or "ok"
        s.frames_fused = self.counters["published"]
        s.frames_dropped = self.counters["dropped_upstream"]
        s.counters = []
        for name, value in self.counters.items():
            c = t.counter_t()
            c.name, c.value = name, int(value)
            s.counters.append(c)
        s.num_counters = len(s.counters)
        lat = t.stage_latency_t()
        lat.name = "publish"
        if self.latencies_ns:
            ordered = sorted(self.latencies_ns)
            lat.p50_ns = ordered[len(ordered) // 2]
            lat.p99_ns = ordered[min(len(ordered) - 1, len(ordered) * 99 // 100)]
        lat.samples = len(self.latencies_ns)
        s.stages, s.num_stages = [lat], 1
        self.latencies_ns = []
        try:
            self.lc.publish(self.config.status.channel, s.encode())
        except OSError:
            self.counters["publish_errors"] += 1


def run(args: argparse.Namespace) -> int:
    import lcm
    import lookaround_lcm_types
    import pyrealsense2 as rs

    config = Config.load(args.config)
    url = args.url if args.url is not None else (config.lcm.url or os.environ.get("LCM_DEFAULT_URL", ""))
    lc = lcm.LCM(url) if url else lcm.LCM()
    pipeline, rs_config = rs.pipeline(), rs.config()
    if args.file:
        if not args.file.exists():
            raise OSError(f"{args.file}: no such recording")
        rs_config.enable_device_from_file(str(args.file), repeat_playback=False)
    else:
        c = config.camera
        if c.serial:
            rs_config.enable_device(c.serial)
        rs_config.enable_stream(rs.stream.depth, c.width, c.height, rs.format.z16, c.fps)
        rs_config.enable_stream(rs.stream.color, c.width, c.height, rs.format.rgb8, c.fps)
    profile = pipeline.start(rs_config)
    device = profile.get_device()
    playback = device.as_playback() if args.file else None
    if playback:
        playback.pause()  # a recording plays in real time from the start: hold it until the loop runs
    if not args.file:
        # Keep only the newest frame per stream: a consumer that falls behind drops the older ones there.
        for sensor in device.query_sensors():
            if sensor.supports(rs.option.frames_queue_size):
                sensor.set_option(rs.option.frames_queue_size, 1)
    depth_scale = device.first_depth_sensor().get_depth_scale()
    if args.file:
        source = f"the recording {args.file}, at its recorded pace"
    else:
        name = device.get_info(rs.camera_info.name)
        serial = device.get_info(rs.camera_info.serial_number)
        firmware = device.get_info(rs.camera_info.firmware_version)
        source = f"{name} serial {serial} firmware {firmware}"
    registered = _registered(profile, rs)
    print(
        f"lookaround-realsense: {source}; depth "
        f"{'registered to colour already' if registered else 'aligned to colour'}, "
        f"depth scale {depth_scale} m, "
        f"on {config.lcm.channel}",
        file=sys.stderr,
    )
    publisher = Publisher(config, lc, lookaround_lcm_types.load(), depth_scale, recording=bool(args.file))
    # Depth already in the colour camera's frame (same intrinsics, identity extrinsics) is used as it is:
    # rs.align would only leave holes where its rounding skips a pixel.
    align = None if registered else rs.align(rs.stream.color)
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    period = config.status.period_s
    next_status = time.monotonic() + period
    if playback:
        playback.resume()
    try:
        while not stopping:
            ok, frames = pipeline.try_wait_for_frames(int(min(period, 1.0) * 1000))
            if ok:
                arrived = time.monotonic_ns()
                aligned = align.process(frames) if align else frames
                color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
                if color and depth:
                    publisher.take(color, depth, arrived)
            elif args.file:
                break  # the recording has ended
            if time.monotonic() >= next_status:
                publisher.status()
                next_status = time.monotonic() + period
        publisher.status()
    finally:
        pipeline.stop()
    c = publisher.counters
    print(
        f"lookaround-realsense: stopped; {c['frames_in']} frames in, {c['published']} published, "
        f"{c['dropped_upstream']} dropped upstream",
        file=sys.stderr,
    )
    return 0


def _registered(profile, rs) -> bool:
    """Whether the depth stream is already the colour camera's view: the same intrinsics and an identity
    depth-to-colour extrinsic."""
    depth = profile.get_stream(rs.stream.depth).as_video_stream_profile()
    color = profile.get_stream(rs.stream.color).as_video_stream_profile()
    a, b = depth.get_intrinsics(), color.get_intrinsics()
    same = (a.width, a.height, a.fx, a.fy, a.ppx, a.ppy, a.model, list(a.coeffs)) == (
        b.width,
        b.height,
        b.fx,
        b.fy,
        b.ppx,
        b.ppy,
        b.model,
        list(b.coeffs),
    )
    ext = depth.get_extrinsics_to(color)
    identity = all(abs(r - i) < 1e-9 for r, i in zip(ext.rotation, [1, 0, 0, 0, 1, 0, 0, 0, 1], strict=True))
    return same and identity and all(abs(v) < 1e-9 for v in ext.translation)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lookaround-realsense",
        description=(
            "An Intel RealSense camera (or a recording of one) as LOOKAROUND_RGBD for `lookaround run`:\n"
            "depth aligned to colour, the device's own intrinsics and depth scale, the camera's pose on the\n"
            "base from [extrinsics], stamps on the host clock. drivers/python/README.md has the wiring and\n"
            "the clock."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            "examples:\n"
            "  lookaround-realsense --config /etc/lookaround/realsense.toml    # the first attached camera\n"
            "  lookaround-realsense --file walk.db3                            # a recording"
        ),
    )
    p.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_CONFIG if DEFAULT_CONFIG.exists() else None,
        help="config file (default: config/realsense.toml of the checkout; every key optional)",
    )
    p.add_argument("--file", type=Path, help="play a recording (.db3, or .bag of older librealsense) instead")
    p.add_argument("--url", help="LCM URL, overriding [lcm] url (default: $LCM_DEFAULT_URL, else LCM's own)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except (ConfigError, ValueError, OSError, RuntimeError) as e:
        print(f"lookaround-realsense: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
