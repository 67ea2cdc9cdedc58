"""``lookaround-can-odometry``: wheel odometry from a differential-drive base's CAN encoder frames, published
as ``LOOKAROUND_ODOM`` exactly as the simulator publishes it, so the daemon cannot tell them apart.

Reads any python-can interface (``socketcan``, ``virtual``, ``udp_multicast``, a vendor's) or a recorded log
(``can.LogReader``: ``.asc``, ``.blf``, ``.log`` candump, ``.csv``, ...), decodes the encoder message of the
DBC in ``config/can/``, checks and integrates it (:mod:`lookaround_drivers.wheel_odometry`), and publishes one
``odometry_t`` per frame used. Clock: a live frame is stamped with the interface's timestamp of the frame
(python-can's ``Message.timestamp``: the kernel's receive time on socketcan, the device's time mapped to the
host clock by vendor interfaces that have one, the receive time otherwise); a log's frames are stamped with
their recorded offsets from the log's first frame, added to the host time at which the replay started, and
sent at the recorded pace. Bad input never stops it and never makes motion: a frame that fails a check is
dropped and counted by reason; a bus that goes silent publishes nothing and says ``stale`` in the status.

Status: ``status_t`` on ``[status] channel`` (``LOOKAROUND_CAN_ODOMETRY_STATUS``) every ``period_s``: health
``ok`` / ``degraded`` (``stale``: no frame used for ``stale_s``; ``dropped``: frames dropped in the period,
with their reasons), ``frames_fused`` = odometry messages published, ``frames_dropped``, a counter per reason,
``frames_per_s`` over the period, and the ``decode`` stage's latency (frame received → published).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

from lookaround_drivers.config import ConfigError, check_channel, load_sections
from lookaround_drivers.wheel_odometry import Base, DiffDrive, Drift, EncoderFrames, Pose, Rejected

REPO = Path(__file__).resolve().parents[3]
DEFAULT_CONFIG = REPO / "config" / "can_odometry.toml"
REASONS = (
    "unknown_id",
    "error_frame",
    "bad_length",
    "bad_checksum",
    "fault",
    "repeated_counter",
    "stamp_not_increasing",
    "tick_jump",
)


@dataclasses.dataclass(frozen=True)
class CanSection:
    interface: str = "socketcan"
    channel: str = "can0"
    dbc: str = "config/can/lookaround_base.dbc"
    message: str = "WHEEL_ENCODERS"
    # Extra keyword arguments of ``can.Bus`` (e.g. ``bitrate``, ``port``), as a table.
    options: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class LcmSection:
    url: str = ""
    channel: str = "LOOKAROUND_ODOM"
    frame_id: str = "odom"
    child_frame_id: str = "base_link"
    # Where the base starts in the odometry frame, [x_m, y_m, yaw_rad] (a robot that starts on its dock).
    initial_pose: list = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass(frozen=True)
class StatusSection:
    channel: str = "LOOKAROUND_CAN_ODOMETRY_STATUS"
    period_s: float = 1.0
    stale_s: float = 0.5


@dataclasses.dataclass(frozen=True)
class Config:
    """The driver's file (``config/can_odometry.toml`` documents every key)."""

    can: CanSection = dataclasses.field(default_factory=CanSection)
    base: Base = dataclasses.field(default_factory=Base)
    drift: Drift = dataclasses.field(default_factory=Drift)
    lcm: LcmSection = dataclasses.field(default_factory=LcmSection)
    status: StatusSection = dataclasses.field(default_factory=StatusSection)

    @staticmethod
    def load(path: Path | None) -> Config:
        """The file (every key optional), checked: an unknown key or a bad value names the key."""
        config = Config(**load_sections(path, SECTIONS))
        config.check()
        return config

    def check(self) -> None:
        positive = {
            "base.wheel_radius_m": self.base.wheel_radius_m,
            "base.track_width_m": self.base.track_width_m,
            "base.ticks_per_rev": self.base.ticks_per_rev,
            "base.max_wheel_speed_m_s": self.base.max_wheel_speed_m_s,
            "base.rebaseline_after": self.base.rebaseline_after,
            "status.period_s": self.status.period_s,
            "status.stale_s": self.status.stale_s,
        }
        for key, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{key} = {value}: expected a finite number above 0")
        for key, value in dataclasses.asdict(self.drift).items():
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"drift.{key} = {value}: expected a finite number >= 0")
        pose = self.lcm.initial_pose
        if len(pose) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in pose):
            raise ConfigError(
                f"lcm.initial_pose = {pose!r}: expected [x_m, y_m, yaw_rad], three finite numbers"
            )
        check_channel(self.lcm.channel)
        check_channel(self.status.channel)


SECTIONS = {"can": CanSection, "base": Base, "drift": Drift, "lcm": LcmSection, "status": StatusSection}


