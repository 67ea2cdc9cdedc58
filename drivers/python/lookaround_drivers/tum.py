"""``lookaround-tum``: a sequence of the TUM RGB-D benchmark (the layout people already have: ``rgb/``,
``depth/``, ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, optionally ``associations.txt``) played as
``LOOKAROUND_RGBD`` and ``LOOKAROUND_ODOM`` at its recorded pace, as the simulator publishes them.

Pairs: ``associations.txt`` when the sequence has one (``t_rgb rgb/… t_depth depth/…``, as TUM's
``associate.py`` writes it), else every colour image with the depth image nearest in time within
``--max-difference-s`` (0.02 s, ``associate.py``'s default), each depth image used once, closest pairs first.
A frame's stamp is its colour image's. Depth PNGs go out unchanged as z16 with TUM's scale (5000 units per
metre: 0.0002 m); colour PNGs as rgb8. Intrinsics and distortion are TUM's published calibration of the
sequence's camera (``--camera fr1|fr2|fr3|ros``; ``fr3`` images are already undistorted).

Poses: ``groundtruth.txt`` is the colour camera's optical frame in the motion-capture frame; each sample goes
out as ``odometry_t`` at its own time, the base's pose ``world_from_camera · camera_from_base`` for the
``--base-from-camera`` extrinsic the frames carry (identity by default: the base is the camera), so the
daemon's composition gives the ground truth back exactly. The motion-capture frame's up axis is the
sequence's own; the daemon's floor and obstacle heights assume z up.

Clock: a sequence is from another day; its times are mapped onto the host clock with one offset, the host
time at start minus the sequence's first time, and sent when due (``--speed`` 2 plays twice as fast, its
stamps closer together in proportion). The sequence has no detections: run ``lookaround-detect`` beside it,
or ``[sync] depth_only_without_detections = true`` in the daemon for depth only.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: TUM's published calibrations (fx, fy, cx, cy, d0..d4 plumb_bob), https://cvg.cit.tum.de "File Formats".
CAMERAS = {
    "fr1": (517.3, 516.5, 318.6, 255.3, (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "fr2": (520.9, 521.0, 325.1, 249.7, (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "fr3": (535.4, 539.2, 320.1, 247.6, ()),
    "ros": (525.0, 525.0, 319.5, 239.5, ()),
}
DEPTH_SCALE_M = 1.0 / 5000.0


class SequenceError(ValueError):
    pass


def read_list(path: Path) -> list[list[str]]:
    """A TUM list file's rows (``#`` comments and blank lines left out)."""
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if line and not line.startswith("#"):
            row = line.split()
            try:
                float(row[0])
            except ValueError:
                raise SequenceError(f"{path}:{n}: {line!r} does not start with a time") from None
            rows.append(row)
    return rows


def associate(rgb: list[tuple[float, str]], depth: list[tuple[float, str]], max_difference_s: float):
    """(t_rgb, rgb file, depth file) pairs: the closest within ``max_difference_s`` first, each image once."""
    candidates = sorted(
        (abs(a - b), a, fa, b, fb) for a, fa in rgb for b, fb in depth if abs(a - b) < max_difference_s
    )
    used_rgb, used_depth, pairs = set(), set(), []
    for _, a, fa, b, fb in candidates:
        if a not in used_rgb and b not in used_depth:
            used_rgb.add(a)
            used_depth.add(b)
            pairs.append((a, fa, fb))
    return sorted(pairs)


