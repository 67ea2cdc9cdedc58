"""How much disagreement a goal can reach at all: a look-ahead oracle beside the exploration policies.

    python -m lookaround_models.oracle                  # 30 test scenes x 4 seeds: models/eval/oracle.md
    python -m lookaround_models.oracle --scenes 1 --seeds 1 --steps 60 --grid 2 --out-dir /tmp/oracle

A policy trained to seek disagreement should gather more of it than one that ignores it (frontier
exploration). Whether any policy can is bounded by what the goals on offer reach: if no goal of a decision
finds more disagreement than frontier's own, there is nothing for a policy to learn. The oracle measures it.
At every decision it tries each candidate goal, the centres of a ``--grid`` x ``--grid`` tiling of the policy
window and the frontier goal the daemon would choose, by playing the episode again from its reset with the
decisions taken so far and then that candidate (the simulator, the synthetic detector and the goal loop are
deterministic for a scene and episode seed: every replayed decision must reproduce its steps, pose,
explored area, objects and total), and keeps the candidate that gathered the most total disagreement (Eq. 1,
the entropy of the mean softmax summed over the map's objects) per simulator step; a goal that could not be
planned to is never kept. It is greedy (one decision ahead) and knows the future, so it is neither a policy
nor a strict upper bound, but a goal it finds is one a policy could have chosen from the same window.

Beside it, a reactive baseline that sees only what a policy sees (``h-greedy``: each decision to the window's
most disagreeing cell, else frontier's goal), and the same episodes driven by ``--policies``
(``lookaround-eval-policies``'s code: the daemon's own goal sources and ONNX runner). Written: per decision
whether the oracle's goal was frontier's and how much more it gathered than frontier's goal of the same
decision; across each decision's candidates, how the disagreement they gather follows the floor they add
(Spearman's rank correlation, the share of decisions whose best candidate for disagreement is also the best
for new area); the oracle's goals played again under other seeded detector errors (``transfer``). Each
episode is cached as JSON under ``--out-dir`` (a stopped run resumes).
"""

import hashlib
import json
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lookaround_models.cli import dataclass_parser
from lookaround_models.eval_policies import (
    POLICIES,
    TEST_FIRST_SEED,
    episode_metrics,
    mean_std,
    paired,
    paired_cells,
    run_policy,
)
from lookaround_models.eval_policies import Args as EvalArgs
from lookaround_models.gym_env import ROOT, GymError, GymProcess, find_binary

FRONTIER = "A"
"""A candidate that is the child's own frontier goal (``lookaround gym --policy frontier``'s ``A`` step)."""
REPLAY_TOLERANCE = 1e-9
"""Largest difference a replayed decision may show against its first play in any of ``REPLAYED``."""
REPLAYED = ("sim_steps", "pose", "explored_m2", "total_disagreement", "objects")
"""What a replayed decision must reproduce (the child's info after it)."""
H_GREEDY_MIN_DISTANCE_M = 1.0
"""The H-greedy baseline skips cells this close to the robot (it would stand still on the object it sees)."""
TRANSFER_SEED = 1000
"""Offset of the episode seeds under which the oracle's goals are played again (``transfer``)."""


def _drift(a, b) -> float:
    if isinstance(a, list):
        return max((abs(x - y) for x, y in zip(a, b, strict=True)), default=0.0)
    return abs(a - b)


@dataclass
class Args:
    """Arguments of one oracle run (every field is a ``--flag``; underscores become dashes)."""

    scenes: int = 30
    """Test scenes: the first N of the test split (seeds 1_100_000 + i)."""
    seeds: int = 4
    """Episode seeds per scene (0..N), as ``lookaround-eval-policies --seeds``."""
    steps: int = 300
    """Simulator steps per episode (paper: 300)."""
    grid: int = 3
    """Candidate goals per decision: the centres of a grid x grid tiling of the window, and frontier's."""
    config: str = str(ROOT / "models" / "train_small.toml")
    """The lookaround TOML of the simulator children (the one the policies were trained with)."""
    policies: str = "random,frontier,coverage,lookaround-entropy"
    """Policies run on the same episodes for the paired comparison (``lookaround-eval-policies`` names)."""
    policies_dir: str = str(ROOT / "models" / "policies")
    """Where the learned policies are, one ``<name>.onnx`` each."""
    out_dir: str = str(ROOT / "out" / "oracle")
    """Where each episode's JSON goes (one directory per config file and its content's digest); a stopped run
    resumes from it (a rebuilt binary that plays differently is not noticed: delete the directory)."""
    report: str = str(ROOT / "models" / "eval" / "oracle.md")
    """The Markdown page written at the end."""
    binary: str = ""
    """The lookaround binary; $LOOKAROUND_BIN, else target/release, else target/debug if empty."""
    workers: int = 2
    """Episodes played at the same time (one simulator child each)."""


