//! Block-hashed voxel storage over a pool allocated once.
//!
//! A block is 8×8×8 voxels. Voxel data is structure-of-arrays over the whole pool: the voxel with global index
//! `slot * 512 + local` lives at that index in every array, so a voxel is a `u32` and neighbours in one block are
//! an add away. The block index is a fixed open-addressing table (load ≤ 1/2), so it never re-allocates.

/// Voxels per block edge.
pub const BLOCK_EDGE: i32 = 8;
/// Voxels per block.
pub const BLOCK_VOXELS: usize = 512;
/// `class` of a voxel nothing has hit.
pub const EMPTY: u8 = u8::MAX;
/// "No object" / "no voxel" index.
pub const NONE: u32 = u32::MAX;
/// Bytes per voxel: class u8, score f32, object u32, list next u32 and prev u32, flood-fill mark u32, flood-fill
/// queue u32.
pub const VOXEL_BYTES: usize = 1 + 4 + 4 + 4 + 4 + 4 + 4;
/// Bytes of one block's header: key 12, last seen 8, occupied 2, in-use 1, eviction scratch 16, free list 4, plus
/// its share of the block index (16 B per table entry, 2 to 4 entries per block: at most 64 B).
pub const BLOCK_HEADER_BYTES: usize = 12 + 8 + 2 + 1 + 16 + 4 + 64;
/// Bytes of one block, voxels and header.
pub const BLOCK_BYTES: usize = BLOCK_VOXELS * VOXEL_BYTES + BLOCK_HEADER_BYTES;
/// Block coordinates are kept within ±2^24 blocks of the origin (±838 km at 0.05 m voxels); farther points are
/// dropped.
pub const MAX_BLOCK_COORD: i32 = 1 << 24;

use crate::bytes::HeapBytes;

/// Integer block coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BlockKey(pub [i32; 3]);

impl BlockKey {
    #[inline]
    fn hash(self) -> u64 {
        let [x, y, z] = self.0.map(|c| u64::from(c as u32));
        let h = x.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ z.wrapping_mul(0x1656_67B1_9E37_79F9);
        h ^ (h >> 29)
    }
}

/// Open-addressing block index with linear probing and backward-shift deletion: a fixed table of at least twice
/// the pool's blocks (load ≤ 1/2), allocated once, no tombstones, so it never re-hashes or grows.
#[derive(Debug)]
pub(crate) struct BlockIndex {
    keys: Vec<BlockKey>,
    slots: Vec<u32>,
    mask: usize,
    len: usize,
}

impl BlockIndex {
    pub(crate) fn new(capacity: usize) -> Self {
        let size = (2 * capacity).max(2).next_power_of_two();
        Self {
            keys: vec![BlockKey([0; 3]); size],
            slots: vec![NONE; size],
            mask: size - 1,
            len: 0,
        }
    }

    pub(crate) fn table_size(capacity: usize) -> usize {
        (2 * capacity).max(2).next_power_of_two()
    }

    pub(crate) fn reserved_bytes(&self) -> usize {
        let Self {
            keys,
            slots,
            mask: _,
            len: _,
        } = self;
        keys.heap_bytes() + slots.heap_bytes()
    }

    #[inline]
    pub(crate) fn get(&self, key: BlockKey) -> Option<u32> {
        let mut i = key.hash() as usize & self.mask;
        loop {
            let s = self.slots[i];
            if s == NONE {
                return None;
            }
            if self.keys[i] == key {
                return Some(s);
            }
            i = (i + 1) & self.mask;
        }
    }

    /// Inserts a key known to be absent (the pool never holds more blocks than half the table).
    pub(crate) fn insert(&mut self, key: BlockKey, slot: u32) {
        let mut i = key.hash() as usize & self.mask;
        while self.slots[i] != NONE {
            i = (i + 1) & self.mask;
        }
        self.keys[i] = key;
        self.slots[i] = slot;
        self.len += 1;
    }

    fn remove(&mut self, key: BlockKey) {
        let mut i = key.hash() as usize & self.mask;
        loop {
            if self.slots[i] == NONE {
                return;
            }
            if self.keys[i] == key {
                break;
            }
            i = (i + 1) & self.mask;
        }
        // Backward shift: pull later entries of the probe run into the hole unless that would move them before
        // their home bucket.
        let mut hole = i;
        let mut j = i;
        loop {
            j = (j + 1) & self.mask;
            if self.slots[j] == NONE {
                break;
            }
            let home = self.keys[j].hash() as usize & self.mask;
            let dist_home_to_j = j.wrapping_sub(home) & self.mask;
            let dist_hole_to_j = j.wrapping_sub(hole) & self.mask;
            if dist_home_to_j >= dist_hole_to_j {
                self.keys[hole] = self.keys[j];
                self.slots[hole] = self.slots[j];
                hole = j;
            }
        }
        self.slots[hole] = NONE;
        self.len -= 1;
    }