@dataclass
class Sequence:
    root: Path
    frames: list[tuple[float, str, str]]  # (t, rgb file, depth file)
    poses: list[tuple[float, list[float], list[float]]]  # (t, position, quaternion xyzw)

    @staticmethod
    def open(root: Path, max_difference_s: float = 0.02) -> Sequence:
        if not root.is_dir():
            raise SequenceError(f"{root}: not a directory")
        assoc = root / "associations.txt"
        if assoc.exists():
            frames = sorted((float(r[0]), r[1], r[3]) for r in read_list(assoc) if len(r) >= 4)
        else:
            for name in ("rgb.txt", "depth.txt"):
                if not (root / name).exists():
                    raise SequenceError(
                        f"{root}: no {name} and no associations.txt (a TUM RGB-D sequence has them)"
                    )
            rgb = [(float(r[0]), r[1]) for r in read_list(root / "rgb.txt")]
            depth = [(float(r[0]), r[1]) for r in read_list(root / "depth.txt")]
            frames = associate(rgb, depth, max_difference_s)
        poses = []
        gt = root / "groundtruth.txt"
        if gt.exists():
            for r in read_list(gt):
                if len(r) != 8:
                    raise SequenceError(
                        f"{gt}: a row has {len(r)} values, expected 8 (t tx ty tz qx qy qz qw)"
                    )
                poses.append((float(r[0]), [float(v) for v in r[1:4]], [float(v) for v in r[4:8]]))
        if not frames:
            raise SequenceError(f"{root}: no colour image has a depth image within {max_difference_s} s")
        return Sequence(root, frames, sorted(poses))


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]


def _rotate(q, v):
    x, y, z, _ = _quat_mul(_quat_mul(q, [*v, 0.0]), [-q[0], -q[1], -q[2], q[3]])
    return [x, y, z]


def base_pose(position, quaternion, base_from_camera):
    """``world_from_base = world_from_camera · camera_from_base`` for the extrinsic ``(t, q)``."""
    t, q = base_from_camera
    q_inv = [-q[0], -q[1], -q[2], q[3]]
    t_inv = [-v for v in _rotate(q_inv, t)]  # camera_from_base
    p = [a + b for a, b in zip(position, _rotate(quaternion, t_inv), strict=True)]
    return p, _quat_mul(quaternion, q_inv)


def _image(path: Path, mode: str) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        if mode == "depth":
            if im.mode not in ("I;16", "I;16B", "I"):
                raise SequenceError(f"{path}: {im.mode} image, expected 16-bit depth")
            return np.asarray(im).astype("<u2")
        return np.asarray(im.convert("RGB"))


