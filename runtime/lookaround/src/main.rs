//! `lookaround`: the one binary of the on-robot runtime. Each subcommand (in `commands/`) is a shim that
//! wires library crates to ports; no algorithm lives here. See this crate's README for the map.

mod commands;
mod config_doc;
mod config_file;
mod logging;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

use commands::{
    bridging, configuration, demo, mapping, queue_files, reconcile, replay, run, serve_gym, simulate, spying,
    types,
};

/// The on-robot runtime of Look Around and Learn.
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulator and daemon together on one test scene: progress, a summary, a picture and a map snapshot.
    Demo(demo::Args),
    /// The configuration file: every key at its default with its documentation, or `--check FILE`.
    Config(configuration::Args),
    /// The daemon: frames, odometry and detections in; semantic map, policy and planner; goals out.
    Run(run::Args),
    /// List our LCM types with their fingerprints.
    Types(types::Args),
    /// Run the simulated robot: publish RGB-D, odometry and detections, follow goals.
    Sim(simulate::Args),
    /// Build the semantic map from an LCM URL (a log or live) and write its snapshot.
    Map(mapping::Args),
    /// Decode live traffic or a log: a table of channels, or one JSON object per message.
    Spy(spying::Args),
    /// Our channels in Foxglove: a live WebSocket bridge, and MCAP files in Foxglove's well-known schemas.
    Foxglove(bridging::Args),
    /// The frame queue: list sessions, verify files, export a session as PNG and JSON lines.
    Queue(queue_files::Args),
    /// Pseudo-labels of frame-queue sessions from their map snapshots, as a COCO dataset.
    Reconcile(reconcile::Args),
    /// Publish a frame-queue session or an LCM log on live channels, paced as recorded.
    Replay(replay::Args),
    /// The simulator, map and goal loop stepped one policy decision at a time over stdin/stdout (training).
    Gym(serve_gym::Args),
}

fn main() -> ExitCode {
    logging::init();
    quiet_on_broken_pipe();
    // `--steps -1` reaches the value's own parser (and its message) instead of "unexpected argument '-1'".
    let command = Cli::command().mut_subcommands(|sub| {
        sub.mut_args(|arg| {
            let takes_value = arg.get_action().takes_values();
            arg.allow_negative_numbers(takes_value)
        })
    });
    let cli = match Cli::from_arg_matches(&command.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Config(args) => configuration::run(&args),
        Command::Types(args) => types::run(&args),
        Command::Spy(args) => spying::run(&args),
        Command::Foxglove(args) => bridging::run(&args),
        Command::Queue(args) => queue_files::run(&args),
        Command::Reconcile(args) => reconcile::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Sim(args) => simulate::run(&args),
        Command::Map(args) => mapping::run(&args),
        Command::Gym(args) => serve_gym::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // `lookaround spy --json | head`: the reader left; that is the end, not an error.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}", report(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error for a person: the message, then each cause not already said in the line before (a context
/// that quotes its source is not followed by the source again). No backtrace: this is not a crash.
fn report(e: &anyhow::Error) -> String {
    let mut out = format!("error: {e}");
    let mut said = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !said.contains(&text) {
            out.push_str(&format!("\n  because: {text}"));
        }
        said = text;
    }
    out
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// `println!` panics when stdout is a closed pipe (`lookaround queue list | head -1`); that exit is quiet
/// and successful. Every other panic keeps the default report.
fn quiet_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if message.contains("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info);
    }));
}
