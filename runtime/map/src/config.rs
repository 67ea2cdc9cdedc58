//! Configuration of the map, with the paper's defaults beside every field.
//!
//! Loaded by the binary from the `[map]` table of the TOML file; every field has a default and an unknown key is
//! an error (`deny_unknown_fields`). [`MapConfig::validate`] names the field, the value and what is allowed.

use serde::Deserialize;

use crate::error::MapError;

/// Which per-object disagreement score feeds the top-down map H and the Look Around reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ScoreKind {
    /// Paper Eq. 1: entropy (natural log) of the mean normalised class-score vector of the object.
    Entropy,
    /// Mean pairwise cosine distance (1 - cos) between the object's class-score vectors.
    Cosine,
    /// Mean pairwise Euclidean distance between the object's class-score vectors.
    Euclidean,
    /// Number of distinct hard classes (arg-max over the foreground classes) assigned to the object.
    Count,
}

impl ScoreKind {
    /// The name used in configuration and files: "entropy", "cosine", "euclidean" or "count".
    pub fn name(self) -> &'static str {
        match self {
            ScoreKind::Entropy => "entropy",
            ScoreKind::Cosine => "cosine",
            ScoreKind::Euclidean => "euclidean",
            ScoreKind::Count => "count",
        }
    }
}

/// The semantic voxel map and everything derived from it.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// Edge of one voxel, m; at least 0.001. Paper: 0.05.
    pub voxel_size_m: f64,
    /// Entries in each class-score vector, background included, 2..=32 (six classes + background).
    pub num_classes: usize,
    /// Index of the background entry in the score vector, below num_classes (the last one).
    pub background_class: usize,
    /// Detections scoring below this are ignored, 0..=1. Paper: 0.5 while exploring.
    pub score_threshold: f32,
    /// Side of the square element masks are eroded with before lifting, px: 0 or 1 (no erosion) or an odd
    /// size up to 63. Paper: 7. Pixels outside the image count as set (OpenCV's default
    /// border), outside the mask box as unset.
    pub erosion_px: u32,
    /// Depth is lifted only when strictly above this, m; >= 0. Paper: 0.5.
    pub depth_min_m: f64,
    /// Depth is lifted only when strictly below this, m; above depth_min_m. Paper: 15.
    pub depth_max_m: f64,
    /// Lift every n-th mask pixel in x and y, 1..=64. Samples on a surface facing the camera are
    /// n * depth / fx apart: with 2 and fx near 390 px, every voxel closer than about 9.7 m is still hit.
    pub lift_stride_px: u32,
    /// Frames with more pixels are refused (1280 x 1024); bounds every per-frame buffer. 1..=2^26.
    pub max_image_pixels: usize,
    /// Frames with more detections are refused, 1..=4096.
    pub max_detections: usize,
    /// Memory the map may ever use (voxel blocks, index, objects, top-down grids, scratch), bytes (64 MiB).
    /// Fixed at start; the map never allocates past it.
    pub budget_bytes: usize,
    /// Object records allocated up front (within budget_bytes), 1..=2^24.
    pub max_objects: usize,
    /// Class-score vectors kept per object for the pairwise scores (a reservoir sample; exact below
    /// this count), 2..=1024.
    pub samples_per_object: usize,
    /// Share of the block pool evicted at once when it is full (farthest, then least recently seen);
    /// in (0, 1]. 1/32.
    pub evict_fraction: f64,
    /// Disagreement score behind H and the Look Around reward: "entropy" (paper Eq. 1: entropy of the mean
    /// class-score vector), "cosine" or "euclidean" (mean pairwise distance between an object's score
    /// vectors), or "count" (number of distinct hard classes given to the object).
    pub score_kind: ScoreKind,
    /// The policy's K x K top-down maps: disagreement H and explored M.
    pub topdown: TopDownConfig,
    /// The free / occupied / unknown grid built from the whole depth image.
    pub explored: ExploredConfig,
    /// Reward signals of the exploration policies.
    pub rewards: RewardConfig,
}

