//! The reward signals of every exploration policy of the paper, as increments between two policy decisions.

use super::SemanticMap;
use super::outputs::score_of;

/// Reward signals between two policy decisions (see [`SemanticMap::rewards_since`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Rewards {
    /// Look Around: increase of the total disagreement (sum of the configured score over all objects).
    pub look_around: f64,
    /// SEAL: increase of the number of voxels in objects whose largest mean foreground score exceeds the
    /// confidence threshold.
    pub seal: f64,
    /// Semantic Curiosity: new top-down columns to which more than one class has been projected.
    pub semantic_curiosity: f64,
    /// Informative Trajectories: sum over used detections of KL(detection || matched object's mean, before the
    /// update) plus `torn_weight` × (1 − margin) for matched objects torn between two classes.
    pub informative_trajectories: f64,
    /// Coverage: newly explored area, m².
    pub coverage_m2: f64,
}

/// The cumulative quantities a reward interval starts from.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RewardMark {
    total_disagreement: f64,
    seal_voxels: u64,
    multi_class_columns: u64,
    informative: f64,
    explored_cells: u64,
}

impl SemanticMap {
    /// Informative Trajectories term of the current detection against its matched object, before the update.
    pub(super) fn informative_term(&mut self) {
        let Some(&(obj, _)) = self.tally.iter().max_by_key(|(_, n)| *n) else {
            return;
        };
        if !self.objects.is_live(obj) || self.objects.observations[obj as usize] == 0 {
            return;
        }
        self.objects.mean(obj, &mut self.mean);
        const EPS: f64 = 1e-6;
        let kl: f64 = self
            .vector
            .iter()
            .zip(&self.mean)
            .filter(|(p, _)| **p > 0.0)
            .map(|(p, q)| {
                let p = f64::from(*p);
                p * ((p + EPS) / (q + EPS)).ln()
            })
            .sum();
        let (first, second) = top_two(&self.mean, self.config.background_class);
        let margin = first - second;
        let torn = if margin < self.config.rewards.torn_margin {
            self.config.rewards.torn_weight * (1.0 - margin)
        } else {
            0.0
        };
        self.informative += kl.max(0.0) + torn;
    }

    /// Starts a reward interval (call at each policy decision).
    pub fn reward_mark(&self) -> RewardMark {
        RewardMark {
            total_disagreement: self.total_disagreement(),
            seal_voxels: self.seal_voxels(),
            multi_class_columns: self.columns.multi_class,
            informative: self.informative,
            explored_cells: self.explored.known,
        }
    }

    /// Rewards of every policy since `mark`.
    pub fn rewards_since(&self, mark: &RewardMark) -> Rewards {
        let cell_m2 = self.explored.cell_m * self.explored.cell_m;
        Rewards {
            look_around: self.total_disagreement() - mark.total_disagreement,
            seal: self.seal_voxels() as f64 - mark.seal_voxels as f64,
            semantic_curiosity: self.columns.multi_class as f64 - mark.multi_class_columns as f64,
            informative_trajectories: self.informative - mark.informative,
            coverage_m2: (self.explored.known as f64 - mark.explored_cells as f64) * cell_m2,
        }
    }

    /// Sum of the configured score over all live objects.
    pub fn total_disagreement(&self) -> f64 {
        let kind = self.config.score_kind;
        (0..self.objects.capacity() as u32)
            .filter(|o| self.objects.is_live(*o))
            .map(|o| score_of(&self.objects.scores[o as usize], kind))
            .sum()
    }

    /// Voxels in objects whose largest mean foreground score exceeds the SEAL threshold.
    pub fn seal_voxels(&self) -> u64 {
        let mut mean = vec![0.0; self.config.num_classes];
        let bg = self.config.background_class;
        (0..self.objects.capacity() as u32)
            .filter(|o| self.objects.is_live(*o))
            .filter(|o| {
                self.objects.mean(*o, &mut mean);
                top_two(&mean, bg).0 > self.config.rewards.seal_confidence
            })
            .map(|o| u64::from(self.objects.voxel_count[o as usize]))
            .sum()
    }
}

/// The two largest entries among the foreground classes.
fn top_two(p: &[f64], background: usize) -> (f64, f64) {
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for (c, v) in p.iter().enumerate() {
        if c == background {
            continue;
        }
        if *v > a {
            b = a;
            a = *v;
        } else if *v > b {
            b = *v;
        }
    }
    (a, b)
}
