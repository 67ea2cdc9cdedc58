"""`lookaround spy` decodes what the real Python lcm (C core) publishes with lcm-gen's Python types."""

import json
import subprocess
import time

import lcm


def _publish_until_exit(proc, url, messages, seconds=15.0):
    """Publishes `messages` (channel, encoded bytes) in rounds until `proc` exits; bounded in time."""
    lc = lcm.LCM(url)
    deadline = time.monotonic() + seconds
    rounds = 0
    while proc.poll() is None and time.monotonic() < deadline:
        for channel, data in messages:
            lc.publish(channel, data)
        rounds += 1
        time.sleep(0.05)
    return rounds


def _goal(t):
    goal = t.goal_t()
    goal.stamp_ns = 123
    goal.frame_id = "map"
    goal.x_m, goal.y_m = 1.5, -2.25
    goal.num_waypoints = 2
    goal.path_xy_m = [[0.0, 0.0], [1.5, -2.25]]
    goal.policy_name = "frontier"
    goal.replan_count = 4
    return goal


def _frame(t, width=640, height=480):
    frame = t.rgbd_frame_t()
    frame.stamp_ns, frame.sequence, frame.frame_id = 5, 9, "camera_color_optical_frame"
    frame.width, frame.height = width, height
    frame.fx_px = frame.fy_px = 385.0
    frame.cx_px, frame.cy_px = width / 2, height / 2
    frame.distortion_model, frame.num_distortion, frame.distortion = "none", 0, []
    frame.depth_scale_m = 0.001
    frame.base_frame_id = "base_link"
    frame.base_from_camera = t.pose3_t()
    frame.base_from_camera.orientation_xyzw = [0.0, 0.0, 0.0, 1.0]
    frame.color_size = width * height * 3
    frame.color_rgb8 = bytes(range(256)) * (frame.color_size // 256)
    frame.depth_size = width * height * 2
    frame.depth_z16 = b"\xe8\x03" * (width * height)
    return frame


def test_spy_json_decodes_python_published_messages(lookaround_bin, lcm_py_types, udpm_url):
    t = lcm_py_types
    proc = subprocess.Popen(
        [
            str(lookaround_bin),
            "spy",
            "--json",
            "--count",
            "12",
            "--seconds",
            "20",
            "--url",
            udpm_url,
            "--channel",
            "SPYTEST_.*",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    time.sleep(0.3)
    goal, frame = _goal(t), _frame(t)
    _publish_until_exit(
        proc,
        udpm_url,
        [
            ("SPYTEST_GOAL", goal.encode()),
            ("SPYTEST_RGBD", frame.encode()),
            ("IGNORED_CHANNEL", goal.encode()),
        ],
    )
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    lines = [json.loads(line) for line in out.splitlines()]
    assert len(lines) == 12
    by_type = {line["type"]: line for line in lines}
    assert {line["channel"] for line in lines} == {"SPYTEST_GOAL", "SPYTEST_RGBD"}

    g = by_type["lookaround.goal_t"]["msg"]
    assert (g["x_m"], g["y_m"], g["policy_name"], g["replan_count"]) == (1.5, -2.25, "frontier", 4)
    assert g["path_xy_m"] == [[0.0, 0.0], [1.5, -2.25]]

    f = by_type["lookaround.rgbd_frame_t"]
    assert f["size"] == len(frame.encode())
    assert (f["msg"]["width"], f["msg"]["height"]) == (640, 480)
    assert f["msg"]["depth_z16"]["len"] == 640 * 480 * 2


def test_spy_table_names_channels_types_and_rates(lookaround_bin, lcm_py_types, udpm_url):
    proc = subprocess.Popen(
        [str(lookaround_bin), "spy", "--seconds", "2.5", "--url", udpm_url],
        stdout=subprocess.PIPE,
        text=True,
    )
    time.sleep(0.3)
    rounds = _publish_until_exit(
        proc, udpm_url, [("TABLE_GOAL", _goal(lcm_py_types).encode()), ("TABLE_JUNK", b"\x00" * 4)]
    )
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0 and rounds > 5
    last_table = out.split("\n-- ")[-1]
    goal_row = next(line for line in last_table.splitlines() if line.startswith("TABLE_GOAL"))
    assert "lookaround.goal_t" in goal_row
    junk_row = next(line for line in last_table.splitlines() if line.startswith("TABLE_JUNK"))
    assert junk_row.split()[1] == "?"
    assert "transport:" in last_table


def _status(t, stamp_s, health, dropped):
    status = t.status_t()
    status.stamp_ns = int(stamp_s * 1e9)
    status.health = health
    status.health_detail = "ok" if health == 0 else "frames late"
    status.frames_fused = int(10 * stamp_s)
    status.frames_dropped = dropped
    counters = []
    for name, value in [("frames_received", int(10 * stamp_s) + dropped), ("dropped_odometry_late", dropped)]:
        c = t.counter_t()
        c.name, c.value = name, value
        counters.append(c)
    status.num_counters, status.counters = len(counters), counters
    stage = t.stage_latency_t()
    stage.name, stage.p50_ns, stage.p99_ns, stage.samples = "fuse", 800_000, 2_500_000, 10
    status.num_stages, status.stages = 1, [stage]
    status.map_used_bytes, status.map_budget_bytes = 10 << 20, 64 << 20
    return status


def test_spy_plot_draws_status_over_time_from_a_log(lookaround_bin, lcm_py_types, tmp_path):
    """60 STATUS messages (healthy, then degraded with drops rising) and a goal in an LCM log written by the
    real lcm: `spy --plot` draws every STATUS, with health as a green then amber band."""
    from PIL import Image

    t = lcm_py_types
    path = tmp_path / "status.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    start = 1_797_000_000
    for i in range(60):
        degraded = i >= 40
        status = _status(t, start + i, 1 if degraded else 0, (i - 39) * 3 if degraded else 0)
        log.write_event(int((start + i) * 1e6), "LOOKAROUND_STATUS", status.encode())
        log.write_event(int((start + i) * 1e6) + 1, "LOOKAROUND_GOAL", _goal(t).encode())
    log.close()
    out = tmp_path / "status.png"
    done = subprocess.run(
        [str(lookaround_bin), "spy", "--url", str(path), "--plot", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "60 STATUS messages drawn" in done.stderr, done.stderr
    image = Image.open(out).convert("RGB")
    assert image.width == 1000 and image.height > 800
    colours = {c for _, c in image.getcolors(maxcolors=1 << 20)}
    green, amber, red = (60, 170, 80), (240, 170, 40), (210, 50, 40)
    assert green in colours and amber in colours and red not in colours

    # A log with no STATUS still gives a picture that says so, and a line that says why.
    empty = tmp_path / "goals.lcmlog"
    log = lcm.EventLog(str(empty), "w", overwrite=True)
    log.write_event(start * 10**6, "LOOKAROUND_GOAL", _goal(t).encode())
    log.close()
    done = subprocess.run(
        [str(lookaround_bin), "spy", "--url", str(empty), "--plot", str(tmp_path / "none.png")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0 and "no STATUS message" in done.stderr, done.stderr
