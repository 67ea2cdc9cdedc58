//! Fusion of one frame: each detection's points lifted to voxel keys, the max rule per voxel, then the object
//! update; the frame ends with the score and H refresh.

use std::time::Instant;

use nalgebra::Isometry3;

use super::{MAX_IMAGE_WIDTH, SemanticMap, TALLY_CAP, score_of};
use crate::error::MapError;
use crate::input::{
    Detection, DetectionDrops, DropReason, Frame, MAX_TRANSLATION_M, drop_reason, validate_detection,
    validate_frame, validate_pose, validate_scores,
};
use crate::lift::{Lifter, ROW_CHUNK, erode, voxel_coord};
use crate::voxels::{BLOCK_VOXELS, EMPTY, MAX_BLOCK_COORD, NONE, split_key};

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
    /// Points dropped (no block could be freed, beyond the block coordinate range, or more keys than the lift's
    /// scratch holds).
    pub dropped_points: usize,
    /// Detections left out as malformed, by reason (the rest of the frame was fused).
    pub dropped_detections: DetectionDrops,
    /// The last detection left out: its index in the frame and why.
    pub last_dropped: Option<(usize, DropReason)>,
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

impl SemanticMap {
    /// Fuses one frame. A malformed detection is left out and counted ([`FrameStats::dropped_detections`]); an
    /// unusable frame is an error, and then nothing in the map changed.
    pub fn fuse(&mut self, frame: &Frame<'_>) -> Result<FrameStats, MapError> {
        self.validate(frame)?;
        Ok(self.fuse_valid(frame))
    }

    /// Sets the robot base pose (as [`SemanticMap::update_pose`]) and fuses the frame taken there, as one step:
    /// when either is rejected, nothing in the map changed, its pose included.
    pub fn fuse_with_pose(
        &mut self,
        world_from_base: Isometry3<f64>,
        frame: &Frame<'_>,
    ) -> Result<FrameStats, MapError> {
        validate_pose("world_from_base", &world_from_base)?;
        self.validate(frame)?;
        self.set_pose(world_from_base);
        Ok(self.fuse_valid(frame))
    }

    fn validate(&self, frame: &Frame<'_>) -> Result<(), MapError> {
        validate_frame(frame, &self.config)?;
        if frame.depth.width > MAX_IMAGE_WIDTH {
            return Err(MapError::DepthImage {
                width: frame.depth.width,
                height: frame.depth.height,
                what: format!("expected width <= {MAX_IMAGE_WIDTH}"),
            });
        }
        Ok(())
    }

