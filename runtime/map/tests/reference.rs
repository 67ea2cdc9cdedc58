//! Property tests of the map against plain reference implementations on small random scenes: a dense grid with
//! the max rule, a brute-force 26-connected flood fill, direct score formulas, the byte budget and eviction order.

#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::collections::{BTreeSet, HashMap, HashSet};

use lookaround_map::{
    ExploredConfig, MapConfig, PointDetection, ScoreKind, SemanticMap, TopDownConfig, cosine_distance,
    entropy, euclidean_distance,
};
use nalgebra::{Isometry3, Vector3};
use proptest::prelude::*;

const VOXEL: f64 = 0.05;
const BG: usize = 6;

fn small_config() -> MapConfig {
    MapConfig {
        max_image_pixels: 64 * 48,
        max_objects: 2048,
        max_detections: 32,
        budget_bytes: 8 << 20,
        topdown: TopDownConfig {
            k: 16,
            window_size_m: 3.2,
            extent_m: 6.4,
            ..TopDownConfig::default()
        },
        explored: ExploredConfig {
            cell_m: 0.1,
            ..ExploredConfig::default()
        },
        ..MapConfig::default()
    }
}

fn centre(k: [i32; 3]) -> [f64; 3] {
    k.map(|c| (f64::from(c) + 0.5) * VOXEL)
}

/// One random detection: a class vector and a set of voxel keys.
#[derive(Debug, Clone)]
struct Det {
    scores: Vec<f32>,
    keys: Vec<[i32; 3]>,
}

fn normalised(raw: &[f32]) -> Vec<f32> {
    let s: f32 = raw.iter().sum();
    raw.iter().map(|v| v / s).collect()
}

fn hard_class(v: &[f32]) -> usize {
    (0..v.len())
        .filter(|c| *c != BG)
        .fold(0, |b, c| if v[c] > v[b] { c } else { b })
}

/// Clusters of voxels in a 12³ box, so components touch, merge and split.
fn det_strategy() -> impl Strategy<Value = Det> {
    let vector = prop::collection::vec(0.01f32..1.0, 7);
    let boxes = prop::collection::vec(
        ((0i32..10, 0i32..10, 0i32..10), (1i32..4, 1i32..4, 1i32..3)),
        1..3,
    );
    (vector, boxes).prop_map(|(raw, boxes)| {
        let mut keys = Vec::new();
        for ((x, y, z), (dx, dy, dz)) in boxes {
            for i in 0..dx {
                for j in 0..dy {
                    for k in 0..dz {
                        keys.push([x + i, y + j, z + k]);
                    }
                }
            }
        }
        Det { scores: raw, keys }
    })
}

fn fuse_all(map: &mut SemanticMap, frames: &[Vec<Det>]) {
    for frame in frames {
        let points: Vec<Vec<[f64; 3]>> = frame
            .iter()
            .map(|d| d.keys.iter().map(|k| centre(*k)).collect())
            .collect();
        let dets: Vec<PointDetection<'_>> = frame
            .iter()
            .zip(&points)
            .map(|(d, p)| PointDetection {
                score: 0.9,
                class_scores: &d.scores,
                points_world_m: p,
            })
            .collect();
        map.fuse_points(&dets).unwrap();
    }
}

/// Dense reference: every hit counts, the larger score wins, ties keep the first.
fn reference_grid(frames: &[Vec<Det>]) -> HashMap<[i32; 3], (usize, f32)> {
    let mut grid: HashMap<[i32; 3], (usize, f32)> = HashMap::new();
    for d in frames.iter().flatten() {
        let v = normalised(&d.scores);
        let c = hard_class(&v);
        for k in &d.keys {
            let e = grid.entry(*k).or_insert((c, v[c]));
            if v[c] > e.1 {
                *e = (c, v[c]);
            }
        }
    }
    grid
}

