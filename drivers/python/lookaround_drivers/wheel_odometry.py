"""Wheel odometry from a differential-drive base's encoder frames: the checks a frame must pass, and the
integration of wheel travel into a planar pose with a covariance that grows with distance.

No I/O here (the process around it is :mod:`lookaround_drivers.can_odometry`), so every rule is a unit test.

Rules, in the order a frame meets them (each a reason it is dropped, counted under that name):

- ``unknown_id``: not the encoder message of the DBC (any other id on the bus is ignored, only counted);
  ``error_frame``: a CAN error or remote frame.
- ``bad_length``: not the DBC's length.
- ``bad_checksum``: byte 7 is not (sum of bytes 0-6) mod 256 XOR 0xFF.
- ``repeated_counter``: the rolling counter did not move: a stale frame sent again. A counter that skipped
  (``counter_gaps``, the number of frames lost) is not a reason to drop: the counts are cumulative, so the
  motion of a lost frame is in the next one.
- ``fault``: the controller's FAULT signal is set.
- ``stamp_not_increasing``: stamped at or before the frame integrated last.
- ``tick_jump``: a wheel moved further since the last frame than ``max_wheel_speed_m_s`` allows in the time
  between their stamps (plus two ticks): corrupted counts or a reset encoder, never motion. After
  ``rebaseline_after`` such frames in a row that agree with one another (the encoder was reset and counts on
  from a new value), the newest becomes the reference, with no motion integrated across the jump
  (``rebaselined``).

Integration is exact for a wheel speed constant between two frames: the base moves along a circular arc of
length d = (l + r) / 2 turning by dθ = (r - l) / track, so x += d/dθ (sin(θ + dθ) - sin θ) and
y -= d/dθ (cos(θ + dθ) - cos θ) (a straight line when dθ = 0); the midpoint rule differs from it by
O(d dθ²). The covariance is a drift model, not a filter's: the standard deviation of x and y grows by
``sigma_xy_per_m`` per metre driven, that of the heading by ``sigma_yaw_per_rad`` per radian turned and
``sigma_yaw_per_m`` per metre; z, roll and pitch are those of a base on a flat floor (variance 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

COUNTER_MODULO = 16


class Rejected(Exception):
    """A frame that is not used; ``reason`` is the counter it is counted under."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class Base:
    """The base's geometry and limits (``[base]`` of the driver's config)."""

    wheel_radius_m: float = 0.05
    track_width_m: float = 0.30
    ticks_per_rev: int = 4096
    max_wheel_speed_m_s: float = 2.0
    rebaseline_after: int = 5

    @property
    def metres_per_tick(self) -> float:
        return 2.0 * math.pi * self.wheel_radius_m / self.ticks_per_rev


@dataclass(frozen=True)
class Drift:
    """How fast the pose's uncertainty grows (``[drift]`` of the driver's config)."""

    sigma_xy_per_m: float = 0.02
    sigma_yaw_per_rad: float = 0.02
    sigma_yaw_per_m: float = 0.01


@dataclass(frozen=True)
class Encoders:
    """One frame's cumulative counts (raw, before wrap-around) and its stamp, seconds on the host clock."""

    left: int
    right: int
    counter: int
    stamp_s: float


def checksum(payload: bytes) -> int:
    """The DBC's CHECKSUM of bytes 0-6."""
    return (sum(payload) & 0xFF) ^ 0xFF


class EncoderFrames:
    """CAN frames → :class:`Encoders`, or :class:`Rejected` with the reason."""

    def __init__(self, dbc: Path | str, message: str = "WHEEL_ENCODERS"):
        import cantools

        db = cantools.database.load_file(str(dbc))
        try:
            self.message = db.get_message_by_name(message)
        except KeyError:
            names = ", ".join(m.name for m in db.messages)
            raise ValueError(f"{dbc} has no message {message!r} (it has: {names})") from None
        signals = {s.name: s for s in self.message.signals}
        for name in ("LEFT_TICKS", "RIGHT_TICKS", "COUNTER", "FAULT", "CHECKSUM"):
            if name not in signals:
                raise ValueError(f"{dbc}: message {message} has no signal {name}")
        if signals["LEFT_TICKS"].length != signals["RIGHT_TICKS"].length:
            raise ValueError(f"{dbc}: LEFT_TICKS and RIGHT_TICKS differ in length")
        #: Encoder counts wrap at 2^bits.
        self.bits = signals["LEFT_TICKS"].length
        self.last_counter: int | None = None

    def decode(self, frame) -> tuple[Encoders, int]:
        """A ``can.Message`` → (its counts, the frames lost before it by the counter)."""
        if frame.is_error_frame or frame.is_remote_frame:
            raise Rejected("error_frame")
        if (
            frame.arbitration_id != self.message.frame_id
            or frame.is_extended_id != self.message.is_extended_frame
        ):
            raise Rejected("unknown_id", f"0x{frame.arbitration_id:x}")
        data = bytes(frame.data)
        if len(data) != self.message.length:
            raise Rejected("bad_length", f"{len(data)} bytes, expected {self.message.length}")
        if checksum(data[:7]) != data[7]:
            raise Rejected("bad_checksum", f"0x{data[7]:02x}, expected 0x{checksum(data[:7]):02x}")
        signals = self.message.decode(data, decode_choices=False, scaling=False)
        counter = int(signals["COUNTER"])
        lost = 0
        if self.last_counter is not None:
            step = (counter - self.last_counter) % COUNTER_MODULO
            if step == 0:
                raise Rejected("repeated_counter", str(counter))
            lost = step - 1
        self.last_counter = counter  # a frame with a good checksum counts, even one reporting a fault
        if signals["FAULT"]:
            raise Rejected("fault", f"FAULT = {signals['FAULT']}")
        return Encoders(
            int(signals["LEFT_TICKS"]), int(signals["RIGHT_TICKS"]), counter, frame.timestamp
        ), lost


