//! `lookaround sim`: the simulated robot as drivers would run it — it publishes RGB-D, odometry and
//! detections on their ports and follows the goals the daemon sends.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use lookaround_daemon::simulated::{Driver, SimPorts, Walk, step_and_publish};
use lookaround_daemon::timing::wall_ns;
use lookaround_gym::truth_files::TruthWriter;
use lookaround_ports::Ports;
use lookaround_sim::Sim;

use crate::config_file::Config;

/// Arguments of `lookaround sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (`[lcm]`, `[ports]` and `[sim]` are used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// LCM URL, overriding `[lcm] url` (e.g. `file:///tmp/sim.lcmlog?mode=w` to record a log).
    #[arg(long)]
    pub url: Option<String>,
    /// Scene seed, overriding `[sim] scene_seed`.
    #[arg(long)]
    pub scene_seed: Option<u64>,
    /// Number of steps (actions) to run.
    #[arg(long, default_value_t = 300)]
    pub steps: u64,
    /// How the robot moves: `goals` (follow GOAL messages; turn in place while there is none), `random`
    /// (a random walk), or `spin` (turn in place).
    #[arg(long, default_value = "goals")]
    pub walk: Walk,
    /// Steps per second of wall time. Above 0 the stamps follow the wall clock, as a robot's drivers'
    /// do: each step is 1 / rate of simulated time (overriding `[sim] step_period_ns`), and a step that
    /// comes late is stamped late. 0 runs as fast as it can in simulated time (`[sim] step_period_ns` per
    /// step from the start), for logs.
    #[arg(long, default_value_t = 5.0, value_parser = super::non_negative)]
    pub rate_hz: f64,
    /// Seed of the random walk.
    #[arg(long, default_value_t = 0)]
    pub walk_seed: u64,
    /// Write ground truth for evaluation here: `scene.json`, `truth.jsonl` (per frame: pose and every
    /// object in view with class, visible and unoccluded pixels, truncation, distance, visible box) and
    /// `instance_ids_NNNNNN.npy` (uint16 instance id per pixel, 0 = walls and floor).
    #[arg(long)]
    pub truth_dir: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(url) = &args.url {
        config.lcm.url.clone_from(url);
    }
    if let Some(seed) = args.scene_seed {
        config.sim.scene_seed = seed;
    }
    let lcm = Arc::new(
        lookaround_lcm::Lcm::new(&config.lcm.url)
            .with_context(|| format!("cannot open LCM URL {:?}", config.lcm.url))?,
    );
    let mut ports = Ports::with_lcm(Arc::clone(&lcm));
    let mut sim_ports = SimPorts::open(&mut ports, &config.ports)?;
    let period = (args.rate_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / args.rate_hz));
    if let Some(period) = period {
        // The simulated clock is the wall clock: a step lasts what the pacing gives it.
        config.sim.step_period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
        config.sim.validate().context("--rate-hz")?;
    }
    let mut sim = Sim::new(config.sim.clone()).context("cannot start the simulator")?;
    let mut driver = Driver::new(args.walk, args.walk_seed);
    let mut truth = args
        .truth_dir
        .as_deref()
        .map(|dir| TruthWriter::create(dir, sim.scene()))
        .transpose()?;
    let mut start_ns = wall_ns();
    let began = Instant::now();
    let mut started = began;
    tracing::info!(
        "sim: scene {} ({} objects), {} steps, walk {:?}, publishing on {}",
        config.sim.scene_seed,
        sim.scene().objects.len(),
        args.steps,
        args.walk,
        if config.lcm.url.is_empty() {
            "the default LCM URL"
        } else {
            &config.lcm.url
        }
    );
    for step in 0..args.steps {
        let obs = step_and_publish(&mut sim, &mut driver, &mut sim_ports, step, start_ns)?;
        if let Some(truth) = &mut truth {
            truth.write(&obs, step as i64, start_ns + obs.stamp_ns as i64)?;
        }
        if let Some(period) = period {
            let due = started + period.mul_f64((step + 1) as f64);
            let now = Instant::now();
            std::thread::sleep(due.saturating_duration_since(now));
            // Behind by more than a step (rendering slower than the rate): the clock moves on without
            // the simulation, so later stamps stay on the wall clock (a gap, as a late driver's would).
            let late = now.saturating_duration_since(due);
            if late > period {
                start_ns += i64::try_from(late.as_nanos()).unwrap_or(i64::MAX);
                started += late;
            }
        }
    }
    if let Some(truth) = &mut truth {
        truth.flush()?;
    }
    tracing::info!(
        "sim: done, {} steps in {:.1} s, {} goals received ({} rejected)",
        args.steps,
        began.elapsed().as_secs_f64(),
        driver.goals_received,
        driver.goals_rejected
    );
    Ok(())
}