/// Brute-force 26-connected components of equal class.
fn reference_components(grid: &HashMap<[i32; 3], (usize, f32)>) -> BTreeSet<BTreeSet<[i32; 3]>> {
    let mut seen = HashSet::new();
    let mut out = BTreeSet::new();
    for (&start, &(class, _)) in grid {
        if !seen.insert(start) {
            continue;
        }
        let mut comp = BTreeSet::from([start]);
        let mut stack = vec![start];
        while let Some(k) = stack.pop() {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let n = [k[0] + dx, k[1] + dy, k[2] + dz];
                        if grid.get(&n).is_some_and(|(c, _)| *c == class) && seen.insert(n) {
                            comp.insert(n);
                            stack.push(n);
                        }
                    }
                }
            }
        }
        out.insert(comp);
    }
    out
}

fn map_components(map: &SemanticMap) -> BTreeSet<BTreeSet<[i32; 3]>> {
    map.object_voxels()
        .into_iter()
        .map(|(_, keys)| keys.into_iter().collect())
        .collect()
}

proptest! {
    // Fixed seed and no regression file: every run checks the same 64 scenes per property.
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x10c4_a20d),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn max_rule_equals_dense_grid(frames in prop::collection::vec(prop::collection::vec(det_strategy(), 1..4), 1..6)) {
        let mut map = SemanticMap::new(small_config()).unwrap();
        fuse_all(&mut map, &frames);
        let reference = reference_grid(&frames);
        let got: HashMap<[i32; 3], (usize, f32)> = map.occupied_voxels().into_iter().map(|(k, c, s)| (k, (c, s))).collect();
        prop_assert_eq!(got, reference);
    }

    #[test]
    fn incremental_labels_equal_brute_force_flood_fill(
        frames in prop::collection::vec(prop::collection::vec(det_strategy(), 1..4), 1..8),
    ) {
        let mut map = SemanticMap::new(small_config()).unwrap();
        fuse_all(&mut map, &frames);
        let grid = reference_grid(&frames);
        prop_assert_eq!(map_components(&map), reference_components(&grid));
        // Every object carries one class, that of its voxels.
        for o in map.objects() {
            let keys: Vec<_> = map.object_voxels().into_iter().find(|(id, _)| *id == o.id).unwrap().1;
            prop_assert!(keys.iter().all(|k| grid[k].0 == o.class));
        }
    }

    #[test]
    fn labels_stay_exact_under_eviction(
        frames in prop::collection::vec(prop::collection::vec(det_strategy(), 1..4), 4..12),
        shift in prop::collection::vec((0i32..6, 0i32..6), 12),
    ) {
        // A budget of 16 blocks and scenes spread over many, so blocks are evicted while objects span them.
        let mut cfg = small_config();
        cfg.max_objects = 256;
        let probe = SemanticMap::new(MapConfig { budget_bytes: 64 << 20, ..cfg.clone() }).unwrap();
        let fixed = probe.stats().fixed_bytes;
        cfg.budget_bytes = fixed + 16 * lookaround_map::BLOCK_BYTES;
        let mut map = SemanticMap::new(cfg).unwrap();
        let frames: Vec<Vec<Det>> = frames
            .into_iter()
            .zip(&shift)
            .map(|(f, s)| f.into_iter().map(|mut d| { for k in &mut d.keys { k[0] += 16 * s.0; k[1] += 16 * s.1; } d }).collect())
            .collect();
        fuse_all(&mut map, &frames);
        let got: HashMap<[i32; 3], (usize, f32)> = map.occupied_voxels().into_iter().map(|(k, c, s)| (k, (c, s))).collect();
        let full = reference_grid(&frames);
        if map.stats().evicted_blocks == 0 {
            prop_assert_eq!(&got, &full);
        }
        // Whatever survived eviction holds one of the predictions that hit it, never more than the max over all.
        let mut hits: HashMap<[i32; 3], Vec<(usize, f32)>> = HashMap::new();
        for d in frames.iter().flatten() {
            let v = normalised(&d.scores);
            let c = hard_class(&v);
            for k in &d.keys {
                hits.entry(*k).or_default().push((c, v[c]));
            }
        }
        for (k, (c, s)) in &got {
            prop_assert!(hits[k].contains(&(*c, *s)));
            prop_assert!(*s <= full[k].1);
        }
        // The labels are exact on what the map holds, after every eviction and re-label.
        prop_assert_eq!(map_components(&map), reference_components(&got));
        prop_assert!(map.reserved_bytes() <= map.config().budget_bytes);
    }

    #[test]
    fn budget_is_never_exceeded_and_nothing_grows(
        budget_blocks in 16usize..64,
        frames in prop::collection::vec(prop::collection::vec(det_strategy(), 1..3), 1..12),
    ) {
        let mut cfg = small_config();
        let probe = SemanticMap::new(MapConfig { budget_bytes: 64 << 20, ..cfg.clone() }).unwrap();
        let fixed = probe.stats().fixed_bytes;
        cfg.budget_bytes = fixed + budget_blocks * lookaround_map::BLOCK_BYTES + 1000;
        let mut map = SemanticMap::new(cfg).unwrap();
        let reserved = map.reserved_bytes();
        prop_assert!(reserved <= map.config().budget_bytes);
        for (i, f) in frames.iter().enumerate() {
            let moved: Vec<Det> = f.iter().cloned().map(|mut d| { for k in &mut d.keys { k[1] += 16 * i as i32; } d }).collect();
            fuse_all(&mut map, &[moved]);
            let s = map.stats();
            prop_assert!(s.blocks_in_use <= s.block_capacity);
            prop_assert_eq!(map.reserved_bytes(), reserved);
        }
    }

    #[test]
    fn eviction_removes_farthest_blocks_first(
        blocks in prop::collection::btree_set((-20i32..20, -20i32..20), 40..80),
        robot in (-2.0f64..2.0, -2.0f64..2.0),
    ) {
        let mut cfg = small_config();
        cfg.evict_fraction = 1e-6; // one block per eviction
        let probe = SemanticMap::new(MapConfig { budget_bytes: 64 << 20, ..cfg.clone() }).unwrap();
        let fixed = probe.stats().fixed_bytes;
        cfg.budget_bytes = fixed + 24 * lookaround_map::BLOCK_BYTES;
        let mut map = SemanticMap::new(cfg).unwrap();
        map.update_pose(Isometry3::translation(robot.0, robot.1, 0.0)).unwrap();
        let block_m = 8.0 * VOXEL;
        let band = |b: [i32; 3]| {
            let c = Vector3::new(f64::from(b[0]) + 0.5, f64::from(b[1]) + 0.5, f64::from(b[2]) + 0.5) * block_m;
            ((c - Vector3::new(robot.0, robot.1, 0.0)).norm() / block_m).floor() as u32
        };
        let scores = [0.9f32, 0.02, 0.02, 0.02, 0.02, 0.01, 0.01];
        let mut evictions = 0;
        for (bx, by) in blocks {
            let before: HashSet<[i32; 3]> = map.block_keys().into_iter().collect();
            let p = [[(f64::from(bx) * 8.0 + 3.5) * VOXEL, (f64::from(by) * 8.0 + 3.5) * VOXEL, 3.5 * VOXEL]];
            map.fuse_points(&[PointDetection { score: 0.9, class_scores: &scores, points_world_m: &p }]).unwrap();
            let after: HashSet<[i32; 3]> = map.block_keys().into_iter().collect();
            let evicted: Vec<_> = before.difference(&after).copied().collect();
            if evicted.is_empty() {
                continue;
            }
            evictions += 1;
            let min_evicted = evicted.iter().map(|b| band(*b)).min().unwrap();
            let max_kept = before.intersection(&after).map(|b| band(*b)).max().unwrap();
            prop_assert!(min_evicted >= max_kept, "evicted band {} while keeping band {}", min_evicted, max_kept);
        }
        prop_assert!(evictions > 0);
        prop_assert!(map.stats().evicted_blocks >= evictions);
    }

    #[test]
    fn ids_are_stable_growing_keeps_and_merging_keeps_the_oldest(
        frames in prop::collection::vec(prop::collection::vec(det_strategy(), 1..3), 1..10),
    ) {
        // One class and one score: objects only grow and merge.
        let mut map = SemanticMap::new(small_config()).unwrap();
        let mut previous: Vec<(u64, HashSet<[i32; 3]>)> = Vec::new();
        let mut max_id = 0;
        for frame in &frames {
            let same: Vec<Det> = frame.iter().map(|d| Det { scores: COUCH.to_vec(), keys: d.keys.clone() }).collect();
            fuse_all(&mut map, &[same]);
            let now: Vec<(u64, HashSet<[i32; 3]>)> =
                map.object_voxels().into_iter().map(|(id, keys)| (id, keys.into_iter().collect())).collect();
            for (id, voxels) in &now {
                let ancestors: Vec<u64> = previous.iter().filter(|(_, v)| !v.is_disjoint(voxels)).map(|(i, _)| *i).collect();
                match ancestors.iter().min() {
                    Some(oldest) => prop_assert_eq!(id, oldest, "an object keeps the oldest id of what it grew from"),
                    None => prop_assert!(*id > max_id, "a new object gets a new id"),
                }
            }
            max_id = now.iter().map(|(i, _)| *i).max().unwrap_or(max_id).max(max_id);
            previous = now;
        }
    }

    #[test]
    fn dirty_column_h_equals_a_full_recomputation(
        frames in prop::collection::vec(prop::collection::vec(det_strategy(), 1..4), 1..8),
        kind in prop::sample::select(vec![ScoreKind::Entropy, ScoreKind::Cosine, ScoreKind::Euclidean, ScoreKind::Count]),
    ) {
        let mut cfg = small_config();
        cfg.score_kind = kind;
        cfg.topdown.objects_per_column = 64; // no column overflows in these scenes (checked below)
        let mut map = SemanticMap::new(cfg).unwrap();
        for f in &frames {
            fuse_all(&mut map, std::slice::from_ref(f));
            prop_assert_eq!(map.stats().column_overflow, 0);
            // Reference: per column, the sum of the scores of the objects with a voxel centre in it.
            let td = map.topdown();
            let (k, cell, min) = (td.k, td.cell_m, td.window_min_xy_m);
            let objects = map.objects();
            let mut h = vec![0.0f64; k * k];
            for (id, keys) in map.object_voxels() {
                let o = objects.iter().find(|o| o.id == id).unwrap();
                let cells: HashSet<usize> = keys
                    .iter()
                    .map(|key| {
                        let [x, y, _] = centre(*key);
                        let (c, r) = (((x - min[0]) / cell).floor() as usize, ((y - min[1]) / cell).floor() as usize);
                        r * k + c
                    })
                    .collect();
                for c in cells {
                    h[c] += lookaround_map::score_of(&o.scores, kind);
                }
            }
            // H is the sum itself; the policy's plane is H in units of one object's largest score, unclipped.
            let scale = lookaround_map::score_max(kind, 7);
            let policy = td.policy_disagreement();
            for ((got, want), plane) in td.disagreement.iter().zip(&h).zip(&policy) {
                prop_assert!((f64::from(*got) - want).abs() < 1e-5, "{} vs {}", got, want);
                prop_assert!((f64::from(*plane) - want / scale).abs() < 1e-5, "{} vs {}", plane, want / scale);
            }
        }
    }

    #[test]
    fn scores_equal_the_formulas(vectors in prop::collection::vec(prop::collection::vec(0.01f32..1.0, 7), 1..16)) {
        // One voxel hit by every detection: one object (its class may flip; it keeps its store).
        let mut map = SemanticMap::new(small_config()).unwrap();
        let p = [centre([2, 2, 2])];
        for v in &vectors {
            map.fuse_points(&[PointDetection { score: 0.9, class_scores: v, points_world_m: &p }]).unwrap();
        }
        let objects = map.objects();
        prop_assert_eq!(objects.len(), 1);
        let o = &objects[0];
        prop_assert_eq!(o.observations, vectors.len() as u64);
        let norm: Vec<Vec<f32>> = vectors.iter().map(|v| normalised(v)).collect();
        let mean: Vec<f64> = (0..7).map(|c| norm.iter().map(|v| f64::from(v[c])).sum::<f64>() / norm.len() as f64).collect();
        let h = -mean.iter().map(|p| p * p.ln()).sum::<f64>();
        prop_assert!((o.scores.entropy - h).abs() < 1e-5);
        prop_assert!((entropy(&mean) - h).abs() < 1e-12);
        let (mut cos, mut euc, mut n) = (0.0, 0.0, 0);
        for i in 0..norm.len() {
            for j in i + 1..norm.len() {
                let dot: f64 = (0..7).map(|c| f64::from(norm[i][c]) * f64::from(norm[j][c])).sum();
                let na: f64 = norm[i].iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
                let nb: f64 = norm[j].iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
                cos += 1.0 - dot / (na * nb);
                euc += (0..7).map(|c| (f64::from(norm[i][c]) - f64::from(norm[j][c])).powi(2)).sum::<f64>().sqrt();
                prop_assert!((cosine_distance(&norm[i], &norm[j]) - (1.0 - dot / (na * nb))).abs() < 1e-9);
                prop_assert!(euclidean_distance(&norm[i], &norm[j]) >= 0.0);
                n += 1;
            }
        }
        let (cos, euc) = if n == 0 { (0.0, 0.0) } else { (cos / f64::from(n), euc / f64::from(n)) };
        prop_assert!((o.scores.cosine - cos).abs() < 1e-6);
        prop_assert!((o.scores.euclidean - euc).abs() < 1e-6);
        let distinct: HashSet<usize> = norm.iter().map(|v| hard_class(v)).collect();
        prop_assert_eq!(o.scores.count, distinct.len() as f64);
        for (c, m) in mean.iter().enumerate() {
            prop_assert!((o.mean_scores[c] - m).abs() < 1e-6);
        }
    }
}

