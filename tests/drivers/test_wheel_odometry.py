"""The wheel-odometry rules against known answers: exact-arc integration, its inverse, wrap-around, and every
reason a frame is dropped (lookaround_drivers.wheel_odometry)."""

import math
import random

import can
import pytest
from lookaround_drivers.can_odometry import REPO
from lookaround_drivers.wheel_odometry import (
    Base,
    DiffDrive,
    Drift,
    EncoderFrames,
    Encoders,
    Rejected,
    checksum,
    encode,
    wheel_travel,
)

DBC = REPO / "config" / "can" / "lookaround_base.dbc"
BASE = Base(wheel_radius_m=0.05, track_width_m=0.3, ticks_per_rev=4096, max_wheel_speed_m_s=2.0)
M = BASE.metres_per_tick


def _drive(odo, wheels_m, dt=0.02, start=(0, 0, 0.0)):
    """Feeds cumulative wheel travel (metres per frame) as counts; returns the outcomes."""
    left, right, t = start
    outcomes = [odo.update(Encoders(round(left / M), round(right / M), 0, t))]
    for dl, dr in wheels_m:
        left, right, t = left + dl, right + dr, t + dt
        outcomes.append(odo.update(Encoders(round(left / M), round(right / M), 0, t)))
    return outcomes


def test_a_full_circle_at_constant_wheel_speeds_comes_back_to_the_start():
    odo = DiffDrive(BASE, Drift(), bits=24)
    radius = 1.0  # of the base's centre
    circumference = 2 * math.pi * radius
    frames = 500
    ratio_l, ratio_r = (radius - 0.15) / radius, (radius + 0.15) / radius
    step = circumference / frames
    _drive(odo, [(step * ratio_l, step * ratio_r)] * frames)
    p = odo.pose
    # One tick is 0.077 mm: the only error is rounding counts to ticks.
    assert math.hypot(p.x_m, p.y_m) < 1e-3, (p.x_m, p.y_m)
    assert abs(p.yaw_rad) < 2e-3
    # Half-way round, the base is 2 r to its left of the start.
    odo2 = DiffDrive(BASE, Drift(), bits=24)
    _drive(odo2, [(step * ratio_l, step * ratio_r)] * (frames // 2))
    assert abs(odo2.pose.x_m) < 1e-3 and abs(odo2.pose.y_m - 2 * radius) < 1e-3
    assert abs(abs(odo2.pose.yaw_rad) - math.pi) < 2e-3


def test_the_arc_is_exact_where_the_midpoint_rule_is_not():
    # One frame turning 90 degrees along a 1 m radius: exact arc ends at (1, 1).
    odo = DiffDrive(Base(max_wheel_speed_m_s=1e3), Drift(), bits=24)
    d = math.pi / 2
    _drive(odo, [(d * 0.85, d * 1.15)], dt=1.0)
    assert abs(odo.pose.x_m - 1.0) < 1e-3 and abs(odo.pose.y_m - 1.0) < 1e-3
    assert abs(odo.pose.yaw_rad - math.pi / 2) < 1e-3


def test_wheel_travel_is_the_inverse_of_the_integration():
    rng = random.Random(4)
    for _ in range(200):
        x0, y0, yaw0 = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)
        dl, dr = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        odo = DiffDrive(Base(max_wheel_speed_m_s=1e3), Drift(), bits=24)
        odo.pose.x_m, odo.pose.y_m, odo.pose.yaw_rad = x0, y0, yaw0
        odo._integrate(dl, dr, 1.0)
        left, right = wheel_travel(BASE, x0, y0, yaw0, odo.pose.x_m, odo.pose.y_m, odo.pose.yaw_rad)
        assert abs(left - dl) < 1e-9 and abs(right - dr) < 1e-9, (dl, dr, left, right)


def test_counts_wrap_around_without_a_jump():
    odo = DiffDrive(BASE, Drift(), bits=24)
    top = (1 << 24) - 50
    odo.update(Encoders(top, top, 0, 0.0))
    outcome = odo.update(Encoders(100, 100, 1, 0.02))  # 150 ticks forward through the wrap
    assert outcome == "integrated"
    assert abs(odo.pose.x_m - 150 * M) < 1e-12
    odo.update(Encoders(top + 30, top + 30, 2, 0.04))  # and back through it
    assert abs(odo.pose.x_m - 30 * M) < 1e-12  # 150 on, 120 back


def test_the_covariance_grows_with_distance_and_turning():
    odo = DiffDrive(BASE, Drift(sigma_xy_per_m=0.02, sigma_yaw_per_rad=0.02, sigma_yaw_per_m=0.01), bits=24)
    _drive(odo, [(0.02, 0.02)] * 50)  # 1 m straight
    assert abs(odo.pose.sigma_xy_m - 0.02) < 1e-4 and abs(odo.pose.sigma_yaw_rad - 0.01) < 1e-4
    _drive(odo, [(-0.015, 0.015)] * 10, start=(1.0, 1.0, 1.02))  # turn 1 rad in place
    assert odo.pose.sigma_yaw_rad > 0.02 + 0.01 - 1e-3


def test_a_tick_jump_is_dropped_and_moves_nothing_until_it_is_a_new_reference():
    odo = DiffDrive(BASE, Drift(), bits=24)
    _drive(odo, [(0.02, 0.02)] * 10)
    x = odo.pose.x_m
    ref = odo.reference
    jumped = Encoders(ref.left + 100_000, ref.right + 100_000, 0, ref.stamp_s + 0.02)  # 7.7 m in 20 ms
    with pytest.raises(Rejected) as e:
        odo.update(jumped)
    assert e.value.reason == "tick_jump" and odo.pose.x_m == x
    # A reset encoder counting on from its new value: after rebaseline_after frames, the new reference.
    outcomes = []
    for k in range(1, BASE.rebaseline_after):
        e = Encoders(jumped.left + 200 * k, jumped.right + 200 * k, 0, jumped.stamp_s + 0.02 * k)
        try:
            outcomes.append(odo.update(e))
        except Rejected as r:
            outcomes.append(r.reason)
    assert outcomes == ["tick_jump"] * (BASE.rebaseline_after - 2) + ["rebaselined"]
    assert odo.pose.x_m == x, "nothing integrated across the jump"
    e = Encoders(odo.reference.left + 200, odo.reference.right + 200, 0, odo.reference.stamp_s + 0.02)
    assert odo.update(e) == "integrated" and abs(odo.pose.x_m - x - 200 * M) < 1e-12


def test_a_frame_not_after_the_last_is_dropped():
    odo = DiffDrive(BASE, Drift(), bits=24)
    _drive(odo, [(0.02, 0.02)] * 3)
    ref = odo.reference
    with pytest.raises(Rejected) as e:
        odo.update(Encoders(ref.left + 10, ref.right + 10, 0, ref.stamp_s))
    assert e.value.reason == "stamp_not_increasing"


def _frame(data, arbitration_id=0x101, **kw):
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, timestamp=1.0, **kw)


