//! The semantic map: the type, its construction within the byte budget, the pose, and the running totals. Its
//! verbs live in the submodules: [`fuse`] (one frame), [`instances`] (object union and split), [`evict`], free
//! space, outputs and rewards.

mod evict;
mod free_space;
mod fuse;
mod instances;
mod outputs;
mod rewards;
mod sizeof;

use nalgebra::{Isometry3, Vector3};

pub use free_space::{CELL_FREE, CELL_OCCUPIED, CELL_UNKNOWN, ExploredView};
pub use fuse::{FrameStats, PointDetection};
pub use outputs::{ObjectDetail, ObjectSummary, TopDownMaps, score_max, score_of};
pub use rewards::{RewardMark, Rewards};

use crate::config::MapConfig;
use crate::error::MapError;
use crate::input::{DetectionDrops, validate_pose};
use crate::objects::ObjectPool;
use crate::topdown::{ColumnGrid, ExploredGrid};
use crate::voxels::{BLOCK_BYTES, VoxelPool};

/// Widest frame accepted (bounds the per-column free-space scratch).
pub const MAX_IMAGE_WIDTH: u32 = 16384;
/// Fewest blocks a budget must leave room for.
pub const MIN_BLOCKS: usize = 16;
/// Entries kept in the per-detection tally of matched objects.
const TALLY_CAP: usize = 64;

/// Running totals of the map.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct MapStats {
    /// Frames fused.
    pub frames: u64,
    /// `stamp_ns` of the last frame fused (0 before the first).
    pub last_stamp_ns: i64,
    /// Blocks in use.
    pub blocks_in_use: usize,
    /// Blocks the pool holds.
    pub block_capacity: usize,
    /// Occupied voxels.
    pub voxels: u64,
    /// Live objects.
    pub objects: usize,
    /// Object records the pool holds.
    pub object_capacity: usize,
    /// Blocks evicted so far.
    pub evicted_blocks: u64,
    /// Occupied voxels those blocks held.
    pub evicted_voxels: u64,
    /// Points dropped because no block could be freed, they were out of range, or a detection lifted more keys
    /// than the lift's scratch holds.
    pub dropped_points: u64,
    /// Voxels dropped because no object record could be freed.
    pub dropped_voxels: u64,
    /// Detections left out as malformed, by reason.
    pub dropped_detections: DetectionDrops,
    /// Object entries that did not fit in their top-down column.
    pub column_overflow: u64,
    /// Bytes reserved by every allocation of the map.
    pub reserved_bytes: usize,
    /// Of those, bytes of everything but the voxel block pool (objects, top-down grids, scratch).
    pub fixed_bytes: usize,
    /// The configured budget.
    pub budget_bytes: usize,
}

/// The semantic voxel map. Single writer: every mutating call takes `&mut self`; share it behind a `Mutex` or
/// give it to one thread. Nothing allocates after [`SemanticMap::new`] except the outputs a caller asks for.
#[derive(Debug)]
pub struct SemanticMap {
    config: MapConfig,
    voxels: VoxelPool,
    objects: ObjectPool,
    columns: ColumnGrid,
    explored: ExploredGrid,
    eroded: Vec<u8>,
    erode_row: Vec<u8>,
    keys: Vec<[i32; 3]>,
    touched: Vec<u32>,
    changed: Vec<u32>,
    changed_old: Vec<u32>,
    pending: Vec<u32>,
    affected: Vec<u32>,
    tally: Vec<(u32, u32)>,
    vector: Vec<f32>,
    mean: Vec<f64>,
    ray_obstacle_m2: Vec<f64>,
    ray_floor_m2: Vec<f64>,
    seq: u64,
    det_seq: u64,
    fill_stamp: u32,
    agent: Option<Isometry3<f64>>,
    robot_m: Vector3<f64>,
    informative: f64,
    lift_overflow: u64,
    stats: MapStats,
    voxels_occupied: u64,
}

