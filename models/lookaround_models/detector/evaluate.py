"""Evaluation of a detector on any split and domain: box and mask mAP@50 and AP (COCO, faster-coco-eval).

    lookaround-eval-detector --weights out/det-pretrain/best.pt --datasets val-A,test-B
    python -m lookaround_models.detector.evaluate --weights ... --max-images 200

Per dataset: AP@[.5:.95] and AP@50 on boxes and on masks, overall and per class (COCO's "mAP": the mean
over the classes present in the ground truth), counted by faster-coco-eval's COCOeval (the COCO reference
algorithm; ground truth marked ``iscrowd`` is neither a hit nor a miss). Writes ``OUT_DIR/metrics.json``,
``OUT_DIR/metrics.md`` (a table) and ``OUT_DIR/<dataset>.png`` (detections beside the ground truth).
"""

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from faster_coco_eval import COCO, COCOeval_faster
from faster_coco_eval.core import mask as mask_util
from PIL import Image, ImageDraw

from lookaround_models.cli import dataclass_parser
from lookaround_models.detector.classes import CLASS_NAMES
from lookaround_models.detector.data import DetectionDataset, load_coco
from lookaround_models.detector.model import detect, load_weights

#: Colour per class id in pictures.
PALETTE = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180)]


def predict(model, dataset: DetectionDataset) -> tuple[list[dict], float]:
    """COCO result entries for every image of ``dataset`` (scores as detected, no threshold) and ms/image."""
    results = []
    t0 = time.perf_counter()
    for image_id in dataset.ids:
        rgb = torch.from_numpy(dataset.image(image_id).copy())
        for d in detect(model, rgb):
            x0, y0, x1, y1 = d.box_xyxy_px
            rle = mask_util.encode(np.asfortranarray(d.mask.numpy().astype(np.uint8)))
            rle["counts"] = rle["counts"].decode("ascii")
            results.append(
                {
                    "image_id": image_id,
                    "category_id": d.class_id,
                    "score": d.score,
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "segmentation": rle,
                    "class_scores": d.class_scores,
                }
            )
    ms = (time.perf_counter() - t0) * 1000 / max(len(dataset.ids), 1)
    return results, ms


def coco_metrics(coco_gt: dict, results: list[dict], image_ids: list[int]) -> dict:
    """Box and mask AP and AP@50, overall and per class, over ``image_ids``."""
    gt = COCO(coco_gt)
    metrics: dict = {}
    for iou_type, key in (("bbox", "box"), ("segm", "mask")):
        if results:
            dt = gt.loadRes([dict(r) for r in results])
            ev = COCOeval_faster(gt, dt, iouType=iou_type, print_function=lambda *_: None)
            ev.params.imgIds = list(image_ids)
            ev.evaluate()
            ev.accumulate()
            ev.summarize()
            precision = ev.eval["precision"]  # [iou thresholds, recall, classes, areas, max dets]
            ap, ap50 = float(ev.stats[0]), float(ev.stats[1])
        else:
            precision, ap, ap50 = None, 0.0, 0.0
        per_class = {}
        present = {
            a["category_id"]
            for a in coco_gt["annotations"]
            if a["image_id"] in set(image_ids) and not a["iscrowd"]
        }
        for k, cat in enumerate(sorted(c["id"] for c in coco_gt["categories"])):
            if cat not in present:
                continue
            if precision is None:
                per_class[CLASS_NAMES[cat]] = {"ap": 0.0, "ap50": 0.0}
                continue
            p = precision[:, :, k, 0, -1]
            p50 = precision[0, :, k, 0, -1]
            per_class[CLASS_NAMES[cat]] = {
                "ap": float(p[p > -1].mean()) if (p > -1).any() else 0.0,
                "ap50": float(p50[p50 > -1].mean()) if (p50 > -1).any() else 0.0,
            }
        # COCO gives -1 where no result or no ground truth exists; mAP is over the classes present.
        metrics[key] = {"ap": max(ap, 0.0), "ap50": max(ap50, 0.0), "per_class": per_class}
    return metrics


def _ap50(coco_gt: dict, results: list[dict], iou_type: str) -> float:
    if not results:
        return 0.0
    gt = COCO(coco_gt)
    ev = COCOeval_faster(
        gt, gt.loadRes([dict(r) for r in results]), iouType=iou_type, print_function=lambda *_: None
    )
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    return max(float(ev.stats[1]), 0.0)


