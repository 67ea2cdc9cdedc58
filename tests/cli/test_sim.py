"""`lookaround sim` publishes what real drivers would: the real Python lcm decodes it with lcm-gen's types."""

import json
import select
import subprocess
import time

import lcm
import numpy as np


def _collect(url, proc, channels, seconds=30.0):
    """Every message on `channels` until `proc` exits (and a little after), decoded later."""
    lc = lcm.LCM(url)
    got = {c: [] for c in channels}
    for channel in channels:
        lc.subscribe(channel, lambda ch, data: got[ch].append(data))
    deadline = time.monotonic() + seconds
    quiet_after_exit = None
    while time.monotonic() < deadline:
        ready, _, _ = select.select([lc.fileno()], [], [], 0.1)
        if ready:
            lc.handle()
        if proc.poll() is not None:
            quiet_after_exit = quiet_after_exit or time.monotonic()
            if time.monotonic() - quiet_after_exit > 0.5:
                break
    return got


def test_sim_frames_decode_in_python_with_sizes_and_plausible_depth(lookaround_bin, lcm_py_types, udpm_url):
    t = lcm_py_types
    lc_ready = lcm.LCM(udpm_url)  # join the group before the publisher starts
    proc = subprocess.Popen(
        [str(lookaround_bin), "sim", "--steps", "6", "--walk", "spin", "--rate-hz", "4", "--url", udpm_url],
        stderr=subprocess.PIPE,
        text=True,
    )
    got = _collect(udpm_url, proc, ["LOOKAROUND_RGBD", "LOOKAROUND_ODOM", "LOOKAROUND_DETECTIONS"])
    _, err = proc.communicate(timeout=10)
    del lc_ready
    assert proc.returncode == 0, err
    assert len(got["LOOKAROUND_RGBD"]) == 6, err
    assert len(got["LOOKAROUND_ODOM"]) == 6
    assert len(got["LOOKAROUND_DETECTIONS"]) == 6

    frames = [t.rgbd_frame_t.decode(d) for d in got["LOOKAROUND_RGBD"]]
    assert [f.sequence for f in frames] == list(range(6))
    for f in frames:
        assert f.width > 0 and f.height > 0
        assert len(f.color_rgb8) == f.color_size == f.width * f.height * 3
        assert len(f.depth_z16) == f.depth_size == f.width * f.height * 2
        depth_m = np.frombuffer(f.depth_z16, dtype="<u2").astype(np.float64) * f.depth_scale_m
        valid = depth_m[depth_m > 0]
        assert valid.size > 0.5 * depth_m.size, "most pixels see a surface indoors"
        assert 0.3 < np.median(valid) < 15.0, np.median(valid)
        assert f.fx_px > 0 and abs(f.cx_px - f.width / 2) < 2
        q = np.array(f.base_from_camera.orientation_xyzw)
        assert abs(np.linalg.norm(q) - 1) < 1e-9

    for data in got["LOOKAROUND_ODOM"]:
        odom = t.odometry_t.decode(data)
        assert abs(np.linalg.norm(odom.pose.orientation_xyzw) - 1) < 1e-9
    stamps = [t.odometry_t.decode(d).stamp_ns for d in got["LOOKAROUND_ODOM"]]
    assert stamps == sorted(stamps) and stamps == [f.stamp_ns for f in frames]
    # Paced at 4 Hz the stamps follow the wall clock (they used to advance 0.5 s of simulated time per step
    # whatever the rate: 2.5 s over these six frames, ending in the receiver's future).
    span_s = (stamps[-1] - stamps[0]) / 1e9
    assert 1.0 <= span_s < 2.2, span_s
    assert stamps[-1] <= time.time_ns(), "a stamp in the future"

    n_dets = 0
    for data in got["LOOKAROUND_DETECTIONS"]:
        dets = t.detections_t.decode(data)
        assert dets.class_names == ["couch", "potted_plant", "bed", "dining_table", "toilet", "tv"]
        for d in dets.detections:
            n_dets += 1
            assert d.num_scores == 7 and abs(sum(d.class_scores) - 1) < 1e-4
            assert d.class_scores[d.class_id] == d.score and d.class_id < 6
            m = d.mask
            inside = np.repeat(np.arange(m.num_runs) % 2, m.runs).astype(bool).reshape(m.height, m.width)
            assert inside.any()
            assert 0 <= m.x0_px and m.x0_px + m.width <= dets.width
            assert 0 <= m.y0_px and m.y0_px + m.height <= dets.height
    assert n_dets > 0, "a full turn in place sees some objects"


def test_sim_exports_ground_truth_that_matches_its_frames(lookaround_bin, lcm_py_types, tmp_path):
    t = lcm_py_types
    log = tmp_path / "sim.lcmlog"
    truth = tmp_path / "truth"
    run = subprocess.run(
        [
            str(lookaround_bin),
            "sim",
            "--steps",
            "8",
            "--walk",
            "spin",
            "--rate-hz",
            "0",
            "--url",
            f"file://{log}?mode=w",
            "--truth-dir",
            str(truth),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    frames = [
        t.rgbd_frame_t.decode(e.data) for e in lcm.EventLog(str(log), "r") if e.channel == "LOOKAROUND_RGBD"
    ]
    lines = [json.loads(x) for x in (truth / "truth.jsonl").read_text().splitlines()]
    scene = json.loads((truth / "scene.json").read_text())
    assert [x["sequence"] for x in lines] == [f.sequence for f in frames] == list(range(8))
    seen_any = False
    for f, line in zip(frames, lines, strict=True):
        assert line["stamp_ns"] == f.stamp_ns
        ids = np.load(truth / line["instance_ids"])
        assert ids.dtype == np.uint16 and ids.shape == (f.height, f.width)
        for inst in line["instances"]:
            visible = ids == inst["instance_id"]
            assert visible.sum() == inst["visible_px"] > 0
            v, u = np.nonzero(visible)
            assert [u.min(), v.min(), u.max(), v.max()] == inst["visible_box"]
            assert inst["amodal_px"] >= inst["visible_px"]
            seen_any = seen_any or inst["class"] is not None
        present = set(np.unique(ids)) - {0}
        assert present == {inst["instance_id"] for inst in line["instances"]}
    assert seen_any, "a turn in place sees some target object"
    assert len(scene["objects"]) > 0
