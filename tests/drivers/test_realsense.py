"""`lookaround-realsense` on a recording made here with pyrealsense2's software device and recorder (frames of
known depth and colour, no hardware): every frame it publishes is, byte for byte, the one recorded, with the
recording's intrinsics, depth scale and spacing, on the host clock."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from lcm_listener import Listener
from lookaround_drivers.realsense_recording import record

BIN = Path(sys.executable).parent
W, H, N = 64, 48, 12
FX, FY, CX, CY = 52.0, 51.0, 31.5, 23.5


def _images(k):
    depth = np.full((H, W), 800 + 10 * k, np.uint16)  # a wall 0.8 m + 1 cm per frame away
    ys, xs = np.mgrid[0:H, 0:W]
    color = np.stack([np.full((H, W), k), xs * 3, ys * 5], axis=-1).astype(np.uint8)
    return depth, color


def _record(path):
    """N frame pairs, 1/30 s apart on the device's clock, into a recording."""
    record(path, (_images(k) for k in range(N)), fx=FX, fy=FY, cx=CX, cy=CY)


def test_a_recording_is_published_frame_for_frame(lcm_py_types, udpm_url, tmp_path):
    t = lcm_py_types
    recording = tmp_path / "walk.db3"
    _record(recording)
    listen = Listener(udpm_url, {"LOOKAROUND_RGBD": t.rgbd_frame_t})
    started = time.time()
    driver = subprocess.Popen(
        [str(BIN / "lookaround-realsense"), "--file", str(recording), "--url", udpm_url],
        stderr=subprocess.PIPE,
        text=True,
    )
    listen.until_exit(driver)
    got = listen.got["LOOKAROUND_RGBD"]
    _, err = driver.communicate(timeout=10)
    assert driver.returncode == 0, err
    assert "the recording" in err and str(recording) in err, err
    # librealsense's playback loses the first set of a recording; every other frame arrives.
    assert len(got) >= N - 2, (len(got), err)
    assert [m.sequence for m in got] == list(range(len(got)))
    seen = []
    for m in got:
        assert (m.width, m.height, m.fx_px, m.fy_px, m.cx_px, m.cy_px) == (W, H, FX, FY, CX, CY)
        assert m.distortion_model == "none" and m.num_distortion == 0
        assert abs(m.depth_scale_m - 0.001) < 1e-9
        assert m.frame_id == "camera_color_optical_frame" and m.base_frame_id == "base_link"
        assert list(m.base_from_camera.orientation_xyzw) == [-0.5, 0.5, -0.5, 0.5]
        depth = np.frombuffer(m.depth_z16, "<u2").reshape(H, W)
        k = (int(depth[0, 0]) - 800) // 10
        expected_depth, expected_color = _images(k)
        assert np.array_equal(depth, expected_depth), k
        assert np.frombuffer(m.color_rgb8, np.uint8).reshape(H, W, 3).tobytes() == expected_color.tobytes(), k
        seen.append(k)
    assert seen == sorted(seen) and len(set(seen)) == len(seen), seen
    stamps = [m.stamp_ns / 1e9 for m in got]
    assert started - 1 < stamps[0] < started + 10, "on the host clock"
    for (ka, a), (kb, b) in zip(
        zip(seen, stamps, strict=True), zip(seen[1:], stamps[1:], strict=True), strict=False
    ):
        assert abs((b - a) - (kb - ka) / 30) < 1e-3, (ka, kb, b - a)
