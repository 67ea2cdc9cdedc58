//! The semantic map: fusion of one frame, incremental objects, free space, top-down maps and rewards.

use std::time::Instant;

use nalgebra::{Isometry3, Vector3};

use crate::config::{MapConfig, ScoreKind};
use crate::error::MapError;
use crate::input::{Frame, MAX_TRANSLATION_M, validate_frame, validate_pose};
use crate::lift::{Lifter, erode, floor_i64};
use crate::objects::{ObjectPool, Scores};
use crate::topdown::{ColumnGrid, ExploredGrid, FREE, OCCUPIED};
use crate::voxels::{
    BLOCK_BYTES, BLOCK_EDGE, BLOCK_VOXELS, EMPTY, MAX_BLOCK_COORD, NONE, VoxelPool, split_key,
};

/// Widest frame accepted (bounds the per-column free-space scratch).
pub const MAX_IMAGE_WIDTH: u32 = 16384;
/// Fewest blocks a budget must leave room for.
pub const MIN_BLOCKS: usize = 16;

const NEIGHBOURS: [[i32; 3]; 26] = {
    let mut out = [[0; 3]; 26];
    let mut n = 0;
    let mut i: i32 = 0;
    while i < 27 {
        let d = [i % 3 - 1, (i / 3) % 3 - 1, i / 9 - 1];
        if d[0] != 0 || d[1] != 0 || d[2] != 0 {
            out[n] = d;
            n += 1;
        }
        i += 1;
    }
    out
};

/// What one call to [`SemanticMap::fuse`] did and how long each stage took.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameStats {
    /// Detections at or above the score threshold.
    pub detections_used: usize,
    /// Mask pixels lifted to voxel keys (after erosion, stride and dropping repeats of the previous key).
    pub points_lifted: usize,
    /// Voxels created.
    pub voxels_created: usize,
    /// Voxels whose class changed under the max rule.
    pub class_changes: usize,
    /// Points dropped (no block could be freed, or beyond the block coordinate range).
    pub dropped_points: usize,
    /// Lifting (erosion + back-projection), nanoseconds.
    pub lift_ns: u64,
    /// Voxel update (block lookup, allocation, eviction, max rule), nanoseconds.
    pub voxel_ns: u64,
    /// Object maintenance (detach, split, union, observation store), nanoseconds.
    pub objects_ns: u64,
    /// Explored / occupancy update from the whole depth image, nanoseconds.
    pub free_space_ns: u64,
    /// Score refresh and dirty-column H recomputation, nanoseconds.
    pub topdown_ns: u64,
}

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
    /// Points dropped because no block could be freed or they were out of range.
    pub dropped_points: u64,
    /// Voxels dropped because no object record could be freed.
    pub dropped_voxels: u64,
    /// Object entries that did not fit in their top-down column.
    pub column_overflow: u64,
    /// Bytes reserved by every allocation of the map.
    pub reserved_bytes: usize,
    /// Of those, bytes of everything but the voxel block pool (objects, top-down grids, scratch).
    pub fixed_bytes: usize,
    /// The configured budget.
    pub budget_bytes: usize,
}

/// Reward signals between two policy decisions (see [`SemanticMap::rewards_since`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Rewards {
    /// Look Around: increase of the total disagreement (sum of the configured score over all objects).
    pub look_around: f64,
    /// SEAL: increase of the number of voxels in objects whose largest mean foreground score exceeds the
    /// confidence threshold.
    pub seal: f64,
    /// Semantic Curiosity: new top-down columns to which more than one class has been projected.
    pub semantic_curiosity: f64,
    /// Informative Trajectories: sum over used detections of KL(detection || matched object's mean, before the
    /// update) plus `torn_weight` × (1 − margin) for matched objects torn between two classes.
    pub informative_trajectories: f64,
    /// Coverage: newly explored area, m².
    pub coverage_m2: f64,
}

/// The cumulative quantities a reward interval starts from.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RewardMark {
    total_disagreement: f64,
    seal_voxels: u64,
    multi_class_columns: u64,
    informative: f64,
    explored_cells: u64,
}

/// The policy's view: H and M as K×K row-major `f32` in [0, 1], row r = window min y + r cells, column c = window
/// min x + c cells; plus the agent's yaw.
#[derive(Debug, Clone, PartialEq)]
pub struct TopDownMaps {
    /// Side in cells.
    pub k: usize,
    /// Disagreement map: per cell the sum of the object scores in the column, divided by the score kind's maximum
    /// for one object (ln C for entropy, 1 for cosine, √2 for Euclidean, C − 1 for count), clipped to 1.
    pub disagreement: Vec<f32>,
    /// Explored map: 0.5 × explored fraction of the cell; the agent's cells are 1.
    pub explored: Vec<f32>,
    /// Agent yaw in the world (rotation about z from +x), radians.
    pub agent_yaw_rad: f64,
    /// World x, y of the window's min corner, metres.
    pub window_min_xy_m: [f64; 2],
    /// Cell edge, metres.
    pub cell_m: f64,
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
    hpass: Vec<u8>,
    keys: Vec<[i32; 3]>,
    touched: Vec<u32>,
    changed: Vec<u32>,
    changed_old: Vec<u32>,
    pending: Vec<u32>,
    affected: Vec<u32>,
    tally: Vec<(u32, u32)>,
    vector: Vec<f32>,
    mean: Vec<f64>,
    ray_obstacle_m: Vec<f64>,
    ray_floor_m: Vec<f64>,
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

/// Entries kept in the per-detection tally of matched objects.
const TALLY_CAP: usize = 64;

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
            hpass: Vec::with_capacity(config.max_image_pixels),
            keys: Vec::with_capacity(max_keys),
            touched: Vec::with_capacity(max_keys),
            changed: Vec::with_capacity(max_keys),
            changed_old: Vec::with_capacity(max_keys),
            pending: vec![0; config.max_objects],
            affected: Vec::with_capacity(max_keys),
            tally: Vec::with_capacity(TALLY_CAP),
            vector: Vec::with_capacity(config.num_classes),
            mean: vec![0.0; config.num_classes],
            ray_obstacle_m: Vec::with_capacity(MAX_IMAGE_WIDTH as usize),
            ray_floor_m: Vec::with_capacity(MAX_IMAGE_WIDTH as usize),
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

