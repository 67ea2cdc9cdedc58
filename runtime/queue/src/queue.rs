//! [`FrameQueue`]: session files written, rotated, bounded and recovered.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use lcm_types::Message;
use mcap::records::MessageHeader;

use crate::config::QueueConfig;
use crate::error::QueueError;
use crate::files::{self, COMPLETE, FINGERPRINT_KEY, LCM_ENCODING, PART, RECOVER};
use crate::keyframe::{Keyframer, Pose2};
use crate::recover::{Recovery, recover_part};

/// Distinct (channel, type) pairs one file may hold.
pub const MAX_CHANNELS: usize = 256;
/// Bytes a message record adds to its payload inside a chunk (opcode, length, header).
const MESSAGE_OVERHEAD_BYTES: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// One message to keep: its LCM encoding and what a reader needs to decode it.
#[derive(Debug, Clone, Copy)]
pub struct Record<'a> {
    /// Channel (MCAP topic), e.g. `LOOKAROUND_RGBD`.
    pub channel: &'a str,
    /// Full LCM type name, the MCAP schema name, e.g. `lookaround.rgbd_frame_t`.
    pub type_name: &'a str,
    /// The `.lcm` source declaring the type, the MCAP schema data.
    pub schema_text: &'a str,
    /// The type's LCM fingerprint (the first 8 bytes of `data`).
    pub fingerprint: u64,
    /// Log time, nanoseconds since the Unix epoch (also written as publish time); drives rotation by duration.
    pub log_time_ns: u64,
    /// The LCM-encoded message, fingerprint first.
    pub data: &'a [u8],
}

/// What [`FrameQueue::write`] did with a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    /// It is in the current file.
    Kept,
    /// Recording is stopped because free disk is below `free_floor_bytes`; the record was dropped.
    DroppedLowDisk,
    /// Recording is stopped after a write error until the disk has room again
    /// ([`FrameQueue::stopped_reason`] says why); the record was dropped.
    DroppedAfterError,
}

/// Counters for STATUS; all since [`FrameQueue::open`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct QueueStats {
    /// Messages written (frames, detections, odometry, snapshots).
    pub messages_written: u64,
    /// Their LCM payload, bytes, before compression.
    pub message_bytes: u64,
    /// Bytes written to disk (compressed chunks, indexes, summaries).
    pub bytes_written: u64,
    /// [`FrameQueue::is_keyframe`] answers yes.
    pub keyframes_taken: u64,
    /// [`FrameQueue::is_keyframe`] answers no.
    pub keyframes_skipped: u64,
    /// Files closed because they reached `file_max_bytes` or `file_max_s`.
    pub files_rotated: u64,
    /// Complete files deleted to stay under `budget_bytes`.
    pub files_deleted_for_budget: u64,
    /// Unfinished files found at open whose complete chunks were kept.
    pub files_recovered: u64,
    /// Unfinished files found at open with nothing readable and damaged, renamed `*.mcap.corrupt`.
    pub files_set_aside: u64,
    /// Unfinished files found at open that ended before their first chunk was complete, removed.
    pub files_recovered_empty: u64,
    /// I/O or MCAP errors while writing; the file in hand is abandoned (recovered at the next open, or
    /// removed at once if no chunk of it was complete) and recording stops until the disk has room.
    pub write_errors: u64,
    /// Times recording stopped after a write error (one per episode, however many records it drops).
    pub recording_stopped_write_error: u64,
    /// Records dropped while stopped after a write error.
    pub messages_dropped_write_error: u64,
    /// Whether recording is stopped after a write error right now.
    pub write_error_stop: bool,
    /// Abandoned files removed because not one chunk of them was complete.
    pub files_removed_empty: u64,
    /// Times recording stopped because free disk fell below `free_floor_bytes`.
    pub recording_stopped_low_disk: u64,
    /// Records dropped while stopped for low disk.
    pub messages_dropped_low_disk: u64,
    /// Whether recording is stopped for low disk right now.
    pub low_disk: bool,
    /// Complete files plus the one being written, bytes on disk (what `budget_bytes` bounds).
    pub queue_bytes: u64,
}

