"""``lookaround-table1 --scale ci``: the whole grid (collect with the learned detector in the loop, reconcile,
fine-tune by every method, evaluate on the test homes) on a handful of frames, over the real binaries and
processes; then its cache and the Ray path: a cell whose result is gone is run again, on a one-machine Ray
instance, and only that cell.

The CI tier of the command: it checks the table's shape and the protocol (the same keyframes for every method,
the truth labels of exactly those keyframes), not the numbers (one fine-tune step on three frames). Measured
(2026-12-21, this two-core machine, release binary): 45 s for the grid, 20 s for the Ray run.
"""

import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from lookaround_models.detector import finetune, stages
from lookaround_models.detector.stages import LOSS_VARIANTS, METHODS, Task, finetune_params, spread
from lookaround_models.table1 import SCALES

ROOT = Path(__file__).resolve().parents[2]


def _run(out: Path, lookaround_bin: Path, *flags: str) -> dict:
    env = {**os.environ, "LOOKAROUND_BIN": str(lookaround_bin), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "lookaround_models.table1", "--scale", "ci", "--out-dir", str(out)]
    cmd += ["--report", "", "--port-base", str(7600 + os.getpid() % 50 * 4), *flags]
    done = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


def test_a_fine_tunes_key_changes_with_exactly_the_arguments_its_method_reads(monkeypatch):
    label = Task("label", {"frames": 3}, "/nowhere")

    def key(method, flags):
        return stage_key(finetune_params(label, method, 0, 4.0, 16, (Path("w.pt"), "d"), flags))

    def stage_key(p):
        return Task("finetune", p, "/nowhere").key

    # A flag at today's default is the same run as no flag.
    assert key("ours", {"distil_over": finetune.Args().distil_over}) == key("ours", {})
    # A DR-only flag moves DR's cells and its loss variants, not the other methods'.
    for method in ("ours", "ours-no-im"):
        assert key(method, {"alpha": 0.5}) != key(method, {})
    for method in ("seal", "self-training", "ground-truth"):
        assert key(method, {"alpha": 0.5, "triplet_on": "rois", "distil_over": "foreground"}) == key(
            method, {}
        )
    assert key("self-training", {"self_training_threshold": 0.7}) != key("self-training", {})
    assert key("seal", {"self_training_threshold": 0.7}) == key("seal", {})
    assert key("seal", {"lr": 1e-4}) != key("seal", {})
    # A loss variant sets its own field whatever the flags say: one run, one key.
    assert key("ours-a1", {"alpha": 0.5}) == key("ours-a1", {})
    # A loss switched off does not read its fields: without L_im the triplet's, at alpha 0 the distillation's.
    triplet = {"triplet_on": "rois", "margin": 0.5, "projector_dim": 64, "normalize_triplet": False}
    assert key("ours-no-im", triplet) == key("ours-no-im", {}) != key("ours", triplet)
    assert key("ours", triplet) != key("ours", {})
    distil = {"distil_over": "foreground", "distil_background": False}
    assert key("ours-a0", distil) == key("ours-a0", {})
    assert key("ours-a0", {"margin": 0.5}) != key("ours-a0", {})
    assert key("ours-no-im", distil) != key("ours-no-im", {})
    # One value, one key: 1 and 1.0 are the same alpha; a string is not a bool.
    assert key("ours", {"alpha": 1}) == key("ours", {"alpha": 1.0})
    with pytest.raises(SystemExit, match="flip='false': expected true or false"):
        key("seal", {"flip": "false"})
    # A changed default is a changed run: the key follows what runs, not what is written in the flags.
    before_ours, before_seal = key("ours", {}), key("seal", {})

    @dataclass
    class Changed(finetune.Args):
        alpha: float = 0.5

    monkeypatch.setattr(finetune, "Args", Changed)
    assert key("ours", {}) == key("ours", {"alpha": 0.5}) != before_ours
    assert key("seal", {}) == before_seal
    with pytest.raises(SystemExit, match=re.escape("fine-tune flags ['threads']: expected some of")):
        key("ours", {"threads": 2})


def test_every_fine_tune_field_is_keyed_or_set_by_the_stage():
    """A field added to lookaround-finetune must be in the reference (so it is keyed) or be one the stage
    sets itself: otherwise changing it would not change the key."""
    set_by_stage = {"weights", "labels", "out_dir", "method", "seed", "epochs", "batch_size", "threads"}
    set_by_stage |= {"checkpoint_every_s", "max_wall_s"}
    fields = {f.name for f in dataclasses.fields(finetune.Args)}
    assert fields == set(stages.FINETUNE_REFERENCE) | set_by_stage


def test_spread_keeps_the_ends_and_the_count():
    assert spread(10, 3) == [0, 4, 9]
    assert spread(5, 5) == spread(5, 9) == [0, 1, 2, 3, 4]
    assert spread(7, 1) == [0]
    assert len(spread(1000, 64)) == 64


