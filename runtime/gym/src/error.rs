//! Why the gym, the demo or a drawing could not start or go on.

use std::path::PathBuf;

use lookaround_daemon::DaemonError;
use lookaround_sim::SimError;

/// An error of the simulator-in-the-loop library; the binary adds which flag or file it came from.
#[derive(Debug, thiserror::Error)]
pub enum GymError {
    /// The daemon's half (config, goal source, ports, map).
    #[error(transparent)]
    Daemon(#[from] DaemonError),
    /// `--episode-steps` out of range.
    #[error("--episode-steps {0}: expected 1 to 100000")]
    EpisodeSteps(u64),
    /// The child's own goal source did not open.
    #[error("--policy {policy}: {source}")]
    OwnPolicy {
        /// Its name.
        policy: &'static str,
        /// Why.
        source: DaemonError,
    },
    /// The simulator did not start.
    #[error("cannot start the simulator: {0}")]
    SimStart(SimError),
    /// The simulator did not take the new scene.
    #[error("cannot reset the simulator: {0}")]
    SimReset(SimError),
    /// A picture could not be written.
    #[error("{what}: {source}")]
    Picture {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: lookaround_picture::PictureError,
    },
    /// A scene or a ground-truth file of the simulator.
    #[error("{what}: {source}")]
    Sim {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: SimError,
    },
    /// A map snapshot or array could not be written.
    #[error("{what}: {source}")]
    Map {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: lookaround_map::MapError,
    },
    /// A file or stream operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: std::io::Error,
    },
    /// The learner broke the protocol's framing; serving stops.
    #[error("gym: {0}")]
    Framing(String),
    /// The trajectory file of `--draw-trajectories` is not what it should be.
    #[error("--draw-trajectories {}: {what}", path.display())]
    DrawFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The demo's carrier does not work.
    #[error("{0}")]
    Carrier(String),
}

impl GymError {
    /// An I/O error with what was being done.
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> Self {
        let what = what.into();
        move |source| Self::Io { what, source }
    }
}