def test_every_bad_frame_is_rejected_by_its_reason():
    frames = EncoderFrames(DBC)
    good = encode(frames.message, 10, 20, 3)
    assert good[7] == checksum(good[:7])
    encoders, lost = frames.decode(_frame(good))
    assert (encoders.left, encoders.right, encoders.counter, lost) == (10, 20, 3, 0)
    cases = {
        "unknown_id": _frame(good, arbitration_id=0x102),
        "bad_length": _frame(good[:6]),
        "bad_checksum": _frame(good[:7] + bytes([good[7] ^ 1])),
        "fault": _frame(encode(frames.message, 10, 20, 4, fault=2)),
        "repeated_counter": _frame(encode(frames.message, 11, 21, 4)),
        "error_frame": _frame(good, is_error_frame=True),
    }
    for reason, frame in cases.items():
        with pytest.raises(Rejected) as e:
            frames.decode(frame)
        assert e.value.reason == reason, (reason, e.value)
    # A skipped counter is frames lost, not a bad frame: kept, the loss counted.
    _, lost = frames.decode(_frame(encode(frames.message, 12, 22, 7)))
    assert lost == 2  # 5 and 6 (the fault frame's 4 counted: its checksum was good)
    # The counter wraps at 16.
    for counter in (*range(8, 16), 0, 1):
        assert frames.decode(_frame(encode(frames.message, 12, 22, counter)))[1] == 0


def test_counts_in_the_frame_wrap_at_the_signal_width():
    frames = EncoderFrames(DBC)
    data = encode(frames.message, (1 << 24) + 5, -1, 0)
    encoders, _ = frames.decode(_frame(data))
    assert (encoders.left, encoders.right) == (5, (1 << 24) - 1)
