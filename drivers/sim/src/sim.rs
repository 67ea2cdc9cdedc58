//! The in-process simulator: reset with a seed, step with an action, observe.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::detector::{Detection, Detector, DetectorConfig, InstanceTruth};
use crate::error::SimError;
use crate::geometry::Pose2;
use crate::render::{InstancePixels, Renderer, RgbdFrame};
use crate::robot::{Action, PathFollower, Robot, RobotConfig, StepOutcome};
use crate::scene::{Scene, SceneConfig};

/// Everything the simulator needs; loads from the `[sim]` table of the project's TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Scene seed. Splits: train 0..1000000, val 1000000..1100000, test 1100000..1200000. The demo sets it
    /// from --test-scene or --scene-seed.
    pub scene_seed: u64,
    /// Procedural homes.
    pub scene: SceneConfig,
    /// The level pinhole RGB-D camera (the paper's simulator camera: 79 deg HFOV, 0.88 m high).
    pub camera: CameraConfig,
    /// The robot's discrete actions.
    pub robot: RobotConfig,
    /// The synthetic detector: Mask R-CNN-like outputs whose mistakes depend on the viewpoint. The model is
    /// written out in drivers/sim/README.md. Weights, shares and sigmas below are all in 0..=1.
    pub detector: DetectorConfig,
    /// Simulated time per action, ns, 1_000_000..=10_000_000_000 (0.5 s).
    pub step_period_ns: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            scene_seed: 0,
            scene: SceneConfig::default(),
            camera: CameraConfig::default(),
            robot: RobotConfig::default(),
            detector: DetectorConfig::default(),
            step_period_ns: 500_000_000,
        }
    }
}

impl SimConfig {
    /// Checks every part.
    ///
    /// # Errors
    /// [`SimError::Config`] naming the first bad field.
    pub fn validate(&self) -> Result<(), SimError> {
        self.scene.validate()?;
        self.camera.validate()?;
        self.robot.validate()?;
        self.detector.validate()?;
        if !(1_000_000..=10_000_000_000).contains(&self.step_period_ns) {
            return Err(SimError::Config {
                field: "sim.step_period_ns",
                value: self.step_period_ns.to_string(),
                allowed: "1_000_000 ..= 10_000_000_000",
            });
        }
        Ok(())
    }
}

/// One observation: the RGB-D frame, detections, ground truth and poses.
#[derive(Debug, Clone, Default)]
pub struct Observation {
    /// Index of this observation since the last reset (0, 1, ...).
    pub frame_index: u64,
    /// Simulated time: actions since reset × step period (ns).
    pub stamp_ns: u64,
    /// Colour, depth and instance ids.
    pub frame: RgbdFrame,
    /// Per-object visible and amodal pixel counts (indexed by instance id).
    pub pixels: InstancePixels,
    /// Detections of the synthetic detector.
    pub detections: Vec<Detection>,
    /// Ground truth for every object with at least one visible pixel.
    pub truth: Vec<InstanceTruth>,
    /// The true planar pose.
    pub pose: Pose2,
    /// True pose of the base in the world.
    pub world_from_base: Isometry3<f64>,
    /// Odometry's estimate of the same (equal to `world_from_base` without drift).
    pub odom_from_base: Isometry3<f64>,
    /// The camera's optical frame in the base frame (fixed).
    pub base_from_camera: Isometry3<f64>,
}

/// The simulated robot in its home. Not shared between threads while stepping (`&mut self`);
/// run one `Sim` per thread for parallel rollouts.
#[derive(Debug, Clone)]
pub struct Sim {
    config: SimConfig,
    scene: Scene,
    renderer: Renderer,
    detector: Detector,
    robot: Robot,
    steps: u64,
    frames: u64,
}

impl Sim {
    /// A simulator in the scene generated from `config.scene_seed`.
    ///
    /// # Errors
    /// [`SimError::Config`] for a bad configuration.
    pub fn new(config: SimConfig) -> Result<Self, SimError> {
        config.validate()?;
        let scene = Scene::generate(config.scene_seed, &config.scene)?;
        Self::with_scene(config, scene)
    }

    /// A simulator in a given (for example loaded) scene.
    ///
    /// # Errors
    /// [`SimError::Config`], or [`SimError::InvalidScene`] for a scene that fails its checks or
    /// whose start the robot does not fit at.
    pub fn with_scene(config: SimConfig, scene: Scene) -> Result<Self, SimError> {
        config.validate()?;
        scene.check()?;
        if scene.clearance_m([scene.start.x_m, scene.start.y_m]) < config.robot.radius_m {
            return Err(SimError::InvalidScene {
                reason: format!(
                    "the robot (radius {} m) does not fit at the start {:?}",
                    config.robot.radius_m, scene.start
                ),
            });
        }
        let domain = &config.scene.appearance;
        let renderer = Renderer::new(&scene, domain.ambient, domain.light_dir);
        let detector = Detector::new(&scene, config.detector.clone())?;
        let robot = Robot::new(config.robot.clone(), scene.start);
        Ok(Self {
            config,
            scene,
            renderer,
            detector,
            robot,
            steps: 0,
            frames: 0,
        })
    }