class Driver:
    """Frames in, odometry out, and the counters of what happened to every frame."""

    def __init__(self, config: Config, lcm_instance, types):
        self.config = config
        dbc = Path(config.can.dbc)
        self.frames = EncoderFrames(dbc if dbc.is_absolute() else REPO / dbc, config.can.message)
        self.odometry = DiffDrive(config.base, config.drift, self.frames.bits)
        pose = self.odometry.pose
        pose.x_m, pose.y_m, pose.yaw_rad = (float(v) for v in config.lcm.initial_pose)
        self.lc, self.types = lcm_instance, types
        self.counters: Counter = Counter()
        self.period: Counter = Counter()  # this status period's counts
        self.latencies_ns: list[int] = []
        self.last_used_s: float | None = None  # host time a frame was last used
        self.started_s = time.time()
        self.problem = ""

    def take(self, frame, received_ns: int) -> bool:
        """One CAN frame; whether odometry was published for it."""
        self.counters["frames_in"] += 1
        self.period["frames_in"] += 1
        try:
            encoders, lost = self.frames.decode(frame)
            self.counters["counter_gaps"] += lost
            outcome = self.odometry.update(encoders)
        except Rejected as e:
            self.counters[e.reason] += 1
            self.period[e.reason] += 1
            self.problem = str(e)
            return False
        if outcome == "rebaselined":
            self.counters["rebaselined"] += 1
        self.last_used_s = time.time()
        self.publish(self.odometry.pose, encoders.stamp_s)
        self.latencies_ns.append(time.monotonic_ns() - received_ns)
        return True

    def publish(self, pose: Pose, stamp_s: float) -> None:
        t = self.types
        m = t.odometry_t()
        m.stamp_ns = round(stamp_s * 1e9)
        m.frame_id, m.child_frame_id = self.config.lcm.frame_id, self.config.lcm.child_frame_id
        m.pose = t.pose3_t()
        m.pose.position_m = [pose.x_m, pose.y_m, 0.0]
        m.pose.orientation_xyzw = [0.0, 0.0, math.sin(pose.yaw_rad / 2), math.cos(pose.yaw_rad / 2)]
        m.twist = t.twist3_t()
        m.twist.linear_m_s = [pose.v_m_s, 0.0, 0.0]
        m.twist.angular_rad_s = [0.0, 0.0, pose.w_rad_s]
        cov = [[0.0] * 6 for _ in range(6)]
        cov[0][0] = cov[1][1] = pose.sigma_xy_m**2
        cov[5][5] = pose.sigma_yaw_rad**2
        m.pose_covariance = cov
        # The velocity's uncertainty: one tick per wheel over the last frame interval.
        tick, dt = self.config.base.metres_per_tick, max(pose.dt_s, 1e-3)
        twist = [[0.0] * 6 for _ in range(6)]
        twist[0][0] = (tick / dt) ** 2
        twist[5][5] = (2 * tick / (dt * self.config.base.track_width_m)) ** 2
        m.twist_covariance = twist
        try:
            self.lc.publish(self.config.lcm.channel, m.encode())
            self.counters["published"] += 1
            self.period["published"] += 1
        except OSError as e:
            self.counters["publish_errors"] += 1
            self.problem = f"publish: {e}"

    def health(self, now_s: float) -> str:
        """``ok``, or ``cause: words; cause: words`` for STATUS's ``health_detail``."""
        causes = []
        stale = self.config.status.stale_s
        if self.last_used_s is None:
            if now_s - self.started_s > stale:
                causes.append(f"stale: no encoder frame used since start ({now_s - self.started_s:.1f} s)")
        elif now_s - self.last_used_s > stale:
            causes.append(
                f"stale: no encoder frame used for {now_s - self.last_used_s:.1f} s "
                f"(status.stale_s = {stale})"
            )
        dropped = {r: self.period[r] for r in REASONS if self.period[r]}
        if dropped:
            words = ", ".join(f"{r} {n}" for r, n in dropped.items())
            causes.append(
                f"dropped: {sum(dropped.values())} frames in the last period ({words}; last: {self.problem})"
            )
        return "; ".join(causes) or "ok"

    def status(self, now_s: float, period_s: float) -> None:
        t = self.types
        s = t.status_t()
        s.stamp_ns = time.time_ns()
        detail = self.health(now_s)
        s.health = s.HEALTH_OK if detail == "ok" else s.HEALTH_DEGRADED
        s.health_detail = detail
        s.frames_fused = self.counters["published"]
        s.frames_dropped = sum(self.counters[r] for r in REASONS)
        names = ["frames_in", "published", *REASONS, "counter_gaps", "rebaselined", "publish_errors"]
        s.counters = []
        for name in names:
            c = t.counter_t()
            c.name, c.value = name, int(self.counters[name])
            s.counters.append(c)
        c = t.counter_t()
        c.name, c.value = "frames_per_s", round(self.period["frames_in"] / period_s) if period_s > 0 else 0
        s.counters.append(c)
        s.num_counters = len(s.counters)
        lat = t.stage_latency_t()
        lat.name = "decode"
        if self.latencies_ns:
            ordered = sorted(self.latencies_ns)
            lat.p50_ns = ordered[len(ordered) // 2]
            lat.p99_ns = ordered[min(len(ordered) - 1, (len(ordered) * 99) // 100)]
        lat.samples = len(self.latencies_ns)
        s.stages, s.num_stages = [lat], 1
        self.latencies_ns = []
        self.period = Counter()
        try:
            self.lc.publish(self.config.status.channel, s.encode())
        except OSError as e:
            self.counters["publish_errors"] += 1
            self.problem = f"status: {e}"


def frames_from_log(path: Path, stop):
    """A recorded log's frames at their recorded pace, restamped onto the host clock (see the module doc)."""
    import can

    started = time.time()
    first = None
    for frame in can.LogReader(str(path)):
        if stop():
            return
        first = frame.timestamp if first is None else first
        due = started + (frame.timestamp - first)
        delay = due - time.time()
        if delay > 0:
            time.sleep(delay)
        frame.timestamp = due
        yield frame


def run(args: argparse.Namespace) -> int:
    import can
    import lcm
    import lookaround_lcm_types

    config = Config.load(args.config)
    if args.interface or args.channel:
        config = dataclasses.replace(
            config,
            can=dataclasses.replace(
                config.can,
                interface=args.interface or config.can.interface,
                channel=args.channel or config.can.channel,
            ),
        )
    url = args.url if args.url is not None else (config.lcm.url or os.environ.get("LCM_DEFAULT_URL", ""))
    lc = lcm.LCM(url) if url else lcm.LCM()
    driver = Driver(config, lc, lookaround_lcm_types.load())
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    period = config.status.period_s
    next_status = time.monotonic() + period
    b = config.base
    say = (
        f"lookaround-can-odometry: {config.can.message} of {config.can.dbc} ({driver.frames.bits}-bit counts)"
    )
    say += f", wheels r {b.wheel_radius_m} m, track {b.track_width_m} m, {b.ticks_per_rev} ticks/rev"
    if args.log:
        source = frames_from_log(args.log, lambda: bool(stopping))
        print(
            f"{say}, from the log {args.log} at its recorded pace, on {config.lcm.channel}", file=sys.stderr
        )
        bus = None
    else:
        bus = can.Bus(interface=config.can.interface, channel=config.can.channel, **config.can.options)
        print(
            f"{say}, from {config.can.interface} {config.can.channel}, on {config.lcm.channel}",
            file=sys.stderr,
        )
    try:
        while not stopping:
            if bus is not None:
                frame = bus.recv(timeout=min(0.05, max(0.0, next_status - time.monotonic())))
            else:
                frame = next(source, None)
                if frame is None:
                    break
            received = time.monotonic_ns()
            if frame is not None:
                driver.take(frame, received)
            if time.monotonic() >= next_status:
                driver.status(time.time(), period)
                next_status += period * max(1, math.ceil((time.monotonic() - next_status) / period))
        driver.status(time.time(), period)
    finally:
        if bus is not None:
            bus.shutdown()
    c = driver.counters
    print(
        f"lookaround-can-odometry: stopped; {c['frames_in']} frames in, {c['published']} published, "
        f"{sum(c[r] for r in REASONS)} dropped",
        file=sys.stderr,
    )
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lookaround-can-odometry",
        description=textwrap.dedent("""\
            Wheel odometry of a differential-drive base from its CAN encoder frames, published on LCM as
            LOOKAROUND_ODOM for `lookaround run`. The frame layout is the DBC's ([can] dbc, message); the
            base's geometry, limits and drift are [base] and [drift] of the config file. Frames that fail a
            check are dropped and counted by reason; a silent bus publishes nothing and the status says stale.
            drivers/python/README.md has the wiring and the clock."""),
        epilog=(
            "examples:\n"
            "  lookaround-can-odometry --config /etc/lookaround/can_odometry.toml      # socketcan can0\n"
            "  lookaround-can-odometry --interface virtual --channel test\n"
            "  lookaround-can-odometry --log drive.asc                                  # a recorded log\n"
            "Watch it: lookaround spy --channel LOOKAROUND_CAN_ODOMETRY_STATUS --json"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_CONFIG if DEFAULT_CONFIG.exists() else None,
        help="config file (default: config/can_odometry.toml of the checkout; every key optional)",
    )
    p.add_argument(
        "--interface", help="python-can interface, overriding [can] interface (socketcan, virtual, ...)"
    )
    p.add_argument("--channel", help="CAN channel, overriding [can] channel (can0, ...)")
    p.add_argument(
        "--log", type=Path, help="read a recorded CAN log (.asc, .blf, .log, .csv, ...) instead of a bus"
    )
    p.add_argument("--url", help="LCM URL, overriding [lcm] url (default: $LCM_DEFAULT_URL, else LCM's own)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except (ConfigError, ValueError, OSError) as e:
        print(f"lookaround-can-odometry: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
