//! Object records over a pool allocated once: identity, voxel list head, and the bounded store of class-score
//! vectors (exact running sums for the mean, a reservoir sample for the pairwise scores, a bitmask of hard
//! classes for the count score).
//!
//! A detection counts once per object (the paper's Eq. 1 and 3 average over the predictions assigned to the
//! object, each once). Every stored sample keeps the id of its detection, so a merge of two stores that both hold
//! a detection (one mask over two blobs, or the two parts of a split meeting again) counts it once. This is exact
//! while both stores hold every view they were given (at most `samples_per_object` each, before the reservoir
//! starts dropping); beyond that, only the duplicates present in both samples are found.

use crate::bytes::HeapBytes;
use crate::voxels::NONE;

/// The four disagreement scores of one object.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Scores {
    /// Entropy (natural log) of the mean normalised class-score vector (paper Eq. 1).
    pub entropy: f64,
    /// Mean pairwise cosine distance between the sampled vectors (0 with fewer than two).
    pub cosine: f64,
    /// Mean pairwise Euclidean distance between the sampled vectors (0 with fewer than two).
    pub euclidean: f64,
    /// Number of distinct hard classes assigned.
    pub count: f64,
}

/// Bytes of one object record besides its samples: id 8, class 1, voxel count 4, head 4, observations 8, class
/// mask 4, sample length 2, cached scores 32, dirty flag 1, stamp 8, free list 4, dirty list 4.
pub const OBJECT_FIXED_BYTES: usize = 8 + 1 + 4 + 4 + 8 + 4 + 2 + 32 + 1 + 8 + 4 + 4;

/// Bytes of one object record with `classes` entries per vector and `samples` sampled vectors: the fixed part,
/// the running sums (8 per class), and per sample its vector (4 per class) and its detection id (8).
pub fn object_bytes(classes: usize, samples: usize) -> usize {
    OBJECT_FIXED_BYTES + 8 * classes + (4 * classes + 8) * samples
}

/// The pool of object records.
#[derive(Debug)]
pub struct ObjectPool {
    classes: usize,
    samples_cap: usize,
    /// Stable id, 0 = free slot. Ids grow, so a smaller id is an older object.
    pub id: Vec<u64>,
    /// Class of the object's voxels.
    pub class: Vec<u8>,
    /// Voxels in the object.
    pub voxel_count: Vec<u32>,
    /// One voxel of the object's circular list.
    pub head: Vec<u32>,
    /// Detections assigned to the object.
    pub observations: Vec<u64>,
    /// Bit c set when a detection with hard class c was assigned.
    pub class_mask: Vec<u32>,
    /// Cached scores (valid when not dirty).
    pub scores: Vec<Scores>,
    /// Whether the cached scores need recomputing.
    pub dirty: Vec<bool>,
    /// Last detection sequence number assigned (dedupes one detection's assignment).
    pub stamp: Vec<u64>,
    /// Objects whose scores are dirty.
    pub dirty_list: Vec<u32>,
    sums: Vec<f64>,
    samples: Vec<f32>,
    /// The detection id of each stored sample.
    sample_det: Vec<u64>,
    sample_len: Vec<u16>,
    free: Vec<u32>,
    next_id: u64,
    rng: u64,
    in_use: usize,
}

impl ObjectPool {
    /// A pool of `capacity` records with `classes` entries per vector and `samples_cap` samples each.
    pub fn new(capacity: usize, classes: usize, samples_cap: usize) -> Self {
        Self {
            classes,
            samples_cap,
            id: vec![0; capacity],
            class: vec![0; capacity],
            voxel_count: vec![0; capacity],
            head: vec![NONE; capacity],
            observations: vec![0; capacity],
            class_mask: vec![0; capacity],
            scores: vec![Scores::default(); capacity],
            dirty: vec![false; capacity],
            stamp: vec![0; capacity],
            dirty_list: Vec::with_capacity(capacity),
            sums: vec![0.0; capacity * classes],
            samples: vec![0.0; capacity * classes * samples_cap],
            sample_det: vec![0; capacity * samples_cap],
            sample_len: vec![0; capacity],
            free: (0..capacity as u32).rev().collect(),
            next_id: 1,
            rng: 0x853C_49E6_748F_EA9B,
            in_use: 0,
        }
    }

    /// Bytes reserved by the pool's allocations.
    pub fn reserved_bytes(&self) -> usize {
        let Self {
            classes: _,
            samples_cap: _,
            id,
            class,
            voxel_count,
            head,
            observations,
            class_mask,
            scores,
            dirty,
            stamp,
            dirty_list,
            sums,
            samples,
            sample_det,
            sample_len,
            free,
            next_id: _,
            rng: _,
            in_use: _,
        } = self;
        id.heap_bytes()
            + class.heap_bytes()
            + voxel_count.heap_bytes()
            + head.heap_bytes()
            + observations.heap_bytes()
            + class_mask.heap_bytes()
            + scores.heap_bytes()
            + dirty.heap_bytes()
            + stamp.heap_bytes()
            + dirty_list.heap_bytes()
            + sums.heap_bytes()
            + samples.heap_bytes()
            + sample_det.heap_bytes()
            + sample_len.heap_bytes()
            + free.heap_bytes()
    }

