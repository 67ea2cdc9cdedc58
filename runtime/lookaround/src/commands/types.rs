//! `lookaround types`: every message type with its fingerprint, as `lcm-gen` would compute it.

use std::io::Write as _;

/// Arguments of `lookaround types`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// One JSON object per type (name, fingerprint as 0x-hex, source file).
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    for info in lcm_types::registry() {
        if args.json {
            let line = serde_json::json!({
                "name": info.name,
                "fingerprint": format!("{:#018x}", info.fingerprint),
                "lcm_file": info.lcm_file,
            });
            writeln!(out, "{line}")?;
        } else {
            writeln!(
                out,
                "{:<36} {:#018x}  {}",
                info.name, info.fingerprint, info.lcm_file
            )?;
        }
    }
    Ok(())
}
