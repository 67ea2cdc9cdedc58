//! LCM event logs, the format `lcm-logger` writes and `lcm-logplayer` reads (all big-endian):
//!
//! ```text
//! sync 0xEDA1DA01 u32 | event_number i64 | timestamp_us i64 | channel_len i32 | data_len i32
//! | channel bytes (no NUL) | data bytes
//! ```
//!
//! The reader is bounded and resynchronising: a record whose lengths are out of range, run past the end of
//! the file, or are not followed by another sync word (or the end) is counted as corrupt, and reading goes
//! on from the next sync word after its start. It never allocates more than the limits and the bytes left.

use std::fs::{File, OpenOptions};
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The sync word that starts every record.
pub const SYNC_WORD: u32 = 0xEDA1_DA01;
/// Bytes of a record header, sync word included.
pub const HEADER_BYTES: usize = 28;

/// What a reader accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogLimits {
    /// Longest channel accepted, in bytes (the C reader accepts up to 999).
    pub max_channel_bytes: usize,
    /// Largest event data accepted, in bytes.
    pub max_data_bytes: usize,
}

impl Default for LogLimits {
    fn default() -> Self {
        Self {
            max_channel_bytes: 999,
            max_data_bytes: 64 << 20,
        }
    }
}

/// A record header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventHeader {
    /// Event number as written (the writer counts from 0).
    pub event_number: i64,
    /// When the event was logged, µs since the UNIX epoch.
    pub timestamp_us: i64,
    /// Channel name length in bytes.
    pub channel_bytes: usize,
    /// Data length in bytes.
    pub data_bytes: usize,
}

/// Why bytes are not a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RecordError {
    /// Fewer bytes than a header.
    #[error("{available} bytes, a record header needs {HEADER_BYTES}")]
    Truncated { available: usize },
    /// The first four bytes are not the sync word.
    #[error("no sync word: found {found:#010x}")]
    NoSync { found: u32 },
    /// Channel length zero or above the limit.
    #[error("channel length {value} outside 1..={max}")]
    ChannelLength { value: i64, max: usize },
    /// Data length negative or above the limit.
    #[error("data length {value} outside 0..={max}")]
    DataLength { value: i64, max: usize },
}

/// Parses a record header from the first [`HEADER_BYTES`] of `bytes`. Never panics.
pub fn parse_header(bytes: &[u8], limits: &LogLimits) -> Result<EventHeader, RecordError> {
    let Some(h) = bytes.get(..HEADER_BYTES) else {
        return Err(RecordError::Truncated {
            available: bytes.len(),
        });
    };
    let be32 = |at: usize| i32::from_be_bytes([h[at], h[at + 1], h[at + 2], h[at + 3]]);
    let be64 = |at: usize| {
        i64::from_be_bytes([
            h[at],
            h[at + 1],
            h[at + 2],
            h[at + 3],
            h[at + 4],
            h[at + 5],
            h[at + 6],
            h[at + 7],
        ])
    };
    let sync = be32(0) as u32;
    if sync != SYNC_WORD {
        return Err(RecordError::NoSync { found: sync });
    }
    let channel_len = be32(20);
    let data_len = be32(24);
    let channel_bytes = usize::try_from(channel_len)
        .ok()
        .filter(|&n| n >= 1 && n <= limits.max_channel_bytes)
        .ok_or(RecordError::ChannelLength {
            value: i64::from(channel_len),
            max: limits.max_channel_bytes,
        })?;
    let data_bytes = usize::try_from(data_len)
        .ok()
        .filter(|&n| n <= limits.max_data_bytes)
        .ok_or(RecordError::DataLength {
            value: i64::from(data_len),
            max: limits.max_data_bytes,
        })?;
    Ok(EventHeader {
        event_number: be64(4),
        timestamp_us: be64(12),
        channel_bytes,
        data_bytes,
    })
}

