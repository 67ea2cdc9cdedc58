"""Compares every exploration policy on the held-out test scenes: one table, one trajectory picture.

    lookaround-eval-policies          # 30 test scenes x 4 seeds: models/eval/policies.md, trajectories.png
    python -m lookaround_models.eval_policies --scenes 1 --seeds 1 --steps 40 --out-dir /tmp/eval

Every policy drives the same ``lookaround gym`` episodes (test split, scenes ``1_100_000 + i``, each with
``--seeds`` episode seeds that seed the synthetic detector's errors and the random and sampled goals) for the
same ``--steps`` simulator steps. The goal of every decision is chosen inside the child by the daemon's own
code: ``random`` and ``frontier`` are the daemon's non-learned goal sources; every learned policy is its ONNX
file in ``--policies-dir`` run by the daemon's tract runner on the map's input (H computed with the policy's
own disagreement score, as in its training), its goal drawn from the policy's Gaussian as in training and
in the daemon (``[daemon.onnx] sample``). Per episode (``lookaround gym``'s end-of-episode ``report``):

    total disagreement   sum over the map's objects of the entropy of the mean softmax (Eq. 1), whatever the
                         policy's own score
    explored             explored area, m^2
    targets seen         scene objects of the six classes that some map object lies on
    views per object     detections fused into each map object, mean
    pseudo-labels        the class the map's max rule gives each object, against the scene: objects (share of
                         map objects on a scene object of their class) and voxels (share of their voxels)

The table is mean +- standard deviation over all episodes (scenes x seeds). Margins against random,
frontier, coverage and the two control networks are paired (same scene and seed); their spread is over
seeds (each seed's mean over the scenes); those against frontier and coverage also carry a 95 % interval
resampling scenes.
"""

import json
import random
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from lookaround_models.cli import dataclass_parser
from lookaround_models.gym_env import ROOT, SPLITS, GymProcess, find_binary

TEST_FIRST_SEED = SPLITS["test"][0]


@dataclass(frozen=True)
class Policy:
    """One row of the comparison."""

    name: str
    """Its name in the table (the reward it was trained with, for the learned ones)."""
    paper: str
    """What the paper calls it."""
    reward: str
    """``lookaround gym --reward``: for Look Around it sets the score of H (the policy's input)."""
    source: str
    """``lookaround gym --policy``: random, frontier or onnx."""


POLICIES = (
    Policy("random", "Random goals", "lookaround-entropy", "random"),
    Policy("frontier", "Frontier exploration", "lookaround-entropy", "frontier"),
    Policy("untrained", "the network before training, seed 0", "lookaround-entropy", "onnx"),
    Policy("imitation", "the network fitted to frontier goals, PPO's start", "coverage", "onnx"),
    Policy("coverage", "Coverage, NeuralSLAM's global policy", "coverage", "onnx"),
    Policy("curiosity", "Semantic Curiosity", "curiosity", "onnx"),
    Policy("seal", "SEAL", "seal", "onnx"),
    Policy("informative", "Informative Trajectories", "informative", "onnx"),
    Policy("lookaround-entropy", "Look Around, entropy", "lookaround-entropy", "onnx"),
    Policy("lookaround-cosine", "Look Around, cosine", "lookaround-cosine", "onnx"),
    Policy("lookaround-euclidean", "Look Around, euclidean", "lookaround-euclidean", "onnx"),
    Policy("lookaround-count", "Look Around, count", "lookaround-count", "onnx"),
)
"""Every policy of the comparison, in table order."""

CONTROLS = {"untrained": "What training added", "imitation": "What PPO added to its start"}
"""The learned networks the trained policies are paired with: where training started from, before and after
the imitation warm start (``models/README.md``)."""

BASELINES = ("frontier", "coverage")
"""The exploration policies the learned ones must beat on disagreement gathered (issue 19: a policy trained to
seek disagreement should find more of it than one that only covers floor)."""

BOOTSTRAP_RESAMPLES = 4000
"""Resamples of the scenes for a paired 95 % interval."""

METRICS = (
    ("disagreement", "total disagreement"),
    ("explored_m2", "explored (m²)"),
    ("targets_seen", "target objects seen"),
    ("views_per_object", "views per object"),
    ("label_acc_objects", "pseudo-label accuracy, objects"),
    ("label_acc_voxels", "pseudo-label accuracy, voxels"),
    ("objects_in_map", "map objects"),
)
"""Per-episode metrics: key, column title."""