def paired_bootstrap(
    coco_gt: dict,
    results_a: list[dict],
    results_b: list[dict],
    image_ids: list[int],
    resamples: int,
    seed: int = 0,
    iou_type: str = "bbox",
) -> dict:
    """AP50 of detections ``a`` and ``b`` on the same images, and the distribution of ``b - a`` over
    ``resamples`` draws of the images with replacement (one draw scores both: the test is paired).

    mAP does not split into per-image terms, so each draw is scored whole: a drawn image appears as many
    times as it was drawn, each copy a new image id with its ground truth and both detectors' results."""
    ids = list(image_ids)
    if not ids:
        raise ValueError("paired_bootstrap: no images")
    images = {im["id"]: im for im in coco_gt["images"]}
    by_image: dict[str, dict[int, list[dict]]] = {"gt": {}, "a": {}, "b": {}}
    for key, rows in (("gt", coco_gt["annotations"]), ("a", results_a), ("b", results_b)):
        for r in rows:
            by_image[key].setdefault(r["image_id"], []).append(r)

    def subset(draw) -> tuple[dict, list[dict], list[dict]]:
        gt = {**coco_gt, "images": [], "annotations": []}
        out: dict[str, list[dict]] = {"a": [], "b": []}
        for k, i in enumerate(draw):
            gt["images"].append({**images[i], "id": k})
            for a in by_image["gt"].get(i, []):
                gt["annotations"].append({**a, "id": len(gt["annotations"]) + 1, "image_id": k})
            for key in ("a", "b"):
                out[key] += [{**r, "image_id": k} for r in by_image[key].get(i, [])]
        return gt, out["a"], out["b"]

    gt, a, b = subset(ids)
    ap_a, ap_b = _ap50(gt, a, iou_type), _ap50(gt, b, iou_type)
    rng = np.random.default_rng(seed)
    diffs = []
    for _ in range(resamples):
        gt, a, b = subset(rng.choice(ids, len(ids), replace=True).tolist())
        diffs.append(_ap50(gt, b, iou_type) - _ap50(gt, a, iou_type))
    d = np.array(diffs)
    return {
        "a": ap_a,
        "b": ap_b,
        "difference": ap_b - ap_a,
        "resamples": resamples,
        "p05": float(np.percentile(d, 5)) if resamples else None,
        "p95": float(np.percentile(d, 95)) if resamples else None,
        "share_not_better": float((d <= 0).mean()) if resamples else None,
    }


def evaluate_dataset(
    model, root: Path, max_images: int = 0, seed: int = 0
) -> tuple[dict, list[dict], list[int]]:
    """Metrics of ``model`` on the dataset at ``root`` (at most ``max_images`` of its images, drawn with
    ``seed``, 0 = all)."""
    coco = load_coco(root)
    ids = [im["id"] for im in coco["images"]]
    if 0 < max_images < len(ids):
        rng = np.random.default_rng(seed)
        ids = sorted(rng.choice(ids, max_images, replace=False).tolist())
    results, ms = predict(model, DetectionDataset(root, ids))
    metrics = coco_metrics(coco, results, ids)
    metrics["images"] = len(ids)
    metrics["objects"] = sum(1 for a in coco["annotations"] if a["image_id"] in set(ids) and not a["iscrowd"])
    metrics["ms_per_image"] = ms
    return metrics, results, ids


def _draw(
    rgb: np.ndarray, items: list[tuple[int, float | None, list[float], np.ndarray]], title: str
) -> Image.Image:
    base = rgb.astype(np.float32)
    for cat, _, _, mask in items:
        base[mask] = 0.5 * base[mask] + 0.5 * np.array(PALETTE[cat], np.float32)
    im = Image.fromarray(base.astype(np.uint8))
    draw = ImageDraw.Draw(im)
    for cat, score, (x0, y0, x1, y1), _ in items:
        draw.rectangle([x0, y0, x1, y1], outline=PALETTE[cat])
        label = CLASS_NAMES[cat] + ("" if score is None else f" {score:.2f}")
        draw.text((x0 + 2, y0 + 1), label, fill=(255, 255, 255))
    draw.text((3, 3), title, fill=(255, 255, 0))
    return im


