"""``lookaround-finetune`` on a small hand-drawn pseudo-label dataset: each method runs, trains what it
should, keeps the backbone frozen, resumes, and writes weights the detector loads.

The images are drawn here (two sessions of four frames, two coloured boxes moving across a grey room), in the
exact format ``lookaround reconcile`` writes; the network is a seeded untrained one: this is a test of the
training code, not of what it learns (``test_detector_learns.py`` is that).
"""

import csv
import json
import signal
import subprocess
import sys

import numpy as np
import pytest
import torch
from faster_coco_eval.core import mask as mask_util
from lookaround_models.curves import scalars_of
from lookaround_models.detector import finetune, gradients
from lookaround_models.detector.classes import categories
from lookaround_models.detector.data import hflip
from lookaround_models.detector.losses import batch_hard_triplet
from lookaround_models.detector.model import DetectorConfig, build_detector, load_weights, save_weights
from PIL import Image

W, H = 160, 120


def draw_dataset(root):
    (root / "images").mkdir(parents=True)
    images, anns = [], []
    for s, session in enumerate(["home_a", "home_b"]):
        (root / "images" / session).mkdir()
        for seq in range(4):
            rgb = np.full((H, W, 3), 120, np.uint8)
            image_id = 100 * s + seq
            for u, (cls, colour, x0, y0) in enumerate(
                [(0, (200, 40, 40), 10, 30), (5, (40, 40, 200), 90, 50)]
            ):
                x, y = x0 + 6 * seq, y0 + 2 * seq
                m = np.zeros((H, W), np.uint8)
                m[y : y + 40, x : x + 50] = 1
                rgb[m.astype(bool)] = colour
                rle = mask_util.encode(np.asfortranarray(m))
                rle["counts"] = rle["counts"].decode("ascii")
                soft = [0.0] * 7
                soft[cls], soft[6] = 0.8, 0.2
                anns.append(
                    {
                        "id": len(anns) + 1,
                        "image_id": image_id,
                        "category_id": cls,
                        "bbox": [x, y, 50, 40],
                        "area": int(m.sum()),
                        "segmentation": rle,
                        "iscrowd": 0,
                        "object_id": 7 + u,
                        "mean_class_scores": soft,
                    }
                )
            name = f"{session}/{seq}.png"
            Image.fromarray(rgb).save(root / "images" / name)
            images.append(
                {
                    "id": image_id,
                    "file_name": name,
                    "width": W,
                    "height": H,
                    "session": session,
                    "sequence": seq,
                }
            )
    doc = {"images": images, "annotations": anns, "categories": categories()}
    (root / "annotations.json").write_text(json.dumps(doc))
    return root


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("ft")
    labels = draw_dataset(root / "labels")
    torch.manual_seed(0)
    config = DetectorConfig(backbone="mobilenet_v3_small", min_size=H, max_size=W)
    weights = root / "base.pt"
    save_weights(weights, build_detector(config), config, {"step": 0})
    return root, labels, weights


def args_for(root, labels, weights, method, **kw):
    return finetune.Args(
        weights=str(weights), labels=str(labels), out_dir=str(root / method), method=method,
        epochs=2, batch_size=4, lr=1e-3, train_backbone=False, **kw,
    )  # fmt: skip


def test_ours_trains_heads_with_both_extra_losses_and_keeps_the_backbone(setup):
    root, labels, weights = setup
    dataset = finetune.PseudoLabels(labels)
    # Object ids are per session: 2 sessions x 2 objects.
    assert len(dataset.keys) == 4
    batches = finetune.session_batches(dataset, 4, seed=0, epoch=0)
    assert sorted(len(b) for b in batches) == [4, 4]
    for b in batches:
        assert len({dataset.session_of[dataset.ids[i]] for i in b}) == 1, "a batch mixes sessions"

    path = finetune.finetune(args_for(root, labels, weights, "ours"))
    rows = list(csv.DictReader(open(root / "ours" / "progress.csv")))
    assert len(rows) == 4  # 2 epochs of 2 batches
    # The same curves for TensorBoard: every CSV column a scalar, at the rows' steps and values.
    scalars = scalars_of(root / "ours" / "tb")
    assert [s for s, _ in scalars["progress/loss"]] == [int(r["step"]) for r in rows]
    got = [v for _, v in scalars["progress/loss_im"]]
    assert np.allclose(got, [float(r["loss_im"]) for r in rows], atol=1e-5)  # float32 in the event file
    assert all(float(r["loss_im"]) >= 0 and float(r["loss_distil"]) > 0 for r in rows)
    # Every frame shows both objects, so the triplet loss has anchors; untrained features do not satisfy it.
    assert float(rows[0]["loss_im"]) > 0
    base, _, _ = load_weights(weights)
    tuned, _, meta = load_weights(path)
    assert meta["method"] == "ours" and meta["alpha"] == 0.7 and meta["steps"] == 4
    b, t = base.state_dict(), tuned.state_dict()
    assert all(torch.equal(b[k], t[k]) for k in b if k.startswith("backbone."))
    head = "roi_heads.box_predictor.cls_score.weight"
    assert not torch.equal(b[head], t[head])
    assert not torch.equal(b["rpn.head.cls_logits.weight"], t["rpn.head.cls_logits.weight"])