@dataclass
class Args:
    """Arguments of one evaluation (every field is a ``--flag``; underscores become dashes)."""

    scenes: int = 30
    """Test scenes: the first N of the test split (seeds 1_100_000 + i)."""
    seeds: int = 4
    """Episode seeds per scene (0..N: the synthetic detector's errors and the random and sampled goals)."""
    steps: int = 300
    """Simulator steps per episode, the same for every policy (paper: 300)."""
    policies_dir: str = str(ROOT / "models" / "policies")
    """Where the learned policies are, one ``<name>.onnx`` each."""
    config: str = str(ROOT / "models" / "train_small.toml")
    """The lookaround TOML of the simulator children (the one the policies were trained with)."""
    binary: str = ""
    """The lookaround binary; $LOOKAROUND_BIN, else target/release, else target/debug if empty."""
    out_dir: str = str(ROOT / "models" / "eval")
    """Where policies.md, episodes.json (every episode's metrics, to merge or re-analyse runs without
    rerunning them) and trajectories.png go."""
    picture_scene: int = 0
    """Index of the test scene whose trajectories (episode seed 0) the picture shows."""
    workers: int = 2
    """Policies evaluated at the same time (one simulator child each)."""


def parse_args(argv: list[str] | None = None) -> Args:
    parser = dataclass_parser(Args, __doc__)
    args = Args(**vars(parser.parse_args(argv)))
    if args.scenes < 1 or args.seeds < 1 or args.steps < 1:
        parser.error("--scenes, --seeds and --steps must be at least 1")
    if not 0 <= args.picture_scene < args.scenes:
        parser.error(f"--picture-scene {args.picture_scene}: expected 0 to {args.scenes - 1}")
    return args


def episode_metrics(info: dict) -> dict:
    """The table's metrics of one episode from the child's last reply."""
    report = info["report"]
    labels = report["pseudo_labels"]
    return {
        "disagreement": report["disagreement"]["entropy"],
        "explored_m2": info["explored_m2"],
        "targets_seen": labels["targets_seen"],
        "targets_present": labels["targets_present"],
        "views_per_object": report["views_per_object"],
        "label_acc_objects": labels["objects_right"] / labels["objects"] if labels["objects"] else None,
        "label_acc_voxels": labels["voxels_right"] / labels["voxels"] if labels["voxels"] else None,
        "objects_in_map": report["objects_in_map"],
    }


def run_policy(policy: Policy, args: Args, binary: Path) -> dict:
    """Every episode of one policy: ``{"episodes": [...], "picture": ...}``, or why it could not run."""
    model = Path(args.policies_dir) / f"{policy.name}.onnx" if policy.source == "onnx" else None
    if model is not None and not model.exists():
        return {"missing": f"no {shown(str(model))}"}
    child = GymProcess(
        policy.reward,
        binary=binary,
        config=Path(args.config),
        episode_steps=args.steps,
        policy=policy.source,
        model_path=model,
    )
    episodes, picture = [], None
    try:
        for scene in range(args.scenes):
            for seed in range(args.seeds):
                child.send_reset(TEST_FIRST_SEED + scene, seed)
                child.recv()
                done = False
                while not done:
                    child.send_own_step()
                    _, _, done, info = child.recv()
                episodes.append({"scene": scene, "seed": seed, **episode_metrics(info)})
                if scene == args.picture_scene and seed == 0:
                    picture = {
                        "path_xy_m": info["report"]["trajectory_xy_m"],
                        "goals_xy_m": info["report"]["goals_xy_m"],
                        **episodes[-1],
                    }
    finally:
        child.close()
    return {"episodes": episodes, "picture": picture}


def mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for a single value)."""
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def column(episodes: list[dict], key: str) -> list[float]:
    return [e[key] for e in episodes if e[key] is not None]


def paired(a: list[dict], b: list[dict], key: str, interval: bool = True) -> dict:
    """``a - b`` paired by scene and seed: mean over seeds of each seed's mean over the scenes, its spread
    over seeds, the per-seed means, and a 95 % bootstrap interval resampling scenes (a scene's seeds
    together)."""
    by = {(e["scene"], e["seed"]): e[key] for e in b}
    diff = {(e["scene"], e["seed"]): e[key] - by[(e["scene"], e["seed"])] for e in a}
    seeds = sorted({s for _, s in diff})
    per_seed = [statistics.fmean(d for (_, s), d in diff.items() if s == seed) for seed in seeds]
    mean, spread = mean_std(per_seed)
    out = {"mean": mean, "spread": spread, "per_seed": per_seed}
    if interval:
        scenes = sorted({s for s, _ in diff})
        per_scene = {sc: [d for (s, _), d in diff.items() if s == sc] for sc in scenes}
        rng = random.Random(0)
        means = []
        for _ in range(BOOTSTRAP_RESAMPLES):
            pick = [d for sc in rng.choices(scenes, k=len(scenes)) for d in per_scene[sc]]
            means.append(statistics.fmean(pick))
        means.sort()
        out |= {"low": means[int(0.025 * len(means))], "high": means[int(0.975 * len(means)) - 1]}
    return out


def paired_cells(a: list[dict], b: list[dict]) -> str:
    """``a - b`` as the table cells "disagreement ± spread | [95 % interval] | explored ± spread"."""
    d, x = paired(a, b, "disagreement"), paired(a, b, "explored_m2", interval=False)
    return (
        f"{d['mean']:+.2f} ± {d['spread']:.2f} | [{d['low']:+.2f}, {d['high']:+.2f}] | "
        f"{x['mean']:+.1f} ± {x['spread']:.1f}"
    )


def margin_cells(a: list[dict], b: list[dict]) -> tuple[str, list[float]]:
    """The paired margins of ``a`` over ``b`` as table cells ("disagreement | explored"), and the per-seed
    disagreement margins."""
    d = paired(a, b, "disagreement", interval=False)
    x = paired(a, b, "explored_m2", interval=False)
    return f"{d['mean']:+.2f} ± {d['spread']:.2f} | {x['mean']:+.1f} ± {x['spread']:.1f}", d["per_seed"]


def fmt(mean: float, std: float, key: str) -> str:
    if key.startswith("label_acc"):
        return f"{100 * mean:.1f} ± {100 * std:.1f} %"
    digits = 2 if key in ("disagreement", "views_per_object") else 1
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def shown(path: str) -> str:
    """``path`` relative to the checkout when it is inside it, else as given."""
    p = Path(path).resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else path


def write_table(results: dict[str, dict], args: Args, argv: list[str], seconds: float) -> str:
    """The Markdown page: what was run, the table, and the paired margins (random, frontier, coverage, the
    controls)."""
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    command = " ".join(["lookaround-eval-policies", *argv]) if argv else "lookaround-eval-policies"
    lines = [
        "# Exploration policies on held-out test scenes",
        "",
        f"Generated by `{command}` (commit {commit or 'unknown'}, {seconds:.0f} s). "
        f"Test scenes {TEST_FIRST_SEED}..{TEST_FIRST_SEED + args.scenes - 1} "
        f"x episode seeds 0..{args.seeds - 1} = {args.scenes * args.seeds} episodes per policy, "
        f"{args.steps} simulator steps each, simulator config `{Path(args.config).name}`. "
        f"Learned policies: `{shown(args.policies_dir)}/<policy>.onnx` "
        "(how each was trained: `models/README.md`). "
        "Mean ± standard deviation over the episodes. What each column is: "
        "`python -m lookaround_models.eval_policies --help`.",
        "",
        "| policy | " + " | ".join(title for _, title in METRICS) + " |",
        "|---|" + "---:|" * len(METRICS),
    ]
    for p in POLICIES:
        r = results[p.name]
        if "missing" in r:
            lines.append(f"| {p.name} ({p.paper}) | " + " | ".join(["—"] * len(METRICS)) + " |")
            continue
        cells = []
        for key, _ in METRICS:
            values = column(r["episodes"], key)
            cells.append(fmt(*mean_std(values), key) if values else "—")
        lines.append(f"| {p.name} ({p.paper}) | " + " | ".join(cells) + " |")
    missing = [f"`{p.name}` ({results[p.name]['missing']})" for p in POLICIES if "missing" in results[p.name]]
    if missing:
        lines += ["", "Not evaluated, no trained policy: " + ", ".join(missing) + "."]
    random_episodes = results["random"].get("episodes")
    if random_episodes:
        present = column(random_episodes, "targets_present")
        lines += [
            "",
            f"Target objects present per scene: {statistics.fmean(present):.1f} on average.",
            "",
            "## Margins over random (paired: same scene and seed; ± is the spread over seeds)",
            "",
            "| policy | total disagreement - random | explored (m²) - random | per seed, disagreement |",
            "|---|---:|---:|---|",
        ]
        for p in POLICIES[1:]:
            episodes = results[p.name].get("episodes")
            if not episodes:
                continue
            cells, d_seeds = margin_cells(episodes, random_episodes)
            seeds = ", ".join(f"{m:+.2f}" for m in d_seeds)
            lines.append(f"| {p.name} | {cells} | {seeds} |")
    for base in BASELINES:
        lines += trained_over(
            results,
            base,
            f"Margins over {base} (paired: same scene and seed; 95 % interval resampling scenes)",
            [f"total disagreement - {base}", "95 % interval", f"explored (m²) - {base}"],
            paired_cells,
        )
    for control, what in CONTROLS.items():
        lines += trained_over(
            results,
            control,
            f"{what}: margins over the {control} network (paired, ± over seeds)",
            [f"total disagreement - {control}", f"explored (m²) - {control}"],
            lambda a, b: margin_cells(a, b)[0],
        )
    return "\n".join(lines) + "\n"


def trained_over(
    results: dict[str, dict], base: str, title: str, columns: list[str], cells: Callable[[list, list], str]
) -> list[str]:
    """A section of the page: every trained policy (not a control, not ``base``) against ``base``, one row of
    ``cells(its episodes, base's)`` each; nothing when ``base`` did not run."""
    base_episodes = results[base].get("episodes")
    if not base_episodes:
        return []
    lines = [
        "",
        f"## {title}",
        "",
        "| policy | " + " | ".join(columns) + " |",
        "|---|" + "---:|" * len(columns),
    ]
    for p in POLICIES:
        episodes = results[p.name].get("episodes")
        if p.source != "onnx" or p.name in CONTROLS or p.name == base or not episodes:
            continue
        lines.append(f"| {p.name} | {cells(episodes, base_episodes)} |")
    return lines


def draw(results: dict[str, dict], args: Args, binary: Path, out: Path) -> None:
    """One panel per policy on the picture scene, drawn by ``lookaround gym --draw-trajectories``."""
    panels = []
    for p in POLICIES:
        pic = results[p.name].get("picture")
        if pic is None:
            panels.append({"label": f"{p.name}: not trained", "path_xy_m": []})
            continue
        label = (
            f"{p.name}  H {pic['disagreement']:.1f}  {pic['explored_m2']:.0f} m2  "
            f"{pic['targets_seen']} of {pic['targets_present']} targets"
        )
        panels.append({"label": label, "path_xy_m": pic["path_xy_m"], "goals_xy_m": pic["goals_xy_m"]})
    scene_seed = TEST_FIRST_SEED + args.picture_scene
    spec = {
        "scene_seed": scene_seed,
        "title": f"test scene {scene_seed}, episode seed 0, {args.steps} steps: one trajectory per policy",
        "panels": panels,
    }
    with tempfile.NamedTemporaryFile("w", suffix=".json") as f:
        json.dump(spec, f)
        f.flush()
        cmd = [str(binary), "gym", "--config", args.config, "--draw-trajectories", f.name, "--out", str(out)]
        subprocess.run(cmd, check=True)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    binary = Path(args.binary) if args.binary else find_binary()
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    print(
        f"eval: {len(POLICIES)} policies, {args.scenes} test scenes x {args.seeds} seeds, "
        f"{args.steps} steps, {args.workers} at a time",
        flush=True,
    )

    def one(p: Policy) -> tuple[str, dict]:
        t = time.monotonic()
        r = run_policy(p, args, binary)
        what = r.get("missing") or f"{len(r['episodes'])} episodes in {time.monotonic() - t:.0f} s"
        print(f"eval: {p.name}: {what}", flush=True)
        return p.name, r

    with ThreadPoolExecutor(max_workers=max(args.workers, 1)) as pool:
        results = dict(pool.map(one, POLICIES))
    if "missing" in results["random"]:
        raise SystemExit("eval: random did not run")
    table = out_dir / "policies.md"
    table.write_text(write_table(results, args, argv, time.monotonic() - started))
    episodes = {
        "argv": argv,
        "args": asdict(args),
        "policies": {name: r.get("episodes", r) for name, r in results.items()},
    }
    (out_dir / "episodes.json").write_text(json.dumps(episodes, indent=1) + "\n")
    picture = out_dir / "trajectories.png"
    draw(results, args, binary, picture)
    seconds = time.monotonic() - started
    print(f"eval: wrote {table}, episodes.json and {picture} in {seconds:.0f} s", flush=True)


if __name__ == "__main__":
    main()
