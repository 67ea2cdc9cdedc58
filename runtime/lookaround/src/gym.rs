//! `lookaround gym`: the simulator, the semantic map and the daemon's goal loop in one process, stepped
//! one policy decision at a time by a learner on the other end of stdin/stdout
//! (`models/lookaround_models/gym_env.py`).
//!
//! A decision is what the daemon does when it replans: the learner's goal (u, v) in [0, 1]² of the policy
//! window is planned to (the same `Navigator` as `lookaround run`), the simulated robot follows the path,
//! every frame is converted to the daemon's messages and fused by the same `Ingest` into the map, and the
//! decision ends when the daemon would ask its policy again (after `[daemon] replan_steps` = 40 steps, on
//! goal reached, on path blocked, or one step after a failed plan) or when the episode's steps are done.
//! The reply is the policy's next input (H and M, K×K, and the orientation bin), the chosen reward over
//! the decision, and every reward signal in a JSON info object; the episode's last reply adds a `report`
//! for evaluation (the true trajectory, the goals, the total of every disagreement score, objects and views,
//! and the pseudo-labels of the map's max rule checked against the scene: [`Episode::report`]).
//!
//! For evaluation the child can also choose the goals itself with one of the daemon's goal sources
//! (`--policy random`, `frontier` or `onnx` with `--model-path`: the same library calls as `lookaround run`)
//! and draw trajectories over a scene's plan (`--draw-trajectories`, [`draw_trajectories`]).
//!
//! Protocol: every message is a frame, a little-endian `u32` payload length then the payload.
//! - At start the child sends a hello: `LKGYM001`, then `u32` K, `u32` episode steps, `u32` replan steps,
//!   `u16` length and the reward's name (UTF-8).
//! - Requests (at most [`MAX_REQUEST_BYTES`]): `R` + `u64` scene seed [+ `u64` episode seed] (reset; the
//!   episode seed, when given, seeds the synthetic detector, the random goal source and the network's goal
//!   draws instead of the configured seeds); `S` + `f32` u + `f32` v (step to the learner's goal); `A`
//!   (step to the goal of the child's own `--policy`); `Q` (quit).
//! - Replies: `O` + `u32` orientation bin + `f64` reward + `u8` done + `u32` info length + info (JSON) +
//!   `f32` × K² H + `f32` × K² M; or `E` + a UTF-8 message. A request that breaks the framing (a length
//!   over the bound, a stream cut mid-frame) gets an `E` reply and ends the process with an error; a bad
//!   request inside a sound frame gets an `E` reply and the process waits for the next.
//!
//! Nothing but frames goes to stdout; diagnostics go to stderr.

use std::io::{Read, Write};
use std::path::PathBuf;

use anyhow::Context as _;
use lookaround_daemon::ingest::Ingest;
use lookaround_daemon::sync::Synced;
use lookaround_map::{Rewards, ScoreKind, SemanticMap, TopDownMaps};
use lookaround_plan::{RandomConfig, RandomGoals};
use lookaround_sim::picture::{Canvas, PlanView};
use lookaround_sim::{ObjectKind, Observation, Scene, Sim};
use serde_json::json;

use crate::config::Config;
use crate::daemon::PolicyKind;
use crate::navigate::{GoalSource, Navigator, goal_message, window_goal};
use crate::sim::{Driver, Walk};

/// The hello's first bytes; the number is the protocol's version.
pub const MAGIC: &[u8; 8] = b"LKGYM001";
/// Largest request payload accepted (the longest request is 17 bytes).
pub const MAX_REQUEST_BYTES: u32 = 64;

/// The reward a decision earns: the map's reward signal of one exploration policy of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RewardKind {
    /// Look Around: increase of the total disagreement, entropy of the mean softmax (the paper's Eq. 1).
    LookaroundEntropy,
    /// Look Around with the mean cosine distance between an object's logit vectors.
    LookaroundCosine,
    /// Look Around with the mean Euclidean distance between an object's score vectors.
    LookaroundEuclidean,
    /// Look Around with the count of distinct classes an object was given (adapted from Semantic Curiosity).
    LookaroundCount,
    /// SEAL: new voxels in objects whose largest mean class score is above the confidence threshold.
    Seal,
    /// Semantic Curiosity: new top-down cells onto which more than one class was projected.
    Curiosity,
    /// Informative Trajectories: KL(detection ‖ the object's mean) plus a bonus for objects torn between
    /// two classes.
    Informative,
    /// Coverage (NeuralSLAM's global policy): newly explored area, m².
    Coverage,
}