/// Top-down disagreement map H and explored map M, K×K over a window.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TopDownConfig {
    /// Side of the maps, cells, 1..=4096. Paper: K = 128.
    pub k: usize,
    /// Side of the square window the maps cover, m; one cell is window_size_m / k (0.2 m).
    pub window_size_m: f64,
    /// true: the window is centred on the robot (snapped to whole cells); false: on window_centre_xy_m. The
    /// shipped policies (models/policies) were trained with true: a goal is "this far this way".
    pub window_follows_agent: bool,
    /// Centre of the fixed window, world [x, y], m.
    pub window_centre_xy_m: [f64; 2],
    /// Side of the square world area, centred on window_centre_xy_m, where top-down columns and explored
    /// cells are kept, m; at least window_size_m and at most 16384 columns per side.
    pub extent_m: f64,
    /// Objects kept per top-down column (more are counted, not stored), 1..=64.
    pub objects_per_column: usize,
    /// Radius of the robot marker drawn into M, cells, 0..=64 (0 = one cell).
    pub agent_radius_cells: usize,
}

/// Free / occupied / unknown top-down grid.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ExploredConfig {
    /// Edge of one explored cell, m; at most the top-down cell (window_size_m / k).
    pub cell_m: f64,
    /// Points with world z in [obstacle_min_z_m, obstacle_max_z_m] are obstacles; below is floor (free), m.
    pub obstacle_min_z_m: f64,
    /// Top of the obstacle band, m; above obstacle_min_z_m.
    pub obstacle_max_z_m: f64,
    /// Use every n-th image column for the free-space update, 1..=64.
    pub column_stride_px: u32,
    /// Use every n-th image row for the free-space update, 1..=64.
    pub row_stride_px: u32,
}

/// Parameters of the reward signals.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// SEAL: objects whose largest mean class score is above this count their voxels. SEAL: 0.9.
    pub seal_confidence: f64,
    /// Informative Trajectories: an object is torn between two classes when its top two mean foreground
    /// scores differ by less than this; >= 0.
    pub torn_margin: f64,
    /// Informative Trajectories: weight of the torn-object term against the divergence term.
    pub torn_weight: f64,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            voxel_size_m: 0.05,
            num_classes: 7,
            background_class: 6,
            score_threshold: 0.5,
            erosion_px: 7,
            depth_min_m: 0.5,
            depth_max_m: 15.0,
            lift_stride_px: 2,
            max_image_pixels: 1280 * 1024,
            max_detections: 100,
            budget_bytes: 64 << 20,
            max_objects: 8192,
            samples_per_object: 16,
            evict_fraction: 1.0 / 32.0,
            score_kind: ScoreKind::Entropy,
            topdown: TopDownConfig::default(),
            explored: ExploredConfig::default(),
            rewards: RewardConfig::default(),
        }
    }
}

impl Default for TopDownConfig {
    fn default() -> Self {
        Self {
            k: 128,
            window_size_m: 25.6,
            window_follows_agent: true,
            window_centre_xy_m: [0.0, 0.0],
            extent_m: 51.2,
            objects_per_column: 6,
            agent_radius_cells: 1,
        }
    }
}

impl Default for ExploredConfig {
    fn default() -> Self {
        Self {
            cell_m: 0.05,
            obstacle_min_z_m: 0.1,
            obstacle_max_z_m: 1.5,
            column_stride_px: 4,
            row_stride_px: 4,
        }
    }
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            seal_confidence: 0.9,
            torn_margin: 0.2,
            torn_weight: 1.0,
        }
    }
}

fn check(
    ok: bool,
    field: &'static str,
    value: impl ToString,
    expected: &'static str,
) -> Result<(), MapError> {
    if ok {
        Ok(())
    } else {
        Err(MapError::Config {
            field,
            value: value.to_string(),
            expected,
        })
    }
}

