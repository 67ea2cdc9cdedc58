//! `[reconcile]`: how keyframes are labelled from the map.

use serde::Deserialize;

/// Image size at which [`ReconcileConfig::min_pixels`] is stated.
pub const REFERENCE_PIXELS: u64 = 640 * 480;

/// Disagreement Reconciliation's settings (`[reconcile]` of `config/lookaround.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ReconcileConfig {
    /// A pixel whose lifted point is not in an object voxel takes the object of the nearest object-voxel
    /// centre among its voxel's 26 neighbours within this distance, metres (two voxels: eroded masks and
    /// lifting stride leave the voxels short of the silhouette; pose and depth noise move surfaces by
    /// centimetres). The lookup is `lookaround_map::VoxelIndex`.
    pub tolerance_m: f64,
    /// Objects with fewer pixels in a frame are left out of that frame; stated at 640x480 and scaled with the
    /// image area (paper: 100).
    pub min_pixels: u32,
    /// Object voxels whose centre is lower than this (world z, metres) are floor a detection's mask bled
    /// onto, not the object: they are left out of the projection (the map's own floor band is `[map.explored]
    /// obstacle_min_z_m`). A very negative value keeps every voxel (the paper's rule).
    pub floor_max_z_m: f64,
    /// Objects whose voxels touch (one of the 26 neighbours, floor left out) are one object: the map splits
    /// an object whose partial views did not overlap into fragments, often of different classes
    /// (`objects.rs`).
    pub merge_touching: bool,
    /// Objects with fewer voxels than this (after the floor's are left out) are not labels in any frame.
    /// 1 keeps every object (the paper's rule); 10 was chosen on a domain-B validation session (README,
    /// "Choosing the object rules").
    pub min_voxels: usize,
    /// Objects the map fused from fewer detections than this are not labels in any frame (a detector's
    /// one-view mistake becomes a map object too). 1 keeps every object (the paper's rule); 2 was chosen on
    /// a domain-B validation session and a short synthetic one (README, "Choosing the object rules").
    ///
    /// An object that is not a label still owns its voxels: its pixels stay unlabelled (background to the
    /// fine-tune) rather than going to a neighbour.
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
            floor_max_z_m: 0.1,
            merge_touching: true,
            min_voxels: 10,
            min_observations: 2,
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
        if !(self.floor_max_z_m.is_finite()) {
            return Err(format!(
                "reconcile.floor_max_z_m = {}: expected a finite height in metres",
                self.floor_max_z_m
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
