"""The look-ahead oracle on one short test episode: its replays are checked, its choice is the best
candidate, its frontier candidate is the frontier policy's own goal, and the page has every row."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from lookaround_models.gym_env import GymError
from lookaround_models.oracle import FRONTIER, REPLAYED, Args, Replayer, candidates, h_greedy_goal


def test_oracle_episode_and_page(tmp_path, lookaround_bin, small_config):
    out, report = tmp_path / "oracle", tmp_path / "oracle.md"
    cmd = [
        *[sys.executable, "-m", "lookaround_models.oracle", "--binary", str(lookaround_bin)],
        *["--config", str(small_config), "--scenes", "1", "--seeds", "1", "--steps", "40", "--grid", "2"],
        *["--policies", "random,frontier", "--out-dir", str(out), "--report", str(report), "--workers", "1"],
    ]
    log = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=600).stdout
    assert "wrote" in log
    (cache,) = out.iterdir()
    episode = json.loads(next(cache.glob("oracle-*.json")).read_text())
    frontier = json.loads(next(cache.glob("policy-frontier-*.json")).read_text())[0]

    decisions = episode["decisions"]
    assert decisions
    for d in decisions:
        assert [
            c["goal"] if c["goal"] == FRONTIER else tuple(c["goal"]) for c in d["candidates"]
        ] == candidates(2)
        planned = [c for c in d["candidates"] if c["plan_error"] is None]
        best = max(planned, key=lambda c: c["rate"])
        assert d["goal"] == best["goal"], d
    # Until the oracle first leaves frontier's goal, it drives frontier's episode: if that is every decision,
    # the two episodes end alike.
    if all(d["goal"] == FRONTIER for d in decisions):
        assert episode["disagreement"] == pytest.approx(frontier["disagreement"], abs=1e-9)
        assert episode["explored_m2"] == pytest.approx(frontier["explored_m2"], abs=1e-9)
    assert (
        sum(
            c["steps"]
            for c in [next(c for c in d["candidates"] if c["goal"] == d["goal"]) for d in decisions]
        )
        == 40
    )

    # Under other seeded detector errors the oracle's goals take the robot along the same path (the errors do
    # not steer it), and frontier ran under the same seed beside it.
    moved = json.loads(next(cache.glob("transfer-*.json")).read_text())
    assert [e["path_same"] for e in moved["oracle-goals"]] == [True]
    assert moved["oracle-goals"][0]["explored_m2"] == pytest.approx(episode["explored_m2"], abs=1e-9)
    assert len(moved["frontier"]) == 1

    page = report.read_text()
    rows = re.findall(r"^\| (oracle|random|frontier) \| ([0-9.]+) ± ", page, re.M)
    assert [name for name, _ in rows] == ["oracle", "random", "frontier"], page
    assert re.search(
        r"^\| oracle - frontier \| [+-][0-9.]+ ± [0-9.]+ \| \[[+-][0-9.]+, [+-][0-9.]+\] \|", page, re.M
    )
    assert f"Decisions: {len(decisions)};" in page
    assert "the robot took the oracle's path in 1" in page
    assert re.search(r"^\| h-greedy \| [0-9.]+ ± ", page, re.M), page

    # A replay that does not reproduce its recorded total is refused, not averaged in.
    replayer = Replayer(Args(config=str(small_config), steps=40), lookaround_bin)
    try:
        first = decisions[0]["candidates"][0]
        assert first["goal"] == FRONTIER
        done, _, after = replayer.play(0, 0, [], FRONTIER)
        recorded = [{"goal": FRONTIER, **{f: after[f] for f in REPLAYED}}]
        if not done:
            replayer.play(0, 0, recorded, FRONTIER)  # replays as recorded
        for field, wrong in (("total_disagreement", after["total_disagreement"] + 1.0), ("pose", [0.0] * 3)):
            changed = [{**recorded[0], field: wrong}]
            with pytest.raises(GymError, match=f"decision 0 replayed differently.*{field}"):
                replayer.play(0, 0, changed, FRONTIER)
    finally:
        replayer.close()


def test_h_greedy_goes_to_the_most_disagreeing_cell_not_under_the_robot():
    # A 4 x 4 window of 1 m cells with the robot at its centre (2, 2): the largest H is in the cell under the
    # robot's feet (skipped, closer than 1 m), the next at row 3, column 0 (centre (0.5, 3.5): 2.1 m away).
    h = np.zeros((4, 4), np.float32)
    h[2, 1], h[3, 0], h[0, 3] = 9.0, 5.0, 4.0
    obs = {"maps": np.stack([h, np.zeros_like(h)])}
    info = {"window_min_xy_m": [0.0, 0.0], "window_side_m": 4.0, "pose": [2.0, 2.0, 0.0]}
    assert h_greedy_goal(obs, info) == (0.125, 0.875)
    assert h_greedy_goal(obs, info, min_distance_m=0.0) == (0.375, 0.625)
    assert h_greedy_goal({"maps": np.zeros((2, 4, 4), np.float32)}, info) == FRONTIER
