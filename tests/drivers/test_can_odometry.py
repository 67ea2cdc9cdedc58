"""`lookaround-can-odometry` as a process on a real python-can bus (udp_multicast on loopback) and real LCM:
hostile frames counted and never turned into motion, a silent bus reported stale, a recorded log replayed on
the host clock, and the simulator's robot driven end to end through CAN into `lookaround run`."""

import itertools
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import lcm
import pytest
from lcm_listener import Listener
from lookaround_drivers.can_odometry import REPO
from lookaround_drivers.wheel_odometry import Base, EncoderFrames, encode

GROUP = "239.74.163.2"
DBC = REPO / "config" / "can" / "lookaround_base.dbc"
BIN = Path(sys.executable).parent
_can_ports = itertools.count(43200 + (os.getpid() % 50) * 4)
M = Base().metres_per_tick


@pytest.fixture
def can_port():
    return next(_can_ports)


def _config(tmp_path, url, port, initial_pose=(0.0, 0.0, 0.0), **base):
    lines = [
        "[can]",
        'interface = "udp_multicast"',
        f'channel = "{GROUP}"',
        "[can.options]",
        f"port = {port}",
        "[lcm]",
        f'url = "{url}"',
        f"initial_pose = [{', '.join(map(str, initial_pose))}]",
        "[status]",
        "period_s = 0.25",
        "stale_s = 0.5",
        "[base]",
        *(f"{k} = {v}" for k, v in base.items()),
    ]
    path = tmp_path / "can_odometry.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _driver(config, *args):
    return subprocess.Popen(
        [str(BIN / "lookaround-can-odometry"), "--config", str(config), *args],
        stderr=subprocess.PIPE,
        text=True,
    )


def _counters(status):
    return {c.name: c.value for c in status.counters}


def test_hostile_frames_are_counted_and_never_move_the_base(lcm_py_types, udpm_url, can_port, tmp_path):
    t = lcm_py_types
    config = _config(tmp_path, udpm_url, can_port)
    listen = Listener(
        udpm_url, {"LOOKAROUND_ODOM": t.odometry_t, "LOOKAROUND_CAN_ODOMETRY_STATUS": t.status_t}
    )
    driver = _driver(config)
    bus = can.Bus(interface="udp_multicast", channel=GROUP, port=can_port)
    message = EncoderFrames(DBC).message
    rng = random.Random(7)
    sent = {
        "good": 0,
        "unknown_id": 0,
        "bad_length": 0,
        "bad_checksum": 0,
        "repeated_counter": 0,
        "tick_jump": 0,
        "fault": 0,
    }
    try:
        listen.pump(1.0)  # the driver joins the bus
        counter, ticks, last = 0, 0, None

        def send(data, arbitration_id=0x101):
            bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False))

        for k in range(100):
            ticks += 13  # 1 mm per 10 ms: 0.1 m/s
            last = encode(message, ticks, ticks, counter)
            send(last)
            counter += 1
            sent["good"] += 1
            kind = k % 10
            if kind == 1:
                for _ in range(3):
                    arbitration_id = rng.choice([i for i in range(0x7FF) if i != 0x101])
                    send(bytes(rng.randrange(256) for _ in range(rng.randrange(9))), arbitration_id)
                    sent["unknown_id"] += 1
            elif kind == 2:
                send(last[: rng.randrange(8)])
                sent["bad_length"] += 1
            elif kind == 3:
                send(last[:7] + bytes([last[7] ^ 0x5A]))
                sent["bad_checksum"] += 1
            elif kind == 4:
                send(last)  # the same frame again: its counter did not move
                sent["repeated_counter"] += 1
            elif kind == 5 and k < 50:
                send(encode(message, ticks + 500_000, ticks - 500_000, counter))  # 38 m in 10 ms
                counter += 1
                sent["tick_jump"] += 1
            elif kind == 6 and k < 50:
                send(encode(message, ticks, ticks, counter, fault=1))
                counter += 1
                sent["fault"] += 1
            listen.pump(0.01)
        listen.pump(1.5)  # then the bus goes silent
        assert driver.poll() is None, "the driver is alive"
    finally:
        bus.shutdown()
        driver.send_signal(signal.SIGTERM)
        _, err = driver.communicate(timeout=10)
    assert driver.returncode == 0, err

    odometry = listen.got["LOOKAROUND_ODOM"]
    assert len(odometry) == sent["good"], (len(odometry), sent, err)
    xs = [m.pose.position_m[0] for m in odometry]
    steps = [b - a for a, b in itertools.pairwise(xs)]
    assert all(abs(s - 13 * M) < 1e-9 for s in steps), "every published step is the 1 mm the wheels moved"
    assert all(abs(m.pose.position_m[1]) < 1e-12 and m.pose.orientation_xyzw[2] == 0 for m in odometry)
    assert odometry[-1].pose_covariance[0][0] > odometry[1].pose_covariance[0][0] > 0

    statuses = listen.got["LOOKAROUND_CAN_ODOMETRY_STATUS"]
    final = _counters(statuses[-1])
    for reason in ("unknown_id", "bad_length", "bad_checksum", "repeated_counter", "tick_jump", "fault"):
        assert final[reason] == sent[reason], (reason, final, sent)
    assert final["published"] == sent["good"] and final["counter_gaps"] == 0, final
    assert any("dropped:" in s.health_detail for s in statuses), [s.health_detail for s in statuses]
    assert "stale: no encoder frame used for" in statuses[-1].health_detail, statuses[-1].health_detail
    assert statuses[-1].health == t.status_t.HEALTH_DEGRADED


