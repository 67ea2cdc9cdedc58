"""What pseudo-labels are worth against the simulator's truth of the same frames, pooled over label stages.

    python -m lookaround_models.detector.label_quality out/table1/cache/label/*/ --min-support 0,0.2,0.4

Each directory is a label stage of ``lookaround-table1`` or ``detector.compare`` (``pseudo/``: the map's
labels and the frames' raw detections; ``truth/``: the simulator's truth of the same frames). Per
``--min-support`` value, the labels ``lookaround-finetune --min-support`` would train on are paired one to one
with the true objects at mask IoU >= 0.5 (``stages.label_quality``, as the table's "What the labels were
worth"); the counts are pooled over the directories.
"""

import argparse
import json
from pathlib import Path

from lookaround_models.detector.finetune import PseudoLabels
from lookaround_models.detector.stages import label_quality, pseudo_detections


def pooled(label_dirs: list[Path], min_support: float) -> dict:
    """Labels, true objects, pairs and same-class pairs summed over ``label_dirs``, and the rates."""
    total = {"labels": 0, "truth": 0, "pairs": 0, "same_class": 0, "images": 0}
    for d in label_dirs:
        if min_support > 0:
            pseudo_detections(d)
        truth = json.loads((d / "truth" / "annotations.json").read_text())
        kept = PseudoLabels(d / "pseudo", min_support=min_support)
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "label_dirs", nargs="+", type=Path, help="label stage directories (pseudo/ and truth/)"
    )
    parser.add_argument("--min-support", default="0,0.2", help="comma-separated values to compare (0,0.2)")
    args = parser.parse_args(argv)
    dirs = [d for d in args.label_dirs if (d / "truth" / "annotations.json").exists()]
    if not dirs:
        raise SystemExit("no label stage directory (with pseudo/ and truth/) among the arguments")
    print(f"{len(dirs)} label stages")
    print("| --min-support | labels per frame | precision | recall | class of the pairs |")
    print("|---:|---:|---:|---:|---:|")
    for value in (float(v) for v in args.min_support.split(",")):
        q = pooled(dirs, value)
        print(
            f"| {value:g} | {q['labels_per_image']:.2f} | {q['precision']:.3f} | {q['recall']:.3f} "
            f"| {q['class_accuracy']:.3f} |"
        )


if __name__ == "__main__":
    main()
