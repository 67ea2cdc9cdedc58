"""Fine-tunes a deployed detector on pseudo-labels: Disagreement Reconciliation and its two baselines.

    lookaround-finetune --weights models/detector/offtheshelf.pt --labels out/reconciled --out-dir out/ft
    lookaround-finetune --method seal --weights ... --labels out/reconciled --out-dir out/ft-seal
    lookaround-finetune --method self-training --weights ... --labels out/reconciled --out-dir out/ft-st

``--labels`` is a COCO dataset directory as ``lookaround reconcile`` writes it (per annotation the object id
``u`` and the aggregated softmax λ̄_u, per image its session); a simulator dataset (``detector.dataset``)
also reads, its instance ids standing for ``u`` and one-hot classes for λ̄ (a fine-tune on ground truth).
The methods, Table 1's perception column, share everything but their labels and losses:

- ``ours``: ``L_head + L_rpn + w_im·L_im + alpha·L_distil`` on the reconciled labels (Sec. 3.2);
- ``seal``: ``L_head + L_rpn`` on the reconciled labels' hard class, box and mask (no L_im, no L_distil);
- ``self-training``: ``L_head + L_rpn`` on the detector's own detections of the same images with a score of at
  least ``--self-training-threshold``, made once at the start by the weights being fine-tuned.

``L_head`` and ``L_rpn`` are torchvision's Mask R-CNN losses; ``L_im`` and ``L_distil`` are in ``losses.py``.
Each batch holds frames of one session (object ids are a session's map's), so every triplet compares views
within a home. The triplet loss reads the box head's feature of each pseudo-label's own box (one row per
object per frame, the paper's "different views of the same object") through a linear projector trained
alongside and dropped after (the paper's ``f_fp``); its output is L2-normalised by default, since an
unnormalised linear map satisfies any margin by growing its weights (``--normalize-triplet false`` for the
paper's literal form). ``L_distil`` is averaged over every RoI the head samples, as torchvision's ``L_cls``
is, so that at alpha = 0.7 its gradient on the class head stays under L_cls's (the supplement's rule).

Both readings were chosen on val-B (2026-12-21, the frontier sessions' 704 keyframes, three seeds,
``models/eval/perception.md``): with L_distil averaged over the foreground RoIs only (``--distil-over
foreground``), 0.7·L_distil's gradient on the class head was 5.1 times L_cls's at the first batches; with the
triplet over every foreground RoI (``--triplet-on rois``: batch-hard mining picks overlapping RoIs of
neighbouring objects) L_im cost 4 points of val-B box AP50 on its own. Together, that earlier reading
scored val-B 31.2 ± 1.6 (sample s.d. over seeds); this one 36.7 ± 1.6 (SEAL perception 36.1 ± 1.8).

Optimiser: the supplement's SGD (momentum 0.9, weight decay 1e-5, batch 16), but with lr 1e-3, 4 epochs and
the backbone (MobileNetV3 + FPN) trained, chosen on val-B (2026-12-17, the ground-truth fine-tune on 500
domain-B images): the supplement's lr 1e-4 and 10 epochs with the backbone frozen (the paper fine-tunes "the
object detector's head" and the RPN) left val-B box AP50 at 26.0 (test-B 33.9 → 35.6), this setting gave 32.8
(test-B 48.4): an appearance shift lives in the backbone's features. ``--train-backbone false --lr 1e-4
--epochs 10`` is the supplement's literal form (twice as fast per image: no backward through the backbone).

Everything goes under ``--out-dir``: ``args.json``, ``progress.csv`` (per step: every loss term, images/s),
``labels.json`` for self-training (the labels it made), ``checkpoint.pt`` (every ``--checkpoint-every-s``, on
SIGTERM/SIGINT and at the end; a new start with the same directory resumes) and, once every step is done,
``finetuned.pt`` (``model.load_weights`` format; its meta names the base weights, the method and the labels).
``--max-wall-s`` stops cleanly without writing ``finetuned.pt``: a fine-tune cut short is not a candidate.
"""

import json
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from faster_coco_eval.core import mask as mask_util
from torch import nn
from torchvision.models.detection.roi_heads import fastrcnn_loss, maskrcnn_loss
from torchvision.ops import box_iou