def test_a_recorded_log_is_replayed_at_its_pace_on_the_host_clock(lcm_py_types, udpm_url, tmp_path):
    t = lcm_py_types
    message = EncoderFrames(DBC).message
    log = tmp_path / "drive.asc"
    with can.ASCWriter(str(log)) as writer:
        for k in range(50):  # recorded long ago, 20 ms apart; turning in place, 0.5 rad/s
            data = encode(message, -k * 10, k * 10, k)
            writer.on_message_received(
                can.Message(
                    timestamp=1_000_000.0 + 0.02 * k, arbitration_id=0x101, data=data, is_extended_id=False
                )
            )
    config = _config(tmp_path, udpm_url, 43199)
    listen = Listener(udpm_url, {"LOOKAROUND_ODOM": t.odometry_t})
    started = time.time()
    driver = _driver(config, "--log", str(log))
    listen.until_exit(driver, seconds=20, then=0.3)
    _, err = driver.communicate(timeout=10)
    assert driver.returncode == 0, err
    odometry = listen.got["LOOKAROUND_ODOM"]
    assert len(odometry) == 50, err
    stamps = [m.stamp_ns / 1e9 for m in odometry]
    assert started - 1 < stamps[0] < started + 5, "restamped onto the host clock"
    assert all(abs((b - a) - 0.02) < 1e-6 for a, b in itertools.pairwise(stamps)), "the recorded spacing kept"
    assert time.time() - started > 0.9, "paced as recorded (0.98 s of frames)"
    yaw = 2 * math.atan2(odometry[-1].pose.orientation_xyzw[2], odometry[-1].pose.orientation_xyzw[3])
    assert abs(yaw - 2 * 490 * M / 0.3) < 1e-9  # each wheel 490 ticks, opposite ways
    assert (
        abs(odometry[-1].pose.position_m[0]) < 1e-12
        and abs(odometry[-1].twist.angular_rad_s[2] - 0.5 * 0.02 * 10 / 0.02 * M / 0.3 * 100) < 1
    )


