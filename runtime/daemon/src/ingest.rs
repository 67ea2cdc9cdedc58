//! From a synchronised frame (LCM messages) to the semantic map's plain input, and into the map.
//!
//! Every size a sender controls is checked against the frame and the map's bounds before anything is
//! allocated or decoded; the scratch buffers are sized once, from the map's `max_image_pixels` and
//! `max_detections`, and reused.
//!
//! A frame is rejected only for what makes the frame itself unusable (its size, depth buffer, depth scale,
//! extrinsic, intrinsics, pose, or detections for another image). One malformed detection is left out and
//! counted by reason ([`DetectionDrops`]), and the rest of the frame is fused: a score that is not finite, a
//! mask window outside the image or a run-length code that does not decode are counted here; a class-score
//! vector of the wrong length or with bad entries is counted by the map.
//!
//! Which class a detection has: its class-score vector decides (the map's hard class is the vector's arg-max
//! over the foreground classes, and the threshold compares the message's `score`). A detection whose `class_id`
//! is not that arg-max, or whose `score` is not its `class_id`'s entry (within [`SCORE_TOLERANCE`]), is
//! inconsistent: it is left out and counted as `class_mismatch`, never fused under either reading.

use lcm_types::lookaround::{Detections, RgbdFrame};
use lookaround_map::{
    DepthImage, Detection, DetectionDrops, DropReason, Frame, FrameStats, MapError, MaskView,
    PinholeIntrinsics, SemanticMap,
};

use crate::pose::{PoseError, isometry_from_pose};
use crate::sync::Synced;

/// How far the message's `score` may be from its `class_id`'s entry of `class_scores`.
pub const SCORE_TOLERANCE: f32 = 1e-3;

/// Why a synchronised frame could not be fused. The map is unchanged in every case (its pose included).
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("frame {sequence}: {what}")]
    Frame { sequence: i64, what: String },
    #[error("frame {sequence}: camera extrinsic base_from_camera: {source}")]
    Extrinsic { sequence: i64, source: PoseError },
    #[error("frame {sequence}: {source}")]
    Map { sequence: i64, source: MapError },
}

impl IngestError {
    /// The STATUS counter this error is counted under.
    pub fn counter(&self) -> &'static str {
        match self {
            Self::Frame { .. } => "rejected_bad_frame",
            Self::Extrinsic { .. } => "rejected_bad_extrinsic",
            Self::Map { .. } => "rejected_by_map",
        }
    }
}

/// One detection left out of a frame that was otherwise fused.
#[derive(Debug, Clone, PartialEq)]
pub struct DroppedDetection {
    /// Sequence number of the frame.
    pub sequence: i64,
    /// Index of the detection in the message.
    pub index: usize,
    /// Why.
    pub reason: DropReason,
    /// What was found, in words.
    pub what: String,
}

impl std::fmt::Display for DroppedDetection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "frame {}: detection {} left out ({}): {}",
            self.sequence,
            self.index,
            self.reason.name(),
            self.what
        )
    }
}

/// Reusable buffers of the conversion.
#[derive(Debug)]
pub struct Ingest {
    depth: Vec<u16>,
    masks: Vec<u8>,
    bools: Vec<bool>,
    /// (detection index, offset into `masks`, pixels)
    spans: Vec<(usize, usize, usize)>,
    max_pixels: usize,
    max_detections: usize,
    drops: DetectionDrops,
    last_drop: Option<DroppedDetection>,
}

impl Ingest {
    /// Buffers for frames of up to `max_image_pixels` and `max_detections` detections (the map's bounds).
    pub fn new(max_image_pixels: usize, max_detections: usize) -> Self {
        Self {
            depth: Vec::with_capacity(max_image_pixels),
            masks: Vec::with_capacity(max_image_pixels.saturating_mul(2)),
            bools: Vec::with_capacity(max_image_pixels),
            spans: Vec::with_capacity(max_detections),
            max_pixels: max_image_pixels,
            max_detections,
            drops: DetectionDrops::default(),
            last_drop: None,
        }
    }

    /// For a map: its own bounds.
    pub fn for_map(map: &SemanticMap) -> Self {
        Self::new(map.config().max_image_pixels, map.config().max_detections)
    }

