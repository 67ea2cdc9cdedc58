//! The synthetic detector behaves like a real one on a fixed trajectory: reproducible per seed,
//! wrong often enough but far from chance, self-contradicting around objects while nearby glances
//! agree, worse with distance, fooled by some distractors, with normalised scores and sane masks.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on set-up errors")]

use std::collections::{BTreeMap, BTreeSet};
use std::sync::OnceLock;

use lookaround_sim::{
    Action, CameraConfig, CameraPreset, Detection, DetectorConfig, InstanceTruth, NUM_CLASSES, ObjectKind,
    PathFollower, Sim, SimConfig,
};

/// What one frame of the tour gave.
struct Frame {
    scene: u64,
    detections: Vec<Detection>,
    truth: Vec<InstanceTruth>,
    instance_id: Vec<u16>,
}

fn config(scene_seed: u64, detector_seed: u64) -> SimConfig {
    SimConfig {
        scene_seed,
        camera: CameraConfig::preset(CameraPreset::Habitat, 160, 120),
        detector: DetectorConfig {
            seed: detector_seed,
            ..DetectorConfig::default()
        },
        ..SimConfig::default()
    }
}

/// The fixed trajectory: a tour through four spots of every room, observing every step, with a
/// full turn at every stop.
fn tour(scene_seed: u64, detector_seed: u64) -> Vec<Frame> {
    let mut sim = Sim::new(config(scene_seed, detector_seed)).unwrap();
    let corners = [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]];
    let legs = sim
        .scene()
        .tour_through(sim.config().scene.passage_clearance_m, &corners);
    let mut frames = Vec::new();
    let mut grab = |sim: &mut Sim| {
        let obs = sim.observe();
        frames.push(Frame {
            scene: scene_seed,
            detections: obs.detections,
            truth: obs.truth,
            instance_id: obs.frame.instance_id,
        });
    };
    for leg in legs {
        let mut follower = PathFollower::new(leg, 0.15).unwrap();
        for _ in 0..2000 {
            if sim.follow(&mut follower).is_none() {
                break;
            }
            grab(&mut sim);
        }
        for _ in 0..36 {
            sim.step(Action::TurnLeft);
            grab(&mut sim);
        }
    }
    frames
}

fn frames() -> &'static [Frame] {
    static FRAMES: OnceLock<Vec<Frame>> = OnceLock::new();
    FRAMES.get_or_init(|| {
        [1_100_000, 1_100_001, 1_100_002, 1_100_003]
            .iter()
            .flat_map(|s| tour(*s, 0))
            .collect()
    })
}

fn truth_of(f: &Frame, id: u16) -> &InstanceTruth {
    f.truth.iter().find(|t| t.instance_id == id).unwrap()
}

#[test]
fn detections_repeat_per_seed_and_change_with_it() {
    let a = tour(1_100_000, 0);
    let b = tour(1_100_000, 0);
    let c = tour(1_100_000, 1);
    assert_eq!(a.len(), b.len());
    assert!(a.iter().zip(&b).all(|(x, y)| x.detections == y.detections));
    let differ = a
        .iter()
        .zip(&c)
        .filter(|(x, y)| x.detections != y.detections)
        .count();
    assert!(
        differ * 4 > a.len(),
        "another detector seed changes most frames ({differ} of {})",
        a.len()
    );
}

#[test]
fn top1_accuracy_is_neither_perfect_nor_chance() {
    let (mut right, mut total) = (0, 0);
    let mut per_class = [[0usize; 2]; NUM_CLASSES];
    for f in frames() {
        for d in &f.detections {
            if let ObjectKind::Target(c) = truth_of(f, d.gt_instance_id).kind {
                total += 1;
                per_class[c.id()][1] += 1;
                if usize::from(d.class_id) == c.id() {
                    right += 1;
                    per_class[c.id()][0] += 1;
                }
            }
        }
    }
    let acc = f64::from(right) / f64::from(total);
    println!(
        "top-1 accuracy {acc:.3} over {total} target detections; per class [right, total] {per_class:?}"
    );
    assert!(total > 300, "{total} target detections");
    assert!(acc > 0.5 && acc < 0.9, "top-1 accuracy {acc}");
    for (c, [r, n]) in per_class.iter().enumerate() {
        if *n >= 30 {
            let a = *r as f64 / *n as f64;
            assert!(a > 0.25 && a < 0.97, "class {c}: accuracy {a} over {n}");
        }
    }
}

