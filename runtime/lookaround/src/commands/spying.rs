//! `lookaround spy`: the terminal peer of `lcm-spy`.

use std::io::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use lookaround_lcm::{Lcm, RecvError};
use lookaround_spy::Spy;
use lookaround_spy::plot::StatusPlot;

/// Arguments of `lookaround spy`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// LCM URL to listen on: `udpm://...` (live), `file:///path.lcmlog?speed=0` or a plain path (a log). Empty means
    /// `LCM_DEFAULT_URL`, then LCM's default.
    #[arg(long, default_value = "", env = "LOOKAROUND_LCM_URL")]
    url: String,
    /// Only channels whose whole name matches this regular expression.
    #[arg(long, default_value = ".*")]
    channel: String,
    /// Print one JSON object per decoded message instead of the table.
    #[arg(long)]
    json: bool,
    /// Stop after this many messages.
    #[arg(long)]
    count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, value_parser = super::non_negative)]
    seconds: Option<f64>,
    /// Also draw the daemon's STATUS over time into this PNG when done: health, stage latencies, frame rates,
    /// drops and errors, memory (e.g. `spy --url robot.lcmlog --plot status.png`).
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let (lcm, subscription, url) = super::listen(&args.url, &args.channel)?;
    let label = if args.url.is_empty() {
        "the default LCM URL".to_owned()
    } else {
        args.url.clone()
    };
    let started = Instant::now();
    let deadline = args
        .seconds
        .map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    let mut spy = Spy::new();
    let mut status = args.plot.as_ref().map(|_| StatusPlot::new());
    let mut seen = 0u64;
    let mut next_table = started + Duration::from_secs(1);
    let mut out = std::io::stdout().lock();
    loop {
        let wait = match super::next_wait(deadline) {
            Some(wait) if args.count.is_none_or(|c| seen < c) => wait,
            _ => break,
        };
        match subscription.recv_timeout(wait) {
            Ok(message) => {
                seen += 1;
                if let Some(status) = &mut status {
                    status.observe(&message.payload);
                }
                if args.json {
                    let line = lookaround_spy::message_json(
                        &message.channel,
                        message.recv_time_us,
                        &message.payload,
                    );
                    writeln!(out, "{line}")?;
                } else {
                    spy.observe(&message.channel, message.recv_time_us, &message.payload);
                }
            }
            Err(RecvError::Timeout) => {}
            Err(RecvError::Ended) => break,
        }
        if !args.json && Instant::now() >= next_table {
            next_table += Duration::from_secs(1);
            spy.tick(lookaround_lcm_now_us());
            print_table(&mut out, &spy, &lcm, &label, started)?;
        }
    }
    if !args.json {
        if url.starts_with("file://") {
            // A log is read faster than it was recorded: its rates are those of its own time stamps.
            spy.rates_over_recorded_time();
        }
        // Live, the rates stay those of the last whole interval.
        print_table(&mut out, &spy, &lcm, &label, started)?;
    }
    if let (Some(plot), Some(path)) = (status, &args.plot) {
        plot.draw(&format!("lookaround status on {label}"))
            .save(path)
            .with_context(|| format!("cannot write --plot {}", path.display()))?;
        let note = if plot.is_empty() {
            " (no STATUS message was received: the picture says so)"
        } else {
            ""
        };
        eprintln!(
            "spy: {} STATUS messages drawn into {}{note}",
            plot.len(),
            path.display()
        );
    }
    if seen == 0 && args.channel != ".*" {
        eprintln!(
            "spy: no message on a channel matching --channel {:?} in {:.0} s ({} datagrams on {label} in all)",
            args.channel,
            started.elapsed().as_secs_f64(),
            lcm.stats().datagrams_received
        );
    }
    Ok(())
}

fn lookaround_lcm_now_us() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

fn print_table(
    out: &mut impl std::io::Write,
    spy: &Spy,
    lcm: &Lcm,
    url: &str,
    started: Instant,
) -> std::io::Result<()> {
    let stats = lcm.stats();
    writeln!(out, "\n-- {:.0} s on {url} --", started.elapsed().as_secs_f64())?;
    write!(out, "{}", spy.table())?;
    let d = &stats.drops;
    let reasons: Vec<String> = [
        ("bad_magic", d.bad_magic),
        ("short_packet", d.short_packet),
        ("channel_unterminated", d.channel_unterminated),
        ("channel_too_long", d.channel_too_long),
        ("channel_not_utf8", d.channel_not_utf8),
        ("payload_too_large", d.payload_too_large),
        ("bad_fragment_count", d.bad_fragment_count),
        ("fragment_out_of_range", d.fragment_out_of_range),
        ("duplicate_fragment", d.duplicate_fragment),
        ("overlap", d.overlap),
        ("evicted_incomplete", d.evicted_incomplete),
        ("superseded_incomplete", d.superseded_incomplete),
    ]
    .iter()
    .filter(|(_, n)| *n > 0)
    .map(|(name, n)| format!("{name}={n}"))
    .collect();
    writeln!(
        out,
        "transport: {} datagrams, {} dropped{}, {} queue drops, receive buffer {} bytes granted",
        stats.datagrams_received,
        d.total(),
        if reasons.is_empty() {
            String::new()
        } else {
            format!(" ({})", reasons.join(", "))
        },
        stats.queue_drops,
        stats.recv_buffer.granted_bytes,
    )
}
