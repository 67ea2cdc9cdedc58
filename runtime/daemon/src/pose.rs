//! Conversions between message poses and `nalgebra` isometries, checked.

use lcm_types::lookaround::{Odometry, Pose3, Twist3};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Why a message pose is not a rigid transform.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("pose has a non-finite value: position {position:?}, orientation {orientation:?}")]
    NotFinite {
        position: [f64; 3],
        orientation: [f64; 4],
    },
    #[error("orientation {orientation:?} is not a unit quaternion (norm {norm}, expected 1 ± 1e-3)")]
    NotUnit { orientation: [f64; 4], norm: f64 },
}

/// `parent_from_child` from a message pose; the quaternion must be unit within 1e-3 and is renormalised.
pub fn isometry_from_pose(pose: &Pose3) -> Result<Isometry3<f64>, PoseError> {
    let [x, y, z] = pose.position_m;
    let [qx, qy, qz, qw] = pose.orientation_xyzw;
    if !pose
        .position_m
        .iter()
        .chain(&pose.orientation_xyzw)
        .all(|v| v.is_finite())
    {
        return Err(PoseError::NotFinite {
            position: pose.position_m,
            orientation: pose.orientation_xyzw,
        });
    }
    let q = Quaternion::new(qw, qx, qy, qz);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(PoseError::NotUnit {
            orientation: pose.orientation_xyzw,
            norm,
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The message pose of `parent_from_child`.
pub fn pose_from_isometry(iso: &Isometry3<f64>) -> Pose3 {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose3 {
        position_m: [t.x, t.y, t.z],
        orientation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// An odometry message with only the pose (`odom` → `base_link`): what the simulator publishes and what
/// the frame queue keeps beside each keyframe. No twist, no covariances.
pub fn odometry_message(stamp_ns: i64, odom_from_base: &Isometry3<f64>) -> Odometry {
    Odometry {
        stamp_ns,
        frame_id: "odom".into(),
        child_frame_id: "base_link".into(),
        pose: pose_from_isometry(odom_from_base),
        twist: Twist3::default(),
        pose_covariance: [[0.0; 6]; 6],
        twist_covariance: [[0.0; 6]; 6],
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn round_trip_and_rejections() {
        let iso = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.1, 0.2, 1.3));
        let back = isometry_from_pose(&pose_from_isometry(&iso)).unwrap();
        assert!((back.to_homogeneous() - iso.to_homogeneous()).norm() < 1e-12);
        let bad = Pose3 {
            position_m: [f64::NAN, 0.0, 0.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        };
        assert!(matches!(
            isometry_from_pose(&bad),
            Err(PoseError::NotFinite { .. })
        ));
        let zero = Pose3 {
            position_m: [0.0; 3],
            orientation_xyzw: [0.0; 4],
        };
        assert!(matches!(
            isometry_from_pose(&zero),
            Err(PoseError::NotUnit { .. })
        ));
    }
}