#[test]
fn objects_seen_from_several_sides_get_several_classes() {
    // Per object: the azimuth sectors (45°) it was detected from and the classes given.
    let mut seen: BTreeMap<(u64, u16), (BTreeSet<i64>, BTreeSet<u8>)> = BTreeMap::new();
    for f in frames() {
        for d in &f.detections {
            let t = truth_of(f, d.gt_instance_id);
            if t.kind.class().is_some() {
                let sector = (t.view_azimuth_rad / std::f64::consts::FRAC_PI_4).floor() as i64;
                let e = seen.entry((f.scene, d.gt_instance_id)).or_default();
                e.0.insert(sector);
                e.1.insert(d.class_id);
            }
        }
    }
    let many_sides: Vec<_> = seen.values().filter(|(sectors, _)| sectors.len() >= 3).collect();
    let contradicted = many_sides.iter().filter(|(_, classes)| classes.len() > 1).count();
    let share = contradicted as f64 / many_sides.len() as f64;
    println!(
        "{contradicted} of {} objects seen from >= 3 sides got more than one class",
        many_sides.len()
    );
    assert!(
        many_sides.len() >= 10,
        "{} objects seen from several sides",
        many_sides.len()
    );
    assert!(
        (0.2..=0.95).contains(&share),
        "share with more than one class: {share}"
    );
}

#[test]
fn nearby_glances_agree_more_than_views_from_around_the_object() {
    // Pairs of detections of the same object: agreement of the top class against azimuth gap.
    let mut per_object: BTreeMap<(u64, u16), Vec<(f64, u8)>> = BTreeMap::new();
    for f in frames() {
        for d in &f.detections {
            let t = truth_of(f, d.gt_instance_id);
            per_object
                .entry((f.scene, d.gt_instance_id))
                .or_default()
                .push((t.view_azimuth_rad, d.class_id));
        }
    }
    let (mut near_same, mut near_n, mut far_same, mut far_n) = (0, 0, 0, 0);
    for dets in per_object.values() {
        for (i, a) in dets.iter().enumerate() {
            for b in &dets[i + 1..] {
                let gap = lookaround_sim::geometry::wrap_angle(a.0 - b.0).abs();
                if gap < 5f64.to_radians() {
                    near_n += 1;
                    near_same += usize::from(a.1 == b.1);
                } else if gap > 90f64.to_radians() {
                    far_n += 1;
                    far_same += usize::from(a.1 == b.1);
                }
            }
        }
    }
    let near = near_same as f64 / near_n as f64;
    let far = far_same as f64 / far_n as f64;
    println!("agreement within 5 deg: {near:.3} ({near_n} pairs); beyond 90 deg: {far:.3} ({far_n} pairs)");
    assert!(near > 0.85, "nearby glances agree: {near}");
    assert!(near > far + 0.08, "near {near} vs far {far}");
}

#[test]
fn recall_falls_with_distance_and_distractors_fool_it_sometimes() {
    let (mut near, mut near_n, mut far, mut far_n) = (0, 0, 0, 0);
    let (mut fooled, mut distractor_views) = (0, 0);
    for f in frames() {
        let detected: BTreeSet<u16> = f.detections.iter().map(|d| d.gt_instance_id).collect();
        for t in &f.truth {
            if t.visible_px < 40 {
                continue;
            }
            let hit = detected.contains(&t.instance_id);
            match t.kind {
                ObjectKind::Target(_) if t.distance_m < 2.5 => {
                    near_n += 1;
                    near += usize::from(hit);
                }
                ObjectKind::Target(_) if t.distance_m > 4.5 => {
                    far_n += 1;
                    far += usize::from(hit);
                }
                ObjectKind::Distractor(_) => {
                    distractor_views += 1;
                    fooled += usize::from(hit);
                }
                ObjectKind::Target(_) => {}
            }
        }
    }
    let (rn, rf) = (near as f64 / near_n as f64, far as f64 / far_n as f64);
    let rd = fooled as f64 / distractor_views as f64;
    println!(
        "recall near {rn:.3} ({near_n}), far {rf:.3} ({far_n}); distractors detected in {rd:.3} of {distractor_views} views"
    );
    assert!(near_n > 50 && far_n > 20);
    assert!(rn > rf + 0.1, "recall near {rn} far {rf}");
    assert!(fooled > 0 && rd < 0.5 * rn, "distractor detection rate {rd}");
}

