"""The real training script with a tiny budget: it trains, logs, checkpoints, exports an ONNX the daemon's
runner loads, and resumes from its checkpoint."""

import csv
import subprocess
import sys

import onnx
import pytest
from lookaround_models.curves import scalars_of


def _train(*args):
    return subprocess.run(
        [sys.executable, "-m", "lookaround_models.train", *args],
        check=True,
        capture_output=True,
        text=True,
        timeout=900,
    ).stdout


def test_train_writes_checkpoint_csv_and_onnx_then_resumes(
    tmp_path, lookaround_bin, small_config, evaluate_bin
):
    out = tmp_path / "run"
    common = ["--reward", "coverage", "--binary", str(lookaround_bin), "--config", str(small_config)]
    common += [
        "--episode-steps",
        "60",
        "--n-envs",
        "2",
        "--n-steps",
        "4",
        "--batch-size",
        "4",
        "--torch-threads",
        "1",
    ]
    log = _train(
        *common, "--seed", "0", "--total-decisions", "16", "--checkpoint-every", "8", "--out-dir", str(out)
    )
    assert "done at decision 16" in log
    assert "running (last 20)" in log  # at least one episode finished and was reported
    for name in ("ppo_final.zip", "policy.pt", "policy.onnx", "args.json", "progress.csv"):
        assert (out / name).stat().st_size > 0, name
    checkpoints = sorted((out / "checkpoints").glob("ppo_*.zip"), key=lambda p: int(p.stem.split("_")[1]))
    assert checkpoints, "no checkpoint written"
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert rows and {"time/total_timesteps", "train/value_loss", "train/approx_kl"} <= set(rows[-1])
    assert int(rows[-1]["time/total_timesteps"]) == 16
    # The same curves for TensorBoard (stable-baselines3's writer, `tensorboard --logdir OUT`).
    scalars = scalars_of(out)
    assert {"train/value_loss", "train/approx_kl"} <= set(scalars), sorted(scalars)

    model = onnx.load(str(out / "policy.onnx"))
    onnx.checker.check_model(model)
    assert [i.name for i in model.graph.input] == ["maps", "orientation_bin"]
    assert [o.name for o in model.graph.output] == ["goal", "value", "goal_logit_std"]
    # The daemon's runner loads it (interface checked at load) and returns a goal and the Gaussian's spread,
    # still the initial std 1 after so few updates at the paper's learning rate.
    cases = out / "case.bin"
    cases.write_bytes(b"\x00" * (8 + 4 * 2 * 128 * 128))
    goal = subprocess.run(
        [str(evaluate_bin), str(out / "policy.onnx"), "128", str(cases)],
        check=True,
        capture_output=True,
        text=True,
    )
    u, v, _, std_u, std_v = goal.stdout.split()
    assert 0.0 <= float(u) <= 1.0 and 0.0 <= float(v) <= 1.0
    assert abs(float(std_u) - 1.0) < 0.01 and abs(float(std_v) - 1.0) < 0.01

    log = _train(*common, "--resume", str(checkpoints[-1]), "--total-decisions", "24", "--out-dir", str(out))
    assert "resumed" in log and "at decision 16" in log
    assert "done at decision 24" in log
    rows = list(csv.DictReader((out / "resume-16" / "progress.csv").open()))
    assert int(rows[-1]["time/total_timesteps"]) == 24


def test_timed_critic_learns_alone_from_an_exported_start(tmp_path, lookaround_bin, small_config):
    """``--init-from`` an ONNX export, a timed critic and the warm-up over the whole run: the critic learns,
    the exported actor is the start's, weight for weight, with the std ``--log-std-init`` sets."""
    import numpy as np
    import torch
    from lookaround_models.export_policy import export, load_weights
    from lookaround_models.policy_net import PolicyNet
    from onnx import numpy_helper

    torch.manual_seed(7)
    start, net = tmp_path / "start.onnx", PolicyNet()
    with torch.no_grad():  # a trained start: no zero biases (the exporter merges equal constants)
        for name, param in net.named_parameters():
            if name.endswith("bias"):
                param.uniform_(-0.1, 0.1)
    export(net, start)
    out = tmp_path / "run"
    log = _train(
        *("--reward", "lookaround-entropy", "--binary", str(lookaround_bin), "--config", str(small_config)),
        *("--episode-steps", "60", "--n-envs", "2", "--n-steps", "4", "--batch-size", "4"),
        *("--torch-threads", "1", "--seed", "1", "--total-decisions", "16", "--out-dir", str(out)),
        *("--init-from", str(start), "--log-std-init", "-1.5", "--value-warmup-decisions", "16"),
        *("--critic", "timed", "--episode-end", "terminal"),
    )
    assert "only the critic learns" in log and "done at decision 16" in log
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert float(rows[-1]["train/value_loss"]) > 0

    def weights(path):
        return {i.name: numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer}

    before, after = weights(start), weights(out / "policy.onnx")
    actor = [n for n in before if n.split(".")[0] in ("encoder", "orientation", "trunk", "actor_mean")]
    assert len(actor) == 17
    for name in actor:
        np.testing.assert_array_equal(before[name], after[name], err_msg=name)
    np.testing.assert_allclose(after["goal_logit_std"], np.exp(-1.5), rtol=1e-6)
    # A file of another network is refused by name.
    torch.save({"encoder.1.weight": torch.zeros(1)}, tmp_path / "wrong.pt")
    with pytest.raises(RuntimeError, match="encoder"):
        load_weights(PolicyNet(), tmp_path / "wrong.pt")
    net.orientation = torch.nn.Embedding(10, 8)
    export(net, tmp_path / "bad.onnx")
    with pytest.raises(ValueError, match=r"orientation\.weight.*expected \[72, 8\]"):
        load_weights(PolicyNet(), tmp_path / "bad.onnx")