@pytest.mark.parametrize("triplet_on,distil_over", [("labels", "sampled"), ("rois", "foreground")])
def test_each_reading_of_the_extra_losses_trains(setup, triplet_on, distil_over):
    root, labels, weights = setup
    out = root / f"{triplet_on}-{distil_over}"
    a = args_for(root, labels, weights, "ours", triplet_on=triplet_on, distil_over=distil_over)
    a.out_dir, a.epochs = str(out), 1
    assert load_weights(finetune.finetune(a))[2]["triplet_on"] == triplet_on
    rows = list(csv.DictReader(open(out / "progress.csv")))
    # 2 steps; every frame shows both objects, each seen in the batch's other frames: the triplet has anchors.
    assert len(rows) == 2 and all(float(r["loss_im"]) > 0 for r in rows)
    if distil_over == "sampled":  # averaged over every sampled RoI, not over the few foreground ones
        assert all(0 < float(r["loss_distil"]) < float(r["loss_classifier"]) for r in rows)
    for flag, value in (("triplet_on", "boxes"), ("distil_over", "all")):
        bad = args_for(root, labels, weights, "ours", **{flag: value})
        with pytest.raises(SystemExit, match=f"--{flag.replace('_', '-')} '{value}': expected one of"):
            finetune.finetune(bad)


def test_the_triplet_reads_each_label_box_where_the_network_sees_it(setup, monkeypatch):
    """The label boxes the triplet pools are the targets' boxes after the flip and the transform's resize."""
    _, labels, _ = setup
    torch.manual_seed(0)
    config = DetectorConfig(backbone="mobilenet_v3_small", min_size=2 * H, max_size=2 * W)
    model = build_detector(config)
    model.train()
    dataset = finetune.PseudoLabels(labels)
    (image0, target0), (image1, target1) = dataset[0], dataset[1]
    image1, target1 = hflip(image1, target1)
    targets = [{k: v for k, v in t.items() if k != "image_id"} for t in (target0, target1)]
    pooled, triplet_rows = [], []
    model.roi_heads.box_roi_pool.register_forward_pre_hook(
        lambda _module, inputs: pooled.append([b.detach().clone() for b in inputs[1]])
    )

    def recording_triplet(z, keys, frames, margin):
        triplet_rows.append((keys.clone(), frames.clone()))
        return batch_hard_triplet(z, keys, frames, margin)

    monkeypatch.setattr(finetune, "batch_hard_triplet", recording_triplet)
    projector = torch.nn.Linear(config.box_head_dim, 8)
    finetune.detection_losses(model, projector, [image0, image1], targets, finetune.Args(triplet_on="labels"))
    # The second pooling is the label boxes': twice the image's size, the second frame mirrored.
    label_boxes = pooled[1]
    assert torch.allclose(label_boxes[0], 2 * target0["boxes"])
    assert torch.allclose(label_boxes[1], 2 * target1["boxes"])
    assert not torch.allclose(target1["boxes"], dataset[1][1]["boxes"]), "the flip moved the boxes"
    keys, frames = triplet_rows[0]
    assert keys.tolist() == target0["object_keys"].tolist() + target1["object_keys"].tolist()
    assert frames.tolist() == [0] * len(target0["boxes"]) + [1] * len(target1["boxes"])