    /// Detections left out so far, by reason: those counted here and those the map counted (the STATUS
    /// counters `dropped_detection_<reason>`, see [`DetectionDrops::counters`]).
    pub fn detection_drops(&self, map: &SemanticMap) -> DetectionDrops {
        self.drops + map.stats().dropped_detections
    }

    /// The last detection left out here, with what was wrong (the map's own drops are in its
    /// [`FrameStats::last_dropped`]).
    pub fn last_dropped(&self) -> Option<&DroppedDetection> {
        self.last_drop.as_ref()
    }

    /// Moves the map's robot pose to the frame's and fuses the frame, as one step: when the frame is rejected,
    /// the map is unchanged, its pose included. The returned stats count every detection left out of this frame,
    /// here or in the map.
    pub fn fuse(&mut self, map: &mut SemanticMap, synced: &Synced) -> Result<FrameStats, IngestError> {
        let frame = &synced.frame;
        let sequence = frame.sequence;
        let fail = |what: String| IngestError::Frame { sequence, what };
        let (width, height) = check_frame(frame, self.max_pixels).map_err(fail)?;
        let base_from_camera = isometry_from_pose(&frame.base_from_camera)
            .map_err(|source| IngestError::Extrinsic { sequence, source })?;

        self.depth.clear();
        self.depth.extend(
            frame
                .depth_z16
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]])),
        );

        let cfg = map.config();
        let classes = Classes {
            threshold: cfg.score_threshold,
            num_classes: cfg.num_classes,
            background: cfg.background_class,
        };
        let dropped = self.decode_masks(synced.detections.as_ref(), width, height, &classes, sequence)?;
        let detections: Vec<Detection<'_>> = match &synced.detections {
            None => Vec::new(),
            Some(d) => self
                .spans
                .iter()
                .map(|&(index, offset, pixels)| {
                    let det = &d.detections[index];
                    Detection {
                        score: det.score,
                        class_scores: &det.class_scores,
                        mask: MaskView {
                            x0: det.mask.x0_px as u32,
                            y0: det.mask.y0_px as u32,
                            width: det.mask.width as u32,
                            height: det.mask.height as u32,
                            data: &self.masks[offset..offset + pixels],
                        },
                    }
                })
                .collect(),
        };
        let map_frame = Frame {
            stamp_ns: frame.stamp_ns,
            depth: DepthImage {
                width,
                height,
                depth: &self.depth,
                metres_per_unit: frame.depth_scale_m,
            },
            intrinsics: PinholeIntrinsics {
                fx: frame.fx_px,
                fy: frame.fy_px,
                cx: frame.cx_px,
                cy: frame.cy_px,
            },
            world_from_camera: synced.odom_from_base * base_from_camera,
            detections: &detections,
        };
        let mut stats = map
            .fuse_with_pose(synced.odom_from_base, &map_frame)
            .map_err(|source| IngestError::Map { sequence, source })?;
        stats.dropped_detections += dropped;
        Ok(stats)
    }

    fn drop_detection(&mut self, frame: &mut DetectionDrops, drop: DroppedDetection) {
        self.drops.count(drop.reason);
        frame.count(drop.reason);
        self.last_drop = Some(drop);
    }

    /// Decodes the masks of the detections over the threshold into `masks`; leaves out (and counts) those
    /// whose score, class or mask is unusable. Returns this frame's drops.
    fn decode_masks(
        &mut self,
        detections: Option<&Detections>,
        width: u32,
        height: u32,
        classes: &Classes,
        sequence: i64,
    ) -> Result<DetectionDrops, IngestError> {
        self.masks.clear();
        self.spans.clear();
        let mut dropped = DetectionDrops::default();
        let Some(d) = detections else {
            return Ok(dropped);
        };
        if d.width as u32 != width || d.height as u32 != height {
            return Err(IngestError::Frame {
                sequence,
                what: format!(
                    "detections are for a {}x{} image, the frame is {width}x{height}",
                    d.width, d.height
                ),
            });
        }
        let kept = d
            .detections
            .iter()
            .filter(|det| det.score >= classes.threshold)
            .count();
        if kept > self.max_detections {
            return Err(IngestError::Frame {
                sequence,
                what: format!(
                    "{kept} detections over the threshold, at most {} (map max_detections)",
                    self.max_detections
                ),
            });
        }
        for (index, det) in d.detections.iter().enumerate() {
            let dropped_as = |reason, what: String| DroppedDetection {
                sequence,
                index,
                reason,
                what,
            };
            if !det.score.is_finite() {
                let what = format!("score {}: expected a finite number", det.score);
                self.drop_detection(&mut dropped, dropped_as(DropReason::ScoreNotFinite, what));
                continue;
            }
            if det.score < classes.threshold {
                continue;
            }
            if let Some(what) = classes.mismatch(det.class_id, det.score, &det.class_scores) {
                self.drop_detection(&mut dropped, dropped_as(DropReason::ClassMismatch, what));
                continue;
            }
            let m = &det.mask;
            let inside = m.x0_px >= 0
                && m.y0_px >= 0
                && m.width >= 0
                && m.height >= 0
                && i64::from(m.x0_px) + i64::from(m.width) <= i64::from(width)
                && i64::from(m.y0_px) + i64::from(m.height) <= i64::from(height);
            if !inside {
                let what = format!(
                    "mask window {}x{} at ({}, {}) is not inside the {width}x{height} image",
                    m.width, m.height, m.x0_px, m.y0_px
                );
                self.drop_detection(&mut dropped, dropped_as(DropReason::Geometry, what));
                continue;
            }
            let pixels = m.width as usize * m.height as usize;
            self.bools.clear();
            self.bools.resize(pixels, false);
            if let Err(e) = m.decode_into(&mut self.bools) {
                self.drop_detection(
                    &mut dropped,
                    dropped_as(DropReason::MaskRle, format!("mask: {e}")),
                );
                continue;
            }
            let offset = self.masks.len();
            self.masks.extend(self.bools.iter().map(|&b| u8::from(b)));
            self.spans.push((index, offset, pixels));
        }
        Ok(dropped)
    }
}