    /// Records in use.
    pub fn in_use(&self) -> usize {
        self.in_use
    }

    /// Records the pool holds.
    pub fn capacity(&self) -> usize {
        self.id.len()
    }

    /// A new empty object of `class` with a fresh id, or None when the pool is full.
    pub fn alloc(&mut self, class: u8) -> Option<u32> {
        let slot = self.free.pop()?;
        let s = slot as usize;
        self.id[s] = self.next_id;
        self.next_id += 1;
        self.class[s] = class;
        self.voxel_count[s] = 0;
        self.head[s] = NONE;
        self.observations[s] = 0;
        self.class_mask[s] = 0;
        self.scores[s] = Scores::default();
        self.sample_len[s] = 0;
        self.sums[s * self.classes..(s + 1) * self.classes].fill(0.0);
        self.in_use += 1;
        self.mark_dirty(slot);
        Some(slot)
    }

    /// Returns a record with no voxels left to the pool.
    pub fn release(&mut self, slot: u32) {
        let s = slot as usize;
        self.id[s] = 0;
        self.head[s] = NONE;
        self.voxel_count[s] = 0;
        self.in_use -= 1;
        self.free.push(slot);
    }

    /// Whether the slot holds an object.
    pub fn is_live(&self, slot: u32) -> bool {
        self.id[slot as usize] != 0
    }

    /// Flags the slot's scores for recomputation.
    pub fn mark_dirty(&mut self, slot: u32) {
        if !self.dirty[slot as usize] {
            self.dirty[slot as usize] = true;
            self.dirty_list.push(slot);
        }
    }

