"""The fine-tune's losses against values worked out by hand."""

import math

import pytest
import torch
from lookaround_models.detector.finetune import Args, distillation
from lookaround_models.detector.losses import aggregated_softmax, batch_hard_triplet, soft_cross_entropy
from lookaround_models.detector.model import from_map_order, to_map_order


def test_aggregated_softmax_is_the_mean_of_softmax_vectors():
    logits = torch.tensor([[0.0, 0.0], [math.log(3.0), 0.0]])
    # softmax rows: [0.5, 0.5] and [0.75, 0.25]
    assert torch.allclose(aggregated_softmax(logits), torch.tensor([0.625, 0.375]))
    with pytest.raises(ValueError, match="expected"):
        aggregated_softmax(torch.zeros(0, 3))


def test_soft_cross_entropy_applies_one_softmax():
    logits = torch.tensor([[math.log(3.0), 0.0]])  # softmax [0.75, 0.25]
    target = torch.tensor([[0.9, 0.1]])
    expected = -(0.9 * math.log(0.75) + 0.1 * math.log(0.25))  # 0.3975
    assert soft_cross_entropy(logits, target).item() == pytest.approx(expected, rel=1e-6)
    # The authors' code softmaxes the class head's output before the cross-entropy's own log-softmax
    # (prediction [0.62, 0.38]): 0.5240, not the paper's loss.
    assert soft_cross_entropy(torch.softmax(logits, -1), target).item() == pytest.approx(0.5240, abs=1e-4)
    assert soft_cross_entropy(torch.zeros(0, 2), torch.zeros(0, 2)).item() == 0.0
    with pytest.raises(ValueError, match="differ"):
        soft_cross_entropy(torch.zeros(1, 2), torch.zeros(1, 3))


def test_batch_hard_triplet_with_known_distances():
    # Object 0 seen in frames 0 and 1, object 1 in frames 0 and 2, on a line: distances are differences.
    x = torch.tensor([[0.0], [1.0], [1.5], [4.0]])
    keys = torch.tensor([0, 0, 1, 1])
    frames = torch.tensor([0, 1, 0, 2])
    loss, anchors = batch_hard_triplet(x, keys, frames, margin=0.3)
    # anchor 0: d_ap 1.0 (row 1), d_an 1.5 (row 2) -> 0; anchor 1: d_ap 1.0, d_an 0.5 -> 0.8
    # anchor 2: d_ap 2.5 (row 3), d_an 0.5 (row 1) -> 2.3; anchor 3: d_ap 2.5, d_an 3.0 (row 1) -> 0
    assert anchors == 4
    assert loss.item() == pytest.approx((0.0 + 0.8 + 2.3 + 0.0) / 4)


def test_triplet_positives_come_from_other_frames_and_unknown_rows_are_only_negatives():
    x = torch.tensor([[0.0], [0.1], [5.0], [0.2]])
    keys = torch.tensor([0, 0, 0, -1])
    frames = torch.tensor([0, 0, 1, 1])
    loss, anchors = batch_hard_triplet(x, keys, frames, margin=0.3)
    # anchor 0: the positive in frame 1 is row 2 (5.0; row 1 is the same frame), the negative row 3 (0.2)
    # anchor 1: positive row 2 (4.9), negative row 3 (0.1); anchor 2: positive row 0 (5.0), negative 4.8
    assert anchors == 3
    assert loss.item() == pytest.approx(((5.0 - 0.2 + 0.3) + (4.9 - 0.1 + 0.3) + (5.0 - 4.8 + 0.3)) / 3)
    # No anchor has both a positive and a negative: zero, and still a graph to backpropagate through.
    y = torch.zeros(3, 2, requires_grad=True)
    loss, anchors = batch_hard_triplet(y, torch.tensor([0, 1, 2]), torch.tensor([0, 1, 2]), 0.3)
    assert anchors == 0 and loss.item() == 0.0
    loss.backward()


def test_score_order_conversions_invert_each_other():
    v = torch.arange(7.0)
    assert torch.equal(to_map_order(from_map_order(v)), v)
    assert from_map_order(v)[0] == 6.0  # the map's background (last) is torchvision's 0


def test_distillation_with_or_without_background_mass_over_foreground_or_sampled_rois():
    logits = torch.tensor([[math.log(2.0), 0.0, 0.0], [0.0, 0.0, 0.0]])  # softmax row 0: [0.5, 0.25, 0.25]
    soft = torch.tensor([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0]])  # torchvision's order: background first
    row0 = -(0.5 * math.log(0.5) + 0.5 * math.log(0.25))  # 1.0397
    row1 = math.log(3.0)
    paper = Args(method="ours", distil_over="foreground")
    assert distillation(logits, soft, 8, paper).item() == pytest.approx((row0 + row1) / 2, rel=1e-6)
    # Averaged as L_cls is: the two foreground rows' sum over the 8 RoIs sampled.
    sampled = Args(method="ours", distil_over="sampled")
    assert distillation(logits, soft, 8, sampled).item() == pytest.approx((row0 + row1) / 8, rel=1e-6)
    # Without background mass: row 0's target is one-hot on class 1 (-log 0.25); row 1 (all background) drops.
    no_bg = Args(method="ours", distil_over="foreground", distil_background=False)
    assert distillation(logits, soft, 8, no_bg).item() == pytest.approx(math.log(4.0), rel=1e-6)
    both = Args(method="ours", distil_over="sampled", distil_background=False)
    assert distillation(logits, soft, 8, both).item() == pytest.approx(math.log(4.0) / 8, rel=1e-6)
    assert distillation(logits[:0], soft[:0], 8, both).item() == 0.0
