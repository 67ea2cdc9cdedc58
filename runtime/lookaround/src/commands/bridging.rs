//! `lookaround foxglove`: our channels in the Foxglove app, live over its WebSocket protocol, and into MCAP
//! files Foxglove and the mcap tools read (`lookaround_foxglove` has the table of topics and schemas).

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use lookaround_foxglove::{Bridge, Counts, foxglove};
use lookaround_lcm::RecvError;

/// Arguments of `lookaround foxglove`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// LCM URL to read: `udpm://...` (live), `file:///path.lcmlog?speed=1` or a plain log path (read as fast as
    /// it can be, to convert it). Empty means `LCM_DEFAULT_URL`, then LCM's default.
    #[arg(long, default_value = "", env = "LOOKAROUND_LCM_URL")]
    url: String,
    /// Address of the WebSocket server Foxglove connects to (`ws://HOST:PORT`; port 0 picks a free one and
    /// prints it). Default 127.0.0.1:8765, Foxglove's; with --mcap and no --bind, no server runs.
    #[arg(long)]
    bind: Option<String>,
    /// Also (or, without --bind, only) write everything bridged to this MCAP file (must not exist).
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Only channels whose whole name matches this regular expression.
    #[arg(long, default_value = ".*")]
    channel: String,
    /// Stop after this many seconds (default: until SIGINT or SIGTERM, or the end of a log).
    #[arg(long, value_parser = super::non_negative)]
    seconds: Option<f64>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    // The transport lives as long as it is bound: to the end of the run.
    let (_lcm, subscription, _) = super::listen(&args.url, &args.channel)?;
    let ctx = foxglove::Context::new();
    let mut bridge = Bridge::new(&ctx);
    let writer =
        match &args.mcap {
            Some(path) => Some(lookaround_foxglove::mcap_file(&ctx, path).with_context(|| {
                format!("cannot create --mcap {} (it must not exist yet)", path.display())
            })?),
            None => None,
        };
    let server = match (&args.bind, &args.mcap) {
        (None, Some(_)) => None,
        (bind, _) => {
            let bind = bind.as_deref().unwrap_or("127.0.0.1:8765");
            let (host, port) = host_port(bind)?;
            let server = lookaround_foxglove::serve(&ctx, host, port)
                .with_context(|| format!("cannot start the Foxglove WebSocket server on --bind {bind}"))?;
            // One line a script can wait for; the port is the one bound (port 0 picks a free one).
            println!(
                "foxglove: ws://{host}:{} (open it in Foxglove: Open connection → Foxglove WebSocket)",
                server.port()
            );
            Some(server)
        }
    };
    let stop = super::stop_on_signals()?;
    let started = Instant::now();
    let deadline = args
        .seconds
        .map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    while !stop.load(Ordering::Relaxed) {
        let Some(wait) = super::next_wait(deadline) else {
            break;
        };
        match subscription.recv_timeout(wait) {
            Ok(message) => {
                let log_time_ns = u64::try_from(message.recv_time_us)
                    .unwrap_or(0)
                    .saturating_mul(1000);
                bridge.feed(&message.channel, log_time_ns, &message.payload);
            }
            Err(RecvError::Timeout) => {}
            Err(RecvError::Ended) => break,
        }
    }
    if let Some(server) = server {
        server.stop().wait_blocking();
    }
    if let (Some(writer), Some(path)) = (writer, &args.mcap) {
        writer
            .close()
            .with_context(|| format!("cannot finish --mcap {}", path.display()))?;
    }
    println!("{}", summary(bridge.counts(), started.elapsed()));
    Ok(())
}

/// `HOST:PORT` of `--bind`.
fn host_port(bind: &str) -> anyhow::Result<(&str, u16)> {
    let Some((host, port)) = bind.rsplit_once(':') else {
        bail!("--bind {bind:?} is not HOST:PORT (e.g. 127.0.0.1:8765, or 0.0.0.0:8765 for other machines)");
    };
    let port = port
        .parse()
        .with_context(|| format!("--bind {bind:?}: the port {port:?} is not a number from 0 to 65535"))?;
    Ok((host.trim_start_matches('[').trim_end_matches(']'), port))
}

/// One line: what was bridged and what was not.
pub fn summary(counts: &Counts, took: Duration) -> String {
    let converted: u64 = counts.converted.values().sum();
    let logged: u64 = counts.logged.values().sum();
    let mut line = format!(
        "foxglove: {converted} messages from {} channels as {logged} Foxglove messages on {} topics in {:.1} s",
        counts.converted.len(),
        counts.logged.len(),
        took.as_secs_f64()
    );
    for (what, n) in [
        ("not our types", counts.unknown_type),
        ("did not decode", counts.decode_errors),
        ("on channels beyond the limit", counts.untracked),
        (
            "on a channel that carried another type first",
            counts.type_changed,
        ),
    ] {
        if n > 0 {
            line.push_str(&format!("; {n} {what} (skipped)"));
        }
    }
    if !counts.skipped_on.is_empty() {
        line.push_str(&format!(" on {}", counts.skipped_on.join(", ")));
    }
    line
}