    fn reserved_bytes_without_blocks(&self) -> usize {
        self.objects.reserved_bytes()
            + self.columns.reserved_bytes()
            + self.explored.reserved_bytes()
            + self.eroded.capacity()
            + self.hpass.capacity()
            + 12 * self.keys.capacity()
            + 4 * (self.touched.capacity()
                + self.changed.capacity()
                + self.changed_old.capacity()
                + self.pending.capacity()
                + self.affected.capacity())
            + 8 * self.tally.capacity()
            + 4 * self.vector.capacity()
            + 8 * (self.mean.capacity() + self.ray_obstacle_m.capacity() + self.ray_floor_m.capacity())
            + size_of::<Self>()
    }

    /// Bytes reserved by every allocation of the map (never more than the budget).
    pub fn reserved_bytes(&self) -> usize {
        self.reserved_bytes_without_blocks() + self.voxels.reserved_bytes()
    }

    /// The configuration in force.
    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// Sets the robot base pose (odometry). Drives eviction distance, the agent marker in M and the yaw.
    pub fn update_pose(&mut self, world_from_base: Isometry3<f64>) -> Result<(), MapError> {
        validate_pose("world_from_base", &world_from_base)?;
        self.robot_m = world_from_base.translation.vector;
        self.agent = Some(world_from_base);
        Ok(())
    }

    /// Fuses one frame. On error nothing in the map changed.
    pub fn fuse(&mut self, frame: &Frame<'_>) -> Result<FrameStats, MapError> {
        validate_frame(frame, &self.config)?;
        if frame.depth.width > MAX_IMAGE_WIDTH {
            return Err(MapError::DepthImage {
                width: frame.depth.width,
                height: frame.depth.height,
                what: format!("expected width <= {MAX_IMAGE_WIDTH}"),
            });
        }
        self.seq += 1;
        self.stats.frames += 1;
        self.stats.last_stamp_ns = frame.stamp_ns;
        if self.agent.is_none() {
            self.robot_m = frame.world_from_camera.translation.vector;
        }
        let lifter = Lifter::new(
            &frame.world_from_camera,
            frame.intrinsics,
            &frame.depth,
            self.config.depth_min_m,
            self.config.depth_max_m,
        );
        let mut fs = FrameStats::default();
        for det in frame.detections {
            if det.score < self.config.score_threshold {
                continue;
            }
            fs.detections_used += 1;
            self.det_seq += 1;
            let sum: f32 = det.class_scores.iter().sum();
            self.vector.clear();
            self.vector.extend(det.class_scores.iter().map(|v| v / sum));
            let hard = self.hard_class();
            let t0 = Instant::now();
            self.lift_detection(frame, det, &lifter);
            let t1 = Instant::now();
            self.update_voxels(hard, &mut fs);
            self.informative_term();
            let t2 = Instant::now();
            self.update_objects(hard);
            let t3 = Instant::now();
            fs.points_lifted += self.keys.len();
            fs.lift_ns += (t1 - t0).as_nanos() as u64;
            fs.voxel_ns += (t2 - t1).as_nanos() as u64;
            fs.objects_ns += (t3 - t2).as_nanos() as u64;
        }
        let t3 = Instant::now();
        self.update_free_space(frame, &lifter);
        let t4 = Instant::now();
        self.refresh();
        let t5 = Instant::now();
        fs.free_space_ns = (t4 - t3).as_nanos() as u64;
        fs.topdown_ns = (t5 - t4).as_nanos() as u64;
        fs.dropped_points += std::mem::take(&mut self.lift_overflow) as usize;
        self.stats.dropped_points += fs.dropped_points as u64;
        Ok(fs)
    }

