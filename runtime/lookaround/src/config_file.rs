//! The one configuration file (`config/lookaround.toml`, written from this file's structs by `config_doc`).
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

/// config/lookaround.toml: the configuration of the `lookaround` binary, every key at its default.
///
/// Written by `lookaround config` from the doc comments of the code's config structs (a test checks that
/// the shipped file is what it prints): to change a text here, change the doc comment.
///
/// Every key is optional: a key left out takes the value written here, so this file as shipped behaves
/// exactly like no file at all. Copy it and change what you need, or write a file with only the keys you
/// change; `lookaround config --check FILE` checks one. The one exception is a `[ports.*]` table: once
/// written, it needs its `carrier` and its `channel` (LCM) or `service` (iceoryx2).
///
/// An unknown key or a bad value is an error at start that names the key, the value and what is allowed.
/// ```text
///   lookaround run  --config config/lookaround.toml     # every section but [sim]
///   lookaround demo --config config/lookaround.toml     # every section; [lcm] url is the demo's own
///   lookaround sim  --config config/lookaround.toml     # [lcm], [ports] and [sim]
///   lookaround map  --config config/lookaround.toml ... # [ports], [sync] and [map]
/// ```
/// Units are in the key names: _m metres, _deg degrees, _rad radians, _s seconds, _ns nanoseconds,
/// _px pixels, _bytes bytes. "Paper:" marks the value the Look Around paper uses.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The LCM instance shared by every port bound to LCM.
    pub lcm: LcmSection,
    /// Ports: which carrier each one uses. Two carriers:
    /// ```text
    ///   carrier = "lcm"       channel = "NAME"           LCM channel, at most 63 bytes
    ///                         queue_depth = 8            messages an input queues before dropping the oldest
    ///                                                    (8 when left out of a table you write)
    ///   carrier = "iceoryx2"  service = "lookaround/x"   iceoryx2 shared-memory service name
    ///                         max_message_bytes = 2097152  largest message, allocated once (2 MiB)
    ///                         queue_depth = 2            unread messages kept per reader; oldest overwritten
    ///                         max_readers = 4            readers that may attach
    /// ```
    /// A port can move between carriers by configuration alone: both carry the LCM encoding. Shared memory
    /// per iceoryx2 service is about max_message_bytes * (max_readers * queue_depth + 2), so /dev/shm must
    /// hold about 9.3 MB per RGB-D frame service with 2 readers at depth 2. For example:
    /// ```text
    ///   [ports.rgbd]
    ///   carrier = "iceoryx2"
    ///   service = "lookaround/rgbd"
    /// ```
    pub ports: PortsConfig,
    /// Pairing of frames with their detections and with odometry. A frame that cannot be paired is dropped
    /// and the reason counted in STATUS; nothing is guessed.
    pub sync: SyncConfig,
    /// The semantic voxel map and the top-down maps derived from it.
    pub map: lookaround_map::MapConfig,
    /// `lookaround run`: which policy, when to replan, how often to report.
    pub daemon: DaemonConfig,
    /// The simulated robot of `lookaround sim` and `lookaround demo`.
    pub sim: SimConfig,
    /// Pseudo-labels from the map (`lookaround reconcile`, runtime/reconcile/README.md): every keyframe of a
    /// session labelled from the session's last map snapshot.
    pub reconcile: lookaround_reconcile::ReconcileConfig,
    /// The frame queue (`lookaround run`; `lookaround demo --record`): keyframes kept as MCAP files for the
    /// nightly self-training. No [queue] table, no recording. Uncomment to record; the values shown are the
    /// defaults of every key once the table exists. runtime/queue/README.md has the file layout and the
    /// crash-safety rule.
    pub queue: Option<lookaround_queue::QueueConfig>,
}

/// `[lcm]`.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct LcmSection {
    /// LCM URL, e.g. "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=8388608", or "file:///path.lcmlog?mode=w"
    /// to record instead of sending. Empty: $LCM_DEFAULT_URL, else LCM's default.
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

    /// The error and all its context, as the binary prints it.
    fn message(e: &anyhow::Error) -> String {
        format!("{e:#}")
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