impl RewardKind {
    /// The name on the command line and in the hello.
    pub fn name(self) -> &'static str {
        match self {
            Self::LookaroundEntropy => "lookaround-entropy",
            Self::LookaroundCosine => "lookaround-cosine",
            Self::LookaroundEuclidean => "lookaround-euclidean",
            Self::LookaroundCount => "lookaround-count",
            Self::Seal => "seal",
            Self::Curiosity => "curiosity",
            Self::Informative => "informative",
            Self::Coverage => "coverage",
        }
    }

    /// The disagreement score the map must compute (it sets H as well as the Look Around reward); the
    /// configured one for the other rewards.
    fn score_kind(self) -> Option<ScoreKind> {
        match self {
            Self::LookaroundEntropy => Some(ScoreKind::Entropy),
            Self::LookaroundCosine => Some(ScoreKind::Cosine),
            Self::LookaroundEuclidean => Some(ScoreKind::Euclidean),
            Self::LookaroundCount => Some(ScoreKind::Count),
            _ => None,
        }
    }

    fn of(self, r: &Rewards) -> f64 {
        match self {
            Self::LookaroundEntropy
            | Self::LookaroundCosine
            | Self::LookaroundEuclidean
            | Self::LookaroundCount => r.look_around,
            Self::Seal => r.seal,
            Self::Curiosity => r.semantic_curiosity,
            Self::Informative => r.informative_trajectories,
            Self::Coverage => r.coverage_m2,
        }
    }
}

/// Arguments of `lookaround gym`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (`[map]`, `[daemon]` and `[sim]` are used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The reward of a decision.
    #[arg(long, default_value = "lookaround-entropy")]
    pub reward: RewardKind,
    /// Simulator steps (actions) per episode (paper: 300).
    #[arg(long, default_value_t = 300)]
    pub episode_steps: u64,
    /// The child's own goal source for `A` requests (evaluation): one of the daemon's policies.
    #[arg(long)]
    pub policy: Option<PolicyKind>,
    /// The ONNX policy for `--policy onnx`, overriding `[daemon] model_path`.
    #[arg(long)]
    pub model_path: Option<PathBuf>,
    /// Instead of serving: draw the trajectories in this JSON file (`{"scene_seed", "title", "panels":
    /// [{"label", "path_xy_m", "goals_xy_m"}]}`) over the plan of the scene, one panel each, into `--out`.
    #[arg(long, requires = "out")]
    pub draw_trajectories: Option<PathBuf>,
    /// The PNG `--draw-trajectories` writes.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One episode's world: the simulator, the map fed as the daemon feeds it, the goal loop, the robot's driver.
#[derive(Debug)]
struct Episode {
    sim: Sim,
    map: SemanticMap,
    ingest: Ingest,
    nav: Navigator,
    driver: Driver,
    obs: Observation,
    /// The policy input of the pending decision (its window turns the next goal into map coordinates).
    maps: TopDownMaps,
    steps: u64,
    frames_rejected: u64,
    last_rejection: Option<String>,
    done: bool,
    /// The robot's true positions, one per observation (start included), world metres.
    truth_path: Vec<[f64; 2]>,
}

/// The environment between requests.
#[derive(Debug)]
struct Gym {
    config: Config,
    reward: RewardKind,
    episode_steps: u64,
    /// The simulator is kept across episodes (a reset regenerates its scene).
    sim: Option<Sim>,
    /// The detector seed `sim` was built with.
    sim_detector_seed: u64,
    episode: Option<Episode>,
    /// The daemon's goal source for `A` requests (`--policy`).
    own: Option<GoalSource>,
}

/// What a request asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Request {
    Reset {
        scene_seed: u64,
        episode_seed: Option<u64>,
    },
    Step {
        u: f32,
        v: f32,
    },
    StepOwn,
    Quit,
}

fn parse_request(payload: &[u8]) -> Result<Request, String> {
    let (&op, rest) = payload.split_first().ok_or("empty request")?;
    let want = |n: &[usize], what: &str| {
        if n.contains(&rest.len()) {
            Ok(())
        } else {
            let n: Vec<String> = n.iter().map(ToString::to_string).collect();
            Err(format!(
                "request {what} ({:?}) carries {} bytes after its opcode, expected {}",
                op as char,
                rest.len(),
                n.join(" or ")
            ))
        }
    };
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&rest[i..i + 8]);
        u64::from_le_bytes(b)
    };
    match op {
        b'R' => {
            want(&[8, 16], "reset")?;
            Ok(Request::Reset {
                scene_seed: u64_at(0),
                episode_seed: (rest.len() == 16).then(|| u64_at(8)),
            })
        }
        b'S' => {
            want(&[8], "step")?;
            let f = |i: usize| f32::from_le_bytes([rest[i], rest[i + 1], rest[i + 2], rest[i + 3]]);
            Ok(Request::Step { u: f(0), v: f(4) })
        }
        b'A' => {
            want(&[0], "step with the child's own policy")?;
            Ok(Request::StepOwn)
        }
        b'Q' => {
            want(&[0], "quit")?;
            Ok(Request::Quit)
        }
        other => Err(format!(
            "unknown request opcode 0x{other:02x}: expected R (reset), S (step), A (step with the child's own policy) or Q (quit)"
        )),
    }
}

