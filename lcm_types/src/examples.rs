//! Deterministic example messages: what the tests, the benchmark and the Python cross-checks encode.
//!
//! For: tests and benchmarks (here and in other crates) that need realistic messages of our types without
//! a camera. Not for: the simulator (`drivers/sim` renders real scenes).

use crate::lookaround::{Detection, Detections, MaskRle, Pose3, RgbdFrame};

/// Class names of the paper, background excluded.
pub const CLASS_NAMES: [&str; 6] = ["couch", "potted plant", "bed", "dining table", "toilet", "tv"];

/// A `width` x `height` RGB-D frame like a D455 publishes, with smooth synthetic colour and depth.
pub fn rgbd_frame(width: i32, height: i32, sequence: i64) -> RgbdFrame {
    let (w, h) = (
        usize::try_from(width).unwrap_or(0),
        usize::try_from(height).unwrap_or(0),
    );
    let mut color_rgb8 = Vec::with_capacity(w * h * 3);
    let mut depth_z16 = Vec::with_capacity(w * h * 2);
    for y in 0..h {
        for x in 0..w {
            color_rgb8.extend_from_slice(&[(x % 256) as u8, (y % 256) as u8, ((x + y) % 256) as u8]);
            // 0.5 m to ~7 m in millimetres, with holes (0) on a diagonal.
            let depth_mm = if (x + y) % 97 == 0 {
                0
            } else {
                500 + ((x * 7 + y * 3) % 6500) as u16
            };
            depth_z16.extend_from_slice(&depth_mm.to_le_bytes());
        }
    }
    RgbdFrame {
        stamp_ns: 1_700_000_000_000_000_000 + sequence * 33_333_333,
        sequence,
        frame_id: "camera_color_optical_frame".into(),
        width,
        height,
        fx_px: 385.2,
        fy_px: 384.9,
        cx_px: 321.1,
        cy_px: 240.6,
        distortion_model: "brown_conrady".into(),
        num_distortion: 5,
        distortion: vec![-0.055, 0.066, -0.0003, 0.0007, -0.021],
        depth_scale_m: 0.001,
        base_frame_id: "base_link".into(),
        base_from_camera: Pose3 {
            position_m: [0.1, 0.0, 1.2],
            orientation_xyzw: [-0.5, 0.5, -0.5, 0.5],
        },
        color_size: i32::try_from(color_rgb8.len()).unwrap_or(i32::MAX),
        color_rgb8,
        depth_size: i32::try_from(depth_z16.len()).unwrap_or(i32::MAX),
        depth_z16,
    }
}

/// `count` detections in a 640x480 frame, each with an elliptical mask over a box of about 120x90 pixels.
pub fn detections(count: usize, frame_sequence: i64) -> Detections {
    let num_scores = CLASS_NAMES.len() + 1;
    let detections = (0..count)
        .map(|i| {
            let class_id = i % CLASS_NAMES.len();
            let mut class_scores = vec![0.02_f32; num_scores];
            class_scores[class_id] = 1.0 - 0.02 * (num_scores - 1) as f32;
            let (x0, y0, w, h) = (20 + (i as i32 * 53) % 480, 10 + (i as i32 * 37) % 370, 120, 90);
            let mask: Vec<bool> = (0..h * w)
                .map(|p| {
                    let (x, y) = (f64::from(p % w) - 60.0, f64::from(p / w) - 45.0);
                    (x / 60.0).powi(2) + (y / 45.0).powi(2) <= 1.0
                })
                .collect();
            Detection {
                class_id: class_id as i16,
                score: class_scores[class_id],
                num_scores: num_scores as i16,
                class_scores,
                box_xyxy_px: [x0 as f32, y0 as f32, (x0 + w) as f32, (y0 + h) as f32],
                mask: MaskRle::from_mask(x0, y0, w, h, &mask).unwrap_or_default(),
            }
        })
        .collect::<Vec<_>>();
    Detections {
        stamp_ns: 1_700_000_000_000_000_000 + frame_sequence * 33_333_333,
        frame_sequence,
        width: 640,
        height: 480,
        detector_name: "maskrcnn_r50_fpn/1".into(),
        num_classes: CLASS_NAMES.len() as i16,
        class_names: CLASS_NAMES.iter().map(|s| (*s).to_owned()).collect(),
        num_detections: detections.len() as i32,
        detections,
    }
}
