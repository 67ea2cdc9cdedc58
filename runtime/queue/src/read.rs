//! Reading the queue back: every message of a file in order, a file's summary, and the sessions of a
//! directory.
//!
//! Files are read front to back with the `mcap` crate's streaming reader, so neither a summary nor the whole
//! file in memory is needed, and a `*.mcap.part` a crash left behind reads as far as its last complete chunk.
//! Every chunk's CRC is checked before its messages are handed out; no record larger than the caller's limit
//! (`QueueConfig::record_limit_bytes`) is buffered, so a damaged length field cannot make the reader allocate
//! without bound.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::error::QueueError;
use crate::files::{self, COMPLETE, CORRUPT, FINGERPRINT_KEY, PART};

/// Largest read handed to the reader at once, bytes.
const READ_BYTES: usize = 1 << 20;

/// One message as read from a file.
#[derive(Debug, Clone, Copy)]
pub struct MessageView<'a> {
    /// The MCAP topic (our LCM channel name).
    pub topic: &'a str,
    /// The schema name: the full LCM type name, `lookaround.rgbd_frame_t`.
    pub type_name: &'a str,
    /// The fingerprint the channel's metadata declares, if it declares one that parses.
    pub fingerprint: Option<u64>,
    /// Log time, nanoseconds since the Unix epoch.
    pub log_time_ns: u64,
    /// The LCM encoding, fingerprint first.
    pub data: &'a [u8],
}

/// How far a file could be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum End {
    /// To its end: every record present and every checksum right.
    Complete,
    /// Up to a record that is cut off or damaged (what a crash leaves): the messages before it were read.
    Stopped {
        /// What the reader found.
        reason: String,
    },
}

/// Hands every record of `path` (schemas, channels, messages, ...) to `each` in file order, as
/// [`read_messages`] does for messages; shared with the recovery of unfinished files. `cut` is set when
/// the reading stopped because the file ends inside a record (what an interrupted write leaves), as
/// opposed to damage.
pub(crate) fn read_records<E>(
    path: &Path,
    record_limit_bytes: usize,
    cut: &mut bool,
    mut each: impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<Result<End, E>, QueueError> {
    let mut input = File::open(path).map_err(QueueError::io(path))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(record_limit_bytes),
    );
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Err(e) => {
                // EOF inside a chunk shows as the chunk ending early.
                *cut = matches!(e, mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc);
                return Ok(Ok(End::Stopped {
                    reason: e.to_string(),
                }));
            }
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need.clamp(1, READ_BYTES));
                let read = input.read(buf).map_err(QueueError::io(path))?;
                reader.notify_read(read);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
        };
        match mcap::parse_record(opcode, data) {
            Ok(record) => {
                if let Err(e) = each(record) {
                    return Ok(Err(e));
                }
            }
            Err(e) => {
                return Ok(Ok(End::Stopped {
                    reason: e.to_string(),
                }));
            }
        }
    }
    Ok(Ok(End::Complete))
}

/// Reads every message of `path` in file order and hands it to `each`; stops at the first error `each`
/// returns. Returns how far the file could be read: a cut-off or damaged record (or one larger than
/// `record_limit_bytes`) ends the reading without an error, since what came before it is good.
pub fn read_messages<E>(
    path: &Path,
    record_limit_bytes: usize,
    mut each: impl FnMut(MessageView<'_>) -> Result<(), E>,
) -> Result<Result<End, E>, QueueError> {
    /// Why the record walk stopped early: the caller's error, or a message on no declared channel.
    enum Stop<E> {
        Caller(E),
        Undeclared(u16),
    }
    // Schema id -> name; channel id -> (topic, schema name, fingerprint).
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, (String, String, Option<u64>)> = HashMap::new();
    let walked = read_records(path, record_limit_bytes, &mut false, |record| {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(channel) => {
                let type_name = schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                let fingerprint = channel
                    .metadata
                    .get(FINGERPRINT_KEY)
                    .and_then(|v| u64::from_str_radix(v.trim_start_matches("0x"), 16).ok());
                channels.insert(channel.id, (channel.topic, type_name, fingerprint));
            }
            Record::Message { header, data } => {
                let Some((topic, type_name, fingerprint)) = channels.get(&header.channel_id) else {
                    return Err(Stop::Undeclared(header.channel_id));
                };
                let view = MessageView {
                    topic,
                    type_name,
                    fingerprint: *fingerprint,
                    log_time_ns: header.log_time,
                    data: &data,
                };
                each(view).map_err(Stop::Caller)?;
            }
            _ => {}
        }
        Ok(())
    })?;
    Ok(match walked {
        Ok(end) => Ok(end),
        Err(Stop::Caller(e)) => Err(e),
        Err(Stop::Undeclared(id)) => Ok(End::Stopped {
            reason: format!("message on undeclared channel {id}"),
        }),
    })
}

