//! `lookaround config`: the configuration file with every key at its default and its documentation, or
//! the check of a file without starting anything.

use std::io::Write as _;
use std::path::PathBuf;

/// Arguments of `lookaround config`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Check this file as `run`, `demo`, `sim` and `map` would at start (every key and value), print
    /// "ok" or the error, and exit.
    #[arg(long, value_name = "FILE")]
    check: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match &args.check {
        Some(path) => {
            crate::config_file::Config::load(path)?;
            writeln!(out, "{}: ok", path.display())?;
        }
        None => out.write_all(crate::config_doc::documented_defaults()?.as_bytes())?,
    }
    Ok(())
}
