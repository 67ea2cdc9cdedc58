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
