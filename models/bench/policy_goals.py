"""Where a training run's policy sends the robot, checkpoint by checkpoint: the actor's mean (pre-sigmoid
logits and the goal in [0, 1]^2 of the window) on the first observations of a few test scenes, its standard
deviation, and how much the goal depends on the input (the largest distance between the goals of the
different observations). A policy whose goal no longer depends on its input has learnt a constant.

    .venv/bin/python models/bench/policy_goals.py runs/lookaround-entropy-0 [--config models/train_small.toml]
"""

import argparse
from pathlib import Path

import numpy as np
import torch
from lookaround_models.gym_env import ROOT, SPLITS, LookaroundEnv
from stable_baselines3 import PPO


def observations(config: Path, scenes: int) -> list[dict]:
    """The first two observations (reset, then one decision to a goal 2.56 m east of the window's centre: of
    the robot, as the window follows it) of each test scene."""
    env = LookaroundEnv("lookaround-entropy", config=config)
    out = []
    try:
        for i in range(scenes):
            obs, _ = env.reset(options={"scene_seed": SPLITS["test"][0] + i})
            out.append(obs)
            obs, *_ = env.step(np.array([0.6, 0.5]))
            out.append(obs)
    finally:
        env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path, help="a lookaround-train --out-dir")
    parser.add_argument("--config", type=Path, default=ROOT / "models" / "train_small.toml")
    parser.add_argument("--scenes", type=int, default=3)
    args = parser.parse_args()
    obs = observations(args.config, args.scenes)
    maps = torch.as_tensor(np.stack([o["maps"] for o in obs])).float()
    bins = torch.as_tensor(np.array([int(o["orientation_bin"]) for o in obs])).long()
    zips = sorted((args.run / "checkpoints").glob("ppo_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    head = ("decision", "mean logits (x, y)", "goal (u, v)", "std", "goal spread")
    print("{:>9}  {:>19}  {:>13}  {:>11}  {:>11}".format(*head))
    for path in [*zips, args.run / "ppo_final.zip"]:
        if not path.exists():
            continue
        model = PPO.load(path, device="cpu")
        with torch.no_grad():
            dist, _ = model.policy.net.distribution(maps, bins)
        mean = dist.mean.numpy()
        goal = 1.0 / (1.0 + np.exp(-mean))
        spread = max(np.linalg.norm(a - b) for a in goal for b in goal)
        m, g, s = mean.mean(axis=0), goal.mean(axis=0), dist.stddev.numpy()[0]
        print(
            f"{model.num_timesteps:>9}  {m[0]:>9.2f} {m[1]:>9.2f}  {g[0]:>6.3f} {g[1]:>6.3f}  "
            f"{s[0]:>5.3f} {s[1]:>5.3f}  {spread:>11.4f}"
        )


if __name__ == "__main__":
    main()
