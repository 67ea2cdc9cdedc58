//! Eviction when the block pool is full: farthest blocks from the robot first, then the least recently seen.

use nalgebra::Vector3;

use super::SemanticMap;
use crate::voxels::{BLOCK_EDGE, BLOCK_VOXELS, EMPTY, NONE};

impl SemanticMap {
    /// Evicts a batch of blocks not hit in this frame: farthest from the robot first (distance in whole blocks),
    /// then least recently seen. Returns how many were evicted.
    pub(super) fn evict_batch(&mut self) -> usize {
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
}
