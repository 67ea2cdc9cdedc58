//! Reading back what [`crate::recorder`] wrote, for people and for the nightly job (`lookaround queue`):
//! the sessions with their keyframe counts, sizes and time ranges; every file read through with its chunk
//! CRCs and every message decoded with our types; one session's keyframes exported as PNG (colour RGB8,
//! depth 16-bit in the camera's units and a coloured view of it) and JSON lines (poses, detections, map snapshots).
//!
//! Not for: writing (the recorder) or the MCAP format itself (`lookaround_queue`).

use std::fs;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};

use lcm_types::Message;
use lcm_types::codec::{Field as _, JsonStyle};
use lcm_types::lookaround::{Detections, MapSnapshot, Odometry, RgbdFrame};
use lookaround_queue::{End, FileInfo, FileState, MessageView, QueueError, Session};
use serde_json::{Value, json};

use crate::recorder::{DETECTIONS_TOPIC, MAP_TOPIC, ODOMETRY_TOPIC, RGBD_TOPIC};

/// Why the queue could not be read back or exported.
#[derive(Debug, thiserror::Error)]
pub enum RecordingsError {
    #[error("{}: no such queue directory (give --dir or --config)", dir.display())]
    NoDir { dir: PathBuf },
    #[error("{}: the queue holds no session", dir.display())]
    Empty { dir: PathBuf },
    #[error("no session {name:?} in {}; there are: {there:?}", dir.display())]
    NoSession {
        dir: PathBuf,
        name: String,
        there: Vec<String>,
    },
    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: QueueError },
    #[error(transparent)]
    Queue(#[from] QueueError),
    #[error("{}: the output directory is not empty", out.display())]
    NotEmpty { out: PathBuf },
    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error("cannot encode {}: {source}", path.display())]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
}

fn write_error(path: &Path) -> impl FnOnce(std::io::Error) -> RecordingsError + '_ {
    move |source| RecordingsError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// The sessions in `dir`, oldest first.
pub fn sessions(dir: &Path) -> Result<Vec<Session>, RecordingsError> {
    if !dir.is_dir() {
        return Err(RecordingsError::NoDir { dir: dir.into() });
    }
    Ok(lookaround_queue::sessions(dir)?)
}

/// The session called `name` in `dir`, or the newest for `latest`; the error lists what there is.
pub fn find_session(dir: &Path, name: &str) -> Result<Session, RecordingsError> {
    let mut all = sessions(dir)?;
    if name == "latest" {
        return all
            .pop()
            .ok_or_else(|| RecordingsError::Empty { dir: dir.into() });
    }
    let there: Vec<String> = all.iter().map(|s| s.name.clone()).collect();
    all.into_iter()
        .find(|s| s.name == name)
        .ok_or_else(|| RecordingsError::NoSession {
            dir: dir.into(),
            name: name.into(),
            there,
        })
}

/// `2026-12-15 01:10:00.123` (UTC) of a log time.
fn utc(unix_ns: u64) -> String {
    lookaround_queue::files::utc_display(i64::try_from(unix_ns).unwrap_or(i64::MAX))
}

/// Whether the error is a file that went away while we looked (the daemon renamed or deleted it).
fn vanished(e: &QueueError) -> bool {
    matches!(e, QueueError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
}

fn state_name(info: &FileInfo) -> &'static str {
    match (info.state, &info.stopped) {
        (FileState::Complete, None) => "complete",
        (FileState::Complete, Some(_)) => "damaged",
        (FileState::Part, _) => "unfinished",
        (FileState::Corrupt, _) => "set aside",
    }
}

/// One session as `lookaround queue list` shows it.
#[derive(Debug, Clone)]
pub struct Listing {
    pub session: Session,
    /// Its files that were still there when read (a live queue renames and deletes them).
    pub files: Vec<FileInfo>,
    pub keyframes: u64,
    pub snapshots: u64,
    pub bytes: u64,
    /// Log times of its first and last message, ns.
    pub time_range_ns: Option<(u64, u64)>,
}