def test_gradient_norms_show_the_distillation_averaged_over_sampled_rois_pulling_less(setup):
    _, labels, weights = setup

    def norms(**kw):
        a = gradients.Args(weights=str(weights), labels=str(labels), batch_size=4, batches=2, **kw)
        return gradients.measure(a)

    sampled, foreground = norms(distil_over="sampled"), norms(distil_over="foreground")
    assert set(sampled) == {"cls", "distil", "im"} and len(sampled["cls"]["all"]) == 2
    # The same batches and L_cls; the distillation's gradient scaled by the foreground share of the RoIs.
    assert sampled["cls"] == foreground["cls"]
    for group in ("class head", "all"):
        assert all(
            0 < s < f for s, f in zip(sampled["distil"][group], foreground["distil"][group], strict=True)
        )
    table = gradients.markdown(sampled)
    assert table.count("\n") == 4 and "| cls |" in table and "(1.00)" in table


def test_seal_has_no_extra_losses_and_self_training_labels_itself(setup):
    root, labels, weights = setup
    assert finetune.finetune(args_for(root, labels, weights, "seal")) is not None
    total = [float(r["loss"]) for r in csv.DictReader(open(root / "seal" / "progress.csv"))]
    head = [
        sum(float(r[k]) for k in finetune.LOSS_TERMS[:5])
        for r in csv.DictReader(open(root / "seal" / "progress.csv"))
    ]
    assert total == pytest.approx(head, rel=1e-3), "seal minimises L_head + L_rpn only"

    # An untrained network is never confident: with threshold 0 its own detections are its labels.
    path = finetune.finetune(args_for(root, labels, weights, "self-training", self_training_threshold=0.0))
    made = json.loads((root / "self-training" / "self-training-labels" / "annotations.json").read_text())
    assert made["annotations"] and all(a["object_id"] == -1 for a in made["annotations"])
    assert load_weights(path)[2]["method"] == "self-training"


def test_a_signal_stops_cleanly_and_a_new_start_resumes(setup, tmp_path):
    _, labels, weights = setup
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "lookaround_models.detector.finetune", "--weights", str(weights),
        "--labels", str(labels), "--out-dir", str(out), "--epochs", "20", "--batch-size", "4",
        "--train-backbone", "false",
    ]  # fmt: skip
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    for line in child.stdout:
        if line.startswith("step 2/"):
            child.send_signal(signal.SIGTERM)
            break
    rest = child.stdout.read()
    assert child.wait(120) == 3, rest  # stopped early: no candidate
    assert "stopped at step" in rest and not (out / "finetuned.pt").exists()
    done = int(torch.load(out / "checkpoint.pt", weights_only=False)["step"])
    assert 2 <= done < 40
    resumed = finetune.Args(
        weights=str(weights),
        labels=str(labels),
        out_dir=str(out),
        epochs=20,
        batch_size=4,
        max_wall_s=1e-9,
        train_backbone=False,
    )
    assert finetune.finetune(resumed) is None
    assert int(torch.load(out / "checkpoint.pt", weights_only=False)["step"]) == done, "resumed, then stopped"
    with pytest.raises(SystemExit, match="--method was 'ours', now 'seal'"):
        finetune.finetune(finetune.Args(**{**resumed.__dict__, "method": "seal"}))


def test_min_support_drops_the_objects_the_frames_detections_rarely_confirm(setup, tmp_path):
    # Object 7 (left box) confirmed in 3 of home_a's 4 frames and 1 of home_b's; object 8 in none but one
    # frame, where the detection is shifted to IoU 1/3 (below 0.5: not a confirmation). Shares are per
    # session: (home_a, 7) 0.75, (home_b, 7) 0.25, (home_a, 8) 0, (home_b, 8) 0.
    _, labels, weights = setup
    dataset = finetune.PseudoLabels(labels)
    box = {(a["image_id"], a["object_id"]): a["bbox"] for anns in dataset.anns.values() for a in anns}
    detections = [
        {"image_id": i, "bbox": box[(i, 7)], "score": 0.9, "category_id": 3} for i in (0, 1, 2, 100)
    ]
    x, y, w, h = box[(3, 8)]
    detections.append({"image_id": 3, "bbox": [x + w / 2, y, w, h], "score": 0.9, "category_id": 5})
    own = tmp_path / "labels"
    own.mkdir()
    for name in ("annotations.json", "images"):
        (own / name).symlink_to(labels / name)
    (own / "detections.json").write_text(json.dumps(detections))

    support = finetune.PseudoLabels(own, min_support=0.5).support
    assert support == {("home_a", 7): 0.75, ("home_b", 7): 0.25, ("home_a", 8): 0.0, ("home_b", 8): 0.0}
    kept = finetune.PseudoLabels(own, min_support=0.5)
    assert len(kept) == 8 and set(kept.keys) == {("home_a", 7)}
    assert [len(kept.anns[i]) for i in kept.ids] == [1, 1, 1, 1, 0, 0, 0, 0]
    assert len(finetune.PseudoLabels(own, min_support=0.2).keys) == 2
    with pytest.raises(SystemExit, match=r"detections\.json missing"):
        finetune.PseudoLabels(labels, min_support=0.5)
    # The fine-tune reads it for map labels and says what it dropped.
    path = finetune.finetune(args_for(tmp_path, own, weights, "seal", min_support=0.5))
    assert load_weights(path)[2]["min_support"] == 0.5


