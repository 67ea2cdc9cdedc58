"""The gymnasium environment over `lookaround gym`: the reset/step contract, rewards that are there where the
map says they are, parallel children, and clear refusals of bad requests."""

import struct
import subprocess

import numpy as np
import pytest
from lookaround_models.gym_env import REWARDS, GymError, LookaroundEnv, LookaroundVecEnv

TEST_SCENE = 1_100_000  # the demo's scene: 2 rooms, 6 target objects


def _env(lookaround_bin, small_config, reward="lookaround-entropy", episode_steps=120, **kw):
    return LookaroundEnv(
        reward, binary=lookaround_bin, config=small_config, episode_steps=episode_steps, **kw
    )


def test_reset_and_step_follow_the_contract(lookaround_bin, small_config):
    env = _env(lookaround_bin, small_config)
    try:
        assert env.gym.k == 128 and env.gym.replan_steps == 40 and env.gym.reward == "lookaround-entropy"
        obs, info = env.reset(options={"scene_seed": TEST_SCENE})
        assert env.observation_space.contains(obs)
        maps = obs["maps"]
        assert maps.shape == (2, 128, 128) and maps.dtype == np.float32
        # The agent is drawn into M where it stands: the default window (25.6 m, 0.2 m cells) follows it,
        # its corner snapped to whole cells of the 51.2 m area centred on the origin.
        x, y, _ = info["pose"]
        col, row = ((p + 25.6) / 0.2 for p in (x, y))
        assert maps[1, int(row) - round(row - 64), int(col) - round(col - 64)] == 1.0
        assert 0 < (maps[1] == 1.0).sum() < 50
        # The info says which window the maps cover: goal (u, v) is window_min + (u, v) * side.
        (x0, y0), side = info["window_min_xy_m"], info["window_side_m"]
        assert side == pytest.approx(25.6)
        assert maps[1, int((y - y0) / 0.2), int((x - x0) / 0.2)] == 1.0
        assert info["sim_steps"] == 0 and info["scene_seed"] == TEST_SCENE
        assert obs["time_left"].tolist() == [1.0]
        steps, nav_steps, decisions, done = 0, 0, 0, False
        rng = np.random.default_rng(0)
        while not done:
            obs, reward, terminated, done, info = env.step(rng.uniform(0.3, 0.7, size=2))
            decisions += 1
            assert not terminated and env.observation_space.contains(obs)
            # At most 40 counted steps; a forward step against an obstacle moves nothing and is not counted.
            assert 1 <= info["nav_steps"] - nav_steps <= 40 or info["plan_error"] or info["sim_steps"] == 120
            nav_steps = info["nav_steps"]
            assert info["decision_steps"] >= 1
            steps += info["decision_steps"]
            assert info["sim_steps"] == steps
            assert obs["time_left"][0] == pytest.approx(1.0 - steps / 120)
            assert reward == pytest.approx(info["rewards"]["look_around"])
        assert steps == 120 and decisions >= 3
        with pytest.raises(GymError, match="episode is over"):
            env.step(np.array([0.5, 0.5]))
        # The next episode starts from nothing.
        _, info = env.reset(options={"scene_seed": TEST_SCENE})
        assert info["sim_steps"] == 0 and info["replans"] == 0
    finally:
        env.close()


def test_terminal_episode_end_ends_the_task_instead_of_truncating(lookaround_bin, small_config):
    env = _env(lookaround_bin, small_config, episode_steps=60, episode_end="terminal")
    try:
        env.reset(options={"scene_seed": TEST_SCENE})
        ends = []
        while not ends or not ends[-1][0]:
            obs, _, terminated, truncated, _ = env.step(np.array([0.5, 0.9]))
            ends.append((terminated, truncated))
        assert not truncated and all(not t for t, _ in ends[:-1])
        assert obs["time_left"].tolist() == [0.0]
    finally:
        env.close()
    with pytest.raises(ValueError, match="episode_end"):
        LookaroundEnv("coverage", episode_end="never")


