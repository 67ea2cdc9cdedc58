//! World-fixed top-down grids: object columns (for H and Semantic Curiosity) and explored cells (for M and
//! coverage). Both cover a fixed square allocated once; whatever falls outside is ignored and counted.

use crate::bytes::HeapBytes;
use crate::lift::floor_i64;
use crate::voxels::NONE;

/// Explored cell states.
pub const UNKNOWN: u8 = 0;
/// Seen free (floor below the obstacle band, or between the camera and the first obstacle).
pub const FREE: u8 = 1;
/// Something in the obstacle height band.
pub const OCCUPIED: u8 = 2;

/// Bytes per top-down column besides its object entries: entry count 1, class mask 4, explored count 2, H 4,
/// dirty flag 1, dirty list 4.
pub const COLUMN_FIXED_BYTES: usize = 1 + 4 + 2 + 4 + 1 + 4;
/// Bytes per object entry of a column (object slot u32 + voxel count u32).
pub const COLUMN_ENTRY_BYTES: usize = 8;

/// Top-down columns at the policy's resolution: which objects have voxels in each, and the cached H.
#[derive(Debug)]
pub struct ColumnGrid {
    /// Columns per side.
    pub side: usize,
    /// Column edge, metres.
    pub cell_m: f64,
    /// World x, y of the grid's min corner, metres.
    pub min_xy_m: [f64; 2],
    per: usize,
    entry_object: Vec<u32>,
    entry_voxels: Vec<u32>,
    entries: Vec<u8>,
    /// Bit c set when a point of hard class c was projected into the column.
    pub class_mask: Vec<u32>,
    /// Explored cells inside the column.
    pub explored: Vec<u16>,
    /// Raw H: sum of the scores of the objects with voxels in the column.
    pub h: Vec<f32>,
    dirty: Vec<bool>,
    dirty_list: Vec<u32>,
    /// Columns to which more than one class has been projected.
    pub multi_class: u64,
    /// Object entries that did not fit in their column.
    pub overflow: u64,
}

impl ColumnGrid {
    /// A `side`×`side` grid of `cell_m` columns centred on `centre_xy_m`, `per` object entries each.
    pub fn new(side: usize, cell_m: f64, centre_xy_m: [f64; 2], per: usize) -> Self {
        let n = side * side;
        let half = side as f64 * cell_m / 2.0;
        Self {
            side,
            cell_m,
            min_xy_m: [centre_xy_m[0] - half, centre_xy_m[1] - half],
            per,
            entry_object: vec![NONE; n * per],
            entry_voxels: vec![0; n * per],
            entries: vec![0; n],
            class_mask: vec![0; n],
            explored: vec![0; n],
            h: vec![0.0; n],
            dirty: vec![false; n],
            dirty_list: Vec::with_capacity(n),
            multi_class: 0,
            overflow: 0,
        }
    }

    /// Bytes reserved.
    pub fn reserved_bytes(&self) -> usize {
        let Self {
            side: _,
            cell_m: _,
            min_xy_m: _,
            per: _,
            entry_object,
            entry_voxels,
            entries,
            class_mask,
            explored,
            h,
            dirty,
            dirty_list,
            multi_class: _,
            overflow: _,
        } = self;
        entry_object.heap_bytes()
            + entry_voxels.heap_bytes()
            + entries.heap_bytes()
            + class_mask.heap_bytes()
            + explored.heap_bytes()
            + h.heap_bytes()
            + dirty.heap_bytes()
            + dirty_list.heap_bytes()
    }

    /// Column holding world point (x, y), if inside the grid.
    #[inline]
    pub fn column_of(&self, x_m: f64, y_m: f64) -> Option<u32> {
        let i = floor_i64((x_m - self.min_xy_m[0]) / self.cell_m);
        let j = floor_i64((y_m - self.min_xy_m[1]) / self.cell_m);
        let side = self.side as i64;
        (i >= 0 && j >= 0 && i < side && j < side).then(|| (j * side + i) as u32)
    }

    /// Flags a column for recomputing its H.
    #[inline]
    pub fn mark_dirty(&mut self, col: u32) {
        if !self.dirty[col as usize] {
            self.dirty[col as usize] = true;
            self.dirty_list.push(col);
        }
    }