    /// Fuses detections given as world points (a depth-free path: point clouds, tests). Each detection counts as
    /// one observation; the frame counter advances as in [`SemanticMap::fuse`]; free space is not touched.
    pub fn fuse_points(&mut self, detections: &[PointDetection<'_>]) -> Result<FrameStats, MapError> {
        if detections.len() > self.config.max_detections {
            return Err(MapError::TooManyDetections {
                count: detections.len(),
                max: self.config.max_detections,
            });
        }
        for (index, det) in detections.iter().enumerate() {
            crate::input::validate_scores(index, det.score, det.class_scores, self.config.num_classes)?;
            if det.points_world_m.len() > self.keys.capacity() {
                return Err(MapError::Mask {
                    index,
                    what: format!(
                        "has {} points, expected at most {}",
                        det.points_world_m.len(),
                        self.keys.capacity()
                    ),
                });
            }
            if let Some(p) = det
                .points_world_m
                .iter()
                .find(|p| !p.iter().all(|c| c.is_finite() && c.abs() <= MAX_TRANSLATION_M))
            {
                return Err(MapError::Mask {
                    index,
                    what: format!("point {p:?}: expected finite within 1e6 m"),
                });
            }
        }
        self.seq += 1;
        self.stats.frames += 1;
        let mut fs = FrameStats::default();
        let inv = 1.0 / self.config.voxel_size_m;
        for det in detections {
            if det.score < self.config.score_threshold {
                continue;
            }
            fs.detections_used += 1;
            self.det_seq += 1;
            let sum: f32 = det.class_scores.iter().sum();
            self.vector.clear();
            self.vector.extend(det.class_scores.iter().map(|v| v / sum));
            let hard = self.hard_class();
            self.keys.clear();
            self.keys.extend(
                det.points_world_m
                    .iter()
                    .map(|p| p.map(|c| (c * inv).floor() as i32)),
            );
            self.update_voxels(hard, &mut fs);
            self.informative_term();
            self.update_objects(hard);
            fs.points_lifted += self.keys.len();
        }
        self.refresh();
        self.stats.dropped_points += fs.dropped_points as u64;
        Ok(fs)
    }

    /// Arg-max over the foreground classes of the current normalised vector.
    fn hard_class(&self) -> usize {
        let bg = self.config.background_class;
        let mut best = if bg == 0 { 1 } else { 0 };
        for (c, v) in self.vector.iter().enumerate() {
            if c != bg && *v > self.vector[best] {
                best = c;
            }
        }
        best
    }

    fn lift_detection(&mut self, frame: &Frame<'_>, det: &crate::input::Detection<'_>, lifter: &Lifter) {
        let d = &frame.depth;
        let m = &det.mask;
        let stride = self.config.lift_stride_px as usize;
        erode(
            m,
            d.width,
            d.height,
            self.config.erosion_px,
            stride,
            &mut self.eroded,
            &mut self.hpass,
        );
        self.keys.clear();
        let inv = 1.0 / self.config.voxel_size_m;
        let (w, h) = (m.width as usize, m.height as usize);
        let mut last = [i32::MIN; 3];
        for row in (0..h).step_by(stride) {
            let v = m.y0 + row as u32;
            let base = lifter.row_base(v);
            let mask_row = &self.eroded[row * w..(row + 1) * w];
            let depth_row = &d.depth[v as usize * d.width as usize + m.x0 as usize..][..w];
            for col in (0..w).step_by(stride) {
                if mask_row[col] == 0 {
                    continue;
                }
                let Some(p) = lifter.point(&base, m.x0 + col as u32, depth_row[col]) else {
                    continue;
                };
                let key = [
                    floor_i64(p.x * inv) as i32,
                    floor_i64(p.y * inv) as i32,
                    floor_i64(p.z * inv) as i32,
                ];
                if key != last {
                    if self.keys.len() == self.keys.capacity() {
                        // Odd box sizes can give a few more samples than max_image_pixels / stride²; the scratch
                        // stays as allocated and the rest is counted as dropped.
                        self.lift_overflow += 1;
                        continue;
                    }
                    self.keys.push(key);
                    last = key;
                }
            }
        }
    }

    fn update_voxels(&mut self, hard: usize, fs: &mut FrameStats) {
        let score = self.vector[hard];
        let class = hard as u8;
        self.touched.clear();
        self.changed.clear();
        self.changed_old.clear();
        self.tally.clear();
        let voxel_m = self.config.voxel_size_m;
        for i in 0..self.keys.len() {
            let key = self.keys[i];
            let (b, local) = split_key(key);
            if b.0.iter().any(|c| c.abs() > MAX_BLOCK_COORD) {
                fs.dropped_points += 1;
                continue;
            }
            let slot = match self.voxels.find_block(b) {
                Some(s) => s,
                None => {
                    if !self.voxels.has_free_block() {
                        self.evict_batch();
                    }
                    match self.voxels.alloc_block(b, self.seq) {
                        Some(s) => s,
                        None => {
                            fs.dropped_points += 1;
                            continue;
                        }
                    }
                }
            };
            self.voxels.block_last_seen[slot as usize] = self.seq;
            let v = slot * BLOCK_VOXELS as u32 + local as u32;
            let vi = v as usize;
            let obj = self.voxels.object[vi];
            if obj != NONE {
                if let Some(entry) = self.tally.iter_mut().find(|(o, _)| *o == obj) {
                    entry.1 += 1;
                } else if self.tally.len() < TALLY_CAP {
                    self.tally.push((obj, 1));
                }
            }
            if let Some(col) = self.columns.column_of(
                (f64::from(key[0]) + 0.5) * voxel_m,
                (f64::from(key[1]) + 0.5) * voxel_m,
            ) {
                self.columns.project_class(col, hard);
            }
            let current = self.voxels.class[vi];
            if current == EMPTY {
                self.voxels.class[vi] = class;
                self.voxels.score[vi] = score;
                self.voxels.block_occupied[slot as usize] += 1;
                self.voxels_occupied += 1;
                self.changed.push(v);
                self.changed_old.push(NONE);
                fs.voxels_created += 1;
            } else if score > self.voxels.score[vi] {
                self.voxels.score[vi] = score;
                if current != class {
                    self.voxels.class[vi] = class;
                    self.changed.push(v);
                    self.changed_old.push(obj);
                    fs.class_changes += 1;
                }
            }
            self.touched.push(v);
        }
    }

    /// Informative Trajectories term of the current detection against its matched object, before the update.
    fn informative_term(&mut self) {
        let Some(&(obj, _)) = self.tally.iter().max_by_key(|(_, n)| *n) else {
            return;
        };
        if !self.objects.is_live(obj) || self.objects.observations[obj as usize] == 0 {
            return;
        }
        self.objects.mean(obj, &mut self.mean);
        const EPS: f64 = 1e-6;
        let kl: f64 = self
            .vector
            .iter()
            .zip(&self.mean)
            .filter(|(p, _)| **p > 0.0)
            .map(|(p, q)| {
                let p = f64::from(*p);
                p * ((p + EPS) / (q + EPS)).ln()
            })
            .sum();
        let (first, second) = top_two(&self.mean, self.config.background_class);
        let margin = first - second;
        let torn = if margin < self.config.rewards.torn_margin {
            self.config.rewards.torn_weight * (1.0 - margin)
        } else {
            0.0
        };
        self.informative += kl.max(0.0) + torn;
    }

    fn update_objects(&mut self, hard: usize) {
        // An object all of whose voxels changed class changes class as a whole and keeps its id and store (its
        // voxels still carry every vector that hit them). Voxels leaving an object only in part are detached; a
        // new object they start inherits a copy of the old store. Evictions during the voxel pass may have moved
        // voxels between records, so the current record is read again.
        for i in 0..self.changed.len() {
            if self.changed_old[i] != NONE {
                self.changed_old[i] = self.voxels.object[self.changed[i] as usize];
            }
        }
        for &o in &self.changed_old {
            if o != NONE {
                self.pending[o as usize] += 1;
            }
        }
        // Decide per object before anything is detached (detaching changes the counts).
        const WHOLE: u32 = u32::MAX;
        const PART: u32 = u32::MAX - 1;
        for &o in &self.changed_old {
            if o != NONE && self.pending[o as usize] < PART {
                let whole = self.pending[o as usize] == self.objects.voxel_count[o as usize];
                self.pending[o as usize] = if whole { WHOLE } else { PART };
            }
        }
        self.affected.clear();
        for i in 0..self.changed.len() {
            let (v, o) = (self.changed[i], self.changed_old[i]);
            if o == NONE {
                continue;
            }
            if self.pending[o as usize] == WHOLE {
                self.objects.class[o as usize] = hard as u8;
                self.objects.mark_dirty(o);
            } else {
                self.detach(v);
                self.affected.push(o);
            }
        }
        for &o in &self.changed_old {
            if o != NONE {
                self.pending[o as usize] = 0;
            }
        }
        self.split_affected();
        for i in 0..self.changed.len() {
            self.attach(self.changed[i], self.changed_old[i]);
        }
        for i in 0..self.touched.len() {
            let o = self.voxels.object[self.touched[i] as usize];
            if o != NONE && self.objects.stamp[o as usize] != self.det_seq {
                self.objects.stamp[o as usize] = self.det_seq;
                self.objects.add_observation(o, &self.vector, hard);
            }
        }
    }

    fn split_affected(&mut self) {
        self.affected.sort_unstable();
        self.affected.dedup();
        for i in 0..self.affected.len() {
            let o = self.affected[i];
            if self.objects.is_live(o) {
                self.split_check(o);
            }
        }
        self.affected.clear();
    }

    #[inline]
    fn column_of_voxel(&self, v: u32) -> Option<u32> {
        let key = self.voxels.voxel_key(v);
        let s = self.config.voxel_size_m;
        self.columns
            .column_of((f64::from(key[0]) + 0.5) * s, (f64::from(key[1]) + 0.5) * s)
    }

    /// Removes voxel v from its object's list; frees the object when it empties.
    fn detach(&mut self, v: u32) {
        let vi = v as usize;
        let o = self.voxels.object[vi];
        let (n, p) = (self.voxels.next[vi], self.voxels.prev[vi]);
        if n == v {
            self.objects.head[o as usize] = NONE;
        } else {
            self.voxels.next[p as usize] = n;
            self.voxels.prev[n as usize] = p;
            if self.objects.head[o as usize] == v {
                self.objects.head[o as usize] = n;
            }
        }
        self.voxels.object[vi] = NONE;
        self.voxels.next[vi] = NONE;
        self.voxels.prev[vi] = NONE;
        self.objects.voxel_count[o as usize] -= 1;
        if let Some(col) = self.column_of_voxel(v) {
            self.columns.remove(col, o);
        }
        if self.objects.voxel_count[o as usize] == 0 {
            self.objects.release(o);
        }
    }

    /// Appends voxel v to object o's list.
    fn link(&mut self, v: u32, o: u32) {
        let vi = v as usize;
        let head = self.objects.head[o as usize];
        if head == NONE {
            self.voxels.next[vi] = v;
            self.voxels.prev[vi] = v;
            self.objects.head[o as usize] = v;
        } else {
            let tail = self.voxels.prev[head as usize];
            self.voxels.next[tail as usize] = v;
            self.voxels.prev[vi] = tail;
            self.voxels.next[vi] = head;
            self.voxels.prev[head as usize] = v;
        }
        self.voxels.object[vi] = o;
        self.objects.voxel_count[o as usize] += 1;
        if let Some(col) = self.column_of_voxel(v) {
            self.columns.add(col, o);
        }
    }

    /// Unions voxel v (already carrying its new class) with its 26 neighbours of the same class: a new object
    /// (inheriting a copy of `inherit`'s store when that object is still live), joining one, or merging several
    /// (the largest keeps its voxels, the oldest id survives).
    fn attach(&mut self, v: u32, inherit: u32) {
        let class = self.voxels.class[v as usize];
        if class == EMPTY {
            return;
        }
        let own = self.voxels.object[v as usize];
        let key = self.voxels.voxel_key(v);
        let mut found = [NONE; 27];
        let mut n_found = 0;
        if own != NONE {
            found[0] = own;
            n_found = 1;
        }
        for d in NEIGHBOURS {
            let nk = [key[0] + d[0], key[1] + d[1], key[2] + d[2]];
            if let Some(n) = self.voxels.find_voxel(nk) {
                let o = self.voxels.object[n as usize];
                if o != NONE && self.voxels.class[n as usize] == class && !found[..n_found].contains(&o) {
                    found[n_found] = o;
                    n_found += 1;
                }
            }
        }
        if n_found == 0 {
            let slot = match self.objects.alloc(class) {
                Some(s) => s,
                None => {
                    self.evict_batch();
                    match self.objects.alloc(class) {
                        Some(s) => s,
                        None => {
                            self.clear_voxel(v);
                            self.stats.dropped_voxels += 1;
                            return;
                        }
                    }
                }
            };
            if inherit != NONE && self.objects.is_live(inherit) && inherit != slot {
                self.objects.copy_store(slot, inherit);
            }
            self.link(v, slot);
            return;
        }
        let found = &found[..n_found];
        let target = *found
            .iter()
            .max_by_key(|o| self.objects.voxel_count[**o as usize])
            .unwrap_or(&found[0]);
        let oldest = found
            .iter()
            .map(|o| self.objects.id[*o as usize])
            .min()
            .unwrap_or(self.objects.id[target as usize]);
        for &o in found {
            if o != target {
                self.absorb(target, o);
            }
        }
        self.objects.id[target as usize] = oldest;
        if own == NONE {
            self.link(v, target);
        }
        if n_found > 1 {
            self.objects.mark_dirty(target);
        }
    }

    /// Moves every voxel and the store of object `from` into `into`, then frees `from`.
    fn absorb(&mut self, into: u32, from: u32) {
        let head = self.objects.head[from as usize];
        let mut v = head;
        loop {
            if let Some(col) = self.column_of_voxel(v) {
                self.columns.remove(col, from);
                self.columns.add(col, into);
            }
            self.voxels.object[v as usize] = into;
            v = self.voxels.next[v as usize];
            if v == head {
                break;
            }
        }
        // Splice the two circular lists.
        let ih = self.objects.head[into as usize];
        let (it, ft) = (self.voxels.prev[ih as usize], self.voxels.prev[head as usize]);
        self.voxels.next[it as usize] = head;
        self.voxels.prev[head as usize] = it;
        self.voxels.next[ft as usize] = ih;
        self.voxels.prev[ih as usize] = ft;
        self.objects.voxel_count[into as usize] += self.objects.voxel_count[from as usize];
        self.objects.merge_store(into, from);
        self.objects.release(from);
    }

    fn clear_voxel(&mut self, v: u32) {
        let vi = v as usize;
        if self.voxels.class[vi] == EMPTY {
            return;
        }
        self.voxels.class[vi] = EMPTY;
        self.voxels.score[vi] = 0.0;
        self.voxels.block_occupied[vi / BLOCK_VOXELS] -= 1;
        self.voxels_occupied -= 1;
    }

    fn next_stamp(&mut self) -> u32 {
        if self.fill_stamp == u32::MAX {
            self.voxels.mark.fill(0);
            self.fill_stamp = 0;
        }
        self.fill_stamp += 1;
        self.fill_stamp
    }

    /// Flood-fills 26-connected members of `o` from `start` into the queue from `begin`; returns the new end.
    fn fill(&mut self, o: u32, start: u32, begin: usize, stamp: u32) -> usize {
        self.voxels.mark[start as usize] = stamp;
        self.voxels.queue[begin] = start;
        let (mut read, mut end) = (begin, begin + 1);
        while read < end {
            let v = self.voxels.queue[read];
            read += 1;
            let key = self.voxels.voxel_key(v);
            for d in NEIGHBOURS {
                if let Some(n) = self
                    .voxels
                    .find_voxel([key[0] + d[0], key[1] + d[1], key[2] + d[2]])
                {
                    let ni = n as usize;
                    if self.voxels.object[ni] == o && self.voxels.mark[ni] != stamp {
                        self.voxels.mark[ni] = stamp;
                        self.voxels.queue[end] = n;
                        end += 1;
                    }
                }
            }
        }
        end
    }

    /// Re-labels object `o` if it is no longer 26-connected: the largest part keeps the id, the others get new
    /// ids and a copy of the store. Costs one flood fill of the object.
    fn split_check(&mut self, o: u32) {
        let count = self.objects.voxel_count[o as usize] as usize;
        let head = self.objects.head[o as usize];
        if count <= 1 {
            return;
        }
        let stamp = self.next_stamp();
        let first_end = self.fill(o, head, 0, stamp);
        if first_end == count {
            return;
        }
        // Pass 1 walks the old list (only `next`) and fills every further part into the queue; the end of each
        // part is parked in its first voxel's `prev`, which relinking rewrites anyway.
        let mut end = first_end;
        let mut v = head;
        loop {
            if self.voxels.mark[v as usize] != stamp {
                let part_end = self.fill(o, v, end, stamp);
                self.voxels.prev[v as usize] = part_end as u32;
                end = part_end;
            }
            v = self.voxels.next[v as usize];
            if v == head {
                break;
            }
        }
        // Pass 2: every further part gets a new record with a copy of the store; the largest part then takes over
        // the old id, so the part that stays the object keeps its identity.
        let class = self.objects.class[o as usize];
        let (mut largest_slot, mut largest_len) = (o, first_end);
        let mut q = first_end;
        while q < end {
            let part_end = self.voxels.prev[self.voxels.queue[q] as usize] as usize;
            match self.objects.alloc(class) {
                Some(slot) => {
                    self.objects.copy_store(slot, o);
                    self.relink(slot, o, q, part_end);
                    if part_end - q > largest_len {
                        (largest_slot, largest_len) = (slot, part_end - q);
                    }
                }
                None => {
                    // No record: these voxels are not connected to `o` and cannot stay in it; drop them.
                    for i in q..part_end {
                        let d = self.voxels.queue[i];
                        if let Some(col) = self.column_of_voxel(d) {
                            self.columns.remove(col, o);
                        }
                        self.voxels.object[d as usize] = NONE;
                        self.clear_voxel(d);
                        self.stats.dropped_voxels += 1;
                    }
                }
            }
            q = part_end;
        }
        self.relink(o, o, 0, first_end);
        if largest_slot != o {
            self.objects.id.swap(o as usize, largest_slot as usize);
        }
        self.objects.mark_dirty(o);
    }

    /// Makes queue[a..b] the whole voxel list of `slot` (moving column entries from `old`).
    fn relink(&mut self, slot: u32, old: u32, a: usize, b: usize) {
        let n = b - a;
        for q in a..b {
            let v = self.voxels.queue[q];
            let next = self.voxels.queue[if q + 1 == b { a } else { q + 1 }];
            let prev = self.voxels.queue[if q == a { b - 1 } else { q - 1 }];
            self.voxels.next[v as usize] = next;
            self.voxels.prev[v as usize] = prev;
            if slot != old {
                if let Some(col) = self.column_of_voxel(v) {
                    self.columns.remove(col, old);
                    self.columns.add(col, slot);
                }
                self.voxels.object[v as usize] = slot;
            }
        }
        self.objects.head[slot as usize] = self.voxels.queue[a];
        self.objects.voxel_count[slot as usize] = n as u32;
    }

    /// Evicts a batch of blocks not hit in this frame: farthest from the robot first (distance in whole blocks),
    /// then least recently seen. Returns how many were evicted.
    fn evict_batch(&mut self) -> usize {
        let block_m = self.config.voxel_size_m * f64::from(BLOCK_EDGE);
        let robot = self.robot_m;
        let mut scratch = std::mem::take(&mut self.voxels.evict_scratch);
        scratch.clear();
        for slot in 0..self.voxels.capacity_blocks() {
            if !self.voxels.block_in_use[slot] || self.voxels.block_last_seen[slot] == self.seq {
                continue;
            }
            let k = self.voxels.block_key[slot].0;
            let centre = Vector3::new(
                f64::from(k[0]) + 0.5,
                f64::from(k[1]) + 0.5,
                f64::from(k[2]) + 0.5,
            ) * block_m;
            let band = ((centre - robot).norm() / block_m)
                .floor()
                .min(f64::from(u32::MAX)) as u32;
            scratch.push((band, self.voxels.block_last_seen[slot], slot as u32));
        }
        let n = ((self.voxels.capacity_blocks() as f64 * self.config.evict_fraction).ceil() as usize)
            .max(1)
            .min(scratch.len());
        if n == 0 {
            self.voxels.evict_scratch = scratch;
            return 0;
        }
        let order =
            |a: &(u32, u64, u32), b: &(u32, u64, u32)| b.0.cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2));
        if n < scratch.len() {
            scratch.select_nth_unstable_by(n - 1, order);
        }
        self.affected.clear();
        for &(_, _, slot) in &scratch[..n] {
            self.evict_block(slot);
        }
        self.voxels.evict_scratch = scratch;
        n
    }

    fn evict_block(&mut self, slot: u32) {
        let base = slot * BLOCK_VOXELS as u32;
        let mut held = 0u64;
        for v in base..base + BLOCK_VOXELS as u32 {
            if self.voxels.class[v as usize] == EMPTY {
                continue;
            }
            held += 1;
            let o = self.voxels.object[v as usize];
            if o != NONE {
                self.detach(v);
                self.affected.push(o);
            }
            self.clear_voxel(v);
        }
        self.voxels.release_block(slot);
        // At most 512 entries were pushed; check them now so the scratch stays bounded.
        self.split_affected();
        self.stats.evicted_blocks += 1;
        self.stats.evicted_voxels += held;
    }

    fn update_free_space(&mut self, frame: &Frame<'_>, lifter: &Lifter) {
        let d = &frame.depth;
        let e = &self.config.explored;
        let (cs, rs) = (e.column_stride_px as usize, e.row_stride_px as usize);
        let (zmin, zmax) = (e.obstacle_min_z_m, e.obstacle_max_z_m);
        let ncols = (d.width as usize).div_ceil(cs);
        self.ray_obstacle_m.clear();
        self.ray_obstacle_m.resize(ncols, f64::INFINITY);
        self.ray_floor_m.clear();
        self.ray_floor_m.resize(ncols, 0.0);
        let origin = lifter.origin();
        for v in (0..d.height).step_by(rs) {
            let base = lifter.row_base(v);
            let row = &d.depth[v as usize * d.width as usize..][..d.width as usize];
            for (ci, u) in (0..d.width).step_by(cs).enumerate() {
                let Some(p) = lifter.point(&base, u, row[u as usize]) else {
                    continue;
                };
                let r = ((p.x - origin.x).powi(2) + (p.y - origin.y).powi(2)).sqrt();
                if p.z < zmin {
                    if r > self.ray_floor_m[ci] {
                        self.ray_floor_m[ci] = r;
                    }
                    if let Some(cell) = self.explored.cell_of(p.x, p.y) {
                        self.raise_cell(cell, FREE);
                    }
                } else if p.z <= zmax {
                    if r < self.ray_obstacle_m[ci] {
                        self.ray_obstacle_m[ci] = r;
                    }
                    if let Some(cell) = self.explored.cell_of(p.x, p.y) {
                        self.raise_cell(cell, OCCUPIED);
                    }
                }
            }
        }
        // One top-down ray per sampled column, free up to the nearer of the first obstacle and the farthest floor.
        let step = self.explored.cell_m * 0.5;
        let vc = f64::from(d.height) * 0.5;
        for (ci, u) in (0..d.width).step_by(cs).enumerate() {
            let free_m = self.ray_floor_m[ci].min(self.ray_obstacle_m[ci]);
            if free_m <= 0.0 {
                continue;
            }
            let ray = lifter.ray(f64::from(u), vc);
            let horiz = (ray.x * ray.x + ray.y * ray.y).sqrt();
            if horiz < 1e-6 {
                continue;
            }
            let (dx, dy) = (ray.x / horiz, ray.y / horiz);
            let steps = (free_m / step) as usize;
            for s in 0..steps {
                let r = s as f64 * step;
                if let Some(cell) = self.explored.cell_of(origin.x + dx * r, origin.y + dy * r) {
                    self.raise_cell(cell, FREE);
                }
            }
        }
    }

    #[inline]
    fn raise_cell(&mut self, cell: usize, state: u8) {
        if self.explored.raise(cell, state) {
            let side = self.explored.side;
            let (i, j) = (cell % side, cell / side);
            let x = self.explored.min_xy_m[0] + (i as f64 + 0.5) * self.explored.cell_m;
            let y = self.explored.min_xy_m[1] + (j as f64 + 0.5) * self.explored.cell_m;
            if let Some(col) = self.columns.column_of(x, y) {
                self.columns.explored[col as usize] = self.columns.explored[col as usize].saturating_add(1);
            }
        }
    }

    /// Recomputes dirty object scores, marks their columns, and recomputes dirty columns' H.
    fn refresh(&mut self) {
        self.objects.refresh_scores(&mut self.mean);
        for i in 0..self.objects.dirty_list.len() {
            let o = self.objects.dirty_list[i];
            if !self.objects.is_live(o) {
                continue;
            }
            let head = self.objects.head[o as usize];
            let mut v = head;
            loop {
                if let Some(col) = self.column_of_voxel(v) {
                    self.columns.mark_dirty(col);
                }
                v = self.voxels.next[v as usize];
                if v == head {
                    break;
                }
            }
        }
        self.objects.clear_dirty_list();
        let kind = self.config.score_kind;
        let objects = &self.objects;
        self.columns
            .refresh(|o| score_of(&objects.scores[o as usize], kind));
        self.stats.column_overflow = self.columns.overflow;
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

    /// Starts a reward interval (call at each policy decision).
    pub fn reward_mark(&self) -> RewardMark {
        RewardMark {
            total_disagreement: self.total_disagreement(),
            seal_voxels: self.seal_voxels(),
            multi_class_columns: self.columns.multi_class,
            informative: self.informative,
            explored_cells: self.explored.known,
        }
    }

    /// Rewards of every policy since `mark`.
    pub fn rewards_since(&self, mark: &RewardMark) -> Rewards {
        let cell_m2 = self.explored.cell_m * self.explored.cell_m;
        Rewards {
            look_around: self.total_disagreement() - mark.total_disagreement,
            seal: self.seal_voxels() as f64 - mark.seal_voxels as f64,
            semantic_curiosity: self.columns.multi_class as f64 - mark.multi_class_columns as f64,
            informative_trajectories: self.informative - mark.informative,
            coverage_m2: (self.explored.known as f64 - mark.explored_cells as f64) * cell_m2,
        }
    }

    /// Sum of the configured score over all live objects.
    pub fn total_disagreement(&self) -> f64 {
        let kind = self.config.score_kind;
        (0..self.objects.capacity() as u32)
            .filter(|o| self.objects.is_live(*o))
            .map(|o| score_of(&self.objects.scores[o as usize], kind))
            .sum()
    }

    /// Voxels in objects whose largest mean foreground score exceeds the SEAL threshold.
    pub fn seal_voxels(&self) -> u64 {
        let mut mean = vec![0.0; self.config.num_classes];
        let bg = self.config.background_class;
        (0..self.objects.capacity() as u32)
            .filter(|o| self.objects.is_live(*o))
            .filter(|o| {
                self.objects.mean(*o, &mut mean);
                top_two(&mean, bg).0 > self.config.rewards.seal_confidence
            })
            .map(|o| u64::from(self.objects.voxel_count[o as usize]))
            .sum()
    }

    /// Explored area (free or occupied cells), m².
    pub fn explored_m2(&self) -> f64 {
        self.explored.known as f64 * self.explored.cell_m * self.explored.cell_m
    }

    /// The policy's K×K maps, freshly allocated.
    pub fn topdown(&self) -> TopDownMaps {
        let k = self.config.topdown.k;
        let mut out = TopDownMaps {
            k,
            disagreement: vec![0.0; k * k],
            explored: vec![0.0; k * k],
            agent_yaw_rad: 0.0,
            window_min_xy_m: [0.0; 2],
            cell_m: self.columns.cell_m,
        };
        self.topdown_into(&mut out);
        out
    }

    /// Writes the policy's K×K maps into `out` (resized to K×K if needed).
    pub fn topdown_into(&self, out: &mut TopDownMaps) {
        let k = self.config.topdown.k;
        let side = self.columns.side as i64;
        let cell = self.columns.cell_m;
        let centre = if self.config.topdown.window_follows_agent {
            [self.robot_m.x, self.robot_m.y]
        } else {
            self.config.topdown.window_centre_xy_m
        };
        let i0 = ((centre[0] - self.columns.min_xy_m[0]) / cell - k as f64 / 2.0).round() as i64;
        let j0 = ((centre[1] - self.columns.min_xy_m[1]) / cell - k as f64 / 2.0).round() as i64;
        out.k = k;
        out.cell_m = cell;
        out.window_min_xy_m = [
            self.columns.min_xy_m[0] + i0 as f64 * cell,
            self.columns.min_xy_m[1] + j0 as f64 * cell,
        ];
        out.disagreement.clear();
        out.disagreement.resize(k * k, 0.0);
        out.explored.clear();
        out.explored.resize(k * k, 0.0);
        let h_scale = (1.0 / score_max(self.config.score_kind, self.config.num_classes)) as f32;
        let per_col = (cell / self.explored.cell_m).powi(2) as f32;
        for r in 0..k as i64 {
            let j = j0 + r;
            if j < 0 || j >= side {
                continue;
            }
            for c in 0..k as i64 {
                let i = i0 + c;
                if i < 0 || i >= side {
                    continue;
                }
                let col = (j * side + i) as usize;
                let o = (r as usize) * k + c as usize;
                out.disagreement[o] = (self.columns.h[col] * h_scale).clamp(0.0, 1.0);
                out.explored[o] = 0.5 * (f32::from(self.columns.explored[col]) / per_col).min(1.0);
            }
        }
        let agent = self
            .agent
            .unwrap_or_else(|| Isometry3::translation(self.robot_m.x, self.robot_m.y, self.robot_m.z));
        let rot = agent.rotation.to_rotation_matrix();
        out.agent_yaw_rad = rot[(1, 0)].atan2(rot[(0, 0)]);
        let ac = ((self.robot_m.x - out.window_min_xy_m[0]) / cell).floor() as i64;
        let ar = ((self.robot_m.y - out.window_min_xy_m[1]) / cell).floor() as i64;
        let rad = self.config.topdown.agent_radius_cells as i64;
        for r in ar - rad..=ar + rad {
            for c in ac - rad..=ac + rad {
                if r >= 0 && c >= 0 && r < k as i64 && c < k as i64 {
                    out.explored[r as usize * k + c as usize] = 1.0;
                }
            }
        }
    }

    /// Every live object with its geometry, store summary and scores (walks each object's voxels).
    pub fn objects(&self) -> Vec<ObjectSummary> {
        let s = self.config.voxel_size_m;
        let mut out = Vec::with_capacity(self.objects.in_use());
        for o in 0..self.objects.capacity() as u32 {
            if !self.objects.is_live(o) {
                continue;
            }
            let (mut lo, mut hi, mut sum) = ([i32::MAX; 3], [i32::MIN; 3], [0.0f64; 3]);
            let head = self.objects.head[o as usize];
            let mut v = head;
            loop {
                let k = self.voxels.voxel_key(v);
                for a in 0..3 {
                    lo[a] = lo[a].min(k[a]);
                    hi[a] = hi[a].max(k[a]);
                    sum[a] += f64::from(k[a]) + 0.5;
                }
                v = self.voxels.next[v as usize];
                if v == head {
                    break;
                }
            }
            let n = f64::from(self.objects.voxel_count[o as usize]);
            let mut mean = vec![0.0; self.config.num_classes];
            self.objects.mean(o, &mut mean);
            out.push(ObjectSummary {
                id: self.objects.id[o as usize],
                class: usize::from(self.objects.class[o as usize]),
                voxels: self.objects.voxel_count[o as usize],
                centroid_m: sum.map(|c| c / n * s),
                bbox_min_m: lo.map(|c| f64::from(c) * s),
                bbox_max_m: hi.map(|c| f64::from(c + 1) * s),
                observations: self.objects.observations[o as usize],
                mean_scores: mean,
                scores: self.objects.scores[o as usize],
            });
        }
        out.sort_by_key(|o| o.id);
        out
    }

    /// Every live object with its summary, stored class-score vectors and voxel keys, by id: what a map
    /// snapshot for reconciliation holds (walks each object's voxels; O(voxels), allocates the output).
    pub fn object_details(&self) -> Vec<ObjectDetail> {
        let voxels = self.object_voxels();
        let mut details: Vec<ObjectDetail> = self
            .objects()
            .into_iter()
            .zip(voxels)
            .map(|(summary, (id, voxels))| {
                debug_assert_eq!(summary.id, id);
                ObjectDetail {
                    summary,
                    samples: Vec::new(),
                    voxels,
                }
            })
            .collect();
        for o in 0..self.objects.capacity() as u32 {
            if !self.objects.is_live(o) {
                continue;
            }
            let id = self.objects.id[o as usize];
            if let Ok(i) = details.binary_search_by_key(&id, |d| d.summary.id) {
                details[i].samples = self.objects.samples_of(o).to_vec();
            }
        }
        details
    }

    /// Voxel keys of every live object, by id (for tests and re-projection).
    pub fn object_voxels(&self) -> Vec<(u64, Vec<[i32; 3]>)> {
        let mut out = Vec::new();
        for o in 0..self.objects.capacity() as u32 {
            if !self.objects.is_live(o) {
                continue;
            }
            let mut keys = Vec::with_capacity(self.objects.voxel_count[o as usize] as usize);
            let head = self.objects.head[o as usize];
            let mut v = head;
            loop {
                keys.push(self.voxels.voxel_key(v));
                v = self.voxels.next[v as usize];
                if v == head {
                    break;
                }
            }
            out.push((self.objects.id[o as usize], keys));
        }
        out.sort_by_key(|(id, _)| *id);
        out
    }

    /// Class and score of an occupied voxel.
    pub fn voxel(&mut self, key: [i32; 3]) -> Option<(usize, f32)> {
        let v = self.voxels.find_voxel(key)? as usize;
        Some((usize::from(self.voxels.class[v]), self.voxels.score[v]))
    }

    /// Every occupied voxel: key, class, score.
    pub fn occupied_voxels(&self) -> Vec<([i32; 3], usize, f32)> {
        let mut out = Vec::new();
        for slot in 0..self.voxels.capacity_blocks() {
            if !self.voxels.block_in_use[slot] {
                continue;
            }
            for v in slot * BLOCK_VOXELS..(slot + 1) * BLOCK_VOXELS {
                if self.voxels.class[v] != EMPTY {
                    out.push((
                        self.voxels.voxel_key(v as u32),
                        usize::from(self.voxels.class[v]),
                        self.voxels.score[v],
                    ));
                }
            }
        }
        out
    }

    /// Keys of the blocks in use.
    pub fn block_keys(&self) -> Vec<[i32; 3]> {
        self.voxels.block_keys()
    }
}

