"""The learned detector: torchvision's Mask R-CNN on a MobileNetV3 + FPN, sized for two CPU cores.

Built with no downloaded weights (``weights=None, weights_backbone=None``: every weight comes from our own
training). Against torchvision's ``maskrcnn_mobilenet``-style defaults:

- **a finer FPN**: torchvision's MobileNetV3 FPN takes only the last two stages (both at stride 32); ours
  takes strides 8, 16 and 32 (+ a max-pooled level at 64), since objects at 320x240 are often 10-30 px;
- **trainable normalisation** (``norm="group"``: GroupNorm everywhere, independent of the batch of 2-4 images
  a CPU step takes; ``"batch"``: BatchNorm2d, trained): the frozen BatchNorm torchvision uses for pretrained
  backbones would be an identity here;
- **CPU-sane counts**: at most 600/300 RPN proposals per level before NMS, 300/100 kept (train/test), 128
  anchors and 128 RoIs sampled per image, a 256-d box head, a 4 x 64 mask head, native 320x240 input
  (torchvision would resize to 800 px);
- **the whole class-probability vector per detection**: torchvision's postprocessing turns each proposal into
  one detection per class and keeps one score; :class:`ScoredRoIHeads` keeps one detection per proposal
  (its most likely non-background class) with its softmax over all classes, its box-head feature (for the
  triplet loss of the fine-tune), its box (regressed for that class) and its mask.

Score vectors leave this module in the map's order, background last (:func:`to_map_order` and
:func:`from_map_order`, the one place where torchvision's "background 0, class c at c + 1" is converted).
"""

from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models import mobilenet_v3_large, mobilenet_v3_small
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.roi_heads import RoIHeads, maskrcnn_inference
from torchvision.models.detection.rpn import RPNHead
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops import boxes as box_ops

from lookaround_models.detector.classes import CLASS_NAMES, NUM_CLASSES

#: Format tag of the weights files this module writes and reads.
WEIGHTS_FORMAT = "lookaround-detector-v1"


@dataclass
class DetectorConfig:
    """The detector's architecture; saved with the weights, so a weights file rebuilds its own network."""

    backbone: str = "mobilenet_v3_large"
    """mobilenet_v3_large or mobilenet_v3_small (torchvision, built with weights=None)."""
    norm: str = "group"
    """Normalisation of backbone, FPN and mask head: group (GroupNorm, 8 groups) or batch (BatchNorm2d)."""
    returned_stages: list[int] = field(default_factory=lambda: [2, 3, 5])
    """Backbone stages fed to the FPN (torchvision's stage numbering; 2, 3, 5 = strides 8, 16, 32)."""
    fpn_channels: int = 128
    """Channels of every FPN level."""
    anchor_sizes: list[list[int]] = field(default_factory=lambda: [[16, 24], [32, 48], [64, 96], [128, 192]])
    """Anchor sizes per FPN level, px (the last level is the max-pooled one)."""
    aspect_ratios: list[float] = field(default_factory=lambda: [0.5, 1.0, 2.0])
    """Anchor aspect ratios (height / width), the same at every level."""
    min_size: int = 240
    """Shorter image side the network sees, px (torchvision's transform resizes to it)."""
    max_size: int = 320
    """Longer image side at most, px."""
    rpn_pre_nms_train: int = 600
    rpn_pre_nms_test: int = 300
    rpn_post_nms_train: int = 300
    rpn_post_nms_test: int = 100
    rpn_batch_per_image: int = 128
    box_batch_per_image: int = 128
    box_head_dim: int = 256
    """Width of the box head's two layers; its output is the detection's feature."""
    mask_head_layers: list[int] = field(default_factory=lambda: [64, 64, 64, 64])
    score_thresh: float = 0.05
    """Detections whose best class probability is below this are not returned."""
    nms_thresh: float = 0.5
    """Class-wise NMS IoU of the final detections."""
    detections_per_image: int = 30


def _norm_layer(kind: str):
    if kind == "group":
        return lambda channels: nn.GroupNorm(8 if channels % 8 == 0 else 1, channels)
    if kind == "batch":
        return nn.BatchNorm2d
    raise ValueError(f"norm {kind!r}: expected group or batch")


