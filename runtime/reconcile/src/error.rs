//! The one error type of the crate: every variant names the file or session and what was expected.

use std::path::PathBuf;

use lookaround_map::MapError;
use lookaround_queue::QueueError;

/// Why a session (or the whole run) could not be reconciled. A session's error stops that session only.
#[derive(Debug, thiserror::Error)]
pub enum ReconcileError {
    /// A queue directory that is not there.
    #[error("{}: no such queue directory", dir.display())]
    NoDir { dir: PathBuf },
    /// `--sessions` named a session the queue does not hold.
    #[error("no session {name:?} in the input; there are: {there:?}")]
    NoSession { name: String, there: Vec<String> },
    /// A session file could not be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: QueueError },
    /// The session holds no readable map snapshot.
    #[error("session {session}: no map snapshot (topic LOOKAROUND_MAP) could be read from {files:?}{why}")]
    NoSnapshot {
        session: String,
        files: Vec<PathBuf>,
        /// Where reading stopped early, if it did.
        why: String,
    },
    /// The snapshot's class names are not the project's.
    #[error(
        "{}: map snapshot at {stamp_ns} ns has class names {found:?}, expected {expected:?} \
         (the detector's classes, background last)",
        path.display()
    )]
    ClassNames {
        path: PathBuf,
        stamp_ns: i64,
        found: Vec<String>,
        expected: Vec<String>,
    },
    /// The snapshot's voxels or objects are unusable.
    #[error("{}: map snapshot at {stamp_ns} ns: {source}", path.display())]
    Snapshot {
        path: PathBuf,
        stamp_ns: i64,
        source: MapError,
    },
    /// The output directory already holds something.
    #[error("{}: the output directory is not empty", out.display())]
    NotEmpty { out: PathBuf },
    /// Writing the dataset failed.
    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    /// Encoding a keyframe's PNG failed.
    #[error("cannot encode {}: {source}", path.display())]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
    /// The simulator's ground truth is missing or malformed.
    #[error("{}: {what}", path.display())]
    Truth { path: PathBuf, what: String },
}

impl ReconcileError {
    pub(crate) fn write(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Write { path, source }
    }
}