/// A detection already lifted to world points.
#[derive(Debug, Clone, Copy)]
pub struct PointDetection<'a> {
    /// Detector confidence.
    pub score: f32,
    /// Per-class scores, `num_classes` entries.
    pub class_scores: &'a [f32],
    /// World points, metres.
    pub points_world_m: &'a [[f64; 3]],
}

/// An object as the snapshot and the reconciliation see it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSummary {
    /// Stable id (older objects have smaller ids).
    pub id: u64,
    /// Class index of its voxels.
    pub class: usize,
    /// Voxels.
    pub voxels: u32,
    /// Mean of the voxel centres, world metres.
    pub centroid_m: [f64; 3],
    /// Min corner of the voxels' box, world metres.
    pub bbox_min_m: [f64; 3],
    /// Max corner of the voxels' box, world metres.
    pub bbox_max_m: [f64; 3],
    /// Detections assigned.
    pub observations: u64,
    /// Mean normalised class-score vector (Eq. 3's λ̄_u), background included.
    pub mean_scores: Vec<f64>,
    /// The four disagreement scores.
    pub scores: Scores,
}

/// An object with what reconciliation projects back into the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDetail {
    /// Geometry, store summary and scores.
    pub summary: ObjectSummary,
    /// The stored class-score vectors, `num_classes` floats each (all assigned detections up to
    /// `MapConfig::samples_per_object`, a uniform sample of them beyond).
    pub samples: Vec<f32>,
    /// Voxel keys: voxel (i, j, k) covers `[i, i + 1) × voxel_size_m` in x, likewise y and z.
    pub voxels: Vec<[i32; 3]>,
}