impl Listing {
    /// The session as one JSON object (`lookaround queue list --json`).
    pub fn to_json(&self) -> Value {
        json!({
            "session": self.session.name,
            "keyframes": self.keyframes,
            "map_snapshots": self.snapshots,
            "bytes": self.bytes,
            "time_range_ns": self.time_range_ns,
            "files": self.files,
        })
    }

    /// The session's line, then one per file.
    pub fn lines(&self) -> Vec<String> {
        let range = self.time_range_ns.map_or("no messages".into(), |(a, b)| {
            format!("{} .. {} UTC", utc(a), utc(b))
        });
        let mut lines = vec![format!(
            "{}  {} file(s)  {} keyframes  {} map snapshots  {:.1} MB  {range}",
            self.session.name,
            self.files.len(),
            self.keyframes,
            self.snapshots,
            self.bytes as f64 / 1e6,
        )];
        for f in &self.files {
            let name = f.path.file_name().and_then(|n| n.to_str()).unwrap_or("?");
            lines.push(format!(
                "  {name}  {}  {} keyframes  {} messages  {:.1} MB  {}{}",
                state_name(f),
                f.count(RGBD_TOPIC),
                f.messages(),
                f.bytes as f64 / 1e6,
                f.time_range_ns
                    .map_or("-".into(), |(a, b)| format!("{} .. {}", utc(a), utc(b))),
                f.stopped
                    .as_ref()
                    .map(|r| format!("  (read up to: {r})"))
                    .unwrap_or_default()
            ));
        }
        lines
    }
}

/// Every session in `dir`, its files inspected (records up to `limit` bytes).
pub fn list(dir: &Path, limit: usize) -> Result<Vec<Listing>, RecordingsError> {
    let mut out = Vec::new();
    for session in sessions(dir)? {
        let mut files = Vec::with_capacity(session.files.len());
        for path in &session.files {
            match lookaround_queue::inspect(path, limit) {
                Ok(info) => files.push(info),
                // A live queue: the daemon finished (renamed) or deleted the file since the listing.
                Err(e) if vanished(&e) => {}
                Err(e) => return Err(e.into()),
            }
        }
        out.push(Listing {
            keyframes: files.iter().map(|f| f.count(RGBD_TOPIC)).sum(),
            snapshots: files.iter().map(|f| f.count(MAP_TOPIC)).sum(),
            bytes: files.iter().map(|f| f.bytes).sum(),
            time_range_ns: files
                .iter()
                .filter_map(|f| f.time_range_ns)
                .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1))),
            session,
            files,
        });
    }
    Ok(out)
}

/// What is wrong with one message, if anything: an unknown type, a fingerprint that disagrees with the
/// channel's or the registry's, bytes that do not decode.
fn check_message(m: &MessageView<'_>) -> Result<(), String> {
    let info = lcm_types::registry()
        .iter()
        .find(|t| t.name == m.type_name)
        .ok_or_else(|| format!("`{}` on {} is not one of our types", m.type_name, m.topic))?;
    if m.fingerprint != Some(info.fingerprint) {
        return Err(format!(
            "{}: channel metadata fingerprint {:?} is not {}'s 0x{:016x}",
            m.topic,
            m.fingerprint.map(|f| format!("0x{f:016x}")),
            info.name,
            info.fingerprint
        ));
    }
    (info.decode_json)(m.data)
        .map(drop)
        .map_err(|e| format!("{} at {} ns: {e}", m.topic, m.log_time_ns))
}

/// What verifying one file found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Verdict {
    /// The line for people (`ok`, `unfinished`, `BAD` or `gone`, then the file and why).
    pub line: String,
    /// Whether the file fails verification.
    pub bad: bool,
}

