//! The robot: the paper's discrete actions with collision at the robot radius, odometry with
//! optional drift, and a waypoint path follower.

use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::geometry::{Pose2, wrap_angle};
use crate::rng::Rng;
use crate::scene::Scene;

/// A discrete action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Drive forward one step.
    MoveForward,
    /// Turn left (counter-clockwise) one step.
    TurnLeft,
    /// Turn right one step.
    TurnRight,
    /// Do nothing.
    Stop,
}

/// Odometry drift: each action's measured increment is the true one perturbed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryNoiseConfig {
    /// Apply drift at all.
    pub enabled: bool,
    /// Relative standard deviation of a measured forward distance, 0..=0.5.
    pub forward_scale_sigma: f64,
    /// Heading error per metre driven, standard deviation, rad/m, 0..=0.5.
    pub yaw_sigma_per_m_rad: f64,
    /// Heading error per turn action, standard deviation, rad, 0..=0.5 (0.3 deg).
    pub yaw_sigma_per_turn_rad: f64,
    /// Seed of the drift stream.
    pub seed: u64,
}

impl Default for OdometryNoiseConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            forward_scale_sigma: 0.02,
            yaw_sigma_per_m_rad: 0.02,
            yaw_sigma_per_turn_rad: 0.3_f64.to_radians(),
            seed: 0,
        }
    }
}

/// The robot's motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Forward step, m, 0.01..=1. Paper: 0.25.
    pub forward_step_m: f64,
    /// Turn step, deg, 1..=90. Paper: 10.
    pub turn_step_deg: f64,
    /// Collision radius, m, 0.05..=0.5.
    pub radius_m: f64,
    /// Odometry drift: each action's measured increment is the true one perturbed.
    pub odometry: OdometryNoiseConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            forward_step_m: 0.25,
            turn_step_deg: 10.0,
            radius_m: 0.18,
            odometry: OdometryNoiseConfig::default(),
        }
    }
}

impl RobotConfig {
    /// Checks ranges.
    ///
    /// # Errors
    /// [`SimError::Config`] naming the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, value: f64, allowed: &'static str| {
            Err(SimError::Config {
                field,
                value: value.to_string(),
                allowed,
            })
        };
        if !(0.01..=1.0).contains(&self.forward_step_m) {
            return bad("robot.forward_step_m", self.forward_step_m, "0.01 ..= 1.0");
        }
        if !(1.0..=90.0).contains(&self.turn_step_deg) {
            return bad("robot.turn_step_deg", self.turn_step_deg, "1 ..= 90");
        }
        if !(0.05..=0.5).contains(&self.radius_m) {
            return bad("robot.radius_m", self.radius_m, "0.05 ..= 0.5");
        }
        let o = &self.odometry;
        for (field, v) in [
            ("robot.odometry.forward_scale_sigma", o.forward_scale_sigma),
            ("robot.odometry.yaw_sigma_per_m_rad", o.yaw_sigma_per_m_rad),
            ("robot.odometry.yaw_sigma_per_turn_rad", o.yaw_sigma_per_turn_rad),
        ] {
            if !(0.0..=0.5).contains(&v) {
                return bad(field, v, "0 ..= 0.5");
            }
        }
        Ok(())
    }
}

/// What one action did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The action hit a wall or furniture and stopped short.
    pub collided: bool,
    /// Distance actually driven (m).
    pub moved_m: f64,
}

/// The robot's true pose and its odometry estimate.
#[derive(Debug, Clone)]
pub struct Robot {
    config: RobotConfig,
    pose: Pose2,
    odom: Pose2,
    drift: Rng,
}

/// Sub-step used to stop a forward move at the first contact (m).
const CONTACT_STEP_M: f64 = 0.01;

impl Robot {
    /// A robot at `start`; odometry starts equal to the true pose.
    #[must_use]
    pub fn new(config: RobotConfig, start: Pose2) -> Self {
        let drift = Rng::new(config.odometry.seed ^ 0x6f64_6f6d);
        Self {
            config,
            pose: start,
            odom: start,
            drift,
        }
    }

