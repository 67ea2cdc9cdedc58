"""The variants of val_cells and compare: a method and lookaround-finetune fields, typed as the grid keys."""

from lookaround_models.detector.stages import FINETUNE_REFERENCE, variant


def test_a_variant_is_a_method_and_typed_fields():
    assert variant("self-training") == ("self-training", {})
    method, flags = variant("ours:min_support=0.1:class_from=detections:flip=false:alpha=1")
    assert method == "ours"
    assert flags == {"min_support": 0.1, "class_from": "detections", "flip": False, "alpha": 1}
    assert set(flags) <= set(FINETUNE_REFERENCE)  # the grid's keys know every field named here
