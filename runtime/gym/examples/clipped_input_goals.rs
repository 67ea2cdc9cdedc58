//! Do the shipped policies choose other goals now that their disagreement input is unclipped?
//!
//! They were trained (2026-12-15) on `min(1, H / s_max)`; since the map-counting change (issue 20) they read
//! `H / s_max`, which exceeds 1 where uncertain objects share a cell. This runs each shipped policy through
//! gym episodes on test homes with the configuration it was trained with, taking its deterministic goal
//! (the Gaussian's mean) on the unclipped input, and at every decision also asks it with the input clipped
//! as in training: how far apart the two goals are, in metres.
//!
//!     cargo run --release -p lookaround_gym --example clipped_input_goals -- [--homes 10] [--steps 300]
//!         [--config models/train_small.toml] [--policies-dir models/policies]

#![allow(
    clippy::unwrap_used,
    clippy::print_stdout,
    reason = "an experiment that fails loudly and prints its table"
)]

use std::path::PathBuf;

use lookaround_gym::{Gym, RewardKind, Sections};
use lookaround_policy::{OnnxPolicy, PolicyInput};

/// The shipped policies and the reward each was trained with (`models/README.md`).
const POLICIES: [(&str, RewardKind); 8] = [
    ("lookaround-entropy", RewardKind::LookaroundEntropy),
    ("lookaround-cosine", RewardKind::LookaroundCosine),
    ("lookaround-euclidean", RewardKind::LookaroundEuclidean),
    ("lookaround-count", RewardKind::LookaroundCount),
    ("seal", RewardKind::Seal),
    ("curiosity", RewardKind::Curiosity),
    ("informative", RewardKind::Informative),
    ("coverage", RewardKind::Coverage),
];

/// The first test home (`[sim]` splits: test 1,100,000..1,200,000).
const FIRST_TEST_HOME: u64 = 1_100_000;

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
        .unwrap_or_else(|| default.to_owned())
}

fn sections(path: &str) -> Sections {
    let table: toml::Table = std::fs::read_to_string(path).unwrap().parse().unwrap();
    let get = |key: &str| {
        table
            .get(key)
            .cloned()
            .unwrap_or(toml::Value::Table(toml::Table::new()))
    };
    Sections {
        map: get("map").try_into().unwrap(),
        sim: get("sim").try_into().unwrap(),
        daemon: get("daemon").try_into().unwrap(),
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((p / 100.0 * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let homes: u64 = arg(&args, "--homes", "10").parse().unwrap();
    let steps: u64 = arg(&args, "--steps", "300").parse().unwrap();
    let config = arg(&args, "--config", "models/train_small.toml");
    let dir = PathBuf::from(arg(&args, "--policies-dir", "models/policies"));
    println!(
        "{homes} test homes from {FIRST_TEST_HOME}, {steps} steps each, config {config}; goal shift = distance \
         between the goals on the unclipped and the clipped input\n"
    );
    println!(
        "| policy | decisions | with a cell above 1 | largest input | shift p50 (m) | p90 | max | decisions shifted > 0.35 m |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (name, reward) in POLICIES {
        let base = sections(&config);
        let k = base.map.topdown.k;
        let mut policy = OnnxPolicy::load(&dir.join(format!("{name}.onnx")), k).unwrap();
        let mut gym = Gym::new(base, reward, steps, None).unwrap();
        let (mut decisions, mut above, mut largest, mut far) = (0u64, 0u64, 0f32, 0u64);
        let mut shifts = Vec::new();
        for home in 0..homes {
            gym.reset(FIRST_TEST_HOME + home, Some(home)).unwrap();
            loop {
                let maps = gym.maps().unwrap();
                let h = maps.policy_disagreement();
                let clipped: Vec<f32> = h.iter().map(|x| x.min(1.0)).collect();
                let input = |d| PolicyInput {
                    disagreement: d,
                    explored: &maps.explored,
                    yaw_rad: maps.agent_yaw_rad,
                };
                let now = policy.run(&input(&h)).unwrap().goal;
                let then = policy.run(&input(&clipped)).unwrap().goal;
                let side_m = maps.cell_m * maps.k as f64;
                let shift_m = f64::from((now.u - then.u).hypot(now.v - then.v)) * side_m;
                decisions += 1;
                let top = h.iter().copied().fold(0.0, f32::max);
                largest = largest.max(top);
                above += u64::from(top > 1.0);
                far += u64::from(shift_m > 0.35);
                shifts.push(shift_m);
                if gym.step(Some((now.u, now.v))).unwrap().done {
                    break;
                }
            }
        }
        shifts.sort_by(f64::total_cmp);
        println!(
            "| {name} | {decisions} | {above} | {largest:.2} | {:.3} | {:.3} | {:.3} | {far} ({:.0} %) |",
            percentile(&shifts, 50.0),
            percentile(&shifts, 90.0),
            shifts.last().copied().unwrap_or(f64::NAN),
            100.0 * far as f64 / decisions.max(1) as f64
        );
    }
}
