//! Which objects of a map snapshot become labels, before anything is projected.
//!
//! Three rules, each a `[reconcile]` key that can be turned off (then the snapshot's objects are used as
//! the map holds them, the paper's rule), each chosen on a domain-B validation session with the learned
//! detector (`runtime/reconcile/README.md`, "Choosing the object rules"):
//!
//! 1. **Floor out** (`floor_max_z_m`): voxels whose centre is below it are floor a detection's mask bled
//!    onto; a learned detector's masks at 320×240 spill onto the floor at an object's foot, and those
//!    voxels, seen from everywhere, painted floor as the object in every frame.
//! 2. **Touching objects merged** (`merge_touching`): objects whose remaining voxels touch (one of the 26
//!    neighbours) are one object: the map splits an object whose partial views did not overlap into
//!    fragments with their own, often different, classes. The merged object's λ̄ is the mean of its parts'
//!    weighted by their observations (so still the mean softmax over all its views), its class the
//!    largest class entry of that λ̄ (the map's max rule), its id that of its most observed part.
//! 3. **Too small or too rarely seen** (`min_voxels`, `min_observations`): not labels in any frame; they
//!    keep their voxels, so their pixels stay unlabelled rather than going to a neighbour.

use std::collections::HashMap;

use lcm_types::lookaround::ObjectSnapshot;
use lookaround_map::NEIGHBOURS;

use crate::config::ReconcileConfig;

/// Whether an object gives labels, and why not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Label {
    /// It does.
    Yes,
    /// Under `min_voxels` once the floor's voxels are left out.
    FewVoxels,
    /// Fused from fewer than `min_observations` detections.
    FewViews,
}

/// One object as reconciliation uses it (a snapshot object, or several merged).
#[derive(Debug, Clone)]
pub struct LabelObject {
    /// Object id `u` (stable across the session's frames).
    pub id: i64,
    /// Hard class ȳ_u.
    pub class_id: i16,
    /// λ̄_u, `class_names` order, background last.
    pub mean_class_scores: Vec<f32>,
    /// Detections fused into it.
    pub observations: u64,
    /// Voxel keys (floor left out).
    pub voxels: Vec<[i32; 3]>,
    /// Whether it gives labels.
    pub label: Label,
}

/// The label objects of one snapshot and what the rules did.
#[derive(Debug, Clone, Default)]
pub struct LabelObjects {
    /// The objects, in snapshot order of their first part.
    pub objects: Vec<LabelObject>,
    /// Voxels left out as floor.
    pub floor_voxels: usize,
    /// Snapshot objects merged into another.
    pub merged: usize,
}

