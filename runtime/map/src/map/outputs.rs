//! What the map gives out: the policy's K×K maps, the objects with their stores, and voxel-level views.

use nalgebra::Isometry3;

use super::SemanticMap;
use crate::config::ScoreKind;
use crate::objects::Scores;
use crate::voxels::{BLOCK_VOXELS, EMPTY};

/// The top-down window the policy reads: H and M as K×K row-major `f32`, row r = window min y + r cells, column
/// c = window min x + c cells; plus the agent's yaw. The policy's input plane for H is
/// [`TopDownMaps::policy_disagreement_into`] (H in units of one object's largest score), not H itself.
#[derive(Debug, Clone, PartialEq)]
pub struct TopDownMaps {
    /// Side in cells.
    pub k: usize,
    /// Disagreement map H (the paper's): per cell the sum of the configured score s(u) over the objects with
    /// voxels in the column, unclipped; between 0 and `objects_per_column` × [`TopDownMaps::score_max`].
    pub disagreement: Vec<f32>,
    /// The largest score one object can have for the configured kind ([`score_max`]: ln C for entropy, 1 for
    /// cosine, √2 for Euclidean, C − 1 for count).
    pub score_max: f64,
    /// Explored map: 0.5 × explored fraction of the cell; the agent's cells are 1.
    pub explored: Vec<f32>,
    /// Agent yaw in the world (rotation about z from +x), radians.
    pub agent_yaw_rad: f64,
    /// World x, y of the window's min corner, metres.
    pub window_min_xy_m: [f64; 2],
    /// Cell edge, metres.
    pub cell_m: f64,
}

impl TopDownMaps {
    /// The policy's H plane: H divided by [`TopDownMaps::score_max`], not clipped, so two uncertain objects in a
    /// cell weigh more than one. Equal to the clipped input the shipped policies were trained on wherever that
    /// was below 1; bounded by `objects_per_column` (6 by default), as a column holds at most that many objects.
    pub fn policy_disagreement_into(&self, out: &mut Vec<f32>) {
        let scale = (1.0 / self.score_max) as f32;
        out.clear();
        out.extend(self.disagreement.iter().map(|h| h * scale));
    }

    /// [`TopDownMaps::policy_disagreement_into`], freshly allocated.
    pub fn policy_disagreement(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.disagreement.len());
        self.policy_disagreement_into(&mut out);
        out
    }
}

/// An object as the snapshot and the reconciliation see it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSummary {
    /// Stable id (older objects have smaller ids).
    pub id: u64,
    /// Class index of its voxels.
    pub class: usize,
    /// Voxels.
    pub voxels: u32,
    /// Mean of the voxel centres, world metres.
    pub centroid_m: [f64; 3],
    /// Min corner of the voxels' box, world metres.
    pub bbox_min_m: [f64; 3],
    /// Max corner of the voxels' box, world metres.
    pub bbox_max_m: [f64; 3],
    /// Detections assigned.
    pub observations: u64,
    /// Mean normalised class-score vector (Eq. 3's λ̄_u), background included.
    pub mean_scores: Vec<f64>,
    /// The four disagreement scores.
    pub scores: Scores,
}

/// An object with what reconciliation projects back into the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDetail {
    /// Geometry, store summary and scores.
    pub summary: ObjectSummary,
    /// The stored class-score vectors, `num_classes` floats each (all assigned detections up to
    /// `MapConfig::samples_per_object`, a uniform sample of them beyond).
    pub samples: Vec<f32>,
    /// Voxel keys: voxel (i, j, k) covers `[i, i + 1) × voxel_size_m` in x, likewise y and z.
    pub voxels: Vec<[i32; 3]>,
}

/// The configured score of an object.
pub fn score_of(s: &Scores, kind: ScoreKind) -> f64 {
    match kind {
        ScoreKind::Entropy => s.entropy,
        ScoreKind::Cosine => s.cosine,
        ScoreKind::Euclidean => s.euclidean,
        ScoreKind::Count => s.count,
    }
}