from lookaround_models.cli import dataclass_parser
from lookaround_models.curves import Curves
from lookaround_models.detector.classes import NUM_CLASSES, NUM_SCORES, categories
from lookaround_models.detector.data import DetectionDataset, hflip, load_coco
from lookaround_models.detector.losses import batch_hard_triplet, soft_cross_entropy
from lookaround_models.detector.model import detect, from_map_order, load_weights, save_weights

METHODS = ("ours", "seal", "self-training")
DISTIL_OVER = ("foreground", "sampled")
TRIPLET_ON = ("rois", "labels")
#: Where a map label's class comes from (``--class-from``).
CLASS_FROM = ("map", "detections")
LOSS_TERMS = (
    "loss_objectness",
    "loss_rpn_box_reg",
    "loss_classifier",
    "loss_box_reg",
    "loss_mask",
    "loss_im",
    "loss_distil",
)


@dataclass
class Args:
    """Arguments of one fine-tune (every field is a ``--flag``)."""

    weights: str = "models/detector/offtheshelf.pt"
    """The detector to start from (the deployed one)."""
    labels: str = "out/reconciled"
    """Pseudo-label dataset directory (``lookaround reconcile``'s output)."""
    out_dir: str = "out/finetune"
    """Where the run's files go; a run started again with the same directory resumes."""
    method: str = "ours"
    """ours, seal or self-training."""
    alpha: float = 0.7
    """Weight of L_distil (ours only)."""
    triplet_weight: float = 1.0
    """Weight of L_im (ours only; 0 = the ablation without it)."""
    margin: float = 0.3
    """Triplet margin."""
    projector_dim: int = 128
    """Output width of the triplet's linear projector."""
    normalize_triplet: bool = True
    """L2-normalise the projector's output before distances."""
    triplet_on: str = "labels"
    """The triplet's rows: ``labels`` (the box-head feature of each pseudo-label's own box: one row per object
    per frame) or ``rois`` (every foreground RoI the head samples, each with its label's object id)."""
    self_training_threshold: float = 0.5
    """Self-training keeps its own detections with at least this score as labels."""
    epochs: float = 4.0
    """Passes over the labelled images (the supplement: 10)."""
    batch_size: int = 16
    """Images per step, all from one session."""
    lr: float = 1e-3
    """SGD's learning rate (the supplement: 1e-4; see the module's docstring)."""
    momentum: float = 0.9
    weight_decay: float = 1e-5
    grad_clip: float = 10.0
    train_backbone: bool = True
    """Train the backbone and FPN too (false: only the RPN and the RoI heads, the paper's reading)."""
    flip: bool = True
    """Mirror each image left to right with probability 0.5."""
    seed: int = 0
    """Seed of the batch order, the flips and the projector."""
    threads: int = 1
    """torch threads."""
    checkpoint_every_s: float = 300.0
    max_wall_s: float = 0.0
    """Stop cleanly after this much wall time in this process (0 = no limit); no finetuned.pt then."""
    distil_over: str = "sampled"
    """What L_distil is averaged over: ``sampled`` (every RoI the head samples, as L_cls is: a foreground RoI
    then weighs as much in both) or ``foreground`` (only the RoIs matched to a label)."""
    distil_background: bool = True
    """Keep λ̄_u's background mass in the distillation target (false: renormalised over the classes)."""
    min_support: float = 0.0
    """Map labels only (ours, seal): drop the objects that the frames' own detections confirm in less than
    this share of the keyframes they are labelled in (a detection of the frame, any class, whose box
    overlaps the label's at IoU >= 0.5; the labels' ``detections.json``, as ``lookaround reconcile`` writes
    it). 0 keeps every object (the paper)."""
    class_from: str = "map"
    """Map labels only (ours, seal): where an object's class comes from. ``map`` (the paper): ȳ_u, the map's
    max rule, and λ̄_u, the map's mean softmax. ``detections``: from the frames' own detections that confirm
    the object (as ``--min-support`` counts them): λ̄_u becomes the mean of their class scores (background
    included) and ȳ_u its largest class; objects no detection confirms keep the map's."""
    shuffle_labels: bool = False
    """A control, not a method: every label's class becomes another one (seeded), λ̄ one-hot on it; the
    candidate the nightly job's gate must refuse."""


