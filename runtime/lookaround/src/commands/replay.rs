//! `lookaround replay`: recorded traffic back onto live channels, as it was recorded — a frame-queue session
//! (MCAP) or an LCM event log — so that a daemon, a detector or `lcm-spy` can be run against it. The bytes
//! are published unchanged on their recorded channels, paced by their log times.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use lookaround_lcm::Lcm;

use crate::config_file::Config;

/// Arguments of `lookaround replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to replay: `*.mcap` files of the frame queue, a queue directory (its `--session`), or one LCM
    /// event log (`*.lcmlog`, any other name).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// With a queue directory: the session (`session-20261215T011000Z`) or `latest`.
    #[arg(long, default_value = "latest")]
    pub session: String,
    /// LCM URL to publish on, overriding `[lcm] url` of `--config` (default: LCM's default URL).
    #[arg(long)]
    pub url: Option<String>,
    /// Configuration file (for `[lcm] url` and `[queue]`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Playback speed: 1 as recorded, 2 twice as fast, 0 as fast as possible.
    #[arg(long, default_value_t = 1.0, value_parser = super::non_negative)]
    pub speed: f64,
    /// Only channels matching this regular expression (whole name), e.g. `LOOKAROUND_(RGBD|ODOM|DETECTIONS)`.
    #[arg(long)]
    pub channels: Option<String>,
}

/// Paces messages by their log times.
struct Clock {
    speed: f64,
    start: Option<(Instant, u64)>,
}

impl Clock {
    /// Sleeps until the message stamped `log_time_ns` is due.
    fn wait_for(&mut self, log_time_ns: u64) {
        if self.speed <= 0.0 {
            return;
        }
        let (t0, first_ns) = *self.start.get_or_insert((Instant::now(), log_time_ns));
        let offset_s = log_time_ns.saturating_sub(first_ns) as f64 / 1e9 / self.speed;
        let due = t0 + Duration::from_secs_f64(offset_s.min(1e7));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// `lookaround replay`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bail!("--speed {}: expected a finite number >= 0", args.speed);
    }
    let config = Config::load_or_default(args.config.as_deref())?;
    let url = args.url.clone().unwrap_or(config.lcm.url.clone());
    let lcm = Lcm::new(&url).with_context(|| format!("cannot open LCM URL {url:?}"))?;
    let filter = args
        .channels
        .as_deref()
        .map(|re| regex::Regex::new(&format!("^(?:{re})$")).with_context(|| format!("--channels {re:?}")))
        .transpose()?;
    // The input's channel names (a bounded few), to say what a filter that matched nothing could have matched.
    let seen = std::cell::RefCell::new(std::collections::BTreeSet::<String>::new());
    let wanted = |channel: &str| {
        let mut seen = seen.borrow_mut();
        if seen.len() < 64 && !seen.contains(channel) {
            seen.insert(channel.to_owned());
        }
        filter.as_ref().is_none_or(|re| re.is_match(channel))
    };
    let mut clock = Clock {
        speed: args.speed,
        start: None,
    };
    let (mut published, mut failed) = (0u64, 0u64);
    let mut publish = |channel: &str, bytes: &[u8]| match lcm.publish(channel, bytes) {
        Ok(()) => published += 1,
        Err(e) => {
            if failed == 0 {
                tracing::warn!(
                    "replay: cannot publish on {}: {e} (counted; going on)",
                    lookaround_spy::printable(channel)
                );
            }
            failed += 1;
        }
    };

    let first = &args.inputs[0];
    let is_mcap = |p: &PathBuf| p.to_string_lossy().ends_with(".mcap") || p.is_dir();
    if is_mcap(first) {
        let queue = config.queue.clone().unwrap_or_default();
        let limit = queue.record_limit_bytes();
        let mut files = Vec::new();
        for input in &args.inputs {
            if input.is_dir() {
                let session = lookaround_daemon::recordings::find_session(input, &args.session)?;
                files.extend(session.files);
            } else {
                files.push(input.clone());
            }
        }
        for path in &files {
            lookaround_queue::read_messages::<std::convert::Infallible>(path, limit, |m| {
                if wanted(m.topic) {
                    clock.wait_for(m.log_time_ns);
                    publish(m.topic, m.data);
                }
                Ok(())
            })
            .with_context(|| format!("cannot read {}", path.display()))?
            .map(drop)
            .unwrap_or_else(|never| match never {});
        }
        tracing::info!(
            "replay: {} file(s), {published} messages published on {url:?}",
            files.len()
        );
    } else {
        if args.inputs.len() > 1 {
            bail!("one LCM log at a time (got {} inputs)", args.inputs.len());
        }
        let mut log = lookaround_lcm::LogReader::open(first, lookaround_lcm::LogLimits::default())
            .with_context(|| format!("cannot open the LCM log {}", first.display()))?;
        while let Some(event) = log
            .next_event()
            .with_context(|| format!("cannot read {}", first.display()))?
        {
            if wanted(&event.channel) {
                clock.wait_for(
                    u64::try_from(event.timestamp_us)
                        .unwrap_or(0)
                        .saturating_mul(1000),
                );
                publish(&event.channel, &event.data);
            }
        }
        tracing::info!(
            "replay: {published} messages of {} published on {url:?}",
            first.display()
        );
    }
    if let (Some(re), 0, 0) = (&args.channels, published, failed) {
        let seen = seen.borrow();
        let names: Vec<String> = seen.iter().map(|c| lookaround_spy::printable(c)).collect();
        bail!(
            "--channels {re:?} matched none of the input's channels ({}); nothing was published",
            if names.is_empty() {
                "it has none".to_owned()
            } else {
                names.join(", ")
            }
        );
    }
    if failed > 0 {
        bail!("{failed} messages could not be published");
    }
    Ok(())
}
