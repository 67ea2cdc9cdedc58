//! The simulated robot for Look Around: procedural homes, a level RGB-D camera, a discrete-action
//! robot with odometry, and a synthetic detector whose errors depend on viewpoint.
//!
//! For: standing in for the robot and its Mask R-CNN (through the `lookaround sim` wiring) and
//! training exploration policies in-process ([`Sim`]). It returns plain data — images as byte and
//! `u16` buffers, poses as `nalgebra` isometries, detections with full score vectors and masks.
//!
//! Not for: transport (it knows nothing of LCM or ports), mapping, planning or learning; and not a
//! photorealistic renderer — solids are vertical prisms and the camera is level.
//!
//! Frames: world is z-up with the floor at z = 0; the robot base has x forward, y left, z up; the
//! camera's optical frame has x right, y down, z forward. Class ids follow the project convention
//! (see [`class`]).

pub mod appearance;
pub mod camera;
pub mod class;
pub mod detector;
pub mod error;
pub mod geometry;
pub mod picture;
pub mod render;
pub mod rng;
pub mod robot;
pub mod scene;
pub mod sim;
pub mod split;

pub use appearance::AppearanceDomain;
pub use camera::{CameraConfig, CameraPreset, DepthNoiseConfig, Intrinsics};
pub use class::{BACKGROUND_INDEX, DistractorKind, NUM_CLASSES, NUM_SCORES, ObjectClass, ObjectKind};
pub use detector::{Detection, Detector, DetectorConfig, InstanceTruth, Mask};
pub use error::SimError;
pub use geometry::Pose2;
pub use render::{InstancePixels, Renderer, RgbdFrame};
pub use robot::{Action, OdometryNoiseConfig, PathFollower, RandomWalk, Robot, RobotConfig, StepOutcome};
pub use scene::{OccupancyGrid, Scene, SceneConfig};
pub use sim::{Observation, Sim, SimConfig};
pub use split::{SceneSplit, SeedOutOfSplit};