/// The configured score of an object.
pub fn score_of(s: &Scores, kind: ScoreKind) -> f64 {
    match kind {
        ScoreKind::Entropy => s.entropy,
        ScoreKind::Cosine => s.cosine,
        ScoreKind::Euclidean => s.euclidean,
        ScoreKind::Count => s.count,
    }
}

/// Largest value of one object's score of `kind` with `classes` entries per vector: H's normaliser.
pub fn score_max(kind: ScoreKind, classes: usize) -> f64 {
    match kind {
        ScoreKind::Entropy => (classes as f64).ln(),
        ScoreKind::Cosine => 1.0,
        ScoreKind::Euclidean => std::f64::consts::SQRT_2,
        ScoreKind::Count => (classes - 1) as f64,
    }
}

/// The two largest entries among the foreground classes.
fn top_two(p: &[f64], background: usize) -> (f64, f64) {
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for (c, v) in p.iter().enumerate() {
        if c == background {
            continue;
        }
        if *v > a {
            b = a;
            a = *v;
        } else if *v > b {
            b = *v;
        }
    }
    (a, b)
}

/// A read-only view of the explored grid (free / occupied / unknown cells), for planners.
#[derive(Debug, Clone, Copy)]
pub struct ExploredView<'a> {
    /// Cells per side.
    pub side: usize,
    /// Cell edge, metres.
    pub cell_m: f64,
    /// World x, y of the grid's min corner, metres.
    pub min_xy_m: [f64; 2],
    /// Row-major cell states (`CELL_UNKNOWN`, `CELL_FREE`, `CELL_OCCUPIED`), row = y index.
    pub state: &'a [u8],
}

