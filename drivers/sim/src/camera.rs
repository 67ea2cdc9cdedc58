//! The level pinhole RGB-D camera: intrinsics, mounting on the robot, presets and depth noise.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Largest image the renderer accepts.
pub const MAX_WIDTH: u32 = 640;
/// Largest image the renderer accepts.
pub const MAX_HEIGHT: u32 = 480;

/// Pinhole intrinsics in pixels; the optical frame has x right, y down, z forward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point x (px); pixel `u`'s centre is at coordinate `u` (OpenCV convention), so the
    /// image spans -0.5 ..= width - 0.5.
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
}

impl Intrinsics {
    /// The camera-frame point seen at pixel centre `(u, v)` at z-depth `depth_m`.
    #[must_use]
    pub fn back_project(&self, u: u32, v: u32, depth_m: f64) -> Point3<f64> {
        let x = (f64::from(u) - self.cx) / self.fx;
        let y = (f64::from(v) - self.cy) / self.fy;
        Point3::new(x * depth_m, y * depth_m, depth_m)
    }

    /// The (continuous) pixel coordinates of a camera-frame point in front of the camera; pixel
    /// `u` covers `u - 0.5 .. u + 0.5`.
    #[must_use]
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        (p.z > 1e-9).then(|| [self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }
}

/// The two camera set-ups of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPreset {
    /// The paper's simulator: HFOV 79°, square pixels, 0.88 m above the floor.
    Habitat,
    /// RealSense D455 on the R1 robot: 87° × 58°, 1.2 m above the floor.
    D455,
}

/// RealSense-like depth noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DepthNoiseConfig {
    /// Apply noise at all.
    pub enabled: bool,
    /// Standard deviation is sigma_per_m2 * z^2, 1/m, 0..=0.1; 0.005 gives the D455's 2 % at 4 m.
    pub sigma_per_m2: f64,
    /// Probability that a pixel at a depth edge reads 0, 0..=1.
    pub edge_dropout: f64,
    /// A pixel is at an edge when a 4-neighbour's depth differs by more than this share of its own, 0..=1.
    pub edge_jump_ratio: f64,
    /// Probability that any other pixel reads 0, 0..=1.
    pub dropout: f64,
    /// Seed of the noise stream (mixed with the frame index).
    pub seed: u64,
}

impl Default for DepthNoiseConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            sigma_per_m2: 0.005,
            edge_dropout: 0.6,
            edge_jump_ratio: 0.06,
            dropout: 0.003,
            seed: 0,
        }
    }
}

/// The camera: image size, field of view, mounting and depth encoding. The camera is level
/// (optical axis horizontal, looking along the robot's +x); this is what makes column ray casting
/// exact (see `render`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width, px, 8..=640.
    pub width: u32,
    /// Image height, px, 8..=480.
    pub height: u32,
    /// Horizontal field of view, deg, 20..=150.
    pub hfov_deg: f64,
    /// Vertical field of view, deg, 15..=120. Absent (the default): square pixels, fy = fx. The RealSense
    /// D455 on the R1 robot has 58.
    #[schemars(example = 58.0)]
    pub vfov_deg: Option<f64>,
    /// Height of the optical centre above the floor, m, 0.1..=2.2.
    pub height_m: f64,
    /// Forward offset of the optical centre from the robot's centre, m, -0.5..=0.5.
    pub forward_offset_m: f64,
    /// Depth unit of the z16 image, m per unit, 0.0001..=0.01 (RealSense: 0.001).
    pub depth_scale_m: f64,
    /// Nearer than this reads 0 (no depth), m; >= 0.
    pub min_depth_m: f64,
    /// Farther than this reads 0, m; above min_depth_m and at most depth_scale_m * 65535.
    pub max_depth_m: f64,
    /// RealSense-like depth noise.
    pub noise: DepthNoiseConfig,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self::preset(CameraPreset::Habitat, 640, 480)
    }
}

impl CameraConfig {
    /// A preset at the given resolution.
    #[must_use]
    pub fn preset(preset: CameraPreset, width: u32, height: u32) -> Self {
        let (hfov_deg, vfov_deg, height_m, min_depth_m, noise) = match preset {
            CameraPreset::Habitat => (79.0, None, 0.88, 0.05, DepthNoiseConfig::default()),
            CameraPreset::D455 => (
                87.0,
                Some(58.0),
                1.2,
                0.4,
                DepthNoiseConfig {
                    enabled: true,
                    ..DepthNoiseConfig::default()
                },
            ),
        };
        Self {
            width,
            height,
            hfov_deg,
            vfov_deg,
            height_m,
            forward_offset_m: 0.0,
            depth_scale_m: 0.001,
            min_depth_m,
            max_depth_m: 20.0,
            noise,
        }
    }

