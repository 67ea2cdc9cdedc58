//! The daemon's sections of the configuration file: `[daemon]` (policy, replanning, planner, goal
//! sources, reporting) and `[ports]` (which carrier each port uses). The binary assembles the whole file
//! from these and the other crates' sections; a field's doc comment is its documentation.

use std::path::PathBuf;

use lookaround_plan::{FrontierConfig, PlannerConfig, RandomConfig};
use lookaround_ports::{Binding, LcmBinding};
use serde::Deserialize;

use crate::error::DaemonError;
use crate::health::HealthConfig;

/// Which policy chooses the long-term goals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// The exported policy network (`model_path`): Look Around or a learned baseline.
    Onnx,
    /// A random reachable goal (the paper's Random baseline).
    Random,
    /// Classical frontier exploration (Yamauchi 1997).
    Frontier,
}

impl PolicyKind {
    /// The name in the configuration file, on the command line and in GOAL messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Onnx => "onnx",
            Self::Random => "random",
            Self::Frontier => "frontier",
        }
    }
}

/// Which code runs the network (`[daemon.onnx] engine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum OnnxEngine {
    /// The project's own implementation when the file is the paper's network and agrees with tract on
    /// probe inputs at load (about 4× faster), else tract.
    #[default]
    Auto,
    /// Always tract.
    Tract,
}

impl From<OnnxEngine> for lookaround_policy::Engine {
    fn from(engine: OnnxEngine) -> Self {
        match engine {
            OnnxEngine::Auto => Self::Auto,
            OnnxEngine::Tract => Self::Tract,
        }
    }
}

/// How the network's goals are taken (`[daemon.onnx]`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct OnnxConfig {
    /// true: draw each goal from the policy's Gaussian, as in training (needs a model with the goal_logit_std
    /// output; every model of models/policies has it); false: take its mean. The mean of an untrained or
    /// undecided policy is the window's middle, i.e. where the robot already is.
    pub sample: bool,
    /// Seed of the draws; the same seed and maps give the same goals.
    pub seed: u64,
    /// Which code runs the network: "auto" (the project's implementation of the paper's network, checked
    /// against tract at load; tract for any other graph, and the log says why) or "tract".
    pub engine: OnnxEngine,
}

impl Default for OnnxConfig {
    fn default() -> Self {
        Self {
            sample: true,
            seed: 0,
            engine: OnnxEngine::Auto,
        }
    }
}

/// `[daemon]`: when to replan, with what, and how often to report.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonConfig {
    /// Who chooses long-term goals: "onnx" (the network at model_path: Look Around or a learned baseline),
    /// "random" (a random reachable goal: the paper's Random baseline) or "frontier" (Yamauchi 1997).
    pub policy: PolicyKind,
    /// The ONNX policy network for policy = "onnx", relative to the working directory.
    pub model_path: PathBuf,
    /// Steps between replans, >= 1. Paper: N_replanning = 40.
    pub replan_steps: u32,
    /// Replan after this long without one while frames are fused, moving or not (a robot stuck short of its
    /// goal takes no steps and would wait forever), s, >= 0; 0 = steps only.
    pub replan_idle_s: f64,
    /// A step is this much travelled distance, m, > 0. Paper: forward step 0.25.
    pub step_distance_m: f64,
    /// ...or this much turning, deg, > 0. Paper: turn 10.
    pub step_turn_deg: f64,
    /// ...or this much time, s; 0 = steps come from motion only.
    pub step_period_s: f64,
    /// The goal counts as reached within this distance, m, > 0.
    pub goal_reached_m: f64,
    /// Side of the square of explored space around the robot the planner works in, m, 2..=200.
    pub plan_window_m: f64,
    /// The camera cannot see the floor close to the base (under 1.4 m for a camera at 0.88 m), so unknown
    /// cells within this radius of where the robot has been are planned as free; cells seen occupied stay
    /// occupied. m, 0..=3; 0 turns it off.
    pub assume_free_radius_m: f64,
    /// STATUS period, s, > 0.
    pub status_period_s: f64,
    /// DISAGREEMENT period, s, > 0.
    pub disagreement_period_s: f64,
    /// The visibility-graph planner.
    pub planner: PlannerConfig,
    /// Frontier exploration, for policy = "frontier".
    pub frontier: FrontierConfig,
    /// Random goals, for policy = "random".
    pub random: RandomConfig,
    /// How the network's goals are taken (for policy = "onnx"). Restart to change.
    pub onnx: OnnxConfig,
    /// When STATUS says degraded (runtime/daemon/src/health.rs has the table of causes). Each rule is judged
    /// afresh at every STATUS, so health returns to ok by itself once its cause clears.
    pub health: HealthConfig,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            policy: PolicyKind::Frontier,
            model_path: PathBuf::from("models/policies/untrained.onnx"),
            replan_steps: 40,
            replan_idle_s: 10.0,
            step_distance_m: 0.25,
            step_turn_deg: 10.0,
            step_period_s: 0.0,
            goal_reached_m: 0.35,
            plan_window_m: 25.6,
            assume_free_radius_m: 0.8,
            status_period_s: 1.0,
            disagreement_period_s: 5.0,
            planner: PlannerConfig::default(),
            frontier: FrontierConfig::default(),
            random: RandomConfig::default(),
            onnx: OnnxConfig::default(),
            health: HealthConfig::default(),
        }
    }
}