/// What the map's configuration says about classes, for checking a message's `class_id` and `score`.
struct Classes {
    threshold: f32,
    num_classes: usize,
    background: usize,
}

impl Classes {
    /// Why `class_id` / `score` disagree with the vector, if they do. A vector the map will reject itself (wrong
    /// length, entries not finite or negative) is left for the map to count.
    fn mismatch(&self, class_id: i16, score: f32, class_scores: &[f32]) -> Option<String> {
        if class_scores.len() != self.num_classes || !class_scores.iter().all(|v| v.is_finite() && *v >= 0.0)
        {
            return None;
        }
        let best = class_scores
            .iter()
            .enumerate()
            .filter(|(c, _)| *c != self.background)
            .map(|(_, v)| *v)
            .fold(f32::NEG_INFINITY, f32::max);
        let entry = usize::try_from(class_id)
            .ok()
            .filter(|c| *c < self.num_classes && *c != self.background)
            .map(|c| class_scores[c]);
        match entry {
            None => Some(format!(
                "class_id {class_id}: expected a foreground class in 0..{} other than the background {}",
                self.num_classes, self.background
            )),
            Some(e) if e < best => Some(format!(
                "class_id {class_id} has score {e} but the vector's largest foreground entry is {best}"
            )),
            Some(e) if (score - e).abs() > SCORE_TOLERANCE => Some(format!(
                "score {score} but class_scores[{class_id}] = {e} (tolerance {SCORE_TOLERANCE})"
            )),
            Some(_) => None,
        }
    }
}

/// Width and height of a frame whose buffers are consistent and within `max_pixels`.
fn check_frame(frame: &RgbdFrame, max_pixels: usize) -> Result<(u32, u32), String> {
    let (Ok(width), Ok(height)) = (u32::try_from(frame.width), u32::try_from(frame.height)) else {
        return Err(format!("negative size {}x{}", frame.width, frame.height));
    };
    let pixels = width as usize * height as usize;
    if pixels == 0 || pixels > max_pixels {
        return Err(format!(
            "{width}x{height} = {pixels} pixels, expected 1 ..= {max_pixels} (map max_image_pixels)"
        ));
    }
    if frame.depth_z16.len() != pixels * 2 {
        return Err(format!(
            "depth_z16 has {} bytes, a {width}x{height} z16 image has {}",
            frame.depth_z16.len(),
            pixels * 2
        ));
    }
    if !(frame.depth_scale_m.is_finite() && frame.depth_scale_m > 0.0) {
        return Err(format!(
            "depth_scale_m {} is not a positive number",
            frame.depth_scale_m
        ));
    }
    Ok((width, height))
}
