//! The projection step of Disagreement Reconciliation (paper Sec. 3.2): which map object each pixel of a
//! keyframe shows, from the object voxels of a map snapshot, the frame's own depth, its intrinsics and
//! `world_from_camera`.
//!
//! Rule, per pixel with a valid depth (strictly inside the map's `depth_min_m`..`depth_max_m`): lift it to the
//! world point `p` exactly as the map lifted detections (pixel (u, v) at `(u - cx) / fx`, voxel key
//! `floor(p / voxel_size_m)`). If that voxel belongs to an object, the pixel is that object's. Otherwise it
//! takes the object of the nearest object voxel *centre* among the 26 neighbours of that voxel, if the centre
//! is within `tolerance_m` of `p`; else no object. The frame's depth makes occlusion right: a pixel only
//! reaches voxels near the surface it sees, so an object behind a wall or behind another object is not
//! painted through it (a ray cast against the object voxels alone could not know, since walls and unmapped
//! things are not in the object map).
//!
//! Why a tolerance at all: the map lifts eroded masks (7×7) on every `lift_stride_px`-th pixel, so an
//! object's voxels stop short of its silhouette and have holes between the lifted samples; pose and depth
//! noise move the surface by a few centimetres between views. The 26 neighbours hold every voxel centre
//! within one voxel (0.05 m) of `p`; `tolerance_m` (0.1 m by default: two voxels) caps the reach (their far
//! corners are up to 0.13 m away), so the reach is at least 0.05 m in every direction and at most 0.1 m. The cost: up to ~0.1 m of floor or wall around an object's foot is
//! painted as the object.
//!
//! Memory: [`VoxelIndex`] is one dense 8×8×8 block of `u32` labels per block that holds an object voxel
//! (2 KiB + 16–32 B of table), checked against a budget before anything is allocated; a map block costs
//! [`crate::BLOCK_BYTES`] (≈ 12.9 KB), so a snapshot of a map within `budget_bytes` always fits an index
//! budget of the same size. [`Projection`] reuses its buffers from frame to frame.

use nalgebra::Vector3;

use crate::config::MapConfig;
use crate::error::MapError;
use crate::input::{Frame, validate_frame};
use crate::lift::{Lifter, voxel_coord};
use crate::voxels::{BLOCK_VOXELS, BlockIndex, BlockKey, split_key};

/// Bytes of one index block: 512 `u32` labels.
pub const INDEX_BLOCK_BYTES: usize = BLOCK_VOXELS * 4;

/// Object voxels by key: for each block holding an object voxel, the label (object slot + 1, 0 = none) of
/// each of its 512 voxels. Built once per snapshot, then read-only.
#[derive(Debug)]
pub struct VoxelIndex {
    voxel_size_m: f64,
    index: BlockIndex,
    labels: Vec<u32>,
    objects: usize,
    voxels: usize,
}

/// One object in view: its slot (position in the list given to [`VoxelIndex::new`]), its pixels and the
/// box around them (inclusive pixel columns and rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObjectInView {
    /// Position of the object in the list the index was built from.
    pub object: u32,
    /// Pixels labelled with it.
    pub pixels: u32,
    /// Leftmost column.
    pub x_min: u32,
    /// Top row.
    pub y_min: u32,
    /// Rightmost column.
    pub x_max: u32,
    /// Bottom row.
    pub y_max: u32,
}

/// One frame's pixel labels: `labels[v * width + u]` is the object slot + 1 of pixel (u, v), 0 for none;
/// `objects` lists every object with at least one pixel, by slot.
#[derive(Debug, Default, Clone)]
pub struct Projection {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major labels, `width * height`.
    pub labels: Vec<u32>,
    /// Objects in view, by slot.
    pub objects: Vec<ObjectInView>,
    /// Per slot: index into `objects` + 1 while projecting (scratch, all zero between frames).
    seen: Vec<u32>,
}

