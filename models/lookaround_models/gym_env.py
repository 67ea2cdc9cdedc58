"""Gymnasium environments over ``lookaround gym``: the Rust simulator, semantic map and goal loop in a child
process, one policy decision per step.

A step is what the daemon does when it replans: the goal is planned to, the simulated robot follows the path
while every frame is fused into the map, and the step ends when the daemon would ask its policy again (after
N_replanning = 40 steps, on goal reached, on a blocked path, or one step after a failed plan). Episodes are
300 simulator steps on the training scenes; the end of an episode is a time limit (``truncated``), or with
``episode_end="terminal"`` the task's end (``terminated``: nothing comes after it to bootstrap from).

Observation (the policy's input, ``runtime/policy/README.md``): ``maps`` float32 [2, K, K] (the
disagreement map H, the explored map M with the agent drawn in) and ``orientation_bin`` in 0..72; and, for a
critic only (the daemon's policy has no such input), ``time_left`` float32 [1]: the fraction of the episode's
simulator steps still to come.
Action: the goal in [0, 1]^2 of the policy window (``LookaroundEnv``), or for PPO its pre-sigmoid logits
(``action="logit"``: the network's Gaussian lives there; the sigmoid is applied here).

Wire protocol: ``runtime/gym/src/protocol.rs``. Several environments in parallel are several children;
``LookaroundVecEnv`` sends every step before it reads any reply, so the children work at the same time.
"""

import functools
import json
import os
import struct
import subprocess
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

MAGIC = b"LKGYM002"
EPISODE_ENDS = ("truncated", "terminal")
"""How an episode's last step is reported: a time limit, or the task's end."""
MAX_REPLY_BYTES = 1 << 28
"""Largest reply accepted from the child (K = 128 needs 128 KiB of maps plus a small JSON)."""

SHARED = ("REWARDS", "SPLITS", "LOGIT_BOUND", "ORIENTATION_BINS")
"""Names and bounds this module shares with Rust. None is copied here: each comes from the hello of
``lookaround gym`` (``runtime/gym/src/protocol.rs``), read once from the binary on first use
(``shared()``), and every ``GymProcess`` also reads them from its own child's hello:

- ``REWARDS``: names of ``lookaround gym --reward`` (Look Around with each disagreement score, then the
  baselines), ``lookaround_gym::RewardKind``;
- ``SPLITS``: scene-seed ranges ``(first, end)`` of the simulator's splits, ``lookaround_sim::SceneSplit``;
- ``LOGIT_BOUND``: bound of the logit action space (PPO's samples beyond it are clipped before the
  sigmoid), ``lookaround_policy::LOGIT_BOUND``;
- ``ORIENTATION_BINS``: bins of the policy's orientation input, ``lookaround_policy::ORIENTATION_BINS``.
"""

ROOT = Path(__file__).resolve().parents[2]


def find_binary() -> Path:
    """``$LOOKAROUND_BIN``, else the release build, else the debug build of this checkout."""
    if env := os.environ.get("LOOKAROUND_BIN"):
        return Path(env)
    for profile in ("release", "debug"):
        path = ROOT / "target" / profile / "lookaround"
        if path.exists():
            return path
    raise FileNotFoundError(
        "no lookaround binary: run `cargo build --release -p lookaround` or set LOOKAROUND_BIN"
    )


def _shared_of(hello: bytes) -> dict[str, Any]:
    """The shared names and bounds a hello carries after the reward's name, under this module's names."""
    (name_len,) = struct.unpack_from("<H", hello, 20)
    at = 22 + name_len
    (n,) = struct.unpack_from("<I", hello, at)
    doc = json.loads(hello[at + 4 : at + 4 + n])
    return {
        "REWARDS": tuple(doc["rewards"]),
        "SPLITS": {name: (lo, hi) for name, (lo, hi) in doc["splits"]},
        "LOGIT_BOUND": float(doc["logit_bound"]),
        "ORIENTATION_BINS": int(doc["orientation_bins"]),
    }


@functools.cache
def shared(binary: Path | None = None) -> dict[str, Any]:
    """``REWARDS``, ``SPLITS``, ``LOGIT_BOUND`` and ``ORIENTATION_BINS`` as ``binary`` (default:
    ``find_binary()``) states them in its gym hello; the child is started for the hello alone."""
    gym = GymProcess("lookaround-entropy", binary=binary, episode_steps=1)
    try:
        return dict(gym.shared)
    finally:
        gym.close()


