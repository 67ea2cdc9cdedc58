"""The nightly job's deployment: versions appear whole, current/previous swap and roll back, pruning spares
what is deployed, the gate reads the bootstrap, and ``kill -9`` at any moment of a swap leaves a loadable
deployed model."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest
import torch
from lookaround_models import nightly
from lookaround_models.detector.model import DetectorConfig, build_detector, load_weights, save_weights


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp("w") / "w.pt"
    torch.manual_seed(0)
    config = DetectorConfig(backbone="mobilenet_v3_small")
    save_weights(path, build_detector(config), config, {"step": 0})
    return path


def test_install_swap_rollback_and_prune(tmp_path, weights):
    d = tmp_path / "detector"
    v1 = nightly.install_version(d, "v1", weights, {"run": "v1"})
    nightly.swap(d, v1)
    assert nightly.deployed(d) == v1 and nightly.deployed(d, "previous") is None
    v2 = nightly.install_version(d, "v2", weights, {"run": "v2"})
    nightly.swap(d, v2)
    assert nightly.deployed(d) == v2 and nightly.deployed(d, "previous") == v1
    assert os.readlink(d / "current") == "versions/v2", "relative links survive moving the directory"
    args = nightly.Args(detector_dir=str(d), state_dir=str(tmp_path / "state"), reload_command="")
    nightly.rollback(args)
    assert nightly.deployed(d) == v1 and nightly.deployed(d, "previous") == v2
    nightly.install_version(d, "v0", weights, {"run": "v0"})
    os.utime(d / "versions" / "v0", (0, 0))  # the oldest
    removed = nightly.prune(nightly.Args(**{**args.__dict__, "disk_budget_mb": 0.0}))
    assert removed == [str(d / "versions" / "v0")], "only what neither link names goes"
    assert (d / "versions" / "v1").is_dir() and (d / "versions" / "v2").is_dir()
    assert json.loads((v2 / "version.json").read_text())["run"] == "v2"


def test_gate_needs_the_margin_and_the_bootstrap():
    args = nightly.Args(margin=0.01, bootstrap=100)
    ok, why = nightly.gate({"bootstrap": {"a": 0.40, "b": 0.45, "difference": 0.05, "p05": 0.01}}, args)
    assert ok, why
    ok, why = nightly.gate({"bootstrap": {"a": 0.40, "b": 0.405, "difference": 0.005, "p05": 0.001}}, args)
    assert not ok and "margin" in why
    ok, why = nightly.gate({"bootstrap": {"a": 0.40, "b": 0.45, "difference": 0.05, "p05": -0.02}}, args)
    assert not ok and "5th percentile" in why


SWAPPER = """
import sys
from pathlib import Path
from lookaround_models import nightly
d, weights, gen = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
i = 0
print("ready", flush=True)
while True:
    i += 1
    v = nightly.install_version(d, f"{gen}-{i}", weights, {"run": i})
    nightly.swap(d, v)
    if i > 2:
        import shutil
        shutil.rmtree(d / "versions" / f"{gen}-{i - 2}")
"""


def test_kill_9_mid_swap_leaves_a_loadable_deployed_model(tmp_path, weights):
    d = tmp_path / "detector"
    nightly.swap(d, nightly.install_version(d, "v0", weights, {"run": 0}))
    rng = random.Random(0)
    for gen in range(6):
        child = subprocess.Popen(
            [sys.executable, "-c", SWAPPER, str(d), str(weights), f"g{gen}"],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert child.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.05, 0.6))
        assert child.poll() is None, "the swapper died by itself"
        child.send_signal(signal.SIGKILL)
        child.wait()
        current = nightly.deployed(d)
        assert current is not None and (current / "version.json").is_file()
        load_weights(current / nightly.WEIGHTS_NAME)
        # The next run's clean-up removes what the killed one left half-written.
        for leftover in (d / "versions").glob(".*.tmp"):
            assert not (d / "current").resolve() == leftover.resolve()


def _coco_with_boxes(n_images: int) -> dict:
    images = [{"id": i, "width": 100, "height": 100, "file_name": f"{i}.png"} for i in range(n_images)]
    anns = [
        {
            "id": i + 1,
            "image_id": i,
            "category_id": i % 2,
            "bbox": [10, 10, 30, 30],
            "area": 900,
            "iscrowd": 0,
        }
        for i in range(n_images)
    ]
    cats = [{"id": 0, "name": "couch"}, {"id": 1, "name": "tv"}]
    return {"images": images, "annotations": anns, "categories": cats}


def test_paired_bootstrap_tells_a_better_detector_from_noise():
    from lookaround_models.detector.evaluate import paired_bootstrap

    coco = _coco_with_boxes(20)
    hit = [
        {"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 0.9}
        for a in coco["annotations"]
    ]
    # "a" finds half of the objects, "b" all of them.
    half = [r for r in hit if r["image_id"] % 4 < 2]
    better = paired_bootstrap(coco, half, hit, [im["id"] for im in coco["images"]], resamples=40, seed=0)
    assert better["b"] == pytest.approx(1.0) and better["a"] < 0.7
    assert better["p05"] > 0 and better["share_not_better"] == 0.0
    ok, _ = nightly.gate({"bootstrap": better}, nightly.Args(margin=0.005, bootstrap=40))
    assert ok
    same = paired_bootstrap(coco, hit, hit, [im["id"] for im in coco["images"]], resamples=20, seed=0)
    assert same["difference"] == 0.0 and same["p05"] == 0.0 and same["share_not_better"] == 1.0
    assert not nightly.gate({"bootstrap": same}, nightly.Args(margin=0.005, bootstrap=20))[0]