/// A `File` behind a `BufWriter` that counts its length, so size rotation needs no syscall.
#[derive(Debug)]
struct CountingFile {
    inner: BufWriter<File>,
    position: u64,
    len: Arc<AtomicU64>,
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.position += n as u64;
        self.len.fetch_max(self.position, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for CountingFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.position = self.inner.seek(pos)?;
        Ok(self.position)
    }
}

/// The file being written.
struct OpenFile {
    part: PathBuf,
    writer: mcap::Writer<CountingFile>,
    sync: File,
    len: Arc<AtomicU64>,
    /// (channel, type) → (MCAP channel id, next sequence number).
    channels: HashMap<(String, String), (u16, u32)>,
    first_log_ns: u64,
    /// File bytes already counted in `QueueStats::bytes_written`.
    accounted_bytes: u64,
    chunk_payload_bytes: u64,
    chunk_first_log_ns: Option<u64>,
    /// Chunks finished and synced: with none, an abandoned file holds nothing to recover.
    chunks_synced: u64,
}

impl std::fmt::Debug for OpenFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenFile")
            .field("part", &self.part)
            .field("len", &self.len.load(Ordering::Relaxed))
            .field("channels", &self.channels.len())
            .finish_non_exhaustive()
    }
}

/// The bounded, crash-safe MCAP frame queue of one session.
///
/// Synchronous and single-threaded: every call does its file work before returning (a 640×480 frame is one
/// zstd pass over ~1.5 MB; a finished chunk is one `fdatasync`). The daemon runs it on its own thread behind a
/// bounded channel. Dropping the queue closes it as [`FrameQueue::close`] does, ignoring errors.
#[derive(Debug)]
pub struct FrameQueue {
    config: QueueConfig,
    session_start_ns: i64,
    next_seq: u32,
    file: Option<OpenFile>,
    keyframer: Keyframer,
    stats: QueueStats,
    complete_bytes: u64,
    recoveries: Vec<Recovery>,
    /// `session-<start>` (with `_NN` if another session started in the same second), chosen at the first
    /// file.
    session: Option<String>,
    /// Set by a write error: why, and when.
    stopped: Option<(String, Instant)>,
    retry_interval: Duration,
}

/// How long recording stays stopped after a write error before a write may try a new file (when the disk
/// has room for two chunks).
pub const RETRY_INTERVAL: Duration = Duration::from_secs(1);

impl FrameQueue {
    /// Opens the queue in `config.dir` for a session starting now (wall clock): creates the directory,
    /// recovers or sets aside unfinished files, and enforces the budget. No file is created before the first
    /// write.
    pub fn open(config: QueueConfig) -> Result<Self, QueueError> {
        let now_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
        Self::open_at(config, now_ns)
    }

    /// [`FrameQueue::open`] for a session that started `session_start_unix_ns` (names its files).
    pub fn open_at(config: QueueConfig, session_start_unix_ns: i64) -> Result<Self, QueueError> {
        Self::open_reporting(config, session_start_unix_ns, &mut |_, _| {})
    }

    /// [`FrameQueue::open_at`], calling `before_recovery(part, bytes)` before each unfinished file is
    /// recovered, so a service can extend its start timeout (systemd `EXTEND_TIMEOUT_USEC`) by what that
    /// file will take (see the crate README, Recovery time).
    pub fn open_reporting(
        config: QueueConfig,
        session_start_unix_ns: i64,
        before_recovery: &mut dyn FnMut(&Path, u64),
    ) -> Result<Self, QueueError> {
        config.validate()?;
        std::fs::create_dir_all(&config.dir).map_err(QueueError::io(&config.dir))?;
        let mut queue = FrameQueue {
            keyframer: Keyframer::new(&config.keyframe),
            config,
            session_start_ns: session_start_unix_ns,
            next_seq: 0,
            file: None,
            stats: QueueStats::default(),
            complete_bytes: 0,
            recoveries: Vec::new(),
            session: None,
            stopped: None,
            retry_interval: RETRY_INTERVAL,
        };
        queue.recover_leftovers(before_recovery)?;
        queue.enforce_budget()?;
        queue.check_disk();
        Ok(queue)
    }