impl ExploredView<'_> {
    /// The state of cell column `i`, row `j`; `None` outside the grid.
    pub fn get(&self, i: i64, j: i64) -> Option<u8> {
        let side = self.side as i64;
        ((0..side).contains(&i) && (0..side).contains(&j)).then(|| self.state[(j * side + i) as usize])
    }

    /// The state of the cell holding world point (x, y); `None` outside the grid.
    pub fn at_m(&self, x_m: f64, y_m: f64) -> Option<u8> {
        let i = ((x_m - self.min_xy_m[0]) / self.cell_m).floor();
        let j = ((y_m - self.min_xy_m[1]) / self.cell_m).floor();
        if i.is_finite() && j.is_finite() {
            self.get(i as i64, j as i64)
        } else {
            None
        }
    }
}

/// Explored-grid cell never seen.
pub const CELL_UNKNOWN: u8 = crate::topdown::UNKNOWN;
/// Explored-grid cell seen empty (floor).
pub const CELL_FREE: u8 = FREE;
/// Explored-grid cell seen blocked (points in the obstacle height band).
pub const CELL_OCCUPIED: u8 = OCCUPIED;

impl SemanticMap {
    /// The explored grid as planners read it.
    pub fn explored_view(&self) -> ExploredView<'_> {
        ExploredView {
            side: self.explored.side,
            cell_m: self.explored.cell_m,
            min_xy_m: self.explored.min_xy_m,
            state: &self.explored.state,
        }
    }
}