def _backbone(config: DetectorConfig) -> BackboneWithFPN:
    builders = {"mobilenet_v3_large": mobilenet_v3_large, "mobilenet_v3_small": mobilenet_v3_small}
    if config.backbone not in builders:
        raise ValueError(f"backbone {config.backbone!r}: expected one of {sorted(builders)}")
    norm = _norm_layer(config.norm)
    features = builders[config.backbone](weights=None, norm_layer=norm).features
    # Stage k ends at the k-th block that changes the stride (the stem is stage 0, the last block the last).
    stages = [0] + [i for i, b in enumerate(features) if getattr(b, "_is_cn", False)] + [len(features) - 1]
    if (
        not config.returned_stages
        or max(config.returned_stages) >= len(stages)
        or min(config.returned_stages) < 0
    ):
        raise ValueError(f"returned_stages {config.returned_stages}: stages are 0..{len(stages) - 1}")
    return_layers = {str(stages[k]): str(i) for i, k in enumerate(config.returned_stages)}
    in_channels = [features[stages[k]].out_channels for k in config.returned_stages]
    return BackboneWithFPN(features, return_layers, in_channels, config.fpn_channels, norm_layer=norm)


class ScoredRoIHeads(RoIHeads):
    """Torchvision's RoI heads (training unchanged) whose inference keeps, per detection, the softmax over
    every class (``class_probs``, torchvision order: background 0) and the box-head feature (``features``)."""

    def forward(self, features, proposals, image_shapes, targets=None):
        if self.training:
            return super().forward(features, proposals, image_shapes, targets)
        box_features = self.box_head(self.box_roi_pool(features, proposals, image_shapes))
        class_logits, box_regression = self.box_predictor(box_features)
        probs = F.softmax(class_logits, -1)
        boxes_all = self.box_coder.decode(box_regression, proposals)  # [N, classes, 4]
        per_image = [len(p) for p in proposals]
        result = []
        for p, boxes, feats, shape in zip(
            probs.split(per_image),
            boxes_all.split(per_image),
            box_features.split(per_image),
            image_shapes,
            strict=True,
        ):
            score, label = p[:, 1:].max(-1)
            label = label + 1
            box = box_ops.clip_boxes_to_image(boxes[torch.arange(len(label)), label], shape)
            keep = torch.where(score > self.score_thresh)[0]
            keep = keep[box_ops.remove_small_boxes(box[keep], min_size=1e-2)]
            keep = keep[box_ops.batched_nms(box[keep], score[keep], label[keep], self.nms_thresh)]
            keep = keep[: self.detections_per_img]
            result.append(
                {
                    "boxes": box[keep],
                    "labels": label[keep],
                    "scores": score[keep],
                    "class_probs": p[keep],
                    "features": feats[keep],
                }
            )
        mask_logits = self.mask_predictor(
            self.mask_head(self.mask_roi_pool(features, [r["boxes"] for r in result], image_shapes))
        )
        for r, m in zip(result, maskrcnn_inference(mask_logits, [r["labels"] for r in result]), strict=True):
            r["masks"] = m
        return result, {}


def build_detector(config: DetectorConfig | None = None) -> MaskRCNN:
    """Mask R-CNN for the six classes + background, randomly initialised (no downloaded weights)."""
    config = config or DetectorConfig()
    norm = _norm_layer(config.norm)
    backbone = _backbone(config)
    n_levels = len(config.returned_stages) + 1
    if len(config.anchor_sizes) != n_levels:
        raise ValueError(f"anchor_sizes has {len(config.anchor_sizes)} levels, the FPN {n_levels}")
    anchors = AnchorGenerator(
        tuple(tuple(s) for s in config.anchor_sizes), (tuple(config.aspect_ratios),) * n_levels
    )
    levels = [str(i) for i in range(n_levels - 1)]
    c = config.fpn_channels
    model = MaskRCNN(
        backbone,
        num_classes=None,
        min_size=config.min_size,
        max_size=config.max_size,
        rpn_anchor_generator=anchors,
        rpn_head=RPNHead(c, anchors.num_anchors_per_location()[0]),
        rpn_pre_nms_top_n_train=config.rpn_pre_nms_train,
        rpn_pre_nms_top_n_test=config.rpn_pre_nms_test,
        rpn_post_nms_top_n_train=config.rpn_post_nms_train,
        rpn_post_nms_top_n_test=config.rpn_post_nms_test,
        rpn_batch_size_per_image=config.rpn_batch_per_image,
        box_roi_pool=MultiScaleRoIAlign(levels, output_size=7, sampling_ratio=2),
        box_head=TwoMLPHead(c * 7 * 7, config.box_head_dim),
        box_predictor=FastRCNNPredictor(config.box_head_dim, NUM_CLASSES + 1),
        box_batch_size_per_image=config.box_batch_per_image,
        box_score_thresh=config.score_thresh,
        box_nms_thresh=config.nms_thresh,
        box_detections_per_img=config.detections_per_image,
        mask_roi_pool=MultiScaleRoIAlign(levels, output_size=14, sampling_ratio=2),
        mask_head=MaskRCNNHeads(c, config.mask_head_layers, 1, norm_layer=norm),
        mask_predictor=MaskRCNNPredictor(
            config.mask_head_layers[-1], config.mask_head_layers[-1], NUM_CLASSES + 1
        ),
    )
    old = model.roi_heads
    heads = ScoredRoIHeads(
        old.box_roi_pool,
        old.box_head,
        old.box_predictor,
        0.5,
        0.5,
        config.box_batch_per_image,
        0.25,
        None,  # torchvision's IoU thresholds and sampling
        config.score_thresh,
        config.nms_thresh,
        config.detections_per_image,
        mask_roi_pool=old.mask_roi_pool,
        mask_head=old.mask_head,
        mask_predictor=old.mask_predictor,
    )
    model.roi_heads = heads
    return model


