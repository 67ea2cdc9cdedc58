//! Which frames to keep: motion since the last keyframe (travelled distance or turned angle) and a rate cap.

use nalgebra::Isometry3;

use crate::config::KeyframeConfig;

/// Slack on the thresholds, so that a step of exactly 0.25 m or 10° read back through floating point counts.
const EPSILON: f64 = 1e-9;

/// A planar pose of the robot base: position in metres and heading in radians, in one fixed frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Heading about z, radians.
    pub yaw_rad: f64,
}

impl Pose2 {
    /// The planar part of a 3D pose (`odom_from_base`): its x, y and yaw.
    pub fn from_isometry(odom_from_base: &Isometry3<f64>) -> Self {
        let t = odom_from_base.translation.vector;
        let (_roll, _pitch, yaw) = odom_from_base.rotation.euler_angles();
        Pose2 {
            x_m: t.x,
            y_m: t.y,
            yaw_rad: yaw,
        }
    }
}

/// Says whether a frame is a keyframe. The first frame is; after that a frame is a keyframe when at least
/// `1 / max_rate_hz` has passed since the last keyframe *and* the base has travelled `travelled_m` or turned
/// `turned_deg` since it. A stamp earlier than the last keyframe's (a replay restarting) starts afresh.
#[derive(Debug, Clone)]
pub struct Keyframer {
    travelled_m: f64,
    turned_rad: f64,
    min_interval_ns: i64,
    last: Option<(Pose2, i64)>,
}

impl Keyframer {
    /// A keyframer with no keyframe yet. `config` should have passed [`KeyframeConfig::validate`].
    pub fn new(config: &KeyframeConfig) -> Self {
        let min_interval_ns = if config.max_rate_hz > 0.0 {
            (1e9 / config.max_rate_hz).round() as i64
        } else {
            0
        };
        Keyframer {
            travelled_m: config.travelled_m,
            turned_rad: config.turned_deg.to_radians(),
            min_interval_ns,
            last: None,
        }
    }

    /// Whether the frame at `pose` taken at `stamp_ns` is a keyframe; if it is, it becomes the reference for
    /// the next one. Non-finite poses are never keyframes.
    pub fn check(&mut self, pose: Pose2, stamp_ns: i64) -> bool {
        if !(pose.x_m.is_finite() && pose.y_m.is_finite() && pose.yaw_rad.is_finite()) {
            return false;
        }
        let take = match self.last {
            None => true,
            Some((_, last_ns)) if stamp_ns < last_ns => true,
            Some((last, last_ns)) => {
                let travelled = (pose.x_m - last.x_m).hypot(pose.y_m - last.y_m);
                let turned = angle_between(pose.yaw_rad, last.yaw_rad);
                stamp_ns - last_ns >= self.min_interval_ns
                    && (travelled >= self.travelled_m - EPSILON || turned >= self.turned_rad - EPSILON)
            }
        };
        if take {
            self.last = Some((pose, stamp_ns));
        }
        take
    }

    /// [`Keyframer::check`] on the planar part of a 3D pose.
    pub fn check_isometry(&mut self, odom_from_base: &Isometry3<f64>, stamp_ns: i64) -> bool {
        self.check(Pose2::from_isometry(odom_from_base), stamp_ns)
    }

    /// Forgets the last keyframe: the next frame is one (start of a new exploration session).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Absolute difference of two headings, wrapped into [0, π].
fn angle_between(a_rad: f64, b_rad: f64) -> f64 {
    let d = (a_rad - b_rad).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    const S: i64 = 1_000_000_000;

    fn pose(x_m: f64, y_m: f64, yaw_deg: f64) -> Pose2 {
        Pose2 {
            x_m,
            y_m,
            yaw_rad: yaw_deg.to_radians(),
        }
    }

    #[test]
    fn first_frame_then_paper_steps() {
        let mut k = Keyframer::new(&KeyframeConfig::default());
        assert!(k.check(pose(0.0, 0.0, 0.0), 0));
        assert!(!k.check(pose(0.24, 0.0, 0.0), 10 * S), "short of 0.25 m");
        assert!(k.check(pose(0.25, 0.0, 0.0), 11 * S), "one forward step");
        assert!(!k.check(pose(0.25, 0.0, 9.0), 12 * S), "short of 10 degrees");
        assert!(k.check(pose(0.25, 0.0, 10.0), 13 * S), "one turn");
        assert!(!k.check(pose(0.25, 0.0, 10.0), 14 * S), "standing still");
    }

    #[test]
    fn rate_cap_holds_back_fast_motion() {
        let config = KeyframeConfig {
            max_rate_hz: 2.0,
            ..KeyframeConfig::default()
        };
        let mut k = Keyframer::new(&config);
        assert!(k.check(pose(0.0, 0.0, 0.0), 0));
        assert!(!k.check(pose(1.0, 0.0, 0.0), S / 2 - 1), "moved far but too soon");
        assert!(k.check(pose(1.0, 0.0, 0.0), S / 2));
    }

    #[test]
    fn headings_wrap_around() {
        let mut k = Keyframer::new(&KeyframeConfig::default());
        assert!(k.check(pose(0.0, 0.0, 175.0), 0));
        assert!(!k.check(pose(0.0, 0.0, -176.0), 10 * S), "9 degrees across ±180");
        assert!(k.check(pose(0.0, 0.0, -175.0), 20 * S), "10 degrees across ±180");
    }

    #[test]
    fn isometry_yaw_and_replay_restart() {
        let mut k = Keyframer::new(&KeyframeConfig::default());
        let at = |yaw_deg: f64| {
            Isometry3::from_parts(
                Translation3::new(1.0, 2.0, 0.3),
                UnitQuaternion::from_euler_angles(0.0, 0.0, f64::to_radians(yaw_deg)),
            )
        };
        assert!(k.check_isometry(&at(0.0), 5 * S));
        assert!(k.check_isometry(&at(12.0), 7 * S));
        assert!(
            k.check_isometry(&at(12.0), S),
            "stamp went backwards: a new start"
        );
        assert!(!k.check(pose(f64::NAN, 0.0, 0.0), 100 * S));
        k.reset();
        assert!(k.check_isometry(&at(12.0), 2 * S));
    }
}