class PseudoLabels(DetectionDataset):
    """A pseudo-label dataset: targets also carry ``object_keys`` (a dataset-wide index of (session, u); -1
    where unknown) and ``soft`` (λ̄ in torchvision's order, [N, 7]); images know their ``session``."""

    def __init__(
        self, root: Path, shuffle_seed: int | None = None, min_support: float = 0.0, class_from: str = "map"
    ):
        super().__init__(root)
        if class_from not in CLASS_FROM:
            raise SystemExit(f"--class-from {class_from!r}: expected one of {', '.join(CLASS_FROM)}")
        self.session_of: dict[int, str] = {}
        for image_id, im in self.images.items():
            self.session_of[image_id] = str(im.get("session", im.get("seed", "")))
        self.support: dict[tuple[str, int], float] = {}
        """Per object (session, u), share of its labelled frames a detection confirms (``min_support``)."""
        self.reclassed = 0
        """Confirmed objects whose class ``class_from = detections`` changed (before any ``min_support``)."""
        if min_support > 0 or class_from == "detections":
            path = self.root / "detections.json"
            if not path.exists():
                what = f"--min-support {min_support:g}" if min_support > 0 else "--class-from detections"
                raise SystemExit(f"{what}: {path} missing (lookaround reconcile writes it)")
            detections = json.loads(path.read_text())
            votes = None
            if class_from == "detections":
                if missing := sum(1 for d in detections if "class_scores" not in d):
                    raise SystemExit(
                        f"--class-from detections: {missing} detections in {path} have no class_scores"
                    )
                votes = {}
            self.support = detection_support(self.anns, self.session_of, detections, votes=votes)
            if votes is not None:
                self.reclassed = reclass(self.anns, self.session_of, votes)
        if shuffle_seed is not None:  # the control's classes are wrong whatever gave them
            shuffle_classes(self.anns, shuffle_seed)
        if min_support > 0:
            for image_id, anns in self.anns.items():
                session = self.session_of[image_id]
                anns[:] = [a for a in anns if self.support[(session, _object_id(a))] >= min_support]
        keys: dict[tuple[str, int], int] = {}
        for image_id, anns in self.anns.items():
            for a in anns:
                if (u := _object_id(a)) >= 0:
                    keys.setdefault((self.session_of[image_id], u), len(keys))
        self.keys = keys

    def __getitem__(self, index: int):
        image, target = super().__getitem__(index)
        image_id = self.ids[index]
        anns = self.anns[image_id]
        session = self.session_of[image_id]
        object_keys, soft = [], []
        for a in anns:
            object_keys.append(self.keys.get((session, _object_id(a)), -1))
            scores = a.get("mean_class_scores")
            if scores is None:
                scores = [0.0] * NUM_SCORES
                scores[a["category_id"]] = 1.0
            if len(scores) != NUM_SCORES:
                raise ValueError(
                    f"{self.root}: annotation {a['id']} has {len(scores)} mean_class_scores, "
                    f"expected {NUM_SCORES} (the classes, then background)"
                )
            soft.append(scores)
        target["object_keys"] = torch.tensor(object_keys, dtype=torch.int64)
        target["soft"] = from_map_order(torch.tensor(soft, dtype=torch.float32).reshape(-1, NUM_SCORES))
        return image, target


def _object_id(a: dict) -> int:
    u = a.get("object_id", a.get("instance_id", -1))
    return -1 if u is None else int(u)


def detection_support(
    anns: dict[int, list[dict]],
    session_of: dict[int, str],
    detections: list[dict],
    iou: float = 0.5,
    votes: dict[tuple[str, int], list[list[float]]] | None = None,
) -> dict[tuple[str, int], float]:
    """Per object (session, u) of the labels ``anns``, the share of the frames it is labelled in where one
    of the frame's ``detections`` (COCO results: ``image_id``, ``bbox``) overlaps its label box at ``iou``.
    With ``votes``, each such frame's best-overlapping detection's ``class_scores`` are appended to the
    object's list there."""
    by_image: dict[int, list[dict]] = {}
    for d in detections:
        by_image.setdefault(d["image_id"], []).append(d)
    seen: dict[tuple[str, int], list[int]] = {}
    for image_id, labels in anns.items():
        frame = by_image.get(image_id)
        if labels and frame:
            overlap = box_iou(_xyxy([a["bbox"] for a in labels]), _xyxy([d["bbox"] for d in frame]))
            best, which = overlap.max(dim=1)
        for k, a in enumerate(labels):
            key = (session_of[image_id], _object_id(a))
            hits = seen.setdefault(key, [0, 0])
            confirmed = bool(frame) and best[k] >= iou
            hits[0] += int(confirmed)
            hits[1] += 1
            if confirmed and votes is not None and key[1] >= 0:  # a label of no map object votes for none
                votes.setdefault(key, []).append(list(frame[int(which[k])]["class_scores"]))
    return {key: hit / n for key, (hit, n) in seen.items()}


