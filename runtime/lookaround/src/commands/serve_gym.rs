//! `lookaround gym`: the simulator, the semantic map and the daemon's goal loop in one process, stepped
//! one policy decision at a time by a learner on the other end of stdin/stdout
//! (`models/lookaround_models/gym_env.py`); the protocol, episodes and rewards are `lookaround_gym`'s.
//! Nothing but frames goes to stdout; diagnostics go to stderr.
//!
//! For evaluation the child can also choose the goals itself with one of the daemon's goal sources
//! (`--policy random`, `frontier` or `onnx` with `--model-path`: the same library calls as `lookaround run`)
//! and draw trajectories over a scene's plan (`--draw-trajectories`).

use std::path::PathBuf;

use anyhow::bail;
use lookaround_daemon::PolicyKind;
use lookaround_gym::{Gym, RewardKind, Sections};

use crate::config_file::Config;

/// Arguments of `lookaround gym`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (`[map]`, `[daemon]` and `[sim]` are used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The reward of a decision.
    #[arg(long, default_value = "lookaround-entropy")]
    pub reward: RewardKind,
    /// Simulator steps (actions) per episode (paper: 300).
    #[arg(long, default_value_t = 300)]
    pub episode_steps: u64,
    /// The child's own goal source for `A` requests (evaluation): one of the daemon's policies.
    #[arg(long)]
    pub policy: Option<PolicyKind>,
    /// The ONNX policy for `--policy onnx`, overriding `[daemon] model_path`.
    #[arg(long)]
    pub model_path: Option<PathBuf>,
    /// Instead of serving: draw the trajectories in this JSON file (`{"scene_seed", "title", "panels":
    /// [{"label", "path_xy_m", "goals_xy_m"}]}`) over the plan of the scene, one panel each, into `--out`.
    #[arg(long, requires = "out")]
    pub draw_trajectories: Option<PathBuf>,
    /// The PNG `--draw-trajectories` writes.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `lookaround gym`: serves requests on stdin until `Q` or the end of input.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let (Some(path), Some(out)) = (&args.draw_trajectories, &args.out) {
        return Ok(lookaround_gym::draw::draw_file(&config.sim.scene, path, out)?);
    }
    if std::io::IsTerminal::is_terminal(&std::io::stdout()) {
        bail!(
            "lookaround gym speaks a binary protocol on stdin and stdout, and stdout is a terminal; it is driven \
             by the Python side (lookaround-train, lookaround_models.gym_env) or a pipe"
        );
    }
    if let Some(path) = &args.model_path {
        config.daemon.model_path.clone_from(path);
    }
    let sections = Sections {
        map: config.map,
        daemon: config.daemon,
        sim: config.sim,
    };
    let mut gym = Gym::new(sections, args.reward, args.episode_steps, args.policy)?;
    let stdin = std::io::stdin();
    let out = std::io::BufWriter::new(std::io::stdout().lock());
    Ok(lookaround_gym::serve(&mut gym, stdin.lock(), out)?)
}
