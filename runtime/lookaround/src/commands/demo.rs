//! `lookaround demo`: the embedded default — the simulated robot and the daemon in one process exploring
//! one test scene (`lookaround_gym::demo`); progress and a summary on stdout, files in `--out-dir`.

use std::path::PathBuf;

use lookaround_daemon::PolicyKind;
use lookaround_gym::demo::{Carrier, Demo, DemoSections};
use lookaround_sim::SceneSplit;

use crate::config_file::Config;

/// Arguments of `lookaround demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file; defaults if absent (`[lcm] url` is replaced by the demo's loopback URL).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Steps (actions) to explore for.
    #[arg(long, default_value_t = 300)]
    pub steps: u64,
    /// Policy, overriding `[daemon] policy`.
    #[arg(long)]
    pub policy: Option<PolicyKind>,
    /// Which test scene (index into the test split), unless --scene-seed is given.
    #[arg(long, default_value_t = 0)]
    pub test_scene: u64,
    /// Scene seed, overriding --test-scene.
    #[arg(long)]
    pub scene_seed: Option<u64>,
    /// Directory for demo.png, summary.json and snapshot/.
    #[arg(long, default_value = "demo-out")]
    pub out_dir: PathBuf,
    /// How simulator and daemon talk: `auto` (LCM on loopback if multicast works, else memq), `udpm`
    /// or `memq`.
    #[arg(long, default_value = "auto")]
    pub carrier: Carrier,
    /// Keep keyframes in the frame queue under OUT_DIR/queue (MCAP), as `lookaround run` does with `[queue]`.
    #[arg(long)]
    pub record: bool,
    /// The multicast carrier's LCM URL (default: the demo's own loopback group and port), e.g. to watch
    /// with `tools/lcm-spy --lcm-url=...` on a port of your choosing. `memq://` is `--carrier memq`.
    #[arg(long)]
    pub url: Option<String>,
    /// The ONNX policy for `--policy onnx`, overriding `[daemon] model_path` (relative to the working
    /// directory).
    #[arg(long)]
    pub model_path: Option<PathBuf>,
    /// Write the simulator's ground truth of every step here (as `lookaround sim --truth-dir`): with
    /// `--record`, what `lookaround reconcile --truth-dir` scores the pseudo-labels against.
    #[arg(long)]
    pub truth_dir: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(policy) = args.policy {
        config.daemon.policy = policy;
    }
    if let Some(path) = &args.model_path {
        config.daemon.model_path.clone_from(path);
    }
    if let Some(url) = &args.url
        && !url.starts_with("udpm://")
    {
        anyhow::bail!(
            "--url {url:?}: the demo's multicast carrier needs a udpm:// URL (--carrier memq for memq://)"
        );
    }
    config.sim.scene_seed = match args.scene_seed {
        Some(seed) => seed,
        None => SceneSplit::Test.seed(args.test_scene)?,
    };
    if args.record {
        let queue = config.queue.take().unwrap_or_default();
        config.queue = Some(lookaround_queue::QueueConfig {
            dir: args.out_dir.join("queue"),
            ..queue
        });
    }
    let sections = DemoSections {
        ports: config.ports,
        sync: config.sync,
        map: config.map,
        daemon: config.daemon,
        sim: config.sim,
        queue: config.queue,
        url: args.url.clone(),
    };
    let mut demo = Demo::new(sections, args.carrier, &args.out_dir)?;
    if let Some(dir) = &args.truth_dir {
        demo.write_truth(dir)?;
    }
    for line in demo.header(args.steps) {
        println!("{line}");
    }
    let every = (args.steps / 10).max(1);
    for step in 0..args.steps {
        demo.step(step)?;
        if (step + 1) % every == 0 || step + 1 == args.steps {
            println!("{}", demo.progress(step + 1, args.steps));
        }
    }
    let end = demo.finish(args.steps, &args.out_dir)?;
    if let Some(line) = end.recording {
        tracing::info!("demo: {line}");
    }
    for line in end.lines {
        println!("{line}");
    }
    Ok(())
}
