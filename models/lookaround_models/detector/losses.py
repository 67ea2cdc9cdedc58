"""The fine-tune's two extra losses (Sec. 3.2 of the paper) and the aggregated softmax they read.

- :func:`aggregated_softmax`, Eq. 3: the mean of the softmax vectors of every view of one object. The map
  keeps it as it fuses (``mean_class_scores`` of ``map_snapshot_t``); this is the reference definition the
  tests hold the map's value to, and what self-training labels carry.
- :func:`soft_cross_entropy`, ``L_distil``: the cross-entropy of the class head's logits to λ̄_u. **One**
  softmax, the log-softmax of the logits; the target is already a probability vector (the authors' code
  softmaxes the class head's output before the cross-entropy's own log-softmax, a second softmax that
  flattens the prediction towards uniform; the paper's text has one). How it is weighed against L_cls
  (over which RoIs it is averaged, with or without λ̄'s background mass) is ``finetune.distillation``'s.
- :func:`batch_hard_triplet`, ``L_im``: the triplet loss ``max(d_AP - d_AN + margin, 0)`` with batch-hard
  mining: for each anchor, the farthest view of the same object in *another* frame and the nearest
  feature of a different object, anywhere in the batch.
"""

import torch
import torch.nn.functional as F


def aggregated_softmax(logits: torch.Tensor) -> torch.Tensor:
    """λ̄_u of Eq. 3 from the logits [views, classes] of one object: the mean of their softmax vectors."""
    if logits.ndim != 2 or len(logits) == 0:
        raise ValueError(f"logits of shape {tuple(logits.shape)}: expected [views >= 1, classes]")
    return F.softmax(logits, dim=-1).mean(0)


def soft_cross_entropy(logits: torch.Tensor, target_probs: torch.Tensor) -> torch.Tensor:
    """Mean over rows of ``-sum_c target[c] * log softmax(logits)[c]``; 0 (with a graph) for no rows."""
    if logits.shape != target_probs.shape:
        raise ValueError(f"logits {tuple(logits.shape)} and targets {tuple(target_probs.shape)} differ")
    if len(logits) == 0:
        return logits.sum() * 0.0
    return -(target_probs * F.log_softmax(logits, dim=-1)).sum(-1).mean()


def batch_hard_triplet(
    features: torch.Tensor, object_keys: torch.Tensor, frame_ids: torch.Tensor, margin: float
) -> tuple[torch.Tensor, int]:
    """Batch-hard triplet loss over the rows of ``features`` [N, D] and the number of anchors it used.

    ``object_keys`` [N]: which object each row shows (rows with a negative key show no known object: never an
    anchor, never a positive, still a negative of every other object). ``frame_ids`` [N]: which frame it
    came from; a positive must come from another frame than its anchor (another view). An anchor counts
    only if it has both a positive and a negative; with none, the loss is 0 (with a graph)."""
    n = len(features)
    if not (object_keys.shape == frame_ids.shape == (n,)):
        raise ValueError(
            f"features {tuple(features.shape)}, object_keys {tuple(object_keys.shape)}, "
            f"frame_ids {tuple(frame_ids.shape)}: expected [N, D], [N], [N]"
        )
    if n < 3:
        return features.sum() * 0.0, 0
    d = torch.cdist(features, features)
    known = object_keys >= 0
    same = (object_keys[:, None] == object_keys[None, :]) & known[:, None] & known[None, :]
    positive = same & (frame_ids[:, None] != frame_ids[None, :])
    negative = object_keys[:, None] != object_keys[None, :]
    anchors = known & positive.any(1) & negative.any(1)
    if not anchors.any():
        return features.sum() * 0.0, 0
    d_ap = torch.where(positive, d, torch.full_like(d, -torch.inf)).max(1).values
    d_an = torch.where(negative, d, torch.full_like(d, torch.inf)).min(1).values
    loss = F.relu(d_ap[anchors] - d_an[anchors] + margin).mean()
    return loss, int(anchors.sum())