    /// Checks ranges.
    ///
    /// # Errors
    /// [`SimError::Config`] naming the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, value: String, allowed: &'static str| {
            Err(SimError::Config {
                field,
                value,
                allowed,
            })
        };
        if !(8..=MAX_WIDTH).contains(&self.width) {
            return bad("camera.width", self.width.to_string(), "8 ..= 640");
        }
        if !(8..=MAX_HEIGHT).contains(&self.height) {
            return bad("camera.height", self.height.to_string(), "8 ..= 480");
        }
        if !(20.0..=150.0).contains(&self.hfov_deg) {
            return bad("camera.hfov_deg", self.hfov_deg.to_string(), "20 ..= 150");
        }
        if let Some(v) = self.vfov_deg
            && !(15.0..=120.0).contains(&v)
        {
            return bad(
                "camera.vfov_deg",
                v.to_string(),
                "15 ..= 120, or absent for square pixels",
            );
        }
        if !(0.1..=2.2).contains(&self.height_m) {
            return bad(
                "camera.height_m",
                self.height_m.to_string(),
                "0.1 ..= 2.2 (below the ceiling)",
            );
        }
        if !(-0.5..=0.5).contains(&self.forward_offset_m) {
            return bad(
                "camera.forward_offset_m",
                self.forward_offset_m.to_string(),
                "-0.5 ..= 0.5",
            );
        }
        if !(1e-4..=0.01).contains(&self.depth_scale_m) {
            return bad(
                "camera.depth_scale_m",
                self.depth_scale_m.to_string(),
                "0.0001 ..= 0.01",
            );
        }
        if !(self.min_depth_m >= 0.0
            && self.max_depth_m > self.min_depth_m
            && self.max_depth_m <= self.depth_scale_m * f64::from(u16::MAX))
        {
            return bad(
                "camera.min_depth_m/max_depth_m",
                format!("{}..{}", self.min_depth_m, self.max_depth_m),
                "0 <= min < max <= depth_scale_m * 65535",
            );
        }
        let n = &self.noise;
        for (field, p) in [
            ("camera.noise.edge_dropout", n.edge_dropout),
            ("camera.noise.dropout", n.dropout),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(field, p.to_string(), "0 ..= 1");
            }
        }
        if !(0.0..=0.1).contains(&n.sigma_per_m2) {
            return bad(
                "camera.noise.sigma_per_m2",
                n.sigma_per_m2.to_string(),
                "0 ..= 0.1",
            );
        }
        if !(0.0..=1.0).contains(&n.edge_jump_ratio) {
            return bad(
                "camera.noise.edge_jump_ratio",
                n.edge_jump_ratio.to_string(),
                "0 ..= 1",
            );
        }
        Ok(())
    }

    /// The pinhole intrinsics.
    #[must_use]
    pub fn intrinsics(&self) -> Intrinsics {
        let w = f64::from(self.width);
        let h = f64::from(self.height);
        let fx = w / 2.0 / (self.hfov_deg.to_radians() / 2.0).tan();
        let fy = match self.vfov_deg {
            Some(v) => h / 2.0 / (v.to_radians() / 2.0).tan(),
            None => fx,
        };
        Intrinsics {
            width: self.width,
            height: self.height,
            fx,
            fy,
            cx: w / 2.0 - 0.5,
            cy: h / 2.0 - 0.5,
        }
    }

    /// The camera's optical frame in the robot base frame (base: x forward, y left, z up).
    #[must_use]
    pub fn base_from_camera(&self) -> Isometry3<f64> {
        // Columns are the optical axes (x right, y down, z forward) written in base coordinates.
        let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        Isometry3::from_parts(
            Translation3::new(self.forward_offset_m, 0.0, self.height_m),
            rotation,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_the_paper() {
        let h = CameraConfig::preset(CameraPreset::Habitat, 640, 480).intrinsics();
        let hfov = 2.0 * (320.0 / h.fx).atan();
        assert!((hfov.to_degrees() - 79.0).abs() < 1e-9);
        assert_eq!(h.fx, h.fy);
        let d = CameraConfig::preset(CameraPreset::D455, 640, 480);
        let k = d.intrinsics();
        assert!((2.0 * (240.0 / k.fy).atan().to_degrees() - 58.0).abs() < 1e-9);
        assert_eq!(d.height_m, 1.2);
        assert!(d.validate().is_ok());
    }

    #[test]
    fn optical_axis_points_forward() {
        let c = CameraConfig::default();
        let forward = c.base_from_camera() * Point3::new(0.0, 0.0, 1.0);
        assert!((forward - Point3::new(1.0, 0.0, c.height_m)).norm() < 1e-12);
        let right = c.base_from_camera() * Point3::new(1.0, 0.0, 0.0);
        assert!((right - Point3::new(0.0, -1.0, c.height_m)).norm() < 1e-12);
    }

    #[test]
    fn bad_sizes_are_named() {
        let c = CameraConfig {
            width: 1280,
            ..CameraConfig::default()
        };
        let e = c.validate().expect_err("too wide");
        assert!(e.to_string().contains("camera.width"));
    }
}
