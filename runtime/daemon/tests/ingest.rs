//! `Ingest` on hand-built messages: a flat wall 2 m in front of a 64×48 camera, detections with designed score
//! vectors and masks. A rejected frame leaves the map (its pose included) as it was; a malformed detection is left
//! out and counted by reason while the good one beside it is fused.

#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use lcm_types::lookaround::{Detection, Detections, MaskRle, Pose3, RgbdFrame};
use lookaround_daemon::ingest::{Ingest, IngestError};
use lookaround_daemon::sync::Synced;
use lookaround_map::{DetectionDrops, DropReason, MapConfig, SemanticMap};
use nalgebra::Isometry3;

const W: i32 = 64;
const H: i32 = 48;

fn map() -> SemanticMap {
    SemanticMap::new(MapConfig {
        max_image_pixels: (W * H) as usize,
        max_objects: 256,
        max_detections: 8,
        budget_bytes: 16 << 20,
        ..MapConfig::default()
    })
    .unwrap()
}

fn frame(sequence: i64, fx_px: f64) -> RgbdFrame {
    let depth_z16: Vec<u8> = (0..W * H).flat_map(|_| 2000u16.to_le_bytes()).collect();
    RgbdFrame {
        stamp_ns: sequence,
        sequence,
        width: W,
        height: H,
        fx_px,
        fy_px: 120.0,
        cx_px: 32.0,
        cy_px: 24.0,
        depth_scale_m: 0.001,
        base_from_camera: Pose3 {
            position_m: [0.0; 3],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        },
        depth_size: depth_z16.len() as i32,
        depth_z16,
        ..RgbdFrame::default()
    }
}

fn detection(class_id: i16, score: f32, class_scores: &[f32]) -> Detection {
    Detection {
        class_id,
        score,
        num_scores: class_scores.len() as i16,
        class_scores: class_scores.to_vec(),
        box_xyxy_px: [20.0, 14.0, 44.0, 34.0],
        mask: MaskRle::from_mask(20, 14, 24, 20, &[true; 24 * 20]).unwrap(),
    }
}

fn synced(sequence: i64, fx_px: f64, detections: Vec<Detection>, x_m: f64) -> Synced {
    Synced {
        frame: frame(sequence, fx_px),
        detections: Some(Detections {
            frame_sequence: sequence,
            width: W,
            height: H,
            num_detections: detections.len() as i32,
            detections,
            ..Detections::default()
        }),
        odom_from_base: Isometry3::translation(x_m, 0.0, 0.0),
    }
}

const GOOD: [f32; 7] = [0.8, 0.1, 0.0, 0.0, 0.0, 0.0, 0.1];

#[test]
fn a_rejected_frame_leaves_the_map_and_its_pose_alone() {
    let mut map = map();
    let mut ingest = Ingest::for_map(&map);
    ingest
        .fuse(&mut map, &synced(1, 120.0, vec![detection(0, 0.8, &GOOD)], 0.0))
        .unwrap();
    let (maps, stats) = (map.topdown(), map.stats());
    // NaN intrinsics at a pose 6 m away: the map rejects the frame; H, M and the window stay where they were.
    let err = ingest
        .fuse(
            &mut map,
            &synced(2, f64::NAN, vec![detection(0, 0.8, &GOOD)], 6.0),
        )
        .unwrap_err();
    assert!(matches!(err, IngestError::Map { .. }), "{err}");
    let after = map.topdown();
    assert_eq!(
        after.window_min_xy_m, maps.window_min_xy_m,
        "the window did not move"
    );
    assert!(after == maps, "H and M did not change");
    assert_eq!(map.stats(), stats);
}

#[test]
fn one_bad_detection_is_left_out_and_the_good_one_fused() {
    let mut map = map();
    let mut ingest = Ingest::for_map(&map);
    let mut bad_rle = detection(0, 0.8, &GOOD);
    bad_rle.mask.runs = vec![3, 4];
    bad_rle.mask.num_runs = 2;
    let mut outside = detection(0, 0.8, &GOOD);
    outside.mask.x0_px = W - 2;
    let dets = vec![
        detection(0, 0.8, &GOOD[..6]), // the map: class vector length
        detection(0, f32::NAN, &GOOD), // here: score not finite
        detection(0, 0.8, &GOOD),      // good
        detection(1, 0.8, &GOOD),      // here: class_id is not the vector's arg-max
        detection(0, 0.6, &GOOD),      // here: score is not class_scores[class_id]
        bad_rle,                       // here: runs do not decode
        outside,                       // here: mask window outside the image
        detection(0, 0.3, &GOOD),      // under the threshold (0.5): skipped, not a drop
    ];
    let stats = ingest.fuse(&mut map, &synced(1, 120.0, dets, 0.0)).unwrap();
    assert_eq!(stats.detections_used, 1);
    let want = DetectionDrops {
        score_not_finite: 1,
        class_vector_length: 1,
        class_mismatch: 2,
        geometry: 1,
        mask_rle: 1,
        ..DetectionDrops::default()
    };
    assert_eq!(stats.dropped_detections, want);
    assert_eq!(ingest.detection_drops(&map), want);
    let last = ingest.last_dropped().unwrap();
    assert_eq!((last.index, last.reason), (6, DropReason::Geometry));
    assert!(last.to_string().contains("not inside the 64x48 image"), "{last}");
    let objects = map.objects();
    assert_eq!(objects.len(), 1);
    assert_eq!(objects[0].observations, 1);
}
