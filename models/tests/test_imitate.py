"""The imitation warm start end to end with a tiny budget: frontier decisions collected from the real
simulator, the network fitted to them and exported, and PPO started from the fitted weights with the
critic warming up first."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from lookaround_models.imitate import symmetries
from lookaround_models.policy_net import PolicyNet, PolicyNetConfig


def _run(module: str, *args: str) -> str:
    return subprocess.run(
        [sys.executable, "-m", f"lookaround_models.{module}", *args],
        check=True,
        capture_output=True,
        text=True,
        timeout=900,
    ).stdout


def test_symmetries_move_maps_goals_and_orientation_together():
    # One marked cell east of the centre, the goal on it, the robot facing east (bin 0).
    k = 8
    maps = torch.zeros(1, 2, k, k)
    maps[0, 0, 4, 7] = 1.0
    goal = torch.tensor([[7.5 / k, 4.5 / k]])
    seen = set()
    for which in range(8):
        m, b, g = symmetries(maps, torch.tensor([0]), goal, torch.tensor([which]))
        row, col = (int(i) for i in (m[0, 0] == 1.0).nonzero()[0])
        assert (int(g[0, 1] * k), int(g[0, 0] * k)) == (row, col), which
        seen.add((row, col))
        # A quarter turn counter-clockwise turns east to north: 18 bins of 5 degrees.
        if which == 1:
            assert (row, col) == (7, 3) and int(b) == 18
        # The mirror image in x turns east to west.
        if which == 4:
            assert (row, col) == (4, 0) and int(b) in (35, 36)
    assert len(seen) == 8


def test_collect_fit_and_start_ppo_from_the_fit(tmp_path, lookaround_bin, small_config):
    data = tmp_path / "frontier.npz"
    log = _run(
        "imitate",
        "collect",
        "--episodes",
        "2",
        "--envs",
        "1",
        "--episode-steps",
        "80",
        "--binary",
        str(lookaround_bin),
        "--config",
        str(small_config),
        "--out",
        str(data),
    )
    assert "decisions of 2 episodes" in log
    d = np.load(data)
    n = len(d["goal"])
    assert n >= 2 and d["maps"].shape == (n, 2, 128, 128) and d["maps"].dtype == np.uint8
    assert d["window_side_m"] == pytest.approx(25.6)
    assert set(d["episode"]) == {0, 1}
    # The robot is drawn into M at the window's centre; the frontier's goals are inside the window, near it.
    assert (d["maps"][:, 1, 62:66, 62:66] == 255).any(axis=(1, 2)).all()
    assert ((d["goal"] > 0) & (d["goal"] < 1)).all()
    assert np.median(np.linalg.norm(d["goal"] - 0.5, axis=1) * 25.6) < 8.0

    out = tmp_path / "bc"
    _run(
        "imitate", "fit", "--data", str(data), "--epochs", "1", "--val-fraction", "0.5", "--out-dir", str(out)
    )
    (result,) = json.loads((out / "fit.json").read_text())
    assert result["train_decisions"] + result["val_decisions"] == n
    assert result["val_error_m"] > 0 and result["constant_error_m"] > 0
    weights = out / f"bc-{result['train_decisions']}.pt"
    assert (out / f"bc-{result['train_decisions']}.onnx").stat().st_size > 0

    run = tmp_path / "run"
    log = _run(
        "train",
        "--reward",
        "coverage",
        "--binary",
        str(lookaround_bin),
        "--config",
        str(small_config),
        "--episode-steps",
        "60",
        "--n-envs",
        "1",
        "--n-steps",
        "4",
        "--batch-size",
        "4",
        "--total-decisions",
        "4",
        "--torch-threads",
        "1",
        "--init-from",
        str(weights),
        "--log-std-init",
        "-1.5",
        "--value-warmup-decisions",
        "100",
        "--out-dir",
        str(run),
    )
    assert "weights from" in log and "only the critic learns until decision 100" in log
    fitted = torch.load(weights)
    trained = torch.load(run / "policy.pt")
    fresh = PolicyNet(PolicyNetConfig()).state_dict()
    # During the critic's warm-up the update moves the critic's head and nothing else: the encoder, trunk
    # and actor are the fit's, the Gaussian's spread the one asked for.
    for key in ("encoder.1.weight", "trunk.2.weight", "actor_mean.weight"):
        assert torch.equal(trained[key], fitted[key]), key
        assert not torch.equal(trained[key], fresh[key]), key
    assert not torch.equal(trained["critic.weight"], fitted["critic.weight"])
    assert trained["actor_log_std"].tolist() == pytest.approx([-1.5, -1.5])