    fn keys(&self) -> impl Iterator<Item = BlockKey> + '_ {
        self.keys
            .iter()
            .zip(&self.slots)
            .filter(|(_, s)| **s != NONE)
            .map(|(k, _)| *k)
    }
}

/// Splits a voxel key into its block key and index inside the block.
#[inline]
pub fn split_key(key: [i32; 3]) -> (BlockKey, usize) {
    let b = BlockKey([key[0] >> 3, key[1] >> 3, key[2] >> 3]);
    let local = (key[0] & 7) as usize | (((key[1] & 7) as usize) << 3) | (((key[2] & 7) as usize) << 6);
    (b, local)
}

/// The pool: per-voxel arrays, per-block headers, the index and a free list, all sized once.
#[derive(Debug)]
pub struct VoxelPool {
    /// Class with the largest score that ever hit the voxel, or [`EMPTY`].
    pub class: Vec<u8>,
    /// That score.
    pub score: Vec<f32>,
    /// Object slot of the voxel, or [`NONE`].
    pub object: Vec<u32>,
    /// Next voxel in the object's circular list.
    pub next: Vec<u32>,
    /// Previous voxel in the object's circular list.
    pub prev: Vec<u32>,
    /// Flood-fill visit stamp.
    pub mark: Vec<u32>,
    /// Flood-fill queue (a voxel is queued at most once per fill).
    pub queue: Vec<u32>,
    /// Block coordinates of each slot.
    pub block_key: Vec<BlockKey>,
    /// Frame sequence number at which each slot was last hit.
    pub block_last_seen: Vec<u64>,
    /// Occupied voxels in each slot.
    pub block_occupied: Vec<u16>,
    /// Whether each slot is in use.
    pub block_in_use: Vec<bool>,
    /// Eviction ordering scratch: (distance band, last seen, slot).
    pub evict_scratch: Vec<(u32, u64, u32)>,
    free: Vec<u32>,
    index: BlockIndex,
    cache: (BlockKey, u32),
    capacity_blocks: usize,
}

impl VoxelPool {
    /// A pool of `capacity_blocks` blocks, every array allocated now.
    pub fn new(capacity_blocks: usize) -> Self {
        let voxels = capacity_blocks * BLOCK_VOXELS;
        let index = BlockIndex::new(capacity_blocks);
        Self {
            class: vec![EMPTY; voxels],
            score: vec![0.0; voxels],
            object: vec![NONE; voxels],
            next: vec![NONE; voxels],
            prev: vec![NONE; voxels],
            mark: vec![0; voxels],
            queue: vec![0; voxels],
            block_key: vec![BlockKey([0; 3]); capacity_blocks],
            block_last_seen: vec![0; capacity_blocks],
            block_occupied: vec![0; capacity_blocks],
            block_in_use: vec![false; capacity_blocks],
            evict_scratch: Vec::with_capacity(capacity_blocks),
            free: (0..capacity_blocks as u32).rev().collect(),
            index,
            cache: (BlockKey([i32::MIN; 3]), NONE),
            capacity_blocks,
        }
    }

    /// Bytes actually reserved by the pool's allocations.
    pub fn reserved_bytes(&self) -> usize {
        let Self {
            class,
            score,
            object,
            next,
            prev,
            mark,
            queue,
            block_key,
            block_last_seen,
            block_occupied,
            block_in_use,
            evict_scratch,
            free,
            index,
            cache: _,
            capacity_blocks: _,
        } = self;
        class.heap_bytes()
            + score.heap_bytes()
            + object.heap_bytes()
            + next.heap_bytes()
            + prev.heap_bytes()
            + mark.heap_bytes()
            + queue.heap_bytes()
            + block_key.heap_bytes()
            + block_last_seen.heap_bytes()
            + block_occupied.heap_bytes()
            + block_in_use.heap_bytes()
            + evict_scratch.heap_bytes()
            + free.heap_bytes()
            + index.reserved_bytes()
    }

