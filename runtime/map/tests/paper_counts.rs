//! The map counted as the paper counts, on hand-built scenes with answers computed by hand: one view per
//! detection through merges and splits (Eq. 1 of the merged object), H as the per-cell sum of s(u) (two uncertain
//! objects in one cell above ln 7), and a frame with malformed detections beside a good one fusing the good one.

#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use lookaround_map::{
    DepthImage, Detection, DetectionDrops, DropReason, Frame, MapConfig, MapError, MaskView,
    PinholeIntrinsics, PointDetection, SemanticMap,
};
use nalgebra::Isometry3;

const VOXEL_M: f64 = 0.05;

fn config() -> MapConfig {
    MapConfig {
        max_image_pixels: 64 * 48,
        max_objects: 256,
        max_detections: 8,
        budget_bytes: 16 << 20,
        ..MapConfig::default()
    }
}

/// Voxel centres of keys (x, y, z) for x in `xs`, at y = 0, z = 0.
fn row(xs: impl Iterator<Item = i32>) -> Vec<[f64; 3]> {
    xs.map(|x| [(f64::from(x) + 0.5) * VOXEL_M, 0.5 * VOXEL_M, 0.5 * VOXEL_M])
        .collect()
}

fn fuse(map: &mut SemanticMap, points: &[[f64; 3]], class_scores: &[f32]) {
    let det = PointDetection {
        score: 0.9,
        class_scores,
        points_world_m: points,
    };
    let fs = map.fuse_points(&[det]).unwrap();
    assert_eq!(fs.detections_used, 1);
}

/// −Σ p ln p over the non-zero entries, written out by hand in each test.
fn nats(terms: &[f64]) -> f64 {
    -terms.iter().map(|p| p * p.ln()).sum::<f64>()
}

#[test]
fn a_detection_on_two_blobs_counts_once_in_the_merged_object() {
    let mut map = SemanticMap::new(config()).unwrap();
    // Detection 1: one mask over two blobs, x = 0..=3 and x = 5..=7 (a gap at x = 4): two objects, each with d1.
    let d1 = [0.5, 0.3, 0.0, 0.0, 0.0, 0.0, 0.2];
    let blobs: Vec<[f64; 3]> = row((0..=3).chain(5..=7));
    fuse(&mut map, &blobs, &d1);
    assert_eq!(map.objects().len(), 2);
    // Detection 2: the whole panel, x = 0..=7, same hard class: the gap fills and the two objects merge.
    let d2 = [0.7, 0.0, 0.1, 0.0, 0.0, 0.0, 0.2];
    fuse(&mut map, &row(0..=7), &d2);
    let objects = map.objects();
    assert_eq!(objects.len(), 1);
    let o = &objects[0];
    // The paper: every prediction assigned to the object, once: {d1, d2}. Mean = (d1 + d2) / 2
    // = [0.6, 0.15, 0.05, 0, 0, 0, 0.2]; Eq. 1: −(0.6 ln 0.6 + 0.15 ln 0.15 + 0.05 ln 0.05 + 0.2 ln 0.2) = 1.0627.
    // (Counting d1 twice gave 3 views and 1.0790.)
    assert_eq!(o.observations, 2);
    let want = nats(&[0.6, 0.15, 0.05, 0.2]);
    assert!((want - 1.0627).abs() < 1e-4);
    assert!(
        (o.scores.entropy - want).abs() < 1e-6,
        "{} vs {want}",
        o.scores.entropy
    );
    for (got, want) in o.mean_scores.iter().zip([0.6, 0.15, 0.05, 0.0, 0.0, 0.0, 0.2]) {
        assert!((got - want).abs() < 1e-6, "{:?}", o.mean_scores);
    }
    let details = map.object_details();
    assert_eq!(details[0].samples.len(), 2 * 7, "one stored vector per detection");
}