/// A decision's outcome.
#[derive(Debug)]
struct Reply {
    reward: f64,
    done: bool,
    info: serde_json::Value,
}

impl Gym {
    fn new(args: &Args) -> anyhow::Result<Self> {
        let mut config = Config::load_or_default(args.config.as_deref())?;
        if let Some(kind) = args.reward.score_kind() {
            config.map.score_kind = kind;
        }
        if let Some(path) = &args.model_path {
            config.daemon.model_path.clone_from(path);
        }
        config.daemon.validate()?;
        anyhow::ensure!(
            (1..=100_000).contains(&args.episode_steps),
            "--episode-steps {}: expected 1 to 100000",
            args.episode_steps
        );
        let d = &config.daemon;
        let own = args
            .policy
            .map(|kind| {
                GoalSource::open(kind, d, config.map.topdown.k)
                    .with_context(|| format!("--policy {}", kind.name()))
            })
            .transpose()?;
        Ok(Self {
            sim_detector_seed: config.sim.detector.seed,
            config,
            reward: args.reward,
            episode_steps: args.episode_steps,
            sim: None,
            episode: None,
            own,
        })
    }

    fn reset(&mut self, scene_seed: u64, episode_seed: Option<u64>) -> anyhow::Result<Reply> {
        let detector_seed = episode_seed.unwrap_or(self.config.sim.detector.seed);
        let sim = match self.sim.take() {
            Some(mut sim) if detector_seed == self.sim_detector_seed => {
                sim.reset(scene_seed).context("cannot reset the simulator")?;
                sim
            }
            _ => {
                let mut config = lookaround_sim::SimConfig {
                    scene_seed,
                    ..self.config.sim.clone()
                };
                config.detector.seed = detector_seed;
                Sim::new(config).context("cannot start the simulator")?
            }
        };
        self.sim_detector_seed = detector_seed;
        match &mut self.own {
            Some(GoalSource::Random(random)) => {
                **random = RandomGoals::new(RandomConfig {
                    seed: episode_seed.unwrap_or(self.config.daemon.random.seed),
                    ..self.config.daemon.random.clone()
                });
            }
            Some(GoalSource::Onnx(onnx)) => onnx.reseed(episode_seed.unwrap_or(self.config.daemon.onnx.seed)),
            _ => {}
        }
        let map = SemanticMap::new(self.config.map.clone()).map_err(|e| anyhow::anyhow!("in [map]: {e}"))?;
        let start = sim.robot().pose();
        let mut episode = Episode {
            ingest: Ingest::for_map(&map),
            nav: Navigator::new(&self.config.daemon, &map),
            maps: map.topdown(),
            map,
            sim,
            driver: Driver::new(Walk::Goals, 0),
            obs: Observation::default(),
            steps: 0,
            frames_rejected: 0,
            last_rejection: None,
            done: false,
            truth_path: vec![[start.x_m, start.y_m]],
        };
        // The daemon's first decision comes with its first frame.
        episode.sim.observe_into(&mut episode.obs);
        episode.fuse();
        episode.maps = episode.map.topdown();
        let info = episode.info(None, 0, &Rewards::default());
        self.episode = Some(episode);
        Ok(Reply {
            reward: 0.0,
            done: false,
            info,
        })
    }

    /// One decision: to the learner's goal `(u, v)`, or (`None`) to the goal of the child's own policy.
    fn step(&mut self, learner_goal: Option<(f32, f32)>) -> Result<Reply, String> {
        let episode_steps = self.episode_steps;
        let (reward_kind, reward_name) = (self.reward, self.reward.name());
        let e = self
            .episode
            .as_mut()
            .ok_or("step before the first reset: send R with a scene seed first")?;
        if e.done {
            return Err("the episode is over: send R to start the next".into());
        }
        let (planned, policy) = match (learner_goal, &mut self.own) {
            (Some((u, v)), _) => {
                if !(u.is_finite() && v.is_finite() && (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v)) {
                    return Err(format!("goal ({u}, {v}) is not in [0, 1]²"));
                }
                let goal = window_goal(&e.maps, u, v);
                (e.nav.replan(&e.map, |_, _, _, _| Ok(goal)), reward_name)
            }
            (None, None) => {
                return Err("A (step with the child's own policy) needs `lookaround gym --policy`".into());
            }
            (None, Some(own)) => {
                let map = &e.map;
                let planned = e.nav.replan(map, |grid, planner, start, reached| {
                    Ok(own.choose(map, grid, planner, start, reached)?.0)
                });
                (planned, own.kind().name())
            }
        };
        let plan_error = match planned {
            Some(Ok(chosen)) => {
                let message = goal_message(&chosen, policy, e.nav.counters.replans, 0);
                e.driver.set_goal(&message);
                None
            }
            Some(Err(err)) => Some(format!("{err:#}")),
            None => Some("no pose yet: the first frame was not fused".to_owned()),
        };
        let mark = e.map.reward_mark();
        let steps_before = e.steps;
        while e.steps < episode_steps {
            let action = e.driver.next_action(&e.sim);
            e.sim.step(action);
            e.sim.observe_into(&mut e.obs);
            e.truth_path.push([e.obs.pose.x_m, e.obs.pose.y_m]);
            e.steps += 1;
            if e.fuse() && e.nav.wants_replan(&e.map) {
                break;
            }
        }
        e.done = e.steps >= episode_steps;
        let rewards = e.map.rewards_since(&mark);
        e.maps = e.map.topdown();
        let mut info = e.info(plan_error, e.steps - steps_before, &rewards);
        if e.done {
            info["report"] = e.report();
        }
        Ok(Reply {
            reward: reward_kind.of(&rewards),
            done: e.done,
            info,
        })
    }
}

