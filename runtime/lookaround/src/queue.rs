//! `lookaround queue`: the frame queue for people and for Python. `list` shows sessions and files with their
//! keyframe counts, sizes and time ranges; `verify` reads every file through, checks every chunk's CRC and
//! decodes every message with our types; `export` writes one session's keyframes as PNG (colour RGB8, depth
//! 16-bit in the camera's units) and JSON lines (poses, detections, map snapshots).

use std::fs;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use lcm_types::Message;
use lcm_types::codec::{Field, JsonStyle};
use lcm_types::lookaround::{Detections, MapSnapshot, Odometry, RgbdFrame};
use lookaround_queue::{End, FileInfo, FileState, Session};
use serde_json::{Value, json};

use crate::config::Config;
use crate::recorder::{DETECTIONS_TOPIC, MAP_TOPIC, ODOMETRY_TOPIC, RGBD_TOPIC};

/// Arguments of `lookaround queue`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: QueueCommand,
}

/// Where the queue is: `--dir`, else `[queue] dir` of `--config`, else the default directory.
#[derive(Debug, clap::Args)]
struct Where {
    /// The queue directory.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Configuration file whose `[queue] dir` to use.
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Debug, clap::Subcommand)]
enum QueueCommand {
    /// Sessions and files: keyframes, map snapshots, size, time range, state.
    List {
        #[command(flatten)]
        at: Where,
        /// One JSON document instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Read every file through (chunk CRCs), decode every message; exit status 1 if anything is wrong.
    Verify {
        #[command(flatten)]
        at: Where,
        /// Files to verify (default: every file of the queue).
        files: Vec<PathBuf>,
    },
    /// Write one session's keyframes as PNG and JSON lines into a directory.
    Export {
        #[command(flatten)]
        at: Where,
        /// The session (`session-20261215T011000Z`, as `list` prints it) or `latest`.
        #[arg(long, default_value = "latest")]
        session: String,
        /// Output directory (created; must be empty or absent).
        #[arg(long)]
        out: PathBuf,
    },
}

/// `lookaround queue`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        QueueCommand::List { at, json } => list(at.resolve()?, *json),
        QueueCommand::Verify { at, files } => verify(at.resolve()?, files),
        QueueCommand::Export { at, session, out } => export(at.resolve()?, session, out),
    }
}

impl Where {
    /// The directory, and the largest record its readers buffer (from the configuration's file size).
    fn resolve(&self) -> anyhow::Result<(PathBuf, usize)> {
        let config = Config::load_or_default(self.config.as_deref())?
            .queue
            .unwrap_or_default();
        let limit = config.record_limit_bytes();
        Ok((self.dir.clone().unwrap_or(config.dir), limit))
    }
}

fn sessions(dir: &Path) -> anyhow::Result<Vec<Session>> {
    if !dir.is_dir() {
        bail!(
            "{}: no such queue directory (give --dir or --config)",
            dir.display()
        );
    }
    Ok(lookaround_queue::sessions(dir)?)
}

/// The session called `name` in `dir`, or the newest for `latest`; the error lists what there is.
pub fn find_session(dir: &Path, name: &str) -> anyhow::Result<Session> {
    let mut all = sessions(dir)?;
    if name == "latest" {
        return all
            .pop()
            .with_context(|| format!("{}: the queue holds no session", dir.display()));
    }
    let names: Vec<String> = all.iter().map(|s| s.name.clone()).collect();
    all.into_iter()
        .find(|s| s.name == name)
        .with_context(|| format!("no session {name:?} in {}; there are: {names:?}", dir.display()))
}

/// `2026-12-15 01:10:00.123` (UTC) of a log time.
fn utc(unix_ns: u64) -> String {
    lookaround_queue::files::utc_display(i64::try_from(unix_ns).unwrap_or(i64::MAX))
}

/// Whether the error is a file that went away while we looked (the daemon renamed or deleted it).
fn vanished(e: &lookaround_queue::QueueError) -> bool {
    matches!(e, lookaround_queue::QueueError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
}

fn state_name(info: &FileInfo) -> &'static str {
    match (info.state, &info.stopped) {
        (FileState::Complete, None) => "complete",
        (FileState::Complete, Some(_)) => "damaged",
        (FileState::Part, _) => "unfinished",
        (FileState::Corrupt, _) => "set aside",
    }
}

