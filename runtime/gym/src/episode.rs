//! One episode of the gym: the simulator, the semantic map fed as the daemon feeds it, the daemon's goal
//! loop and the simulated robot's driver, stepped one policy decision at a time.
//!
//! A decision is what the daemon does when it replans: the learner's goal (u, v) in [0, 1]² of the policy
//! window is planned to (the same `Navigator` as `lookaround run`), the simulated robot follows the path,
//! every frame is converted to the daemon's messages and fused by the same `Ingest` into the map, and the
//! decision ends when the daemon would ask its policy again (after `[daemon] replan_steps` = 40 steps, on
//! goal reached, on path blocked, or one step after a failed plan) or when the episode's steps are done.
//! The reply carries the chosen reward over the decision and every reward signal in a JSON info object;
//! the episode's last reply adds a `report` for evaluation (the true trajectory, the goals, the total of
//! every disagreement score, objects and views, and the pseudo-labels of the map's max rule checked
//! against the scene by [`crate::truth`]).

use lookaround_daemon::ingest::Ingest;
use lookaround_daemon::navigate::{goal_message, window_goal};
use lookaround_daemon::simulated::{self, Driver, Walk};
use lookaround_daemon::sync::Synced;
use lookaround_daemon::{DaemonConfig, DaemonError, GoalSource, Navigator, PolicyKind};
use lookaround_map::{MapConfig, Rewards, SemanticMap, TopDownMaps};
use lookaround_plan::{RandomConfig, RandomGoals};
use lookaround_sim::{Observation, Sim, SimConfig};
use serde_json::json;

use crate::error::GymError;
use crate::protocol::Reply;
use crate::reward::RewardKind;
use crate::truth::{self, PseudoLabels};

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

/// The configuration sections the gym reads.
#[derive(Debug, Clone, Default)]
pub struct Sections {
    /// `[map]` (its `score_kind` is replaced by the Look Around reward's own).
    pub map: MapConfig,
    /// `[daemon]`: replanning, planner and the goal sources.
    pub daemon: DaemonConfig,
    /// `[sim]`: the scenes, camera, robot and synthetic detector.
    pub sim: SimConfig,
}

/// The environment between requests.
#[derive(Debug)]
pub struct Gym {
    config: Sections,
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

impl Gym {
    /// A gym over `config` whose decisions earn `reward`, with episodes of `episode_steps` simulator
    /// steps; `own` is the child's own goal source for `A` requests (loaded here, so a wrong model is an
    /// error at start).
    pub fn new(
        mut config: Sections,
        reward: RewardKind,
        episode_steps: u64,
        own: Option<PolicyKind>,
    ) -> Result<Self, GymError> {
        if let Some(kind) = reward.score_kind() {
            config.map.score_kind = kind;
        }
        config.daemon.validate()?;
        if !(1..=100_000).contains(&episode_steps) {
            return Err(GymError::EpisodeSteps(episode_steps));
        }
        let d = &config.daemon;
        let own = own
            .map(|kind| {
                GoalSource::open(kind, d, config.map.topdown.k).map_err(|source| GymError::OwnPolicy {
                    policy: kind.name(),
                    source,
                })
            })
            .transpose()?;
        Ok(Self {
            sim_detector_seed: config.sim.detector.seed,
            config,
            reward,
            episode_steps,
            sim: None,
            episode: None,
            own,
        })
    }

    /// The hello for this gym's episodes.
    pub fn hello(&self) -> Vec<u8> {
        crate::protocol::hello(
            self.config.map.topdown.k,
            self.episode_steps,
            self.config.daemon.replan_steps,
            self.reward,
        )
    }

    /// The pending decision's policy input, once an episode started.
    pub fn maps(&self) -> Option<&TopDownMaps> {
        self.episode.as_ref().map(|e| &e.maps)
    }

    /// `R`: a new episode on `scene_seed`; `episode_seed` (when given) seeds the synthetic detector, the
    /// random goal source and the network's goal draws instead of the configured seeds.
    pub fn reset(&mut self, scene_seed: u64, episode_seed: Option<u64>) -> Result<Reply, GymError> {
        let detector_seed = episode_seed.unwrap_or(self.config.sim.detector.seed);
        let sim = match self.sim.take() {
            Some(mut sim) if detector_seed == self.sim_detector_seed => {
                sim.reset(scene_seed).map_err(GymError::SimReset)?;
                sim
            }
            _ => {
                let mut config = SimConfig {
                    scene_seed,
                    ..self.config.sim.clone()
                };
                config.detector.seed = detector_seed;
                Sim::new(config).map_err(GymError::SimStart)?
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
        let map = SemanticMap::new(self.config.map.clone()).map_err(DaemonError::Map)?;
        let start = sim.robot().pose();
        let mut episode = Episode {
            ingest: Ingest::for_map(&map),
            nav: Navigator::new(&self.config.daemon, &map.explored_view()),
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

    /// One decision (`S`, `A`): to the learner's goal `(u, v)`, or (`None`) to the goal of the child's own
    /// policy. The error is the `E` reply's message.
    pub fn step(&mut self, learner_goal: Option<(f32, f32)>) -> Result<Reply, String> {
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
                (
                    e.nav.replan(&e.map.explored_view(), |_, _, _, _| Ok(goal)),
                    reward_name,
                )
            }
            (None, None) => {
                return Err("A (step with the child's own policy) needs `lookaround gym --policy`".into());
            }
            (None, Some(own)) => {
                let map = &e.map;
                let planned = e
                    .nav
                    .replan(&map.explored_view(), |grid, planner, start, reached| {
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
            Some(Err(err)) => Some(err.to_string()),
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
            if e.fuse() && e.nav.wants_replan(&e.map.explored_view()) {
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
            frame: simulated::rgbd_frame(obs, sequence, stamp_ns),
            detections: Some(simulated::detections(obs, sequence, stamp_ns)),
            odom_from_base: obs.odom_from_base,
        };
        match self.ingest.fuse(&mut self.map, &synced) {
            Ok(_) => {
                self.nav
                    .count_steps(&self.map.explored_view(), &synced.odom_from_base);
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
    /// rule gives checked against the scene ([`crate::truth`]).
    fn report(&self) -> serde_json::Value {
        let objects = self.map.objects();
        let voxels = self.map.object_voxels();
        let world_from_odom = self.obs.world_from_base * self.obs.odom_from_base.inverse();
        let scene = self.sim.scene();
        let voxel_m = self.map.config().voxel_size_m;
        let placements = truth::place_objects(scene, &objects, &voxels, voxel_m, &world_from_odom);
        let labels = PseudoLabels::check(scene, &objects, &placements);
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
