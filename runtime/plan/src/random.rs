//! The paper's Random baseline: a random reachable free cell, from a seeded generator.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::PlanError;
use crate::grid::{Point2, Pose2};
use crate::planner::Planner;

/// How random goals are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RandomConfig {
    /// Seed of the generator; the same seed and maps give the same goals.
    pub seed: u64,
    /// Goals are drawn among reachable cells at least this far (straight line) from the robot, m; when there
    /// is none, among all reachable cells.
    pub min_distance_m: f64,
}

impl Default for RandomConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            min_distance_m: 1.0,
        }
    }
}

/// A seeded source of random reachable goals.
#[derive(Debug, Clone)]
pub struct RandomGoals {
    config: RandomConfig,
    rng: ChaCha8Rng,
}

impl RandomGoals {
    /// A goal source seeded from `config.seed`.
    pub fn new(config: RandomConfig) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        Self { config, rng }
    }

    /// The centre of a uniformly drawn traversable cell in the robot's component.
    pub fn next_goal(&mut self, planner: &Planner, start: Pose2) -> Result<Point2, PlanError> {
        let (start_cell, _) = planner.start_cell(start.position())?;
        let g = planner.geometry();
        let labels = planner.labels();
        let label = labels[g.index(start_cell)];
        let reachable: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == label).collect();
        let far: Vec<usize> = reachable
            .iter()
            .copied()
            .filter(|&i| {
                g.center_of(g.cell_of_index(i)).distance_m(start.position()) >= self.config.min_distance_m
            })
            .collect();
        let pool = if far.is_empty() { &reachable } else { &far };
        // The start's own cell is always in `reachable`, so the pool is never empty.
        let i = pool[self.rng.random_range(0..pool.len())];
        Ok(g.center_of(g.cell_of_index(i)))
    }
}