def test_class_from_detections_takes_the_confirming_detections_mean(setup, tmp_path):
    # (home_a, 7) is confirmed in frames 0, 1 and 2, twice mostly class 3 and once class 1: its λ̄ becomes
    # the mean of the three score vectors and its class 3; (home_b, 7) in frame 100 by a class-5 detection;
    # object 8 by none (one detection overlaps it at IoU 1/3): it keeps the map's class and λ̄.
    _, labels, weights = setup
    before = finetune.PseudoLabels(labels)
    box = {(a["image_id"], a["object_id"]): a["bbox"] for anns in before.anns.values() for a in anns}
    vectors = {
        0: [0, 0, 0, 0.8, 0, 0, 0.2],
        1: [0, 0, 0, 0.6, 0, 0, 0.4],
        2: [0, 0.9, 0, 0, 0, 0, 0.1],
        100: [0, 0, 0, 0, 0, 0.7, 0.3],
    }
    detections = [
        {"image_id": i, "bbox": box[(i, 7)], "score": max(v[:6]), "category_id": 0, "class_scores": v}
        for i, v in vectors.items()
    ]
    x, y, w, h = box[(3, 8)]
    shifted = [0.9, 0.02, 0.02, 0.02, 0.02, 0.02, 0.0]
    detections.append({"image_id": 3, "bbox": [x + w / 2, y, w, h], "score": 0.9, "class_scores": shifted})
    own = tmp_path / "labels"
    own.mkdir()
    for name in ("annotations.json", "images"):
        (own / name).symlink_to(labels / name)
    (own / "detections.json").write_text(json.dumps(detections))

    after = finetune.PseudoLabels(own, class_from="detections")
    mean_a = np.mean([vectors[0], vectors[1], vectors[2]], axis=0)
    expected = {("home_a", 7): (3, mean_a), ("home_b", 7): (5, np.array(vectors[100], float))}
    changed = set()
    for image_id in after.ids:
        session = after.session_of[image_id]
        for a, b in zip(after.anns[image_id], before.anns[image_id], strict=True):
            key = (session, a["object_id"])
            if key in expected:
                hard, mean = expected[key]
                assert a["category_id"] == hard, (key, a["category_id"])
                np.testing.assert_allclose(a["mean_class_scores"], mean, rtol=1e-12)
                if b["category_id"] != hard:
                    changed.add(key)
            else:
                assert (a["category_id"], a["mean_class_scores"]) == (
                    b["category_id"],
                    b["mean_class_scores"],
                )
    assert after.reclassed == len(changed)
    assert len(after.keys) == len(before.keys)  # no object dropped without --min-support
    with pytest.raises(SystemExit, match="--class-from 'votes': expected one of map, detections"):
        finetune.PseudoLabels(own, class_from="votes")
    with pytest.raises(SystemExit, match=r"--class-from detections: .*detections\.json missing"):
        finetune.PseudoLabels(labels, class_from="detections")
    # With --min-support: only (home_a, 7) (confirmed in 3 of 4 frames) is kept, with its new class and λ̄.
    both = finetune.PseudoLabels(own, min_support=0.5, class_from="detections")
    assert set(both.keys) == {("home_a", 7)}
    kept = [a for i in both.ids for a in both.anns[i]]
    assert len(kept) == 4 and all(a["category_id"] == 3 for a in kept)
    for a in kept:
        np.testing.assert_allclose(a["mean_class_scores"], mean_a, rtol=1e-12)
    # The shuffled control shuffles the classes the rule gave: every label's class differs from it.
    control = finetune.PseudoLabels(own, shuffle_seed=0, min_support=0.5, class_from="detections")
    assert set(control.keys) == {("home_a", 7)}
    assert all(a["category_id"] != 3 for i in control.ids for a in control.anns[i])
    path = finetune.finetune(args_for(tmp_path, own, weights, "seal", class_from="detections"))
    assert load_weights(path)[2]["class_from"] == "detections"


