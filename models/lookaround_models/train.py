"""Trains one exploration policy with PPO (stable-baselines3) in the simulator and exports it to ONNX.

    python -m lookaround_models.train --reward lookaround-entropy --seed 0 --total-decisions 6250
    lookaround-train --reward coverage --seed 1 --out-dir runs/coverage-1

One step of PPO is one policy decision (up to N_replanning = 40 simulator steps, see ``gym_env``).
Everything a run writes goes under ``--out-dir``:

    progress.csv            SB3's metrics per update (rollout/ep_rew_mean, train/approx_kl, ...) and ours
                            (episode/explored_m2, episode/total_disagreement, episode/objects, time/sim_steps)
    checkpoints/ppo_*.zip   every ``--checkpoint-every`` decisions (model, optimiser; ``--resume`` takes one)
    ppo_final.zip           the last state
    policy.pt               the network's state_dict (``export_policy --checkpoint`` takes it)
    policy.onnx             what the daemon's ``onnx`` policy loads (``[daemon] model_path``)
    args.json               the arguments of the run
    resume-<decision>/      progress.csv of a run resumed at that decision
"""

import csv
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from lookaround_models.cli import dataclass_parser
from lookaround_models.export_policy import export, load_weights
from lookaround_models.gym_env import EPISODE_ENDS, REWARDS, LookaroundVecEnv
from lookaround_models.sb3_policy import CRITICS, PaperPolicy


@dataclass
class Args:
    """Arguments of one training run (every field is a ``--flag``; underscores become dashes)."""

    reward: str = "lookaround-entropy"
    """The policy, by its reward: lookaround-{entropy,cosine,euclidean,count}, seal, curiosity, informative,
    coverage."""
    seed: int = 0
    """Seed of torch, of the scene draw and of PPO's sampling."""
    total_decisions: int = 6250
    """PPO steps (policy decisions) to train for (a decision is up to 40 simulator steps, ~28 on average)."""
    total_sim_steps: int = 0
    """If above 0, stop once this many simulator steps were taken instead (the paper's budget: 250000);
    ``--total-decisions`` is then only an upper bound."""
    n_envs: int = 2
    """Simulator children stepped in parallel (one core each)."""
    n_steps: int = 16
    """Decisions per environment per rollout (about two episodes of 300 steps)."""
    batch_size: int = 8
    """Minibatch size of each PPO epoch (n_envs * n_steps / batch_size minibatches)."""
    learning_rate: float = 2.5e-5
    """Adam's learning rate (paper: 2.5e-5)."""
    gamma: float = 0.99
    """Discount per decision (paper: 0.99)."""
    gae_lambda: float = 0.95
    """GAE's tau (paper: 0.95)."""
    clip_range: float = 0.2
    """PPO's clip (paper: 0.2)."""
    n_epochs: int = 4
    """PPO epochs per rollout (paper: 4)."""
    vf_coef: float = 0.5
    """Value-loss coefficient (paper: 0.5)."""
    ent_coef: float = 0.001
    """Entropy coefficient (paper: 0.001)."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip (paper: 0.5)."""
    mean_bound: float = 3.0
    """Bound of the policy's Gaussian mean in logit space (``PolicyNetConfig.mean_bound``)."""
    log_std_init: float = 0.0
    """Initial log std of the policy's Gaussian in logit space (``PolicyNetConfig.log_std_init``)."""
    target_kl: float = 0.0
    """If above 0, stop an update's epochs once the approximate KL from the rollout's policy exceeds 1.5 x
    this (SB3's ``target_kl``; the paper has none)."""
    value_warmup_decisions: int = 0
    """For this many decisions only the critic learns (its head, or all of a timed one); the encoder, trunk
    and actor stay as ``--init-from`` left them, so the value loss of an untrained critic does not undo a
    warm start through the trunk the actor shares."""
    critic: str = "shared"
    """The critic: ``shared`` (the network's own value head on the trunk the actor reads, the paper's) or
    ``timed`` (a copy of the encoder and trunk of its own, from ``--init-from`` too, whose head also reads
    the fraction of the episode left; ``sb3_policy``)."""
    episode_end: str = "truncated"
    """``truncated``: the 300-step end is a time limit and PPO bootstraps past it from the critic;
    ``terminal``: it is the task's end (the return is what the episode collects), as a critic that knows
    the time left can represent."""
    normalize_reward: bool = True
    """Divide rewards by a running standard deviation of the discounted return (SB3 ``VecNormalize``, not
    the observations). Without it the critic's targets (~reward / (1 - gamma), hundreds) grow the trunk the
    actor shares, and the actor's mean runs into a corner of the window (measured: logits (-3, -7) after
    3,000 decisions of coverage). The statistics start afresh on ``--resume``."""
    episode_steps: int = 300
    """Simulator steps per episode (paper: 300)."""
    config: str = ""
    """A lookaround TOML ([map], [daemon], [sim]) for the simulator children; the defaults if empty."""
    binary: str = ""
    """The lookaround binary; $LOOKAROUND_BIN, else target/release, else target/debug if empty."""
    out_dir: str = ""
    """Where the run writes; runs/<reward>-<seed> if empty."""
    checkpoint_every: int = 1000
    """Decisions between checkpoints."""
    resume: str = ""
    """A checkpoint zip to continue from (its step count and optimiser state carry on)."""
    init_from: str = ""
    """A ``PolicyNet`` state_dict (``.pt``) or exported policy (``.onnx``) to start from instead of the
    initialisation (``models/policies/imitation.onnx``: the frontier policy imitated, ``imitate fit``); the
    Gaussian's log std is set to ``--log-std-init`` all the same."""
    torch_threads: int = 0
    """Torch's intra-op threads; 0: the cores this process may run on (rollouts and updates alternate)."""