fn list((dir, limit): (PathBuf, usize), as_json: bool) -> anyhow::Result<()> {
    let mut doc = Vec::new();
    let mut out = std::io::stdout().lock();
    for session in sessions(&dir)? {
        let mut infos = Vec::with_capacity(session.files.len());
        for path in &session.files {
            match lookaround_queue::inspect(path, limit) {
                Ok(info) => infos.push(info),
                // A live queue: the daemon finished (renamed) or deleted the file since the listing.
                Err(e) if vanished(&e) => {}
                Err(e) => return Err(e.into()),
            }
        }
        let keyframes: u64 = infos.iter().map(|f| f.count(RGBD_TOPIC)).sum();
        let snapshots: u64 = infos.iter().map(|f| f.count(MAP_TOPIC)).sum();
        let bytes: u64 = infos.iter().map(|f| f.bytes).sum();
        let range = infos
            .iter()
            .filter_map(|f| f.time_range_ns)
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
        if as_json {
            doc.push(json!({
                "session": session.name,
                "keyframes": keyframes,
                "map_snapshots": snapshots,
                "bytes": bytes,
                "time_range_ns": range,
                "files": infos,
            }));
            continue;
        }
        writeln!(
            out,
            "{}  {} file(s)  {keyframes} keyframes  {snapshots} map snapshots  {:.1} MB  {}",
            session.name,
            infos.len(),
            bytes as f64 / 1e6,
            range.map_or("no messages".into(), |(a, b)| format!(
                "{} .. {} UTC",
                utc(a),
                utc(b)
            ))
        )?;
        for f in &infos {
            let name = f.path.file_name().and_then(|n| n.to_str()).unwrap_or("?");
            writeln!(
                out,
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
            )?;
        }
    }
    if as_json {
        writeln!(out, "{}", serde_json::to_string_pretty(&doc)?)?;
    }
    Ok(())
}

