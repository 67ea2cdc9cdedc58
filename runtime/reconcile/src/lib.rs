//! `lookaround_reconcile`: Disagreement Reconciliation's pseudo-labels (paper Sec. 3.2). For each keyframe of
//! a frame-queue session, the objects of the session's map snapshot that its pixels show (the projection is
//! `lookaround_map::VoxelIndex`), written as a COCO dataset the detector's Python loads: images, RLE masks,
//! boxes, the map's hard class ȳ_u, the object id u and the aggregated softmax λ̄_u; beside them the raw
//! detections of the same keyframes. And the labels' quality against the simulator's truth ([`quality`]).
//!
//! For: the nightly job's first step (`lookaround reconcile`) and the measurement of how good the labels are.
//! Not for: the projection's geometry (`lookaround_map`), the MCAP format (`lookaround_queue`), transport, or
//! training (Python, `models/`).
//!
//! Memory: one keyframe at a time (its messages, depth, label image and mask runs, reused); the chosen
//! snapshot and its [`lookaround_map::VoxelIndex`], bounded by `[reconcile] index_budget_bytes` (default:
//! the map's `budget_bytes`); per session, the names of its images (a few bytes per keyframe) and the
//! per-keyframe times. The dataset's JSON is streamed through line files (see [`coco`]).

pub mod coco;
mod config;
mod dataset;
mod error;
pub mod objects;
pub mod quality;
pub mod session;

pub use config::{REFERENCE_PIXELS, ReconcileConfig};
pub use dataset::{Report, SessionReport, Settings, reconcile};
pub use error::ReconcileError;
