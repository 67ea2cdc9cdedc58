//! The one error type of the crate's public API.

use std::io;

use crate::reassembly::ConfigError;
use crate::subscription::SubscribeError;
use crate::url::UrlError;
use crate::wire::EncodeError;

/// Why an LCM operation failed.
#[derive(Debug, thiserror::Error)]
pub enum LcmError {
    /// The URL is malformed or names unknown options.
    #[error(transparent)]
    Url(#[from] UrlError),
    /// The message cannot be put on the wire (channel name, size).
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// The subscription pattern or options are invalid.
    #[error(transparent)]
    Subscribe(#[from] SubscribeError),
    /// The reassembly budget is inconsistent.
    #[error("bad reassembly budget: {0}")]
    Reassembly(#[from] ConfigError),
    /// A socket or file operation failed.
    #[error("{what}: {source}")]
    Io { what: &'static str, source: io::Error },
    /// A log file could not be opened.
    #[error("cannot open log {path:?}: {source}")]
    OpenLog {
        path: std::path::PathBuf,
        source: io::Error,
    },
    /// Publishing on a provider that only reads (a `file://` URL in `mode=r`).
    #[error("the {provider} provider is read-only; publish needs mode=w or mode=a")]
    ReadOnly { provider: &'static str },
}
