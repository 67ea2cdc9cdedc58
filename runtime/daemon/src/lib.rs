//! The lookaround daemon as a library; the only crate that joins transport and algorithms.
//!
//! For: `lookaround run` and its siblings — the input half (ports → [`sync`] → [`ingest`] → semantic map,
//! [`inputs`]), the goal loop ([`navigate`], with the goal sources of [`goals`]), the [`Daemon`] that
//! publishes GOAL, STATUS and DISAGREEMENT, the frame queue's writer thread ([`recorder`]) and reading
//! back what it wrote ([`recordings`]), life under systemd ([`service`]), and the simulated robot's side
//! of the same messages ([`simulated`], the mirror of `ingest`), and what STATUS says of it all ([`health`]). Not for: algorithms (`lookaround_map`, `lookaround_plan`, `lookaround_policy` take plain
//! data), wire formats (`lcm_types`, `lookaround_lcm`), or the binary's command line.
//!
//! Errors are [`DaemonError`]; frames the map refuses are counted, not raised. Logs go through `tracing`.

pub mod config;
pub mod daemon;
pub mod error;
pub mod goals;
pub mod health;
pub mod ingest;
pub mod inputs;
pub mod navigate;
pub mod pose;
pub mod recorder;
pub mod recordings;
pub mod service;
pub mod simulated;
pub mod sync;
pub mod timing;

pub use config::{DaemonConfig, OnnxConfig, OnnxEngine, PolicyKind, PortsConfig};
pub use daemon::{Daemon, DaemonCounters};
pub use error::DaemonError;
pub use goals::GoalSource;
pub use inputs::Inputs;
pub use navigate::Navigator;