    fn fuse_valid(&mut self, frame: &Frame<'_>) -> FrameStats {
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
        let (w, h, classes) = (frame.depth.width, frame.depth.height, self.config.num_classes);
        for (index, det) in frame.detections.iter().enumerate() {
            if let Err(e) = validate_detection(index, det, w, h, classes) {
                self.drop_detection(&mut fs, index, drop_reason(&e));
                continue;
            }
            self.fuse_detection(det.score, det.class_scores, &mut fs, |map| {
                map.lift_detection(frame, det, &lifter);
            });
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
        fs
    }

    fn drop_detection(&mut self, fs: &mut FrameStats, index: usize, reason: DropReason) {
        fs.dropped_detections.count(reason);
        fs.last_dropped = Some((index, reason));
        self.stats.dropped_detections.count(reason);
    }

    /// Fuses detections given as world points (a depth-free path: point clouds, tests). Each detection counts as
    /// one observation; the frame counter advances as in [`SemanticMap::fuse`]; free space is not touched. A
    /// detection with bad scores, too many points or a point not finite within 1e6 m is left out and counted.
    pub fn fuse_points(&mut self, detections: &[PointDetection<'_>]) -> Result<FrameStats, MapError> {
        if detections.len() > self.config.max_detections {
            return Err(MapError::TooManyDetections {
                count: detections.len(),
                max: self.config.max_detections,
            });
        }
        self.seq += 1;
        self.stats.frames += 1;
        let mut fs = FrameStats::default();
        for (index, det) in detections.iter().enumerate() {
            if let Err(e) = validate_scores(index, det.score, det.class_scores, self.config.num_classes) {
                self.drop_detection(&mut fs, index, drop_reason(&e));
                continue;
            }
            let in_range = |p: &[f64; 3]| p.iter().all(|c| c.is_finite() && c.abs() <= MAX_TRANSLATION_M);
            if det.points_world_m.len() > self.keys.capacity() || !det.points_world_m.iter().all(in_range) {
                self.drop_detection(&mut fs, index, DropReason::Geometry);
                continue;
            }
            self.fuse_detection(det.score, det.class_scores, &mut fs, |map| {
                map.keys_of_points(det.points_world_m);
            });
        }
        self.refresh();
        self.stats.dropped_points += fs.dropped_points as u64;
        Ok(fs)
    }

    /// The per-detection step of both fusion paths: skip it under the score threshold, else normalise its vector,
    /// take its hard class, get its voxel keys from `lift_keys`, apply the max rule, then update the objects.
    fn fuse_detection(
        &mut self,
        score: f32,
        class_scores: &[f32],
        fs: &mut FrameStats,
        lift_keys: impl FnOnce(&mut Self),
    ) {
        if score < self.config.score_threshold {
            return;
        }
        fs.detections_used += 1;
        self.det_seq += 1;
        let sum: f32 = class_scores.iter().sum();
        self.vector.clear();
        self.vector.extend(class_scores.iter().map(|v| v / sum));
        let hard = self.hard_class();
        let t0 = Instant::now();
        lift_keys(self);
        let t1 = Instant::now();
        self.update_voxels(hard, fs);
        self.informative_term();
        let t2 = Instant::now();
        self.update_objects(hard);
        let t3 = Instant::now();
        fs.points_lifted += self.keys.len();
        fs.lift_ns += (t1 - t0).as_nanos() as u64;
        fs.voxel_ns += (t2 - t1).as_nanos() as u64;
        fs.objects_ns += (t3 - t2).as_nanos() as u64;
    }

    /// Voxel keys of world points.
    fn keys_of_points(&mut self, points_world_m: &[[f64; 3]]) {
        let inv = 1.0 / self.config.voxel_size_m;
        self.keys.clear();
        self.keys
            .extend(points_world_m.iter().map(|p| p.map(|c| voxel_coord(c * inv))));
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

    fn lift_detection(&mut self, frame: &Frame<'_>, det: &Detection<'_>, lifter: &Lifter) {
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
            &mut self.erode_row,
        );
        self.keys.clear();
        let inv = 1.0 / self.config.voxel_size_m;
        let (w, h, x0) = (m.width as usize, m.height as usize, m.x0 as usize);
        let columns = &lifter.column_terms()[x0..x0 + w];
        let mut last = [i32::MIN; 3];
        let mut chunk = [[0i32; 3]; ROW_CHUNK];
        for row in (0..h).step_by(stride) {
            let v = m.y0 as usize + row;
            let base = lifter.row_base(v as u32);
            let mask_row = &self.eroded[row * w..(row + 1) * w];
            let depth_row = &d.depth[v * d.width as usize + x0..][..w];
            for start in (0..w).step_by(ROW_CHUNK * stride) {
                let span = start..(start + ROW_CHUNK * stride).min(w);
                let kept = lifter.row_keys(
                    &base,
                    &mask_row[span.clone()],
                    &depth_row[span.clone()],
                    &columns[span],
                    stride,
                    inv,
                    &mut last,
                    &mut chunk,
                );
                // Odd box sizes can give a few more samples than max_image_pixels / stride²; the scratch stays as
                // allocated and the keys that do not fit are counted as dropped.
                let fit = kept.min(self.keys.capacity() - self.keys.len());
                self.keys.extend_from_slice(&chunk[..fit]);
                self.lift_overflow += (kept - fit) as u64;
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
}
