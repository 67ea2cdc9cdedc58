//! World-fixed top-down grids: object columns (for H and Semantic Curiosity) and explored cells (for M and
//! coverage). Both cover a fixed square allocated once; whatever falls outside is ignored and counted.

use crate::bytes::HeapBytes;
use crate::lift::{floor_i32_in_range, floor_i64};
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

/// `floor((x - min) / cell)`, exactly as the division gives it, from the product with `inv` = 1 / `cell`: the
/// map asks this for every lifted key and every step of every free-space ray, and a division costs several
/// products. The product and the quotient differ by at most ~3.3e-16 of their size, so below 1e9 cells their
/// floors can differ only within 1e-6 of an integer; there (and for anything non-finite or farther) the
/// division decides. Equal to the division's floor for every input (test).
#[inline]
pub fn cell_index(x: f64, min: f64, cell: f64, inv: f64) -> i64 {
    let d = x - min;
    let q = d * inv;
    if q.abs() < 1e9 {
        let f = floor_i32_in_range(q);
        let frac = q - f64::from(f);
        if (1e-6..=1.0 - 1e-6).contains(&frac) {
            return i64::from(f);
        }
    }
    floor_i64(d / cell)
}

/// Top-down columns at the policy's resolution: which objects have voxels in each, and the cached H.
#[derive(Debug)]
pub struct ColumnGrid {
    /// Columns per side.
    pub side: usize,
    /// Column edge, metres.
    pub cell_m: f64,
    /// World x, y of the grid's min corner, metres.
    pub min_xy_m: [f64; 2],
    /// `1 / cell_m`, for [`cell_index`].
    inv_cell: f64,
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
            inv_cell: 1.0 / cell_m,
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
            inv_cell: _,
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
        let i = cell_index(x_m, self.min_xy_m[0], self.cell_m, self.inv_cell);
        let j = cell_index(y_m, self.min_xy_m[1], self.cell_m, self.inv_cell);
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
    /// `1 / cell_m`, for [`cell_index`].
    inv_cell: f64,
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
            inv_cell: 1.0 / cell_m,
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
            inv_cell: _,
            state,
            known: _,
        } = self;
        state.heap_bytes()
    }

    /// Cell index of world point (x, y), if inside.
    #[inline]
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<usize> {
        let i = cell_index(x_m, self.min_xy_m[0], self.cell_m, self.inv_cell);
        let j = cell_index(y_m, self.min_xy_m[1], self.cell_m, self.inv_cell);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_index_equals_the_division() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut unit = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for cell in [0.05, 0.1, 0.2, 0.3, 1.0 / 3.0, 0.07, 25.6 / 128.0] {
            let inv = 1.0 / cell;
            for min in [-12.8, (-12.8f64).next_down(), 0.0, -1000.3] {
                // Exactly on cell edges as the product and the sum round them, next to them, and anywhere.
                for k in -3000i32..3000 {
                    let edge = min + f64::from(k) * cell;
                    for x in [edge, edge.next_up(), edge.next_down(), edge + 1e-9, edge - 1e-9] {
                        assert_eq!(
                            cell_index(x, min, cell, inv),
                            floor_i64((x - min) / cell),
                            "{x} {min} {cell}"
                        );
                    }
                }
                for _ in 0..20_000 {
                    let x = min + (unit() - 0.3) * 400.0;
                    assert_eq!(
                        cell_index(x, min, cell, inv),
                        floor_i64((x - min) / cell),
                        "{x} {min} {cell}"
                    );
                }
            }
        }
        for x in [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            5e7,
            -5e7,
        ] {
            assert_eq!(
                cell_index(x, -12.8, 0.05, 20.0),
                floor_i64((x + 12.8) / 0.05),
                "{x}"
            );
        }
    }
}
