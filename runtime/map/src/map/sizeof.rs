//! Byte accounting of the map's allocations (see [`crate::bytes`]).

use super::SemanticMap;
use crate::bytes::HeapBytes;

impl SemanticMap {
    /// Bytes of everything but the voxel block pool (which is sized from what this leaves of the budget).
    pub(super) fn reserved_bytes_without_blocks(&self) -> usize {
        let Self {
            config: _,
            // Sized from what the rest leaves of the budget; added by `reserved_bytes`.
            voxels: _,
            objects,
            columns,
            explored,
            eroded,
            erode_row,
            keys,
            touched,
            changed,
            changed_old,
            pending,
            affected,
            tally,
            vector,
            mean,
            ray_obstacle_m2,
            ray_floor_m2,
            seq: _,
            det_seq: _,
            fill_stamp: _,
            agent: _,
            robot_m: _,
            informative: _,
            lift_overflow: _,
            stats: _,
            voxels_occupied: _,
        } = self;
        size_of::<Self>()
            + objects.reserved_bytes()
            + columns.reserved_bytes()
            + explored.reserved_bytes()
            + eroded.heap_bytes()
            + erode_row.heap_bytes()
            + keys.heap_bytes()
            + touched.heap_bytes()
            + changed.heap_bytes()
            + changed_old.heap_bytes()
            + pending.heap_bytes()
            + affected.heap_bytes()
            + tally.heap_bytes()
            + vector.heap_bytes()
            + mean.heap_bytes()
            + ray_obstacle_m2.heap_bytes()
            + ray_floor_m2.heap_bytes()
    }

    /// Bytes reserved by every allocation of the map (never more than the budget).
    pub fn reserved_bytes(&self) -> usize {
        self.reserved_bytes_without_blocks() + self.voxels.reserved_bytes()
    }
}
