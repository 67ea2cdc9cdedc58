//! `lookaround`: the one binary of the on-robot runtime. Each subcommand wires library crates to ports;
//! no algorithm lives here.

mod config;
mod map;
mod pipeline;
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
    /// List our LCM types with their fingerprints.
    Types(types::Args),
    /// Run the simulated robot: publish RGB-D, odometry and detections, follow goals.
    Sim(sim::Args),
    /// Build the semantic map from an LCM URL (a log or live) and write its snapshot.
    Map(map::Args),
    /// Decode live traffic or a log: a table of channels, or one JSON object per message.
    Spy(spy::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Types(args) => types::run(&args),
        Command::Spy(args) => spy::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::Map(args) => map::run(&args),
    }
}
