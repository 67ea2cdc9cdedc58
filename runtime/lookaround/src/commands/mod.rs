//! One file per subcommand, each a shim: it parses its arguments, reads the configuration file and calls
//! a library. Files are named for what the subcommand does, not after the crates they call.

pub mod bridging;
pub mod configuration;
pub mod demo;
pub mod mapping;
pub mod queue_files;
pub mod reconcile;
pub mod replay;
pub mod run;
pub mod serve_gym;
pub mod simulate;
pub mod spying;
pub mod types;

/// Opens `--url` (a plain path is a log, see [`lcm_url`]) and subscribes to the channels `--channel` matches:
/// what `spy` and `foxglove` read. Returns the URL as opened too, for messages.
pub fn listen(
    url_arg: &str,
    channel: &str,
) -> anyhow::Result<(lookaround_lcm::Lcm, lookaround_lcm::Subscription, String)> {
    use anyhow::Context as _;
    let url = lcm_url(url_arg);
    let lcm = lookaround_lcm::Lcm::new(&url).with_context(|| format!("cannot open LCM URL {url:?}"))?;
    let subscription = lcm
        .subscribe(channel)
        .with_context(|| format!("bad --channel pattern {channel:?}"))?;
    Ok((lcm, subscription, url))
}

/// How long a listening loop waits for its next message: until `deadline` (`--seconds`), at most 200 ms so
/// that it sees a stop flag soon. `None` once the deadline has passed.
pub fn next_wait(deadline: Option<std::time::Instant>) -> Option<std::time::Duration> {
    let now = std::time::Instant::now();
    let step = std::time::Duration::from_millis(200);
    match deadline {
        Some(d) if now >= d => None,
        Some(d) => Some(d.saturating_duration_since(now).min(step)),
        None => Some(step),
    }
}

/// A flag that SIGINT and SIGTERM set: the long-running subcommands stop cleanly at their next check of it.
pub fn stop_on_signals() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use anyhow::Context as _;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, std::sync::Arc::clone(&stop))
            .context("cannot install signal handlers")?;
    }
    Ok(stop)
}

/// A command-line number that must be finite and at least 0 (seconds, rates, speeds), for clap's
/// `value_parser`: `--seconds -1` is refused with the value and what was expected.
pub fn non_negative(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not a finite number >= 0")),
        Err(_) => Err(format!("{text:?} is not a number")),
    }
}

/// An LCM URL as typed: a path to an existing file (no `provider://`) means that log read as fast as
/// possible (`file:///abs/path?speed=0`), as `lookaround replay` takes plain paths; anything else is passed
/// on as the URL it is.
pub fn lcm_url(text: &str) -> String {
    let path = std::path::Path::new(text);
    if !text.contains("://") && path.is_file() {
        let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        return format!("file://{}?speed=0", absolute.display());
    }
    text.to_owned()
}
