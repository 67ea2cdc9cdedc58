"""What pseudo-labels are worth against the simulator's truth of the same frames, pooled over label stages.

    python -m lookaround_models.detector.label_quality out/table1/cache/label/*/ --min-support 0,0.2,0.4

Each directory is a label stage of ``lookaround-table1`` or ``detector.compare`` (``pseudo/``: the map's
labels and the frames' raw detections; ``truth/``: the simulator's truth of the same frames). Per
``--min-support`` value, the labels ``lookaround-finetune --min-support`` would train on (their classes as its
``--class-from`` would make them) are paired one to one with the true objects at mask IoU >= 0.5
(``stages.label_quality``, as the table's "What the labels were worth"); the counts are pooled over the
directories. ``--under`` adds, per value, what lies under the labels: the simulator instance most of each
label's pixels fall on (from the collection's per-keyframe instance ids) — a target object (its class right
or wrong), a distractor (by kind) or background (walls and floor) — with the labels' median area.
"""

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from lookaround_models.detector.finetune import CLASS_FROM, PseudoLabels
from lookaround_models.detector.stages import keyframe_truth, label_quality, pseudo_detections


def kept_labels(label_dir: Path, min_support: float, class_from: str) -> PseudoLabels:
    """The map labels of a label stage that ``lookaround-finetune`` would train on with these flags."""
    if min_support > 0 or class_from != "map":
        pseudo_detections(label_dir)  # what both rules read
    return PseudoLabels(label_dir / "pseudo", min_support=min_support, class_from=class_from)


def pooled(label_dirs: list[Path], min_support: float, class_from: str = "map") -> dict:
    """Labels, true objects, pairs and same-class pairs summed over ``label_dirs``, and the rates."""
    total = {"labels": 0, "truth": 0, "pairs": 0, "same_class": 0, "images": 0}
    for d in label_dirs:
        truth = json.loads((d / "truth" / "annotations.json").read_text())
        kept = kept_labels(d, min_support, class_from)
        labels = {"annotations": [a for i in kept.ids for a in kept.anns[i]]}
        for k, n in label_quality(labels, truth)["counts"].items():
            total[k] += n
    return {
        **total,
        "labels_per_image": total["labels"] / max(total["images"], 1),
        "precision": total["pairs"] / max(total["labels"], 1),
        "recall": total["pairs"] / max(total["truth"], 1),
        "class_accuracy": total["same_class"] / max(total["pairs"], 1),
    }


def under(label_dirs: list[Path], min_support: float, class_from: str = "map") -> dict[str, list[int]]:
    """Label areas (pixels) by what lies under most of each label's pixels, pooled over ``label_dirs``: keys
    ``target, class right``, ``target, class wrong``, ``distractor <kind>`` and ``background``."""
    from faster_coco_eval.core import mask as mask_util

    out: dict[str, list[int]] = {}
    for d in label_dirs:
        truth_of = keyframe_truth(Path(json.loads((d / "params.json").read_text())["_collect_dir"]))
        kept = kept_labels(d, min_support, class_from)
        for image_id in kept.ids:
            if not kept.anns[image_id]:
                continue
            line, ids = truth_of(kept.images[image_id])
            instances = {i["instance_id"]: i for i in line["instances"]}
            for a in kept.anns[image_id]:
                pixels = ids[mask_util.decode(a["segmentation"]).astype(bool)]
                values, counts = np.unique(pixels, return_counts=True)
                inst = instances.get(int(values[np.argmax(counts)])) if counts.size else None
                if inst is None:
                    what = "background"
                elif inst["class_id"] is None:
                    what = f"distractor {inst['kind']}"
                else:
                    what = f"target, class {'right' if inst['class_id'] == a['category_id'] else 'wrong'}"
                out.setdefault(what, []).append(int(a["area"]))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "label_dirs", nargs="+", type=Path, help="label stage directories (pseudo/ and truth/)"
    )
    parser.add_argument("--min-support", default="0,0.2", help="comma-separated values to compare (0,0.2)")
    parser.add_argument(
        "--class-from", default="map", choices=CLASS_FROM, help="the labels' class, as lookaround-finetune's"
    )
    parser.add_argument("--under", action="store_true", help="also what lies under the labels, per value")
    args = parser.parse_args(argv)
    dirs = [d for d in args.label_dirs if (d / "truth" / "annotations.json").exists()]
    if not dirs:
        raise SystemExit("no label stage directory (with pseudo/ and truth/) among the arguments")
    print(f"{len(dirs)} label stages, classes from the {args.class_from}")
    print("| --min-support | labels per frame | precision | recall | class of the pairs |")
    print("|---:|---:|---:|---:|---:|")
    for value in (float(v) for v in args.min_support.split(",")):
        q = pooled(dirs, value, args.class_from)
        print(
            f"| {value:g} | {q['labels_per_image']:.2f} | {q['precision']:.3f} | {q['recall']:.3f} "
            f"| {q['class_accuracy']:.3f} |"
        )

    if not args.under:
        return
    for value in (float(v) for v in args.min_support.split(",")):
        areas = under(dirs, value, args.class_from)
        total = sum(len(v) for v in areas.values())
        print(f"\nWhat lies under the labels, --min-support {value:g} ({total} labels):\n")
        print("| under most of the label's pixels | labels | share | median area (px) |")
        print("|---|---:|---:|---:|")
        for what, v in sorted(areas.items(), key=lambda kv: -len(kv[1])):
            print(f"| {what} | {len(v)} | {len(v) / total:.3f} | {statistics.median(v):.0f} |")


if __name__ == "__main__":
    main()
