"""The daemon's frame queue as a process: `lookaround run` records a simulated robot's keyframes and map
snapshots, survives SIGKILL (the next start recovers every complete chunk), stays under its disk budget with
the oldest files deleted first, and `lookaround queue list / verify / export` read what it wrote. Files are
checked with the official Python `mcap` reader and the types the real lcm-gen makes."""

import json
import re
import signal
import subprocess
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from PIL import Image

MIB = 1 << 20
BUDGET = 512 * 1024


STEPS = 150


@pytest.fixture(scope="module")
def sim_log(lookaround_bin, tmp_path_factory):
    """150 steps of the simulated robot on a random walk as an LCM log: 160x120 RGB-D frames (so that small
    files and budgets rotate often), stamped by the wall clock as it logged them over 7.5 s (20 steps/s)."""
    tmp = tmp_path_factory.mktemp("sim")
    path = tmp / "sim.lcmlog"
    config = tmp / "sim.toml"
    config.write_text("[sim.camera]\nwidth = 160\nheight = 120\n")
    done = subprocess.run(
        [
            str(lookaround_bin),
            "sim",
            "--config",
            config,
            "--url",
            f"file://{path}?mode=w",
            "--steps",
            str(STEPS),
            "--rate-hz",
            "20",
            "--walk",
            "random",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return path


def _config(tmp_path, queue_dir, **queue):
    """A config whose [queue] keeps every fused frame (no motion or rate threshold) in small files."""
    table = {
        "dir": f'"{queue_dir}"',
        "file_max_bytes": 256 * 1024,  # a raw 160x120 RGB-D frame is 96 kB, a map snapshot about 140 kB
        "file_max_s": 1.0,  # log time (the least allowed): about 20 keyframes per file
        "budget_bytes": BUDGET,
        "free_floor_bytes": 0,
        "chunk_bytes": 4096,  # every keyframe finishes its chunk
        "map_snapshot_period_s": 2.0,  # three in the session's 7.5 s, and the session-end one
        **queue,
    }
    text = "[queue]\n" + "".join(f"{k} = {v}\n" for k, v in table.items())
    text += "[queue.keyframe]\ntravelled_m = 0.0\nturned_deg = 0.0\nmax_rate_hz = 1000.0\n"
    path = tmp_path / "lookaround.toml"
    path.write_text(text)
    return path


def _replay(sim_log, speed):
    return f"file://{sim_log}?mode=r&speed={speed}"


def _queue(lookaround_bin, *args):
    return subprocess.run(
        [str(lookaround_bin), "queue", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def _listing(lookaround_bin, queue_dir):
    done = _queue(lookaround_bin, "list", "--dir", queue_dir, "--json")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _read(path, t):
    """(topic, decoded message) of every message of a complete file, through the official reader."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None, f"{path} has no summary"
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == channel.message_encoding == "lcm"
            cls = getattr(t, schema.name.removeprefix("lookaround."))
            assert int(channel.metadata["fingerprint"], 16).to_bytes(8, "big") == message.data[:8]
            out.append((channel.topic, cls.decode(message.data)))
    return out


def _record(lookaround_bin, config, url):
    """Runs the daemon to the end of the log; returns the keyframes it handed to the queue."""
    run = subprocess.run(
        [str(lookaround_bin), "run", "--config", config, "--url", url],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    found = re.search(r"frame queue closed: (\d+) keyframes, (\d+) map snapshots", run.stderr)
    assert found, run.stderr
    return int(found[1]), int(found[2])


def test_recorded_session_lists_verifies_and_exports(lookaround_bin, lcm_py_types, sim_log, tmp_path):
    t = lcm_py_types
    queue_dir = tmp_path / "queue"
    config = _config(tmp_path, queue_dir, budget_bytes=64 * MIB)
    keyframes, snapshots_written = _record(lookaround_bin, config, _replay(sim_log, 1))
    assert keyframes >= STEPS * 0.9, "the writer keeps up with 20 keyframes/s"

    [session] = _listing(lookaround_bin, queue_dir)
    assert session["keyframes"] == keyframes
    assert session["map_snapshots"] == snapshots_written >= 2, "periodic snapshots and the session-end one"
    assert len(session["files"]) >= 6, "files rotate by log time (7.5 s of it at file_max_s = 1)"
    assert all(f["state"] == "complete" and f["stopped"] is None for f in session["files"])

    verify = _queue(lookaround_bin, "verify", "--dir", queue_dir)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert f"verified {len(session['files'])} file(s)" in verify.stdout

    # A damaged file fails verification and is named.
    damaged = tmp_path / "damaged.mcap"
    data = bytearray(open(session["files"][0]["path"], "rb").read())
    data[len(data) // 2] ^= 0xFF
    damaged.write_bytes(data)
    bad = _queue(lookaround_bin, "verify", "--dir", queue_dir, damaged)
    assert bad.returncode == 1 and f"BAD       {damaged}" in bad.stdout, bad.stdout + bad.stderr

    # Every message decodes with lcm-gen's types; the last snapshot is the session-end one and holds the map.
    messages = [m for f in session["files"] for m in _read(f["path"], t)]
    frames = [m for topic, m in messages if topic == "LOOKAROUND_RGBD"]
    snapshots = [m for topic, m in messages if topic == "LOOKAROUND_MAP"]
    assert [f.sequence for f in frames] == sorted(f.sequence for f in frames)
    assert [s.reason for s in snapshots][-1] == "session_end"
    assert {s.reason for s in snapshots[:-1]} == {"periodic"}
    last = snapshots[-1]
    assert last.stamp_ns == frames[-1].stamp_ns, "a snapshot carries the map's time: its last frame's"
    assert last.num_classes == len(last.class_names) == 7 and last.class_names[-1] == "background"
    assert last.num_cells == last.size_cells**2 == len(last.disagreement) == len(last.explored)
    assert last.num_objects == len(last.objects) > 0
    for o in last.objects:
        assert o.num_voxels == len(o.voxels) > 0 and all(len(v) == 3 for v in o.voxels)
        assert 1 <= o.num_samples == len(o.sampled_class_scores) <= o.num_observations
        assert abs(sum(o.mean_class_scores) - 1) < 1e-3 and o.entropy >= 0

    # Export: PNGs equal the recorded pixels; JSON lines carry pose and detections of the same frame.
    out = tmp_path / "export"
    export = _queue(lookaround_bin, "export", "--dir", queue_dir, "--out", out)
    assert export.returncode == 0, export.stderr
    lines = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert len(lines) == len(frames) == keyframes
    for line, frame in zip(lines[::10], frames[::10], strict=True):
        assert line["sequence"] == frame.sequence and line["stamp_ns"] == frame.stamp_ns
        rgb = np.asarray(Image.open(out / line["rgb"]))
        assert rgb.shape == (frame.height, frame.width, 3)
        assert rgb.tobytes() == frame.color_rgb8
        depth = np.asarray(Image.open(out / line["depth"])).astype("<u2")
        assert depth.tobytes() == frame.depth_z16
        # The view for people: colour where there is depth, black where there is none.
        view = np.asarray(Image.open(out / line["depth_view"]))
        assert view.shape == (frame.height, frame.width, 3)
        measured = depth != 0
        assert np.all(view[~measured] == 0) and np.all(view[measured].max(axis=-1) > 0)
        assert line["odometry"]["stamp_ns"] == frame.stamp_ns
        assert line["detections"] is None or line["detections"]["frame_sequence"] == frame.sequence
    assert sum(line["detections"] is not None for line in lines) > len(lines) / 2
    maps = [json.loads(line) for line in (out / "maps.jsonl").read_text().splitlines()]
    assert len(maps) == len(snapshots) and maps[-1]["num_objects"] == last.num_objects
    assert json.loads((out / "session.json").read_text())["skipped"] == []


def test_past_the_budget_the_oldest_files_go_first_and_the_newest_survive(
    lookaround_bin, lcm_py_types, sim_log, tmp_path
):
    queue_dir = tmp_path / "queue"
    config = _config(tmp_path, queue_dir)
    _record(lookaround_bin, config, _replay(sim_log, 1))
    [session] = _listing(lookaround_bin, queue_dir)
    files = session["files"]
    seqs = [int(f["path"].rsplit("-", 1)[1].split(".")[0]) for f in files]
    assert seqs[0] > 0, "the first files were deleted"
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "what survives is the newest, without gaps"
    assert sum(f["bytes"] for f in files) <= BUDGET
    # The newest file holds the last keyframes and the session-end snapshot.
    newest = _read(files[-1]["path"], lcm_py_types)
    assert newest[-1][0] == "LOOKAROUND_MAP" and newest[-1][1].reason == "session_end"
    frames = [m for topic, m in newest if topic == "LOOKAROUND_RGBD"]
    assert frames and frames[-1].sequence >= STEPS - 5


def test_sigkill_mid_recording_loses_at_most_the_open_chunk(
    lookaround_bin, lcm_py_types, sim_log, udpm_url, tmp_path
):
    queue_dir = tmp_path / "queue"
    config = _config(tmp_path, queue_dir)
    daemon = subprocess.Popen(
        # At half speed (15 s of log): the poll below lists the queue with a child process, which on a loaded
        # machine can be slow enough that a log played at speed 1 ends (and its last file is finished) first.
        [str(lookaround_bin), "run", "--config", config, "--url", _replay(sim_log, 0.5)],
        stderr=subprocess.PIPE,
        text=True,
    )
    listing = []
    deadline = time.monotonic() + 60
    try:
        # Until the unfinished file holds a few keyframes on disk.
        while time.monotonic() < deadline and daemon.poll() is None:
            time.sleep(0.1)
            if queue_dir.exists():
                listing = _listing(lookaround_bin, queue_dir)
                part = [f for s in listing for f in s["files"] if f["state"] == "part"]
                if part and sum(s["keyframes"] for s in listing) >= 20 and part[0]["time_range_ns"]:
                    break
    finally:
        daemon.send_signal(signal.SIGKILL)
        _, err = daemon.communicate(timeout=30)
    assert daemon.returncode == -signal.SIGKILL, f"killed mid-recording, not finished: {err}"
    newest_on_disk_ns = max(f["time_range_ns"][1] for s in listing for f in s["files"] if f["time_range_ns"])
    assert len(list(queue_dir.glob("*.mcap.part"))) == 1, "the file being written was left unfinished"

    # The next start (nothing to record: a quiet multicast group) recovers it.
    restart = subprocess.run(
        [str(lookaround_bin), "run", "--config", config, "--url", udpm_url, "--seconds", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert restart.returncode == 0, restart.stderr
    assert "frame queue: recovered" in restart.stderr, restart.stderr
    assert not list(queue_dir.glob("*.part")) and not list(queue_dir.glob("*.corrupt"))
    [session] = _listing(lookaround_bin, queue_dir)
    assert all(f["state"] == "complete" and f["stopped"] is None for f in session["files"])
    assert sum(f["bytes"] for f in session["files"]) <= BUDGET, "the budget holds across the crash"
    # Every keyframe that was on disk before the kill is still readable, and none is missing in between.
    frames = [
        m
        for f in session["files"]
        for topic, m in _read(f["path"], lcm_py_types)
        if topic == "LOOKAROUND_RGBD"
    ]
    assert frames[-1].stamp_ns >= newest_on_disk_ns
    assert [f.sequence for f in frames] == list(range(frames[0].sequence, frames[0].sequence + len(frames)))
    assert _queue(lookaround_bin, "verify", "--dir", queue_dir).returncode == 0


def _replay_into(lc, lookaround_bin, source, url, *flags):
    """Runs `lookaround replay` while `lc` handles what arrives; returns (seconds it took, its stderr)."""
    replay = subprocess.Popen(
        [str(lookaround_bin), "replay", source, "--url", url, *flags], stderr=subprocess.PIPE, text=True
    )
    started = time.monotonic()
    while replay.poll() is None and time.monotonic() - started < 60:
        lc.handle_timeout(50)
    elapsed = time.monotonic() - started
    for _ in range(5):
        lc.handle_timeout(50)
    _, err = replay.communicate(timeout=30)
    assert replay.returncode == 0, err
    return elapsed, err


def test_replay_publishes_a_recorded_session_as_it_was_recorded(
    lookaround_bin, lcm_py_types, sim_log, udpm_url, tmp_path
):
    import lcm

    queue_dir = tmp_path / "queue"
    config = _config(tmp_path, queue_dir, budget_bytes=64 * MIB)
    _record(lookaround_bin, config, _replay(sim_log, 0))
    [session] = _listing(lookaround_bin, queue_dir)
    got = {}
    lc = lcm.LCM(udpm_url)
    lc.subscribe(
        "LOOKAROUND_.*", lambda channel, data: got.setdefault(channel, []).append(data)
    ).set_queue_capacity(1000)
    # 75 s of log time at 25x: about 3 s.
    elapsed, err = _replay_into(
        lc,
        lookaround_bin,
        queue_dir,
        udpm_url,
        "--speed",
        "25",
        "--channels",
        "LOOKAROUND_(RGBD|ODOM|DETECTIONS)",
    )
    frames = [lcm_py_types.rgbd_frame_t.decode(d) for d in got.get("LOOKAROUND_RGBD", [])]
    assert len(frames) == session["keyframes"], err
    assert len(got["LOOKAROUND_ODOM"]) == session["keyframes"]
    assert "LOOKAROUND_MAP" not in got, "--channels leaves the snapshots out"
    assert [f.sequence for f in frames] == sorted(f.sequence for f in frames)
    span_s = (frames[-1].stamp_ns - frames[0].stamp_ns) / 1e9
    assert elapsed >= span_s / 25 * 0.9, f"paced by log time: {elapsed:.2f} s for {span_s:.1f} s at 25x"

    # An LCM event log replays the same way (LCM's subscriber queue holds 30 messages by default: widen it).
    odom = []
    lc.subscribe("LOOKAROUND_ODOM", lambda _c, data: odom.append(data)).set_queue_capacity(1000)
    got.clear()
    _, err = _replay_into(
        lc, lookaround_bin, sim_log, udpm_url, "--speed", "0", "--channels", "LOOKAROUND_ODOM"
    )
    assert len(odom) == STEPS and set(got) == {"LOOKAROUND_ODOM"}, err
