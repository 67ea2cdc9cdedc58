//! The crate's one error type.

use crate::split::SeedOutOfSplit;

/// What can go wrong in the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration field is out of range.
    #[error("config field `{field}` = {value} is not allowed; expected {allowed}")]
    Config {
        /// Dotted field name.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A split index past its end.
    #[error(transparent)]
    SeedOutOfSplit(#[from] SeedOutOfSplit),
    /// Reading or writing a file failed.
    #[error("i/o on {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// What the OS said.
        reason: String,
    },
    /// A scene file is not valid JSON for a scene.
    #[error("scene file {path} is not a valid scene: {reason}")]
    SceneFormat {
        /// The file.
        path: String,
        /// What the parser said.
        reason: String,
    },
    /// A scene's contents are inconsistent.
    #[error("invalid scene: {reason}")]
    InvalidScene {
        /// The first problem found.
        reason: String,
    },
    /// A waypoint path that cannot be followed.
    #[error("invalid path: {reason}")]
    InvalidPath {
        /// Why.
        reason: String,
    },
}
