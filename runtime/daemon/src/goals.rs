//! Where the long-term goals come from ([`GoalSource`]): the policy network on the map's top-down input
//! (with its seeded draws from the Gaussian), random reachable goals, or the nearest frontier. `lookaround
//! run` (`[daemon] policy`) and `lookaround gym --policy` choose goals with the same calls.
//!
//! Not for: planning to the goal or deciding when to ask again ([`crate::navigate`]).

use std::time::{Duration, Instant};

use lookaround_map::SemanticMap;
use lookaround_plan::{FrontierConfig, Grid, Planner, Point2, Pose2, RandomGoals};
use lookaround_policy::{OnnxPolicy, PolicyInput};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::{DaemonConfig, PolicyKind};
use crate::error::DaemonError;
use crate::navigate::window_goal;

/// The network and how its goals are taken.
#[derive(Debug)]
pub struct OnnxGoals {
    policy: OnnxPolicy,
    sample: bool,
    rng: ChaCha8Rng,
}

impl OnnxGoals {
    /// Draws from `seed` from now on (`lookaround gym` gives every episode its seed).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
}

/// Where the long-term goals come from: `[daemon] policy` of `lookaround run`, `--policy` of `lookaround gym`.
pub enum GoalSource {
    /// The exported policy network on the map's top-down input.
    Onnx(Box<OnnxGoals>),
    /// A random reachable goal.
    Random(Box<RandomGoals>),
    /// The nearest frontier not near a goal already reached.
    Frontier(FrontierConfig),
}

impl std::fmt::Debug for GoalSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.kind().name())
    }
}

impl GoalSource {
    /// The source of `kind` configured by `config`; the network is loaded (and its shape checked against
    /// the map's `k`) here, so a wrong model is an error at start.
    pub fn open(kind: PolicyKind, config: &DaemonConfig, k: usize) -> Result<Self, DaemonError> {
        Ok(match kind {
            PolicyKind::Onnx => {
                let policy = OnnxPolicy::load_with(&config.model_path, k, config.onnx.engine.into())?;
                tracing::info!(
                    "policy {}: run by {}",
                    config.model_path.display(),
                    policy.engine()
                );
                if config.onnx.sample && !policy.has_logit_std() {
                    return Err(DaemonError::NoLogitStd {
                        path: config.model_path.clone(),
                    });
                }
                GoalSource::Onnx(Box::new(OnnxGoals {
                    policy,
                    sample: config.onnx.sample,
                    rng: ChaCha8Rng::seed_from_u64(config.onnx.seed),
                }))
            }
            PolicyKind::Random => GoalSource::Random(Box::new(RandomGoals::new(config.random.clone()))),
            PolicyKind::Frontier => GoalSource::Frontier(config.frontier.clone()),
        })
    }

    /// Which kind it is.
    pub fn kind(&self) -> PolicyKind {
        match self {
            GoalSource::Onnx(_) => PolicyKind::Onnx,
            GoalSource::Random(_) => PolicyKind::Random,
            GoalSource::Frontier(_) => PolicyKind::Frontier,
        }
    }

    /// Takes reloaded `[daemon.frontier]` / `[daemon.random]` settings (the network is kept).
    pub fn reconfigure(&mut self, config: &DaemonConfig) {
        match self {
            GoalSource::Frontier(frontier) => frontier.clone_from(&config.frontier),
            GoalSource::Random(random) => **random = RandomGoals::new(config.random.clone()),
            GoalSource::Onnx(_) => {}
        }
    }

    /// A goal for [`Navigator::replan`]'s `choose`, and the network's inference time when it ran.
    pub fn choose(
        &mut self,
        map: &SemanticMap,
        grid: &Grid,
        planner: &Planner,
        start: Pose2,
        reached: &[Point2],
    ) -> Result<(Point2, Option<Duration>), DaemonError> {
        Ok(match self {
            GoalSource::Frontier(config) => (
                lookaround_plan::frontier_goal_avoiding(grid, planner, start, config, reached)?.goal,
                None,
            ),
            GoalSource::Random(random) => (random.next_goal(planner, start)?, None),
            GoalSource::Onnx(onnx) => {
                let maps = map.topdown();
                // The policy reads H in units of one object's largest score, unclipped (the map keeps the sum).
                let disagreement = maps.policy_disagreement();
                let started = Instant::now();
                let out = onnx.policy.run(&PolicyInput {
                    disagreement: &disagreement,
                    explored: &maps.explored,
                    yaw_rad: maps.agent_yaw_rad,
                })?;
                let elapsed = started.elapsed();
                let g = if onnx.sample {
                    let normal = [onnx.rng.sample(StandardNormal), onnx.rng.sample(StandardNormal)];
                    out.sampled(normal).unwrap_or(out.goal)
                } else {
                    out.goal
                };
                (window_goal(&maps, g.u, g.v), Some(elapsed))
            }
        })
    }
}
