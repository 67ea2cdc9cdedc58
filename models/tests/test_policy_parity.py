"""Torch and the daemon's tract runner agree on the exported network: for random inputs the goals match to
1e-4 and fall in the same cell of the policy window, so the daemon picks the goal torch would."""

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
    # Larger weights than the initialisation so the goals spread over the window instead of sitting at 0.5.
    with torch.no_grad():
        net.actor_mean.weight.mul_(20.0)
    model = tmp_path / "policy.onnx"
    export(net, model)

    rng = np.random.default_rng(0)
    cases = 8
    # Yaws at bin centres: both sides must agree on the bin, not on rounding at its edge.
    bins = rng.integers(0, ORIENTATION_BINS, size=cases)
    yaws = (bins + 0.5) * (2 * math.pi / ORIENTATION_BINS) + rng.integers(-2, 3, size=cases) * 2 * math.pi
    maps = rng.uniform(0.0, 1.0, size=(cases, 2, K, K)).astype(np.float32)
    maps[::2, 0] *= rng.uniform(size=(cases // 2 + cases % 2, K, K)) < 0.05  # sparse H, as the map makes it
    data = b"".join(
        np.float64(y).tobytes() + m.astype("<f4").tobytes() for y, m in zip(yaws, maps, strict=True)
    )
    cases_file = tmp_path / "cases.bin"
    cases_file.write_bytes(data)

    out = subprocess.run(
        [str(evaluate_bin), str(model), str(K), str(cases_file)], check=True, capture_output=True, text=True
    ).stdout.split("\n")
    tract = np.array([[float(a), float(b)] for a, b, _ in (line.split() for line in out if line)])
    tract_bins = [int(line.split()[2]) for line in out if line]
    assert tract_bins == bins.tolist()

    with torch.no_grad():
        goal, _ = net(torch.from_numpy(maps), torch.from_numpy(bins.astype(np.int64)))
    goal = goal.numpy()
    assert tract.shape == goal.shape == (cases, 2)
    assert np.abs(tract - goal).max() < 1e-4, np.abs(tract - goal).max()
    assert goal.std(axis=0).min() > 0.01  # the cases are not all the same goal
    # The same window cell: the goal the daemon plans to.
    assert (np.floor(tract * K) == np.floor(goal * K)).all()
