//! Checking a queue's files before they are trusted (the nightly job's first step).
//!
//! Every message is read (each chunk's CRC checked) and checked against our LCM types: its type is one of
//! `lcm_types::registry()`, the channel's fingerprint and the message's first 8 bytes are that type's, and
//! the bytes decode. A file is judged by its state:
//!
//! | file | read through, every message good | otherwise |
//! |---|---|---|
//! | `*.mcap` (complete) | [`Verdict::Ok`] | [`Verdict::Bad`]: the report fails |
//! | `*.mcap.part` (being written, or left by a crash) | [`Verdict::Unfinished`] | `Unfinished` if only cut short, else `Bad` |
//! | `*.mcap.corrupt` (set aside by recovery) | [`Verdict::SetAside`]: reported, never failing | the same |
//!
//! So a report passes ([`VerifyReport::passed`]) when every complete file verifies, whatever was set aside:
//! a set-aside file holds nothing the nightly job could use, and a person decides what to do with it.

use std::path::{Path, PathBuf};

use crate::error::QueueError;
use crate::files::{CORRUPT, PART};
use crate::read::{End, MessageView, read_messages, sessions};

/// Problems kept per file for the report.
const MAX_PROBLEMS: usize = 5;

/// What one file came to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Complete, read to its end, every message good.
    Ok,
    /// Being written or left by a crash, every message before the cut good; recovered when the daemon
    /// next starts.
    Unfinished {
        /// Where reading stopped.
        reason: String,
    },
    /// Set aside by recovery (`*.mcap.corrupt`): reported, not a failure.
    SetAside {
        /// What reading it found, if it stopped early.
        reason: Option<String>,
    },
    /// Damaged or holding a message that is not what it claims: the report fails.
    Bad {
        /// What is wrong (up to five problems).
        reason: String,
    },
    /// Renamed or deleted (by the daemon) while being verified.
    Gone,
}

/// One file's verdict.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileVerdict {
    /// The file.
    pub path: PathBuf,
    /// Messages read from it.
    pub messages: u64,
    /// What it came to.
    pub verdict: Verdict,
}

/// The verdicts of a set of files.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct VerifyReport {
    /// One per file, in the order verified.
    pub files: Vec<FileVerdict>,
}

impl VerifyReport {
    /// Files whose verdict is [`Verdict::Bad`].
    pub fn bad(&self) -> usize {
        self.count(|v| matches!(v, Verdict::Bad { .. }))
    }

    /// Files set aside by recovery.
    pub fn set_aside(&self) -> usize {
        self.count(|v| matches!(v, Verdict::SetAside { .. }))
    }

    /// Whether the queue can be trusted: no file is [`Verdict::Bad`].
    pub fn passed(&self) -> bool {
        self.bad() == 0
    }

    fn count(&self, which: impl Fn(&Verdict) -> bool) -> usize {
        self.files.iter().filter(|f| which(&f.verdict)).count()
    }
}

/// Verifies `files`, or every file of every session in `dir` when `files` is empty.
pub fn verify(dir: &Path, files: &[PathBuf], record_limit_bytes: usize) -> Result<VerifyReport, QueueError> {
    let files: Vec<PathBuf> = if files.is_empty() {
        sessions(dir)?.into_iter().flat_map(|s| s.files).collect()
    } else {
        files.to_vec()
    };
    let files = files
        .iter()
        .map(|path| verify_file(path, record_limit_bytes))
        .collect::<Result<_, _>>()?;
    Ok(VerifyReport { files })
}

/// Verifies one file as the module doc says. An I/O error other than the file vanishing is returned.
pub fn verify_file(path: &Path, record_limit_bytes: usize) -> Result<FileVerdict, QueueError> {
    let mut messages = 0u64;
    let mut problems: Vec<String> = Vec::new();
    let read = read_messages::<std::convert::Infallible>(path, record_limit_bytes, |m| {
        messages += 1;
        if let Err(problem) = check_message(&m)
            && problems.len() < MAX_PROBLEMS
        {
            problems.push(problem);
        }
        Ok(())
    });
    let end = match read {
        Ok(Ok(end)) => end,
        Ok(Err(never)) => match never {},
        Err(QueueError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            return Ok(FileVerdict {
                path: path.to_path_buf(),
                messages,
                verdict: Verdict::Gone,
            });
        }
        Err(e) => return Err(e),
    };
    let name = path.to_string_lossy();
    let stopped = match end {
        End::Complete => None,
        End::Stopped { reason } => Some(reason),
    };
    let verdict = if name.ends_with(CORRUPT) {
        Verdict::SetAside { reason: stopped }
    } else if !problems.is_empty() {
        Verdict::Bad {
            reason: problems.join("; "),
        }
    } else {
        match (stopped, name.ends_with(PART)) {
            (None, _) => Verdict::Ok,
            (Some(reason), true) => Verdict::Unfinished { reason },
            (Some(reason), false) => Verdict::Bad { reason },
        }
    };
    Ok(FileVerdict {
        path: path.to_path_buf(),
        messages,
        verdict,
    })
}

/// What is wrong with one message, if anything.
fn check_message(m: &MessageView<'_>) -> Result<(), String> {
    let Some(info) = lcm_types::registry().iter().find(|t| t.name == m.type_name) else {
        return Err(format!(
            "{}: `{}` is not a lookaround LCM type",
            m.topic, m.type_name
        ));
    };
    let leading = m
        .data
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_be_bytes);
    if m.fingerprint != Some(info.fingerprint) || leading != Some(info.fingerprint) {
        return Err(format!(
            "{} at {} ns: fingerprint (channel {:?}, message {:?}) is not {}'s {:#018x}",
            m.topic, m.log_time_ns, m.fingerprint, leading, info.name, info.fingerprint
        ));
    }
    (info.decode_json)(m.data)
        .map(drop)
        .map_err(|e| format!("{} at {} ns: {e}", m.topic, m.log_time_ns))
}