def __getattr__(name: str) -> Any:
    # The shared names, from the binary on first use (PEP 562), so that Python copies none of them.
    if name in SHARED:
        return shared()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class GymError(RuntimeError):
    """The child refused a request (its message) or broke the protocol."""


class GymProcess:
    """One ``lookaround gym`` child and its framing.

    ``policy`` (``random``, ``frontier`` or ``onnx`` with ``model_path``) gives the child a goal source of the
    daemon's own for ``send_own_step`` (evaluation).
    """

    def __init__(
        self,
        reward: str,
        binary: Path | None = None,
        config: Path | None = None,
        episode_steps: int = 300,
        policy: str | None = None,
        model_path: Path | None = None,
    ):
        cmd = [str(binary or find_binary()), "gym", "--reward", reward, "--episode-steps", str(episode_steps)]
        if config is not None:
            cmd += ["--config", str(config)]
        if policy is not None:
            cmd += ["--policy", policy]
        if model_path is not None:
            cmd += ["--model-path", str(model_path)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        hello = self._read_frame()
        if hello[:8] != MAGIC:
            raise GymError(f"{cmd[0]} did not greet with {MAGIC!r}: {hello[:16]!r}")
        self.k, self.episode_steps, self.replan_steps, name_len = struct.unpack_from("<IIIH", hello, 8)
        self.reward = hello[22 : 22 + name_len].decode()
        self.shared = _shared_of(hello)

    def _read_exact(self, n: int) -> bytes:
        data = self.proc.stdout.read(n)
        if data is None or len(data) != n:
            code = self.proc.poll()
            raise GymError(f"lookaround gym ended mid-reply (exit status {code}); see its stderr")
        return data

    def _read_frame(self) -> bytes:
        (n,) = struct.unpack("<I", self._read_exact(4))
        if n == 0 or n > MAX_REPLY_BYTES:
            raise GymError(f"reply frame of {n} bytes: expected 1 to {MAX_REPLY_BYTES}")
        return self._read_exact(n)

    def send(self, payload: bytes) -> None:
        """Writes one request frame."""
        self.proc.stdin.write(struct.pack("<I", len(payload)) + payload)
        self.proc.stdin.flush()

    def send_reset(self, scene_seed: int, episode_seed: int | None = None) -> None:
        """A new episode in scene ``scene_seed``; ``episode_seed`` seeds the detector and random goals."""
        seeds = struct.pack("<Q", scene_seed)
        if episode_seed is not None:
            seeds += struct.pack("<Q", episode_seed)
        self.send(b"R" + seeds)

    def send_step(self, u: float, v: float) -> None:
        self.send(b"S" + struct.pack("<ff", u, v))

    def send_own_step(self) -> None:
        """A decision by the child's own ``policy``."""
        self.send(b"A")

    def recv(self) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The reply to the last request: observation, reward, done, info; ``GymError`` for an ``E`` reply."""
        frame = self._read_frame()
        if frame[:1] == b"E":
            raise GymError(frame[1:].decode(errors="replace"))
        if frame[:1] != b"O":
            raise GymError(f"reply starts with {frame[:1]!r}, expected O or E")
        orientation_bin, reward, done, info_len = struct.unpack_from("<IdBI", frame, 1)
        head = 1 + 4 + 8 + 1 + 4
        info = json.loads(frame[head : head + info_len])
        planes = np.frombuffer(frame, dtype="<f4", offset=head + info_len)
        if planes.size != 2 * self.k * self.k:
            raise GymError(f"reply carries {planes.size} map cells, expected 2 x {self.k}^2")
        time_left = max(0.0, 1.0 - info["sim_steps"] / self.episode_steps)
        obs = {
            "maps": planes.reshape(2, self.k, self.k).copy(),
            "orientation_bin": np.int64(orientation_bin),
            "time_left": np.array([time_left], dtype=np.float32),
        }
        return obs, reward, bool(done), info

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send(b"Q")
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -30.0, 30.0)))


class LookaroundEnv(gym.Env):
    """One simulated home per episode, one policy decision per step.

    ``reset(options={"scene_seed": s})`` picks the scene; otherwise a random one of ``split`` from the
    environment's seeded generator.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        reward: str = "lookaround-entropy",
        *,
        split: str = "train",
        action: str = "unit",
        binary: Path | None = None,
        config: Path | None = None,
        episode_steps: int = 300,
        episode_end: str = "truncated",
    ):
        if action not in ("unit", "logit"):
            raise ValueError(f"unknown action {action!r}: expected unit or logit")
        if episode_end not in EPISODE_ENDS:
            ends = ", ".join(EPISODE_ENDS)
            raise ValueError(f"unknown episode_end {episode_end!r}: expected one of {ends}")
        self.split, self.action_kind, self.episode_end = split, action, episode_end
        self.gym = GymProcess(reward, binary=binary, config=config, episode_steps=episode_steps)
        splits = self.gym.shared["SPLITS"]
        if split not in splits:
            self.gym.close()
            raise ValueError(f"unknown split {split!r}: expected one of {', '.join(splits)}")
        self.splits = splits
        k = self.gym.k
        self.observation_space = spaces.Dict(
            {
                # H in units of one object's largest score (unclipped: a cell may hold several), M in [0, 1].
                "maps": spaces.Box(0.0, np.inf, shape=(2, k, k), dtype=np.float32),
                "orientation_bin": spaces.Discrete(self.gym.shared["ORIENTATION_BINS"]),
                "time_left": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
            }
        )
        # SB3 wants finite bounds; sigmoid(+-LOGIT_BOUND) is within 5e-5 of the window's edges.
        bound = self.gym.shared["LOGIT_BOUND"]
        low, high = (0.0, 1.0) if action == "unit" else (-bound, bound)
        self.action_space = spaces.Box(low, high, shape=(2,), dtype=np.float32)

    def goal_of(self, action: np.ndarray) -> tuple[float, float]:
        """The goal (u, v) in [0, 1]^2 an action stands for."""
        a = np.asarray(action, dtype=np.float64).reshape(2)
        g = _sigmoid(a) if self.action_kind == "logit" else np.clip(a, 0.0, 1.0)
        return float(g[0]), float(g[1])

    def reset_send(self, *, seed: int | None = None, options: dict | None = None) -> None:
        super().reset(seed=seed)
        scene_seed = (options or {}).get("scene_seed")
        if scene_seed is None:
            lo, hi = self.splits[self.split]
            scene_seed = int(self.np_random.integers(lo, hi))
        self.gym.send_reset(int(scene_seed))

    def reset_recv(self):
        obs, _, _, info = self.gym.recv()
        return obs, info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.reset_send(seed=seed, options=options)
        return self.reset_recv()

    def step_send(self, action: np.ndarray) -> None:
        self.gym.send_step(*self.goal_of(action))

    def step_recv(self):
        obs, reward, done, info = self.gym.recv()
        terminal = self.episode_end == "terminal"
        return obs, reward, done and terminal, done and not terminal, info

    def step(self, action: np.ndarray):
        self.step_send(action)
        return self.step_recv()

    def close(self) -> None:
        self.gym.close()


class LookaroundVecEnv(DummyVecEnv):
    """``n`` environments, one child each, stepped together: every request goes out before any reply is read.

    Auto-resets a finished environment as SB3 expects (``terminal_observation`` and ``TimeLimit.truncated``
    in its info).
    """

    def __init__(self, n: int, reward: str = "lookaround-entropy", **kwargs):
        if n < 1:
            raise ValueError(f"n = {n}: expected at least one environment")
        envs = [LookaroundEnv(reward, **kwargs) for _ in range(n)]
        super().__init__([lambda e=e: e for e in envs])

    def reset(self):
        for i, env in enumerate(self.envs):
            options = self._options[i] or None
            env.reset_send(seed=self._seeds[i], options=options)
        for i, env in enumerate(self.envs):
            obs, self.reset_infos[i] = env.reset_recv()
            self._save_obs(i, obs)
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def step_wait(self):
        for i, env in enumerate(self.envs):
            env.step_send(self.actions[i])
        for i, env in enumerate(self.envs):
            obs, self.buf_rews[i], terminated, truncated, info = env.step_recv()
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = env.reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), list(self.buf_infos)