    /// What recovery did at open, one entry per unfinished file found.
    pub fn recoveries(&self) -> &[Recovery] {
        &self.recoveries
    }

    /// The counters, with `queue_bytes` current.
    pub fn stats(&self) -> QueueStats {
        QueueStats {
            queue_bytes: self.complete_bytes + self.current_len(),
            write_error_stop: self.stopped.is_some(),
            ..self.stats
        }
    }

    /// Why recording is stopped right now, if it is: the write error that stopped it, or the free-disk
    /// floor. `None` once recording has resumed.
    pub fn stopped_reason(&self) -> Option<String> {
        if let Some((error, _)) = &self.stopped {
            return Some(format!(
                "recording stopped after a write error ({error}); it resumes when {} has room",
                self.config.dir.display()
            ));
        }
        self.stats.low_disk.then(|| {
            format!(
                "recording stopped: free disk in {} below queue.free_floor_bytes = {}",
                self.config.dir.display(),
                self.config.free_floor_bytes
            )
        })
    }

    /// How long recording stays stopped after a write error before it tries again ([`RETRY_INTERVAL`]
    /// by default); for tests and tools.
    pub fn set_retry_interval(&mut self, interval: Duration) {
        self.retry_interval = interval;
    }

    /// The configuration in force.
    pub fn config(&self) -> &QueueConfig {
        &self.config
    }

