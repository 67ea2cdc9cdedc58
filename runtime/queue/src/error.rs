//! The one error type of the crate.

use std::path::PathBuf;

/// What can go wrong opening, writing or recovering the queue. The caller (the daemon) decides what to do;
/// the queue itself keeps going on the next write after an I/O error.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    /// A configuration value is out of range.
    #[error("{key} = {value}: expected {expected}")]
    Config {
        /// The TOML key, `queue.chunk_bytes`.
        key: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        expected: &'static str,
    },
    /// A file operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The MCAP writer or reader failed.
    #[error("{}: MCAP: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
    /// [`crate::FrameQueue::write_message`] was given a type that is not in `lcm_types::registry()`.
    #[error("`{0}` is not a lookaround LCM type")]
    UnknownType(String),
    /// A message larger than `file_max_bytes` was refused.
    #[error("message of {len} bytes on {channel} exceeds queue.file_max_bytes = {max}")]
    TooLarge {
        /// Its channel.
        channel: String,
        /// Its size, bytes.
        len: usize,
        /// The limit, bytes.
        max: u64,
    },
    /// More distinct (channel, type) pairs than one file may hold.
    #[error("more than {0} distinct channels in one file")]
    TooManyChannels(usize),
}

impl QueueError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> QueueError {
        let path = path.into();
        move |source| QueueError::Io { path, source }
    }

    pub(crate) fn mcap(path: impl Into<PathBuf>) -> impl FnOnce(mcap::McapError) -> QueueError {
        let path = path.into();
        move |source| QueueError::Mcap { path, source }
    }
}