    /// Generates the scene for `scene_seed` and puts the robot at its start.
    ///
    /// # Errors
    /// [`SimError::Config`] (the configuration was checked before, so only on internal misuse).
    pub fn reset(&mut self, scene_seed: u64) -> Result<(), SimError> {
        self.config.scene_seed = scene_seed;
        let scene = Scene::generate(scene_seed, &self.config.scene)?;
        *self = Self::with_scene(self.config.clone(), scene)?;
        Ok(())
    }

    /// Puts the robot back at the scene's start, keeping the scene.
    pub fn reset_robot(&mut self) {
        self.robot = Robot::new(self.config.robot.clone(), self.scene.start);
        self.steps = 0;
        self.frames = 0;
    }

    /// Executes one action.
    pub fn step(&mut self, action: Action) -> StepOutcome {
        self.steps += 1;
        self.robot.step(&self.scene, action)
    }

    /// Takes the follower's next action; `None` once the path is done.
    pub fn follow(&mut self, follower: &mut PathFollower) -> Option<StepOutcome> {
        let pose = self.robot.pose();
        match follower.next_action(&pose, self.robot.config()) {
            Action::Stop => None,
            a => Some(self.step(a)),
        }
    }

    /// Moves the robot to `pose` (for scripted views and tests).
    ///
    /// # Errors
    /// [`SimError::InvalidPath`] when the robot would intersect a wall or furniture there.
    pub fn teleport(&mut self, pose: Pose2) -> Result<(), SimError> {
        if !self.robot.fits(&self.scene, [pose.x_m, pose.y_m]) {
            return Err(SimError::InvalidPath {
                reason: format!("robot does not fit at {pose:?}"),
            });
        }
        self.robot = Robot::new(self.config.robot.clone(), pose);
        Ok(())
    }

    /// Renders and detects from the current pose.
    #[must_use]
    pub fn observe(&mut self) -> Observation {
        let mut obs = Observation::default();
        self.observe_into(&mut obs);
        obs
    }

    /// Like [`Sim::observe`], reusing `obs`'s buffers.
    pub fn observe_into(&mut self, obs: &mut Observation) {
        let pose = self.robot.pose();
        let frame_index = self.frames;
        self.frames += 1;
        self.renderer.render(
            &self.config.camera,
            &pose,
            frame_index,
            &mut obs.frame,
            &mut obs.pixels,
        );
        self.detector.detect(
            &self.scene,
            &self.config.camera,
            &pose,
            &obs.frame,
            &obs.pixels,
            frame_index,
            &mut obs.detections,
            &mut obs.truth,
        );
        obs.frame_index = frame_index;
        obs.stamp_ns = self.stamp_ns();
        obs.pose = pose;
        obs.world_from_base = pose.to_isometry();
        obs.odom_from_base = self.robot.odom().to_isometry();
        obs.base_from_camera = self.config.camera.base_from_camera();
    }

    /// Simulated time since reset (ns).
    #[must_use]
    pub fn stamp_ns(&self) -> u64 {
        self.steps.saturating_mul(self.config.step_period_ns)
    }

    /// The scene.
    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The robot (true pose, odometry).
    #[must_use]
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The detector.
    #[must_use]
    pub fn detector(&self) -> &Detector {
        &self.detector
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly")]
    use super::*;

    #[test]
    fn a_sim_can_move_to_another_thread() {
        fn assert_send<T: Send + Clone>() {}
        assert_send::<Sim>();
        assert_send::<Observation>();
    }

    #[test]
    fn loads_from_toml_with_nested_sections() {
        let text = "scene_seed = 1_100_004\nstep_period_ns = 100_000_000\n[camera]\nwidth = 320\nheight = 240\nhfov_deg = 87.0\nvfov_deg = 58.0\nheight_m = 1.2\n[camera.noise]\nenabled = true\n[robot.odometry]\nenabled = true\n[detector]\nmin_score = 0.5\n";
        let c: SimConfig = toml::from_str(text).unwrap();
        c.validate().unwrap();
        assert_eq!(
            (c.camera.width, c.camera.vfov_deg, c.detector.min_score),
            (320, Some(58.0), 0.5)
        );
        assert!(c.camera.noise.enabled && c.robot.odometry.enabled);
        assert_eq!(c.robot.forward_step_m, 0.25);
    }

    #[test]
    fn unknown_nested_keys_and_bad_values_are_named() {
        let e = toml::from_str::<SimConfig>("[camera.noise]\nsigma = 1\n").unwrap_err();
        assert!(e.to_string().contains("sigma"), "{e}");
        let c: SimConfig = toml::from_str("[detector]\nmin_score = 1.5\n").unwrap();
        let e = c.validate().unwrap_err();
        assert!(
            e.to_string().contains("detector.min_score") && e.to_string().contains("1.5"),
            "{e}"
        );
        let c = SimConfig {
            step_period_ns: 0,
            ..SimConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("step_period_ns"));
    }
}