    /// The file being written, if any (`*.mcap.part`).
    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.part.as_path())
    }

    /// Whether the frame at `pose` and `stamp_ns` is a keyframe (see [`Keyframer`]); counted in the stats.
    pub fn is_keyframe(&mut self, pose: Pose2, stamp_ns: i64) -> bool {
        let take = self.keyframer.check(pose, stamp_ns);
        if take {
            self.stats.keyframes_taken += 1;
        } else {
            self.stats.keyframes_skipped += 1;
        }
        take
    }

    /// Starts keyframing afresh (a new exploration session): the next frame is a keyframe.
    pub fn reset_keyframes(&mut self) {
        self.keyframer.reset();
    }

    /// Writes `message` of one of our LCM types (looked up in `lcm_types::registry()` for its `.lcm` source).
    pub fn write_message<M: Message>(
        &mut self,
        channel: &str,
        message: &M,
        log_time_ns: u64,
    ) -> Result<Written, QueueError> {
        let info = lcm_types::registry()
            .iter()
            .find(|t| t.name == M::TYPE_NAME)
            .ok_or_else(|| QueueError::UnknownType(M::TYPE_NAME.to_string()))?;
        let data = message.encode_to_vec();
        self.write(&Record {
            channel,
            type_name: info.name,
            schema_text: info.lcm_source,
            fingerprint: info.fingerprint,
            log_time_ns,
            data: &data,
        })
    }

    /// Writes one record; rotates, enforces the budget and finishes chunks as the configuration says. An error
    /// is counted in `write_errors`, returned, and abandons the file in hand (its complete chunks are
    /// recovered at the next open; a file without one is removed at once), and recording stops: later
    /// records are dropped ([`Written::DroppedAfterError`]) until [`RETRY_INTERVAL`] has passed and the
    /// disk has room for two chunks; then one new file is tried. So a full disk costs one file, not one
    /// per record.
    pub fn write(&mut self, record: &Record<'_>) -> Result<Written, QueueError> {
        if record.data.len() as u64 > self.config.file_max_bytes {
            return Err(QueueError::TooLarge {
                channel: record.channel.to_string(),
                len: record.data.len(),
                max: self.config.file_max_bytes,
            });
        }
        if !self.check_disk() {
            self.stats.messages_dropped_low_disk += 1;
            return Ok(Written::DroppedLowDisk);
        }
        if self
            .stopped
            .as_ref()
            .is_some_and(|(_, since)| since.elapsed() < self.retry_interval || !self.room_to_retry())
        {
            self.stats.messages_dropped_write_error += 1;
            return Ok(Written::DroppedAfterError);
        }
        match self.write_inner(record) {
            Ok(()) => {
                self.stopped = None;
                Ok(Written::Kept)
            }
            Err(e) => {
                self.abandon_file();
                if self.stopped.is_none() {
                    self.stats.recording_stopped_write_error += 1;
                }
                self.stopped = Some((e.to_string(), Instant::now()));
                Err(e)
            }
        }
    }

    /// Whether the disk has room for two chunks (what a retry after a write error needs). A failed
    /// `statvfs` says yes: the retry itself will tell.
    fn room_to_retry(&self) -> bool {
        free_bytes(&self.config.dir).map_or(true, |free| free >= self.config.chunk_bytes.saturating_mul(2))
    }

    fn write_inner(&mut self, record: &Record<'_>) -> Result<(), QueueError> {
        let spans_s = |file: &OpenFile| record.log_time_ns.saturating_sub(file.first_log_ns) as f64 * 1e-9;
        if self
            .file
            .as_ref()
            .is_some_and(|f| spans_s(f) >= self.config.file_max_s)
        {
            self.rotate()?;
        }
        if self.file.is_none() {
            self.file = Some(self.new_file(record.log_time_ns)?);
        }
        let Some(file) = self.file.as_mut() else {
            return Ok(());
        };
        let key = (record.channel.to_string(), record.type_name.to_string());
        let (channel_id, sequence) = match file.channels.get_mut(&key) {
            Some(entry) => {
                let current = *entry;
                entry.1 = entry.1.wrapping_add(1);
                current
            }
            None => {
                if file.channels.len() >= MAX_CHANNELS {
                    return Err(QueueError::TooManyChannels(MAX_CHANNELS));
                }
                let schema_id = file
                    .writer
                    .add_schema(record.type_name, LCM_ENCODING, record.schema_text.as_bytes())
                    .map_err(QueueError::mcap(&file.part))?;
                let metadata = BTreeMap::from([(
                    FINGERPRINT_KEY.to_string(),
                    format!("0x{:016x}", record.fingerprint),
                )]);
                let id = file
                    .writer
                    .add_channel(schema_id, record.channel, LCM_ENCODING, &metadata)
                    .map_err(QueueError::mcap(&file.part))?;
                file.channels.insert(key, (id, 1));
                (id, 0)
            }
        };
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: record.log_time_ns,
            publish_time: record.log_time_ns,
        };
        file.writer
            .write_to_known_channel(&header, record.data)
            .map_err(QueueError::mcap(&file.part))?;
        self.stats.messages_written += 1;
        self.stats.message_bytes += record.data.len() as u64;

        file.chunk_payload_bytes += record.data.len() as u64 + MESSAGE_OVERHEAD_BYTES;
        let chunk_first = *file.chunk_first_log_ns.get_or_insert(record.log_time_ns);
        let chunk_age_s = record.log_time_ns.saturating_sub(chunk_first) as f64 * 1e-9;
        if file.chunk_payload_bytes >= self.config.chunk_bytes || chunk_age_s >= self.config.chunk_max_s {
            finish_chunk(file)?;
        }
        let len = file.len.load(Ordering::Relaxed);
        self.stats.bytes_written += len - std::mem::replace(&mut file.accounted_bytes, len);
        if len >= self.config.file_max_bytes {
            self.rotate()?;
        }
        Ok(())
    }

    /// Closes the file in hand and makes room for the next one.
    fn rotate(&mut self) -> Result<(), QueueError> {
        self.close_file()?;
        self.stats.files_rotated += 1;
        self.enforce_budget()
    }

    /// Finishes the current chunk and syncs it to disk: everything written so far survives a crash. For a
    /// periodic call from the daemon, or before a risky moment (undocking).
    pub fn flush(&mut self) -> Result<(), QueueError> {
        let Some(file) = self.file.as_mut() else {
            return Ok(());
        };
        let result = finish_chunk(file);
        let len = file.len.load(Ordering::Relaxed);
        self.stats.bytes_written += len - std::mem::replace(&mut file.accounted_bytes, len);
        if result.is_err() {
            self.abandon_file();
        }
        result
    }

    /// Finishes the current chunk, writes the summary (index) and renames the file to `*.mcap`. What SIGTERM
    /// should lead to. Returns the final counters.
    pub fn close(mut self) -> Result<QueueStats, QueueError> {
        self.close_file()?;
        Ok(self.stats())
    }

    fn current_len(&self) -> u64 {
        self.file.as_ref().map_or(0, |f| f.len.load(Ordering::Relaxed))
    }

    fn new_file(&mut self, first_log_ns: u64) -> Result<OpenFile, QueueError> {
        let dir = self.config.dir.clone();
        let session = match &self.session {
            Some(session) => session.clone(),
            None => {
                let session = files::free_session_name(&dir, self.session_start_ns)?;
                self.session = Some(session.clone());
                session
            }
        };
        let mut stem = files::stem(&session, self.next_seq);
        while files::stem_taken(&dir, &stem) {
            self.next_seq = self.next_seq.saturating_add(1);
            stem = files::stem(&session, self.next_seq);
        }
        self.next_seq = self.next_seq.saturating_add(1);
        let part = dir.join(format!("{stem}{PART}"));
        let handle = File::create_new(&part).map_err(QueueError::io(&part))?;
        let sync = handle.try_clone().map_err(QueueError::io(&part))?;
        let len = Arc::new(AtomicU64::new(0));
        let counting = CountingFile {
            inner: BufWriter::with_capacity(1 << 16, handle),
            position: 0,
            len: Arc::clone(&len),
        };
        let writer =
            mcap::Writer::with_options(counting, self.write_options()).map_err(QueueError::mcap(&part))?;
        files::sync_dir(&dir)?;
        Ok(OpenFile {
            part,
            writer,
            sync,
            len,
            channels: HashMap::new(),
            first_log_ns,
            accounted_bytes: 0,
            chunk_payload_bytes: 0,
            chunk_first_log_ns: None,
            chunks_synced: 0,
        })
    }

    fn write_options(&self) -> mcap::WriteOptions {
        mcap::WriteOptions::new()
            .library(concat!("lookaround_queue ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(self.config.zstd_level)
            .compression_threads(0)
            .chunk_size(None)
    }

    /// Finishes the file in hand: summary, sync, rename to `*.mcap`.
    fn close_file(&mut self) -> Result<(), QueueError> {
        let Some(file) = self.file.take() else {
            return Ok(());
        };
        let counted = Arc::clone(&file.len);
        let accounted = file.accounted_bytes;
        let result = finish_file(file);
        let len = counted.load(Ordering::Relaxed);
        self.stats.bytes_written += len.saturating_sub(accounted);
        match result {
            Ok(()) => {
                self.complete_bytes += len;
                Ok(())
            }
            Err(e) => {
                self.stats.write_errors += 1;
                Err(e)
            }
        }
    }

    /// Drops the file in hand after an error, leaving its `.part` for recovery at the next open, or
    /// removing it if not one chunk of it was complete (nothing in it could be recovered).
    fn abandon_file(&mut self) {
        self.stats.write_errors += 1;
        if let Some(file) = self.file.take() {
            // into_inner skips the summary, so nothing more is written to a file that just failed.
            drop(file.writer.into_inner());
            // A removal that fails leaves the file to the next open, which removes it then.
            if file.chunks_synced == 0 && std::fs::remove_file(&file.part).is_ok() {
                self.stats.files_removed_empty += 1;
                let dir = file.part.parent().unwrap_or(Path::new("."));
                let _ = files::sync_dir(dir);
            }
        }
    }

    fn recover_leftovers(&mut self, before_recovery: &mut dyn FnMut(&Path, u64)) -> Result<(), QueueError> {
        let dir = self.config.dir.clone();
        for orphan in files::list(&dir, RECOVER)? {
            let part = files::with_suffix(&orphan, RECOVER, PART);
            if part.exists() {
                std::fs::remove_file(&orphan).map_err(QueueError::io(&orphan))?;
            } else {
                std::fs::rename(&orphan, &part).map_err(QueueError::io(&orphan))?;
            }
        }
        let limit = self.config.record_limit_bytes();
        let options = self
            .write_options()
            .compression_level(crate::recover::RECOVERY_ZSTD_LEVEL)
            .chunk_size(Some(self.config.chunk_bytes));
        for part in files::list(&dir, PART)? {
            let bytes = std::fs::metadata(&part).map_err(QueueError::io(&part))?.len();
            before_recovery(&part, bytes);
            let recovery = recover_part(&part, options.clone(), limit)?;
            match recovery {
                Recovery::Recovered { .. } => self.stats.files_recovered += 1,
                Recovery::SetAside { .. } => self.stats.files_set_aside += 1,
                Recovery::Removed { .. } => self.stats.files_recovered_empty += 1,
            }
            self.recoveries.push(recovery);
        }
        Ok(())
    }

    /// Deletes the oldest complete files until they, the file in hand and room for one more file fit
    /// `budget_bytes` (so the file started next cannot push the total over); the newest complete file is
    /// always kept.
    fn enforce_budget(&mut self) -> Result<(), QueueError> {
        let dir = self.config.dir.clone();
        let complete = files::list(&dir, COMPLETE)?;
        let mut sizes = Vec::with_capacity(complete.len());
        for path in &complete {
            let len = std::fs::metadata(path).map_err(QueueError::io(path))?.len();
            sizes.push(len);
        }
        let mut total: u64 = sizes.iter().sum::<u64>() + self.current_len();
        let mut deleted = 0;
        for (path, len) in complete.iter().zip(&sizes).take(complete.len().saturating_sub(1)) {
            if total + self.config.file_max_bytes <= self.config.budget_bytes {
                break;
            }
            std::fs::remove_file(path).map_err(QueueError::io(path))?;
            total -= len;
            deleted += 1;
        }
        if deleted > 0 {
            files::sync_dir(&dir)?;
        }
        self.stats.files_deleted_for_budget += deleted;
        self.complete_bytes = total - self.current_len();
        Ok(())
    }

    /// Whether recording may go on; stops (closing the file in hand) below the floor and resumes above the
    /// floor plus one file. A failed `statvfs` keeps the current state.
    fn check_disk(&mut self) -> bool {
        if self.config.free_floor_bytes == 0 {
            return true;
        }
        let Ok(free) = free_bytes(&self.config.dir) else {
            return !self.stats.low_disk;
        };
        if self.stats.low_disk {
            let resume_at = self
                .config
                .free_floor_bytes
                .saturating_add(self.config.file_max_bytes);
            if free >= resume_at {
                self.stats.low_disk = false;
            }
        } else if free < self.config.free_floor_bytes {
            self.stats.low_disk = true;
            self.stats.recording_stopped_low_disk += 1;
            // Closing writes the summary, a few KB; if even that fails the file is recovered at the next open.
            if self.close_file().is_err() {
                self.abandon_file();
            }
        }
        !self.stats.low_disk
    }
}

impl Drop for FrameQueue {
    fn drop(&mut self) {
        let _ = self.close_file();
    }
}

/// Finishes the open chunk (if any) and makes it durable.
fn finish_chunk(file: &mut OpenFile) -> Result<(), QueueError> {
    if file.chunk_first_log_ns.is_none() {
        return Ok(());
    }
    file.writer.flush().map_err(QueueError::mcap(&file.part))?;
    file.sync.sync_data().map_err(QueueError::io(&file.part))?;
    file.chunks_synced += 1;
    file.chunk_payload_bytes = 0;
    file.chunk_first_log_ns = None;
    Ok(())
}

/// Summary, footer, sync, rename `*.mcap.part` → `*.mcap`.
fn finish_file(mut file: OpenFile) -> Result<(), QueueError> {
    file.writer.finish().map_err(QueueError::mcap(&file.part))?;
    file.writer
        .into_inner()
        .flush()
        .map_err(QueueError::io(&file.part))?;
    file.sync.sync_all().map_err(QueueError::io(&file.part))?;
    let complete = files::with_suffix(&file.part, PART, COMPLETE);
    std::fs::rename(&file.part, &complete).map_err(QueueError::io(&file.part))?;
    let dir = file.part.parent().unwrap_or(Path::new("."));
    files::sync_dir(dir)
}

/// Free bytes for an unprivileged user on the filesystem holding `dir`.
pub fn free_bytes(dir: &Path) -> Result<u64, QueueError> {
    let stat = nix::sys::statvfs::statvfs(dir).map_err(|e| QueueError::io(dir)(std::io::Error::from(e)))?;
    Ok(stat.blocks_available().saturating_mul(stat.fragment_size()))
}
