//! One logging story for every subcommand: `tracing` events on stderr, one line each; stdout stays for
//! what a subcommand prints for people or programs (summaries, tables, JSON, the gym's frames).
//!
//! Three shapes, chosen from where stderr goes: a terminal gets colour and time stamps; the journal
//! (systemd sets `JOURNAL_STREAM` for a service whose stderr it reads) gets a `<N>` syslog priority
//! prefix, which journald turns into the entry's priority, and no time stamp, which it adds itself;
//! anything else (a pipe, a file) gets plain `LEVEL message` lines with time stamps and no colour.
//! `RUST_LOG` sets the level (`error`, `warn`, `info`, `debug`, `trace`; default `info`).

use std::io::IsTerminal as _;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::LevelFilter;
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;

/// Installs the subscriber; a second call (tests) changes nothing.
pub fn init() {
    let level = std::env::var("RUST_LOG")
        .ok()
        .and_then(|v| v.trim().parse::<LevelFilter>().ok())
        .unwrap_or(LevelFilter::INFO);
    let fmt = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_max_level(level)
        .with_target(false);
    let _ = if std::env::var_os("JOURNAL_STREAM").is_some() {
        fmt.with_ansi(false).event_format(Journald).try_init()
    } else {
        fmt.with_ansi(std::io::stderr().is_terminal()).try_init()
    };
}

/// `<priority>message`, as sd-daemon(3) describes for services that log to stderr.
struct Journald;

impl<S, N> FormatEvent<S, N> for Journald
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> std::fmt::Result {
        let priority = match *event.metadata().level() {
            Level::ERROR => 3,
            Level::WARN => 4,
            Level::INFO => 6,
            Level::DEBUG | Level::TRACE => 7,
        };
        write!(writer, "<{priority}>")?;
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}