/// Largest value of one object's score of `kind` with `classes` entries per vector: the unit of the policy's H
/// plane ([`TopDownMaps::policy_disagreement_into`]).
pub fn score_max(kind: ScoreKind, classes: usize) -> f64 {
    match kind {
        ScoreKind::Entropy => (classes as f64).ln(),
        ScoreKind::Cosine => 1.0,
        ScoreKind::Euclidean => std::f64::consts::SQRT_2,
        ScoreKind::Count => (classes - 1) as f64,
    }
}

impl SemanticMap {
    /// The policy's K×K maps, freshly allocated.
    pub fn topdown(&self) -> TopDownMaps {
        let k = self.config.topdown.k;
        let mut out = TopDownMaps {
            k,
            disagreement: vec![0.0; k * k],
            score_max: score_max(self.config.score_kind, self.config.num_classes),
            explored: vec![0.0; k * k],
            agent_yaw_rad: 0.0,
            window_min_xy_m: [0.0; 2],
            cell_m: self.columns.cell_m,
        };
        self.topdown_into(&mut out);
        out
    }

    /// Writes the policy's K×K maps into `out` (resized to K×K if needed).
    pub fn topdown_into(&self, out: &mut TopDownMaps) {
        let k = self.config.topdown.k;
        let side = self.columns.side as i64;
        let cell = self.columns.cell_m;
        let centre = if self.config.topdown.window_follows_agent {
            [self.robot_m.x, self.robot_m.y]
        } else {
            self.config.topdown.window_centre_xy_m
        };
        let i0 = ((centre[0] - self.columns.min_xy_m[0]) / cell - k as f64 / 2.0).round() as i64;
        let j0 = ((centre[1] - self.columns.min_xy_m[1]) / cell - k as f64 / 2.0).round() as i64;
        out.k = k;
        out.cell_m = cell;
        out.score_max = score_max(self.config.score_kind, self.config.num_classes);
        out.window_min_xy_m = [
            self.columns.min_xy_m[0] + i0 as f64 * cell,
            self.columns.min_xy_m[1] + j0 as f64 * cell,
        ];
        out.disagreement.clear();
        out.disagreement.resize(k * k, 0.0);
        out.explored.clear();
        out.explored.resize(k * k, 0.0);
        let per_col = (cell / self.explored.cell_m).powi(2) as f32;
        for r in 0..k as i64 {
            let j = j0 + r;
            if j < 0 || j >= side {
                continue;
            }
            for c in 0..k as i64 {
                let i = i0 + c;
                if i < 0 || i >= side {
                    continue;
                }
                let col = (j * side + i) as usize;
                let o = (r as usize) * k + c as usize;
                out.disagreement[o] = self.columns.h[col];
                out.explored[o] = 0.5 * (f32::from(self.columns.explored[col]) / per_col).min(1.0);
            }
        }
        let agent = self
            .agent
            .unwrap_or_else(|| Isometry3::translation(self.robot_m.x, self.robot_m.y, self.robot_m.z));
        let rot = agent.rotation.to_rotation_matrix();
        out.agent_yaw_rad = rot[(1, 0)].atan2(rot[(0, 0)]);
        let ac = ((self.robot_m.x - out.window_min_xy_m[0]) / cell).floor() as i64;
        let ar = ((self.robot_m.y - out.window_min_xy_m[1]) / cell).floor() as i64;
        let rad = self.config.topdown.agent_radius_cells as i64;
        for r in ar - rad..=ar + rad {
            for c in ac - rad..=ac + rad {
                if r >= 0 && c >= 0 && r < k as i64 && c < k as i64 {
                    out.explored[r as usize * k + c as usize] = 1.0;
                }
            }
        }
    }