#[test]
fn a_split_and_its_parts_meeting_again_count_each_detection_once() {
    let mut map = SemanticMap::new(config()).unwrap();
    // d1: a line x = 0..=9 of class 0 (score 0.6 per voxel).
    let d1 = [0.6, 0.2, 0.0, 0.0, 0.0, 0.0, 0.2];
    fuse(&mut map, &row(0..=9), &d1);
    // d2: class 1 at 0.8 > 0.6 on x = 4, 5: those voxels change class and the line splits into x = 0..=3 and
    // 6..=9 (each keeps a copy of {d1}); the middle is a class-1 object that inherits {d1} and gets d2.
    let d2 = [0.1, 0.8, 0.0, 0.0, 0.0, 0.0, 0.1];
    fuse(&mut map, &row(4..=5), &d2);
    assert_eq!(map.objects().len(), 3);
    // d3: class 0 at 0.9 on x = 4, 5: the middle turns back to class 0 and joins both parts into one object.
    let d3 = [0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1];
    fuse(&mut map, &row(4..=5), &d3);
    let objects = map.objects();
    assert_eq!(objects.len(), 1);
    let o = &objects[0];
    assert_eq!(o.voxels, 10);
    // The paper: the object's voxels were hit by d1 (all), d2 and d3 (the middle): {d1, d2, d3}, 3 views.
    // Mean = [1.6, 1.0, 0, 0, 0, 0, 0.4] / 3; Eq. 1 = 0.9701. (Counting every copy gave 5 views and 0.9743.)
    assert_eq!(o.observations, 3);
    let want = nats(&[1.6 / 3.0, 1.0 / 3.0, 0.4 / 3.0]);
    assert!((want - 0.9701).abs() < 1e-4);
    assert!(
        (o.scores.entropy - want).abs() < 1e-6,
        "{} vs {want}",
        o.scores.entropy
    );
}

#[test]
fn h_is_the_sum_of_the_scores_in_a_cell_unclipped() {
    let mut map = SemanticMap::new(config()).unwrap();
    // One uncertain view each: its entropy is that of the vector itself,
    // −(0.3 ln 0.3 + 0.25 ln 0.25 + 0.2 ln 0.2 + 0.1 ln 0.1 + 3 × 0.05 ln 0.05) = 1.7093 nats.
    let u = [0.3, 0.25, 0.2, 0.1, 0.05, 0.05, 0.05];
    let s_u = nats(&[0.3, 0.25, 0.2, 0.1, 0.05, 0.05, 0.05]);
    assert!((s_u - 1.7093).abs() < 1e-4);
    // Two objects in the same column (x = y = 1), at z = 0..=1 and z = 10..=11 (not connected), and a third alone
    // in another column (x = 40).
    let at = |x: i32, zs: [i32; 2]| -> Vec<[f64; 3]> {
        zs.iter()
            .map(|z| {
                [
                    (f64::from(x) + 0.5) * VOXEL_M,
                    1.5 * VOXEL_M,
                    (f64::from(*z) + 0.5) * VOXEL_M,
                ]
            })
            .collect()
    };
    fuse(&mut map, &at(1, [0, 1]), &u);
    fuse(&mut map, &at(1, [10, 11]), &u);
    fuse(&mut map, &at(40, [0, 1]), &u);
    assert_eq!(map.objects().len(), 3);
    let td = map.topdown();
    let cell = |x_m: f64, y_m: f64| {
        let c = ((x_m - td.window_min_xy_m[0]) / td.cell_m).floor() as usize;
        let r = ((y_m - td.window_min_xy_m[1]) / td.cell_m).floor() as usize;
        r * td.k + c
    };
    let shared = cell(1.5 * VOXEL_M, 1.5 * VOXEL_M);
    let alone = cell(40.5 * VOXEL_M, 1.5 * VOXEL_M);
    assert_ne!(shared, alone);
    // H = Σ s(u) per cell: 2 × 1.7093 = 3.4185 > ln 7 = 1.9459 in the shared cell (the clip gave 1 × ln 7 there).
    assert!(
        (f64::from(td.disagreement[shared]) - 2.0 * s_u).abs() < 1e-5,
        "{}",
        td.disagreement[shared]
    );
    assert!(2.0 * s_u > 7f64.ln());
    assert!((f64::from(td.disagreement[alone]) - s_u).abs() < 1e-5);
    let total: f64 = td.disagreement.iter().map(|h| f64::from(*h)).sum();
    assert!((total - 3.0 * s_u).abs() < 1e-4);
    // The policy's plane: H / ln 7, not clipped: 1.7568 in the shared cell, 0.8784 (as before) alone.
    assert!((td.score_max - 7f64.ln()).abs() < 1e-12);
    let policy = td.policy_disagreement();
    assert!((f64::from(policy[shared]) - 2.0 * s_u / 7f64.ln()).abs() < 1e-5);
    assert!(policy[shared] > 1.0);
    assert!((f64::from(policy[alone]) - s_u / 7f64.ln()).abs() < 1e-5);
    // Snapshots hold the sum too.
    assert_eq!(map.snapshot().topdown.disagreement, td.disagreement);
}