def parse_args(argv: list[str] | None = None) -> Args:
    parser = dataclass_parser(Args, __doc__)
    args = Args(**vars(parser.parse_args(argv)))
    if min(args.scenes, args.seeds, args.steps, args.grid, args.workers) < 1:
        parser.error("--scenes, --seeds, --steps, --grid and --workers must be at least 1")
    known = {p.name for p in POLICIES}
    unknown = [name for name in args.policies.split(",") if name not in known]
    if unknown:
        parser.error(f"--policies: unknown {', '.join(unknown)}; expected some of {', '.join(sorted(known))}")
    return args


def candidates(grid: int) -> list:
    """Frontier's own goal first (it wins ties), then the grid's centres as window coordinates (u, v)."""
    centres = [(i + 0.5) / grid for i in range(grid)]
    return [FRONTIER, *((u, v) for v in centres for u in centres)]


class Replayer:
    """One ``lookaround gym --policy frontier`` child that plays an episode's decisions from its reset."""

    def __init__(self, args: Args, binary: Path):
        self.child = GymProcess(
            "lookaround-entropy",
            binary=binary,
            config=Path(args.config),
            episode_steps=args.steps,
            policy="frontier",
        )

    def reset(self, scene: int, seed: int) -> tuple[dict, dict]:
        """A new episode in test scene ``scene`` with episode seed ``seed``: observation and info."""
        self.child.send_reset(TEST_FIRST_SEED + scene, seed)
        obs, _, _, info = self.child.recv()
        return obs, info

    def decide(self, goal) -> tuple[dict, bool, dict]:
        """One decision to ``goal`` (window coordinates, or ``FRONTIER``): observation, done, info."""
        if goal == FRONTIER:
            self.child.send_own_step()
        else:
            self.child.send_step(*goal)
        obs, _, done, info = self.child.recv()
        return obs, done, info

    def play(self, scene: int, seed: int, history: list[dict], goal) -> tuple[bool, dict, dict]:
        """The episode's reset, ``history``'s decisions (each checked against its recorded total), then
        ``goal``: whether the episode ended, the info before ``goal`` and the info after it."""
        _, before = self.reset(scene, seed)
        for k, step in enumerate(history):
            _, done, before = self.decide(step["goal"])
            differs = [f for f in REPLAYED if _drift(before[f], step[f]) > REPLAY_TOLERANCE]
            if done or differs:
                raise GymError(
                    f"scene {scene} seed {seed}: decision {k} replayed differently (done {done}; "
                    + ", ".join(f"{f} {before[f]} against {step[f]}" for f in differs)
                    + "): the episode is not deterministic"
                )
        _, done, after = self.decide(goal)
        return done, before, after

    def close(self) -> None:
        self.child.close()


def oracle_episode(replayer: Replayer, scene: int, seed: int, goals: list) -> dict:
    """One episode driven by the oracle: its metrics and every decision's candidates."""
    history: list[dict] = []
    while True:
        tried = []
        for goal in goals:
            done, before, after = replayer.play(scene, seed, history, goal)
            steps = after["sim_steps"] - before["sim_steps"]
            gain = after["total_disagreement"] - before["total_disagreement"]
            tried.append(
                {
                    "goal": goal,
                    "gain": gain,
                    "steps": steps,
                    "rate": gain / max(steps, 1),
                    "explored_gain_m2": after["explored_m2"] - before["explored_m2"],
                    "plan_error": after["plan_error"],
                    "done": done,
                    "after": after,
                }
            )
        # A goal that could not be planned to ends its decision after one step (the robot still on the last
        # path): not a choice. The first of equals is frontier's.
        planned = [t for t in tried if t["plan_error"] is None] or tried[:1]
        best = max(planned, key=lambda t: t["rate"])
        history.append({"goal": best["goal"], **{f: best["after"][f] for f in REPLAYED}})
        history[-1]["candidates"] = [{k: v for k, v in t.items() if k != "after"} for t in tried]
        if best["done"]:
            return {"scene": scene, "seed": seed, **episode_metrics(best["after"]), "decisions": history}