impl Projection {
    /// The mask of `label` (object slot + 1) as a `width * height` row-major bitmap, for tests and callers
    /// that want pixels rather than runs.
    pub fn mask(&self, label: u32) -> Vec<bool> {
        self.labels.iter().map(|l| *l == label).collect()
    }
}

/// A one-block cache of [`VoxelIndex`] lookups (hits and misses): neighbours mostly share a block.
#[derive(Debug, Clone, Copy)]
struct Cache {
    key: BlockKey,
    base: Option<usize>,
}

impl VoxelIndex {
    /// Bytes an index of `blocks` blocks reserves (computed, nothing allocated).
    pub fn bytes_for(blocks: usize) -> usize {
        blocks * INDEX_BLOCK_BYTES + 16 * BlockIndex::table_size(blocks)
    }

    /// Indexes `objects` (each a list of voxel keys; an object's slot is its position in the list). Fails
    /// before allocating the index if it would reserve more than `budget_bytes`. A voxel listed twice keeps
    /// the later object.
    pub fn new(voxel_size_m: f64, objects: &[&[[i32; 3]]], budget_bytes: usize) -> Result<Self, MapError> {
        if !(voxel_size_m.is_finite() && voxel_size_m > 0.0) {
            return Err(MapError::Config {
                field: "voxel_size_m",
                value: voxel_size_m.to_string(),
                expected: "finite and > 0",
            });
        }
        if objects.len() >= u32::MAX as usize {
            return Err(MapError::Config {
                field: "objects",
                value: objects.len().to_string(),
                expected: "fewer than 2^32 - 1 objects",
            });
        }
        let voxels: usize = objects.iter().map(|o| o.len()).sum();
        let mut keys: Vec<[i32; 3]> = Vec::with_capacity(voxels);
        keys.extend(objects.iter().flat_map(|o| o.iter()).map(|k| split_key(*k).0.0));
        keys.sort_unstable();
        keys.dedup();
        let blocks = keys.len();
        let needed = Self::bytes_for(blocks);
        if needed > budget_bytes {
            return Err(MapError::ReconcileBudget {
                blocks,
                needed,
                budget: budget_bytes,
            });
        }
        let mut index = BlockIndex::new(blocks);
        for (slot, key) in keys.iter().enumerate() {
            index.insert(BlockKey(*key), slot as u32);
        }
        drop(keys);
        let mut labels = vec![0u32; blocks * BLOCK_VOXELS];
        for (slot, voxels) in objects.iter().enumerate() {
            for key in voxels.iter() {
                let (block, local) = split_key(*key);
                if let Some(b) = index.get(block) {
                    labels[b as usize * BLOCK_VOXELS + local] = slot as u32 + 1;
                }
            }
        }
        Ok(Self {
            voxel_size_m,
            index,
            labels,
            objects: objects.len(),
            voxels,
        })
    }

    /// Objects indexed.
    pub fn objects(&self) -> usize {
        self.objects
    }

    /// Voxel keys indexed (as given, duplicates included).
    pub fn voxels(&self) -> usize {
        self.voxels
    }

    /// Bytes the index reserves.
    pub fn reserved_bytes(&self) -> usize {
        let Self {
            voxel_size_m: _,
            index,
            labels,
            objects: _,
            voxels: _,
        } = self;
        index.reserved_bytes() + labels.capacity() * size_of::<u32>()
    }

    #[inline]
    fn label(&self, key: [i32; 3], cache: &mut Cache) -> u32 {
        let (block, local) = split_key(key);
        if cache.key != block {
            *cache = Cache {
                key: block,
                base: self.index.get(block).map(|b| b as usize * BLOCK_VOXELS),
            };
        }
        cache.base.map_or(0, |b| self.labels[b + local])
    }

