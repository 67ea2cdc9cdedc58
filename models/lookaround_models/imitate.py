"""Imitation of the daemon's frontier policy by the paper's network: can it learn *where to go* from [H, M]?

    python -m lookaround_models.imitate collect --episodes 3000 --out /tmp/frontier.npz
    python -m lookaround_models.imitate fit --data /tmp/frontier.npz --sizes 5000,20000,0 --out-dir /tmp/bc

``collect`` runs ``lookaround gym --policy frontier`` on training scenes and keeps every decision whose plan
succeeded: the policy's input before the decision (H and M as bytes, the orientation bin) and the goal the
frontier policy chose, in [0, 1]^2 of that input's window (``window_min_xy_m``, ``window_side_m`` of the
gym's info). ``fit`` regresses ``PolicyNet``'s deterministic goal onto those goals
(squared error in metres) on the first n decisions of the training episodes, for each n of ``--sizes``
(0: all), and reports the goal error on held-out episodes against the best constant goal. The eight
symmetries of the square (rotations by 90 degrees and mirror images, with the orientation bin and the goal
moved along) multiply the data; a world-aligned window makes them exact up to half a cell.

The best epoch's network is written as ``bc-<n>.pt`` (a ``PolicyNet`` state_dict: what ``lookaround-train
--init-from`` starts PPO from) and ``bc-<n>.onnx`` (what the daemon and ``lookaround-eval-policies`` run).
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from lookaround_models.export_policy import export
from lookaround_models.gym_env import ORIENTATION_BINS, SPLITS, GymProcess
from lookaround_models.policy_net import PolicyNet, PolicyNetConfig


def _window_goal(goal_xy: list[float], before: dict) -> tuple[float, float]:
    """The goal in [0, 1]^2 of the window of the observation ``before`` was the info of."""
    (x0, y0), side = before["window_min_xy_m"], before["window_side_m"]
    return (goal_xy[0] - x0) / side, (goal_xy[1] - y0) / side


def collect(
    out: Path,
    episodes: int,
    envs: int,
    config: Path | None,
    seed: int,
    split: str,
    binary: Path | None = None,
    episode_steps: int = 300,
) -> None:
    """Frontier decisions of ``episodes`` episodes on ``split`` scenes, ``envs`` children at a time."""
    rng = np.random.default_rng(seed)
    lo, hi = SPLITS[split]
    children = [
        GymProcess("coverage", binary=binary, config=config, episode_steps=episode_steps, policy="frontier")
        for _ in range(envs)
    ]
    maps, bins, goals, episode_of = [], [], [], []
    skipped, started, done, side_m = 0, time.monotonic(), 0, 0.0
    try:
        next_episode = 0
        state: list[tuple[int, dict, dict] | None] = [None] * envs

        def start(i: int) -> None:
            nonlocal next_episode, side_m
            children[i].send_reset(int(rng.integers(lo, hi)), int(rng.integers(0, 2**63)))
            obs, _, _, info = children[i].recv()
            side_m = info["window_side_m"]  # the configuration's: the same in every reply
            state[i] = (next_episode, obs, info)
            next_episode += 1

        for i in range(min(envs, episodes)):
            start(i)
        while any(s is not None for s in state):
            live = [i for i, s in enumerate(state) if s is not None]
            for i in live:
                children[i].send_own_step()
            for i in live:
                episode, obs, before = state[i]
                after_obs, _, finished, info = children[i].recv()
                if info["plan_error"] is None and info["goal_xy_m"] is not None:
                    u, v = _window_goal(info["goal_xy_m"], before)
                    maps.append(np.round(obs["maps"] * 255).astype(np.uint8))
                    bins.append(int(obs["orientation_bin"]))
                    goals.append((u, v))
                    episode_of.append(episode)
                else:
                    skipped += 1
                if finished:
                    done += 1
                    state[i] = None
                    if next_episode < episodes:
                        start(i)
                    if done % 50 == 0:
                        rate = len(goals) / (time.monotonic() - started)
                        print(
                            f"collect: {done}/{episodes} episodes, {len(goals)} decisions, {rate:.1f}/s",
                            flush=True,
                        )
                else:
                    state[i] = (episode, after_obs, info)
    finally:
        for child in children:
            child.close()
    if not goals:
        raise SystemExit(f"collect: no successful plan in {episodes} episodes ({skipped} failed)")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        out,
        maps=np.stack(maps),
        orientation_bin=np.array(bins, dtype=np.int64),
        goal=np.array(goals, dtype=np.float32),
        episode=np.array(episode_of, dtype=np.int64),
        window_side_m=np.float64(side_m),
    )
    print(
        f"collect: wrote {out}: {len(goals)} decisions of {episodes} episodes ({skipped} failed plans "
        f"skipped), {time.monotonic() - started:.0f} s",
        flush=True,
    )


def symmetries(maps: torch.Tensor, bins: torch.Tensor, goals: torch.Tensor, which: torch.Tensor):
    """The batch moved by symmetry ``which`` (0 to 7) of the square: ``which % 4`` quarter turns
    counter-clockwise (x towards y), then a mirror image in x when ``which >= 4``. Maps are [B, 2, K, K]
    with rows along y and columns along x; goals are (u along x, v along y) in [0, 1]^2."""
    maps, bins, goals = maps.clone(), bins.clone(), goals.clone()
    for w in range(8):
        sel = which == w
        if not sel.any():
            continue
        m, b, g = maps[sel], bins[sel], goals[sel] - 0.5
        turns = w % 4
        # A quarter turn maps (x, y) to (-y, x): column c' = K-1-r, row r' = c.
        m = torch.rot90(m, turns, dims=(-1, -2))
        for _ in range(turns):
            g = torch.stack([-g[:, 1], g[:, 0]], dim=1)
        b = (b + turns * ORIENTATION_BINS // 4) % ORIENTATION_BINS
        if w >= 4:
            m = torch.flip(m, dims=(-1,))
            g = torch.stack([-g[:, 0], g[:, 1]], dim=1)
            b = (ORIENTATION_BINS // 2 - 1 - b) % ORIENTATION_BINS
        maps[sel], bins[sel], goals[sel] = m, b, g + 0.5
    return maps, bins, goals


def fit(
    data: Path,
    sizes: list[int],
    epochs: int,
    out_dir: Path,
    val_fraction: float,
    seed: int,
    lr: float,
    augment: bool,
    log_std: float,
) -> list[dict]:
    """For each n of ``sizes``: train a fresh ``PolicyNet`` on the first n training decisions; report the
    held-out goal error (metres) against the best constant goal."""
    d = np.load(data)
    maps, bins, goals, episode = d["maps"], d["orientation_bin"], d["goal"], d["episode"]
    k, side_m = maps.shape[-1], float(d["window_side_m"])
    episodes = int(episode.max()) + 1
    val_from = episodes - max(1, round(episodes * val_fraction))
    if val_from < 1:
        raise SystemExit(f"fit: {data} holds {episodes} episode(s): need 2 or more (one held out)")
    train_idx, val_idx = np.flatnonzero(episode < val_from), np.flatnonzero(episode >= val_from)
    out_dir.mkdir(parents=True, exist_ok=True)
    val_maps = torch.from_numpy(maps[val_idx]).float() / 255
    val_bins, val_goals = torch.from_numpy(bins[val_idx]), torch.from_numpy(goals[val_idx])
    results = []
    for n in sizes:
        torch.manual_seed(seed)
        idx = train_idx if n == 0 else train_idx[:n]
        const = torch.from_numpy(goals[idx].mean(axis=0))
        const_err = ((val_goals - const).norm(dim=1) * side_m).mean().item()
        centre_err = ((val_goals - 0.5).norm(dim=1) * side_m).mean().item()
        net = PolicyNet(PolicyNetConfig(map_size=k))
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        gen = np.random.default_rng(seed)
        best = (float("inf"), 0)
        started = time.monotonic()
        for epoch in range(epochs):
            net.train()
            order = gen.permutation(idx)
            train_loss = 0.0
            for start in range(0, len(order), 64):
                b = np.sort(order[start : start + 64])
                m = torch.from_numpy(maps[b]).float() / 255
                o, g = torch.from_numpy(bins[b]), torch.from_numpy(goals[b])
                if augment:
                    m, o, g = symmetries(m, o, g, torch.randint(0, 8, (len(b),)))
                pred = net(m, o)[0]
                loss = (((pred - g) * side_m) ** 2).sum(dim=1).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                train_loss += loss.item() * len(b)
            net.eval()
            with torch.no_grad():
                pred = torch.cat(
                    [
                        net(val_maps[i : i + 256], val_bins[i : i + 256])[0]
                        for i in range(0, len(val_idx), 256)
                    ]
                )
            val_err = ((pred - val_goals).norm(dim=1) * side_m).mean().item()
            if val_err < best[0]:
                best = (val_err, epoch + 1)
                torch.save(net.state_dict(), out_dir / f"bc-{len(idx)}.pt")
            rms = np.sqrt(train_loss / len(idx))
            print(
                f"fit n={len(idx)} epoch {epoch + 1}/{epochs}: train rms {rms:.3f} m"
                f"  val error {val_err:.3f} m (constant {const_err:.3f} m, robot {centre_err:.3f} m)"
                f"  {time.monotonic() - started:.0f} s",
                flush=True,
            )
        # The best epoch's network as the daemon loads it, its goals drawn with ``log_std`` around the mean.
        net.load_state_dict(torch.load(out_dir / f"bc-{len(idx)}.pt"))
        with torch.no_grad():
            net.actor_log_std.fill_(log_std)
        export(net, out_dir / f"bc-{len(idx)}.onnx")
        results.append(
            {
                "train_decisions": len(idx),
                "val_decisions": len(val_idx),
                "val_error_m": best[0],
                "best_epoch": best[1],
                "constant_error_m": const_err,
                "robot_error_m": centre_err,
                "seconds": time.monotonic() - started,
            }
        )
    (out_dir / "fit.json").write_text(json.dumps(results, indent=2) + "\n")
    for r in results:
        print(
            f"fit: {r['train_decisions']:>6} decisions: val error {r['val_error_m']:.3f} m at epoch "
            f"{r['best_epoch']}, constant {r['constant_error_m']:.3f} m, robot {r['robot_error_m']:.3f} m"
        )
    return results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="frontier decisions from the simulator")
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--episodes", type=int, default=300)
    c.add_argument("--envs", type=int, default=2, help="simulator children (one core each)")
    c.add_argument("--config", type=Path, default=Path(__file__).resolve().parents[1] / "train_small.toml")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--split", default="train", choices=sorted(SPLITS))
    c.add_argument("--episode-steps", type=int, default=300, help="simulator steps per episode")
    c.add_argument("--binary", type=Path, help="the lookaround binary (default: as gym_env finds it)")
    f = sub.add_parser("fit", help="regress the network's goal onto the collected goals")
    f.add_argument("--data", type=Path, required=True)
    f.add_argument("--sizes", default="0", help="comma-separated training-set sizes, 0 for all")
    f.add_argument("--epochs", type=int, default=10)
    f.add_argument("--out-dir", type=Path, required=True)
    f.add_argument("--val-fraction", type=float, default=0.15, help="share of episodes held out")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--lr", type=float, default=3e-4)
    f.add_argument(
        "--augment",
        type=lambda s: s.lower() in ("1", "true", "yes"),
        default=True,
        help="the square's eight symmetries (true/false)",
    )
    f.add_argument(
        "--log-std",
        type=float,
        default=-1.5,
        help="log std (logit space) of the exported networks' goal draws",
    )
    f.add_argument("--torch-threads", type=int, default=0)
    args = parser.parse_args(argv)
    if args.command == "collect":
        collect(
            args.out,
            args.episodes,
            args.envs,
            args.config,
            args.seed,
            args.split,
            args.binary,
            args.episode_steps,
        )
    else:
        torch.set_num_threads(args.torch_threads or len(os.sched_getaffinity(0)))
        fit(
            args.data,
            [int(s) for s in args.sizes.split(",")],
            args.epochs,
            args.out_dir,
            args.val_fraction,
            args.seed,
            args.lr,
            args.augment,
            args.log_std,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