/// The state a file's name says it is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FileState {
    /// `*.mcap`: closed with its summary.
    Complete,
    /// `*.mcap.part`: being written, or left by a crash (recovered when the daemon next starts).
    Part,
    /// `*.mcap.corrupt`: set aside because nothing in it could be read.
    Corrupt,
}

/// Messages of one topic in a file.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct TopicCount {
    /// The schema (LCM type) name.
    pub type_name: String,
    /// Messages.
    pub messages: u64,
}

/// What a file holds.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FileInfo {
    /// The file.
    pub path: PathBuf,
    /// Its state by name.
    pub state: FileState,
    /// Size on disk, bytes.
    pub bytes: u64,
    /// Messages per topic.
    pub topics: BTreeMap<String, TopicCount>,
    /// Log time of the earliest and latest message, ns since the Unix epoch (None without messages).
    pub time_range_ns: Option<(u64, u64)>,
    /// Why reading stopped before the end (a crash's cut, damage), if it did.
    pub stopped: Option<String>,
}

impl FileInfo {
    /// Messages of `topic`.
    pub fn count(&self, topic: &str) -> u64 {
        self.topics.get(topic).map_or(0, |t| t.messages)
    }

    /// All messages.
    pub fn messages(&self) -> u64 {
        self.topics.values().map(|t| t.messages).sum()
    }
}

/// Reads `path` through and summarises it (its state from its name); `record_limit_bytes` as for
/// [`read_messages`].
pub fn inspect(path: &Path, record_limit_bytes: usize) -> Result<FileInfo, QueueError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let state = if name.ends_with(PART) {
        FileState::Part
    } else if name.ends_with(CORRUPT) {
        FileState::Corrupt
    } else {
        FileState::Complete
    };
    let bytes = std::fs::metadata(path).map_err(QueueError::io(path))?.len();
    let mut topics: BTreeMap<String, TopicCount> = BTreeMap::new();
    let mut range: Option<(u64, u64)> = None;
    let end = read_messages::<std::convert::Infallible>(path, record_limit_bytes, |m| {
        let entry = topics.entry(m.topic.to_string()).or_insert_with(|| TopicCount {
            type_name: m.type_name.to_string(),
            messages: 0,
        });
        entry.messages += 1;
        range = Some(range.map_or((m.log_time_ns, m.log_time_ns), |(lo, hi)| {
            (lo.min(m.log_time_ns), hi.max(m.log_time_ns))
        }));
        Ok(())
    })?;
    let stopped = match end {
        Ok(End::Complete) => None,
        Ok(End::Stopped { reason }) => Some(reason),
        Err(never) => match never {},
    };
    Ok(FileInfo {
        path: path.to_path_buf(),
        state,
        bytes,
        topics,
        time_range_ns: range,
        stopped,
    })
}

/// One session: the files of one daemon run, oldest first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Session {
    /// `session-<start>`, the files' common prefix.
    pub name: String,
    /// Its files (complete, unfinished and set aside), oldest first.
    pub files: Vec<PathBuf>,
}

/// The sessions in `dir`, oldest first.
pub fn sessions(dir: &Path) -> Result<Vec<Session>, QueueError> {
    let mut by_name: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for suffix in [COMPLETE, PART, CORRUPT] {
        for path in files::list(dir, suffix)? {
            if let Some(session) = session_of(&path) {
                by_name.entry(session.to_string()).or_default().push(path);
            }
        }
    }
    Ok(group(by_name))
}

/// The session a queue file belongs to: `session-<start>-<seq>.mcap` (or `.mcap.part`, `.mcap.corrupt`)
/// belongs to `session-<start>`, what comes before the last '-'. None for a name of another shape.
pub fn session_of(path: &Path) -> Option<&str> {
    let name = path.file_name()?.to_str()?;
    [COMPLETE, PART, CORRUPT]
        .iter()
        .find_map(|suffix| name.strip_suffix(suffix))
        .and_then(|s| s.rsplit_once('-'))
        .map(|(session, _seq)| session)
}

/// `files` (queue files from anywhere) as sessions, oldest first; a file whose name is not a queue file's
/// is a session of its own, named by its file name.
pub fn sessions_of_files(files: &[PathBuf]) -> Vec<Session> {
    let mut by_name: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for path in files {
        let name = session_of(path).map(str::to_string).unwrap_or_else(|| {
            path.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        });
        by_name.entry(name).or_default().push(path.clone());
    }
    group(by_name)
}

fn group(by_name: BTreeMap<String, Vec<PathBuf>>) -> Vec<Session> {
    by_name
        .into_iter()
        .map(|(name, mut files)| {
            files.sort();
            Session { name, files }
        })
        .collect()
}