fn fuse_box(map: &mut SemanticMap, keys: &[[i32; 3]], scores: &[f32]) {
    let p: Vec<[f64; 3]> = keys.iter().map(|k| centre(*k)).collect();
    map.fuse_points(&[PointDetection {
        score: 0.9,
        class_scores: scores,
        points_world_m: &p,
    }])
    .unwrap();
}

const COUCH: [f32; 7] = [0.8, 0.05, 0.05, 0.02, 0.02, 0.02, 0.04];

#[test]
fn growing_object_keeps_its_id_and_merge_keeps_the_older() {
    let mut map = SemanticMap::new(small_config()).unwrap();
    fuse_box(&mut map, &[[0, 0, 0], [1, 0, 0]], &COUCH);
    let first = map.objects()[0].id;
    fuse_box(&mut map, &[[2, 0, 0], [3, 1, 0]], &COUCH);
    let objects = map.objects();
    assert_eq!(objects.len(), 1);
    assert_eq!(objects[0].id, first, "growing keeps the id");
    assert_eq!(objects[0].voxels, 4);
    // A second object, apart; it is younger, and bigger, than the first.
    fuse_box(
        &mut map,
        &[[6, 0, 0], [7, 0, 0], [8, 0, 0], [9, 0, 0], [10, 0, 0]],
        &COUCH,
    );
    let ids: Vec<u64> = map.objects().iter().map(|o| o.id).collect();
    assert_eq!(ids.len(), 2);
    assert!(ids[1] > first);
    // Bridge them: the older id survives although the younger object was larger.
    fuse_box(&mut map, &[[4, 0, 0], [5, 0, 0]], &COUCH);
    let objects = map.objects();
    assert_eq!(objects.len(), 1);
    assert_eq!(objects[0].id, first);
    assert_eq!(objects[0].voxels, 11);
    assert_eq!(objects[0].observations, 4, "stores add on merge");
}