    fn next_random(&mut self) -> u64 {
        // xorshift64*: deterministic, seeded once per map.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Assigns detection `det` (its normalised class-score vector, hard class `hard_class`) to the object.
    pub fn add_observation(&mut self, slot: u32, det: u64, vector: &[f32], hard_class: usize) {
        let s = slot as usize;
        let c = self.classes;
        for (sum, v) in self.sums[s * c..(s + 1) * c].iter_mut().zip(vector) {
            *sum += f64::from(*v);
        }
        self.observations[s] += 1;
        self.class_mask[s] |= 1 << hard_class;
        let len = self.sample_len[s] as usize;
        let target = if len < self.samples_cap {
            self.sample_len[s] += 1;
            Some(len)
        } else {
            let j = (self.next_random() % self.observations[s]) as usize;
            (j < self.samples_cap).then_some(j)
        };
        if let Some(j) = target {
            let base = (s * self.samples_cap + j) * c;
            self.samples[base..base + c].copy_from_slice(vector);
            self.sample_det[s * self.samples_cap + j] = det;
        }
        self.mark_dirty(slot);
    }

    /// Moves the store of `from` into `into`: sums and counts add, less the detections both hold (counted once),
    /// and the samples are re-drawn in proportion to each side's views.
    pub fn merge_store(&mut self, into: u32, from: u32) {
        let (a, b) = (into as usize, from as usize);
        let c = self.classes;
        let cap = self.samples_cap;
        // B's samples whose detection A holds too are moved to B's end and not counted again.
        let la = self.sample_len[a] as usize;
        let mut lb = self.sample_len[b] as usize;
        let mut j = 0;
        while j < lb {
            let det = self.sample_det[b * cap + j];
            if self.sample_det[a * cap..a * cap + la].contains(&det) {
                for k in 0..c {
                    self.sums[b * c + k] -= f64::from(self.samples[(b * cap + j) * c + k]);
                }
                self.observations[b] -= 1;
                lb -= 1;
                self.swap_samples(b, j, lb);
            } else {
                j += 1;
            }
        }
        for k in 0..c {
            self.sums[a * c + k] += self.sums[b * c + k];
        }
        let (na, nb) = (self.observations[a], self.observations[b]);
        self.observations[a] = na + nb;
        self.class_mask[a] |= self.class_mask[b];
        if la + lb <= cap {
            for j in 0..lb {
                self.copy_sample(b, j, a, la + j);
            }
            self.sample_len[a] = (la + lb) as u16;
        } else {
            // Keep from each side a share proportional to its observations: A keeps its first `keep_a` samples
            // (reservoir order is random) and B fills the rest.
            let share = (cap as u128 * u128::from(na) / u128::from((na + nb).max(1))) as usize;
            let keep_a = share.clamp(cap.saturating_sub(lb), la);
            for j in 0..cap - keep_a {
                self.copy_sample(b, j, a, keep_a + j);
            }
            self.sample_len[a] = cap as u16;
        }
        self.mark_dirty(into);
    }

    /// Copies the whole store of `from` onto the fresh record `to` (an object split: each part keeps the history).
    pub fn copy_store(&mut self, to: u32, from: u32) {
        let (t, f) = (to as usize, from as usize);
        let c = self.classes;
        for k in 0..c {
            self.sums[t * c + k] = self.sums[f * c + k];
        }
        self.observations[t] = self.observations[f];
        self.class_mask[t] = self.class_mask[f];
        let len = self.sample_len[f] as usize;
        for j in 0..len {
            self.copy_sample(f, j, t, j);
        }
        self.sample_len[t] = len as u16;
        self.mark_dirty(to);
    }

    fn copy_sample(&mut self, from: usize, j_from: usize, to: usize, j_to: usize) {
        let c = self.classes;
        let src = (from * self.samples_cap + j_from) * c;
        let dst = (to * self.samples_cap + j_to) * c;
        self.samples.copy_within(src..src + c, dst);
        self.sample_det[to * self.samples_cap + j_to] = self.sample_det[from * self.samples_cap + j_from];
    }

    fn swap_samples(&mut self, slot: usize, i: usize, j: usize) {
        let c = self.classes;
        let base = slot * self.samples_cap;
        for k in 0..c {
            self.samples.swap((base + i) * c + k, (base + j) * c + k);
        }
        self.sample_det.swap(base + i, base + j);
    }

    /// The stored class-score vectors of the slot, `classes` floats each, in storage order.
    pub fn samples_of(&self, slot: u32) -> &[f32] {
        let s = slot as usize;
        let base = s * self.samples_cap * self.classes;
        &self.samples[base..base + usize::from(self.sample_len[s]) * self.classes]
    }

    /// Mean normalised class-score vector (zeros before the first observation).
    pub fn mean(&self, slot: u32, out: &mut [f64]) {
        let s = slot as usize;
        let n = self.observations[s].max(1) as f64;
        for (o, sum) in out
            .iter_mut()
            .zip(&self.sums[s * self.classes..(s + 1) * self.classes])
        {
            *o = sum / n;
        }
    }

    /// Recomputes the cached scores of every dirty object; `dirty_list` still names them afterwards.
    pub fn refresh_scores(&mut self, mean: &mut [f64]) {
        for i in 0..self.dirty_list.len() {
            let slot = self.dirty_list[i];
            self.dirty[slot as usize] = false;
            if self.is_live(slot) {
                self.scores[slot as usize] = self.compute_scores(slot, mean);
            }
        }
    }

    /// Forgets the dirty list once the caller has used it.
    pub fn clear_dirty_list(&mut self) {
        self.dirty_list.clear();
    }

    /// Scores of one object from its store, by the paper's definitions.
    pub fn compute_scores(&self, slot: u32, mean: &mut [f64]) -> Scores {
        self.mean(slot, mean);
        let entropy = entropy(mean);
        let (mut cos_sum, mut euc_sum, mut pairs) = (0.0, 0.0, 0usize);
        let len = self.sample_len[slot as usize] as usize;
        for i in 0..len {
            for j in i + 1..len {
                let (a, b) = (self.sample(slot, i), self.sample(slot, j));
                cos_sum += cosine_distance(a, b);
                euc_sum += euclidean_distance(a, b);
                pairs += 1;
            }
        }
        let mean_pair = |sum: f64| if pairs == 0 { 0.0 } else { sum / pairs as f64 };
        Scores {
            entropy,
            cosine: mean_pair(cos_sum),
            euclidean: mean_pair(euc_sum),
            count: f64::from(self.class_mask[slot as usize].count_ones()),
        }
    }

    fn sample(&self, slot: u32, j: usize) -> &[f32] {
        let base = (slot as usize * self.samples_cap + j) * self.classes;
        &self.samples[base..base + self.classes]
    }
}

/// Entropy (natural log) of a probability vector; zero entries contribute nothing.
pub fn entropy(p: &[f64]) -> f64 {
    -p.iter().filter(|v| **v > 0.0).map(|v| v * v.ln()).sum::<f64>()
}

/// 1 - cos(a, b); 1 when either vector is zero.
pub fn cosine_distance(a: &[f32], b: &[f32]) -> f64 {
    let (mut dot, mut na, mut nb) = (0.0f64, 0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (f64::from(*x), f64::from(*y));
        dot += x * y;
        na += x * x;
        nb += y * y;
    }
    if na == 0.0 || nb == 0.0 {
        1.0
    } else {
        1.0 - dot / (na.sqrt() * nb.sqrt())
    }
}

/// Euclidean distance between two vectors.
pub fn euclidean_distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum::<f64>()
        .sqrt()
}
