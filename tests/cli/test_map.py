"""`lookaround map` builds the semantic map from a log `lookaround sim` recorded and writes its snapshot."""

import json
import subprocess

import numpy as np

OBJECT_FIELDS = {
    "id",
    "class",
    "voxels",
    "centroid",
    "bbox_min",
    "bbox_max",
    "observations",
    "mean_scores",
    "scores",
}


def test_map_from_a_recorded_sim_log(lookaround_bin, tmp_path):
    log = tmp_path / "sim.lcmlog"
    subprocess.run(
        [
            str(lookaround_bin),
            "sim",
            "--steps",
            "80",
            "--walk",
            "random",
            "--rate-hz",
            "0",
            "--url",
            f"file://{log}?mode=w",
        ],
        check=True,
    )
    snap = tmp_path / "snapshot"
    out = subprocess.run(
        [str(lookaround_bin), "map", "--input", f"file://{log}?speed=0", "--snapshot-dir", str(snap)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert "80 frames received, 80 fused" in out, out

    for name in ["disagreement", "explored"]:
        grid = np.load(snap / f"{name}.npy")
        assert grid.shape == (128, 128) and grid.dtype == np.float32
        assert np.isfinite(grid).all() and grid.min() >= 0.0
        assert (snap / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    explored = np.load(snap / "explored.npy")
    # explored is a fraction of a cell; disagreement is H as the map keeps it, the per-cell sum of s(u),
    # unclipped (a cell holding several disagreeing voxels sums past 1), and only where something was seen.
    assert explored.max() <= 1.0
    assert (explored > 0).mean() > 0.01, "the robot explored something"
    disagreement = np.load(snap / "disagreement.npy")
    assert disagreement.max() > 0.0, "80 random steps in a home see something the detector is unsure of"
    assert (explored[disagreement > 0] > 0).all(), "disagreement only where the robot looked"

    objects = json.loads((snap / "objects.json").read_text())
    assert isinstance(objects, list)
    assert json.loads((snap / "map.json").read_text())["score_kind"] == "entropy"
    assert objects, "80 random steps in a home see at least one object"
    for obj in objects:
        assert OBJECT_FIELDS <= obj.keys()
        assert set(obj["scores"]) == {"entropy", "cosine", "euclidean", "count"}
        assert abs(sum(obj["mean_scores"].values()) - 1.0) < 1e-3
        assert all(
            lo <= c <= hi for lo, c, hi in zip(obj["bbox_min"], obj["centroid"], obj["bbox_max"], strict=True)
        )
        assert obj["voxels"] > 0 and obj["observations"] > 0


def test_a_bad_detection_is_dropped_by_reason_and_its_frame_fused(lookaround_bin, lcm_py_types, tmp_path):
    """In every frame with two or more detections the map uses, one gets a class vector of the wrong length:
    `lookaround map` fuses every frame (the good detections beside it) and prints the drops per reason."""
    import lcm

    t = lcm_py_types
    log = tmp_path / "sim.lcmlog"
    subprocess.run(
        [str(lookaround_bin), "sim", "--steps", "30", "--walk", "spin", "--rate-hz", "0",
         "--url", f"file://{log}?mode=w"],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    bad = tmp_path / "bad.lcmlog"
    corrupted = 0
    src, dst = lcm.EventLog(str(log), "r"), lcm.EventLog(str(bad), "w", overwrite=True)
    for e in src:
        data = e.data
        if e.channel == "LOOKAROUND_DETECTIONS":
            msg = t.detections_t.decode(data)
            # Detections under the map's score threshold (0.5) are never used, so never checked.
            used = [d for d in msg.detections if d.score >= 0.5]
            if len(used) >= 2:
                d = used[0]
                d.class_scores = [*d.class_scores, 0.0]
                d.num_scores = len(d.class_scores)
                data = msg.encode()
                corrupted += 1
        dst.write_event(e.timestamp, e.channel, data)
    src.close()
    dst.close()
    assert corrupted > 0, "a 30-step spin sees two objects at once somewhere"
    out = subprocess.run(
        [str(lookaround_bin), "map", "--input", f"file://{bad}?speed=0",
         "--snapshot-dir", str(tmp_path / "s")],
        check=True, capture_output=True, text=True, timeout=120,
    ).stdout  # fmt: skip
    assert "30 frames received, 30 fused" in out, out
    assert f"  dropped_detection_class_vector_length: {corrupted}\n" in out, out