def reclass(
    anns: dict[int, list[dict]], session_of: dict[int, str], votes: dict[tuple[str, int], list[list[float]]]
) -> int:
    """``--class-from detections``, in place: each voted object's labels get λ̄ = the mean of its votes'
    class scores (map order, background last) and ȳ = its largest class. Returns the objects whose class
    changed."""
    mean = {key: np.mean(np.asarray(v, dtype=np.float64), axis=0) for key, v in votes.items()}
    for key, m in mean.items():
        if m.shape != (NUM_SCORES,):
            raise ValueError(
                f"object {key}: detections with {m.shape[0]} class scores, expected {NUM_SCORES}"
            )
    changed: set[tuple[str, int]] = set()
    for image_id, labels in anns.items():
        for a in labels:
            key = (session_of[image_id], _object_id(a))
            if key not in mean:
                continue
            hard = int(np.argmax(mean[key][: NUM_SCORES - 1]))
            if hard != a["category_id"]:
                changed.add(key)
            a["category_id"] = hard
            a["mean_class_scores"] = mean[key].tolist()
    return len(changed)


def _xyxy(boxes: list[list[float]]) -> torch.Tensor:
    b = torch.tensor(boxes, dtype=torch.float64).reshape(-1, 4)
    return torch.cat([b[:, :2], b[:, :2] + b[:, 2:]], dim=1)


def shuffle_classes(anns: dict[int, list[dict]], seed: int) -> None:
    """Gives every annotation of ``anns`` (in place) a class other than its own, drawn with ``seed``, and
    λ̄ one-hot on it: labels whose boxes and masks are right and whose classes are all wrong."""
    g = np.random.default_rng(seed)
    for image_id in sorted(anns):
        for a in anns[image_id]:
            a["category_id"] = int((a["category_id"] + g.integers(1, NUM_CLASSES)) % NUM_CLASSES)
            scores = [0.0] * NUM_SCORES
            scores[a["category_id"]] = 1.0
            a["mean_class_scores"] = scores


def session_batches(dataset: PseudoLabels, batch_size: int, seed: int, epoch: int) -> list[list[int]]:
    """One epoch's batches (dataset indices): each session's frames shuffled and cut into batches of at most
    ``batch_size``, the batches of all sessions then shuffled together. A function of (seed, epoch)."""
    g = torch.Generator().manual_seed(seed * 100_003 + epoch)
    by_session: dict[str, list[int]] = {}
    for index, image_id in enumerate(dataset.ids):
        by_session.setdefault(dataset.session_of[image_id], []).append(index)
    batches = []
    for session in sorted(by_session):
        idx = by_session[session]
        order = [idx[int(i)] for i in torch.randperm(len(idx), generator=g)]
        batches += [order[i : i + batch_size] for i in range(0, len(order), batch_size)]
    return [batches[int(i)] for i in torch.randperm(len(batches), generator=g)]


