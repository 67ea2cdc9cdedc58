//! Which scene object a map object is on: the one truth check that `lookaround demo`'s summary, the gym's
//! evaluation report and the policy comparison (`models/lookaround_models/eval_policies.py`, which reads
//! that report) share.
//!
//! The rule: a voxel of the map lies on a scene object when its centre is within [`ON_OBJECT_MARGIN_M`]
//! of one of the object's parts (its footprint grown by the margin, between its part's bottom and top
//! grown by the margin); the nearest part wins when several qualify. A map object lies on the scene object
//! most of its voxels lie on (ties go to a scene object rather than to none). Voxels are taken from the map
//! frame (odometry) to the world with the simulator's `world_from_odom`, so odometry drift does not count
//! against the map.
//!
//! Why voxels rather than an object's centroid: a centroid near a box says nothing of an object that
//! spreads over two pieces of furniture, or of one that sits on the floor beside its box; the voxels do.

use lookaround_map::ObjectSummary;
use lookaround_sim::{ObjectKind, Scene};
use serde::Serialize;

/// How far outside a part of a scene object a voxel centre may lie and still count as on it, metres (twice
/// the map's 5 cm voxel: depth lands on the surface, and the voxel's centre is up to half a voxel beyond
/// it, plus the depth noise of the simulated camera).
pub const ON_OBJECT_MARGIN_M: f64 = 0.10;

/// The scene object a world point lies on (within [`ON_OBJECT_MARGIN_M`] of one of its parts; the nearest
/// when several are): its index in `scene.objects`.
pub fn scene_object_at(scene: &Scene, p: [f64; 3]) -> Option<usize> {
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

/// Where one map object lies, by the rule above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    /// The scene object (index into `scene.objects`) most of its voxels lie on; `None`: on no object.
    pub on: Option<usize>,
    /// Its voxels.
    pub voxels: u64,
    /// Its voxels that lie on a scene target of the map object's class.
    pub voxels_right: u64,
}

/// Every map object's [`Placement`], in the order of `objects`. `voxels` is the map's
/// `object_voxels()` (same order), keys of `voxel_m` cubes in the map frame.
pub fn place_objects(
    scene: &Scene,
    objects: &[ObjectSummary],
    voxels: &[(u64, Vec<[i32; 3]>)],
    voxel_m: f64,
    world_from_odom: &nalgebra::Isometry3<f64>,
) -> Vec<Placement> {
    let n = scene.objects.len();
    let class_of = |i: usize| scene.objects[i].kind.class().map(|c| c.id());
    // votes[i] for scene object i, votes[n] for no object
    let mut votes = vec![0u32; n + 1];
    objects
        .iter()
        .zip(voxels)
        .map(|(o, (id, keys))| {
            debug_assert_eq!(o.id, *id);
            votes.iter_mut().for_each(|v| *v = 0);
            let mut voxels_right = 0;
            for k in keys {
                let p_odom = nalgebra::Point3::new(
                    (f64::from(k[0]) + 0.5) * voxel_m,
                    (f64::from(k[1]) + 0.5) * voxel_m,
                    (f64::from(k[2]) + 0.5) * voxel_m,
                );
                let p = world_from_odom * p_odom;
                let on = scene_object_at(scene, [p.x, p.y, p.z]);
                votes[on.unwrap_or(n)] += 1;
                if on.and_then(class_of) == Some(o.class) {
                    voxels_right += 1;
                }
            }
            // The first of the most voted (no object last, so a tie goes to a scene object).
            let most = votes.iter().copied().max().unwrap_or(0);
            let on = votes.iter().position(|&v| v == most).unwrap_or(n);
            Placement {
                on: (on < n).then_some(on),
                voxels: keys.len() as u64,
                voxels_right,
            }
        })
        .collect()
}

/// The pseudo-labels of the map's max rule against the scene's truth. Every voxel of a map object carries
/// the object's class; it is right when it lies on a scene target of that class (on a distractor or on no
/// object it is wrong: the true label there is background). A map object is right when the scene object it
/// lies on is a target of its class.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct PseudoLabels {
    /// Map objects.
    pub objects: usize,
    /// Map objects on a scene target of their class.
    pub objects_right: usize,
    /// Map objects on a distractor (no target class).
    pub objects_on_distractor: usize,
    /// Map objects on no scene object.
    pub objects_on_nothing: usize,
    /// Voxels of all map objects.
    pub voxels: u64,
    /// Voxels on a scene target of their object's class.
    pub voxels_right: u64,
    /// Scene targets in the scene.
    pub targets_present: usize,
    /// Scene targets some map object lies on (whatever its class).
    pub targets_seen: usize,
    /// Scene targets some map object of their class lies on.
    pub targets_found: usize,
    /// Distractors some map object lies on.
    pub distractors_seen: usize,
}