def parse_args(argv: list[str] | None = None) -> Args:
    """``--field value`` for every field of ``Args``, with its docstring as help."""
    parser = dataclass_parser(Args, __doc__)
    args = Args(**vars(parser.parse_args(argv)))
    if args.reward not in REWARDS:
        parser.error(f"--reward {args.reward}: expected one of {', '.join(REWARDS)}")
    if args.critic not in CRITICS:
        parser.error(f"--critic {args.critic}: expected one of {', '.join(CRITICS)}")
    if args.episode_end not in EPISODE_ENDS:
        parser.error(f"--episode-end {args.episode_end}: expected one of {', '.join(EPISODE_ENDS)}")
    if args.init_from and args.resume:
        parser.error("--init-from and --resume exclude each other (a checkpoint carries its own weights)")
    return args


class EpisodeStats(BaseCallback):
    """Logs what each finished episode did in the map, and prints a progress line with the running return."""

    def __init__(self, total: int, total_sim_steps: int = 0, sim_steps: int = 0):
        super().__init__()
        self.total = total
        self.total_sim_steps = total_sim_steps
        self.returns: list[float] = []
        self.sim_steps = sim_steps
        self.started = time.monotonic()

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            self.sim_steps += info["decision_steps"]
            if "episode" not in info:
                continue
            self.returns.append(float(info["episode"]["r"]))
            for key in ("explored_m2", "total_disagreement", "objects", "replans_failed"):
                self.logger.record_mean(f"episode/{key}", float(info[key]))
            running = float(np.mean(self.returns[-20:]))
            rate = self.num_timesteps / max(time.monotonic() - self.started, 1e-9)
            print(
                f"decision {self.num_timesteps:>7}/{self.total}  episodes {len(self.returns):>5}  "
                f"return {self.returns[-1]:9.3f}  running (last 20) {running:9.3f}  {rate:5.2f} decisions/s",
                flush=True,
            )
        self.logger.record("time/sim_steps", self.sim_steps)
        return not (self.total_sim_steps and self.sim_steps >= self.total_sim_steps)


class ValueWarmup(BaseCallback):
    """Freezes the actor's network until ``decisions`` decisions were taken: only the critic learns (the
    shared critic's head, or all of the timed critic)."""

    def __init__(self, decisions: int):
        super().__init__()
        self.decisions = decisions
        self.frozen = False

    def _set(self, frozen: bool) -> None:
        net = self.model.policy.net
        for name, param in net.named_parameters():
            param.requires_grad_(not frozen or name.startswith("critic."))
        self.frozen = frozen

    def _on_training_start(self) -> None:
        if self.num_timesteps < self.decisions:
            self._set(True)
            print(f"train: only the critic learns until decision {self.decisions}", flush=True)

    def _on_rollout_start(self) -> None:
        if self.frozen and self.num_timesteps >= self.decisions:
            self._set(False)
            print(f"train: decision {self.num_timesteps}: every weight learns", flush=True)

    def _on_step(self) -> bool:
        return True