impl SemanticMap {
    /// A map with every pool allocated now, within `config.budget_bytes`.
    pub fn new(config: MapConfig) -> Result<Self, MapError> {
        config.validate()?;
        let t = &config.topdown;
        let col_cell = t.window_size_m / t.k as f64;
        let col_side = (t.extent_m / col_cell).ceil() as usize;
        let columns = ColumnGrid::new(col_side, col_cell, t.window_centre_xy_m, t.objects_per_column);
        let exp_side = (col_side as f64 * col_cell / config.explored.cell_m).ceil() as usize;
        let explored = ExploredGrid::new(exp_side, config.explored.cell_m, columns.min_xy_m);
        let objects = ObjectPool::new(config.max_objects, config.num_classes, config.samples_per_object);
        let stride = config.lift_stride_px as usize;
        let max_keys = config.max_image_pixels.div_ceil(stride * stride);
        let mut map = Self {
            voxels: VoxelPool::new(0),
            objects,
            columns,
            explored,
            eroded: Vec::with_capacity(config.max_image_pixels),
            // One box row: boxes are at most a frame wide, and frames at most MAX_IMAGE_WIDTH.
            erode_row: Vec::with_capacity((MAX_IMAGE_WIDTH as usize).min(config.max_image_pixels)),
            keys: Vec::with_capacity(max_keys),
            touched: Vec::with_capacity(max_keys),
            changed: Vec::with_capacity(max_keys),
            changed_old: Vec::with_capacity(max_keys),
            pending: vec![0; config.max_objects],
            affected: Vec::with_capacity(max_keys),
            tally: Vec::with_capacity(TALLY_CAP),
            vector: Vec::with_capacity(config.num_classes),
            mean: vec![0.0; config.num_classes],
            ray_obstacle_m2: Vec::with_capacity(MAX_IMAGE_WIDTH as usize),
            ray_floor_m2: Vec::with_capacity(MAX_IMAGE_WIDTH as usize),
            seq: 0,
            det_seq: 0,
            fill_stamp: 0,
            agent: None,
            robot_m: Vector3::zeros(),
            informative: 0.0,
            lift_overflow: 0,
            stats: MapStats::default(),
            voxels_occupied: 0,
            config,
        };
        let fixed = map.reserved_bytes_without_blocks();
        let budget = map.config.budget_bytes;
        let mut blocks = budget.saturating_sub(fixed) / BLOCK_BYTES;
        while blocks >= MIN_BLOCKS && fixed + VoxelPool::reserved_bytes_for(blocks) > budget {
            let excess = fixed + VoxelPool::reserved_bytes_for(blocks) - budget;
            blocks -= 1 + excess / BLOCK_BYTES;
        }
        if blocks < MIN_BLOCKS {
            return Err(MapError::BudgetTooSmall {
                budget,
                fixed,
                min_blocks: MIN_BLOCKS,
                block: BLOCK_BYTES,
            });
        }
        map.voxels = VoxelPool::new(blocks);
        Ok(map)
    }

    /// The configuration in force.
    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// Sets the robot base pose (odometry). Drives eviction distance, the agent marker in M and the yaw.
    pub fn update_pose(&mut self, world_from_base: Isometry3<f64>) -> Result<(), MapError> {
        validate_pose("world_from_base", &world_from_base)?;
        self.set_pose(world_from_base);
        Ok(())
    }

    fn set_pose(&mut self, world_from_base: Isometry3<f64>) {
        self.robot_m = world_from_base.translation.vector;
        self.agent = Some(world_from_base);
    }

    /// Running totals.
    pub fn stats(&self) -> MapStats {
        MapStats {
            blocks_in_use: self.voxels.blocks_in_use(),
            block_capacity: self.voxels.capacity_blocks(),
            voxels: self.voxels_occupied,
            objects: self.objects.in_use(),
            object_capacity: self.objects.capacity(),
            reserved_bytes: self.reserved_bytes(),
            fixed_bytes: self.reserved_bytes_without_blocks(),
            budget_bytes: self.config.budget_bytes,
            ..self.stats
        }
    }
}