def picture(
    root: Path,
    columns: dict[str, list[dict]],
    ids: list[int],
    out: Path,
    n: int = 4,
    score_threshold: float = 0.5,
) -> None:
    """``n`` images (those with the most objects), each as ground truth | one panel per ``columns`` entry
    (title -> COCO results) with its detections above the threshold."""
    coco = load_coco(root)
    anns: dict[int, list[dict]] = {}
    for a in coco["annotations"]:
        if not a["iscrowd"]:
            anns.setdefault(a["image_id"], []).append(a)
    chosen = sorted(ids, key=lambda i: -len(anns.get(i, [])))[:n]
    ds = DetectionDataset(root, chosen)

    def box(b: list[float]) -> list[float]:
        return [b[0], b[1], b[0] + b[2], b[1] + b[3]]

    rows = []
    for image_id in chosen:
        rgb = ds.image(image_id)
        gt = [
            (a["category_id"], None, box(a["bbox"]), mask_util.decode(a["segmentation"]).astype(bool))
            for a in anns.get(image_id, [])
        ]
        row = [_draw(rgb, gt, f"truth {image_id}")]
        for title, results in columns.items():
            dt = [
                (r["category_id"], r["score"], box(r["bbox"]), mask_util.decode(r["segmentation"]) > 0)
                for r in results
                if r["image_id"] == image_id and r["score"] >= score_threshold
            ]
            row.append(_draw(rgb, dt, f"{title} >= {score_threshold}"))
        rows.append(row)
    if not rows:
        return
    w, h = rows[0][0].size
    sheet = Image.new("RGB", (len(rows[0]) * (w + 4) - 4, len(rows) * (h + 4)), (0, 0, 0))
    for i, row in enumerate(rows):
        for j, panel in enumerate(row):
            sheet.paste(panel, (j * (w + 4), i * (h + 4)))
    sheet.save(out)


def markdown(all_metrics: dict[str, dict], weights: str) -> str:
    lines = [
        f"Detector `{weights}`; COCO metrics by faster-coco-eval, in %.",
        "",
        "| dataset | images | objects | box AP50 | box AP | mask AP50 | mask AP | ms/image |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, m in all_metrics.items():
        lines.append(
            f"| {name} | {m['images']} | {m['objects']} | {100 * m['box']['ap50']:.1f} "
            f"| {100 * m['box']['ap']:.1f} "
            f"| {100 * m['mask']['ap50']:.1f} | {100 * m['mask']['ap']:.1f} | {m['ms_per_image']:.0f} |"
        )
    lines += [
        "",
        "Per class, box AP50 / mask AP50:",
        "",
        "| dataset | " + " | ".join(CLASS_NAMES) + " |",
        "|---|" + "---|" * len(CLASS_NAMES),
    ]
    for name, m in all_metrics.items():
        cells = []
        for c in CLASS_NAMES:
            b, k = m["box"]["per_class"].get(c), m["mask"]["per_class"].get(c)
            cells.append("-" if b is None else f"{100 * b['ap50']:.1f} / {100 * k['ap50']:.1f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@dataclass
class Args:
    """Arguments of one evaluation."""

    weights: str = "models/detector/offtheshelf.pt"
    """Detector weights (a file lookaround-train-detector writes)."""
    data_dir: str = "out/det-data"
    """Root of the datasets (python -m lookaround_models.detector.dataset)."""
    datasets: str = "val-A,val-B"
    """Comma-separated datasets under DATA_DIR, <split>-<domain> (the test split once per configuration)."""
    max_images: int = 0
    """Evaluate at most this many images per dataset (a seeded draw), 0 = all."""
    seed: int = 0
    """Seed of the image draw."""
    threads: int = 1
    """torch threads."""
    pictures: int = 4
    """Images per dataset in OUT_DIR/<dataset>.png (ground truth beside detections)."""
    out_dir: str = "out/det-eval"
    """Where metrics.json, metrics.md and the pictures go."""


def main(argv: list[str] | None = None) -> None:
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    torch.set_num_threads(args.threads)
    model, config, meta = load_weights(Path(args.weights))
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    all_metrics = {}
    for name in args.datasets.split(","):
        root = Path(args.data_dir) / name
        metrics, results, ids = evaluate_dataset(model, root, args.max_images, args.seed)
        all_metrics[name] = metrics
        print(
            f"{name}: box AP50 {100 * metrics['box']['ap50']:.1f}, "
            f"mask AP50 {100 * metrics['mask']['ap50']:.1f} "
            f"({metrics['images']} images, {metrics['ms_per_image']:.0f} ms/image)",
            file=sys.stderr,
        )
        if args.pictures:
            picture(root, {"detections": results}, ids, out / f"{name}.png", args.pictures)
    (out / "metrics.json").write_text(
        json.dumps(
            {"args": asdict(args), "weights_meta": meta, "config": asdict(config), "metrics": all_metrics},
            indent=1,
        )
    )
    (out / "metrics.md").write_text(markdown(all_metrics, args.weights))
    print((out / "metrics.md").read_text())


if __name__ == "__main__":
    main()