def test_the_ci_grid_has_the_tables_shape_and_resumes_a_lost_cell_on_ray(tmp_path, lookaround_bin):
    out = tmp_path / "t1"
    scale = SCALES["ci"]
    results = _run(out, lookaround_bin)
    assert results["errors"] == []
    cells = results["cells"]
    expected = {f"{p}/{m}/0" for p in scale.policies for m in METHODS} | {"off-the-shelf"}
    expected |= {f"{p}/{m}/0" for p in scale.loss_policies for m in LOSS_VARIANTS}
    assert set(cells) == expected
    for name, r in cells.items():
        assert 0.0 <= r["test"]["box_ap50"] <= 1.0 and 0.0 <= r["test"]["mask_ap50"] <= 1.0, name
        assert r["test"]["images"] > 0, name
    # Every policy's collection gave the frames the scale asks for, and the truth labels are those frames'.
    for policy in scale.policies:
        c = results["collections"][f"{policy}/0"]
        assert c["frames"] == scale.frames <= c["keyframes"], (policy, c)
    for label_dir in (out / "cache" / "label").iterdir():
        pseudo = json.loads((label_dir / "pseudo" / "annotations.json").read_text())
        truth = json.loads((label_dir / "truth" / "annotations.json").read_text())
        assert [im["id"] for im in pseudo["images"]] == [im["id"] for im in truth["images"]]
        for im in truth["images"]:
            assert (label_dir / "truth" / "images" / im["file_name"]).is_file()
        # The truth of one keyframe, read again from the simulator's files: its home's line at its sequence.
        collect = Path(json.loads((label_dir / "params.json").read_text())["_collect_dir"])
        homes = {
            s["session"]: s["seed"] for s in json.loads((collect / "sessions.json").read_text())["sessions"]
        }
        im = truth["images"][-1]
        lines = (collect / "truth" / str(homes[im["session"]]) / "truth.jsonl").read_text().splitlines()
        line = next(t for t in map(json.loads, lines) if t["sequence"] == im["sequence"])
        ids = np.load(collect / "truth" / str(homes[im["session"]]) / line["instance_ids"])
        want = {
            i["instance_id"]: int((ids == i["instance_id"]).sum())
            for i in line["instances"]
            if i["class_id"] is not None and (ids == i["instance_id"]).any()
        }
        got = {a["instance_id"]: a["area"] for a in truth["annotations"] if a["image_id"] == im["id"]}
        assert got == want
    table = (out / "table1.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| Random") or line.startswith("| Look")]
    assert len(rows) >= 2 * len(scale.policies), table  # the table, the paired differences, the masks
    assert all(line.count("|") == len(METHODS) + 3 for line in rows[: len(scale.policies)]), table
    assert (out / "table1.png").stat().st_size > 1000
    assert results["stages_run"] == 1 + 2 * len(scale.policies) + len(expected)  # test set, collect, label

    # A lost cell: its evaluation and its cell result are gone; its fine-tune is cached.
    victim = next(
        d
        for d in sorted((out / "cache" / "cell").iterdir())
        if '"ground-truth"' in (d / "params.json").read_text()
    )
    params = json.loads((victim / "params.json").read_text())
    finetune = Task("finetune", params["finetune"], str(out))
    finetuned, finetuned_at = finetune.result(), (finetune.dir / "result.json").stat().st_mtime_ns
    evaluation = Task("evaluate", {**params["evaluate"], "weights": finetuned["digest"]}, str(out))
    assert evaluation.result() is not None
    (victim / "result.json").unlink()
    shutil.rmtree(evaluation.dir)
    again = _run(out, lookaround_bin, "--ray-address", "local")
    assert again["errors"] == []
    assert again["stages_run"] == 1, again["stages_run"]  # the cell; every other stage was cached
    assert again["cells"] == cells  # the same weights evaluated again give the same numbers
    assert (
        finetune.dir / "result.json"
    ).stat().st_mtime_ns == finetuned_at  # the fine-tune was not run again


RUNNER_SCRIPT = """
import os, signal, sys, time
from pathlib import Path
from lookaround_models.detector import stages

def nap(p, out):
    # As a fine-tune does: SIGTERM ends the nap cleanly and the task returns.
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    Path(p["pids"], str(os.getpid())).touch()
    for _ in range(10 * p["seconds"]):
        if stop:
            break
        time.sleep(0.1)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    return {}

stages.STAGES["nap"] = nap  # also in the spawned workers, which import this file as __mp_main__

if __name__ == "__main__":
    root, pids = sys.argv[1], sys.argv[2]
    tasks = [stages.Task("nap", {"pids": pids, "seconds": 300, "i": i}, root) for i in range(6)]
    stages.Runner(2, "", "test").map(tasks, "naps")
"""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def test_a_stopped_grid_stops_its_pool_workers(tmp_path):
    # The grid's process killed alone (SIGTERM, as systemd or a shell's kill sends it): its two spawn
    # workers, each in a task that would nap 300 s but stops cleanly on SIGTERM as a fine-tune does, go with
    # it, and the four queued tasks never start.
    script, pids = tmp_path / "grid.py", tmp_path / "pids"
    script.write_text(RUNNER_SCRIPT)
    pids.mkdir()
    grid = subprocess.Popen([sys.executable, str(script), str(tmp_path / "root"), str(pids)])
    try:
        for _ in range(600):
            if len(list(pids.iterdir())) == 2 or grid.poll() is not None:
                break
            time.sleep(0.1)
        workers = [int(p.name) for p in pids.iterdir()]
        assert len(workers) == 2, f"the grid's workers did not start (grid exit status {grid.poll()})"
        grid.terminate()
        grid.wait(timeout=30)
        for _ in range(300):
            if not any(_alive(pid) for pid in workers):
                break
            time.sleep(0.1)
        assert not [pid for pid in workers if _alive(pid)], "a pool worker outlived its grid by 30 s"
        assert len(list(pids.iterdir())) == 2, "a task queued before the grid stopped ran after it"
    finally:
        grid.kill()
        for pid in [int(p.name) for p in pids.iterdir()]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