impl Episode {
    /// The current observation through the daemon's conversion into the map, and the goal loop's step
    /// count; whether the frame was fused.
    fn fuse(&mut self) -> bool {
        let obs = &self.obs;
        let sequence = obs.frame_index as i64;
        let stamp_ns = obs.stamp_ns as i64;
        let synced = Synced {
            frame: crate::sim::rgbd_frame(obs, sequence, stamp_ns),
            detections: Some(crate::sim::detections(obs, sequence, stamp_ns)),
            odom_from_base: obs.odom_from_base,
        };
        match self.ingest.fuse(&mut self.map, &synced) {
            Ok(_) => {
                self.nav.count_steps(&self.map, &synced.odom_from_base);
                true
            }
            Err(e) => {
                self.frames_rejected += 1;
                self.last_rejection = Some(e.to_string());
                false
            }
        }
    }

    fn info(&self, plan_error: Option<String>, decision_steps: u64, r: &Rewards) -> serde_json::Value {
        let c = &self.nav.counters;
        let pose = self.sim.robot().pose();
        json!({
            "scene_seed": self.sim.scene().seed,
            "sim_steps": self.steps,
            "decision_steps": decision_steps,
            "nav_steps": c.steps,
            "replans": c.replans,
            "replans_failed": c.replans_failed,
            "goals_reached": c.goals_reached,
            "paths_blocked": c.paths_blocked,
            "plan_error": plan_error,
            "goal_xy_m": self.nav.goals.last().map(|g| [g.goal.x_m, g.goal.y_m]),
            "pose": [pose.x_m, pose.y_m, pose.yaw_rad],
            // The window this reply's maps cover (map frame): the next goal (u, v) is
            // window_min + (u, v) * window_side.
            "window_min_xy_m": self.maps.window_min_xy_m,
            "window_side_m": self.maps.cell_m * self.maps.k as f64,
            "explored_m2": self.map.explored_m2(),
            "total_disagreement": self.map.total_disagreement(),
            "objects": self.map.stats().objects,
            "frames_rejected": self.frames_rejected,
            "last_rejection": self.last_rejection,
            "rewards": r,
        })
    }
    /// What the episode did, for evaluation (the last reply's `report`): the true trajectory and the goals
    /// (world metres; the map frame is odometry's, equal to the world without odometry noise), the total of
    /// every disagreement score over the map's objects, views per object, and the pseudo-labels the map's max
    /// rule gives checked against the scene ([`check_pseudo_labels`]).
    fn report(&self) -> serde_json::Value {
        let objects = self.map.objects();
        let voxels = self.map.object_voxels();
        let world_from_odom = self.obs.world_from_base * self.obs.odom_from_base.inverse();
        let labels = check_pseudo_labels(
            self.sim.scene(),
            &objects,
            &voxels,
            self.map.config().voxel_size_m,
            &world_from_odom,
        );
        let sum = |f: fn(&lookaround_map::Scores) -> f64| objects.iter().map(|o| f(&o.scores)).sum::<f64>();
        let views: u64 = objects.iter().map(|o| o.observations).sum();
        let goals: Vec<[f64; 2]> = self.nav.goals.iter().map(|g| [g.goal.x_m, g.goal.y_m]).collect();
        json!({
            "trajectory_xy_m": self.truth_path,
            "goals_xy_m": goals,
            "disagreement": {
                "entropy": sum(|s| s.entropy),
                "cosine": sum(|s| s.cosine),
                "euclidean": sum(|s| s.euclidean),
                "count": sum(|s| s.count),
            },
            "objects_in_map": objects.len(),
            "views_per_object": if objects.is_empty() { 0.0 } else { views as f64 / objects.len() as f64 },
            "pseudo_labels": labels,
        })
    }
}

/// How far outside a part of a scene object a voxel centre may lie and still count as on it, metres (twice
/// the map's voxel: depth lands on the surface, and the voxel's centre is up to half a voxel beyond it).
const ON_OBJECT_MARGIN_M: f64 = 0.10;

