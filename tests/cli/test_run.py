"""`lookaround run` and `lookaround sim` as two processes over real loopback multicast: the daemon sends
goals, the robot follows them through several replans, objects are found, and STATUS, GOAL and
DISAGREEMENT decode in the real Python lcm with lcm-gen's types. And `lookaround demo`, the README's first
command, on the in-process carrier."""

import json
import select
import signal
import subprocess
import time

import lcm
import numpy as np


def _listen(url, channels, until, seconds):
    """Raw messages per channel until `until()` is true (or `seconds` pass)."""
    lc = lcm.LCM(url)
    got = {c: [] for c in channels}
    for channel in channels:
        lc.subscribe(channel, lambda ch, data: got[ch].append(data))
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        ready, _, _ = select.select([lc.fileno()], [], [], 0.1)
        if ready:
            lc.handle()
    return got


def test_daemon_drives_the_simulated_robot_over_lcm(lookaround_bin, lcm_py_types, udpm_url):
    t = lcm_py_types
    channels = ["LOOKAROUND_GOAL", "LOOKAROUND_STATUS", "LOOKAROUND_DISAGREEMENT", "LOOKAROUND_ODOM"]
    listener = lcm.LCM(udpm_url)  # in the group before anyone publishes
    daemon = subprocess.Popen(
        [str(lookaround_bin), "run", "--url", udpm_url, "--seconds", "120", "--log-period-s", "2"],
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(0.5)  # the daemon subscribes before the first frame
    sim = subprocess.Popen(
        [
            str(lookaround_bin),
            "sim",
            "--url",
            udpm_url,
            "--steps",
            "200",
            "--rate-hz",
            "10",
            "--walk",
            "goals",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    sim_exited = []

    def sim_done_a_while_ago():
        if sim.poll() is not None and not sim_exited:
            sim_exited.append(time.monotonic())
        return bool(sim_exited) and time.monotonic() - sim_exited[0] > 2.5  # two more STATUS

    got = _listen(udpm_url, channels, sim_done_a_while_ago, seconds=90)
    _, sim_err = sim.communicate(timeout=30)
    daemon.send_signal(signal.SIGTERM)
    _, daemon_err = daemon.communicate(timeout=30)
    del listener
    assert sim.returncode == 0, sim_err
    assert daemon.returncode == 0, daemon_err
    assert "run: stopping" in daemon_err, daemon_err

    goals = [t.goal_t.decode(d) for d in got["LOOKAROUND_GOAL"]]
    assert len(goals) >= 3, (daemon_err, sim_err)
    assert [g.replan_count for g in goals] == list(range(1, len(goals) + 1))
    for g in goals:
        assert g.policy_name == "frontier" and g.frame_id == "odom"
        assert g.num_waypoints == len(g.path_xy_m) >= 2
        assert np.allclose(g.path_xy_m[-1], [g.x_m, g.y_m])

    # The robot moved where the goals led it.
    odom = [t.odometry_t.decode(d) for d in got["LOOKAROUND_ODOM"]]
    xy = np.array([o.pose.position_m[:2] for o in odom])
    assert len(odom) == 200
    assert np.ptp(xy, axis=0).max() > 1.0, "the robot went somewhere"

    statuses = [t.status_t.decode(d) for d in got["LOOKAROUND_STATUS"]]
    assert len(statuses) >= 5
    last = statuses[-1]
    counters = {c.name: c.value for c in last.counters}
    assert last.num_counters == len(last.counters)
    assert last.frames_fused >= 190, (counters, daemon_err)
    assert last.frames_fused + last.frames_dropped <= 200
    assert counters["frames_received"] == 200
    assert counters["replans"] == len(goals)
    assert counters["objects"] > 0
    assert counters["steps"] >= 150, counters
    assert {"lcm_queue_drops", "lcm_reassembly_drops", "lcm_recv_errors"} <= set(counters)
    assert 0 < last.map_used_bytes <= last.map_budget_bytes
    stages = {s.name: s for s in last.stages}
    assert {"fuse", "arrival_to_fused", "replan"} <= set(stages)
    assert 0 < stages["fuse"].p50_ns <= stages["fuse"].p99_ns
    assert last.health in (t.status_t.HEALTH_OK, t.status_t.HEALTH_DEGRADED)
    assert "goals received" in sim_err

    maps = [t.disagreement_map_t.decode(d) for d in got["LOOKAROUND_DISAGREEMENT"]]
    assert maps, "DISAGREEMENT at its low rate"
    m = maps[-1]
    assert m.num_cells == m.size_cells**2 == len(m.disagreement) == len(m.explored)
    explored = np.array(m.explored)
    assert explored.max() == 1.0, "the agent is drawn into M"
    assert np.all((0 <= explored) & (explored <= 1)) and np.all(np.array(m.disagreement) >= 0)
    assert m.num_objects == len(m.objects) > 0
    for o in m.objects:
        assert o.num_scores == 7 and abs(sum(o.mean_class_scores) - 1) < 1e-3
        assert all(lo <= hi for lo, hi in zip(o.bbox_min_m, o.bbox_max_m, strict=True))


def test_demo_explores_and_writes_summary_picture_and_snapshot(lookaround_bin, tmp_path):
    out = tmp_path / "demo"
    run = subprocess.run(
        [str(lookaround_bin), "demo", "--steps", "120", "--carrier", "memq", "--out-dir", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    assert "in-process memq:// carrier" in run.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["carrier"] == "memq" and summary["steps"] == 120
    assert summary["frames_fused"] == 120 and summary["frames_lost"] == 0
    assert summary["replans"] >= 2 and summary["explored_m2"] > 5.0
    assert summary["targets_found"] >= 1 and summary["targets_present"] >= summary["targets_found"]
    assert len(summary["goals"]) == summary["replans"]
    assert (out / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    objects = json.loads((out / "snapshot" / "objects.json").read_text())
    assert objects, "the snapshot lists the objects found"
    for line in ("explored", "objects", "disagreement", "replans", "latency", "picture", "snapshot"):
        assert f"  {line}" in run.stdout, run.stdout


def _run_with_config(lookaround_bin, path, text):
    path.write_text(text)
    return subprocess.run(
        [str(lookaround_bin), "run", "--config", str(path), "--url", "memq://", "--seconds", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_run_names_a_missing_model(lookaround_bin, tmp_path):
    run = _run_with_config(
        lookaround_bin,
        tmp_path / "bad.toml",
        '[daemon]\npolicy = "onnx"\nmodel_path = "no/such/policy.onnx"\n',
    )
    assert run.returncode != 0
    assert "no/such/policy.onnx" in run.stderr, run.stderr


def test_run_names_an_unknown_config_key(lookaround_bin, tmp_path):
    config = tmp_path / "typo.toml"
    run = _run_with_config(lookaround_bin, config, "[daemon]\nreplan_stepz = 40\n")
    assert run.returncode != 0
    assert "replan_stepz" in run.stderr and str(config) in run.stderr, run.stderr


def test_demo_records_keyframes_that_the_official_mcap_reader_reads(lookaround_bin, lcm_py_types, tmp_path):
    from mcap.reader import make_reader

    t = lcm_py_types
    out = tmp_path / "demo"
    run = subprocess.run(
        [
            str(lookaround_bin),
            "demo",
            "--steps",
            "60",
            "--carrier",
            "memq",
            "--record",
            "--out-dir",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    queue = json.loads((out / "summary.json").read_text())["queue"]
    assert queue["keyframes"] >= 2 and queue["last_error"] is None, queue
    files = sorted((out / "queue").glob("*.mcap"))
    assert files and not list((out / "queue").glob("*.part")), "closed cleanly"
    frames, poses = [], []
    for path in files:
        with path.open("rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                assert schema.encoding == "lcm" and channel.message_encoding == "lcm"
                if channel.topic == "LOOKAROUND_RGBD":
                    assert schema.name == "lookaround.rgbd_frame_t"
                    frames.append(t.rgbd_frame_t.decode(message.data))
                elif channel.topic == "LOOKAROUND_ODOM":
                    poses.append(t.odometry_t.decode(message.data))
    assert len(frames) == len(poses) == queue["keyframes"]
    assert all(f.width * f.height * 2 == len(f.depth_z16) for f in frames)
    assert [f.stamp_ns for f in frames] == [p.stamp_ns for p in poses]
