//! The one configuration file (`config/lookaround.toml` documents every field with its default).
//!
//! Each section is the config struct of the crate it configures, defined next to its code; this file
//! only assembles them. Every field has a default; an unknown key or a bad value is an error naming the
//! key, the value and what is allowed (serde's `deny_unknown_fields` and each crate's `validate`).

use std::path::Path;

use anyhow::Context as _;
use lookaround_daemon::sync::SyncConfig;
use lookaround_daemon::{DaemonConfig, PortsConfig};
use lookaround_sim::SimConfig;
use serde::Deserialize;

/// The whole file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The LCM instance every LCM-bound port shares.
    pub lcm: LcmSection,
    /// Which carrier each port uses.
    pub ports: PortsConfig,
    /// Pairing of frames, detections and odometry.
    pub sync: SyncConfig,
    /// The semantic voxel map.
    pub map: lookaround_map::MapConfig,
    /// Policy, planner, replanning and reporting of `lookaround run`.
    pub daemon: DaemonConfig,
    /// The simulated robot of `lookaround sim` and `lookaround demo`.
    pub sim: SimConfig,
    /// The frame queue of `lookaround run` (keyframes for the nightly self-training); no `[queue]`
    /// section, no recording.
    pub queue: Option<lookaround_queue::QueueConfig>,
    /// Pseudo-labels from the map (`lookaround reconcile`).
    pub reconcile: lookaround_reconcile::ReconcileConfig,
}

/// `[lcm]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LcmSection {
    /// LCM URL, e.g. `udpm://239.255.76.67:7667?ttl=0&recv_buf_size=8388608`. Empty: `LCM_DEFAULT_URL`,
    /// then LCM's default. `file:///path.lcmlog?mode=w` records instead of sending.
    pub url: String,
}

impl Config {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("bad config {}", path.display()))
    }

    /// Parses and checks TOML text.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let config: Self = toml::from_str(text)?;
        config.map.validate().context("in [map]")?;
        config.daemon.validate().context("in [daemon]")?;
        config.ports.validate().context("in [ports]")?;
        config.sim.validate().context("in [sim]")?;
        if let Some(queue) = &config.queue {
            queue.validate().context("in [queue]")?;
        }
        config
            .reconcile
            .validate()
            .map_err(anyhow::Error::msg)
            .context("in [reconcile]")?;
        Ok(config)
    }

    /// The file if given, else the defaults.
    pub fn load_or_default(path: Option<&Path>) -> anyhow::Result<Self> {
        path.map_or_else(|| Ok(Self::default()), Self::load)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped file, which documents every key at its default.
    const SHIPPED: &str = include_str!("../../../config/lookaround.toml");

    /// The error and all its context, as the binary prints it.
    fn message(e: &anyhow::Error) -> String {
        format!("{e:#}")
    }

    #[test]
    fn shipped_file_is_exactly_the_defaults() {
        let parsed = Config::parse(SHIPPED).expect("config/lookaround.toml parses");
        assert_eq!(format!("{parsed:#?}"), format!("{:#?}", Config::default()));
    }

    #[test]
    fn the_commented_queue_table_uncommented_is_the_queue_defaults() {
        let start = SHIPPED
            .find("# [queue]")
            .expect("the shipped file documents [queue]");
        let table: String = SHIPPED[start..]
            .lines()
            .filter_map(|l| l.strip_prefix("# "))
            .filter(|l| l.starts_with('[') || l.contains(" = "))
            .map(|l| format!("{l}\n"))
            .collect();
        let parsed = Config::parse(&table).expect("the [queue] table parses");
        let expected = Some(lookaround_queue::QueueConfig::default());
        assert_eq!(format!("{:?}", parsed.queue), format!("{expected:?}"));
    }

    #[test]
    fn empty_file_is_the_defaults() {
        let parsed = Config::parse("").expect("an empty file parses");
        assert_eq!(format!("{parsed:?}"), format!("{:?}", Config::default()));
    }

    #[test]
    fn unknown_key_is_an_error_naming_it() {
        let e = Config::parse("[daemon]\nreplan_stepz = 3\n").expect_err("unknown key accepted");
        assert!(message(&e).contains("replan_stepz"), "{}", message(&e));
        let e = Config::parse("[ports.rgbd]\ncarrier = \"lcm\"\nchannel = \"X\"\nqueue_dept = 2\n")
            .expect_err("unknown key in a port binding accepted");
        assert!(message(&e).contains("queue_dept"), "{}", message(&e));
    }

    #[test]
    fn bad_values_are_errors_naming_the_key() {
        for (text, key) in [
            ("[daemon]\nstep_distance_m = -1\n", "step_distance_m"),
            ("[daemon.planner]\nmax_nodes = 0\n", "max_nodes"),
            ("[map]\nvoxel_size_m = 0.0\n", "voxel_size_m"),
            ("[map.topdown]\nk = 0\n", "topdown.k"),
            ("[sim.camera]\nwidth = 4\n", "camera.width"),
        ] {
            let e = Config::parse(text).expect_err(text);
            assert!(message(&e).contains(key), "{text}: {}", message(&e));
        }
        let e = Config::parse("[daemon]\npolicy = \"greedy\"\n").expect_err("unknown policy accepted");
        assert!(message(&e).contains("policy"), "{}", message(&e));
    }
}
