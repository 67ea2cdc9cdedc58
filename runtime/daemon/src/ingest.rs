//! From a synchronised frame (LCM messages) to the semantic map's plain input, and into the map.
//!
//! Every size a sender controls is checked against the frame and the map's bounds before anything is
//! allocated or decoded; the scratch buffers are sized once, from the map's `max_image_pixels` and
//! `max_detections`, and reused.

use lcm_types::lookaround::{Detections, RgbdFrame};
use lcm_types::rle::RleError;
use lookaround_map::{
    DepthImage, Detection, Frame, FrameStats, MapError, MaskView, PinholeIntrinsics, SemanticMap,
};

use crate::pose::{PoseError, isometry_from_pose};
use crate::sync::Synced;

/// Why a synchronised frame could not be fused. The map is unchanged in every case.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("frame {sequence}: {what}")]
    Frame { sequence: i64, what: String },
    #[error("frame {sequence}: camera extrinsic base_from_camera: {source}")]
    Extrinsic { sequence: i64, source: PoseError },
    #[error("frame {sequence}: detection {index}: {what}")]
    Detection {
        sequence: i64,
        index: usize,
        what: String,
    },
    #[error("frame {sequence}: detection {index}: mask: {source}")]
    Mask {
        sequence: i64,
        index: usize,
        source: RleError,
    },
    #[error("frame {sequence}: {source}")]
    Map { sequence: i64, source: MapError },
}

impl IngestError {
    /// The STATUS counter this error is counted under.
    pub fn counter(&self) -> &'static str {
        match self {
            Self::Frame { .. } => "rejected_bad_frame",
            Self::Extrinsic { .. } => "rejected_bad_extrinsic",
            Self::Detection { .. } | Self::Mask { .. } => "rejected_bad_detections",
            Self::Map { .. } => "rejected_by_map",
        }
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
        }
    }

    /// For a map: its own bounds.
    pub fn for_map(map: &SemanticMap) -> Self {
        Self::new(map.config().max_image_pixels, map.config().max_detections)
    }

    /// Moves the map's robot pose to the frame's and fuses the frame.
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

        let threshold = map.config().score_threshold;
        self.decode_masks(synced.detections.as_ref(), width, height, threshold, sequence)?;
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
        map.update_pose(synced.odom_from_base)
            .map_err(|source| IngestError::Map { sequence, source })?;
        map.fuse(&map_frame)
            .map_err(|source| IngestError::Map { sequence, source })
    }

    fn decode_masks(
        &mut self,
        detections: Option<&Detections>,
        width: u32,
        height: u32,
        threshold: f32,
        sequence: i64,
    ) -> Result<(), IngestError> {
        self.masks.clear();
        self.spans.clear();
        let Some(d) = detections else { return Ok(()) };
        if d.width as u32 != width || d.height as u32 != height {
            return Err(IngestError::Frame {
                sequence,
                what: format!(
                    "detections are for a {}x{} image, the frame is {width}x{height}",
                    d.width, d.height
                ),
            });
        }
        let kept = d.detections.iter().filter(|det| det.score >= threshold).count();
        if kept > self.max_detections {
            return Err(IngestError::Frame {
                sequence,
                what: format!(
                    "{kept} detections over the threshold, at most {} (map max_detections)",
                    self.max_detections
                ),
            });
        }
        for (index, det) in d
            .detections
            .iter()
            .enumerate()
            .filter(|(_, det)| det.score >= threshold)
        {
            let m = &det.mask;
            let inside = m.x0_px >= 0
                && m.y0_px >= 0
                && m.width >= 0
                && m.height >= 0
                && i64::from(m.x0_px) + i64::from(m.width) <= i64::from(width)
                && i64::from(m.y0_px) + i64::from(m.height) <= i64::from(height);
            if !inside {
                return Err(IngestError::Detection {
                    sequence,
                    index,
                    what: format!(
                        "mask window {}x{} at ({}, {}) is not inside the {width}x{height} image",
                        m.width, m.height, m.x0_px, m.y0_px
                    ),
                });
            }
            let pixels = m.width as usize * m.height as usize;
            self.bools.clear();
            self.bools.resize(pixels, false);
            m.decode_into(&mut self.bools)
                .map_err(|source| IngestError::Mask {
                    sequence,
                    index,
                    source,
                })?;
            let offset = self.masks.len();
            self.masks.extend(self.bools.iter().map(|&b| u8::from(b)));
            self.spans.push((index, offset, pixels));
        }
        Ok(())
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
