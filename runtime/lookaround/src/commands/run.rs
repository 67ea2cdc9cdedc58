//! `lookaround run`: the daemon until stopped, under systemd or not.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use lookaround_daemon::service::{Notifier, changed_keys, in_effect};
use lookaround_daemon::{Daemon, Inputs, PolicyKind};
use lookaround_ports::Ports;

use crate::config_file::Config;

/// Arguments of `lookaround run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (every section but `[sim]` is used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// LCM URL, overriding `[lcm] url`; a plain path is a log, read as fast as it can be (`file://PATH?speed=0`).
    #[arg(long)]
    pub url: Option<String>,
    /// Policy, overriding `[daemon] policy`.
    #[arg(long)]
    pub policy: Option<PolicyKind>,
    /// Stop after this many seconds (default: until SIGINT or SIGTERM, or until a replayed log ends).
    #[arg(long, value_parser = super::non_negative)]
    pub seconds: Option<f64>,
    /// Seconds between the one-line health reports on stderr (0: none).
    #[arg(long, default_value_t = 10.0, value_parser = super::non_negative)]
    pub log_period_s: f64,
}

/// The configuration file as a TOML table (empty without a file), to compare on reload.
fn read_table(path: Option<&Path>) -> anyhow::Result<toml::Table> {
    let Some(path) = path else {
        return Ok(toml::Table::new());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
    text.parse()
        .with_context(|| format!("bad config {}", path.display()))
}

/// The ports, the map and its recorder, and the daemon of `config`; before each unfinished queue file is
/// recovered, `notifier` extends the service's start timeout.
fn open(config: &Config, notifier: &mut Notifier) -> anyhow::Result<Daemon> {
    let lcm = Arc::new(
        lookaround_lcm::Lcm::new(&config.lcm.url)
            .with_context(|| format!("cannot open LCM URL {:?}", config.lcm.url))?,
    );
    let mut ports = Ports::with_lcm(lcm);
    let mut inputs = Inputs::open(&mut ports, &config.ports, config.map.clone(), config.sync.clone())?;
    if let Some(queue) = config.queue.clone() {
        inputs.record_reporting(queue, &mut |part, bytes| {
            let extension = notifier.extend_for_recovery(bytes);
            tracing::info!(
                "run: recovering {} ({:.1} MB); start timeout extended by {:.0} s",
                part.display(),
                bytes as f64 / 1e6,
                extension.as_secs_f64()
            );
        })?;
    }
    Ok(Daemon::new(&mut ports, &config.ports, inputs, &config.daemon)?)
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(url) = &args.url {
        config.lcm.url = super::lcm_url(url);
    }
    if let Some(policy) = args.policy {
        config.daemon.policy = policy;
    }
    let mut notifier = Notifier::from_env();
    let mut daemon = open(&config, &mut notifier)?;
    let stop = super::stop_on_signals()?;
    let hangup = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGHUP, Arc::clone(&hangup))
        .context("cannot install the SIGHUP handler")?;
    // The running file's keys, to tell a reload what changed (the command line's overrides stay).
    let mut running = read_table(args.config.as_deref())?;
    let url = if config.lcm.url.is_empty() {
        "default URL"
    } else {
        &config.lcm.url
    };
    tracing::info!(
        "run: policy {}, map budget {:.0} MiB, LCM {url}",
        config.daemon.policy.name(),
        config.map.budget_bytes as f64 / 1048576.0,
    );
    let started = Instant::now();
    let deadline = args
        .seconds
        .map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    let log_period = (args.log_period_s > 0.0).then(|| Duration::from_secs_f64(args.log_period_s));
    let mut next_log = started + log_period.unwrap_or_default();
    if let Some(watchdog) = notifier.watchdog() {
        tracing::info!("run: systemd watchdog every {:.1} s", watchdog.as_secs_f64());
    }
    notifier.ready(&daemon.one_line());
    while !stop.load(Ordering::Relaxed)
        && !daemon.inputs.finished()
        && deadline.is_none_or(|d| Instant::now() < d)
    {
        daemon.turn(Duration::from_millis(10))?;
        notifier.turned(|| daemon.one_line());
        daemon.counters.notify_errors = notifier.errors;
        if hangup.swap(false, Ordering::Relaxed) {
            notifier.reloading();
            match args.config.as_deref() {
                None => tracing::warn!("run: SIGHUP: no --config file to reload; nothing changed"),
                Some(path) => match Config::load(path).and_then(|new| Ok((new, read_table(Some(path))?))) {
                    Ok((new, table)) => {
                        let changed = changed_keys(&running, &table);
                        let keyframe = new.queue.as_ref().map(|q| &q.keyframe);
                        let report = daemon.reload(&new.daemon, keyframe, &changed);
                        tracing::info!("run: reloaded {}: {}", path.display(), report.line());
                        // Compared with what runs, not with the file: refused keys keep their old values.
                        running = in_effect(&running, &table, &report.refused);
                    }
                    Err(e) => {
                        daemon.counters.reloads_failed += 1;
                        tracing::error!("run: SIGHUP: {e:#}; keeping the running configuration");
                    }
                },
            }
            notifier.ready(&daemon.one_line());
        }
        if let Some(period) = log_period.filter(|_| Instant::now() >= next_log) {
            next_log += period;
            tracing::info!("run: {}", daemon.one_line());
        }
    }
    notifier.stopping();
    tracing::info!("run: stopping; {}", daemon.one_line());
    if let Some(line) = daemon.inputs.finish_recording() {
        tracing::info!("run: {line}");
    }
    Ok(())
}
