"""The paper's map pipeline, as the authors' code builds it, timed on frames written by the map benchmark.

Per frame: erode each mask (7x7), lift every masked pixel with depth in (0.5, 15) m to world points,
voxelise at 0.05 m with the max rule (each voxel keeps the class of the highest-scoring prediction that hit
it), then label 26-connected components of equal class with
``cc3d.connected_components(..., connectivity=26)`` over the dense grid spanning the map.
Prints one JSON object with per-frame p50/p99 milliseconds.

Usage: ``.venv/bin/python tools/bench/map_peer.py DIR`` where DIR holds depth.npy, labels.npy, poses.npy,
camera.npy, det_meta.npy, det_scores.npy (written by ``cargo bench -p lookaround_map --bench map_frame``).
"""

import json
import sys
import time
from pathlib import Path

import cc3d
import numpy as np

VOXEL_M = 0.05
SCORE_THRESHOLD = 0.5
EROSION_PX = 7
DEPTH_MIN_M, DEPTH_MAX_M = 0.5, 15.0
BACKGROUND = 6


def erode(mask: np.ndarray, x0: int, y0: int, width: int, height: int) -> np.ndarray:
    """Square erosion; outside the image counts as set (OpenCV's default), outside the box as unset."""
    r = EROSION_PX // 2
    h, w = mask.shape
    padded = np.zeros((h + 2 * r, w + 2 * r), dtype=np.int32)
    padded[r : r + h, r : r + w] = mask
    ys = np.arange(-r, h + r) + y0
    xs = np.arange(-r, w + r) + x0
    padded[(ys < 0) | (ys >= height), :] = 1
    padded[:, (xs < 0) | (xs >= width)] = 1
    c = np.zeros((h + 2 * r + 1, w + 2 * r + 1), dtype=np.int32)
    c[1:, 1:] = padded.cumsum(0).cumsum(1)
    k = 2 * r + 1
    window = c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]
    return window == k * k


def main() -> None:
    d = Path(sys.argv[1])
    depth = np.load(d / "depth.npy")
    labels = np.load(d / "labels.npy")
    poses = np.load(d / "poses.npy")
    fx, fy, cx, cy, scale = np.load(d / "camera.npy")
    meta = np.load(d / "det_meta.npy")
    scores = np.load(d / "det_scores.npy")
    n, height, width = depth.shape
    keys_all = np.zeros((0, 3), dtype=np.int64)
    class_all = np.zeros(0, dtype=np.int64)
    score_all = np.zeros(0, dtype=np.float32)
    times_ms = []
    components = 0
    for i in range(n):
        t0 = time.perf_counter()
        rows = np.nonzero(meta[:, 0] == i)[0]
        pts, cls, sc = [], [], []
        rot, trans = poses[i, :3, :3], poses[i, :3, 3]
        for j in rows:
            if scores[j, 0] < SCORE_THRESHOLD:
                continue
            _, x0, y0, w, h, label = meta[j]
            vec = scores[j, 1:] / scores[j, 1:].sum()
            fg = np.delete(np.arange(len(vec)), BACKGROUND)
            c = fg[np.argmax(vec[fg])]
            mask = erode(labels[i, y0 : y0 + h, x0 : x0 + w] == label, x0, y0, width, height)
            z = depth[i, y0 : y0 + h, x0 : x0 + w].astype(np.float64) * scale
            keep = mask & (z > DEPTH_MIN_M) & (z < DEPTH_MAX_M)
            vs, us = np.nonzero(keep)
            zk = z[vs, us]
            p = np.stack([(us + x0 - cx) / fx * zk, (vs + y0 - cy) / fy * zk, zk], axis=1)
            pts.append(p @ rot.T + trans)
            cls.append(np.full(len(zk), c))
            sc.append(np.full(len(zk), vec[c], dtype=np.float32))
        if pts:
            keys = np.floor(np.concatenate(pts) / VOXEL_M).astype(np.int64)
            keys_all = np.concatenate([keys_all, keys])
            class_all = np.concatenate([class_all, np.concatenate(cls)])
            score_all = np.concatenate([score_all, np.concatenate(sc)])
            # Max rule: sort by key, then by descending score; the first of each key wins.
            order = np.lexsort((-score_all, keys_all[:, 2], keys_all[:, 1], keys_all[:, 0]))
            keys_all, class_all, score_all = (
                keys_all[order],
                class_all[order],
                score_all[order],
            )
            first = np.ones(len(keys_all), dtype=bool)
            first[1:] = np.any(keys_all[1:] != keys_all[:-1], axis=1)
            keys_all, class_all, score_all = (
                keys_all[first],
                class_all[first],
                score_all[first],
            )
        if len(keys_all):
            lo = keys_all.min(axis=0)
            dims = keys_all.max(axis=0) - lo + 1
            grid = np.zeros(tuple(dims), dtype=np.uint8)
            k = keys_all - lo
            grid[k[:, 0], k[:, 1], k[:, 2]] = class_all + 1
            components = int(cc3d.connected_components(grid, connectivity=26, return_N=True)[1])
        times_ms.append((time.perf_counter() - t0) * 1e3)
    t = np.array(times_ms)
    print(
        json.dumps(
            {
                "frames": n,
                "frame_ms_p50": float(np.percentile(t, 50)),
                "frame_ms_p99": float(np.percentile(t, 99)),
                "voxels": len(keys_all),
                "components": components,
            }
        )
    )


if __name__ == "__main__":
    main()
