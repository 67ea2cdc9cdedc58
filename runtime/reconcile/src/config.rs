//! `[reconcile]`: how keyframes are labelled from the map.

use serde::Deserialize;

/// Image size at which [`ReconcileConfig::min_pixels`] is stated.
pub const REFERENCE_PIXELS: u64 = 640 * 480;

/// Disagreement Reconciliation's settings (`[reconcile]` of `config/lookaround.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconcileConfig {
    /// A pixel whose lifted point is not in an object voxel takes the object of the nearest object-voxel
    /// centre among its voxel's 26 neighbours within this distance, metres (0.1: two voxels; see
    /// `lookaround_map::VoxelIndex`).
    pub tolerance_m: f64,
    /// Objects with fewer pixels in a frame are left out of that frame; stated at 640x480 and scaled with the
    /// image area (paper: 100).
    pub min_pixels: u32,
    /// Objects the map fused from fewer detections than this are not labels in any frame (a detector's
    /// one-view mistake becomes a map object too); their pixels are left unlabelled, not given to a
    /// neighbour. 1 keeps every object (the paper's rule).
    pub min_observations: u64,
    /// Bytes the snapshot's voxel index may reserve; 0: the map's `budget_bytes` (an index of a snapshot of
    /// a map within that budget always fits it).
    pub index_budget_bytes: usize,
}

impl Default for ReconcileConfig {
    fn default() -> Self {
        Self {
            tolerance_m: 0.1,
            min_pixels: 100,
            min_observations: 1,
            index_budget_bytes: 0,
        }
    }
}

impl ReconcileConfig {
    /// Checks every field; the error names the key, its value and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.tolerance_m.is_finite() && (0.0..=1.0).contains(&self.tolerance_m)) {
            return Err(format!(
                "reconcile.tolerance_m = {}: expected a number in [0, 1] metres",
                self.tolerance_m
            ));
        }
        Ok(())
    }

    /// The minimum pixel count for a `width` x `height` image (at least 1).
    pub fn min_pixels_for(&self, width: u32, height: u32) -> u32 {
        let scaled = u64::from(self.min_pixels) * u64::from(width) * u64::from(height) / REFERENCE_PIXELS;
        u32::try_from(scaled).unwrap_or(u32::MAX).max(1)
    }
}