/// Reads `path` through (chunk CRCs; records up to `limit` bytes) and decodes every message.
pub fn verify_file(path: &Path, limit: usize) -> Result<Verdict, RecordingsError> {
    let mut messages = 0u64;
    let mut errors: Vec<String> = Vec::new();
    let end = lookaround_queue::read_messages::<std::convert::Infallible>(path, limit, |m| {
        messages += 1;
        if let Err(e) = check_message(&m)
            && errors.len() < 5
        {
            errors.push(e);
        }
        Ok(())
    });
    let name = path.display();
    let end = match end {
        Err(e) if vanished(&e) => {
            return Ok(Verdict {
                line: format!("gone      {name}: renamed or deleted by the daemon while verifying"),
                bad: false,
            });
        }
        Err(source) => {
            return Err(RecordingsError::Read {
                path: path.into(),
                source,
            });
        }
        Ok(Ok(end)) => end,
        Ok(Err(never)) => match never {},
    };
    let unfinished = path.to_string_lossy().ends_with(lookaround_queue::files::PART);
    let (line, bad) = match (&end, errors.is_empty()) {
        (End::Complete, true) => (format!("ok        {name}: {messages} messages"), false),
        (End::Stopped { reason }, true) if unfinished => (
            format!(
                "unfinished {name}: {messages} messages readable, then {reason} \
                 (being written, or left by a crash: recovered when the daemon next starts)"
            ),
            false,
        ),
        (End::Stopped { reason }, true) => (
            format!("BAD       {name}: {messages} messages readable, then {reason}"),
            true,
        ),
        (_, false) => (
            format!("BAD       {name}: {messages} messages; {}", errors.join("; ")),
            true,
        ),
    };
    Ok(Verdict { line, bad })
}

/// Everything exported: arrays whole, floats in shortest form.
const EXPORT_JSON: JsonStyle = JsonStyle {
    max_array: usize::MAX,
    max_struct_array: usize::MAX,
    exact_floats: false,
};

/// Records skipped in an export that are named in its `session.json`, at most.
const MAX_SKIPPED_NAMED: usize = 100;

/// One keyframe being put together from its records (odometry, frame, detections share a log time).
#[derive(Default)]
struct Pending {
    frame: Option<RgbdFrame>,
    odometry: Option<Odometry>,
    detections: Option<Detections>,
}

/// What an export wrote.
#[derive(Debug, Clone, Default)]
pub struct Exported {
    pub keyframes: u64,
    pub snapshots: u64,
    /// Records not exported and why (the first [`MAX_SKIPPED_NAMED`]).
    pub skipped: Vec<String>,
}

struct Exporter {
    out: PathBuf,
    frames: BufWriter<fs::File>,
    maps: BufWriter<fs::File>,
    pending: Pending,
    done: Exported,
}

/// A JSON value and a newline onto `w`.
fn json_line(w: &mut impl std::io::Write, value: &Value) -> std::io::Result<()> {
    serde_json::to_writer(&mut *w, value)?;
    w.write_all(b"\n")
}

impl Exporter {
    fn new(out: &Path) -> Result<Self, RecordingsError> {
        let not_empty = fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
        if not_empty {
            return Err(RecordingsError::NotEmpty { out: out.into() });
        }
        for sub in ["rgb", "depth", "depth_view"] {
            fs::create_dir_all(out.join(sub)).map_err(write_error(out))?;
        }
        let create = |name: &str| -> Result<BufWriter<fs::File>, RecordingsError> {
            let path = out.join(name);
            Ok(BufWriter::new(
                fs::File::create(&path).map_err(write_error(&path))?,
            ))
        };
        Ok(Self {
            out: out.to_path_buf(),
            frames: create("frames.jsonl")?,
            maps: create("maps.jsonl")?,
            pending: Pending::default(),
            done: Exported::default(),
        })
    }

    fn skip(&mut self, why: String) {
        if self.done.skipped.len() < MAX_SKIPPED_NAMED {
            self.done.skipped.push(why);
        }
    }