impl DaemonConfig {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), DaemonError> {
        let bad = crate::error::bad_number;
        if !(self.assume_free_radius_m.is_finite() && (0.0..=3.0).contains(&self.assume_free_radius_m)) {
            return bad(
                "daemon.assume_free_radius_m",
                self.assume_free_radius_m,
                "0 to 3 metres",
            );
        }
        for (key, v) in [
            ("daemon.step_distance_m", self.step_distance_m),
            ("daemon.step_turn_deg", self.step_turn_deg),
            ("daemon.goal_reached_m", self.goal_reached_m),
            ("daemon.status_period_s", self.status_period_s),
            ("daemon.disagreement_period_s", self.disagreement_period_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, v, "a finite number above 0");
            }
        }
        if !(self.step_period_s.is_finite() && self.step_period_s >= 0.0) {
            return bad(
                "daemon.step_period_s",
                self.step_period_s,
                "0 (off) or a positive number of seconds",
            );
        }
        if !(self.replan_idle_s.is_finite() && self.replan_idle_s >= 0.0) {
            return bad(
                "daemon.replan_idle_s",
                self.replan_idle_s,
                "0 (steps only) or a positive number of seconds",
            );
        }
        self.health.validate()?;
        if self.replan_steps < 1 {
            return bad("daemon.replan_steps", 0.0, "at least 1 step between replans");
        }
        if !(self.plan_window_m.is_finite() && (2.0..=200.0).contains(&self.plan_window_m)) {
            return bad("daemon.plan_window_m", self.plan_window_m, "2 to 200 metres");
        }
        let table = |table: &'static str| move |source| DaemonError::PlanConfig { table, source };
        self.planner.validate().map_err(table("daemon.planner"))?;
        self.frontier.validate().map_err(table("daemon.frontier"))?;
        Ok(())
    }
}

/// `[ports.*]`: one binding per port of the daemon (and of the simulated robot, which binds the other
/// end of the same ones); see `lookaround_ports::Binding`.
#[derive(Debug, Clone, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PortsConfig {
    /// RGB-D frames in. Frames are large: keep the two freshest.
    pub rgbd: Binding,
    /// Odometry in. Small and every sample matters for pose interpolation.
    pub odometry: Binding,
    /// Detections (class scores, boxes, masks) in.
    pub detections: Binding,
    /// Goals out (long-term goal and planned path).
    pub goal: Binding,
    /// STATUS out: health, counters and stage latencies.
    pub status: Binding,
    /// DISAGREEMENT out: the top-down maps H and M, for people and plots.
    pub disagreement: Binding,
}

impl PortsConfig {
    /// Checks every LCM binding against the wire's limits (a channel name LCM cannot send would otherwise
    /// pass the start and then publish nothing); the error names the key.
    pub fn validate(&self) -> Result<(), DaemonError> {
        for (binding, channel_key, depth_key) in [
            (&self.rgbd, "ports.rgbd.channel", "ports.rgbd.queue_depth"),
            (
                &self.odometry,
                "ports.odometry.channel",
                "ports.odometry.queue_depth",
            ),
            (
                &self.detections,
                "ports.detections.channel",
                "ports.detections.queue_depth",
            ),
            (&self.goal, "ports.goal.channel", "ports.goal.queue_depth"),
            (&self.status, "ports.status.channel", "ports.status.queue_depth"),
            (
                &self.disagreement,
                "ports.disagreement.channel",
                "ports.disagreement.queue_depth",
            ),
        ] {
            let Binding::Lcm(b) = binding else { continue };
            if lookaround_lcm::wire::check_channel(&b.channel).is_err() {
                return Err(DaemonError::Config {
                    key: channel_key,
                    value: format!("{:?} ({} bytes)", b.channel, b.channel.len()),
                    expected: "an LCM channel name of 1 to 63 bytes without NUL (LCM's limit)",
                });
            }
            if b.queue_depth == 0 {
                return Err(DaemonError::Config {
                    key: depth_key,
                    value: "0".into(),
                    expected: "at least 1 message",
                });
            }
        }
        Ok(())
    }
}

impl Default for PortsConfig {
    fn default() -> Self {
        let lcm = |channel: &str, depth: usize| {
            Binding::Lcm(LcmBinding {
                channel: channel.into(),
                queue_depth: depth,
            })
        };
        Self {
            // Frames are big: keep the two freshest; odometry is small and every sample matters.
            rgbd: lcm("LOOKAROUND_RGBD", 2),
            odometry: lcm("LOOKAROUND_ODOM", 256),
            detections: lcm("LOOKAROUND_DETECTIONS", 8),
            goal: lcm("LOOKAROUND_GOAL", 4),
            status: lcm("LOOKAROUND_STATUS", 4),
            disagreement: lcm("LOOKAROUND_DISAGREEMENT", 2),
        }
    }
}