/// The scene object a world point lies on (within [`ON_OBJECT_MARGIN_M`] of one of its parts; the nearest
/// when several are): its index in `scene.objects`.
fn scene_object_at(scene: &Scene, p: [f64; 3]) -> Option<usize> {
    let m = ON_OBJECT_MARGIN_M;
    let mut best: Option<(f64, usize)> = None;
    for (i, o) in scene.objects.iter().enumerate() {
        let b = o.bounds().aabb();
        if p[0] < b[0] - m || p[0] > b[2] + m || p[1] < b[1] - m || p[1] > b[3] + m || p[2] > o.size_m[2] + m
        {
            continue;
        }
        for part in &o.parts {
            let prism = &part.prism;
            if p[2] < prism.z0_m - m || p[2] > prism.z1_m + m {
                continue;
            }
            let d = prism.footprint.signed_distance([p[0], p[1]]);
            if d <= m && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, i));
            }
        }
    }
    best.map(|(_, i)| i)
}

/// The pseudo-labels of the map's max rule against the scene's truth. Every voxel of a map object carries
/// the object's class; it is right when it lies on a scene target of that class (on a distractor or on no
/// object it is wrong: the true label there is background). A map object lies on the scene object most of
/// its voxels lie on, and is right when that is a target of its class. Counts, and the scene objects that
/// some map object lies on (seen).
fn check_pseudo_labels(
    scene: &Scene,
    objects: &[lookaround_map::ObjectSummary],
    voxels: &[(u64, Vec<[i32; 3]>)],
    voxel_m: f64,
    world_from_odom: &nalgebra::Isometry3<f64>,
) -> serde_json::Value {
    let n = scene.objects.len();
    let class_of = |i: usize| scene.objects[i].kind.class().map(|c| c.id());
    let (mut voxels_total, mut voxels_right) = (0u64, 0u64);
    let (mut objects_right, mut on_distractor, mut on_nothing) = (0usize, 0usize, 0usize);
    let mut seen = vec![false; n];
    // votes[i] for scene object i, votes[n] for no object
    let mut votes = vec![0u32; n + 1];
    for (o, (id, keys)) in objects.iter().zip(voxels) {
        debug_assert_eq!(o.id, *id);
        votes.iter_mut().for_each(|v| *v = 0);
        for k in keys {
            let p_odom = nalgebra::Point3::new(
                (f64::from(k[0]) + 0.5) * voxel_m,
                (f64::from(k[1]) + 0.5) * voxel_m,
                (f64::from(k[2]) + 0.5) * voxel_m,
            );
            let p = world_from_odom * p_odom;
            let on = scene_object_at(scene, [p.x, p.y, p.z]);
            votes[on.unwrap_or(n)] += 1;
            voxels_total += 1;
            if on.and_then(class_of) == Some(o.class) {
                voxels_right += 1;
            }
        }
        // The first of the most voted (no object last, so a tie goes to a scene object).
        let most = votes.iter().copied().max().unwrap_or(0);
        let on = votes.iter().position(|&v| v == most).unwrap_or(n);
        if on == n {
            on_nothing += 1;
            continue;
        }
        seen[on] = true;
        match class_of(on) {
            Some(c) if c == o.class => objects_right += 1,
            Some(_) => {}
            None => on_distractor += 1,
        }
    }
    let is_target = |i: &usize| matches!(scene.objects[*i].kind, ObjectKind::Target(_));
    let targets_present = (0..n).filter(is_target).count();
    let targets_seen = (0..n).filter(|i| seen[*i] && is_target(i)).count();
    let distractors_seen = (0..n).filter(|i| seen[*i] && !is_target(i)).count();
    json!({
        "objects": objects.len(),
        "objects_right": objects_right,
        "objects_on_distractor": on_distractor,
        "objects_on_nothing": on_nothing,
        "voxels": voxels_total,
        "voxels_right": voxels_right,
        "targets_present": targets_present,
        "targets_seen": targets_seen,
        "distractors_seen": distractors_seen,
    })
}

/// Largest `--draw-trajectories` file read, bytes.
const MAX_DRAW_FILE_BYTES: u64 = 64 << 20;
/// Most panels one picture takes.
const MAX_PANELS: usize = 64;

/// What `--draw-trajectories` reads.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct DrawFile {
    scene_seed: u64,
    #[serde(default)]
    title: String,
    panels: Vec<DrawPanel>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct DrawPanel {
    label: String,
    path_xy_m: Vec<[f64; 2]>,
    #[serde(default)]
    goals_xy_m: Vec<[f64; 2]>,
}

/// Columns of the trajectory picture.
const PANEL_COLUMNS: usize = 4;
/// Width of the plan in one panel, pixels.
const PANEL_WIDTH_PX: f64 = 420.0;

