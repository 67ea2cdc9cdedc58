"""The detector learns at a tiny scale: 144 simulator images, a fixed seed, a few minutes of one core.

Real programs throughout: the dataset is recorded by ``lookaround run`` + ``lookaround sim`` over loopback LCM
(``detector.dataset``), the network is trained by ``detector.train`` and scored by faster-coco-eval. The
held-out images are other frames of the same two homes (every 4th frame, the others train): a test that the
network learns what it is shown, not of generalisation, which the pretraining run measures on other homes.
"""

import csv
import json

import torch
from lookaround_models.detector import dataset, train
from lookaround_models.detector.data import load_coco
from lookaround_models.detector.evaluate import evaluate_dataset
from lookaround_models.detector.model import DetectorConfig, build_detector, load_weights


def split_frames(root, out_train, out_test):
    coco = load_coco(root)
    for out, keep in ((out_train, lambda s: s % 4 != 0), (out_test, lambda s: s % 4 == 0)):
        images = [im for im in coco["images"] if keep(im["sequence"])]
        ids = {im["id"] for im in images}
        out.mkdir(parents=True)
        (out / "images").symlink_to(root / "images")
        part = {
            **coco,
            "images": images,
            "annotations": [a for a in coco["annotations"] if a["image_id"] in ids],
        }
        (out / "annotations.json").write_text(json.dumps(part))
        assert sum(1 for a in part["annotations"] if not a["iscrowd"]) >= 10, (
            f"{out}: too few objects to learn"
        )


def test_detector_learns_at_tiny_scale(tmp_path):
    data = tmp_path / "data"
    dataset.build(
        dataset.Args(
            split="train",
            domain="A",
            homes=2,
            steps=96,
            frame_stride=1,
            rate_hz=10.0,
            jobs=2,
            port_base=7990,
            out_dir=str(data),
        )
    )
    split_frames(data / "train-A", data / "tiny-train", data / "tiny-test")

    torch.manual_seed(0)
    untrained = build_detector(DetectorConfig()).eval()
    before, _, _ = evaluate_dataset(untrained, data / "tiny-test")

    run = tmp_path / "run"
    train.train(
        train.Args(
            data_dir=str(data),
            train="tiny-train",
            val="tiny-test",
            out_dir=str(run),
            seed=0,
            total_steps=120,
            warmup_steps=10,
            lr=1e-3,
            log_every=20,
            val_every=1000,
            checkpoint_every_s=1e9,
        )
    )
    _, _, meta = load_weights(run / "last.pt")
    assert meta["step"] == 120
    # The run validates on the held-out frames at its last step (val.csv).
    after = list(csv.DictReader(open(run / "val.csv")))[-1]
    box, mask = float(after["box_ap50"]), float(after["mask_ap50"])
    print(
        f"tiny: {after['images']} held-out images, box AP50 {before['box']['ap50']:.3f} untrained -> "
        f"{box:.3f} trained; mask AP50 {before['mask']['ap50']:.3f} -> {mask:.3f}"
    )
    assert before["box"]["ap50"] < 0.05
    # The loss falls: what the network is shown, it fits.
    progress = list(csv.DictReader(open(run / "progress.csv")))
    first, last = float(progress[0]["loss"]), float(progress[-1]["loss"])
    assert last < 0.7 * first, f"loss {first:.3f} at step {progress[0]['step']} -> {last:.3f} at 120"
    # And it carries to frames it was not shown. The margin is small on purpose: 120 steps leave the network
    # far from converged, and the frames differ from run to run (the trajectory follows goals sent over the
    # network) as do the floats (another CPU). Measured (2026-12-17, seed 0): box AP50 0.003 -> 0.180,
    # mask AP50 0.000 -> 0.154 on one machine; 0.000 -> 0.052 and 0.000 -> 0.094 on CI's.
    assert box > before["box"]["ap50"] + 0.03
    assert mask > before["mask"]["ap50"] + 0.03
