"""Environment throughput of `lookaround gym`: simulator steps per second of one child pinned to one core,
random goals, whole 300-step episodes on training scenes.

    cargo build --release -p lookaround
    .venv/bin/python models/bench/gym_steps.py --episodes 5 [--config small.toml]
"""

import argparse
import os
import time
from pathlib import Path

import numpy as np
from lookaround_models.gym_env import LookaroundEnv


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--binary", type=Path, default=Path("target/release/lookaround"))
    parser.add_argument("--core", type=int, default=0, help="the core the child is pinned to")
    args = parser.parse_args()
    env = LookaroundEnv("lookaround-entropy", binary=args.binary, config=args.config)
    os.sched_setaffinity(env.gym.proc.pid, {args.core})
    rng = np.random.default_rng(0)
    steps, decisions, started = 0, 0, time.perf_counter()
    for episode in range(args.episodes):
        env.reset(options={"scene_seed": episode})
        done = False
        while not done:
            _, _, _, done, info = env.step(rng.uniform(0.0, 1.0, size=2))
            decisions += 1
        steps += info["sim_steps"]
    seconds = time.perf_counter() - started
    env.close()
    print(
        f"{steps} simulator steps, {decisions} decisions in {seconds:.1f} s: "
        f"{steps / seconds:.0f} steps/s, {decisions / seconds:.2f} decisions/s on one core"
    )


if __name__ == "__main__":
    main()