/// One panel per trajectory, each the plan of the scene (rooms, walls, objects by class) with the path
/// (black, the start a green disc, the end a red one), the goals (blue crosses) and its label; a title above.
fn draw_trajectories(scene: &Scene, file: &DrawFile) -> Canvas {
    let width_m = (scene.bounds_m[2] - scene.bounds_m[0]).max(1.0);
    let px_per_m = (PANEL_WIDTH_PX / width_m).clamp(10.0, 120.0);
    let plan = PlanView::new(scene, px_per_m);
    let (pw, ph) = (plan.canvas.width, plan.canvas.height);
    let columns = file.panels.len().clamp(1, PANEL_COLUMNS);
    let rows = file.panels.len().div_ceil(columns).max(1);
    let (gap, title_px) = (8, 30);
    let mut out = Canvas::new(
        columns * (pw + gap) + gap,
        title_px + rows * (ph + gap),
        [255, 255, 255],
    );
    out.text(10, 8, &file.title, 3, [0, 0, 0], None);
    for (n, panel) in file.panels.iter().enumerate() {
        let mut view = plan.clone();
        for w in panel.path_xy_m.windows(2) {
            let (a, b) = (view.to_px(w[0]), view.to_px(w[1]));
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                view.canvas
                    .line((a.0 + dx, a.1 + dy), (b.0 + dx, b.1 + dy), [0, 0, 0]);
            }
        }
        for g in &panel.goals_xy_m {
            let (x, y) = view.to_px(*g);
            for d in -4..=4 {
                let d = f64::from(d);
                view.canvas.put((x + d) as i64, (y + d) as i64, [0, 90, 255]);
                view.canvas.put((x + d) as i64, (y - d) as i64, [0, 90, 255]);
            }
        }
        let disc = |view: &mut PlanView, p: Option<&[f64; 2]>, c: [u8; 3]| {
            if let Some(p) = p {
                let (x, y) = view.to_px(*p);
                for dy in -4i64..=4 {
                    for dx in -4i64..=4 {
                        if dx * dx + dy * dy <= 16 {
                            view.canvas.put(x as i64 + dx, y as i64 + dy, c);
                        }
                    }
                }
            }
        };
        disc(&mut view, panel.path_xy_m.first(), [0, 170, 0]);
        disc(&mut view, panel.path_xy_m.last(), [220, 0, 0]);
        view.class_legend();
        view.caption(&panel.label);
        let (x0, y0) = (
            gap + (n % columns) * (pw + gap),
            title_px + (n / columns) * (ph + gap),
        );
        out.blit(x0, y0, pw, ph, &view.canvas.rgb);
    }
    out
}

/// `lookaround gym --draw-trajectories FILE --out PNG`.
fn draw(config: &Config, path: &std::path::Path, out: &std::path::Path) -> anyhow::Result<()> {
    let size = std::fs::metadata(path)
        .with_context(|| format!("cannot read --draw-trajectories {}", path.display()))?
        .len();
    anyhow::ensure!(
        size <= MAX_DRAW_FILE_BYTES,
        "--draw-trajectories {}: {size} bytes, expected at most {MAX_DRAW_FILE_BYTES}",
        path.display()
    );
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read --draw-trajectories {}", path.display()))?;
    let file: DrawFile = serde_json::from_str(&text)
        .with_context(|| format!("--draw-trajectories {}: not the expected JSON", path.display()))?;
    anyhow::ensure!(
        (1..=MAX_PANELS).contains(&file.panels.len()),
        "--draw-trajectories {}: {} panels, expected 1 to {MAX_PANELS}",
        path.display(),
        file.panels.len()
    );
    let scene = Scene::generate(file.scene_seed, &config.sim.scene)
        .with_context(|| format!("cannot generate scene {}", file.scene_seed))?;
    draw_trajectories(&scene, &file)
        .save(out)
        .with_context(|| format!("cannot write {}", out.display()))?;
    Ok(())
}

fn write_frame(out: &mut impl Write, parts: &[&[u8]]) -> std::io::Result<()> {
    let len: usize = parts.iter().map(|p| p.len()).sum();
    let len = u32::try_from(len).map_err(|_| std::io::Error::other("reply over 4 GiB"))?;
    out.write_all(&len.to_le_bytes())?;
    for p in parts {
        out.write_all(p)?;
    }
    out.flush()
}

fn write_error(out: &mut impl Write, message: &str) -> std::io::Result<()> {
    write_frame(out, &[b"E", message.as_bytes()])
}

fn write_reply(out: &mut impl Write, reply: &Reply, maps: &TopDownMaps) -> anyhow::Result<()> {
    let info = serde_json::to_vec(&reply.info)?;
    let bin = lookaround_policy::orientation_bin(maps.agent_yaw_rad) as u32;
    let mut head = Vec::with_capacity(18);
    head.push(b'O');
    head.extend_from_slice(&bin.to_le_bytes());
    head.extend_from_slice(&reply.reward.to_le_bytes());
    head.push(u8::from(reply.done));
    head.extend_from_slice(&(info.len() as u32).to_le_bytes());
    let planes: Vec<u8> = maps
        .disagreement
        .iter()
        .chain(&maps.explored)
        .flat_map(|x| x.to_le_bytes())
        .collect();
    write_frame(out, &[&head, &info, &planes])?;
    Ok(())
}