/// What is wrong with one message, if anything: an unknown type, a fingerprint that disagrees with the
/// channel's or the registry's, bytes that do not decode.
fn check_message(m: &lookaround_queue::MessageView<'_>) -> Result<(), String> {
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

fn verify((dir, limit): (PathBuf, usize), files: &[PathBuf]) -> anyhow::Result<()> {
    let files: Vec<PathBuf> = if files.is_empty() {
        sessions(&dir)?.into_iter().flat_map(|s| s.files).collect()
    } else {
        files.to_vec()
    };
    let mut bad = 0usize;
    for path in &files {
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
        let end = match end {
            Err(e) if vanished(&e) => {
                println!(
                    "gone      {}: renamed or deleted by the daemon while verifying",
                    path.display()
                );
                continue;
            }
            other => other.with_context(|| format!("cannot read {}", path.display()))?,
        };
        let end = match end {
            Ok(end) => end,
            Err(never) => match never {},
        };
        let name = path.display();
        let unfinished = path.to_string_lossy().ends_with(lookaround_queue::files::PART);
        let verdict = match (&end, errors.is_empty()) {
            (End::Complete, true) => format!("ok        {name}: {messages} messages"),
            (End::Stopped { reason }, true) if unfinished => format!(
                "unfinished {name}: {messages} messages readable, then {reason} \
                 (being written, or left by a crash: recovered when the daemon next starts)"
            ),
            (End::Stopped { reason }, true) => {
                bad += 1;
                format!("BAD       {name}: {messages} messages readable, then {reason}")
            }
            (_, false) => {
                bad += 1;
                format!("BAD       {name}: {messages} messages; {}", errors.join("; "))
            }
        };
        println!("{verdict}");
    }
    if bad > 0 {
        bail!("{bad} of {} file(s) failed verification", files.len());
    }
    println!("verified {} file(s)", files.len());
    Ok(())
}

/// Everything exported: arrays whole, floats in shortest form.
const EXPORT_JSON: JsonStyle = JsonStyle {
    max_array: usize::MAX,
    exact_floats: false,
};

/// One keyframe being put together from its records (odometry, frame, detections share a log time).
#[derive(Default)]
struct Pending {
    frame: Option<RgbdFrame>,
    odometry: Option<Odometry>,
    detections: Option<Detections>,
}

struct Exporter {
    out: PathBuf,
    frames: BufWriter<fs::File>,
    maps: BufWriter<fs::File>,
    pending: Pending,
    exported: u64,
    snapshots: u64,
    skipped: Vec<String>,
}

impl Exporter {
    fn new(out: &Path) -> anyhow::Result<Self> {
        if out.exists() && fs::read_dir(out)?.next().is_some() {
            bail!("{}: the output directory is not empty", out.display());
        }
        for sub in ["rgb", "depth"] {
            fs::create_dir_all(out.join(sub)).with_context(|| format!("cannot create {}", out.display()))?;
        }
        let create = |name: &str| -> anyhow::Result<BufWriter<fs::File>> {
            let path = out.join(name);
            Ok(BufWriter::new(
                fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?,
            ))
        };
        Ok(Self {
            out: out.to_path_buf(),
            frames: create("frames.jsonl")?,
            maps: create("maps.jsonl")?,
            pending: Pending::default(),
            exported: 0,
            snapshots: 0,
            skipped: Vec::new(),
        })
    }

    fn skip(&mut self, why: String) {
        if self.skipped.len() < 100 {
            self.skipped.push(why);
        }
    }

    fn message(&mut self, m: &lookaround_queue::MessageView<'_>) -> anyhow::Result<()> {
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
                    serde_json::to_writer(&mut self.maps, &snapshot.to_json_with(&EXPORT_JSON))?;
                    self.maps.write_all(b"\n")?;
                    self.snapshots += 1;
                }
                Err(e) => self.skip(format!("map snapshot at {} ns: {e}", m.log_time_ns)),
            },
            other => self.skip(format!("topic {other} is not exported")),
        }
        Ok(())
    }

    /// Writes the keyframe in hand (if it has a frame) and starts the next.
    fn flush(&mut self) -> anyhow::Result<()> {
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
        let index = self.exported;
        let rgb = format!("rgb/{index:06}.png");
        let depth = format!("depth/{index:06}.png");
        write_png(
            &self.out.join(&rgb),
            w as u32,
            h as u32,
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
            w as u32,
            h as u32,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &depth_be,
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
        serde_json::to_writer(&mut self.frames, &line)?;
        self.frames.write_all(b"\n")?;
        self.exported += 1;
        Ok(())
    }
}

fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> anyhow::Result<()> {
    let file = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(data)?;
    writer.finish()?;
    Ok(())
}

fn export((dir, limit): (PathBuf, usize), name: &str, out: &Path) -> anyhow::Result<()> {
    let session = find_session(&dir, name)?;
    let mut exporter = Exporter::new(out)?;
    let mut stopped = Vec::new();
    for path in &session.files {
        let end = lookaround_queue::read_messages(path, limit, |m| exporter.message(&m))
            .with_context(|| format!("cannot read {}", path.display()))??;
        if let End::Stopped { reason } = end {
            stopped.push(format!("{}: {reason}", path.display()));
        }
    }
    exporter.flush()?;
    exporter.frames.flush()?;
    exporter.maps.flush()?;
    let summary = json!({
        "session": session.name,
        "files": session.files,
        "keyframes": exporter.exported,
        "map_snapshots": exporter.snapshots,
        "skipped": exporter.skipped,
        "files_read_partly": stopped,
    });
    fs::write(out.join("session.json"), serde_json::to_vec_pretty(&summary)?)
        .with_context(|| format!("cannot write {}", out.join("session.json").display()))?;
    println!(
        "exported {}: {} keyframes, {} map snapshots into {}{}",
        session.name,
        exporter.exported,
        exporter.snapshots,
        out.display(),
        if exporter.skipped.is_empty() {
            String::new()
        } else {
            format!("; {} records skipped (see session.json)", exporter.skipped.len())
        }
    );
    Ok(())
}
