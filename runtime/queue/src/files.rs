//! File names, the channel metadata every file carries, and the listing of a queue directory.
//!
//! `session-<start>-<seq>.mcap`, `<start>` the session's start in UTC (`20250131T235959Z`) and `<seq>` five
//! digits, so that the names sort oldest first. A file being written is `*.mcap.part`; a recovery in progress
//! writes `*.mcap.recover`; a file nothing could be read from is set aside as `*.mcap.corrupt`.

use std::path::{Path, PathBuf};

use crate::error::QueueError;

/// Suffix of a complete file.
pub const COMPLETE: &str = ".mcap";
/// Suffix of the file being written (or left by a crash).
pub const PART: &str = ".mcap.part";
/// Suffix of a recovery's output before it is renamed to [`COMPLETE`].
pub const RECOVER: &str = ".mcap.recover";
/// Suffix of a file set aside because nothing in it could be read.
pub const CORRUPT: &str = ".mcap.corrupt";
/// Metadata key of a channel's LCM fingerprint, `0x` and 16 lowercase hex digits.
pub const FINGERPRINT_KEY: &str = "fingerprint";
/// Message and schema encoding of every channel.
pub const LCM_ENCODING: &str = "lcm";

/// `session-<start>`, or `session-<start>_NN` (NN from 01) when a session of `dir` already has that name
/// (two runs started in the same second): a name no file of `dir` uses yet. `_` sorts after `-`, so the
/// later session still sorts after the earlier.
pub(crate) fn free_session_name(dir: &Path, start_unix_ns: i64) -> Result<String, QueueError> {
    let base = format!("session-{}", utc_stamp(start_unix_ns));
    let mut taken = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(QueueError::io(dir))? {
        let entry = entry.map_err(QueueError::io(dir))?;
        if let Some(name) = entry.file_name().to_str()
            && let Some((session, _)) = name.rsplit_once('-')
            && session.starts_with(&base)
        {
            taken.push(session.to_owned());
        }
    }
    let mut name = base.clone();
    let mut n = 0u32;
    while taken.contains(&name) {
        n += 1;
        name = format!("{base}_{n:02}");
    }
    Ok(name)
}

/// `<session>-<seq>`, the name of a session's file without its suffix.
pub(crate) fn stem(session: &str, seq: u32) -> String {
    format!("{session}-{seq:05}")
}

/// `YYYYMMDDTHHMMSSZ` of a Unix time in nanoseconds (file names).
pub fn utc_stamp(unix_ns: i64) -> String {
    let [year, month, day, hour, minute, second] = utc_fields(unix_ns);
    format!("{year:04}{month:02}{day:02}T{hour:02}{minute:02}{second:02}Z")
}

/// `YYYY-MM-DD HH:MM:SS.mmm` (UTC) of a Unix time in nanoseconds (for people).
pub fn utc_display(unix_ns: i64) -> String {
    let [year, month, day, hour, minute, second] = utc_fields(unix_ns);
    let ms = unix_ns.rem_euclid(1_000_000_000) / 1_000_000;
    format!("{year:04}-{month:02}-{day:02} {hour:02}:{minute:02}:{second:02}.{ms:03}")
}

/// Year, month, day, hour, minute, second (UTC) of a Unix time in nanoseconds.
fn utc_fields(unix_ns: i64) -> [i64; 6] {
    let secs = unix_ns.div_euclid(1_000_000_000);
    let (days, secs_of_day) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (year, month, day) = civil_from_days(days);
    [
        year,
        month,
        day,
        secs_of_day / 3600,
        secs_of_day / 60 % 60,
        secs_of_day % 60,
    ]
}

/// Proleptic Gregorian (year, month, day) of a day count since 1970-01-01, by 400-year eras.
fn civil_from_days(days: i64) -> (i64, i64, i64) {
    let shifted = days + 719_468; // days since 0000-03-01
    let era = shifted.div_euclid(146_097);
    let day_of_era = shifted.rem_euclid(146_097);
    let year_of_era = (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let month_from_march = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * month_from_march + 2) / 5 + 1;
    let month = if month_from_march < 10 {
        month_from_march + 3
    } else {
        month_from_march - 9
    };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// The queue's files of one kind (`suffix`, e.g. [`COMPLETE`]) in `dir`, oldest first.
pub fn list(dir: &Path, suffix: &str) -> Result<Vec<PathBuf>, QueueError> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(QueueError::io(dir))? {
        let entry = entry.map_err(QueueError::io(dir))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if name.starts_with("session-") && name.ends_with(suffix) && entry.path().is_file() {
            found.push(entry.path());
        }
    }
    found.sort();
    Ok(found)
}

/// `path` with `from` at the end of its name replaced by `to`.
pub(crate) fn with_suffix(path: &Path, from: &str, to: &str) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let stem = name.strip_suffix(from).unwrap_or(name);
    path.with_file_name(format!("{stem}{to}"))
}

/// Whether any file of this stem exists, in any state.
pub(crate) fn stem_taken(dir: &Path, stem: &str) -> bool {
    [COMPLETE, PART, RECOVER, CORRUPT]
        .iter()
        .any(|suffix| dir.join(format!("{stem}{suffix}")).exists())
}

/// Makes a rename or deletion in `dir` durable.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), QueueError> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(QueueError::io(dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps_sort_and_read_right() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        assert_eq!(utc_stamp(951_782_400 * 1_000_000_000), "20000229T000000Z");
        assert_eq!(utc_stamp(1_700_000_000_123_456_789), "20231114T221320Z");
        assert_eq!(utc_display(1_700_000_000_123_456_789), "2023-11-14 22:13:20.123");
        assert_eq!(utc_display(0), "1970-01-01 00:00:00.000");
        assert_eq!(
            stem("session-19700101T000000Z", 7),
            "session-19700101T000000Z-00007"
        );
        let (a, b) = ("session-20231114T221320Z", "session-20231114T221321Z");
        assert!(stem(a, 99_999) < stem(b, 0));
        assert!(
            stem(a, 99_999) < stem(&format!("{a}_01"), 0),
            "a second session of the same second sorts later"
        );
    }

    #[test]
    fn suffixes_swap() {
        let p = Path::new("/q/session-19700101T000000Z-00001.mcap.part");
        assert_eq!(
            with_suffix(p, PART, COMPLETE),
            Path::new("/q/session-19700101T000000Z-00001.mcap")
        );
    }
}