#[test]
fn split_keeps_the_id_on_the_larger_part() {
    let mut map = SemanticMap::new(small_config()).unwrap();
    let row: Vec<[i32; 3]> = (0..10).map(|x| [x, 0, 0]).collect();
    fuse_box(&mut map, &row, &COUCH);
    let id = map.objects()[0].id;
    // A more confident bed detection takes voxel 3: the couch splits into 3 and 6 voxels.
    let bed = [0.01, 0.01, 0.95, 0.01, 0.01, 0.005, 0.005];
    fuse_box(&mut map, &[[3, 0, 0]], &bed);
    let objects = map.objects();
    assert_eq!(objects.len(), 3);
    let larger = objects.iter().find(|o| o.voxels == 6).unwrap();
    assert_eq!(larger.id, id);
    let smaller = objects.iter().find(|o| o.voxels == 3).unwrap();
    assert!(smaller.id > id);
    assert_eq!(
        smaller.observations, 1,
        "a split part keeps a copy of the history"
    );
    let bed_obj = objects.iter().find(|o| o.class == 2).unwrap();
    assert_eq!(bed_obj.voxels, 1);
}

#[test]
fn a_confident_single_view_scores_near_zero_and_a_torn_object_high() {
    let mut map = SemanticMap::new(small_config()).unwrap();
    let confident = [0.994f32, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001];
    fuse_box(&mut map, &[[0, 0, 0]], &confident);
    assert!(map.objects()[0].scores.entropy < 0.05);
    let mut torn = SemanticMap::new(small_config()).unwrap();
    fuse_box(&mut torn, &[[0, 0, 0]], &[0.9, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
    fuse_box(&mut torn, &[[0, 0, 0]], &[0.1, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0]);
    let o = &torn.objects()[0];
    assert!(
        o.scores.entropy > 0.8,
        "two contradicting views: {}",
        o.scores.entropy
    );
    assert_eq!(o.scores.count, 2.0);
    assert_eq!(
        o.class, 0,
        "max rule: 0.9 couch came first and 0.9 bed does not beat it"
    );
}

#[test]
fn rewards_follow_their_definitions() {
    let mut cfg = small_config();
    cfg.score_kind = ScoreKind::Entropy;
    let mut map = SemanticMap::new(cfg).unwrap();
    let mark = map.reward_mark();
    let confident = [0.95f32, 0.01, 0.01, 0.01, 0.01, 0.005, 0.005];
    let keys: Vec<[i32; 3]> = (0..5).map(|x| [x, 0, 0]).collect();
    fuse_box(&mut map, &keys, &confident);
    let r = map.rewards_since(&mark);
    assert_eq!(r.seal, 5.0, "five voxels of a confident object");
    assert!((r.look_around - map.total_disagreement()).abs() < 1e-12);
    assert_eq!(
        r.informative_trajectories, 0.0,
        "nothing matched before the first view"
    );
    let mark = map.reward_mark();
    let other = [0.45f32, 0.0, 0.45, 0.0, 0.0, 0.0, 0.1];
    fuse_box(&mut map, &keys, &other);
    let r = map.rewards_since(&mark);
    assert!(
        r.look_around > 0.0,
        "a contradicting view raises the disagreement"
    );
    assert_eq!(r.seal, -5.0, "the object's mean falls below 0.9");
    assert!(
        r.informative_trajectories > 0.5,
        "KL of the new view against the map: {}",
        r.informative_trajectories
    );
    assert_eq!(
        r.semantic_curiosity, 0.0,
        "one column holds only couch points (the second view is couch too)"
    );
}
