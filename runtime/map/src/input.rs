//! Plain input data for one frame, and its validation.
//!
//! Frames: the camera frame is the optical frame (x right, y down, z forward); the world frame has z up.

use nalgebra::Isometry3;

use crate::config::MapConfig;
use crate::error::MapError;

/// A z16 depth image: `depth[v * width + u]` times `metres_per_unit` is the depth along the optical axis; 0 = none.
#[derive(Debug, Clone, Copy)]
pub struct DepthImage<'a> {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major samples, `width * height` of them.
    pub depth: &'a [u16],
    /// Metres per depth unit (RealSense: 0.001).
    pub metres_per_unit: f64,
}

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeIntrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// A detection's instance mask inside its box: `data[(v - y0) * width + (u - x0)] != 0` means pixel (u, v) is in
/// the mask. A full-frame mask is the box (0, 0, frame width, frame height).
#[derive(Debug, Clone, Copy)]
pub struct MaskView<'a> {
    /// Left column of the box in the frame.
    pub x0: u32,
    /// Top row of the box in the frame.
    pub y0: u32,
    /// Box columns.
    pub width: u32,
    /// Box rows.
    pub height: u32,
    /// Row-major, `width * height` bytes.
    pub data: &'a [u8],
}

/// One detection: its score, its class-score vector (`num_classes` entries, background last by convention; the
/// detector's vectors are already normalised, the map divides by the sum anyway) and its mask.
#[derive(Debug, Clone, Copy)]
pub struct Detection<'a> {
    /// Detector confidence; detections below `score_threshold` are ignored.
    pub score: f32,
    /// Per-class scores, `num_classes` entries, non-negative.
    pub class_scores: &'a [f32],
    /// Instance mask.
    pub mask: MaskView<'a>,
}

/// Everything the map needs from one RGB-D frame and its detections.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Capture time, nanoseconds.
    pub stamp_ns: i64,
    /// Depth image.
    pub depth: DepthImage<'a>,
    /// Camera intrinsics of the depth image.
    pub intrinsics: PinholeIntrinsics,
    /// Camera (optical frame) pose in the world: base pose from odometry times the camera extrinsic.
    pub world_from_camera: Isometry3<f64>,
    /// The frame's detections.
    pub detections: &'a [Detection<'a>],
}

/// Largest translation accepted in a pose, metres (keeps voxel keys far inside `i32`).
pub const MAX_TRANSLATION_M: f64 = 1.0e6;

pub(crate) fn validate_pose(which: &'static str, pose: &Isometry3<f64>) -> Result<(), MapError> {
    let t = pose.translation.vector;
    let q = pose.rotation.coords;
    if !t.iter().chain(q.iter()).all(|v| v.is_finite()) {
        return Err(MapError::Pose {
            which,
            what: "a NaN or infinite entry",
        });
    }
    if t.iter().any(|v| v.abs() > MAX_TRANSLATION_M) {
        return Err(MapError::Pose {
            which,
            what: "translation beyond 1e6 m",
        });
    }
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err(MapError::Pose {
            which,
            what: "rotation quaternion is not unit length",
        });
    }
    Ok(())
}

/// Checks the whole frame against the config; nothing is touched before this returns Ok.
pub(crate) fn validate_frame(frame: &Frame<'_>, config: &MapConfig) -> Result<(), MapError> {
    let d = &frame.depth;
    let pixels = d.width as usize * d.height as usize;
    let depth_err = |what: String| MapError::DepthImage {
        width: d.width,
        height: d.height,
        what,
    };
    if d.width == 0 || d.height == 0 {
        return Err(depth_err("expected both dimensions > 0".into()));
    }
    if pixels > config.max_image_pixels {
        return Err(depth_err(format!(
            "{pixels} pixels, expected at most max_image_pixels = {}",
            config.max_image_pixels
        )));
    }
    if d.depth.len() != pixels {
        return Err(depth_err(format!("{} samples, expected {pixels}", d.depth.len())));
    }
    if !(d.metres_per_unit.is_finite() && d.metres_per_unit > 0.0) {
        return Err(MapError::DepthScale(d.metres_per_unit));
    }
    let k = &frame.intrinsics;
    for (field, value) in [("fx", k.fx), ("fy", k.fy)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(MapError::Intrinsics {
                field,
                value,
                expected: "finite and > 0",
            });
        }
    }
    for (field, value) in [("cx", k.cx), ("cy", k.cy)] {
        if !value.is_finite() {
            return Err(MapError::Intrinsics {
                field,
                value,
                expected: "finite",
            });
        }
    }
    validate_pose("world_from_camera", &frame.world_from_camera)?;
    if frame.detections.len() > config.max_detections {
        return Err(MapError::TooManyDetections {
            count: frame.detections.len(),
            max: config.max_detections,
        });
    }
    for (index, det) in frame.detections.iter().enumerate() {
        validate_detection(index, det, d.width, d.height, config.num_classes)?;
    }
    Ok(())
}

pub(crate) fn validate_scores(
    index: usize,
    score: f32,
    class_scores: &[f32],
    classes: usize,
) -> Result<(), MapError> {
    if !score.is_finite() {
        return Err(MapError::DetectionScore { index, value: score });
    }
    if class_scores.len() != classes {
        return Err(MapError::ClassVectorLength {
            index,
            len: class_scores.len(),
            expected: classes,
        });
    }
    if let Some((c, v)) = class_scores
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(MapError::ClassScores {
            index,
            what: format!("entry {c} = {v}: expected finite and >= 0"),
        });
    }
    let sum = class_scores.iter().sum::<f32>();
    if !(sum > 0.0 && sum.is_finite()) {
        return Err(MapError::ClassScores {
            index,
            what: format!("sum to {sum}: expected a positive finite sum"),
        });
    }
    Ok(())
}

fn validate_detection(
    index: usize,
    det: &Detection<'_>,
    width: u32,
    height: u32,
    classes: usize,
) -> Result<(), MapError> {
    validate_scores(index, det.score, det.class_scores, classes)?;
    let m = &det.mask;
    let inside = u64::from(m.x0) + u64::from(m.width) <= u64::from(width)
        && u64::from(m.y0) + u64::from(m.height) <= u64::from(height);
    if !inside {
        return Err(MapError::Mask {
            index,
            what: format!(
                "box x0={} y0={} {}x{} reaches outside the {width}x{height} frame",
                m.x0, m.y0, m.width, m.height
            ),
        });
    }
    let expected = m.width as usize * m.height as usize;
    if m.data.len() != expected {
        return Err(MapError::Mask {
            index,
            what: format!(
                "has {} bytes, expected {expected} for its {}x{} box",
                m.data.len(),
                m.width,
                m.height
            ),
        });
    }
    Ok(())
}
