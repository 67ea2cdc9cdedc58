//! Why the daemon could not start, reload or plan. Frames the map refuses are not errors of the daemon:
//! they are counted ([`crate::ingest::IngestError`] names the counter) and the loop goes on.

use std::path::PathBuf;

/// `Err(DaemonError::Config)` for the number `value` of `key`, which should be `expected`.
pub(crate) fn bad_number<T>(key: &'static str, value: f64, expected: &'static str) -> Result<T, DaemonError> {
    Err(DaemonError::Config {
        key,
        value: value.to_string(),
        expected,
    })
}

/// An error of the daemon's library; the binary adds which file or flag it came from.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// A `[daemon]` value out of range.
    #[error("{key} = {value}: expected {expected}")]
    Config {
        /// The TOML key, `daemon.replan_steps`.
        key: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        expected: &'static str,
    },
    /// A value of `[daemon.planner]` or `[daemon.frontier]` out of range.
    #[error("in [{table}]: {source}")]
    PlanConfig {
        /// The TOML table.
        table: &'static str,
        /// What the planner crate found.
        source: lookaround_plan::ConfigError,
    },
    /// The map refused its configuration.
    #[error("in [map]: {0}")]
    Map(#[from] lookaround_map::MapError),
    /// A port could not be opened, or a carrier failed.
    #[error(transparent)]
    Port(#[from] lookaround_ports::PortError),
    /// The policy network did not load or run.
    #[error(transparent)]
    Policy(#[from] lookaround_policy::PolicyError),
    /// `[daemon.onnx] sample` asks for draws from a model that cannot give them.
    #[error(
        "policy model {} has no goal_logit_std output to sample goals from: export it again \
         (python -m lookaround_models.export_policy) or set [daemon.onnx] sample = false",
        path.display()
    )]
    NoLogitStd {
        /// The model file.
        path: PathBuf,
    },
    /// The planner would not take its configuration.
    #[error(transparent)]
    Planner(#[from] lookaround_plan::ConfigError),
    /// No goal or no path.
    #[error(transparent)]
    Plan(#[from] lookaround_plan::PlanError),
    /// The planner's grid could not be built.
    #[error(transparent)]
    Grid(#[from] lookaround_plan::GridError),
    /// A `[queue]` value out of range.
    #[error("in [queue]: {0}")]
    QueueConfig(lookaround_queue::QueueError),
    /// The frame queue's directory could not be opened (or what a crash left in it recovered).
    #[error("cannot open the frame queue in {}: {source}", dir.display())]
    QueueOpen {
        /// The queue's directory.
        dir: PathBuf,
        /// What the queue crate found.
        source: lookaround_queue::QueueError,
    },
    /// The frame queue's writer thread did not start.
    #[error("cannot start the frame-queue thread: {source}")]
    QueueThread {
        /// The cause.
        source: std::io::Error,
    },
}