def transfer(args: Args, binary: Path, oracle: list[dict], cache: Path) -> dict[str, list[dict]]:
    """The oracle's goals where it could not have known the detector's errors: each episode's decisions played
    again with episode seed ``seed + TRANSFER_SEED`` (the same scene and goals, other seeded errors of the
    synthetic detector), beside frontier's episode under that seed. Keys ``oracle-goals`` and ``frontier``,
    episodes named by their original seed so that they pair; ``path_same`` says whether the robot took the
    same path (the errors do not steer it: the map's free space comes from depth)."""
    path = cache / f"transfer-grid{args.grid}-steps{args.steps}-{args.scenes}x{args.seeds}.json"
    if path.exists():
        return json.loads(path.read_text())
    replayer = Replayer(args, binary)
    out: dict[str, list[dict]] = {"oracle-goals": [], "frontier": []}
    try:
        for e in oracle:
            seed = e["seed"] + TRANSFER_SEED
            for name, goals in (("oracle-goals", [d["goal"] for d in e["decisions"]]), ("frontier", None)):
                replayer.reset(e["scene"], seed)
                done, k, same = False, 0, True
                while not done:
                    _, done, info = replayer.decide(FRONTIER if goals is None else goals[k])
                    if goals is not None:
                        same &= _drift(info["pose"], e["decisions"][k]["pose"]) <= 1e-6
                    k += 1
                    if goals is not None and k == len(goals) and not done:
                        same = False
                        break
                row = {"scene": e["scene"], "seed": e["seed"], **episode_metrics(info)} if done else None
                if row is not None:
                    row["path_same"] = same if goals is not None else None
                    out[name].append(row)
    finally:
        replayer.close()
    path.write_text(json.dumps(out))
    return out


def h_greedy_goal(obs: dict, info: dict, min_distance_m: float = H_GREEDY_MIN_DISTANCE_M):
    """The centre of the window's cell of largest H at least ``min_distance_m`` from the robot, as window
    coordinates (u, v); frontier's goal where no such cell has any disagreement."""
    h = obs["maps"][0]
    k = h.shape[0]
    side = info["window_side_m"]
    centres = (np.arange(k) + 0.5) / k
    x = info["window_min_xy_m"][0] + centres[None, :] * side - info["pose"][0]
    y = info["window_min_xy_m"][1] + centres[:, None] * side - info["pose"][1]
    h = np.where(np.hypot(x, y) >= min_distance_m, h, 0.0)
    if h.max() <= 0:
        return FRONTIER
    r, c = np.unravel_index(np.argmax(h), h.shape)
    return float(centres[c]), float(centres[r])


def run_h_greedy(args: Args, binary: Path, cache: Path) -> list[dict]:
    """A reactive baseline that sees what a policy sees (H so far) and not the future: every decision goes to
    the window's most disagreeing cell (``h_greedy_goal``), else frontier's goal."""
    path = cache / f"h-greedy-steps{args.steps}-{args.scenes}x{args.seeds}.json"
    if path.exists():
        return json.loads(path.read_text())
    replayer = Replayer(args, binary)
    episodes = []
    try:
        for scene in range(args.scenes):
            for seed in range(args.seeds):
                obs, info = replayer.reset(scene, seed)
                done, revisits = False, 0
                while not done:
                    goal = h_greedy_goal(obs, info)
                    revisits += goal != FRONTIER
                    obs, done, info = replayer.decide(goal)
                episodes.append({"scene": scene, "seed": seed, **episode_metrics(info), "h_goals": revisits})
    finally:
        replayer.close()
    path.write_text(json.dumps(episodes))
    return episodes


