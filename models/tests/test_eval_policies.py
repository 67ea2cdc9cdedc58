"""The real evaluation script with a tiny budget (one test scene, one seed, a few steps): it writes the table
with a row of numbers for every policy it has, says which it has not, and draws one panel per policy."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

from lookaround_models.eval_policies import POLICIES
from PIL import Image

UNTRAINED = Path(__file__).resolve().parents[1] / "policies" / "untrained.onnx"


def test_eval_writes_a_row_and_a_panel_for_every_policy(tmp_path, lookaround_bin, small_config):
    # Every learned policy but SEAL as the shipped untrained network: the ONNX path through the daemon's
    # runner for each; SEAL missing, so its row says so.
    policies = tmp_path / "policies"
    policies.mkdir()
    for p in POLICIES:
        if p.source == "onnx" and p.name != "seal":
            shutil.copy(UNTRAINED, policies / f"{p.name}.onnx")
    out = tmp_path / "eval"
    budget = ["--scenes", "1", "--seeds", "1", "--steps", "30", "--out-dir", str(out)]
    common = ["--binary", str(lookaround_bin), "--config", str(small_config), "--policies-dir", str(policies)]
    log = subprocess.run(
        [sys.executable, "-m", "lookaround_models.eval_policies", *common, *budget],
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    ).stdout
    assert "wrote" in log

    table = (out / "policies.md").read_text()
    assert "1 episodes per policy, 30 simulator steps each" in table
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| (\S+) \(.*?\) \|(.*)\|$", table, re.M)}
    assert set(rows) == {p.name for p in POLICIES}, rows.keys()
    for name, cells in rows.items():
        cells = [c.strip() for c in cells.split("|")]
        if name == "seal":
            assert set(cells) == {"—"}, cells
            continue
        explored = float(cells[1].split(" ± ")[0])
        assert explored > 0.0, (name, cells)
        assert all(c != "—" for c in cells[:4]), (name, cells)
    assert "Not evaluated, no trained policy: `seal`" in table
    # Every episode beside the page, so that runs can be merged or re-analysed without rerunning them.
    kept = json.loads((out / "episodes.json").read_text())
    assert kept["args"]["scenes"] == 1 and kept["args"]["steps"] == 30, kept["args"]
    assert set(kept["policies"]) == {p.name for p in POLICIES}
    assert "missing" in kept["policies"]["seal"], kept["policies"]["seal"]
    for name, episodes in kept["policies"].items():
        if name != "seal":
            assert [(e["scene"], e["seed"]) for e in episodes] == [(0, 0)], (name, episodes)
            assert episodes[0]["explored_m2"] > 0.0, (name, episodes)
    trained = {p.name for p in POLICIES if p.source == "onnx"} - {"untrained", "imitation", "seal"}
    over_random, rest = table.split("## Margins over random")[1].split("## Margins over frontier")
    over_frontier, rest = rest.split("## Margins over coverage")
    over_coverage, over_controls = rest.split("## What training added")
    # Against the two exploration baselines: every trained policy but the baseline itself, with a scene
    # bootstrap interval around its mean (one scene here, so the interval is the mean itself).
    for base, section in (("frontier", over_frontier), ("coverage", over_coverage)):
        rows = re.findall(
            r"^\| (\S+) \| ([+-][0-9.]+) ± [0-9.]+ \| \[([+-][0-9.]+), ([+-][0-9.]+)\] \|", section, re.M
        )
        assert {name for name, *_ in rows} == trained - {base}, (base, section)
        for name, mean, low, high in rows:
            assert float(low) <= float(mean) <= float(high), (base, name, mean, low, high)
    over_untrained, over_imitation = over_controls.split("## What PPO added to its start")
    margins = re.findall(r"^\| (\S+) \| ([+-][0-9.]+) ± ", over_random, re.M)
    assert {name for name, _ in margins} == {p.name for p in POLICIES} - {"random", "seal"}
    for section in (over_untrained, over_imitation):
        added = dict(re.findall(r"^\| (\S+) \| ([+-][0-9.]+ ± [0-9.]+) \|", section, re.M))
        assert set(added) == trained, section
        # The same network with the same score, scene and seed drives the same episode, sampled goals
        # included.
        assert added["lookaround-entropy"] == "+0.00 ± 0.00", added

    # One panel per policy, four to a row: the picture's size is that of ten panels of one panel's size.
    picture = Image.open(out / "trajectories.png")
    spec = tmp_path / "one.json"
    spec.write_text('{"scene_seed": 1100000, "panels": [{"label": "x", "path_xy_m": []}]}')
    one_png = tmp_path / "one.png"
    draw = ["--draw-trajectories", str(spec), "--out", str(one_png)]
    subprocess.run(
        [str(lookaround_bin), "gym", "--config", str(small_config), *draw],
        check=True,
    )
    one = Image.open(one_png)
    pw, ph = one.width - 16, one.height - 38
    rows_of_panels = -(-len(POLICIES) // 4)
    assert picture.size == (4 * (pw + 8) + 8, 30 + rows_of_panels * (ph + 8))
