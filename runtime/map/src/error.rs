//! The one error type of the crate: every variant names the thing and what was expected.

use std::path::PathBuf;

/// What went wrong; returned before anything in the map changed.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// A configuration field is out of range.
    #[error("map config `{field}` = {value}: expected {expected}")]
    Config {
        field: &'static str,
        value: String,
        expected: &'static str,
    },
    /// The budget cannot hold the fixed parts of the map plus at least a few blocks.
    #[error(
        "budget_bytes = {budget}: the fixed parts need {fixed} bytes plus at least {min_blocks} blocks of {block} bytes"
    )]
    BudgetTooSmall {
        budget: usize,
        fixed: usize,
        min_blocks: usize,
        block: usize,
    },
    /// Depth image dimensions and sample count disagree, or the frame is too large.
    #[error("depth image {width}x{height}: {what}")]
    DepthImage { width: u32, height: u32, what: String },
    /// Depth scale is not a positive finite number.
    #[error("depth metres_per_unit = {0}: expected finite and > 0")]
    DepthScale(f64),
    /// An intrinsic parameter is zero, negative or not finite.
    #[error("intrinsics {field} = {value}: expected {expected}")]
    Intrinsics {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// A pose has a NaN or infinite entry or a translation beyond 1e6 m.
    #[error("pose `{which}` is not usable: {what}")]
    Pose { which: &'static str, what: &'static str },
    /// Too many detections in one frame.
    #[error("{count} detections in one frame: expected at most {max}")]
    TooManyDetections { count: usize, max: usize },
    /// A detection's class-score vector has the wrong length.
    #[error("detection {index}: class-score vector has {len} entries, expected {expected}")]
    ClassVectorLength {
        index: usize,
        len: usize,
        expected: usize,
    },
    /// A class score is negative or not finite, or the vector sums to zero.
    #[error("detection {index}: class scores {what}")]
    ClassScores { index: usize, what: String },
    /// A detection score is not finite.
    #[error("detection {index}: score {value} is not finite")]
    DetectionScore { index: usize, value: f32 },
    /// A mask box lies outside the frame or its data has the wrong size.
    #[error("detection {index}: mask {what}")]
    Mask { index: usize, what: String },
    /// A reconciliation voxel index would exceed its budget.
    #[error(
        "the voxel index of {blocks} blocks needs {needed} bytes, more than its budget of {budget} bytes \
         (a snapshot from a larger map than [map] budget_bytes?)"
    )]
    ReconcileBudget {
        blocks: usize,
        needed: usize,
        budget: usize,
    },
    /// Writing a snapshot failed.
    #[error("writing {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// Writing a snapshot's picture failed.
    #[error("{source}")]
    Picture {
        source: lookaround_picture::PictureError,
    },
    /// Encoding objects.json failed.
    #[error("encoding {path}: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}