#[test]
fn scores_are_normalised_and_masks_follow_the_object() {
    let mut ious = Vec::new();
    for f in frames() {
        for d in &f.detections {
            let sum: f32 = d.class_scores.iter().sum();
            assert!((sum - 1.0).abs() < 1e-4, "scores sum to {sum}");
            let best = (0..NUM_CLASSES)
                .max_by(|a, b| d.class_scores[*a].total_cmp(&d.class_scores[*b]))
                .unwrap();
            assert_eq!(usize::from(d.class_id), best);
            assert_eq!(d.score, d.class_scores[best]);
            assert!(d.score >= DetectorConfig::default().min_score);
            assert!(d.box_px[0] < d.box_px[2] && d.box_px[1] < d.box_px[3]);
            assert!(d.box_px[2] <= 160.0 && d.box_px[3] <= 120.0);
            let truth: Vec<bool> = f.instance_id.iter().map(|i| *i == d.gt_instance_id).collect();
            let mask = d.mask.to_full(160, 120);
            let inter = mask.iter().zip(&truth).filter(|(a, b)| **a && **b).count();
            let union = mask.iter().zip(&truth).filter(|(a, b)| **a || **b).count();
            ious.push(inter as f64 / union as f64);
        }
    }
    let mean = ious.iter().sum::<f64>() / ious.len() as f64;
    let perfect = ious.iter().filter(|i| **i > 0.999).count() as f64 / ious.len() as f64;
    println!("mask IoU with the visible pixels: mean {mean:.3}, exact in {perfect:.3}");
    assert!(mean > 0.6 && mean < 0.99, "mean mask IoU {mean}");
    assert!(
        perfect < 0.5,
        "boundary noise changes most masks ({perfect} exact)"
    );
}

#[test]
fn truncation_and_occlusion_lower_recall_and_raise_confusion() {
    // [easy, hard] counts of (visible targets, detected, detected with the right class).
    let mut trunc = [[0usize; 3]; 2];
    let mut occl = [[0usize; 3]; 2];
    for f in frames() {
        for t in &f.truth {
            let Some(class) = t.kind.class() else { continue };
            if t.visible_px < 40 || t.distance_m > 4.0 {
                continue;
            }
            let det = f.detections.iter().find(|d| d.gt_instance_id == t.instance_id);
            let row = [
                1,
                usize::from(det.is_some()),
                usize::from(det.is_some_and(|d| usize::from(d.class_id) == class.id())),
            ];
            let occluded = 1.0 - f64::from(t.visible_px) / f64::from(t.amodal_px);
            for (bins, value, easy, hard) in [
                (&mut trunc, t.truncation, 0.05, 0.4),
                (&mut occl, occluded, 0.05, 0.4),
            ] {
                let bin = if value < easy {
                    Some(0)
                } else if value > hard {
                    Some(1)
                } else {
                    None
                };
                if let Some(b) = bin {
                    for k in 0..3 {
                        bins[b][k] += row[k];
                    }
                }
            }
        }
    }
    for (name, bins) in [("truncation", trunc), ("occlusion", occl)] {
        let recall = |b: [usize; 3]| b[1] as f64 / b[0] as f64;
        let accuracy = |b: [usize; 3]| b[2] as f64 / b[1] as f64;
        println!(
            "{name}: low {:?} recall {:.3} accuracy {:.3}; high {:?} recall {:.3} accuracy {:.3}",
            bins[0],
            recall(bins[0]),
            accuracy(bins[0]),
            bins[1],
            recall(bins[1]),
            accuracy(bins[1])
        );
    }
    for (name, bins) in [("truncation", trunc), ("occlusion", occl)] {
        let recall = |b: [usize; 3]| b[1] as f64 / b[0] as f64;
        let accuracy = |b: [usize; 3]| b[2] as f64 / b[1] as f64;
        assert!(
            bins[0][0] > 100 && bins[1][0] > 50,
            "{name}: too few views {bins:?}"
        );
        assert!(
            recall(bins[0]) > recall(bins[1]) + 0.05,
            "{name}: recall does not fall"
        );
        assert!(
            accuracy(bins[0]) > accuracy(bins[1]),
            "{name}: accuracy does not fall"
        );
    }
}
