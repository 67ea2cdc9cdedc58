//! Plain input data for one frame, and its validation.
//!
//! A frame is rejected (an error, nothing changes) only for what makes the frame unusable: its depth image,
//! depth scale, intrinsics, pose, or too many detections. A malformed detection is left out and counted by
//! [`DropReason`]; the rest of the frame is fused.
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

/// Why a detection was left out of a frame that was otherwise fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropReason {
    /// The detection score is NaN or infinite (expected a finite number).
    ScoreNotFinite,
    /// The class-score vector does not have `num_classes` entries.
    ClassVectorLength,
    /// A class score is negative or not finite, or the vector does not have a positive finite sum.
    ClassScores,
    /// The message's class id is not the arg-max of its vector, or its score is not that class's entry (counted by
    /// the daemon's ingest, which sees the message).
    ClassMismatch,
    /// The mask box lies outside the frame or its data has the wrong size; for point detections, too many points
    /// or a point that is not finite within 1e6 m.
    Geometry,
    /// The mask's run-length code does not decode (counted by the daemon's ingest).
    MaskRle,
}

impl DropReason {
    /// Every reason, in the order of [`DetectionDrops::counters`].
    pub const ALL: [DropReason; 6] = [
        DropReason::ScoreNotFinite,
        DropReason::ClassVectorLength,
        DropReason::ClassScores,
        DropReason::ClassMismatch,
        DropReason::Geometry,
        DropReason::MaskRle,
    ];

    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::ScoreNotFinite => "score_not_finite",
            DropReason::ClassVectorLength => "class_vector_length",
            DropReason::ClassScores => "class_scores",
            DropReason::ClassMismatch => "class_mismatch",
            DropReason::Geometry => "geometry",
            DropReason::MaskRle => "mask_rle",
        }
    }

    /// The STATUS counter name: `dropped_detection_<name>`.
    pub fn counter(self) -> &'static str {
        match self {
            DropReason::ScoreNotFinite => "dropped_detection_score_not_finite",
            DropReason::ClassVectorLength => "dropped_detection_class_vector_length",
            DropReason::ClassScores => "dropped_detection_class_scores",
            DropReason::ClassMismatch => "dropped_detection_class_mismatch",
            DropReason::Geometry => "dropped_detection_geometry",
            DropReason::MaskRle => "dropped_detection_mask_rle",
        }
    }
}

/// Detections left out, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DetectionDrops {
    /// [`DropReason::ScoreNotFinite`].
    pub score_not_finite: u64,
    /// [`DropReason::ClassVectorLength`].
    pub class_vector_length: u64,
    /// [`DropReason::ClassScores`].
    pub class_scores: u64,
    /// [`DropReason::ClassMismatch`].
    pub class_mismatch: u64,
    /// [`DropReason::Geometry`].
    pub geometry: u64,
    /// [`DropReason::MaskRle`].
    pub mask_rle: u64,
}

impl DetectionDrops {
    fn slot(&mut self, reason: DropReason) -> &mut u64 {
        match reason {
            DropReason::ScoreNotFinite => &mut self.score_not_finite,
            DropReason::ClassVectorLength => &mut self.class_vector_length,
            DropReason::ClassScores => &mut self.class_scores,
            DropReason::ClassMismatch => &mut self.class_mismatch,
            DropReason::Geometry => &mut self.geometry,
            DropReason::MaskRle => &mut self.mask_rle,
        }
    }

    /// Counts one detection left out for `reason`.
    pub fn count(&mut self, reason: DropReason) {
        *self.slot(reason) += 1;
    }

    /// Detections left out for `reason`.
    pub fn get(&self, reason: DropReason) -> u64 {
        match reason {
            DropReason::ScoreNotFinite => self.score_not_finite,
            DropReason::ClassVectorLength => self.class_vector_length,
            DropReason::ClassScores => self.class_scores,
            DropReason::ClassMismatch => self.class_mismatch,
            DropReason::Geometry => self.geometry,
            DropReason::MaskRle => self.mask_rle,
        }
    }

    /// Detections left out, all reasons.
    pub fn total(&self) -> u64 {
        DropReason::ALL.iter().map(|r| self.get(*r)).sum()
    }

    /// (STATUS counter name, count) for every reason, zeros included.
    pub fn counters(&self) -> impl Iterator<Item = (&'static str, u64)> + use<> {
        let drops = *self;
        DropReason::ALL
            .into_iter()
            .map(move |r| (r.counter(), drops.get(r)))
    }
}

impl std::ops::AddAssign for DetectionDrops {
    fn add_assign(&mut self, other: Self) {
        for r in DropReason::ALL {
            *self.slot(r) += other.get(r);
        }
    }
}

impl std::ops::Add for DetectionDrops {
    type Output = Self;
    fn add(mut self, other: Self) -> Self {
        self += other;
        self
    }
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

/// Checks what makes the frame usable against the config (not its detections: see [`validate_detection`]);
/// nothing is touched before this returns Ok.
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
    Ok(())
}

/// The reason a detection that failed validation is left out.
pub(crate) fn drop_reason(e: &MapError) -> DropReason {
    match e {
        MapError::DetectionScore { .. } => DropReason::ScoreNotFinite,
        MapError::ClassVectorLength { .. } => DropReason::ClassVectorLength,
        MapError::ClassScores { .. } => DropReason::ClassScores,
        _ => DropReason::Geometry,
    }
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

/// Checks one detection of a frame already validated.
pub(crate) fn validate_detection(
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
