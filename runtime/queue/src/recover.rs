//! Recovery of a file a crash left unfinished (`*.mcap.part`).
//!
//! The file is read front to back with the `mcap` crate's streaming reader, which needs no summary; a chunk's
//! messages are taken only once the whole chunk is present and its CRC matches, so a recovered file holds
//! exactly the messages of the complete chunks. They are rewritten, with their channels and schemas, into a
//! proper indexed file (`*.mcap.recover`, renamed to `*.mcap` once synced), then the `.part` is removed. A file
//! with not one readable message is removed if it simply ends early (an interrupted write left nothing
//! complete: a crash or a full disk before the first chunk was finished) and renamed to `*.mcap.corrupt`
//! if it is damaged (bad magic, a checksum that fails): set aside for a person, never deleted.
//!
//! Recovery recompresses at [`RECOVERY_ZSTD_LEVEL`] whatever level the file was written at, in chunks of
//! the configured `chunk_bytes`, so its time is bounded by the file's size (measured in the crate README:
//! at high levels recompressing at the writer's level took 28 times as long).

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};

use crate::error::QueueError;
use crate::files::{self, COMPLETE, CORRUPT, PART, RECOVER};
use crate::read;

/// The zstd level recovered files are rewritten at: the fastest, so that recovery (which runs before the
/// daemon is ready) takes time in proportion to the file's size, not to the writer's level.
pub const RECOVERY_ZSTD_LEVEL: u32 = 1;

/// What became of one unfinished file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Recovery {
    /// Its complete chunks were rewritten into this complete file.
    Recovered {
        /// The new `*.mcap`.
        path: PathBuf,
        /// Messages kept.
        messages: u64,
    },
    /// Nothing could be read; the file was renamed to this `*.mcap.corrupt`.
    SetAside {
        /// The `*.mcap.corrupt`.
        path: PathBuf,
    },
    /// It ended before any chunk was complete (nothing was ever recorded in it) and was removed.
    Removed {
        /// The `*.mcap.part` that is gone.
        path: PathBuf,
    },
}

/// Recovers `part` (a `*.mcap.part`) as the module doc says. `record_limit_bytes` bounds the size of any one
/// record (a chunk included) the reader will buffer. An error leaves `part` where it was.
pub fn recover_part(
    part: &Path,
    options: mcap::WriteOptions,
    record_limit_bytes: usize,
) -> Result<Recovery, QueueError> {
    let dir = part.parent().unwrap_or(Path::new("."));
    let out_path = files::with_suffix(part, PART, RECOVER);
    let out = File::create(&out_path).map_err(QueueError::io(&out_path))?;
    let sync = out.try_clone().map_err(QueueError::io(&out_path))?;
    let mut writer =
        mcap::Writer::with_options(BufWriter::new(out), options).map_err(QueueError::mcap(&out_path))?;
    let (messages, cut) = copy_readable(part, &mut writer, record_limit_bytes, &out_path)?;
    writer.finish().map_err(QueueError::mcap(&out_path))?;
    writer
        .into_inner()
        .flush()
        .and_then(|()| sync.sync_all())
        .map_err(QueueError::io(&out_path))?;
    if messages == 0 {
        std::fs::remove_file(&out_path).map_err(QueueError::io(&out_path))?;
        if cut {
            std::fs::remove_file(part).map_err(QueueError::io(part))?;
            files::sync_dir(dir)?;
            return Ok(Recovery::Removed {
                path: part.to_path_buf(),
            });
        }
        let corrupt = files::with_suffix(part, PART, CORRUPT);
        std::fs::rename(part, &corrupt).map_err(QueueError::io(part))?;
        files::sync_dir(dir)?;
        return Ok(Recovery::SetAside { path: corrupt });
    }
    let complete = files::with_suffix(part, PART, COMPLETE);
    std::fs::rename(&out_path, &complete).map_err(QueueError::io(&out_path))?;
    files::sync_dir(dir)?;
    std::fs::remove_file(part).map_err(QueueError::io(part))?;
    files::sync_dir(dir)?;
    Ok(Recovery::Recovered {
        path: complete,
        messages,
    })
}

/// Copies every message the reader can vouch for from `part` into `writer`; returns how many, and whether
/// the file ends early (cut inside a record, or clean) rather than being damaged. Stops quietly at the first
/// record that is cut off or fails its checksum: that is where the crash happened.
fn copy_readable(
    part: &Path,
    writer: &mut mcap::Writer<BufWriter<File>>,
    record_limit_bytes: usize,
    out_path: &Path,
) -> Result<(u64, bool), QueueError> {
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut messages = 0u64;
    let mut cut = false;
    let copied = read::read_records(part, record_limit_bytes, &mut cut, |record| {
        match record {
            Record::Schema { header, data } => {
                let id = writer
                    .add_schema(&header.name, &header.encoding, &data)
                    .map_err(QueueError::mcap(out_path))?;
                schemas.insert(header.id, id);
            }
            Record::Channel(channel) => {
                let schema_id = schemas.get(&channel.schema_id).copied().unwrap_or(0);
                let id = writer
                    .add_channel(
                        schema_id,
                        &channel.topic,
                        &channel.message_encoding,
                        &channel.metadata,
                    )
                    .map_err(QueueError::mcap(out_path))?;
                channels.insert(channel.id, id);
            }
            Record::Message { header, data } => {
                if let Some(&channel_id) = channels.get(&header.channel_id) {
                    let header = MessageHeader { channel_id, ..header };
                    writer
                        .write_to_known_channel(&header, &data)
                        .map_err(QueueError::mcap(out_path))?;
                    messages += 1;
                }
            }
            _ => {}
        }
        Ok(())
    })?;
    // How far the part could be read is the crash's business; an error writing the copy is ours.
    let end = copied?;
    Ok((messages, cut || end == read::End::Complete))
}