fn find(parent: &mut [usize], mut a: usize) -> usize {
    while parent[a] != a {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    a
}

/// Applies the rules of `cfg` to `objects` (voxel edge `voxel_m`; class index `background` is never a
/// hard class).
pub fn label_objects(
    objects: &[&ObjectSnapshot],
    voxel_m: f64,
    background: usize,
    cfg: &ReconcileConfig,
) -> LabelObjects {
    let mut floor_voxels = 0usize;
    let kept: Vec<Vec<[i32; 3]>> = objects
        .iter()
        .map(|o| {
            let above: Vec<[i32; 3]> = o
                .voxels
                .iter()
                .filter(|k| (f64::from(k[2]) + 0.5) * voxel_m >= cfg.floor_max_z_m)
                .copied()
                .collect();
            floor_voxels += o.voxels.len() - above.len();
            above
        })
        .collect();

    // Union-find over objects whose voxels touch.
    let mut parent: Vec<usize> = (0..objects.len()).collect();
    if cfg.merge_touching {
        let owner: HashMap<[i32; 3], usize> = kept
            .iter()
            .enumerate()
            .flat_map(|(i, v)| v.iter().map(move |k| (*k, i)))
            .collect();
        for (i, voxels) in kept.iter().enumerate() {
            for k in voxels {
                for d in NEIGHBOURS {
                    let n = [k[0] + d[0], k[1] + d[1], k[2] + d[2]];
                    if let Some(&j) = owner.get(&n)
                        && j != i
                    {
                        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                        if a != b {
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                }
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut group_of: HashMap<usize, usize> = HashMap::new();
    for i in 0..objects.len() {
        let root = find(&mut parent, i);
        let g = *group_of.entry(root).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(i);
    }

    let mut merged = 0usize;
    let out = groups
        .into_iter()
        .filter_map(|members| {
            let voxels: Vec<[i32; 3]> = members.iter().flat_map(|&i| kept[i].iter().copied()).collect();
            if voxels.is_empty() {
                return None;
            }
            merged += members.len() - 1;
            let obs = |i: usize| u64::try_from(objects[i].num_observations).unwrap_or(0);
            let observations: u64 = members.iter().map(|&i| obs(i)).sum();
            let head = *members
                .iter()
                .max_by_key(|&&i| (obs(i), std::cmp::Reverse(objects[i].id)))
                .expect("a group has a member");
            let (id, class_id, mean_class_scores) = if members.len() == 1 {
                let o = objects[head];
                (o.id, o.class_id, o.mean_class_scores.clone())
            } else {
                let n = objects[head].mean_class_scores.len();
                let weight = |i: usize| obs(i).max(1) as f64;
                let total: f64 = members.iter().map(|&i| weight(i)).sum();
                let mean: Vec<f32> = (0..n)
                    .map(|c| {
                        let s: f64 = members
                            .iter()
                            .map(|&i| weight(i) * f64::from(objects[i].mean_class_scores[c]))
                            .sum();
                        (s / total) as f32
                    })
                    .collect();
                let class = (0..n)
                    .filter(|c| *c != background)
                    .max_by(|a, b| mean[*a].total_cmp(&mean[*b]))
                    .unwrap_or(0);
                (objects[head].id, class as i16, mean)
            };
            let label = if voxels.len() < cfg.min_voxels {
                Label::FewVoxels
            } else if observations < cfg.min_observations {
                Label::FewViews
            } else {
                Label::Yes
            };
            Some(LabelObject {
                id,
                class_id,
                mean_class_scores,
                observations,
                voxels,
                label,
            })
        })
        .collect();
    LabelObjects {
        objects: out,
        floor_voxels,
        merged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(
        id: i64,
        class: i16,
        observations: i64,
        scores: [f32; 3],
        voxels: &[[i32; 3]],
    ) -> ObjectSnapshot {
        ObjectSnapshot {
            id,
            class_id: class,
            num_scores: 2,
            num_observations: observations,
            mean_class_scores: scores.to_vec(),
            num_samples: 0,
            sampled_class_scores: Vec::new(),
            entropy: 0.0,
            cosine: 0.0,
            euclidean: 0.0,
            count: 0.0,
            num_voxels: voxels.len() as i32,
            voxels: voxels.to_vec(),
        }
    }

    #[test]
    fn floor_out_touching_merged_small_and_rare_not_labels() {
        // Voxel edge 0.1 m: z index 0 is centred at 0.05 m (floor), 1 at 0.15 m.
        let a = object(1, 0, 3, [0.6, 0.2, 0.2], &[[0, 0, 1], [0, 0, 0]]);
        let b = object(2, 1, 1, [0.1, 0.7, 0.2], &[[1, 1, 2]]); // touches a diagonally
        let c = object(3, 1, 9, [0.1, 0.8, 0.1], &[[5, 5, 1], [5, 5, 2]]);
        let floor_only = object(4, 0, 5, [0.9, 0.0, 0.1], &[[9, 9, 0]]);
        let objects = [&a, &b, &c, &floor_only];
        let cfg = ReconcileConfig {
            floor_max_z_m: 0.1,
            merge_touching: true,
            min_voxels: 2,
            min_observations: 10,
            ..ReconcileConfig::default()
        };
        let out = label_objects(&objects, 0.1, 2, &cfg);
        assert_eq!(out.floor_voxels, 2);
        assert_eq!(out.merged, 1);
        assert_eq!(out.objects.len(), 2, "the floor-only object is gone");
        let ab = &out.objects[0];
        assert_eq!(ab.id, 1, "the most observed part names the merge");
        assert_eq!(ab.observations, 4);
        assert_eq!(ab.voxels.len(), 2);
        // (3 * [0.6, 0.2, 0.2] + 1 * [0.1, 0.7, 0.2]) / 4
        let want = [0.475f32, 0.325, 0.2];
        for (got, want) in ab.mean_class_scores.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{:?}", ab.mean_class_scores);
        }
        assert_eq!(ab.class_id, 0);
        assert_eq!(ab.label, Label::FewViews, "4 observations < 10");
        assert_eq!(out.objects[1].label, Label::FewViews);
        let strict = label_objects(
            &objects,
            0.1,
            2,
            &ReconcileConfig {
                min_voxels: 3,
                ..cfg.clone()
            },
        );
        assert!(strict.objects.iter().all(|o| o.label == Label::FewVoxels));
        let paper = ReconcileConfig {
            floor_max_z_m: -100.0,
            merge_touching: false,
            min_voxels: 1,
            min_observations: 1,
            ..ReconcileConfig::default()
        };
        let out = label_objects(&objects, 0.1, 2, &paper);
        assert_eq!(out.objects.len(), 4);
        assert!(out.objects.iter().all(|o| o.label == Label::Yes));
        assert_eq!((out.floor_voxels, out.merged), (0, 0));
        assert_eq!(out.objects[1].mean_class_scores, b.mean_class_scores);
    }
}