def logged_sim_steps(out: Path, decision: int) -> int:
    """Simulator steps the run had taken by ``decision``, from its progress CSVs (for ``--resume``)."""
    best = (-1, 0)
    for path in [out / "progress.csv", *out.glob("resume-*/progress.csv")]:
        if not path.exists():
            continue
        for row in csv.DictReader(path.open()):
            done, steps = row.get("time/total_timesteps"), row.get("time/sim_steps")
            if done and steps and best[0] < int(done) <= decision:
                best = (int(done), int(float(steps)))
    return best[1]


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    # ---- setup -----------------------------------------------------------------------------------------
    threads = args.torch_threads or len(os.sched_getaffinity(0))
    torch.set_num_threads(threads)
    torch.manual_seed(args.seed)
    out = Path(args.out_dir or f"runs/{args.reward}-{args.seed}")
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    (out / "args.json").write_text(json.dumps(asdict(args), indent=2) + "\n")
    venv = LookaroundVecEnv(
        args.n_envs,
        args.reward,
        action="logit",
        binary=Path(args.binary) if args.binary else None,
        config=Path(args.config) if args.config else None,
        episode_steps=args.episode_steps,
        episode_end=args.episode_end,
    )
    venv.seed(args.seed)
    # The monitor sees the true rewards (episode returns, the CSV); PPO sees the normalised ones.
    env = VecMonitor(venv)
    if args.normalize_reward:
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=args.gamma)
    print(
        f"train: {args.reward}, seed {args.seed}, {args.total_decisions} decisions, "
        f"{args.n_envs} simulators, "
        f"K = {venv.envs[0].gym.k}, torch threads {threads}, writing {out}",
        flush=True,
    )

    # ---- model -----------------------------------------------------------------------------------------
    if args.resume:
        model = PPO.load(args.resume, env=env, device="cpu")
        print(f"train: resumed {args.resume} at decision {model.num_timesteps}", flush=True)
    else:
        model = PPO(
            PaperPolicy,
            env,
            learning_rate=args.learning_rate,
            n_steps=args.n_steps,
            batch_size=args.batch_size,
            n_epochs=args.n_epochs,
            gamma=args.gamma,
            gae_lambda=args.gae_lambda,
            clip_range=args.clip_range,
            ent_coef=args.ent_coef,
            vf_coef=args.vf_coef,
            max_grad_norm=args.max_grad_norm,
            target_kl=args.target_kl or None,
            seed=args.seed,
            policy_kwargs={
                "net_config": {"mean_bound": args.mean_bound, "log_std_init": args.log_std_init},
                "critic": args.critic,
            },
            device="cpu",
            verbose=0,
        )
    if args.init_from:
        net = model.policy.net
        load_weights(net, Path(args.init_from))
        with torch.no_grad():
            net.actor_log_std.fill_(args.log_std_init)
        if model.policy.timed_critic is not None:
            model.policy.timed_critic.body.load_state_dict(net.state_dict())
        print(f"train: weights from {args.init_from}, log std {args.log_std_init}", flush=True)
    # A resumed run logs beside the first (SB3's CSV writer starts its file anew).
    log_dir = out / f"resume-{model.num_timesteps}" if args.resume else out
    model.set_logger(configure(str(log_dir), ["csv", "tensorboard"]))  # tensorboard --logdir OUT

    # ---- train -----------------------------------------------------------------------------------------
    started = time.monotonic()
    sim_steps = logged_sim_steps(out, model.num_timesteps) if args.resume else 0
    callbacks = [
        EpisodeStats(args.total_decisions, args.total_sim_steps, sim_steps),
        CheckpointCallback(
            max(args.checkpoint_every // args.n_envs, 1), str(out / "checkpoints"), name_prefix="ppo"
        ),
    ]
    if args.value_warmup_decisions:
        callbacks.append(ValueWarmup(args.value_warmup_decisions))
    remaining = max(args.total_decisions - model.num_timesteps, 0)
    try:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=not args.resume)
    finally:
        env.close()

    # ---- save and export -------------------------------------------------------------------------------
    model.save(out / "ppo_final.zip")
    net = model.policy.net
    torch.save(net.state_dict(), out / "policy.pt")
    export(net, out / "policy.onnx")
    print(
        f"train: done at decision {model.num_timesteps}, {callbacks[0].sim_steps} simulator steps, "
        f"{time.monotonic() - started:.0f} s; wrote {out / 'policy.onnx'}",
        flush=True,
    )


if __name__ == "__main__":
    main(sys.argv[1:])