    /// The label of world point `p` (object slot + 1, 0 = none) by the module's rule.
    #[inline]
    fn label_point(&self, p: &Vector3<f64>, inv: f64, tolerance_sq: f64, cache: &mut Cache) -> u32 {
        let key = [
            voxel_coord(p.x * inv),
            voxel_coord(p.y * inv),
            voxel_coord(p.z * inv),
        ];
        let own = self.label(key, cache);
        if own != 0 {
            return own;
        }
        // Nothing in the blocks the neighbourhood touches: the common case for walls and floor.
        let lo = key.map(|c| c.saturating_sub(1) >> 3);
        let hi = key.map(|c| c.saturating_add(1) >> 3);
        let mut any = false;
        for bz in lo[2]..=hi[2] {
            for by in lo[1]..=hi[1] {
                for bx in lo[0]..=hi[0] {
                    any |= self.index.get(BlockKey([bx, by, bz])).is_some();
                }
            }
        }
        if !any {
            return 0;
        }
        let s = self.voxel_size_m;
        let mut best = (tolerance_sq, 0u32);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let n = [key[0] + dx, key[1] + dy, key[2] + dz];
                    let l = self.label(n, cache);
                    if l == 0 {
                        continue;
                    }
                    let c = Vector3::new(
                        (f64::from(n[0]) + 0.5) * s,
                        (f64::from(n[1]) + 0.5) * s,
                        (f64::from(n[2]) + 0.5) * s,
                    );
                    let d = (c - p).norm_squared();
                    if d <= best.0 {
                        best = (d, l);
                    }
                }
            }
        }
        best.1
    }

    /// Labels every pixel of `frame` (its detections are ignored) into `out`, with the map's depth range and
    /// frame checks from `config`; `tolerance_m` as in the module doc. Nothing is written on error.
    pub fn project(
        &self,
        frame: &Frame<'_>,
        config: &MapConfig,
        tolerance_m: f64,
        out: &mut Projection,
    ) -> Result<(), MapError> {
        validate_frame(frame, config)?;
        if !(tolerance_m.is_finite() && tolerance_m >= 0.0) {
            return Err(MapError::Config {
                field: "tolerance_m",
                value: tolerance_m.to_string(),
                expected: "finite and >= 0",
            });
        }
        let d = &frame.depth;
        let (w, h) = (d.width, d.height);
        let lifter = Lifter::new(
            &frame.world_from_camera,
            frame.intrinsics,
            d,
            config.depth_min_m,
            config.depth_max_m,
        );
        let inv = 1.0 / self.voxel_size_m;
        let tolerance_sq = tolerance_m * tolerance_m;
        let mut cache = Cache {
            key: BlockKey([i32::MIN; 3]),
            base: None,
        };
        out.width = w;
        out.height = h;
        out.labels.clear();
        out.labels.resize(w as usize * h as usize, 0);
        out.objects.clear();
        out.seen.clear();
        out.seen.resize(self.objects, 0);
        for v in 0..h {
            let row_base = lifter.row_base(v);
            let row = v as usize * w as usize;
            for u in 0..w {
                let i = row + u as usize;
                let Some(p) = lifter.point(&row_base, u, d.depth[i]) else {
                    continue;
                };
                let label = self.label_point(&p, inv, tolerance_sq, &mut cache);
                if label == 0 {
                    continue;
                }
                out.labels[i] = label;
                let slot = (label - 1) as usize;
                let seen = &mut out.seen[slot];
                if *seen == 0 {
                    out.objects.push(ObjectInView {
                        object: label - 1,
                        pixels: 0,
                        x_min: u,
                        y_min: v,
                        x_max: u,
                        y_max: v,
                    });
                    *seen = out.objects.len() as u32;
                }
                let o = &mut out.objects[*seen as usize - 1];
                o.pixels += 1;
                o.x_min = o.x_min.min(u);
                o.x_max = o.x_max.max(u);
                o.y_max = v;
            }
        }
        for o in &out.objects {
            out.seen[o.object as usize] = 0;
        }
        out.objects.sort_unstable_by_key(|o| o.object);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    use super::*;
    use crate::input::{DepthImage, PinholeIntrinsics};

    const S: f64 = 0.05;

    /// The surface voxels of a box of voxels `lo..=hi` (what a map holds of a seen object).
    fn box_voxels(lo: [i32; 3], hi: [i32; 3]) -> Vec<[i32; 3]> {
        let mut v = Vec::new();
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let face =
                        x == lo[0] || x == hi[0] || y == lo[1] || y == hi[1] || z == lo[2] || z == hi[2];
                    if face {
                        v.push([x, y, z]);
                    }
                }
            }
        }
        v
    }

    /// Ray/box entry distance (slab method) for an axis-aligned box in metres, or None.
    fn hit(o: &Vector3<f64>, dir: &Vector3<f64>, lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            let inv = 1.0 / dir[a];
            let (mut ta, mut tb) = ((lo[a] - o[a]) * inv, (hi[a] - o[a]) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
        }
        (t0 <= t1).then_some(t0)
    }

    /// A camera at the world origin looking along +x (world z up), 80×60 px.
    fn camera() -> (Isometry3<f64>, PinholeIntrinsics, u32, u32) {
        // Optical frame: x right, y down, z forward → world: forward +x, right -y, down -z.
        let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let rot = UnitQuaternion::from_matrix(&r);
        let k = PinholeIntrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 40.0,
            cy: 30.0,
        };
        (Isometry3::from_parts(Translation3::identity(), rot), k, 80, 60)
    }

    /// Two boxes in front of the camera, the near one (slot 0) covering part of the far one (slot 1), a wall
    /// behind them with no voxels: renders depth (mm) and the expected label of every pixel.
    fn scene() -> (Vec<Vec<[i32; 3]>>, Vec<u16>, Vec<u32>) {
        let near = ([40, -10, -6], [45, 2, 4]); // x 2.0..2.3 m
        let far = ([60, -4, -8], [70, 12, 6]); // x 3.0..3.55 m
        let wall_x = 5.0;
        let boxes = [near, far];
        let (pose, k, w, h) = camera();
        let mut depth = vec![0u16; (w * h) as usize];
        let mut expected = vec![0u32; (w * h) as usize];
        let o = pose.translation.vector;
        for v in 0..h {
            for u in 0..w {
                let ray_cam = Vector3::new((f64::from(u) - k.cx) / k.fx, (f64::from(v) - k.cy) / k.fy, 1.0);
                let dir = pose.rotation * ray_cam;
                let mut best = (wall_x / dir.x, 0u32);
                for (slot, (lo, hi)) in boxes.iter().enumerate() {
                    let lo_m = lo.map(|c| f64::from(c) * S);
                    let hi_m = hi.map(|c| f64::from(c + 1) * S);
                    if let Some(t) = hit(&o, &dir, lo_m, hi_m)
                        && t < best.0
                    {
                        best = (t, slot as u32 + 1);
                    }
                }
                // Along the optical axis, in millimetres (ray_cam has z = 1, so t is the z-depth).
                let i = (v * w + u) as usize;
                depth[i] = (best.0 * 1000.0).round() as u16;
                expected[i] = best.1;
            }
        }
        let voxels = boxes.iter().map(|(lo, hi)| box_voxels(*lo, *hi)).collect();
        (voxels, depth, expected)
    }

    fn frame<'a>(depth: &'a [u16]) -> Frame<'a> {
        let (pose, k, w, h) = camera();
        Frame {
            stamp_ns: 0,
            depth: DepthImage {
                width: w,
                height: h,
                depth,
                metres_per_unit: 0.001,
            },
            intrinsics: k,
            world_from_camera: pose,
            detections: &[],
        }
    }

    #[test]
    fn every_pixel_of_two_boxes_and_a_wall_gets_its_object() {
        let (voxels, depth, expected) = scene();
        let lists: Vec<&[[i32; 3]]> = voxels.iter().map(Vec::as_slice).collect();
        let index = VoxelIndex::new(S, &lists, 1 << 20).unwrap();
        let mut out = Projection::default();
        index
            .project(&frame(&depth), &MapConfig::default(), 0.1, &mut out)
            .unwrap();
        let wrong: Vec<usize> = (0..expected.len())
            .filter(|i| out.labels[*i] != expected[*i])
            .collect();
        assert!(
            wrong.is_empty(),
            "{} pixels wrong, first {:?}",
            wrong.len(),
            &wrong[..wrong.len().min(5)]
        );
        // Both objects in view, the far one partly hidden; counts and boxes are those of the expected image.
        assert_eq!(out.objects.len(), 2);
        for o in &out.objects {
            let label = o.object + 1;
            let px: Vec<(u32, u32)> = (0..expected.len() as u32)
                .filter(|i| expected[*i as usize] == label)
                .map(|i| (i % 80, i / 80))
                .collect();
            assert_eq!(o.pixels as usize, px.len());
            assert_eq!(o.x_min, px.iter().map(|p| p.0).min().unwrap());
            assert_eq!(o.x_max, px.iter().map(|p| p.0).max().unwrap());
            assert_eq!(o.y_min, px.iter().map(|p| p.1).min().unwrap());
            assert_eq!(o.y_max, px.iter().map(|p| p.1).max().unwrap());
        }
        assert!(out.objects[0].pixels > 100 && out.objects[1].pixels > 100);
    }

    #[test]
    fn the_frames_depth_decides_occlusion_and_the_tolerance_bounds_reach() {
        let (voxels, mut depth, _) = scene();
        let lists: Vec<&[[i32; 3]]> = voxels.iter().map(Vec::as_slice).collect();
        let index = VoxelIndex::new(S, &lists, 1 << 20).unwrap();
        let mut out = Projection::default();
        // Something unmapped 0.2 m in front of everything: nothing is labelled through it.
        let (pose, k, w, _) = camera();
        let centre = (30 * w + 40) as usize;
        let d_centre = f64::from(depth[centre]) / 1000.0;
        for d in depth.iter_mut() {
            *d = (f64::from(*d) - 200.0).max(600.0) as u16;
        }
        index
            .project(&frame(&depth), &MapConfig::default(), 0.1, &mut out)
            .unwrap();
        assert!(out.objects.is_empty(), "{:?}", out.objects);
        // A point 0.04 m in front of the near box's face, in the voxel before it (0.074 m from the nearest
        // voxel centre), is reached with 0.1 m, not with 0.05 m.
        let face_x = 2.0;
        let ray = pose.rotation * Vector3::new((40.0 - k.cx) / k.fx, 0.0, 1.0);
        assert!(
            (d_centre * ray.x - face_x).abs() < 1e-3,
            "the centre pixel sees the near face"
        );
        depth.fill(0);
        depth[centre] = ((face_x - 0.04) * 1000.0).round() as u16;
        index
            .project(&frame(&depth), &MapConfig::default(), 0.1, &mut out)
            .unwrap();
        assert_eq!(out.labels[centre], 1);
        index
            .project(&frame(&depth), &MapConfig::default(), 0.05, &mut out)
            .unwrap();
        assert_eq!(out.labels[centre], 0);
    }

    #[test]
    fn the_budget_is_checked_before_allocating() {
        // The surface of a 21-voxel cube touches 26 of the 27 blocks it spans (the middle one is inside).
        let voxels = box_voxels([0, 0, 0], [20, 20, 20]);
        let lists = [voxels.as_slice()];
        let e = VoxelIndex::new(S, &lists, 10_000).unwrap_err();
        assert!(matches!(e, MapError::ReconcileBudget { blocks: 26, .. }), "{e}");
        let index = VoxelIndex::new(S, &lists, VoxelIndex::bytes_for(26)).unwrap();
        assert_eq!(index.reserved_bytes(), VoxelIndex::bytes_for(26));
    }

    #[test]
    fn a_bad_frame_is_refused() {
        let (voxels, depth, _) = scene();
        let lists: Vec<&[[i32; 3]]> = voxels.iter().map(Vec::as_slice).collect();
        let index = VoxelIndex::new(S, &lists, 1 << 20).unwrap();
        let mut out = Projection::default();
        let short = &depth[..100];
        let e = index
            .project(&frame(short), &MapConfig::default(), 0.1, &mut out)
            .unwrap_err();
        assert!(e.to_string().contains("samples, expected 4800"), "{e}");
    }
}
