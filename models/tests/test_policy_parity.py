"""Torch and the daemon's tract runner agree on the exported network: for random inputs the goals match to
1e-4 and fall in the same cell of the policy window, so the daemon picks the goal torch would, and the
Gaussian's spread the daemon samples goals with is the trained one."""

import math
import subprocess

import numpy as np
import torch
from lookaround_models.export_policy import export
from lookaround_models.policy_net import ORIENTATION_BINS, PolicyNet, PolicyNetConfig

K = 128


def test_tract_runs_the_export_as_torch_does(tmp_path, evaluate_bin):
    torch.manual_seed(7)
    net = PolicyNet(PolicyNetConfig(map_size=K))
    # Larger weights than the initialisation so the goals spread over the window instead of sitting at 0.5,
    # and a spread of the Gaussian other than the initial one.
    with torch.no_grad():
        net.actor_mean.weight.mul_(100.0)
        net.actor_log_std.copy_(torch.tensor([-0.3, 0.2]))
    model = tmp_path / "policy.onnx"
    export(net, model)

    rng = np.random.default_rng(0)
    cases = 8
    # Yaws at bin centres: both sides must agree on the bin, not on rounding at its edge.
    bins = rng.integers(0, ORIENTATION_BINS, size=cases)
    yaws = (bins + 0.5) * (2 * math.pi / ORIENTATION_BINS) + rng.integers(-2, 3, size=cases) * 2 * math.pi
    maps = rng.uniform(0.0, 1.0, size=(cases, 2, K, K)).astype(np.float32)
    maps[::2, 0] *= rng.uniform(size=(cases // 2 + cases % 2, K, K)) < 0.05  # sparse H, as the map makes it
    maps *= rng.uniform(0.05, 1.0, size=(cases, 2, 1, 1)).astype(np.float32)  # cases unlike each other
    data = b"".join(
        np.float64(y).tobytes() + m.astype("<f4").tobytes() for y, m in zip(yaws, maps, strict=True)
    )
    cases_file = tmp_path / "cases.bin"
    cases_file.write_bytes(data)

    out = subprocess.run(
        [str(evaluate_bin), str(model), str(K), str(cases_file)], check=True, capture_output=True, text=True
    ).stdout.split("\n")
    rows = [line.split() for line in out if line]
    tract = np.array([[float(r[0]), float(r[1])] for r in rows])
    tract_bins = [int(r[2]) for r in rows]
    tract_std = np.array([[float(r[3]), float(r[4])] for r in rows])
    assert tract_bins == bins.tolist()

    with torch.no_grad():
        goal, _, std = net(torch.from_numpy(maps), torch.from_numpy(bins.astype(np.int64)))
    goal = goal.numpy()
    assert np.abs(tract_std - std.numpy()).max() < 1e-6
    assert np.allclose(tract_std, np.exp([-0.3, 0.2]), atol=1e-6)
    assert tract.shape == goal.shape == (cases, 2)
    assert np.abs(tract - goal).max() < 1e-4, np.abs(tract - goal).max()
    assert goal.std(axis=0).min() > 0.01  # the cases are not all the same goal
    # The same window cell: the goal the daemon plans to.
    assert (np.floor(tract * K) == np.floor(goal * K)).all()


class _MeanOnly(torch.nn.Module):
    """A network exported as before goals were sampled: goal and value, no ``goal_logit_std``."""

    def __init__(self, net: PolicyNet):
        super().__init__()
        self.net = net

    def forward(self, maps, orientation_bin):
        goal, value, _ = self.net(maps, orientation_bin)
        return goal, value


def test_daemon_samples_only_models_that_export_their_spread(tmp_path, lookaround_bin):
    torch.manual_seed(0)
    model = tmp_path / "mean_only.onnx"
    maps, bins = torch.zeros(1, 2, K, K), torch.zeros(1, dtype=torch.int64)
    torch.onnx.export(
        _MeanOnly(PolicyNet(PolicyNetConfig(map_size=K))).eval(),
        (maps, bins),
        str(model),
        input_names=["maps", "orientation_bin"],
        output_names=["goal", "value"],
        opset_version=18,
        dynamo=True,
        external_data=False,
    )

    def run(onnx_table: str) -> subprocess.CompletedProcess:
        config = tmp_path / "policy.toml"
        config.write_text(f'[daemon]\npolicy = "onnx"\nmodel_path = "{model}"\n{onnx_table}')
        return subprocess.run(
            [str(lookaround_bin), "run", "--config", str(config), "--url", "memq://", "--seconds", "1"],
            capture_output=True,
            text=True,
            timeout=60,
        )

    refused = run("")  # [daemon.onnx] sample = true by default
    assert refused.returncode != 0
    assert "goal_logit_std" in refused.stderr and str(model) in refused.stderr, refused.stderr
    taken = run("[daemon.onnx]\nsample = false\n")
    assert taken.returncode == 0, taken.stderr
