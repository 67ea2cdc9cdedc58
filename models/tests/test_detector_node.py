"""``lookaround-detect`` over the real wire: real ``lcm`` on loopback multicast, lcm-gen types, bad frames
counted and named, SIGHUP reloads, a bad weights file stops the start; and our RLE against its definition."""

import math
import os
import signal
import subprocess
import sys
import time

import lcm
import lookaround_lcm_types as lcm_types
import numpy as np
import pytest
import torch
from lookaround_models.detector.model import DetectorConfig, build_detector, save_weights
from lookaround_models.detector.node import decode_rle, encode_rle

URL = f"udpm://239.255.76.67:{7980 + os.getpid() % 8}?ttl=0&recv_buf_size=8388608"


def test_rle_round_trip_and_definition():
    types = lcm_types.load()
    rng = np.random.default_rng(0)
    for _ in range(50):
        mask = np.zeros((24, 32), bool)
        y, x = rng.integers(0, 20), rng.integers(0, 28)
        mask[y : y + rng.integers(1, 5), x : x + rng.integers(1, 5)] = rng.random() < 0.9
        mask &= rng.random(mask.shape) < 0.8
        rle = encode_rle(mask, types)
        assert sum(rle.runs) == rle.width * rle.height
        assert np.array_equal(decode_rle(rle, 24, 32), mask)
    full = np.ones((3, 4), bool)
    assert encode_rle(full, types).runs == [0, 12]  # inside from the first pixel: a leading empty outside run
    assert encode_rle(np.zeros((3, 4), bool), types).num_runs == 0


def frame(types, seq: int, w: int = 64, h: int = 48):
    f = types.rgbd_frame_t()
    f.stamp_ns, f.sequence, f.frame_id = 1_000_000 + seq, seq, "camera_color_optical_frame"
    f.width, f.height = w, h
    f.fx_px = f.fy_px = 40.0
    f.cx_px, f.cy_px = w / 2, h / 2
    f.distortion_model, f.depth_scale_m, f.base_frame_id = "none", 0.001, "base_link"
    f.base_from_camera = types.pose3_t()
    f.base_from_camera.orientation_xyzw = [0.0, 0.0, 0.0, 1.0]
    f.color_rgb8 = np.random.default_rng(seq).integers(0, 255, w * h * 3, dtype=np.uint8).tobytes()
    f.color_size = len(f.color_rgb8)
    f.depth_z16 = bytes(w * h * 2)
    f.depth_size = len(f.depth_z16)
    return f


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp("weights") / "detector.pt"
    torch.manual_seed(0)
    config = DetectorConfig(score_thresh=0.0)
    save_weights(path, build_detector(config), config)
    return path


def test_missing_weights_stop_the_start(tmp_path):
    missing = tmp_path / "nope.pt"
    r = subprocess.run(
        [sys.executable, "-m", "lookaround_models.detector.node", "--weights", str(missing)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode != 0 and str(missing) in r.stderr and "no such file" in r.stderr
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not torch")
    r = subprocess.run(
        [sys.executable, "-m", "lookaround_models.detector.node", "--weights", str(junk)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode != 0 and str(junk) in r.stderr


def test_node_over_lcm(weights, lcm_listen, detector_node):
    types = lcm_types.load()
    got = lcm_listen(
        URL, {"LOOKAROUND_DETECTIONS": types.detections_t, "LOOKAROUND_DETECTOR_STATUS": types.status_t}
    )
    lc = lcm.LCM(URL)
    node = detector_node(weights, URL, "--score-threshold", "0.0", "--status-period-s", "0.5")
    deadline = time.monotonic() + 600
    while not got["LOOKAROUND_DETECTOR_STATUS"]:
        assert node.poll() is None, node.stderr.read()
        assert time.monotonic() < deadline, "no status from the node"
        time.sleep(0.1)

    def counters():
        s = got["LOOKAROUND_DETECTOR_STATUS"][-1]
        return {c.name: c.value for c in s.counters}, s

    def wait_for(what, pred, timeout_s=60):
        deadline = time.monotonic() + timeout_s
        while not pred():
            assert node.poll() is None, f"the node exited: {node.stderr.read()}"
            assert time.monotonic() < deadline, f"{what}: {counters()[0]}"
            time.sleep(0.1)

    # One at a time: the node keeps only the newest waiting frame (a burst is counted dropped_behind).
    bad_size = frame(types, 8)
    bad_size.color_rgb8 = bad_size.color_rgb8[:-3]
    bad_size.color_size -= 3
    nan = frame(types, 9)
    nan.fx_px = math.nan
    for counter, data in (
        ("bad_encoding", bad_size.encode()),
        ("bad_intrinsics", nan.encode()),
        ("bad_decode", b"\x00" * 40),
    ):
        lc.publish("LOOKAROUND_RGBD", data)
        wait_for(f"{counter} not counted", lambda c=counter: counters()[0].get(c, 0) >= 1)
    wait_for(
        "the bad frame not named in a status",
        lambda: any(
            "frame 9: intrinsics" in st.health_detail and st.health == st.HEALTH_DEGRADED
            for st in got["LOOKAROUND_DETECTOR_STATUS"]
        ),
    )
    good = frame(types, 7)
    lc.publish("LOOKAROUND_RGBD", good.encode())
    wait_for("no detections for the good frame", lambda: got["LOOKAROUND_DETECTIONS"])
    d = got["LOOKAROUND_DETECTIONS"][0]
    assert (d.stamp_ns, d.frame_sequence, d.width, d.height) == (good.stamp_ns, 7, 64, 48)
    assert d.class_names == ["couch", "potted_plant", "bed", "dining_table", "toilet", "tv"]
    assert d.num_detections > 0
    for det in d.detections:
        assert det.num_scores == 7 and abs(sum(det.class_scores) - 1) < 1e-4
        assert det.class_id == int(np.argmax(det.class_scores[:6]))
        assert det.score == pytest.approx(det.class_scores[det.class_id])
        assert sum(det.mask.runs) == det.mask.width * det.mask.height
    wait_for("frames_out not reported", lambda: counters()[0].get("frames_out", 0) >= 1)
    c, s = counters()
    assert c["frames_in"] == 4 and c["dropped_behind"] == 0
    assert s.stages[0].name == "detect"

    model_id = c["model_id"]
    weights.write_bytes(b"broken")  # a reload from a bad file keeps the running model
    node.send_signal(signal.SIGHUP)
    wait_for("SIGHUP with a broken file not counted", lambda: counters()[0].get("reload_failed", 0) >= 1)
    assert counters()[0]["model_id"] == model_id and node.poll() is None
    config = DetectorConfig(score_thresh=0.0)
    torch.manual_seed(1)
    save_weights(weights, build_detector(config), config)
    node.send_signal(signal.SIGHUP)
    wait_for("SIGHUP did not reload", lambda: counters()[0].get("reloads", 0) >= 1)
    assert counters()[0]["model_id"] != model_id
