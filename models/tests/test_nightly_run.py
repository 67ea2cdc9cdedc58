"""The nightly job end to end, over a real frame queue and the real binaries: ``lookaround demo --record``
writes a short domain-B session (the shipped off-the-shelf detector's weak domain), ``lookaround-nightly run``
reconciles it, fine-tunes, evaluates and gates, and a running ``lookaround-detect`` node is reloaded.

One module, three runs on the same queue, in this order:

1. the candidate learns from labels whose classes are all wrong (``--shuffle-labels``): the gate keeps the
   deployed model, the queue's session stays unused;
2. a run killed with ``kill -9`` while it fine-tunes: ``current`` still names the loadable deployed model, and
   the run leaves its work behind for the next run to clear;
3. an honest run: the candidate beats the deployed model on the validation set, it is swapped in
   (``previous`` = the old one) and the node reloads it.

The validation set is the session's own reconciled frames: this checks the job's decisions, not that the
labels generalise (``detector/compare.py`` measures that on held-out homes), and the labels follow the
paper's rules (see ``site``), passed through ``lookaround-nightly --config``. Measured (2026-12-17, 3 epochs):
box AP@50 on it 23.4 deployed; shuffled candidate 4.3 (kept); honest candidate 44.8, bootstrap 5th
percentile of the difference +15.2 (deployed); the test took 230 s (167 s on 2026-12-20).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import lookaround_lcm_types as lcm_types
import pytest
from lookaround_models import nightly
from lookaround_models.detector.model import load_weights
from lookaround_models.detector.node import weights_id

ROOT = Path(__file__).resolve().parents[2]
OFFTHESHELF = ROOT / "models" / "detector" / "offtheshelf.pt"
# Home 0 of the validation split (dataset.SPLIT_BASE["val"]): never seen by the off-the-shelf detector.
VAL_HOME = 1_000_000
URL = f"udpm://239.255.76.67:{7990 + os.getpid() % 8}?ttl=0"


@pytest.fixture(scope="module")
def site(lookaround_bin, tmp_path_factory):
    """A queue with one recorded session, its reconciled frames as the validation set, and a detector
    directory with the off-the-shelf weights deployed."""
    tmp = tmp_path_factory.mktemp("nightly")
    domain_b = (ROOT / "models" / "detector_b.toml").read_text()
    config = tmp / "demo.toml"
    # The paper's label rules (every voxel, every object): on this short session a fine-tune fits them far
    # better than the deployed model does (+21 box AP@50 at 3 epochs, bootstrap 5th percentile +15), so the
    # deploying branch is exercised with room to spare; with the default rules (cleaner labels the deployed
    # model already half agrees with) the same run gained +4.1 with a 5th percentile of -3.3, and was kept.
    paper_rules = (
        "\n[reconcile]\nfloor_max_z_m = -1e9\nmerge_touching = false\nmin_voxels = 1\nmin_observations = 1\n"
    )
    config.write_text(
        domain_b
        + f'\n[queue]\ndir = "{tmp / "unused"}"\n[queue.keyframe]\nmax_rate_hz = 100.0\n'
        + paper_rules
    )
    demo = tmp / "demo"
    subprocess.run(
        [str(lookaround_bin), "demo", "--config", str(config), "--record", "--steps", "60",
         "--scene-seed", str(VAL_HOME), "--carrier", "memq", "--out-dir", str(demo)],
        check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    queue = demo / "queue"
    val = tmp / "val"
    subprocess.run(
        [str(lookaround_bin), "reconcile", "--config", str(config), "--queue", str(queue), "--out", str(val)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    detector = tmp / "detector"
    nightly.swap(detector, nightly.install_version(detector, "offtheshelf", OFFTHESHELF, {"run": None}))
    return {
        "queue": queue,
        "val": val,
        "detector": detector,
        "state": tmp / "state",
        "bin": lookaround_bin,
        "config": config,
    }


def _args(site, **kw) -> list[str]:
    flags = {
        "detector-dir": site["detector"],
        "state-dir": site["state"],
        "queue-dir": site["queue"],
        "val": site["val"],
        "lookaround-bin": site["bin"],
        "config": site["config"],
        "epochs": 3,
        "batch-size": 8,
        "min-objects": 5,
        "bootstrap": 100,
        **kw,
    }
    return [x for k, v in flags.items() for x in (f"--{k}", str(v))]


def _nightly(site, **kw) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "lookaround_models.nightly", "run", *_args(site, **kw)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=1200)


def _last_record(site) -> dict:
    runs = sorted((site["state"] / "runs").glob("*.json"))
    return json.loads(runs[-1].read_text())


def test_the_nightly_job_keeps_a_worse_candidate_survives_kill_9_and_deploys_a_better_one(
    site, detector_node, lcm_listen
):
    detector = site["detector"]
    offtheshelf = nightly.deployed(detector)
    statuses = lcm_listen(URL, {"LOOKAROUND_DETECTOR_STATUS": lcm_types.load().status_t})
    node = detector_node(detector / "current" / nightly.WEIGHTS_NAME, URL, "--status-period-s", "0.5")

    def node_counters() -> dict:
        assert node.poll() is None, f"the node exited: {node.stderr.read()}"
        got = statuses["LOOKAROUND_DETECTOR_STATUS"]
        return {c.name: c.value for c in got[-1].counters} if got else {}

    # 1. Classes shuffled: worse, kept.
    worse = _nightly(site, **{"finetune-flags": "--shuffle-labels true", "reload-command": ""})
    assert worse.returncode == 0, worse.stderr[-3000:]
    record = _last_record(site)
    print("shuffled:", record["detail"], json.dumps(record["evaluation"]["bootstrap"]))
    assert record["decision"] == "kept", record["detail"]
    ev = record["evaluation"]
    assert ev["candidate"]["box_ap50"] < ev["deployed"]["box_ap50"]
    assert nightly.deployed(detector) == offtheshelf
    assert not (site["state"] / "used_sessions.json").exists(), "a kept run uses no session up"
    assert record["labels"]["objects"] >= 5 and record["sessions"]

    # 2. kill -9 while fine-tuning.
    cmd = [sys.executable, "-m", "lookaround_models.nightly", "run", *_args(site, **{"reload-command": ""})]
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    while not list((site["state"] / "work").glob("*/finetune/progress.csv")):
        assert child.poll() is None, "the run ended before it fine-tuned"
        assert time.monotonic() < deadline
        time.sleep(0.5)
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert nightly.deployed(detector) == offtheshelf
    load_weights(nightly.deployed(detector) / nightly.WEIGHTS_NAME)
    assert list((site["state"] / "work").iterdir()), "the killed run's work is left for the next run"

    # 3. Honest labels: better, deployed, the node reloads it.
    better = _nightly(site, **{"reload-command": f"kill -HUP {node.pid}"})
    assert better.returncode == 0, better.stderr[-3000:]
    record = _last_record(site)
    print("honest:", record["detail"], json.dumps(record["evaluation"]["bootstrap"]))
    assert record["decision"] == "deployed", record["detail"]
    new = nightly.deployed(detector)
    assert new != offtheshelf and nightly.deployed(detector, "previous") == offtheshelf
    assert record["reload"]["returncode"] == 0
    assert not list((site["state"] / "work").iterdir()), "the killed run's and its own work are gone"
    assert json.loads((site["state"] / "used_sessions.json").read_text()) == record["sessions"]
    want = int(weights_id(new / nightly.WEIGHTS_NAME), 16)
    deadline = time.monotonic() + 120
    while node_counters().get("model_id") != want:
        assert time.monotonic() < deadline, f"the node did not reload the new version: {node_counters()}"
        time.sleep(0.2)
    assert node_counters()["reloads"] == 1

    # The next night has nothing new.
    again = _nightly(site, **{"reload-command": ""})
    assert again.returncode == 0 and _last_record(site)["decision"] == "skipped"
