//! The simulated robot as drivers run it, the mirror of [`crate::ingest`]: a simulator observation as the
//! RGB-D frame, odometry and detections a camera driver, an odometry driver and a detector node publish
//! ([`rgbd_frame`], [`odometry`], [`detections`]), the ports the simulated robot publishes them on, and the
//! goal follower that drives it from the daemon's GOAL messages ([`Driver`]).
//!
//! For `lookaround sim`, `lookaround demo` and the gym (which fuses these messages through the same
//! `Ingest` the daemon uses). Not for: rendering or the synthetic detector (`lookaround_sim`).

use std::time::Duration;

use lcm_types::lookaround::{Detection, Detections, Goal, MaskRle, Odometry, RgbdFrame};
use lookaround_ports::{InputPort, OutputPort, PortError, Ports};
use lookaround_sim::{Action, Observation, PathFollower, Sim};
use rand::{RngExt as _, SeedableRng as _};

use crate::config::PortsConfig;
use crate::pose::{odometry_message, pose_from_isometry};

/// How the simulated robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Walk {
    /// Follow GOAL messages; turn in place while there is none.
    Goals,
    /// A random walk.
    Random,
    /// Turn in place.
    Spin,
}

/// The simulator's ports.
#[derive(Debug)]
pub struct SimPorts {
    pub rgbd: OutputPort<RgbdFrame>,
    pub odometry: OutputPort<Odometry>,
    pub detections: OutputPort<Detections>,
    pub goal: InputPort<Goal>,
}

impl SimPorts {
    /// The other ends of the daemon's ports bound in `bindings`.
    pub fn open(ports: &mut Ports, bindings: &PortsConfig) -> Result<Self, PortError> {
        let p = bindings;
        Ok(Self {
            rgbd: ports.output("/sim/rgbd:o", &p.rgbd)?,
            odometry: ports.output("/sim/odometry:o", &p.odometry)?,
            detections: ports.output("/sim/detections:o", &p.detections)?,
            goal: ports.input("/sim/goal:i", &p.goal)?,
        })
    }
}

/// What the simulated robot does between observations: follows the latest goal's path, or walks.
#[derive(Debug)]
pub struct Driver {
    walk: Walk,
    follower: Option<PathFollower>,
    rng: rand::rngs::StdRng,
    reach_m: f64,
    /// GOAL messages taken.
    pub goals_received: u64,
    /// GOAL messages whose path could not be followed.
    pub goals_rejected: u64,
}

impl Driver {
    /// A robot that moves by `walk`; `seed` seeds the random walk.
    pub fn new(walk: Walk, seed: u64) -> Self {
        Self {
            walk,
            follower: None,
            rng: rand::rngs::StdRng::seed_from_u64(seed),
            reach_m: 0.2,
            goals_received: 0,
            goals_rejected: 0,
        }
    }

    /// Takes a new goal: its path replaces the one being followed.
    pub fn set_goal(&mut self, goal: &Goal) {
        self.goals_received += 1;
        let mut waypoints: Vec<[f64; 2]> = goal.path_xy_m.clone();
        if waypoints.is_empty() {
            waypoints.push([goal.x_m, goal.y_m]);
        }
        match PathFollower::new(waypoints, self.reach_m) {
            Ok(f) => self.follower = Some(f),
            Err(_) => {
                self.goals_rejected += 1;
                self.follower = None;
            }
        }
    }

    /// The next action.
    pub fn next_action(&mut self, sim: &Sim) -> Action {
        match self.walk {
            Walk::Spin => Action::TurnLeft,
            Walk::Random => match self.rng.random_range(0..10) {
                0..=5 => Action::MoveForward,
                6 | 7 => Action::TurnLeft,
                _ => Action::TurnRight,
            },
            Walk::Goals => match &mut self.follower {
                // Goals are in the odometry frame, so the robot follows them by its odometry, as a real one does.
                Some(f) if !f.is_done() => f.next_action(&sim.robot().odom(), sim.robot().config()),
                // No goal yet, or the last one reached: look around in place until the next one.
                _ => Action::TurnLeft,
            },
        }
    }
}