/// The bytes of one record, ready to write.
pub fn encode_record(
    event_number: i64,
    timestamp_us: i64,
    channel: &str,
    data: &[u8],
) -> io::Result<Vec<u8>> {
    let channel_len = i32::try_from(channel.len())
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "channel name longer than i32::MAX"))?;
    let data_len = i32::try_from(data.len()).map_err(|_| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            "event data longer than i32::MAX bytes",
        )
    })?;
    let mut out = Vec::with_capacity(HEADER_BYTES + channel.len() + data.len());
    out.extend_from_slice(&SYNC_WORD.to_be_bytes());
    out.extend_from_slice(&event_number.to_be_bytes());
    out.extend_from_slice(&timestamp_us.to_be_bytes());
    out.extend_from_slice(&channel_len.to_be_bytes());
    out.extend_from_slice(&data_len.to_be_bytes());
    out.extend_from_slice(channel.as_bytes());
    out.extend_from_slice(data);
    Ok(out)
}

/// One event read from a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogEvent {
    /// Event number as written.
    pub event_number: i64,
    /// When it was logged, µs since the UNIX epoch.
    pub timestamp_us: i64,
    /// Channel name.
    pub channel: String,
    /// Payload bytes.
    pub data: Vec<u8>,
}

/// Counters of a reader.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LogReadStats {
    /// Events returned.
    pub events: u64,
    /// Records skipped as corrupt (bad lengths, overrunning the file, not followed by a sync word).
    pub corrupt_records: u64,
    /// Bytes skipped while looking for a sync word.
    pub skipped_bytes: u64,
    /// Whether the file ended inside a record (a writer still at work, or a cut file).
    pub truncated_tail: bool,
}

/// Reads events from a log, resynchronising past corrupt records.
#[derive(Debug)]
pub struct LogReader<R> {
    inner: BufReader<R>,
    limits: LogLimits,
    position: u64,
    end: u64,
    stats: LogReadStats,
}

impl LogReader<File> {
    /// Opens a log file.
    pub fn open(path: &Path, limits: LogLimits) -> io::Result<Self> {
        Self::new(File::open(path)?, limits)
    }
}

impl<R: Read + Seek> LogReader<R> {
    /// Reads from any seekable source (a `Cursor` over bytes, for tests and fuzzing).
    pub fn new(mut source: R, limits: LogLimits) -> io::Result<Self> {
        let end = source.seek(SeekFrom::End(0))?;
        source.seek(SeekFrom::Start(0))?;
        Ok(Self {
            inner: BufReader::with_capacity(1 << 16, source),
            limits,
            position: 0,
            end,
            stats: LogReadStats::default(),
        })
    }

    /// Counters so far.
    pub fn stats(&self) -> &LogReadStats {
        &self.stats
    }

    fn seek_to(&mut self, position: u64) -> io::Result<()> {
        self.inner.seek(SeekFrom::Start(position))?;
        self.position = position;
        Ok(())
    }

    /// Advances to the next sync word; returns its offset, or `None` at the end.
    fn find_sync(&mut self) -> io::Result<Option<u64>> {
        let mut window = 0u32;
        let mut seen = 0u64;
        loop {
            let (consumed, found) = {
                let buf = self.inner.fill_buf()?;
                if buf.is_empty() {
                    self.stats.skipped_bytes += seen;
                    // The file ends inside a sync word: a record was cut as it began.
                    let tail = seen.min(3) as u32;
                    if (1..=tail).any(|k| window & ((1 << (8 * k)) - 1) == SYNC_WORD >> (8 * (4 - k))) {
                        self.stats.truncated_tail = true;
                    }
                    return Ok(None);
                }
                let mut found = None;
                for (i, &b) in buf.iter().enumerate() {
                    window = (window << 8) | u32::from(b);
                    seen += 1;
                    if seen >= 4 && window == SYNC_WORD {
                        found = Some(i + 1);
                        break;
                    }
                }
                (found.unwrap_or(buf.len()), found.is_some())
            };
            self.inner.consume(consumed);
            self.position += consumed as u64;
            if found {
                self.stats.skipped_bytes += seen - 4;
                return Ok(Some(self.position - 4));
            }
        }
    }