def run(args: argparse.Namespace) -> int:
    import lcm
    import lookaround_lcm_types

    seq = Sequence.open(args.sequence, args.max_difference_s)
    fx, fy, cx, cy, dist = CAMERAS[args.camera]
    types = lookaround_lcm_types.load()
    url = args.url if args.url is not None else os.environ.get("LCM_DEFAULT_URL", "")
    lc = lcm.LCM(url) if url else lcm.LCM()
    extrinsic = (args.base_from_camera[:3], args.base_from_camera[3:])
    events = [(t, 0, i) for i, (t, _, _) in enumerate(seq.frames)] + [
        (t, 1, i) for i, (t, _, _) in enumerate(seq.poses)
    ]
    events.sort()
    print(
        f"lookaround-tum: {seq.root}: {len(seq.frames)} frames, {len(seq.poses)} poses, "
        f"camera {args.camera}, {events[-1][0] - events[0][0]:.1f} s at speed {args.speed}, "
        f"on {args.rgbd_channel} and {args.odom_channel}",
        file=sys.stderr,
    )
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    t0, host0 = events[0][0], time.time()
    sent = {"frames": 0, "poses": 0}
    for t, kind, i in events:
        if stopping:
            break
        due = host0 + (t - t0) / args.speed
        delay = due - time.time()
        if delay > 0:
            time.sleep(delay)
        stamp_ns = round(due * 1e9)
        if kind == 1:
            _, position, quaternion = seq.poses[i]
            p, q = base_pose(position, quaternion, extrinsic)
            m = types.odometry_t()
            m.stamp_ns, m.frame_id, m.child_frame_id = stamp_ns, "world", "base_link"
            m.pose = types.pose3_t()
            m.pose.position_m, m.pose.orientation_xyzw = p, q
            m.twist = types.twist3_t()
            m.pose_covariance = [[0.0] * 6 for _ in range(6)]
            m.twist_covariance = [[0.0] * 6 for _ in range(6)]
            lc.publish(args.odom_channel, m.encode())
            sent["poses"] += 1
            continue
        _, rgb_file, depth_file = seq.frames[i]
        color = _image(seq.root / rgb_file, "rgb")
        depth = _image(seq.root / depth_file, "depth")
        if color.shape[:2] != depth.shape:
            raise SequenceError(
                f"{rgb_file} is {color.shape[1]}x{color.shape[0]}, "
                f"{depth_file} {depth.shape[1]}x{depth.shape[0]}"
            )
        m = types.rgbd_frame_t()
        m.stamp_ns, m.sequence, m.frame_id = stamp_ns, i, "camera_color_optical_frame"
        m.height, m.width = depth.shape
        m.fx_px, m.fy_px, m.cx_px, m.cy_px = fx, fy, cx, cy
        m.distortion_model = "plumb_bob" if dist else "none"
        m.distortion, m.num_distortion = list(dist), len(dist)
        m.depth_scale_m = DEPTH_SCALE_M
        m.base_frame_id = "base_link"
        m.base_from_camera = types.pose3_t()
        m.base_from_camera.position_m, m.base_from_camera.orientation_xyzw = (
            list(extrinsic[0]),
            list(extrinsic[1]),
        )
        m.color_rgb8 = color.tobytes()
        m.color_size = len(m.color_rgb8)
        m.depth_z16 = depth.tobytes()
        m.depth_size = len(m.depth_z16)
        lc.publish(args.rgbd_channel, m.encode())
        sent["frames"] += 1
    print(f"lookaround-tum: done; {sent['frames']} frames and {sent['poses']} poses sent", file=sys.stderr)
    return 0


def _extrinsic(text: str) -> list[float]:
    values = [float(v) for v in text.split(",")]
    if (
        len(values) != 7
        or not all(math.isfinite(v) for v in values)
        or abs(math.hypot(*values[3:]) - 1) > 1e-6
    ):
        raise argparse.ArgumentTypeError(f"{text!r}: expected x,y,z,qx,qy,qz,qw with a unit quaternion")
    return values


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lookaround-tum",
        description=(
            "A TUM RGB-D benchmark sequence played as LOOKAROUND_RGBD and LOOKAROUND_ODOM at its recorded\n"
            "pace, on the host clock. The poses are the ground truth's; there are no detections (run\n"
            "lookaround-detect beside it). drivers/python/README.md has the details."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "sequence", type=Path, help="the sequence's directory (rgb/, depth/, rgb.txt, depth.txt, ...)"
    )
    p.add_argument("--camera", choices=sorted(CAMERAS), default="fr1", help="whose calibration (default fr1)")
    p.add_argument("--speed", type=float, default=1.0, help="2 plays twice as fast (default 1)")
    p.add_argument("--max-difference-s", type=float, default=0.02, help="colour-depth pairing tolerance")
    p.add_argument(
        "--base-from-camera",
        type=_extrinsic,
        default=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        help="x,y,z,qx,qy,qz,qw of the camera on the base (default: identity)",
    )
    p.add_argument("--url", help="LCM URL (default: $LCM_DEFAULT_URL, else LCM's own)")
    p.add_argument("--rgbd-channel", default="LOOKAROUND_RGBD")
    p.add_argument("--odom-channel", default="LOOKAROUND_ODOM")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not (math.isfinite(args.speed) and args.speed > 0):
        print(f"lookaround-tum: error: --speed {args.speed}: expected a number above 0", file=sys.stderr)
        return 2
    try:
        return run(args)
    except (SequenceError, OSError) as e:
        print(f"lookaround-tum: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
