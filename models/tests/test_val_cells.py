"""The variants of val_cells and compare: a method and lookaround-finetune fields, typed as the grid keys."""

import pytest
from lookaround_models.detector.stages import FINETUNE_REFERENCE, Task, finetune_params, same_runs, variant


def test_a_variant_is_a_method_and_typed_fields():
    assert variant("self-training") == ("self-training", {})
    method, flags = variant("ours:min_support=0.1:class_from=detections:flip=false:alpha=1")
    assert method == "ours"
    assert flags == {"min_support": 0.1, "class_from": "detections", "flip": False, "alpha": 1.0}
    assert isinstance(flags["alpha"], float)  # typed as its field: alpha=1 and alpha=1.0 are one run
    assert set(flags) <= set(FINETUNE_REFERENCE)  # the grid's keys know every field named here


def test_a_bad_variant_is_named_before_anything_runs():
    with pytest.raises(SystemExit, match="method 'bogus'"):
        variant("bogus:alpha=1")
    with pytest.raises(SystemExit, match="field 'min_suport'"):
        variant("ours:min_suport=0.1")
    with pytest.raises(SystemExit, match="min_support='a lot'"):
        variant("ours:min_support=a lot")


def test_two_variants_that_are_one_fine_tune_are_refused():
    label = Task("label", {"frames": 3}, "/nowhere")

    def params(text):
        method, flags = variant(text)
        return finetune_params(label, method, 0, 4.0, 16, (None, "d"), flags)

    names = ["ours", "ours:min_support=0.1", "self-training", "self-training:min_support=0.1"]
    with pytest.raises(
        SystemExit, match=r"'self-training' and 'self-training:min_support=0\.1' are the same"
    ):
        same_runs(names, [params(n) for n in names])
    same_runs(names[:3], [params(n) for n in names[:3]])  # distinct runs pass