    /// The true pose (world from base).
    #[must_use]
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// The odometry estimate of the pose.
    #[must_use]
    pub fn odom(&self) -> Pose2 {
        self.odom
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &RobotConfig {
        &self.config
    }

    /// Whether the robot's disk at `p` is clear of every wall and piece of furniture.
    #[must_use]
    pub fn fits(&self, scene: &Scene, p: [f64; 2]) -> bool {
        scene.clearance_m(p) >= self.config.radius_m
    }

    /// Executes one action; a forward move stops at the first contact.
    pub fn step(&mut self, scene: &Scene, action: Action) -> StepOutcome {
        let turn = self.config.turn_step_deg.to_radians();
        let (moved_m, dyaw, collided) = match action {
            Action::Stop => (0.0, 0.0, false),
            Action::TurnLeft => (0.0, turn, false),
            Action::TurnRight => (0.0, -turn, false),
            Action::MoveForward => {
                let step = self.config.forward_step_m;
                let n = (step / CONTACT_STEP_M).ceil() as usize;
                let mut moved = 0.0;
                let mut hit = false;
                for k in 1..=n {
                    let d = (k as f64 * CONTACT_STEP_M).min(step);
                    if !self.fits(scene, self.pose.transform([d, 0.0])) {
                        hit = true;
                        break;
                    }
                    moved = d;
                }
                (moved, 0.0, hit)
            }
        };
        let p = self.pose.transform([moved_m, 0.0]);
        self.pose = Pose2::new(p[0], p[1], wrap_angle(self.pose.yaw_rad + dyaw));
        self.integrate_odometry(action, moved_m, dyaw);
        StepOutcome { collided, moved_m }
    }

    fn integrate_odometry(&mut self, action: Action, moved_m: f64, dyaw: f64) {
        let o = &self.config.odometry;
        let (mut d, mut a) = (moved_m, dyaw);
        if o.enabled && action != Action::Stop {
            d *= 1.0 + o.forward_scale_sigma * self.drift.normal();
            a += o.yaw_sigma_per_m_rad * moved_m * self.drift.normal();
            if matches!(action, Action::TurnLeft | Action::TurnRight) {
                a += o.yaw_sigma_per_turn_rad * self.drift.normal();
            }
        }
        let p = self.odom.transform([d, 0.0]);
        self.odom = Pose2::new(p[0], p[1], wrap_angle(self.odom.yaw_rad + a));
    }
}

/// Turns a waypoint path into discrete actions: turn towards the next waypoint until it is within
/// half a turn step of straight ahead, then drive; a waypoint within `reach_m` counts as reached.
#[derive(Debug, Clone, PartialEq)]
pub struct PathFollower {
    waypoints_m: Vec<[f64; 2]>,
    next: usize,
    reach_m: f64,
}

/// Longest path a follower accepts.
pub const MAX_WAYPOINTS: usize = 10_000;

impl PathFollower {
    /// A follower for `waypoints_m` (world x, y).
    ///
    /// # Errors
    /// [`SimError::InvalidPath`] for more than [`MAX_WAYPOINTS`] points, a non-finite point or a
    /// reach outside 0.05..=2 m.
    pub fn new(waypoints_m: Vec<[f64; 2]>, reach_m: f64) -> Result<Self, SimError> {
        if waypoints_m.len() > MAX_WAYPOINTS {
            return Err(SimError::InvalidPath {
                reason: format!("{} waypoints, at most {MAX_WAYPOINTS}", waypoints_m.len()),
            });
        }
        if let Some(p) = waypoints_m
            .iter()
            .find(|p| !p[0].is_finite() || !p[1].is_finite())
        {
            return Err(SimError::InvalidPath {
                reason: format!("waypoint {p:?} is not finite"),
            });
        }
        if !(0.05..=2.0).contains(&reach_m) {
            return Err(SimError::InvalidPath {
                reason: format!("reach_m {reach_m} outside 0.05 ..= 2"),
            });
        }
        Ok(Self {
            waypoints_m,
            next: 0,
            reach_m,
        })
    }

    /// Whether every waypoint has been reached.
    #[must_use]
    pub fn is_done(&self) -> bool {
        self.next >= self.waypoints_m.len()
    }

    /// Index of the waypoint being driven to.
    #[must_use]
    pub fn next_index(&self) -> usize {
        self.next
    }

    /// The action to take from `pose`; [`Action::Stop`] once done.
    pub fn next_action(&mut self, pose: &Pose2, config: &RobotConfig) -> Action {
        while let Some(w) = self.waypoints_m.get(self.next) {
            if (w[0] - pose.x_m).hypot(w[1] - pose.y_m) <= self.reach_m {
                self.next += 1;
            } else {
                break;
            }
        }
        let Some(w) = self.waypoints_m.get(self.next) else {
            return Action::Stop;
        };
        let bearing = wrap_angle((w[1] - pose.y_m).atan2(w[0] - pose.x_m) - pose.yaw_rad);
        let half_turn = config.turn_step_deg.to_radians() / 2.0;
        if bearing > half_turn {
            Action::TurnLeft
        } else if bearing < -half_turn {
            Action::TurnRight
        } else {
            Action::MoveForward
        }
    }
}

/// A seeded random walk for scripted runs: forward with probability `forward_probability`,
/// otherwise a turn; after a collision it keeps turning one way for 3 to 9 steps.
#[derive(Debug, Clone)]
pub struct RandomWalk {
    rng: Rng,
    forward_probability: f64,
    turns_left: u32,
    turn: Action,
}

impl RandomWalk {
    /// A walk drawn from `seed`; `forward_probability` is clamped to 0..=1.
    #[must_use]
    pub fn new(seed: u64, forward_probability: f64) -> Self {
        Self {
            rng: Rng::new(seed ^ 0x7761_6c6b),
            forward_probability: forward_probability.clamp(0.0, 1.0),
            turns_left: 0,
            turn: Action::TurnLeft,
        }
    }

    /// The next action, given what the previous one did (`None` at the start).
    pub fn next_action(&mut self, last: Option<StepOutcome>) -> Action {
        if last.is_some_and(|o| o.collided) {
            self.turns_left = self.rng.int(3, 9) as u32;
            self.turn = if self.rng.chance(0.5) {
                Action::TurnLeft
            } else {
                Action::TurnRight
            };
        }
        if self.turns_left > 0 {
            self.turns_left -= 1;
            return self.turn;
        }
        if self.rng.chance(self.forward_probability) {
            Action::MoveForward
        } else if self.rng.chance(0.5) {
            Action::TurnLeft
        } else {
            Action::TurnRight
        }
    }
}
