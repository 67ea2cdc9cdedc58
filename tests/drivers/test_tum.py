"""`lookaround-tum` on a tiny TUM RGB-D sequence written here (the benchmark's layout: rgb/, depth/, rgb.txt,
depth.txt, groundtruth.txt): every frame and pose published exactly as written, paired as TUM's associate.py
pairs them, at the recorded pace on the host clock."""

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from lcm_listener import Listener
from lookaround_drivers.tum import base_pose
from PIL import Image

BIN = Path(sys.executable).parent
W, H = 16, 12


def _write_sequence(root: Path):
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    rgb_rows, depth_rows, truth = [], [], []
    frames = {}
    for k in range(5):
        t_rgb = 1305031102.175 + 0.1 * k
        t_depth = t_rgb + 0.004 * (k - 2)  # TUM's depth images are a few ms off the colour ones
        color = np.zeros((H, W, 3), np.uint8)
        color[..., 0], color[..., 1], color[..., 2] = k * 40, np.arange(W) * 10, np.arange(H)[:, None] * 20
        depth = (5000 + 500 * k + np.arange(W)[None, :] * 7 + np.arange(H)[:, None]).astype(np.uint16)
        Image.fromarray(color).save(root / f"rgb/{t_rgb:.6f}.png")
        Image.fromarray(depth).save(root / f"depth/{t_depth:.6f}.png")
        rgb_rows.append(f"{t_rgb:.6f} rgb/{t_rgb:.6f}.png")
        depth_rows.append(f"{t_depth:.6f} depth/{t_depth:.6f}.png")
        frames[round(t_rgb, 6)] = (color, depth)
    depth_rows.append(f"{1305031102.175 + 0.05:.6f} depth/unmatched.png")  # 50 ms from every colour image
    for k in range(50):  # 100 Hz of motion-capture poses: a slow turn while moving along x
        t = 1305031102.170 + 0.01 * k
        yaw = 0.01 * k
        truth.append((t, [0.1 * k, 0.2, 1.3], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]))
    header = "# color images\n# file: 'rgbd_dataset_freiburg1_xyz.bag'\n# timestamp filename\n"
    (root / "rgb.txt").write_text(header + "\n".join(rgb_rows) + "\n")
    (root / "depth.txt").write_text(header.replace("color", "depth") + "\n".join(depth_rows) + "\n")
    (root / "groundtruth.txt").write_text(
        "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n"
        + "".join(f"{t:.4f} {' '.join(map(str, p))} {' '.join(map(str, q))}\n" for t, p, q in truth)
    )
    return frames, truth


def test_a_tum_sequence_is_published_exactly_at_its_pace(lcm_py_types, udpm_url, tmp_path):
    t = lcm_py_types
    frames, truth = _write_sequence(tmp_path / "seq")
    listen = Listener(udpm_url, {"LOOKAROUND_RGBD": t.rgbd_frame_t, "LOOKAROUND_ODOM": t.odometry_t})
    got = listen.got
    started = time.time()
    extrinsic = "0.1,0,0.9,-0.5,0.5,-0.5,0.5"  # a level camera 0.9 m up, 10 cm ahead of the base
    driver = subprocess.Popen(
        [
            str(BIN / "lookaround-tum"),
            str(tmp_path / "seq"),
            "--camera",
            "fr3",
            "--url",
            udpm_url,
            "--base-from-camera",
            extrinsic,
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    listen.until_exit(driver, then=0.4)
    _, err = driver.communicate(timeout=10)
    assert driver.returncode == 0, err
    assert time.time() - started > 0.45, "the 0.49 s of the sequence took its time"

    rgbd, odom = got["LOOKAROUND_RGBD"], got["LOOKAROUND_ODOM"]
    assert len(rgbd) == 5 and len(odom) == 50, (len(rgbd), len(odom), err)
    assert [m.sequence for m in rgbd] == list(range(5))
    for m in rgbd:
        assert (m.width, m.height, m.fx_px, m.fy_px, m.cx_px, m.cy_px) == (W, H, 535.4, 539.2, 320.1, 247.6)
        assert m.distortion_model == "none" and m.depth_scale_m == 1 / 5000
        k = (int(np.frombuffer(m.depth_z16, "<u2")[0]) - 5000) // 500
        color, depth = list(frames.values())[k]
        assert m.color_rgb8 == color.tobytes() and m.depth_z16 == depth.astype("<u2").tobytes(), k
    # One clock offset for the whole sequence: frames and poses keep their recorded spacing.
    t0 = min(truth[0][0], 1305031102.175)
    host0 = odom[0].stamp_ns / 1e9 - (truth[0][0] - t0)
    assert started - 1 < host0 < started + 5, "on the host clock"
    for m, (tt, p, q) in zip(odom, truth, strict=True):
        assert abs(m.stamp_ns / 1e9 - host0 - (tt - t0)) < 1e-5
        position, orientation = base_pose(p, q, ([0.1, 0.0, 0.9], [-0.5, 0.5, -0.5, 0.5]))
        assert np.allclose(m.pose.position_m, position) and np.allclose(m.pose.orientation_xyzw, orientation)
    for k, m in enumerate(rgbd):
        assert abs(m.stamp_ns / 1e9 - host0 - (1305031102.175 + 0.1 * k - t0)) < 1e-5


def test_the_base_pose_composes_back_to_the_camera():
    # world_from_base · base_from_camera = world_from_camera, the ground truth.
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = rng.normal(size=3).tolist()
        q = rng.normal(size=4)
        q = (q / np.linalg.norm(q)).tolist()
        e_t = rng.normal(size=3).tolist()
        e_q = rng.normal(size=4)
        e_q = (e_q / np.linalg.norm(e_q)).tolist()
        bp, bq = base_pose(p, q, (e_t, e_q))
        from lookaround_drivers.tum import _quat_mul, _rotate

        back_p = [a + b for a, b in zip(bp, _rotate(bq, e_t), strict=True)]
        back_q = _quat_mul(bq, e_q)
        assert np.allclose(back_p, p)
        assert np.allclose(back_q, q) or np.allclose(back_q, [-v for v in q])