def test_the_simulators_robot_through_can_into_the_daemon(
    lookaround_bin, lcm_py_types, udpm_url, can_port, tmp_path
):
    """sim (odometry on SIM_TRUTH_ODOM) → lookaround-sim-can → CAN → lookaround-can-odometry →
    LOOKAROUND_ODOM → lookaround run, 300 steps: the integrated pose ends where the simulator's did, and the
    daemon fuses the frames with it."""
    t = lcm_py_types
    steps = 300
    sim_config = tmp_path / "sim.toml"
    sim_config.write_text(
        '[ports.odometry]\ncarrier = "lcm"\nchannel = "SIM_TRUTH_ODOM"\n'
        "[sim.camera]\nwidth = 160\nheight = 120\n"
    )
    # The simulator's odometry frame is its world (it starts at the home's start pose); the driver starts
    # there too, as a robot on a dock at a known place would, so the daemon's goals mean the same to both.
    # Its first frame is the simulator's first pose: after one step, a turn while no goal has come.
    start_log = tmp_path / "start.lcmlog"
    subprocess.run(
        [
            str(lookaround_bin),
            "sim",
            "--config",
            str(sim_config),
            "--steps",
            "1",
            "--rate-hz",
            "0",
            "--walk",
            "spin",
            "--url",
            f"file://{start_log}?mode=w",
        ],
        check=True,
        capture_output=True,
    )
    [first] = [
        t.odometry_t.decode(e.data)
        for e in lcm.EventLog(str(start_log), "r")
        if e.channel == "SIM_TRUTH_ODOM"
    ]
    q = first.pose.orientation_xyzw
    start = (first.pose.position_m[0], first.pose.position_m[1], 2 * math.atan2(q[2], q[3]))
    # The simulator moves 0.25 m per step in one jump: the driver must take it in one 20 ms frame.
    config = _config(tmp_path, udpm_url, can_port, initial_pose=start, max_wheel_speed_m_s=15.0)
    listen = Listener(
        udpm_url,
        {"SIM_TRUTH_ODOM": t.odometry_t, "LOOKAROUND_ODOM": t.odometry_t, "LOOKAROUND_STATUS": t.status_t},
    )
    procs = {
        "driver": _driver(config),
        "sim-can": subprocess.Popen(
            [str(BIN / "lookaround-sim-can"), "--config", str(config), "--url", udpm_url],
            stderr=subprocess.PIPE,
            text=True,
        ),
        "daemon": subprocess.Popen(
            [str(lookaround_bin), "run", "--url", udpm_url, "--seconds", "60"],
            stderr=subprocess.PIPE,
            text=True,
        ),
    }
    try:
        listen.pump(1.5)
        sim = subprocess.Popen(
            [
                str(lookaround_bin),
                "sim",
                "--config",
                str(sim_config),
                "--url",
                udpm_url,
                "--steps",
                str(steps),
                "--rate-hz",
                "20",
                "--walk",
                "goals",
            ],
            stderr=subprocess.PIPE,
            text=True,
        )
        procs["sim"] = sim
        listen.until_exit(sim, seconds=120, then=2.5)
        assert sim.returncode == 0, sim.stderr.read()
        assert procs["sim-can"].wait(timeout=10) == 0, "sim-can stops once the simulator is silent"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        errs = {name: p.communicate(timeout=20)[1] for name, p in procs.items()}
    truth, driven = listen.got["SIM_TRUTH_ODOM"], listen.got["LOOKAROUND_ODOM"]
    assert len(truth) == steps, errs["sim"]
    assert len(driven) > steps, errs["driver"]

    def planar(m):
        x, y, _ = m.pose.position_m
        q = m.pose.orientation_xyzw
        return x, y, 2 * math.atan2(q[2], q[3])

    x1, y1, yaw1 = planar(truth[-1])
    gx, gy, gyaw = planar(driven[-1])
    travelled = sum(math.dist(planar(a)[:2], planar(b)[:2]) for a, b in itertools.pairwise(truth))
    error_m = math.dist((gx, gy), (x1, y1))
    error_rad = abs(math.remainder(gyaw - yaw1, 2 * math.pi))
    print(
        f"sim→CAN→odometry over {steps} steps, {travelled:.1f} m: "
        f"{error_m * 1000:.2f} mm, {error_rad:.5f} rad"
    )
    assert travelled > 10.0, "the daemon's goals took the robot around the home"
    assert error_m < 0.01 and error_rad < 0.005, (error_m, error_rad)

    statuses = listen.got["LOOKAROUND_STATUS"]
    fused = max(s.frames_fused for s in statuses)
    print(f"the daemon fused {fused} of {steps} frames with the CAN odometry")
    assert fused >= 0.8 * steps, (fused, [s.health_detail for s in statuses[-3:]], errs["daemon"][-2000:])