    /// Bytes a pool of `blocks` blocks reserves (computed, nothing allocated).
    pub fn reserved_bytes_for(blocks: usize) -> usize {
        let per_block = BLOCK_VOXELS * VOXEL_BYTES + 12 + 8 + 2 + 1 + 16 + 4;
        blocks * per_block + 16 * BlockIndex::table_size(blocks)
    }

    /// Blocks the pool can hold.
    pub fn capacity_blocks(&self) -> usize {
        self.capacity_blocks
    }

    /// Blocks in use.
    pub fn blocks_in_use(&self) -> usize {
        self.index.len
    }

    /// Slot of a block, through a one-entry cache.
    #[inline]
    pub fn find_block(&mut self, key: BlockKey) -> Option<u32> {
        if self.cache.0 == key {
            return Some(self.cache.1);
        }
        let slot = self.index.get(key)?;
        self.cache = (key, slot);
        Some(slot)
    }

    /// Global voxel index of an existing, occupied voxel.
    #[inline]
    pub fn find_voxel(&mut self, key: [i32; 3]) -> Option<u32> {
        let (b, local) = split_key(key);
        let slot = self.find_block(b)?;
        let v = slot * BLOCK_VOXELS as u32 + local as u32;
        (self.class[v as usize] != EMPTY).then_some(v)
    }

    /// Takes a free slot for `key` (the caller evicts first when none is free).
    pub fn alloc_block(&mut self, key: BlockKey, seq: u64) -> Option<u32> {
        let slot = self.free.pop()?;
        self.index.insert(key, slot);
        let s = slot as usize;
        self.block_key[s] = key;
        self.block_last_seen[s] = seq;
        self.block_occupied[s] = 0;
        self.block_in_use[s] = true;
        self.cache = (key, slot);
        Some(slot)
    }

    /// Whether a slot can be handed out without evicting.
    pub fn has_free_block(&self) -> bool {
        !self.free.is_empty()
    }

    /// Returns an emptied slot to the free list (its voxels must already be cleared).
    pub fn release_block(&mut self, slot: u32) {
        let s = slot as usize;
        self.index.remove(self.block_key[s]);
        self.block_in_use[s] = false;
        self.block_occupied[s] = 0;
        if self.cache.1 == slot {
            self.cache = (BlockKey([i32::MIN; 3]), NONE);
        }
        self.free.push(slot);
    }

    /// Voxel key of a global voxel index.
    #[inline]
    pub fn voxel_key(&self, v: u32) -> [i32; 3] {
        let slot = v as usize / BLOCK_VOXELS;
        let local = v as usize % BLOCK_VOXELS;
        let b = self.block_key[slot].0;
        [
            b[0] * BLOCK_EDGE + (local & 7) as i32,
            b[1] * BLOCK_EDGE + ((local >> 3) & 7) as i32,
            b[2] * BLOCK_EDGE + (local >> 6) as i32,
        ]
    }

    /// Keys of the blocks in use (for tests and snapshots).
    pub fn block_keys(&self) -> Vec<[i32; 3]> {
        self.index.keys().map(|k| k.0).collect()
    }
}

/// The offsets of a voxel's 26 neighbours (faces, edges and corners): the connectivity of the map's objects.
pub const NEIGHBOURS: [[i32; 3]; 26] = {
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

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use proptest::prelude::*;

    use super::*;

    #[test]
    fn the_computed_size_is_what_the_pool_reserves() {
        for blocks in [1, 16, 100, 627, 3492] {
            assert_eq!(
                VoxelPool::new(blocks).reserved_bytes(),
                VoxelPool::reserved_bytes_for(blocks)
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn block_index_equals_a_hash_map(ops in prop::collection::vec((any::<bool>(), -6i32..6, -6i32..6, -2i32..2), 1..400)) {
            let cap = 64;
            let mut index = BlockIndex::new(cap);
            let mut reference: HashMap<[i32; 3], u32> = HashMap::new();
            for (i, (insert, x, y, z)) in ops.into_iter().enumerate() {
                let key = BlockKey([x, y, z]);
                if insert && reference.len() < cap && !reference.contains_key(&key.0) {
                    index.insert(key, i as u32);
                    reference.insert(key.0, i as u32);
                } else if !insert {
                    index.remove(key);
                    reference.remove(&key.0);
                }
                prop_assert_eq!(index.len, reference.len());
                for (k, v) in &reference {
                    prop_assert_eq!(index.get(BlockKey(*k)), Some(*v));
                }
                prop_assert_eq!(index.get(BlockKey([100, 100, 100])), None);
            }
        }
    }
}
