//! Object instances over the voxels: 26-connected voxels of one class, kept by union (a new voxel joins, or merges,
//! its same-class neighbours' objects) and split (an object that lost voxels is flood-filled once).

use super::SemanticMap;
use crate::voxels::{BLOCK_VOXELS, EMPTY, NEIGHBOURS, NONE};

impl SemanticMap {
    pub(super) fn update_objects(&mut self, hard: usize) {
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
                self.objects.add_observation(o, self.det_seq, &self.vector, hard);
            }
        }
    }

    pub(super) fn split_affected(&mut self) {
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
    pub(super) fn column_of_voxel(&self, v: u32) -> Option<u32> {
        let key = self.voxels.voxel_key(v);
        let s = self.config.voxel_size_m;
        self.columns
            .column_of((f64::from(key[0]) + 0.5) * s, (f64::from(key[1]) + 0.5) * s)
    }

    /// Removes voxel v from its object's list; frees the object when it empties.
    pub(super) fn detach(&mut self, v: u32) {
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

    pub(super) fn clear_voxel(&mut self, v: u32) {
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
}