    fn message(&mut self, m: &MessageView<'_>) -> Result<(), RecordingsError> {
        match m.topic {
            ODOMETRY_TOPIC => match Odometry::decode(m.data) {
                Ok(odometry) => {
                    if self.pending.frame.is_some() {
                        self.flush()?;
                    }
                    self.pending.odometry = Some(odometry);
                }
                Err(e) => self.skip(format!("odometry at {} ns: {e}", m.log_time_ns)),
            },
            RGBD_TOPIC => match RgbdFrame::decode(m.data) {
                Ok(frame) => {
                    if self.pending.frame.is_some() {
                        self.flush()?;
                    }
                    self.pending.frame = Some(frame);
                }
                Err(e) => self.skip(format!("frame at {} ns: {e}", m.log_time_ns)),
            },
            DETECTIONS_TOPIC => match Detections::decode(m.data) {
                Ok(d) => self.pending.detections = Some(d),
                Err(e) => self.skip(format!("detections at {} ns: {e}", m.log_time_ns)),
            },
            MAP_TOPIC => match MapSnapshot::decode(m.data) {
                Ok(snapshot) => {
                    json_line(&mut self.maps, &snapshot.to_json_with(&EXPORT_JSON))
                        .map_err(write_error(&self.out.join("maps.jsonl")))?;
                    self.done.snapshots += 1;
                }
                Err(e) => self.skip(format!("map snapshot at {} ns: {e}", m.log_time_ns)),
            },
            other => self.skip(format!("topic {other} is not exported")),
        }
        Ok(())
    }

    /// Writes the keyframe in hand (if it has a frame) and starts the next.
    fn flush(&mut self) -> Result<(), RecordingsError> {
        let pending = std::mem::take(&mut self.pending);
        let Some(frame) = pending.frame else {
            return Ok(());
        };
        let (w, h) = (frame.width, frame.height);
        let pixels = usize::try_from(w).unwrap_or(0) * usize::try_from(h).unwrap_or(0);
        if pixels == 0 || frame.color_rgb8.len() != pixels * 3 || frame.depth_z16.len() != pixels * 2 {
            self.skip(format!(
                "frame {}: {w}x{h} with {} colour and {} depth bytes",
                frame.sequence,
                frame.color_rgb8.len(),
                frame.depth_z16.len()
            ));
            return Ok(());
        }
        let index = self.done.keyframes;
        let rgb = format!("rgb/{index:06}.png");
        let depth = format!("depth/{index:06}.png");
        let size = (w as u32, h as u32);
        write_png(
            &self.out.join(&rgb),
            size,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &frame.color_rgb8,
        )?;
        // PNG keeps 16-bit samples big-endian; the camera's z16 is little-endian.
        let depth_be: Vec<u8> = frame
            .depth_z16
            .chunks_exact(2)
            .flat_map(|p| [p[1], p[0]])
            .collect();
        write_png(
            &self.out.join(&depth),
            size,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &depth_be,
        )?;
        let depth_view = format!("depth_view/{index:06}.png");
        write_png(
            &self.out.join(&depth_view),
            size,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &depth_colours(&frame.depth_z16, frame.depth_scale_m),
        )?;
        if let Some(d) = &pending.detections
            && d.frame_sequence != frame.sequence
        {
            self.skip(format!(
                "detections of frame {} stored with frame {}",
                d.frame_sequence, frame.sequence
            ));
        }
        let line = json!({
            "index": index,
            "sequence": frame.sequence,
            "stamp_ns": frame.stamp_ns,
            "rgb": rgb,
            "depth": depth,
            "depth_view": depth_view,
            "width": w,
            "height": h,
            "fx_px": frame.fx_px,
            "fy_px": frame.fy_px,
            "cx_px": frame.cx_px,
            "cy_px": frame.cy_px,
            "depth_scale_m": frame.depth_scale_m,
            "frame_id": frame.frame_id,
            "base_frame_id": frame.base_frame_id,
            "base_from_camera": frame.base_from_camera.to_json_with(&EXPORT_JSON),
            "odometry": pending.odometry.map_or(Value::Null, |o| o.to_json_with(&EXPORT_JSON)),
            "detections": pending.detections.map_or(Value::Null, |d| d.to_json_with(&EXPORT_JSON)),
        });
        json_line(&mut self.frames, &line).map_err(write_error(&self.out.join("frames.jsonl")))?;
        self.done.keyframes += 1;
        Ok(())
    }
}

