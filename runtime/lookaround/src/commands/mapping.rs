//! `lookaround map`: build the semantic map from any LCM URL and write its snapshot.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use lookaround_ports::Ports;

use lookaround_daemon::Inputs;
use lookaround_daemon::timing::percentile;

use crate::config_file::Config;

/// Arguments of `lookaround map`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where frames come from: a log (a plain path, or `file:///path.lcmlog?speed=0`: as fast as possible) or `udpm://...`
    /// (live, until --seconds or Ctrl-C).
    #[arg(long)]
    input: String,
    /// Directory to write objects.json, disagreement.npy/.png and explored.npy/.png into.
    #[arg(long)]
    snapshot_dir: PathBuf,
    /// Configuration file (`[ports]`, `[sync]` and `[map]` are used); defaults if absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Stop after this many seconds (live input).
    #[arg(long, value_parser = super::non_negative)]
    seconds: Option<f64>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let config = Config::load_or_default(args.config.as_deref())?;
    let lcm = Arc::new(
        lookaround_lcm::Lcm::new(&super::lcm_url(&args.input))
            .with_context(|| format!("cannot open --input {:?}", args.input))?,
    );
    let mut ports = Ports::with_lcm(lcm);
    let mut inputs = Inputs::open(&mut ports, &config.ports, config.map.clone(), config.sync.clone())?;
    let stop = super::stop_on_signals()?;
    let started = Instant::now();
    let deadline = args
        .seconds
        .map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    while !inputs.finished() && !stop.load(Ordering::Relaxed) && deadline.is_none_or(|d| Instant::now() < d) {
        inputs.pump(Duration::from_millis(20))?;
    }
    let snapshot = inputs.map.snapshot();
    snapshot
        .write_to_dir(&args.snapshot_dir)
        .with_context(|| format!("cannot write the snapshot to {}", args.snapshot_dir.display()))?;
    let c = &inputs.counters;
    let s = inputs.sync.counters();
    println!(
        "map: {} frames received, {} fused, {} dropped by the synchroniser, {} rejected; {} objects, {:.1} m² explored, total disagreement {:.3}",
        c.frames_received,
        c.frames_fused,
        s.frames_dropped(),
        c.rejected.values().sum::<u64>(),
        snapshot.objects.len(),
        inputs.map.explored_m2(),
        inputs.map.total_disagreement()
    );
    // One line per reason that happened: the synchroniser's drops, the frames rejected, and the detections
    // left out of frames that were fused (the counter names of the daemon's STATUS).
    let reasons = s
        .drops()
        .chain(c.rejected.iter().map(|(name, n)| (*name, *n)))
        .chain(inputs.detection_drops().counters());
    for (name, n) in reasons.filter(|(_, n)| *n > 0) {
        println!("  {name}: {n}");
    }
    if inputs.decode_errors() > 0 {
        println!(
            "  messages that did not decode as their port's type: {}",
            inputs.decode_errors()
        );
    }
    if let Some(last) = &c.last_rejection {
        println!("  last rejection: {last}");
    }
    println!(
        "  fusion p50 {:.2} ms, p99 {:.2} ms; snapshot in {}",
        percentile(&inputs.fuse_ns, 50.0) as f64 / 1e6,
        percentile(&inputs.fuse_ns, 99.0) as f64 / 1e6,
        args.snapshot_dir.display()
    );
    Ok(())
}