def detection_losses(model, projector: nn.Module | None, images, targets, args: Args) -> dict:
    """Mask R-CNN's training losses on ``targets``, plus ``loss_im`` (when ``projector``) and
    ``loss_distil`` on the foreground RoIs, each matched to its pseudo-label as torchvision matches them."""
    images_t, targets_t = model.transform(images, targets)
    features = model.backbone(images_t.tensors)
    proposals, rpn_losses = model.rpn(images_t, features, targets_t)
    heads = model.roi_heads
    proposals, matched, labels, regression_targets = heads.select_training_samples(proposals, targets_t)
    sizes = images_t.image_sizes
    box_features = heads.box_head(heads.box_roi_pool(features, proposals, sizes))
    class_logits, box_regression = heads.box_predictor(box_features)
    loss_classifier, loss_box_reg = fastrcnn_loss(class_logits, box_regression, labels, regression_targets)

    positive = [torch.where(lab > 0)[0] for lab in labels]
    mask_proposals = [p[i] for p, i in zip(proposals, positive, strict=True)]
    positive_matched = [m[i] for m, i in zip(matched, positive, strict=True)]
    mask_logits = heads.mask_predictor(heads.mask_head(heads.mask_roi_pool(features, mask_proposals, sizes)))
    loss_mask = maskrcnn_loss(
        mask_logits,
        mask_proposals,
        [t["masks"] for t in targets_t],
        [t["labels"] for t in targets_t],
        positive_matched,
    )

    # The foreground RoIs of the whole batch, flattened like class_logits (image after image).
    offsets = np.cumsum([0] + [len(lab) for lab in labels])[:-1]
    flat = torch.cat([i + int(o) for i, o in zip(positive, offsets, strict=True)])
    soft = torch.cat([t["soft"][m] for t, m in zip(targets_t, positive_matched, strict=True)])
    losses = {
        **rpn_losses,
        "loss_classifier": loss_classifier,
        "loss_box_reg": loss_box_reg,
        "loss_mask": loss_mask,
    }
    if projector is not None:
        if args.triplet_on == "labels":
            label_boxes = [t["boxes"] for t in targets_t]
            rows = heads.box_head(heads.box_roi_pool(features, label_boxes, sizes))
            keys = torch.cat([t["object_keys"] for t in targets_t])
            frames = torch.cat([torch.full((len(b),), j) for j, b in enumerate(label_boxes)])
        else:
            rows = box_features[flat]
            keys = torch.cat([t["object_keys"][m] for t, m in zip(targets_t, positive_matched, strict=True)])
            frames = torch.cat([torch.full((len(m),), j) for j, m in enumerate(positive_matched)])
        z = projector(rows)
        if args.normalize_triplet:
            z = F.normalize(z, dim=-1)
        losses["loss_im"], _ = batch_hard_triplet(z, keys, frames, args.margin)
    losses["loss_distil"] = distillation(class_logits[flat], soft, len(class_logits), args)
    return losses


def distillation(logits: torch.Tensor, soft: torch.Tensor, sampled: int, args: Args) -> torch.Tensor:
    """``L_distil`` of the foreground RoIs' ``logits`` to their λ̄ ``soft`` (torchvision's order: background
    first), as ``args`` reads it: with or without λ̄'s background mass, averaged over the foreground RoIs or
    over all ``sampled`` RoIs of the batch."""
    if not args.distil_background:
        soft = soft.clone()
        soft[:, 0] = 0.0
        mass = soft.sum(-1, keepdim=True)
        keep = mass[:, 0] > 0
        logits, soft = logits[keep], soft[keep] / mass[keep]
    loss = soft_cross_entropy(logits, soft)
    if args.distil_over == "sampled":
        loss = loss * len(logits) / max(sampled, 1)
    return loss


def load_batch(dataset: PseudoLabels, indices: list[int], flips: list[bool]) -> tuple[list, list]:
    """The images and targets (as the model's training call takes them) of ``dataset[indices]``, each
    mirrored left to right where ``flips`` says so."""
    images, targets = [], []
    for index, flip in zip(indices, flips, strict=True):
        image, target = dataset[index]
        if flip:
            image, target = hflip(image, target)
        images.append(image)
        targets.append({k: v for k, v in target.items() if k != "image_id"})
    return images, targets


def weighted_total(losses: dict, args: Args) -> torch.Tensor:
    """The loss the step minimises: ``L_head + L_rpn`` (+ ``w_im·L_im + alpha·L_distil`` for ``ours``)."""
    total = sum(v for k, v in losses.items() if k not in ("loss_im", "loss_distil"))
    if args.method == "ours":
        total = total + args.alpha * losses["loss_distil"]
        if "loss_im" in losses:
            total = total + args.triplet_weight * losses["loss_im"]
    return total


