//! `lookaround reconcile`: pseudo-labels of frame-queue sessions from their map snapshots, as one COCO
//! dataset directory (`lookaround_reconcile`); with `--truth-dir`, their quality against the simulator's
//! truth beside the raw detections'.
//!
//! Exit status: 0 when every selected session was reconciled; 1 when none was (or the output could not be
//! written); 2 when some were and some were not (the dataset holds those that were; `annotations.json`
//! lists the others under `reconcile.sessions_failed`).

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use lookaround_queue::Session;
use lookaround_reconcile::quality::Truth;
use lookaround_reconcile::{Settings, reconcile};

use crate::config_file::Config;

/// Arguments of `lookaround reconcile`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file: `[reconcile]`, `[map]` (class names, depth range, budget) and `[queue] dir`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The queue directory (default: `[queue] dir`); every session in it, or those of --sessions.
    #[arg(long, conflicts_with = "files")]
    pub queue: Option<PathBuf>,
    /// Session files instead of a queue directory (grouped into sessions by name).
    #[arg(long, num_args = 1..)]
    pub files: Vec<PathBuf>,
    /// Only these sessions (names as `lookaround queue list` prints them), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub sessions: Vec<String>,
    /// The dataset directory (created; must be empty or absent).
    #[arg(long)]
    pub out: PathBuf,
    /// The simulator's truth of the run (`lookaround sim --truth-dir`, `lookaround demo --truth-dir`): print
    /// the labels' quality against it beside the raw detections'. Needs exactly one session.
    #[arg(long)]
    pub truth_dir: Option<PathBuf>,
    /// Print the report (`annotations.json`'s `reconcile` object) as JSON instead of lines.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let config = Config::load_or_default(args.config.as_deref())?;
    let queue = config.queue.clone().unwrap_or_default();
    let mut sessions: Vec<Session> = if args.files.is_empty() {
        let dir = args.queue.clone().unwrap_or(queue.dir.clone());
        if !dir.is_dir() {
            bail!(
                "{}: no such queue directory (give --queue, --files or --config)",
                dir.display()
            );
        }
        lookaround_queue::sessions(&dir).with_context(|| format!("cannot list {}", dir.display()))?
    } else {
        lookaround_queue::sessions_of_files(&args.files)
    };
    if !args.sessions.is_empty() {
        let there: Vec<String> = sessions.iter().map(|s| s.name.clone()).collect();
        if let Some(missing) = args.sessions.iter().find(|n| !there.contains(n)) {
            bail!("no session {missing:?} in the input; there are: {there:?}");
        }
        sessions.retain(|s| args.sessions.contains(&s.name));
    }
    if sessions.is_empty() {
        bail!("no session to reconcile");
    }
    let truth = match &args.truth_dir {
        None => None,
        Some(_) if sessions.len() != 1 => {
            bail!(
                "--truth-dir belongs to one simulator run: select exactly one session (--sessions), not {}",
                sessions.len()
            )
        }
        Some(dir) => Some(Truth::load(dir)?),
    };
    let settings = Settings {
        reconcile: &config.reconcile,
        map: &config.map,
        record_limit_bytes: queue.record_limit_bytes(),
        truth: truth.as_ref(),
    };
    let report = reconcile(&sessions, &args.out, &settings)
        .with_context(|| format!("reconciling into {}", args.out.display()))?;
    if args.json {
        let text = std::fs::read_to_string(args.out.join("annotations.json"))?;
        let coco: serde_json::Value = serde_json::from_str(&text)?;
        println!("{}", serde_json::to_string_pretty(&coco["reconcile"])?);
    } else {
        for s in &report.sessions {
            let snapshot = &s.summary["snapshot"];
            println!(
                "{}: {} images, {} labels, {} keyframes skipped; snapshot {} ({} objects); {:.1} ms/keyframe \
                 (projection {:.1})",
                s.name,
                s.images,
                s.annotations,
                s.skipped,
                snapshot["why"].as_str().unwrap_or("?"),
                snapshot["objects"],
                s.ms_per_keyframe.1,
                s.ms_per_keyframe.0,
            );
            if let Some(skipped) = s.summary["skipped"].as_array() {
                for why in skipped {
                    println!("  skipped: {}", why.as_str().unwrap_or("?"));
                }
            }
        }
        if let Some(q) = &report.quality {
            for line in q.lines() {
                println!("{line}");
            }
        }
        println!("dataset: {}", args.out.join("annotations.json").display());
    }
    for (name, error) in &report.failed {
        eprintln!("lookaround reconcile: session {name}: {error}");
    }
    match (report.sessions.is_empty(), report.failed.is_empty()) {
        (_, true) => Ok(()),
        (true, false) => bail!("no session could be reconciled ({} failed)", report.failed.len()),
        (false, false) => std::process::exit(2),
    }
}