def test_rewards_are_the_maps_increments_and_nonzero_where_expected(lookaround_bin, small_config):
    """Coverage pays from the first decision; Look Around's rewards add up to the map's total disagreement."""
    env = _env(lookaround_bin, small_config, reward="coverage")
    try:
        _, info0 = env.reset(options={"scene_seed": TEST_SCENE})
        _, reward, _, _, info = env.step(np.array([0.55, 0.5]))
        assert reward > 0.5  # m² newly explored while the robot moved
        assert reward == pytest.approx(info["explored_m2"] - info0["explored_m2"], abs=1e-6)
    finally:
        env.close()
    env = _env(lookaround_bin, small_config, reward="lookaround-entropy", episode_steps=300)
    try:
        _, info0 = env.reset(options={"scene_seed": 5})  # a training home with many objects
        total, done, rng = 0.0, False, np.random.default_rng(1)
        signals = {k: 0.0 for k in info0["rewards"]}
        while not done:
            _, reward, _, done, info = env.step(rng.uniform(0.2, 0.8, size=2))
            total += reward
            for k in signals:
                signals[k] += info["rewards"][k]
        assert total > 0.0
        assert total == pytest.approx(
            info["total_disagreement"] - info0["total_disagreement"], rel=1e-6, abs=1e-9
        )
        # The baselines' signals moved too, but SEAL's: no object of the synthetic detector averages a
        # class score above seal_confidence = 0.9 (a finding for issue 7, not a property to keep).
        assert signals["seal"] == 0.0
        del signals["seal"]
        assert all(v > 0.0 for v in signals.values()), signals
    finally:
        env.close()


def test_the_names_shared_with_rust_come_from_the_hello(lookaround_bin):
    from lookaround_models.gym_env import shared
    from lookaround_models.policy_net import ORIENTATION_BINS

    names = shared(lookaround_bin)
    assert names["REWARDS"][0] == "lookaround-entropy" and "coverage" in names["REWARDS"]
    assert list(names["SPLITS"]) == ["train", "val", "test"] and names["SPLITS"]["test"][0] == TEST_SCENE
    assert names["LOGIT_BOUND"] == 10.0
    # The network's orientation embedding is as wide as the bins the child's maps come with.
    assert names["ORIENTATION_BINS"] == ORIENTATION_BINS


def test_every_reward_name_starts_and_the_score_sets_h(lookaround_bin, small_config):
    for reward in REWARDS:
        env = _env(lookaround_bin, small_config, reward=reward, episode_steps=5)
        try:
            assert env.gym.reward == reward
            env.reset(options={"scene_seed": TEST_SCENE})
            env.step(np.array([0.5, 0.5]))
        finally:
            env.close()


def test_parallel_children_step_together_and_auto_reset(lookaround_bin, small_config):
    venv = LookaroundVecEnv(
        2, "coverage", binary=lookaround_bin, config=small_config, episode_steps=40, action="logit"
    )
    try:
        venv.seed(3)
        obs = venv.reset()
        assert obs["maps"].shape == (2, 2, 128, 128) and obs["orientation_bin"].shape == (2,)
        finished = 0
        for _ in range(6):
            obs, _, dones, infos = venv.step(np.zeros((2, 2), dtype=np.float32))  # sigmoid(0): the centre
            for done, info in zip(dones, infos, strict=True):
                if done:
                    finished += 1
                    assert info["sim_steps"] == 40 and "terminal_observation" in info
        assert finished >= 2
    finally:
        venv.close()


def test_bad_requests_are_refused_with_a_reason(lookaround_bin, small_config):
    env = _env(lookaround_bin, small_config, episode_steps=5)
    try:
        with pytest.raises(GymError, match="before the first reset"):
            env.gym.send_step(0.5, 0.5)
            env.gym.recv()
        env.reset(options={"scene_seed": TEST_SCENE})
        with pytest.raises(GymError, match=r"not in \[0, 1\]"):
            env.gym.send_step(1.5, 0.5)
            env.gym.recv()
        with pytest.raises(GymError, match="unknown request opcode 0x5a"):
            env.gym.send(b"Z")
            env.gym.recv()
        env.step(np.array([0.5, 0.5]))  # still serving after refusals
    finally:
        env.close()
    # A frame length over the bound: an error reply, then the child stops (it never allocates for it).
    proc = subprocess.Popen(
        [str(lookaround_bin), "gym"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    out, err = proc.communicate(struct.pack("<I", 0xFFFFFFF0) + b"R", timeout=60)
    assert proc.returncode != 0
    (hello_len,) = struct.unpack_from("<I", out)
    reply = out[4 + hello_len :]
    (n,) = struct.unpack_from("<I", reply)
    assert reply[4:5] == b"E" and b"4294967280 bytes" in reply[5 : 4 + n]
    assert b"expected 1 to 64" in err
