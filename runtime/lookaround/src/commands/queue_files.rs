//! `lookaround queue`: the frame queue for people and for Python (`lookaround_daemon::recordings`).
//! `list` shows sessions and files with their keyframe counts, sizes and time ranges; `verify` reads every
//! file through, checks every chunk's CRC and decodes every message with our types; `export` writes one
//! session's keyframes as PNG (colour RGB8, depth 16-bit in the camera's units) and JSON lines (poses,
//! detections, map snapshots), or with `--foxglove FILE` as one MCAP file in Foxglove's well-known schemas.

use std::path::{Path, PathBuf};

use anyhow::bail;
use lookaround_daemon::recordings;

use crate::config_file::Config;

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
    /// Write one session's keyframes as PNG and JSON lines into a directory, or as an MCAP file for Foxglove.
    Export {
        #[command(flatten)]
        at: Where,
        /// The session (`session-20261215T011000Z`, as `list` prints it) or `latest`.
        #[arg(long, default_value = "latest")]
        session: String,
        /// Output directory (created; must be empty or absent).
        #[arg(long, required_unless_present = "foxglove")]
        out: Option<PathBuf>,
        /// Write the session as one MCAP file in Foxglove's well-known schemas (images, poses, detections
        /// over the image, the maps as grids, objects as boxes) instead of, or beside, --out. Must not exist.
        #[arg(long)]
        foxglove: Option<PathBuf>,
    },
}

/// `lookaround queue`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        QueueCommand::List { at, json } => list(at.resolve()?, *json),
        QueueCommand::Verify { at, files } => verify(at.resolve()?, files),
        QueueCommand::Export {
            at,
            session,
            out,
            foxglove,
        } => {
            let at = at.resolve()?;
            if let Some(out) = out {
                export(at.clone(), session, out)?;
            }
            match foxglove {
                Some(file) => export_foxglove(at, session, file),
                None => Ok(()),
            }
        }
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

fn list((dir, limit): (PathBuf, usize), as_json: bool) -> anyhow::Result<()> {
    let listings = recordings::list(&dir, limit)?;
    if as_json {
        let doc: Vec<_> = listings.iter().map(recordings::Listing::to_json).collect();
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        for line in listings.iter().flat_map(recordings::Listing::lines) {
            println!("{line}");
        }
    }
    Ok(())
}

fn verify((dir, limit): (PathBuf, usize), files: &[PathBuf]) -> anyhow::Result<()> {
    let files: Vec<PathBuf> = if files.is_empty() {
        recordings::sessions(&dir)?
            .into_iter()
            .flat_map(|s| s.files)
            .collect()
    } else {
        files.to_vec()
    };
    let mut bad = 0usize;
    for path in &files {
        let verdict = recordings::verify_file(path, limit)?;
        bad += usize::from(verdict.bad);
        println!("{}", verdict.line);
    }
    if bad > 0 {
        bail!("{bad} of {} file(s) failed verification", files.len());
    }
    println!("verified {} file(s)", files.len());
    Ok(())
}

fn export((dir, limit): (PathBuf, usize), name: &str, out: &Path) -> anyhow::Result<()> {
    let session = recordings::find_session(&dir, name)?;
    let done = recordings::export(&session, limit, out)?;
    let skipped = if done.skipped.is_empty() {
        String::new()
    } else {
        format!("; {} records skipped (see session.json)", done.skipped.len())
    };
    println!(
        "exported {}: {} keyframes, {} map snapshots into {}{skipped}",
        session.name,
        done.keyframes,
        done.snapshots,
        out.display(),
    );
    Ok(())
}

/// `queue export --foxglove`: every message of the session's files, in file order, through the Foxglove
/// bridge into one MCAP file, each at its recorded log time.
fn export_foxglove((dir, limit): (PathBuf, usize), name: &str, file: &Path) -> anyhow::Result<()> {
    let session = recordings::find_session(&dir, name)?;
    let started = std::time::Instant::now();
    let ctx = lookaround_foxglove::foxglove::Context::new();
    let mut bridge = lookaround_foxglove::Bridge::new(&ctx);
    let writer = lookaround_foxglove::mcap_file(&ctx, file).map_err(|e| {
        anyhow::anyhow!(
            "cannot create --foxglove {} (it must not exist yet): {e}",
            file.display()
        )
    })?;
    let mut partly = Vec::new();
    for path in &session.files {
        let end = lookaround_queue::read_messages(path, limit, |m| {
            bridge.feed(m.topic, m.log_time_ns, m.data);
            Ok::<(), std::convert::Infallible>(())
        })
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let Ok(end) = end;
        if let lookaround_queue::End::Stopped { reason } = end {
            partly.push(format!("{}: {reason}", path.display()));
        }
    }
    writer
        .close()
        .map_err(|e| anyhow::anyhow!("cannot finish --foxglove {}: {e}", file.display()))?;
    println!(
        "exported {} into {}: {}",
        session.name,
        file.display(),
        super::bridging::summary(bridge.counts(), started.elapsed())
    );
    for line in partly {
        println!("read in part (the messages before the damage are exported): {line}");
    }
    Ok(())
}