    /// One more voxel of `object` in `col`.
    pub fn add(&mut self, col: u32, object: u32) {
        let c = col as usize;
        let base = c * self.per;
        let n = self.entries[c] as usize;
        if let Some(k) = (0..n).find(|k| self.entry_object[base + k] == object) {
            self.entry_voxels[base + k] += 1;
            return;
        }
        if n == self.per {
            self.overflow += 1;
            return;
        }
        self.entry_object[base + n] = object;
        self.entry_voxels[base + n] = 1;
        self.entries[c] += 1;
        self.mark_dirty(col);
    }

    /// One voxel of `object` fewer in `col`.
    pub fn remove(&mut self, col: u32, object: u32) {
        let c = col as usize;
        let base = c * self.per;
        let n = self.entries[c] as usize;
        let Some(k) = (0..n).find(|k| self.entry_object[base + k] == object) else {
            // The entry overflowed when added; nothing is stored for it.
            return;
        };
        self.entry_voxels[base + k] -= 1;
        if self.entry_voxels[base + k] == 0 {
            self.entry_object[base + k] = self.entry_object[base + n - 1];
            self.entry_voxels[base + k] = self.entry_voxels[base + n - 1];
            self.entries[c] -= 1;
            self.mark_dirty(col);
        }
    }

    /// Records that a point of hard class `class` was projected into `col`.
    #[inline]
    pub fn project_class(&mut self, col: u32, class: usize) {
        let m = &mut self.class_mask[col as usize];
        let before = m.count_ones();
        *m |= 1 << class;
        if before == 1 && m.count_ones() == 2 {
            self.multi_class += 1;
        }
    }

    /// Objects stored in a column.
    pub fn objects(&self, col: u32) -> &[u32] {
        let base = col as usize * self.per;
        &self.entry_object[base..base + self.entries[col as usize] as usize]
    }

    /// Recomputes H of every dirty column from the objects' current scores.
    pub fn refresh(&mut self, score_of: impl Fn(u32) -> f64) {
        for i in 0..self.dirty_list.len() {
            let col = self.dirty_list[i];
            self.dirty[col as usize] = false;
            let h: f64 = self.objects(col).iter().map(|o| score_of(*o)).sum();
            self.h[col as usize] = h as f32;
        }
        self.dirty_list.clear();
    }
}

/// Free / occupied / unknown cells over the same square as the columns, at a finer resolution.
#[derive(Debug)]
pub struct ExploredGrid {
    /// Cells per side.
    pub side: usize,
    /// Cell edge, metres.
    pub cell_m: f64,
    /// World x, y of the min corner, metres.
    pub min_xy_m: [f64; 2],
    /// Cell states.
    pub state: Vec<u8>,
    /// Cells that are FREE or OCCUPIED.
    pub known: u64,
}

impl ExploredGrid {
    /// A `side`×`side` grid of `cell_m` cells with min corner `min_xy_m`.
    pub fn new(side: usize, cell_m: f64, min_xy_m: [f64; 2]) -> Self {
        Self {
            side,
            cell_m,
            min_xy_m,
            state: vec![UNKNOWN; side * side],
            known: 0,
        }
    }

    /// Bytes reserved.
    pub fn reserved_bytes(&self) -> usize {
        let Self {
            side: _,
            cell_m: _,
            min_xy_m: _,
            state,
            known: _,
        } = self;
        state.heap_bytes()
    }

    /// Cell index of world point (x, y), if inside.
    #[inline]
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<usize> {
        let i = floor_i64((x_m - self.min_xy_m[0]) / self.cell_m);
        let j = floor_i64((y_m - self.min_xy_m[1]) / self.cell_m);
        let side = self.side as i64;
        (i >= 0 && j >= 0 && i < side && j < side).then(|| (j * side + i) as usize)
    }

    /// Raises a cell to `state` (UNKNOWN < FREE < OCCUPIED; never lowers). Returns true if it was unknown.
    #[inline]
    pub fn raise(&mut self, cell: usize, state: u8) -> bool {
        let s = &mut self.state[cell];
        let was_unknown = *s == UNKNOWN;
        if state > *s {
            *s = state;
        }
        if was_unknown {
            self.known += 1;
        }
        was_unknown
    }
}
