//! Configuration of the frame queue, with defaults beside every field.
//!
//! Loaded by the binary from the `[queue]` table of the TOML file; every field has a default and an unknown
//! key is an error (`deny_unknown_fields`). [`QueueConfig::validate`] names the key, its value and what is
//! allowed.

use std::path::PathBuf;

use serde::Deserialize;

use crate::error::QueueError;

const MIB: u64 = 1 << 20;
const GIB: u64 = 1 << 30;

/// When a frame is worth keeping: motion since the last keyframe, and a rate cap.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct KeyframeConfig {
    /// A frame is a keyframe once the base has travelled this far (x, y) since the last one, metres (paper's
    /// forward step: 0.25).
    pub travelled_m: f64,
    /// ... or once it has turned this much (yaw) since the last one, degrees (paper's turn: 10).
    pub turned_deg: f64,
    /// Never more keyframes than this per second, whatever the motion, hertz.
    pub max_rate_hz: f64,
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        KeyframeConfig {
            travelled_m: 0.25,
            turned_deg: 10.0,
            max_rate_hz: 1.0,
        }
    }
}

/// The MCAP frame queue: where it writes, how files rotate, and the disk bounds.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct QueueConfig {
    /// Directory the session files are written to (created if missing). Nothing else should live there.
    pub dir: PathBuf,
    /// Which frames are kept.
    pub keyframe: KeyframeConfig,
    /// A file is closed and a new one started once it reaches this size on disk, bytes.
    pub file_max_bytes: u64,
    /// ... or before a message that would make its messages span this long (log time), seconds.
    pub file_max_s: f64,
    /// All complete files plus the one being written stay under this, bytes (give or take the last message and
    /// summary of a file): after every rotation the oldest complete files are deleted first until the rest
    /// leave room for one more file. At least 2 × `file_max_bytes`.
    pub budget_bytes: u64,
    /// Recording stops (the robot does not) while the filesystem has less free space than this, bytes, and
    /// resumes once it has `free_floor_bytes + file_max_bytes` again. 0 disables the check.
    pub free_floor_bytes: u64,
    /// A chunk (the unit that is compressed, checksummed and lost at most on a crash) is finished once its
    /// uncompressed messages reach this size, bytes. One 640×480 RGB-D frame is ~1.5 MB.
    pub chunk_bytes: u64,
    /// ... or once its first message is this old (log time), seconds: bounds what a crash loses while the robot
    /// stands still.
    pub chunk_max_s: f64,
    /// zstd compression level of the chunks (1 fastest ..= 19; 3 is zstd's default).
    pub zstd_level: u32,
    /// A snapshot of the semantic map (objects with voxels and stored class scores, H, M; topic
    /// `LOOKAROUND_MAP`) is recorded this often while recording, seconds, and always when the session ends.
    /// 0: only at the end.
    pub map_snapshot_period_s: f64,
}

impl Default for QueueConfig {
    fn default() -> Self {
        QueueConfig {
            dir: PathBuf::from("/var/lib/lookaround/queue"),
            keyframe: KeyframeConfig::default(),
            file_max_bytes: 256 * MIB,
            file_max_s: 600.0,
            budget_bytes: 8 * GIB,
            free_floor_bytes: 2 * GIB,
            chunk_bytes: 4 * MIB,
            chunk_max_s: 10.0,
            zstd_level: 3,
            map_snapshot_period_s: 300.0,
        }
    }
}

fn check(
    ok: bool,
    key: &'static str,
    value: impl ToString,
    expected: &'static str,
) -> Result<(), QueueError> {
    if ok {
        Ok(())
    } else {
        Err(QueueError::Config {
            key,
            value: value.to_string(),
            expected,
        })
    }
}