    /// The next good event, or `None` at the end of the log.
    pub fn next_event(&mut self) -> io::Result<Option<LogEvent>> {
        loop {
            let Some(start) = self.find_sync()? else {
                return Ok(None);
            };
            let mut header = [0u8; HEADER_BYTES];
            header[..4].copy_from_slice(&SYNC_WORD.to_be_bytes());
            if start + HEADER_BYTES as u64 > self.end {
                self.stats.truncated_tail = true;
                self.seek_to(self.end)?;
                return Ok(None);
            }
            self.inner.read_exact(&mut header[4..])?;
            self.position += (HEADER_BYTES - 4) as u64;
            let parsed = parse_header(&header, &self.limits);
            let body_end = parsed
                .as_ref()
                .map(|h| start + (HEADER_BYTES + h.channel_bytes + h.data_bytes) as u64);
            let header = match (parsed, body_end) {
                (Ok(h), Ok(body_end)) if body_end <= self.end => h,
                (Ok(_), Ok(_)) if self.is_last_sync(start)? => {
                    // Nothing but this record's own bytes remain: a tail cut mid-record.
                    self.stats.truncated_tail = true;
                    self.seek_to(self.end)?;
                    return Ok(None);
                }
                _ => {
                    self.stats.corrupt_records += 1;
                    self.seek_to(start + 1)?;
                    continue;
                }
            };
            let mut channel = vec![0u8; header.channel_bytes];
            self.inner.read_exact(&mut channel)?;
            let mut data = vec![0u8; header.data_bytes];
            self.inner.read_exact(&mut data)?;
            self.position += (header.channel_bytes + header.data_bytes) as u64;
            let followed_well = self.position == self.end || {
                // At most 4 bytes: the next sync word, or the start of one where the file is cut.
                let available = (self.end - self.position).min(4) as usize;
                let mut next = [0u8; 4];
                self.inner.read_exact(&mut next[..available])?;
                self.inner.seek_relative(-(available as i64))?;
                let sync = SYNC_WORD.to_be_bytes();
                if available < 4 && next[..available] == sync[..available] {
                    self.stats.truncated_tail = true;
                }
                next[..available] == sync[..available]
            };
            let channel = String::from_utf8(channel);
            match channel {
                Ok(channel) if followed_well => {
                    self.stats.events += 1;
                    return Ok(Some(LogEvent {
                        event_number: header.event_number,
                        timestamp_us: header.timestamp_us,
                        channel,
                        data,
                    }));
                }
                _ => {
                    self.stats.corrupt_records += 1;
                    self.seek_to(start + 1)?;
                }
            }
        }
    }

    /// Whether no further sync word follows `start` (so an overrunning record is the file's cut tail).
    fn is_last_sync(&mut self, start: u64) -> io::Result<bool> {
        self.seek_to(start + 1)?;
        let found = self.find_sync()?;
        let skipped_here = found.map_or(self.end, |at| at) - (start + 1);
        // This scan is a look-ahead, not a skip: undo its count.
        self.stats.skipped_bytes -= skipped_here.min(self.stats.skipped_bytes);
        Ok(found.is_none())
    }
}

impl<R: Read + Seek> Iterator for LogReader<R> {
    type Item = io::Result<LogEvent>;

    fn next(&mut self) -> Option<io::Result<LogEvent>> {
        self.next_event().transpose()
    }
}

/// Writes events, each flushed whole so a reader never waits on a half-written record.
#[derive(Debug)]
pub struct LogWriter<W: Write> {
    inner: W,
    next_event_number: i64,
    written: u64,
}

impl LogWriter<File> {
    /// Creates (truncating) or appends to a log file. Event numbers start at 0 in both cases, as in LCM.
    pub fn create(path: &Path, append: bool) -> io::Result<Self> {
        let file = if append {
            OpenOptions::new().append(true).create(true).open(path)?
        } else {
            File::create(path)?
        };
        Ok(Self::new(file))
    }
}

impl<W: Write> LogWriter<W> {
    /// Writes to any sink.
    pub fn new(inner: W) -> Self {
        Self {
            inner,
            next_event_number: 0,
            written: 0,
        }
    }