    /// Every live object with its geometry, store summary and scores (walks each object's voxels).
    pub fn objects(&self) -> Vec<ObjectSummary> {
        let s = self.config.voxel_size_m;
        let mut out = Vec::with_capacity(self.objects.in_use());
        for o in 0..self.objects.capacity() as u32 {
            if !self.objects.is_live(o) {
                continue;
            }
            let (mut lo, mut hi, mut sum) = ([i32::MAX; 3], [i32::MIN; 3], [0.0f64; 3]);
            let head = self.objects.head[o as usize];
            let mut v = head;
            loop {
                let k = self.voxels.voxel_key(v);
                for a in 0..3 {
                    lo[a] = lo[a].min(k[a]);
                    hi[a] = hi[a].max(k[a]);
                    sum[a] += f64::from(k[a]) + 0.5;
                }
                v = self.voxels.next[v as usize];
                if v == head {
                    break;
                }
            }
            let n = f64::from(self.objects.voxel_count[o as usize]);
            let mut mean = vec![0.0; self.config.num_classes];
            self.objects.mean(o, &mut mean);
            out.push(ObjectSummary {
                id: self.objects.id[o as usize],
                class: usize::from(self.objects.class[o as usize]),
                voxels: self.objects.voxel_count[o as usize],
                centroid_m: sum.map(|c| c / n * s),
                bbox_min_m: lo.map(|c| f64::from(c) * s),
                bbox_max_m: hi.map(|c| f64::from(c + 1) * s),
                observations: self.objects.observations[o as usize],
                mean_scores: mean,
                scores: self.objects.scores[o as usize],
            });
        }
        out.sort_by_key(|o| o.id);
        out
    }

    /// Every live object with its summary, stored class-score vectors and voxel keys, by id: what a map
    /// snapshot for reconciliation holds (walks each object's voxels; O(voxels), allocates the output).
    pub fn object_details(&self) -> Vec<ObjectDetail> {
        let voxels = self.object_voxels();
        let mut details: Vec<ObjectDetail> = self
            .objects()
            .into_iter()
            .zip(voxels)
            .map(|(summary, (id, voxels))| {
                debug_assert_eq!(summary.id, id);
                ObjectDetail {
                    summary,
                    samples: Vec::new(),
                    voxels,
                }
            })
            .collect();
        for o in 0..self.objects.capacity() as u32 {
            if !self.objects.is_live(o) {
                continue;
            }
            let id = self.objects.id[o as usize];
            if let Ok(i) = details.binary_search_by_key(&id, |d| d.summary.id) {
                details[i].samples = self.objects.samples_of(o).to_vec();
            }
        }
        details
    }

    /// Voxel keys of every live object, by id (for tests and re-projection).
    pub fn object_voxels(&self) -> Vec<(u64, Vec<[i32; 3]>)> {
        let mut out = Vec::new();
        for o in 0..self.objects.capacity() as u32 {
            if !self.objects.is_live(o) {
                continue;
            }
            let mut keys = Vec::with_capacity(self.objects.voxel_count[o as usize] as usize);
            let head = self.objects.head[o as usize];
            let mut v = head;
            loop {
                keys.push(self.voxels.voxel_key(v));
                v = self.voxels.next[v as usize];
                if v == head {
                    break;
                }
            }
            out.push((self.objects.id[o as usize], keys));
        }
        out.sort_by_key(|(id, _)| *id);
        out
    }

    /// Class and score of an occupied voxel.
    pub fn voxel(&mut self, key: [i32; 3]) -> Option<(usize, f32)> {
        let v = self.voxels.find_voxel(key)? as usize;
        Some((usize::from(self.voxels.class[v]), self.voxels.score[v]))
    }

    /// Every occupied voxel: key, class, score.
    pub fn occupied_voxels(&self) -> Vec<([i32; 3], usize, f32)> {
        let mut out = Vec::new();
        for slot in 0..self.voxels.capacity_blocks() {
            if !self.voxels.block_in_use[slot] {
                continue;
            }
            for v in slot * BLOCK_VOXELS..(slot + 1) * BLOCK_VOXELS {
                if self.voxels.class[v] != EMPTY {
                    out.push((
                        self.voxels.voxel_key(v as u32),
                        usize::from(self.voxels.class[v]),
                        self.voxels.score[v],
                    ));
                }
            }
        }
        out
    }

    /// Keys of the blocks in use.
    pub fn block_keys(&self) -> Vec<[i32; 3]> {
        self.voxels.block_keys()
    }
}