def to_map_order(class_probs: torch.Tensor) -> torch.Tensor:
    """Torchvision's score order (background, class 0..5) to the map's (classes 0..5, background)."""
    return torch.cat([class_probs[..., 1:], class_probs[..., :1]], dim=-1)


def from_map_order(class_scores: torch.Tensor) -> torch.Tensor:
    """The map's score order (class 0..5, background) to torchvision's (background, class 0..5)."""
    return torch.cat([class_scores[..., -1:], class_scores[..., :-1]], dim=-1)


def to_torchvision_labels(class_ids: torch.Tensor) -> torch.Tensor:
    """The map's class ids 0..5 as torchvision labels 1..6 (0 is torchvision's background)."""
    return class_ids.long() + 1


@dataclass
class Detection:
    """One detection in the map's convention."""

    class_id: int
    """The most likely class (never background), 0..5."""
    score: float
    """Its probability, ``class_scores[class_id]``."""
    class_scores: list[float]
    """Softmax over the six classes then background (sums to 1)."""
    box_xyxy_px: list[float]
    mask: "torch.Tensor"
    """Boolean [H, W] mask of the whole image (probability above 0.5)."""
    feature: "torch.Tensor"
    """The box head's output for this detection (Python side only; never published)."""


@torch.no_grad()
def detect(model: MaskRCNN, rgb: torch.Tensor, score_threshold: float = 0.0) -> list[Detection]:
    """Detections of one uint8 [H, W, 3] image, most confident first, in the map's convention."""
    if model.training:
        raise RuntimeError("detect() needs model.eval()")
    image = rgb.permute(2, 0, 1).float().div(255.0)
    (out,) = model([image])
    scores = to_map_order(out["class_probs"])
    dets = []
    for i in range(len(out["boxes"])):
        class_id = int(out["labels"][i]) - 1
        score = float(scores[i, class_id])
        if score < score_threshold:
            continue
        dets.append(
            Detection(
                class_id,
                score,
                scores[i].tolist(),
                out["boxes"][i].tolist(),
                out["masks"][i, 0] > 0.5,
                out["features"][i],
            )
        )
    return dets


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def save_weights(path: Path, model: MaskRCNN, config: DetectorConfig, meta: dict | None = None) -> None:
    """Weights with their architecture, class names and ``meta`` (training run, step, validation score)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(
        {
            "format": WEIGHTS_FORMAT,
            "config": asdict(config),
            "class_names": list(CLASS_NAMES),
            "meta": meta or {},
            "state_dict": model.state_dict(),
        },
        tmp,
    )
    tmp.replace(path)


class WeightsError(RuntimeError):
    """A weights file that is missing, not ours, or does not fit this code."""


def load_weights(path: Path) -> tuple[MaskRCNN, DetectorConfig, dict]:
    """The detector saved at ``path`` (eval mode), its config and meta; else an error naming the file."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"detector weights {path}: no such file")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several kinds for a truncated or foreign file
        raise WeightsError(f"detector weights {path}: not a torch file ({e})") from e
    if not isinstance(blob, dict) or blob.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"detector weights {path}: not a {WEIGHTS_FORMAT} file")
    if blob.get("class_names") != list(CLASS_NAMES):
        raise WeightsError(
            f"detector weights {path}: classes {blob.get('class_names')}, "
            f"this code expects {list(CLASS_NAMES)}"
        )
    try:
        config = DetectorConfig(**blob["config"])
        model = build_detector(config)
        model.load_state_dict(blob["state_dict"])
    except (TypeError, ValueError, RuntimeError) as e:
        raise WeightsError(f"detector weights {path}: do not fit this network ({e})") from e
    model.eval()
    return model, config, blob.get("meta", {})