impl PseudoLabels {
    /// The counts over `objects` placed by [`place_objects`].
    pub fn check(scene: &Scene, objects: &[ObjectSummary], placements: &[Placement]) -> Self {
        let n = scene.objects.len();
        let class_of = |i: usize| scene.objects[i].kind.class().map(|c| c.id());
        let is_target = |i: &usize| matches!(scene.objects[*i].kind, ObjectKind::Target(_));
        let (mut seen, mut found) = (vec![false; n], vec![false; n]);
        let mut r = Self {
            objects: objects.len(),
            ..Self::default()
        };
        for (o, p) in objects.iter().zip(placements) {
            r.voxels += p.voxels;
            r.voxels_right += p.voxels_right;
            let Some(on) = p.on else {
                r.objects_on_nothing += 1;
                continue;
            };
            seen[on] = true;
            match class_of(on) {
                Some(c) if c == o.class => {
                    r.objects_right += 1;
                    found[on] = true;
                }
                Some(_) => {}
                None => r.objects_on_distractor += 1,
            }
        }
        r.targets_present = (0..n).filter(is_target).count();
        r.targets_seen = (0..n).filter(|i| seen[*i] && is_target(i)).count();
        r.targets_found = (0..n).filter(|i| found[*i]).count();
        r.distractors_seen = (0..n).filter(|i| seen[*i] && !is_target(i)).count();
        r
    }

    /// Map objects that do not lie on a scene target of their class (on another class's target, on a
    /// distractor or on nothing).
    pub fn objects_wrong(&self) -> usize {
        self.objects - self.objects_right
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;

    /// A map object over `voxels` (keys at 5 cm) of `class`.
    fn summary(id: u64, class: usize, voxels: usize) -> ObjectSummary {
        ObjectSummary {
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

    #[test]
    fn pseudo_labels_are_right_on_a_target_of_their_class_and_wrong_elsewhere() {
        let scene = Scene::generate(1_100_000, &lookaround_sim::SceneConfig::default()).unwrap();
        let target = scene
            .objects
            .iter()
            .find(|o| o.kind.class().is_some() && o.size_m[0].min(o.size_m[1]) > 0.3)
            .unwrap();
        let class = target.kind.class().unwrap().id();
        // A 3×3 patch of 5 cm voxel keys on the top of the target at its centre.
        let k = |v: f64| (v / 0.05).floor() as i32;
        let (cx, cy) = (target.pose.x_m, target.pose.y_m);
        let top = target
            .parts
            .iter()
            .filter(|p| p.prism.footprint.contains([cx, cy]))
            .map(|p| p.prism.z1_m)
            .fold(0.0, f64::max)
            - 0.01;
        let on_target: Vec<[i32; 3]> = (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| [k(cx) + dx, k(cy) + dy, k(top)]))
            .collect();
        // The same voxels lifted 1 m above anything in the scene: on no object.
        let in_the_air: Vec<[i32; 3]> = on_target.iter().map(|k| [k[0], k[1], k[2] + 60]).collect();
        let objects = [
            summary(1, class, 9),
            summary(2, (class + 1) % 6, 9),
            summary(3, class, 9),
        ];
        let voxels = [(1, on_target.clone()), (2, on_target.clone()), (3, in_the_air)];
        let placed = place_objects(&scene, &objects, &voxels, 0.05, &nalgebra::Isometry3::identity());
        let index = scene.objects.iter().position(|o| std::ptr::eq(o, target));
        assert_eq!(placed[0].on, index);
        assert_eq!(placed[2].on, None);
        let r = PseudoLabels::check(&scene, &objects, &placed);
        assert_eq!(r.objects, 3);
        assert_eq!(r.objects_right, 1, "{r:?}");
        assert_eq!(r.objects_wrong(), 2, "{r:?}");
        assert_eq!(r.objects_on_nothing, 1, "{r:?}");
        assert_eq!(r.voxels, 27);
        assert_eq!(r.voxels_right, 9, "{r:?}");
        assert_eq!((r.targets_seen, r.targets_found), (1, 1), "{r:?}");
        let targets = scene.objects.iter().filter(|o| o.kind.class().is_some()).count();
        assert_eq!(r.targets_present, targets);
    }
}