def test_label_quality_pools_what_min_support_keeps(setup, tmp_path):
    # A label stage whose map labels are the truth itself: every label pairs (precision and recall 1); with
    # --min-support 0.5 only home_a's object 7 (4 of the 16 true objects) is kept, all of it right.
    from lookaround_models.detector.label_quality import pooled

    _, labels, _ = setup
    stage = tmp_path / "stage"
    for name in ("pseudo", "truth", "reconciled"):
        (stage / name).mkdir(parents=True)
        (stage / name / "images").symlink_to(labels / "images")
        (stage / name / "annotations.json").symlink_to(labels / "annotations.json")
    boxes = {
        (a["image_id"], a["object_id"]): a["bbox"]
        for a in json.loads((labels / "annotations.json").read_text())["annotations"]
    }
    detections = [
        {"image_id": i, "bbox": boxes[(i, 7)], "score": 0.9, "category_id": 0} for i in (0, 1, 2, 3)
    ]
    (stage / "reconciled" / "detections.json").write_text(json.dumps(detections))
    every = pooled([stage], 0.0)
    assert (every["labels"], every["truth"], every["pairs"]) == (16, 16, 16)
    assert every["precision"] == every["recall"] == every["class_accuracy"] == 1.0
    kept = pooled([stage], 0.5)  # writes pseudo/detections.json from reconciled/ as the label stage would
    assert (kept["labels"], kept["pairs"], kept["recall"]) == (4, 4, 0.25)
    assert json.loads((stage / "pseudo" / "detections.json").read_text()) == detections


def test_label_quality_says_what_lies_under_the_labels(tmp_path):
    # One 8 x 8 keyframe of home 0: a couch (instance 5, class 0) in the left half, a lamp (instance 9, a
    # distractor) in the top right, background elsewhere. Four labels: on the couch as a couch, on the couch
    # as a bed, on the lamp, on the background (three of its pixels are couch: the majority decides).
    from lookaround_models.detector.label_quality import under

    ids = np.zeros((8, 8), np.uint16)
    ids[:, :4], ids[:3, 5:] = 5, 9
    collect, stage = tmp_path / "collect", tmp_path / "stage"
    (collect / "truth" / "0").mkdir(parents=True)
    np.save(collect / "truth" / "0" / "instance_ids_000003.npy", ids)
    instances = [
        {"instance_id": 5, "kind": "couch", "class_id": 0},
        {"instance_id": 9, "kind": "lamp", "class_id": None},
    ]
    line = {"sequence": 3, "instance_ids": "instance_ids_000003.npy", "instances": instances}
    (collect / "truth" / "0" / "truth.jsonl").write_text(json.dumps(line) + "\n")
    (collect / "sessions.json").write_text(json.dumps({"sessions": [{"session": "s", "seed": 0}]}))
    (stage / "pseudo").mkdir(parents=True)
    (stage / "params.json").write_text(json.dumps({"_collect_dir": str(collect)}))

    def label(n: int, category: int, rows: slice, cols: slice) -> dict:
        m = np.zeros((8, 8), np.uint8)
        m[rows, cols] = 1
        rle = mask_util.encode(np.asfortranarray(m))
        rle["counts"] = rle["counts"].decode() if isinstance(rle["counts"], bytes) else rle["counts"]
        return {"id": n, "image_id": 1, "category_id": category, "segmentation": rle, "area": int(m.sum()),
                "bbox": [0, 0, 1, 1], "iscrowd": 0, "object_id": n}  # fmt: skip

    anns = [
        label(1, 0, slice(0, 8), slice(0, 4)),
        label(2, 2, slice(4, 6), slice(1, 3)),
        label(3, 0, slice(0, 2), slice(6, 8)),
        label(4, 1, slice(5, 8), slice(3, 8)),
    ]
    image = {"id": 1, "file_name": "s/000003.png", "width": 8, "height": 8, "session": "s", "sequence": 3}
    coco = {"images": [image], "annotations": anns, "categories": []}
    (stage / "pseudo" / "annotations.json").write_text(json.dumps(coco))
    assert under([stage], 0.0) == {
        "target, class right": [32],
        "target, class wrong": [4],
        "distractor lamp": [4],
        "background": [15],
    }