def run_oracle(args: Args, binary: Path, cache: Path) -> list[dict]:
    """Every oracle episode, from ``cache`` where played before; ``workers`` children at a time."""
    cache.mkdir(parents=True, exist_ok=True)
    todo = [(scene, seed) for scene in range(args.scenes) for seed in range(args.seeds)]
    goals = candidates(args.grid)
    lock = threading.Lock()

    def path(scene: int, seed: int) -> Path:
        return cache / f"oracle-grid{args.grid}-steps{args.steps}-s{scene}-e{seed}.json"

    def work() -> None:
        replayer = None
        try:
            while True:
                with lock:
                    pending = [e for e in todo if not path(*e).exists() and e not in taken]
                    if not pending:
                        return
                    taken.add(pending[0])
                scene, seed = pending[0]
                replayer = replayer or Replayer(args, binary)
                started = time.monotonic()
                episode = oracle_episode(replayer, scene, seed, goals)
                episode["wall_s"] = round(time.monotonic() - started, 1)
                tmp = path(scene, seed).with_suffix(".tmp")
                tmp.write_text(json.dumps(episode))
                tmp.rename(path(scene, seed))
                print(
                    f"oracle: scene {scene} seed {seed}: disagreement {episode['disagreement']:.1f}, "
                    f"{len(episode['decisions'])} decisions in {time.monotonic() - started:.0f} s",
                    flush=True,
                )
        finally:
            if replayer is not None:
                replayer.close()

    taken: set = set()
    threads = [threading.Thread(target=work) for _ in range(args.workers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    missing = [e for e in todo if not path(*e).exists()]
    if missing:
        raise SystemExit(
            f"oracle: {len(missing)} episodes failed (first: scene, seed {missing[0]}); see above"
        )
    return [json.loads(path(*e).read_text()) for e in todo]


def run_policies(args: Args, binary: Path, cache: Path) -> dict[str, list[dict]]:
    """The comparison policies' episodes (the same scenes and seeds), from ``cache`` where run before."""
    by_name = {p.name: p for p in POLICIES}
    eval_args = EvalArgs(
        scenes=args.scenes,
        seeds=args.seeds,
        steps=args.steps,
        policies_dir=args.policies_dir,
        config=args.config,
    )
    out = {}
    for name in args.policies.split(","):
        model = Path(args.policies_dir) / f"{name}.onnx"
        if by_name[name].source == "onnx" and not model.exists():
            raise SystemExit(f"oracle: policy {name}: no {model}")
        tag = hashlib.sha256(model.read_bytes()).hexdigest()[:12] if by_name[name].source == "onnx" else "own"
        path = cache / f"policy-{name}-{tag}-steps{args.steps}-{args.scenes}x{args.seeds}.json"
        if not path.exists():
            result = run_policy(by_name[name], eval_args, binary)
            if "missing" in result:
                raise SystemExit(f"oracle: policy {name}: {result['missing']}")
            path.write_text(json.dumps(result["episodes"]))
            print(f"oracle: {name}: {len(result['episodes'])} episodes", flush=True)
        out[name] = json.loads(path.read_text())
    return out


def spearman(x: list[float], y: list[float]) -> float | None:
    """Spearman's rank correlation (average ranks for ties); None when either side is constant."""

    def ranks(values: list[float]) -> list[float]:
        order = sorted(range(len(values)), key=values.__getitem__)
        r = [0.0] * len(values)
        i = 0
        while i < len(order):
            j = i
            while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
                j += 1
            for k in range(i, j + 1):
                r[order[k]] = (i + j) / 2
            i = j + 1
        return r

    rx, ry = ranks(x), ranks(y)
    if len(set(rx)) < 2 or len(set(ry)) < 2:
        return None
    return statistics.correlation(rx, ry)


def decision_stats(episodes: list[dict]) -> dict:
    """What the oracle's decisions say about the goals on offer."""
    decisions = [d for e in episodes for d in e["decisions"]]
    chose_frontier = sum(d["goal"] == FRONTIER for d in decisions)
    chosen = [next(c for c in d["candidates"] if c["goal"] == d["goal"]) for d in decisions]
    over_frontier = [c["gain"] - d["candidates"][0]["gain"] for c, d in zip(chosen, decisions, strict=True)]
    rate_over = [c["rate"] - d["candidates"][0]["rate"] for c, d in zip(chosen, decisions, strict=True)]
    rhos = [
        r
        for d in decisions
        if (
            r := spearman(
                [c["gain"] for c in d["candidates"]], [c["explored_gain_m2"] for c in d["candidates"]]
            )
        )
        is not None
    ]
    varying = [d for d in decisions if len({c["gain"] for c in d["candidates"]}) > 1]
    same_best = sum(
        max(d["candidates"], key=lambda c: c["gain"])
        is max(d["candidates"], key=lambda c: c["explored_gain_m2"])
        for d in varying
    )
    failed = sum(c["plan_error"] is not None for d in decisions for c in d["candidates"])
    nothing = sum(max(c["gain"] for c in d["candidates"]) <= 1e-9 for d in decisions)
    return {
        "decisions": len(decisions),
        "chose_frontier": chose_frontier,
        "chosen_over_frontier": statistics.fmean(over_frontier),
        "chosen_rate_over_frontier": statistics.fmean(rate_over),
        "spearman_mean": statistics.fmean(rhos) if rhos else None,
        "spearman_n": len(rhos),
        "varying": len(varying),
        "same_best": same_best,
        "no_gain": nothing,
        "candidates": sum(len(d["candidates"]) for d in decisions),
        "failed_plans": failed,
    }


def write_report(
    args: Args, argv: list[str], oracle: list[dict], runs: dict, moved: dict, seconds: float
) -> str:
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    command = " ".join(["python -m lookaround_models.oracle", *argv])
    rows = {"oracle": oracle, **runs}
    lines = [
        "# How much disagreement a goal can reach: a look-ahead oracle",
        "",
        f"Generated by `{command}` (commit {commit or 'unknown'}, {seconds:.0f} s this run; the oracle's "
        f"episodes took {sum(e.get('wall_s', 0.0) for e in oracle):.0f} s of one child each, cached under "
        "`--out-dir`). Test scenes "
        f"{TEST_FIRST_SEED}..{TEST_FIRST_SEED + args.scenes - 1} x episode seeds 0..{args.seeds - 1}, "
        f"{args.steps} simulator steps, simulator config `{Path(args.config).name}`. The oracle tries "
        f"{args.grid * args.grid + 1} goals per decision (the centres of a {args.grid} x {args.grid} tiling "
        "of the policy window and frontier's goal) and keeps the one that gathers the most total "
        "disagreement per step "
        "(`python -m lookaround_models.oracle --help`). Mean ± standard deviation over the episodes.",
        "",
        "| goals from | total disagreement | explored (m²) | target objects seen | views per object |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, episodes in rows.items():
        cells = [
            f"{m:.2f} ± {s:.2f}"
            for m, s in (mean_std([e[k] for e in episodes]) for k in ("disagreement", "explored_m2"))
        ]
        cells += [
            f"{statistics.fmean(e[k] for e in episodes):.1f}" for k in ("targets_seen", "views_per_object")
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if "h-greedy" in rows:
        share = statistics.fmean(e["h_goals"] for e in rows["h-greedy"])
        lines += [
            "",
            "h-greedy: a reactive baseline that sees what a policy sees and not the future; every decision "
            f"goes to the window's cell of largest H at least {H_GREEDY_MIN_DISTANCE_M:g} m from the robot, "
            f"else to frontier's goal ({share:.1f} decisions per episode went to an H cell).",
        ]
    lines += [
        "",
        "## Paired margins (same scene and seed)",
        "",
        "± is the spread over seeds (each seed's mean over the scenes); the interval is a 95 % bootstrap "
        "resampling scenes.",
        "",
        "| margin | total disagreement | 95 % interval | explored (m²) |",
        "|---|---:|---:|---:|",
    ]
    pairs = [(a, b) for a in rows for b in ("frontier", "random") if a not in (b, "random") and b in rows]
    pairs += [(a, "lookaround-entropy") for a in ("oracle",) if "lookaround-entropy" in rows]
    for a, b in pairs:
        lines.append(f"| {a} - {b} | {paired_cells(rows[a], rows[b])} |")
    s = decision_stats(oracle)
    rho = "—" if s["spearman_mean"] is None else f"{s['spearman_mean']:+.2f}"
    lines += [
        "",
        "## The oracle's decisions",
        "",
        f"- Decisions: {s['decisions']}; the oracle kept frontier's goal in {s['chose_frontier']} "
        f"({100 * s['chose_frontier'] / s['decisions']:.0f} %).",
        f"- The goal the oracle kept gathered {s['chosen_over_frontier']:+.2f} more total disagreement than "
        f"frontier's goal of the same decision on average ({s['chosen_rate_over_frontier']:+.3f} per step).",
        f"- Candidates that could not be planned to (never kept): {s['failed_plans']} of {s['candidates']}.",
        f"- No candidate gathered any disagreement in {s['no_gain']} decisions "
        f"({100 * s['no_gain'] / s['decisions']:.0f} %).",
        f"- Across a decision's candidates, disagreement gathered and floor added: Spearman {rho} on average "
        f"({s['spearman_n']} decisions with both varying); the best candidate for disagreement is also the "
        f"best for new floor in {s['same_best']} of the {s['varying']} decisions whose candidates differ "
        f"({100 * s['same_best'] / max(s['varying'], 1):.0f} %).",
    ]
    og, fr = moved["oracle-goals"], moved["frontier"]
    both = {(e["scene"], e["seed"]) for e in og} & {(e["scene"], e["seed"]) for e in fr}
    og = [e for e in og if (e["scene"], e["seed"]) in both]
    fr = [e for e in fr if (e["scene"], e["seed"]) in both]
    if og:
        d = paired(og, fr, "disagreement")
        knew = paired([e for e in oracle if (e["scene"], e["seed"]) in both], og, "disagreement")
        same = sum(bool(e["path_same"]) for e in og)
        lines += [
            "",
            "## The oracle's goals under other detector errors",
            "",
            "The oracle knows the errors the synthetic detector will make (they are seeded). Each episode's "
            f"goals played again with episode seed + {TRANSFER_SEED} (the same scene and goals, other "
            f"errors), beside frontier under that seed ({len(og)} episodes; the robot took the oracle's path "
            f"in {same}):",
            "",
            "| goals | total disagreement | explored (m²) |",
            "|---|---:|---:|",
        ]
        for name, episodes in (("the oracle's, other errors", og), ("frontier, other errors", fr)):
            m = [mean_std([e[k] for e in episodes]) for k in ("disagreement", "explored_m2")]
            lines.append(f"| {name} | {m[0][0]:.2f} ± {m[0][1]:.2f} | {m[1][0]:.2f} ± {m[1][1]:.2f} |")
        lines += [
            "",
            f"- The oracle's goals - frontier, under the other errors: {d['mean']:+.2f} ± {d['spread']:.2f} "
            f"[{d['low']:+.2f}, {d['high']:+.2f}] (paired by scene and seed).",
            f"- What knowing the errors was worth (the oracle - its goals under other errors): "
            f"{knew['mean']:+.2f} ± {knew['spread']:.2f} [{knew['low']:+.2f}, {knew['high']:+.2f}].",
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    binary = Path(args.binary) if args.binary else find_binary()
    config = Path(args.config)
    digest = hashlib.sha256(config.read_bytes()).hexdigest()[:12]
    cache = Path(args.out_dir) / f"{config.stem}-{digest}"
    cache.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    print(
        f"oracle: {args.scenes} scenes x {args.seeds} seeds, {len(candidates(args.grid))} goals", flush=True
    )
    runs = run_policies(args, binary, cache)
    runs["h-greedy"] = run_h_greedy(args, binary, cache)
    oracle = run_oracle(args, binary, cache)
    moved = transfer(args, binary, oracle, cache)
    report = Path(args.report)
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(write_report(args, argv, oracle, runs, moved, time.monotonic() - started))
    (cache / "args.json").write_text(json.dumps(asdict(args)))
    print(f"oracle: wrote {report} in {time.monotonic() - started:.0f} s", flush=True)


if __name__ == "__main__":
    main()