def self_training_labels(model, root: Path, out: Path, threshold: float) -> Path:
    """A copy of the dataset at ``root`` whose annotations are ``model``'s own detections with a score of at
    least ``threshold`` (no object ids; λ̄ = the detection's own scores), written to ``out/labels.json`` with
    the images linked; returns the directory."""
    coco = load_coco(root)
    images = DetectionDataset(root)
    anns = []
    for image_id in images.ids:
        rgb = torch.from_numpy(images.image(image_id).copy())
        for d in detect(model, rgb, score_threshold=threshold):
            m = d.mask.numpy().astype(np.uint8)
            if not m.any():
                continue
            ys, xs = np.nonzero(m)
            rle = mask_util.encode(np.asfortranarray(m))
            rle["counts"] = rle["counts"].decode("ascii")
            x0, y0 = int(xs.min()), int(ys.min())
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": image_id,
                    "category_id": d.class_id,
                    "bbox": [x0, y0, int(xs.max()) + 1 - x0, int(ys.max()) + 1 - y0],
                    "area": int(m.sum()),
                    "segmentation": rle,
                    "iscrowd": 0,
                    "object_id": -1,
                    "mean_class_scores": d.class_scores,
                }
            )
    labels_dir = out / "self-training-labels"
    labels_dir.mkdir(parents=True, exist_ok=True)
    link = labels_dir / "images"
    if not link.exists():
        link.symlink_to((Path(root) / "images").resolve())
    doc = {**coco, "annotations": anns, "categories": categories()}
    (labels_dir / "annotations.json").write_text(json.dumps(doc))
    return labels_dir


def check(args: Args) -> None:
    """Refuses (SystemExit naming the flag) a method or a loss reading that does not exist."""
    for flag, value, choices in (
        ("method", args.method, METHODS),
        ("triplet-on", args.triplet_on, TRIPLET_ON),
        ("distil-over", args.distil_over, DISTIL_OVER),
        ("class-from", args.class_from, CLASS_FROM),
    ):
        if value not in choices:
            raise SystemExit(f"--{flag} {value!r}: expected one of {', '.join(choices)}")


