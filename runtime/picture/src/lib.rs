//! Pictures for people: an RGB [`Canvas`] with a 3×5 bitmap font, and on it the parts of a figure
//! ([`plot`]: metric axes, colour maps and bars, heat maps of grids, polylines, legends), saved as PNG.
//!
//! For: every picture the project draws — the simulator's plans of scenes, `lookaround demo`'s picture, map
//! snapshots, `lookaround spy --plot`. Not for: data (snapshots keep their arrays as `.npy`, the queue its
//! frames as PNG in the camera's units). Hand-written rather than a plotting crate: a figure here is a few
//! hundred pixels of axes and text on a robot with no fonts or X installed, and the font is 40 lines.

mod canvas;
pub mod plot;

pub use canvas::Canvas;

use std::path::PathBuf;

/// A picture could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("cannot write {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot encode {path} as PNG: {source}")]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
}