/// A 64×48 depth image of a flat wall 2 m in front of the camera (fx = fy = 120 px: the stride-2 samples are
/// 3.3 cm apart, closer than a voxel, so one mask makes one object).
struct Wall {
    depth: Vec<u16>,
    mask: Vec<u8>,
}

impl Wall {
    fn new() -> Self {
        Self {
            depth: vec![2000; 64 * 48],
            mask: vec![1; 24 * 20],
        }
    }

    fn detection<'a>(&'a self, score: f32, class_scores: &'a [f32], mask: &'a [u8]) -> Detection<'a> {
        Detection {
            score,
            class_scores,
            mask: MaskView {
                x0: 20,
                y0: 14,
                width: 24,
                height: 20,
                data: mask,
            },
        }
    }

    fn frame<'a>(&'a self, fx: f64, detections: &'a [Detection<'a>]) -> Frame<'a> {
        Frame {
            stamp_ns: 1,
            depth: DepthImage {
                width: 64,
                height: 48,
                depth: &self.depth,
                metres_per_unit: 0.001,
            },
            intrinsics: PinholeIntrinsics {
                fx,
                fy: 120.0,
                cx: 32.0,
                cy: 24.0,
            },
            world_from_camera: Isometry3::identity(),
            detections,
        }
    }
}

#[test]
fn malformed_detections_are_left_out_and_the_good_one_is_fused() {
    let mut map = SemanticMap::new(config()).unwrap();
    let wall = Wall::new();
    let good = [0.8, 0.1, 0.0, 0.0, 0.0, 0.0, 0.1];
    let short = [0.8, 0.1, 0.0, 0.0, 0.0, 0.1];
    let nan = [0.8, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.1];
    let cut_mask = &wall.mask[..wall.mask.len() - 1];
    let dets = [
        wall.detection(0.9, &short, &wall.mask),
        wall.detection(f32::NAN, &good, &wall.mask),
        wall.detection(0.9, &good, &wall.mask),
        wall.detection(0.9, &nan, &wall.mask),
        wall.detection(0.9, &good, cut_mask),
    ];

    // Unusable frames are still errors, and change nothing.
    let before = map.stats();
    let err = map.fuse(&wall.frame(f64::NAN, &dets)).unwrap_err();
    assert!(matches!(err, MapError::Intrinsics { field: "fx", .. }), "{err}");
    assert_eq!(map.stats(), before);

    let fs = map.fuse(&wall.frame(120.0, &dets)).unwrap();
    assert_eq!(fs.detections_used, 1);
    let want = DetectionDrops {
        score_not_finite: 1,
        class_vector_length: 1,
        class_scores: 1,
        geometry: 1,
        ..DetectionDrops::default()
    };
    assert_eq!(fs.dropped_detections, want);
    assert_eq!(fs.dropped_detections.total(), 4);
    assert_eq!(fs.last_dropped, Some((4, DropReason::Geometry)));
    assert_eq!(map.stats().dropped_detections, want);
    let objects = map.objects();
    assert_eq!(objects.len(), 1, "the good detection made its object");
    assert_eq!(objects[0].observations, 1);
    assert_eq!(objects[0].class, 0);
    let counters: Vec<(&str, u64)> = want.counters().filter(|(_, n)| *n > 0).collect();
    assert_eq!(
        counters,
        [
            ("dropped_detection_score_not_finite", 1),
            ("dropped_detection_class_vector_length", 1),
            ("dropped_detection_class_scores", 1),
            ("dropped_detection_geometry", 1),
        ]
    );
}

#[test]
fn a_rejected_frame_does_not_move_the_agent() {
    let mut map = SemanticMap::new(config()).unwrap();
    let wall = Wall::new();
    let good = [0.8, 0.1, 0.0, 0.0, 0.0, 0.0, 0.1];
    let dets = [wall.detection(0.9, &good, &wall.mask)];
    map.fuse_with_pose(Isometry3::identity(), &wall.frame(120.0, &dets))
        .unwrap();
    let before = map.topdown();
    // A frame that the map rejects, taken 5 m away: neither H nor M nor the window moves.
    let far = Isometry3::translation(5.0, 3.0, 0.0);
    assert!(map.fuse_with_pose(far, &wall.frame(0.0, &dets)).is_err());
    assert_eq!(map.topdown(), before);
    // A usable one there does.
    map.fuse_with_pose(far, &wall.frame(120.0, &dets)).unwrap();
    assert_ne!(map.topdown().window_min_xy_m, before.window_min_xy_m);
}