def finetune(args: Args) -> Path | None:
    """Runs the fine-tune; returns ``finetuned.pt``, or None when it stopped early (budget, signal)."""
    check(args)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    model, config, base_meta = load_weights(Path(args.weights))
    labels_root = Path(args.labels)
    if args.method == "self-training":
        labels_root = out / "self-training-labels"
        if not (labels_root / "annotations.json").exists():
            labels_root = self_training_labels(model, Path(args.labels), out, args.self_training_threshold)
    map_labels = args.method in ("ours", "seal")
    dataset = PseudoLabels(
        labels_root,
        args.seed if args.shuffle_labels else None,
        args.min_support if map_labels else 0.0,
        args.class_from if map_labels else "map",
    )
    if not len(dataset):
        raise SystemExit(f"{labels_root}: no images to fine-tune on")
    projector = (
        nn.Linear(config.box_head_dim, args.projector_dim)
        if args.method == "ours" and args.triplet_weight > 0
        else None
    )
    for name, p in model.named_parameters():
        p.requires_grad = args.train_backbone or not name.startswith("backbone.")
    params = [p for p in model.parameters() if p.requires_grad]
    if projector is not None:
        params += list(projector.parameters())
    opt = torch.optim.SGD(params, lr=args.lr, momentum=args.momentum, weight_decay=args.weight_decay)

    steps_per_epoch = len(session_batches(dataset, args.batch_size, args.seed, 0))
    total_steps = max(1, round(args.epochs * steps_per_epoch))
    step = 0
    ckpt_path = out / "checkpoint.pt"
    if ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        for f in ("weights", "labels", "method", "seed", "batch_size"):
            if ckpt["args"][f] != getattr(args, f):
                raise SystemExit(
                    f"{ckpt_path}: --{f.replace('_', '-')} was {ckpt['args'][f]!r}, now {getattr(args, f)!r}"
                )
        model.load_state_dict(ckpt["model"])
        if projector is not None:
            projector.load_state_dict(ckpt["projector"])
        opt.load_state_dict(ckpt["optimizer"])
        step = ckpt["step"]
        print(f"resuming {out} at step {step}", flush=True)
    else:
        (out / "args.json").write_text(json.dumps(asdict(args), indent=1))
    print(
        f"finetune {args.method}: {len(dataset)} images, {len(dataset.keys)} objects from {labels_root}; "
        f"{total_steps} steps of <= {args.batch_size} ({args.epochs:g} epochs); "
        f"{'backbone trained' if args.train_backbone else 'backbone frozen'}"
        + (
            f"; {len(dataset.support) - len(dataset.keys)} of {len(dataset.support)} objects dropped, "
            f"confirmed by a detection in under {args.min_support:g} of their frames"
            if args.min_support > 0 and map_labels
            else ""
        )
        + (
            f"; classes from the confirming detections: {dataset.reclassed} confirmed objects changed class"
            if args.class_from == "detections" and map_labels
            else ""
        )
        + ("; CLASSES SHUFFLED (a control)" if args.shuffle_labels else ""),
        flush=True,
    )

    def save_checkpoint() -> None:
        tmp = ckpt_path.with_suffix(".tmp")
        blob = {
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "step": step,
            "args": asdict(args),
        }
        if projector is not None:
            blob["projector"] = projector.state_dict()
        torch.save(blob, tmp)
        tmp.replace(ckpt_path)

    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    model.train()
    if not args.train_backbone:
        model.backbone.eval()  # frozen: its norm layers too
    started = last_ckpt = time.monotonic()
    cut_short = None
    while step < total_steps:
        if stop["signal"] is not None:
            cut_short = f"signal {stop['signal']}"
            break
        if args.max_wall_s and time.monotonic() - started > args.max_wall_s:
            cut_short = f"--max-wall-s {args.max_wall_s:g}"
            break
        epoch, k = divmod(step, steps_per_epoch)
        batch_idx = session_batches(dataset, args.batch_size, args.seed, epoch)[k]
        t0 = time.monotonic()
        draws = [
            torch.Generator().manual_seed(args.seed * 1_000_003 + step * 97 + j)
            for j in range(len(batch_idx))
        ]
        flips = [args.flip and float(torch.rand((), generator=g)) < 0.5 for g in draws]
        images, targets = load_batch(dataset, batch_idx, flips)
        losses = detection_losses(model, projector, images, targets, args)
        loss = weighted_total(losses, args)
        opt.zero_grad(set_to_none=True)
        if torch.isfinite(loss):
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, args.grad_clip)
            opt.step()
        else:
            print(f"step {step}: loss {loss.item()} not finite, step skipped", file=sys.stderr, flush=True)
        step += 1
        row = {
            "step": step,
            "epoch": round(step / steps_per_epoch, 3),
            "images": len(images),
            "images_per_s": round(len(images) / max(time.monotonic() - t0, 1e-9), 3),
            "loss": round(loss.item(), 5),
            **{k2: round(losses[k2].item(), 5) for k2 in LOSS_TERMS if k2 in losses},
        }
        Curves.at(out).append("progress", row)
        print(
            f"step {step}/{total_steps} {row['images_per_s']:.2f} img/s loss {row['loss']:.3f} ("
            + " ".join(f"{k2[5:]} {row[k2]:.3f}" for k2 in LOSS_TERMS if k2 in row)
            + ")",
            flush=True,
        )
        if time.monotonic() - last_ckpt > args.checkpoint_every_s:
            save_checkpoint()
            last_ckpt = time.monotonic()
    save_checkpoint()
    if cut_short:
        print(f"stopped at step {step}/{total_steps} ({cut_short}); checkpoint {ckpt_path}", flush=True)
        return None
    path = out / "finetuned.pt"
    model.eval()
    save_weights(
        path,
        model,
        config,
        {
            "base_weights": str(args.weights),
            "base_meta": base_meta,
            "method": args.method,
            "labels": str(labels_root),
            "alpha": args.alpha if args.method == "ours" else 0.0,
            "triplet_weight": args.triplet_weight if args.method == "ours" else 0.0,
            **(
                {k: getattr(args, k) for k in ("triplet_on", "distil_over", "distil_background")}
                if args.method == "ours"
                else {}
            ),
            "min_support": args.min_support if map_labels else 0.0,
            "class_from": args.class_from if map_labels else "map",
            "steps": step,
            "epochs": args.epochs,
            "seed": args.seed,
            "shuffle_labels": args.shuffle_labels,
        },
    )
    print(f"done: {step} steps in {time.monotonic() - started:.0f} s; {path}", flush=True)
    return path


def main(argv: list[str] | None = None) -> None:
    args = Args(**vars(dataclass_parser(Args, __doc__).parse_args(argv)))
    if finetune(args) is None:
        sys.exit(3)


if __name__ == "__main__":
    main()