/// Depth for people: each z16 sample (little-endian, metres = value × `scale_m`) coloured from near (red,
/// [`DEPTH_VIEW_NEAR_M`]) through yellow, green and cyan to far (blue, [`DEPTH_VIEW_FAR_M`]); no measurement
/// is black. The 16-bit PNG beside it keeps the values; this one is for looking at.
fn depth_colours(z16: &[u8], scale_m: f64) -> Vec<u8> {
    const STOPS: [[f64; 3]; 5] = [
        [230.0, 30.0, 30.0],
        [240.0, 220.0, 40.0],
        [40.0, 200.0, 60.0],
        [40.0, 200.0, 230.0],
        [40.0, 40.0, 200.0],
    ];
    let mut out = Vec::with_capacity(z16.len() / 2 * 3);
    for p in z16.chunks_exact(2) {
        let raw = u16::from_le_bytes([p[0], p[1]]);
        if raw == 0 {
            out.extend_from_slice(&[0, 0, 0]);
            continue;
        }
        let m = f64::from(raw) * scale_m;
        let t = ((m - DEPTH_VIEW_NEAR_M) / (DEPTH_VIEW_FAR_M - DEPTH_VIEW_NEAR_M)).clamp(0.0, 1.0) * 4.0;
        let i = (t.floor() as usize).min(3);
        let f = t - i as f64;
        for (a, b) in STOPS[i].iter().zip(&STOPS[i + 1]) {
            out.push((a + (b - a) * f).round() as u8);
        }
    }
    out
}

/// The near and far ends of the depth view's colours, metres.
pub const DEPTH_VIEW_NEAR_M: f64 = 0.3;
pub const DEPTH_VIEW_FAR_M: f64 = 8.0;

fn write_png(
    path: &Path,
    (width, height): (u32, u32),
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), RecordingsError> {
    let file = fs::File::create(path).map_err(write_error(path))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    encoder.set_compression(png::Compression::Fast);
    let png = |source| RecordingsError::Png {
        path: path.into(),
        source,
    };
    let mut writer = encoder.write_header().map_err(png)?;
    writer.write_image_data(data).map_err(png)?;
    writer.finish().map_err(png)
}

/// Writes `session`'s keyframes (records up to `limit` bytes) into `out` (created; must be empty or
/// absent): `rgb/`, `depth/`, `frames.jsonl`, `maps.jsonl` and a `session.json` summary.
pub fn export(session: &Session, limit: usize, out: &Path) -> Result<Exported, RecordingsError> {
    let mut exporter = Exporter::new(out)?;
    let mut stopped = Vec::new();
    for path in &session.files {
        let end =
            lookaround_queue::read_messages(path, limit, |m| exporter.message(&m)).map_err(|source| {
                RecordingsError::Read {
                    path: path.clone(),
                    source,
                }
            })??;
        if let End::Stopped { reason } = end {
            stopped.push(format!("{}: {reason}", path.display()));
        }
    }
    exporter.flush()?;
    let out_of = |name: &str| out.join(name);
    exporter
        .frames
        .flush()
        .map_err(write_error(&out_of("frames.jsonl")))?;
    exporter
        .maps
        .flush()
        .map_err(write_error(&out_of("maps.jsonl")))?;
    let done = exporter.done;
    let summary = json!({
        "session": session.name,
        "files": session.files,
        "keyframes": done.keyframes,
        "map_snapshots": done.snapshots,
        "skipped": done.skipped,
        "files_read_partly": stopped,
    });
    let path = out.join("session.json");
    let text = serde_json::to_vec_pretty(&summary).unwrap_or_default();
    fs::write(&path, text).map_err(write_error(&path))?;
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_depth_view_colours_near_red_far_blue_and_nothing_black() {
        let scale = 0.001;
        let samples: Vec<u8> = [0u16, 300, 8000, 20_000]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let rgb = depth_colours(&samples, scale);
        assert_eq!(rgb.len(), 12);
        assert_eq!(&rgb[0..3], &[0, 0, 0], "no measurement");
        assert_eq!(&rgb[3..6], &[230, 30, 30], "0.3 m: near");
        assert_eq!(&rgb[6..9], &[40, 40, 200], "8 m: far");
        assert_eq!(&rgb[9..12], &[40, 40, 200], "beyond far: far");
    }
}
