//! `lookaround`: the one binary of the on-robot runtime. Each subcommand (in `commands/`) is a shim that
//! wires library crates to ports; no algorithm lives here. See this crate's README for the map.

mod commands;
mod config_file;
mod logging;

use clap::{Parser, Subcommand};

use commands::{demo, mapping, queue_files, reconcile, replay, run, serve_gym, simulate, spying, types};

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
    /// The frame queue: list sessions, verify files, export a session as PNG and JSON lines.
    Queue(queue_files::Args),
    /// Pseudo-labels of frame-queue sessions from their map snapshots, as a COCO dataset.
    Reconcile(reconcile::Args),
    /// Publish a frame-queue session or an LCM log on live channels, paced as recorded.
    Replay(replay::Args),
    /// The simulator, map and goal loop stepped one policy decision at a time over stdin/stdout (training).
    Gym(serve_gym::Args),
}

fn main() -> anyhow::Result<()> {
    logging::init();
    match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Types(args) => types::run(&args),
        Command::Spy(args) => spying::run(&args),
        Command::Queue(args) => queue_files::run(&args),
        Command::Reconcile(args) => reconcile::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Sim(args) => simulate::run(&args),
        Command::Map(args) => mapping::run(&args),
        Command::Gym(args) => serve_gym::run(&args),
    }
}