def encode(message, left: int, right: int, counter: int, fault: int = 0) -> bytes:
    """The frame payload for these counts (counts taken modulo the signal's range), checksum filled in."""
    bits = next(s.length for s in message.signals if s.name == "LEFT_TICKS")
    data = bytearray(
        message.encode(
            {
                "LEFT_TICKS": left % (1 << bits),
                "RIGHT_TICKS": right % (1 << bits),
                "COUNTER": counter % COUNTER_MODULO,
                "FAULT": fault,
                "CHECKSUM": 0,
            },
            scaling=False,
        )
    )
    data[7] = checksum(bytes(data[:7]))
    return bytes(data)


@dataclass
class Pose:
    """The base in the odometry frame, its velocity over the last frame interval, and its uncertainty."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    v_m_s: float = 0.0
    w_rad_s: float = 0.0
    #: The interval the velocities are over, seconds (0 before the second frame).
    dt_s: float = 0.0
    sigma_xy_m: float = 0.0
    sigma_yaw_rad: float = 0.0


class DiffDrive:
    """Integrates encoder counts into a :class:`Pose` (see the module doc for the rules)."""

    def __init__(self, base: Base, drift: Drift, bits: int):
        self.base, self.drift, self.bits = base, drift, bits
        self.pose = Pose()
        self.reference: Encoders | None = None
        self.distance_m = 0.0
        self.turned_rad = 0.0
        self._candidates: list[Encoders] = []

    def _wrapped(self, delta: int) -> int:
        half = 1 << (self.bits - 1)
        return (delta + half) % (1 << self.bits) - half

    def _travel(self, a: Encoders, b: Encoders) -> tuple[float, float]:
        """Left and right wheel travel from ``a`` to ``b``, metres."""
        m = self.base.metres_per_tick
        return self._wrapped(b.left - a.left) * m, self._wrapped(b.right - a.right) * m

    def _possible(self, a: Encoders, b: Encoders) -> bool:
        dl, dr = self._travel(a, b)
        limit = self.base.max_wheel_speed_m_s * (b.stamp_s - a.stamp_s) + 2 * self.base.metres_per_tick
        return abs(dl) <= limit and abs(dr) <= limit

    def update(self, e: Encoders) -> str:
        """Takes one frame's counts: ``"baseline"`` (the first: the pose starts at the origin),
        ``"integrated"`` or ``"rebaselined"``; raises :class:`Rejected` for the rest."""
        ref = self.reference
        if ref is None:
            self.reference = e
            return "baseline"
        dt = e.stamp_s - ref.stamp_s
        if dt <= 0:
            raise Rejected("stamp_not_increasing", f"{dt * 1e3:.3f} ms after the last frame used")
        if not self._possible(ref, e):
            last = self._candidates[-1] if self._candidates else None
            if last is not None and e.stamp_s > last.stamp_s and self._possible(last, e):
                self._candidates.append(e)
            else:
                self._candidates = [e]
            if len(self._candidates) >= self.base.rebaseline_after:
                self._candidates = []
                self.reference = e
                self.pose.v_m_s = self.pose.w_rad_s = 0.0
                return "rebaselined"
            dl, dr = self._travel(ref, e)
            raise Rejected(
                "tick_jump",
                f"wheels moved {dl:+.3f} / {dr:+.3f} m in {dt * 1e3:.1f} ms "
                f"(max_wheel_speed_m_s = {self.base.max_wheel_speed_m_s})",
            )
        self._candidates = []
        dl, dr = self._travel(ref, e)
        self._integrate(dl, dr, dt)
        self.reference = e
        return "integrated"

    def _integrate(self, dl: float, dr: float, dt: float) -> None:
        p = self.pose
        d = 0.5 * (dl + dr)
        dth = (dr - dl) / self.base.track_width_m
        if abs(dth) < 1e-12:
            p.x_m += d * math.cos(p.yaw_rad)
            p.y_m += d * math.sin(p.yaw_rad)
        else:
            radius = d / dth
            p.x_m += radius * (math.sin(p.yaw_rad + dth) - math.sin(p.yaw_rad))
            p.y_m -= radius * (math.cos(p.yaw_rad + dth) - math.cos(p.yaw_rad))
        p.yaw_rad = math.remainder(p.yaw_rad + dth, 2 * math.pi)
        p.v_m_s, p.w_rad_s, p.dt_s = d / dt, dth / dt, dt
        self.distance_m += abs(d)
        self.turned_rad += abs(dth)
        p.sigma_xy_m = self.drift.sigma_xy_per_m * self.distance_m
        p.sigma_yaw_rad = (
            self.drift.sigma_yaw_per_rad * self.turned_rad + self.drift.sigma_yaw_per_m * self.distance_m
        )


def wheel_travel(base: Base, x0: float, y0: float, yaw0: float, x1: float, y1: float, yaw1: float):
    """The left and right wheel travel, metres, that moves the base from pose 0 to pose 1 along one arc
    (the inverse of :meth:`DiffDrive._integrate`), for a source of encoder frames such as the simulator."""
    dth = math.remainder(yaw1 - yaw0, 2 * math.pi)
    dx, dy = x1 - x0, y1 - y0
    chord = math.hypot(dx, dy)
    heading = yaw0 + 0.5 * dth  # the chord of an arc points along the mean heading
    forward = dx * math.cos(heading) + dy * math.sin(heading)
    d = math.copysign(chord, forward)
    if abs(dth) > 1e-12 and chord > 0:
        d *= 0.5 * dth / math.sin(0.5 * dth)  # arc length from chord
    half = 0.5 * dth * base.track_width_m
    return d - half, d + half