impl MapConfig {
    /// Checks every field; the error names the field, its value and what is allowed.
    pub fn validate(&self) -> Result<(), MapError> {
        let fin_pos = |v: f64| v.is_finite() && v > 0.0;
        check(
            fin_pos(self.voxel_size_m) && self.voxel_size_m >= 1e-3,
            "voxel_size_m",
            self.voxel_size_m,
            ">= 0.001",
        )?;
        check(
            (2..=32).contains(&self.num_classes),
            "num_classes",
            self.num_classes,
            "2..=32",
        )?;
        check(
            self.background_class < self.num_classes,
            "background_class",
            self.background_class,
            "< num_classes",
        )?;
        check(
            self.score_threshold.is_finite() && (0.0..=1.0).contains(&self.score_threshold),
            "score_threshold",
            self.score_threshold,
            "in [0, 1]",
        )?;
        check(
            self.erosion_px <= 63 && (self.erosion_px <= 1 || self.erosion_px % 2 == 1),
            "erosion_px",
            self.erosion_px,
            "0, 1 or an odd size up to 63",
        )?;
        check(
            self.depth_min_m.is_finite() && self.depth_min_m >= 0.0,
            "depth_min_m",
            self.depth_min_m,
            ">= 0",
        )?;
        check(
            self.depth_max_m.is_finite() && self.depth_max_m > self.depth_min_m,
            "depth_max_m",
            self.depth_max_m,
            "finite and > depth_min_m",
        )?;
        check(
            (1..=64).contains(&self.lift_stride_px),
            "lift_stride_px",
            self.lift_stride_px,
            "1..=64",
        )?;
        check(
            (1..=1 << 26).contains(&self.max_image_pixels),
            "max_image_pixels",
            self.max_image_pixels,
            "1..=2^26",
        )?;
        check(
            (1..=4096).contains(&self.max_detections),
            "max_detections",
            self.max_detections,
            "1..=4096",
        )?;
        check(
            (1..=1 << 24).contains(&self.max_objects),
            "max_objects",
            self.max_objects,
            "1..=2^24",
        )?;
        check(
            (2..=1024).contains(&self.samples_per_object),
            "samples_per_object",
            self.samples_per_object,
            "2..=1024",
        )?;
        check(
            self.evict_fraction.is_finite() && self.evict_fraction > 0.0 && self.evict_fraction <= 1.0,
            "evict_fraction",
            self.evict_fraction,
            "in (0, 1]",
        )?;
        let t = &self.topdown;
        check((1..=4096).contains(&t.k), "topdown.k", t.k, "1..=4096")?;
        check(
            fin_pos(t.window_size_m),
            "topdown.window_size_m",
            t.window_size_m,
            "finite and > 0",
        )?;
        check(
            t.window_centre_xy_m.iter().all(|v| v.is_finite()),
            "topdown.window_centre_xy_m",
            format!("{:?}", t.window_centre_xy_m),
            "finite",
        )?;
        check(
            t.extent_m.is_finite() && t.extent_m >= t.window_size_m,
            "topdown.extent_m",
            t.extent_m,
            ">= topdown.window_size_m",
        )?;
        let cols = (t.extent_m / (t.window_size_m / t.k as f64)).ceil();
        check(
            cols <= 16384.0,
            "topdown.extent_m",
            t.extent_m,
            "at most 16384 columns per side",
        )?;
        check(
            (1..=64).contains(&t.objects_per_column),
            "topdown.objects_per_column",
            t.objects_per_column,
            "1..=64",
        )?;
        check(
            t.agent_radius_cells <= 64,
            "topdown.agent_radius_cells",
            t.agent_radius_cells,
            "0..=64",
        )?;
        let e = &self.explored;
        check(fin_pos(e.cell_m), "explored.cell_m", e.cell_m, "finite and > 0")?;
        check(
            e.cell_m <= t.window_size_m / t.k as f64,
            "explored.cell_m",
            e.cell_m,
            "<= topdown cell (window_size_m / k)",
        )?;
        check(
            (t.extent_m / e.cell_m).ceil() <= 16384.0,
            "explored.cell_m",
            e.cell_m,
            "at most 16384 cells per side",
        )?;
        check(
            e.obstacle_min_z_m.is_finite()
                && e.obstacle_max_z_m.is_finite()
                && e.obstacle_max_z_m > e.obstacle_min_z_m,
            "explored.obstacle_max_z_m",
            e.obstacle_max_z_m,
            "finite and > obstacle_min_z_m",
        )?;
        check(
            (1..=64).contains(&e.column_stride_px),
            "explored.column_stride_px",
            e.column_stride_px,
            "1..=64",
        )?;
        check(
            (1..=64).contains(&e.row_stride_px),
            "explored.row_stride_px",
            e.row_stride_px,
            "1..=64",
        )?;
        let r = &self.rewards;
        check(
            r.seal_confidence.is_finite(),
            "rewards.seal_confidence",
            r.seal_confidence,
            "finite",
        )?;
        check(
            r.torn_margin.is_finite() && r.torn_margin >= 0.0,
            "rewards.torn_margin",
            r.torn_margin,
            ">= 0",
        )?;
        check(
            r.torn_weight.is_finite(),
            "rewards.torn_weight",
            r.torn_weight,
            "finite",
        )?;
        Ok(())
    }
}