impl KeyframeConfig {
    /// Checks every field; the error names the key (`queue.keyframe.*`), its value and what is allowed.
    pub fn validate(&self) -> Result<(), QueueError> {
        check(
            self.travelled_m.is_finite() && self.travelled_m >= 0.0,
            "queue.keyframe.travelled_m",
            self.travelled_m,
            "finite and >= 0",
        )?;
        check(
            self.turned_deg.is_finite() && (0.0..=360.0).contains(&self.turned_deg),
            "queue.keyframe.turned_deg",
            self.turned_deg,
            "in [0, 360]",
        )?;
        check(
            self.max_rate_hz.is_finite() && self.max_rate_hz > 0.0 && self.max_rate_hz <= 1000.0,
            "queue.keyframe.max_rate_hz",
            self.max_rate_hz,
            "in (0, 1000]",
        )
    }
}

impl QueueConfig {
    /// The largest record (a chunk, decompressed, included) a reader of these files buffers, bytes: twice
    /// `file_max_bytes` (a chunk is at most `chunk_bytes` plus one message, and no message is larger than a
    /// file), at least 256 MiB. Bounds what a damaged length field can make a reader allocate.
    pub fn record_limit_bytes(&self) -> usize {
        usize::try_from(self.file_max_bytes.saturating_mul(2))
            .unwrap_or(usize::MAX)
            .max(256 << 20)
    }

    /// Checks every field; the error names the key (`queue.*`), its value and what is allowed.
    pub fn validate(&self) -> Result<(), QueueError> {
        check(
            !self.dir.as_os_str().is_empty(),
            "queue.dir",
            self.dir.display(),
            "a directory path",
        )?;
        self.keyframe.validate()?;
        check(
            (64 * 1024..=64 * GIB).contains(&self.file_max_bytes),
            "queue.file_max_bytes",
            self.file_max_bytes,
            "64 KiB ..= 64 GiB",
        )?;
        check(
            self.file_max_s.is_finite() && self.file_max_s >= 1.0,
            "queue.file_max_s",
            self.file_max_s,
            "finite and >= 1",
        )?;
        check(
            self.budget_bytes >= self.file_max_bytes.saturating_mul(2),
            "queue.budget_bytes",
            self.budget_bytes,
            ">= 2 * file_max_bytes",
        )?;
        check(
            (4096..=self.file_max_bytes).contains(&self.chunk_bytes),
            "queue.chunk_bytes",
            self.chunk_bytes,
            "4096 ..= file_max_bytes",
        )?;
        check(
            self.chunk_max_s.is_finite() && self.chunk_max_s > 0.0,
            "queue.chunk_max_s",
            self.chunk_max_s,
            "finite and > 0",
        )?;
        check(
            (1..=19).contains(&self.zstd_level),
            "queue.zstd_level",
            self.zstd_level,
            "1 ..= 19",
        )?;
        check(
            self.map_snapshot_period_s.is_finite() && self.map_snapshot_period_s >= 0.0,
            "queue.map_snapshot_period_s",
            self.map_snapshot_period_s,
            "finite and >= 0 (0: only at session end)",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_paper_steps() {
        let config = QueueConfig::default();
        assert!(config.validate().is_ok());
        assert_eq!(config.keyframe.travelled_m, 0.25);
        assert_eq!(config.keyframe.turned_deg, 10.0);
    }

    #[test]
    fn errors_name_the_key() {
        let mut config = QueueConfig {
            budget_bytes: 1,
            ..QueueConfig::default()
        };
        let message = config.validate().map_err(|e| e.to_string()).err();
        assert!(message.is_some_and(|m| m.contains("queue.budget_bytes") && m.contains("file_max_bytes")));
        config = QueueConfig::default();
        config.keyframe.max_rate_hz = 0.0;
        let message = config.validate().map_err(|e| e.to_string()).err();
        assert!(message.is_some_and(|m| m.contains("queue.keyframe.max_rate_hz")));
    }

    #[test]
    fn unknown_keys_are_refused() {
        let parsed: Result<QueueConfig, _> = toml::from_str("chunk_bytes = 8192\nchunk_size = 1\n");
        assert!(parsed.is_err_and(|e| e.to_string().contains("chunk_size")));
        let parsed: Result<QueueConfig, _> = toml::from_str("[keyframe]\nturned_deg = 5.0\n");
        assert!(parsed.is_ok_and(|c| c.keyframe.turned_deg == 5.0 && c.keyframe.travelled_m == 0.25));
    }
}