/// Reads one request frame: `Ok(None)` at a clean end of input, an error for a broken frame.
fn read_request(
    input: &mut impl Read,
    buf: &mut [u8; MAX_REQUEST_BYTES as usize],
) -> Result<Option<usize>, String> {
    let mut len = [0u8; 4];
    let mut got = 0;
    while got < 4 {
        match input.read(&mut len[got..]) {
            Ok(0) if got == 0 => return Ok(None),
            Ok(0) => return Err(format!("input ended inside a frame's length ({got} of 4 bytes)")),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(format!("cannot read a request: {e}")),
        }
    }
    let len = u32::from_le_bytes(len);
    if len == 0 || len > MAX_REQUEST_BYTES {
        return Err(format!(
            "request frame of {len} bytes: expected 1 to {MAX_REQUEST_BYTES} (is the other end speaking {}?)",
            String::from_utf8_lossy(MAGIC)
        ));
    }
    let body = &mut buf[..len as usize];
    input
        .read_exact(body)
        .map_err(|e| format!("input ended inside a {len}-byte request: {e}"))?;
    Ok(Some(len as usize))
}

/// `lookaround gym`: serves requests on stdin until `Q` or the end of input.
pub fn run(args: &Args) -> anyhow::Result<()> {
    if let (Some(path), Some(out)) = (&args.draw_trajectories, &args.out) {
        let config = Config::load_or_default(args.config.as_deref())?;
        return draw(&config, path, out);
    }
    let mut gym = Gym::new(args)?;
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let name = gym.reward.name().as_bytes();
    let mut hello = MAGIC.to_vec();
    hello.extend_from_slice(&(gym.config.map.topdown.k as u32).to_le_bytes());
    hello.extend_from_slice(&(gym.episode_steps as u32).to_le_bytes());
    hello.extend_from_slice(&gym.config.daemon.replan_steps.to_le_bytes());
    hello.extend_from_slice(&(name.len() as u16).to_le_bytes());
    hello.extend_from_slice(name);
    write_frame(&mut out, &[&hello]).context("cannot write the hello")?;
    let mut buf = [0u8; MAX_REQUEST_BYTES as usize];
    loop {
        let len = match read_request(&mut input, &mut buf) {
            Ok(Some(len)) => len,
            Ok(None) => return Ok(()),
            Err(message) => {
                // The framing is lost: say why, then stop.
                let _ = write_error(&mut out, &message);
                anyhow::bail!("gym: {message}");
            }
        };
        let reply = match parse_request(&buf[..len]) {
            Ok(Request::Quit) => return Ok(()),
            Ok(Request::Reset {
                scene_seed,
                episode_seed,
            }) => gym
                .reset(scene_seed, episode_seed)
                .map_err(|e| format!("reset: {e:#}")),
            Ok(Request::Step { u, v }) => gym.step(Some((u, v))),
            Ok(Request::StepOwn) => gym.step(None),
            Err(message) => Err(message),
        };
        match (reply, &gym.episode) {
            (Ok(reply), Some(episode)) => write_reply(&mut out, &reply, &episode.maps)?,
            (Ok(_), None) => write_error(&mut out, "no episode")?,
            (Err(message), _) => write_error(&mut out, &message)?,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;

    #[test]
    fn requests_parse_and_bad_ones_say_why() {
        let mut reset = vec![b'R'];
        reset.extend_from_slice(&1_100_000u64.to_le_bytes());
        assert_eq!(
            parse_request(&reset),
            Ok(Request::Reset {
                scene_seed: 1_100_000,
                episode_seed: None
            })
        );
        reset.extend_from_slice(&7u64.to_le_bytes());
        assert_eq!(
            parse_request(&reset),
            Ok(Request::Reset {
                scene_seed: 1_100_000,
                episode_seed: Some(7)
            })
        );
        assert_eq!(parse_request(b"A"), Ok(Request::StepOwn));
        assert!(parse_request(b"A\x00").unwrap_err().contains("expected 0"));
        assert!(parse_request(b"R\x00").unwrap_err().contains("expected 8 or 16"));
        let mut step = vec![b'S'];
        step.extend_from_slice(&0.25f32.to_le_bytes());
        step.extend_from_slice(&0.75f32.to_le_bytes());
        assert_eq!(parse_request(&step), Ok(Request::Step { u: 0.25, v: 0.75 }));
        assert_eq!(parse_request(b"Q"), Ok(Request::Quit));
        assert!(parse_request(b"S\x00").unwrap_err().contains("expected 8"));
        assert!(
            parse_request(b"X")
                .unwrap_err()
                .contains("unknown request opcode 0x58")
        );
        assert!(parse_request(b"").unwrap_err().contains("empty"));
    }

    #[test]
    fn a_frame_over_the_bound_is_refused_before_anything_is_read() {
        let mut buf = [0u8; MAX_REQUEST_BYTES as usize];
        let mut input: &[u8] = &[0xff, 0xff, 0xff, 0x7f, b'R'];
        let err = read_request(&mut input, &mut buf).unwrap_err();
        assert!(err.contains("2147483647 bytes"), "{err}");
        let mut cut: &[u8] = &[9, 0, 0, 0, b'R', 1, 2];
        assert!(
            read_request(&mut cut, &mut buf)
                .unwrap_err()
                .contains("inside a 9-byte request")
        );
        let mut empty: &[u8] = &[];
        assert_eq!(read_request(&mut empty, &mut buf), Ok(None));
    }

    /// A map object over `voxels` (keys at 5 cm) of `class`.
    fn summary(id: u64, class: usize, voxels: usize) -> lookaround_map::ObjectSummary {
        lookaround_map::ObjectSummary {
            id,
            class,
            voxels: voxels as u32,
            centroid_m: [0.0; 3],
            bbox_min_m: [0.0; 3],
            bbox_max_m: [0.0; 3],
            observations: 1,
            mean_scores: vec![0.0; 7],
            scores: lookaround_map::Scores::default(),
        }
    }

    /// Voxel keys of a 3×3 patch on the top of a scene object at its centre.
    fn keys_on(o: &lookaround_sim::scene::Object) -> Vec<[i32; 3]> {
        let s = 0.05;
        let k = |v: f64| (v / s).floor() as i32;
        let (cx, cy) = (o.pose.x_m, o.pose.y_m);
        let top = o
            .parts
            .iter()
            .filter(|p| p.prism.footprint.contains([cx, cy]))
            .map(|p| p.prism.z1_m)
            .fold(0.0, f64::max)
            - 0.01;
        let mut keys = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                keys.push([k(cx) + dx, k(cy) + dy, k(top)]);
            }
        }
        keys
    }

    #[test]
    fn pseudo_labels_are_right_on_a_target_of_their_class_and_wrong_elsewhere() {
        let scene = Scene::generate(1_100_000, &lookaround_sim::SceneConfig::default()).unwrap();
        let target = scene
            .objects
            .iter()
            .find(|o| o.kind.class().is_some() && o.size_m[0].min(o.size_m[1]) > 0.3)
            .unwrap();
        let class = target.kind.class().unwrap().id();
        let on_target = keys_on(target);
        // The same voxels lifted 1 m above anything in the scene: on no object.
        let in_the_air: Vec<[i32; 3]> = on_target.iter().map(|k| [k[0], k[1], k[2] + 60]).collect();
        let objects = [
            summary(1, class, 9),
            summary(2, (class + 1) % 6, 9),
            summary(3, class, 9),
        ];
        let voxels = [(1, on_target.clone()), (2, on_target.clone()), (3, in_the_air)];
        let r = check_pseudo_labels(&scene, &objects, &voxels, 0.05, &nalgebra::Isometry3::identity());
        assert_eq!(r["objects"], 3);
        assert_eq!(r["objects_right"], 1, "{r}");
        assert_eq!(r["objects_on_nothing"], 1, "{r}");
        assert_eq!(r["voxels"], 27);
        assert_eq!(r["voxels_right"], 9, "{r}");
        assert_eq!(r["targets_seen"], 1, "{r}");
        let targets = scene.objects.iter().filter(|o| o.kind.class().is_some()).count();
        assert_eq!(r["targets_present"], targets);
    }

    #[test]
    fn the_picture_has_one_panel_per_trajectory() {
        let scene = Scene::generate(1_100_000, &lookaround_sim::SceneConfig::default()).unwrap();
        let panel = |label: &str| DrawPanel {
            label: label.into(),
            path_xy_m: vec![
                [scene.start.x_m, scene.start.y_m],
                [scene.start.x_m + 1.0, scene.start.y_m],
            ],
            goals_xy_m: vec![[scene.start.x_m + 1.0, scene.start.y_m]],
        };
        let file = |n: usize| DrawFile {
            scene_seed: scene.seed,
            title: "t".into(),
            panels: (0..n).map(|i| panel(&i.to_string())).collect(),
        };
        let one = draw_trajectories(&scene, &file(1));
        let ten = draw_trajectories(&scene, &file(10));
        // Panels of the one-panel picture's size, four to a row.
        let (pw, ph) = (one.width - 16, one.height - 38);
        assert_eq!((ten.width, ten.height), (4 * (pw + 8) + 8, 30 + 3 * (ph + 8)));
        // The path is drawn: black pixels in the first panel where the plan has none.
        let plain = draw_trajectories(
            &scene,
            &DrawFile {
                panels: vec![DrawPanel {
                    label: String::new(),
                    path_xy_m: vec![],
                    goals_xy_m: vec![],
                }],
                ..file(1)
            },
        );
        assert_ne!(one.rgb, plain.rgb);
    }
}
