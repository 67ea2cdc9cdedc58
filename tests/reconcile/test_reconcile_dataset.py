"""`lookaround reconcile`'s dataset read by the Python side: faster-coco-eval decodes every mask to the
annotation's area and box, and the detector's ``DetectionDataset`` loads it (the contract of
``models/lookaround_models/detector/data.py``). A short real session: ``lookaround demo --record`` in lockstep
over the in-process carrier, 40 steps at 320x240; plus a second, corrupt session file that must be reported
while the good one is still reconciled."""

import json
import subprocess

import numpy as np
from faster_coco_eval.core import mask as mask_util

CARRIER = ("--carrier", "memq", "--out-dir")


def test_reconciled_dataset_decodes_and_loads(lookaround_bin, tmp_path):
    config = tmp_path / "demo.toml"
    config.write_text(
        "[sim.camera]\nwidth = 320\nheight = 240\n"
        f'[queue]\ndir = "{tmp_path / "unused"}"\n[queue.keyframe]\nmax_rate_hz = 100.0\n'
    )
    demo = tmp_path / "demo"
    subprocess.run(
        [
            str(lookaround_bin),
            "demo",
            "--config",
            str(config),
            "--record",
            "--steps",
            "40",
            *CARRIER,
            str(demo),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    queue = demo / "queue"
    (queue / "session-20000101T000000Z-00000.mcap").write_bytes(b"not an mcap file at all")
    out = tmp_path / "dataset"
    run = subprocess.run(
        [str(lookaround_bin), "reconcile", "--queue", str(queue), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 2, run.stderr  # one session reconciled, one failed
    assert "session-20000101T000000Z" in run.stderr and "no map snapshot" in run.stderr, run.stderr
    coco = json.loads((out / "annotations.json").read_text())
    failed = coco["reconcile"]["sessions_failed"]
    assert [f["session"] for f in failed] == ["session-20000101T000000Z"]
    assert [c["id"] for c in coco["categories"]] == list(range(6))
    assert coco["images"] and coco["annotations"]
    for a in coco["annotations"]:
        m = mask_util.decode(a["segmentation"])
        assert m.shape == tuple(a["segmentation"]["size"])
        ys, xs = np.nonzero(m)
        assert int(m.sum()) == a["area"]
        x0, y0 = int(xs.min()), int(ys.min())
        assert [x0, y0, int(xs.max()) - x0 + 1, int(ys.max()) - y0 + 1] == a["bbox"]
        assert len(a["mean_class_scores"]) == 7 and abs(sum(a["mean_class_scores"]) - 1) < 1e-3
    for d in json.loads((out / "detections.json").read_text()):
        assert int(mask_util.decode(d["segmentation"]).sum()) > 0

    from lookaround_models.detector.data import DetectionDataset

    ds = DetectionDataset(out)
    assert len(ds) == len(coco["images"])
    labelled = next(i for i in range(len(ds)) if len(ds[i][1]["labels"]))
    image, target = ds[labelled]
    assert tuple(image.shape) == (3, 240, 320)
    assert target["masks"].shape[1:] == (240, 320)