/// Publishes one observation: odometry first (at the frame's time, so the frame's pose is known when it
/// arrives), then the frame, then its detections.
pub fn publish(
    ports: &mut SimPorts,
    obs: &Observation,
    sequence: i64,
    stamp_ns: i64,
) -> Result<(), PortError> {
    ports.odometry.send(&odometry(obs, stamp_ns))?;
    ports.rgbd.send(&rgbd_frame(obs, sequence, stamp_ns))?;
    ports.detections.send(&detections(obs, sequence, stamp_ns))?;
    Ok(())
}

/// The observation's odometry as a driver publishes it (the odometry frame is the map frame).
pub fn odometry(obs: &Observation, stamp_ns: i64) -> Odometry {
    odometry_message(stamp_ns, &obs.odom_from_base)
}

/// The observation's colour and depth as a RealSense driver publishes them.
pub fn rgbd_frame(obs: &Observation, sequence: i64, stamp_ns: i64) -> RgbdFrame {
    let f = &obs.frame;
    let k = intrinsics(obs);
    let depth_z16: Vec<u8> = f.depth_z16.iter().flat_map(|d| d.to_le_bytes()).collect();
    RgbdFrame {
        stamp_ns,
        sequence,
        frame_id: "camera_color_optical_frame".into(),
        width: k.width as i32,
        height: k.height as i32,
        fx_px: k.fx,
        fy_px: k.fy,
        cx_px: k.cx,
        cy_px: k.cy,
        distortion_model: "none".into(),
        num_distortion: 0,
        distortion: Vec::new(),
        depth_scale_m: f.depth_scale_m,
        base_frame_id: "base_link".into(),
        base_from_camera: pose_from_isometry(&obs.base_from_camera),
        color_size: f.rgb8.len() as i32,
        color_rgb8: f.rgb8.clone(),
        depth_size: depth_z16.len() as i32,
        depth_z16,
    }
}

/// The synthetic detector's output as a detector node publishes it.
pub fn detections(obs: &Observation, sequence: i64, stamp_ns: i64) -> Detections {
    let k = intrinsics(obs);
    let detections: Vec<Detection> = obs
        .detections
        .iter()
        .map(|d| Detection {
            class_id: i16::from(d.class_id),
            score: d.score,
            num_scores: d.class_scores.len() as i16,
            class_scores: d.class_scores.to_vec(),
            box_xyxy_px: d.box_px,
            mask: MaskRle::from_mask(
                d.mask.u0 as i32,
                d.mask.v0 as i32,
                d.mask.width as i32,
                d.mask.height as i32,
                &d.mask.bits,
            )
            .unwrap_or_default(),
        })
        .collect();
    let class_names: Vec<String> = lookaround_sim::ObjectClass::ALL
        .iter()
        .map(|c| c.name().to_owned())
        .collect();
    Detections {
        stamp_ns,
        frame_sequence: sequence,
        width: k.width as i32,
        height: k.height as i32,
        detector_name: "lookaround-sim synthetic detector".into(),
        num_classes: class_names.len() as i16,
        class_names,
        num_detections: detections.len() as i32,
        detections,
    }
}

/// The frame's intrinsics; a frame always has them once rendered (an empty default frame has zeros).
fn intrinsics(obs: &Observation) -> lookaround_sim::Intrinsics {
    obs.frame.intrinsics.unwrap_or(lookaround_sim::Intrinsics {
        width: 0,
        height: 0,
        fx: 0.0,
        fy: 0.0,
        cx: 0.0,
        cy: 0.0,
    })
}

/// One step of the simulated robot: take the goals that arrived, act, observe, publish. The frame is
/// stamped `start_ns` plus simulated time.
pub fn step_and_publish(
    sim: &mut Sim,
    driver: &mut Driver,
    ports: &mut SimPorts,
    step: u64,
    start_ns: i64,
) -> Result<Observation, PortError> {
    while let Some(goal) = ports.goal.recv(Duration::ZERO)? {
        driver.set_goal(&goal);
    }
    let action = driver.next_action(sim);
    sim.step(action);
    let obs = sim.observe();
    publish(ports, &obs, step as i64, start_ns + obs.stamp_ns as i64)?;
    Ok(obs)
}