    /// Appends one event and flushes it.
    pub fn write_event(&mut self, timestamp_us: i64, channel: &str, data: &[u8]) -> io::Result<()> {
        let record = encode_record(self.next_event_number, timestamp_us, channel, data)?;
        self.inner.write_all(&record)?;
        self.inner.flush()?;
        self.next_event_number += 1;
        self.written += 1;
        Ok(())
    }

    /// Events written so far.
    pub fn events_written(&self) -> u64 {
        self.written
    }

    /// The sink back.
    pub fn into_inner(self) -> W {
        self.inner
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: a test fails loudly on the first bad value

    use super::*;
    use std::io::Cursor;

    fn log_of(events: &[(i64, &str, &[u8])]) -> Vec<u8> {
        let mut w = LogWriter::new(Vec::new());
        for (t, c, d) in events {
            w.write_event(*t, c, d).unwrap();
        }
        w.into_inner()
    }

    fn read_all(bytes: Vec<u8>) -> (Vec<LogEvent>, LogReadStats) {
        let mut r = LogReader::new(Cursor::new(bytes), LogLimits::default()).unwrap();
        let events = r.by_ref().collect::<io::Result<Vec<_>>>().unwrap();
        (events, *r.stats())
    }

    #[test]
    fn round_trip() {
        let bytes = log_of(&[
            (10, "A", b"one"),
            (20, "BB", b""),
            (30, "A", &[0xED, 0xA1, 0xDA, 0x01]),
        ]);
        let (events, stats) = read_all(bytes);
        assert_eq!(events.len(), 3);
        assert_eq!(
            (
                events[1].event_number,
                events[1].timestamp_us,
                events[1].channel.as_str()
            ),
            (1, 20, "BB")
        );
        assert_eq!(events[2].data, [0xED, 0xA1, 0xDA, 0x01]);
        assert_eq!(stats.corrupt_records, 0);
    }

    #[test]
    fn corrupt_record_is_skipped_to_next_sync() {
        let good = log_of(&[(1, "A", b"aaaa"), (2, "B", b"bbbb"), (3, "C", b"cccc")]);
        let mut bad = good.clone();
        // Second record starts after the first (28 + 1 + 4 bytes); break its data length.
        let second = HEADER_BYTES + 5;
        bad[second + 24..second + 28].copy_from_slice(&1_000_000i32.to_be_bytes());
        let (events, stats) = read_all(bad);
        let channels: Vec<&str> = events.iter().map(|e| e.channel.as_str()).collect();
        assert_eq!(channels, ["A", "C"]);
        assert_eq!(stats.corrupt_records, 1);
    }

    #[test]
    fn garbage_between_records_is_skipped() {
        let mut bytes = b"garbage".to_vec();
        bytes.extend(log_of(&[(1, "A", b"x")]));
        let (events, stats) = read_all(bytes);
        assert_eq!(events.len(), 1);
        assert_eq!(stats.skipped_bytes, 7);
    }

    #[test]
    fn cut_tail_ends_cleanly() {
        let mut bytes = log_of(&[(1, "A", b"xyz"), (2, "B", b"0123456789")]);
        bytes.truncate(bytes.len() - 3);
        let (events, stats) = read_all(bytes);
        assert_eq!(events.len(), 1);
        assert!(stats.truncated_tail);
    }

    #[test]
    fn header_limits_are_checked() {
        let limits = LogLimits {
            max_channel_bytes: 63,
            max_data_bytes: 100,
        };
        let ok = encode_record(0, 0, "C", &[0; 100]).unwrap();
        assert!(parse_header(&ok, &limits).is_ok());
        let big = encode_record(0, 0, "C", &[0; 101]).unwrap();
        assert!(matches!(
            parse_header(&big, &limits),
            Err(RecordError::DataLength { value: 101, .. })
        ));
        let mut neg = ok.clone();
        neg[24..28].copy_from_slice(&(-1i32).to_be_bytes());
        assert!(matches!(
            parse_header(&neg, &limits),
            Err(RecordError::DataLength { value: -1, .. })
        ));
        assert!(matches!(
            parse_header(&ok[..10], &limits),
            Err(RecordError::Truncated { available: 10 })
        ));
    }
}
