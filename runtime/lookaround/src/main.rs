//! `lookaround`: the one binary of the on-robot runtime. Each subcommand wires library crates to ports;
//! no algorithm lives here.

mod config;
mod daemon;
mod demo;
mod gym;
mod map;
mod navigate;
mod pipeline;
mod queue;
mod recorder;
mod replay;
mod service;
mod sim;
mod spy;
mod types;

use clap::{Parser, Subcommand};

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
    Run(daemon::Args),
    /// List our LCM types with their fingerprints.
    Types(types::Args),
    /// Run the simulated robot: publish RGB-D, odometry and detections, follow goals.
    Sim(sim::Args),
    /// Build the semantic map from an LCM URL (a log or live) and write its snapshot.
    Map(map::Args),
    /// Decode live traffic or a log: a table of channels, or one JSON object per message.
    Spy(spy::Args),
    /// The frame queue: list sessions, verify files, export a session as PNG and JSON lines.
    Queue(queue::Args),
    /// Publish a frame-queue session or an LCM log on live channels, paced as recorded.
    Replay(replay::Args),
    /// The simulator, map and goal loop stepped one policy decision at a time over stdin/stdout (training).
    Gym(gym::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
        Command::Run(args) => daemon::run(&args),
        Command::Types(args) => types::run(&args),
        Command::Spy(args) => spy::run(&args),
        Command::Queue(args) => queue::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::Map(args) => map::run(&args),
        Command::Gym(args) => gym::run(&args),
    }
}
