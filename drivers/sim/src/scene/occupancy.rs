//! The top-down occupancy grid of a scene's footprints, and the searches on it that generation and
//! the scripted tours need: reachability (furniture is undone if it would cut a room off), a
//! breadth-first shortest path, free segments and the nearest free cell.
//!
//! This is ground truth the simulator owns, not the robot's planner: the driver knows nothing of
//! `lookaround_plan` (drivers stand in for hardware; planning is the daemon's), so the few searches
//! it needs for itself live here.

use crate::geometry::Footprint;

use super::elements::Room;

/// A top-down occupancy grid: a cell is occupied when any wall or furniture footprint covers its centre,
/// or (when grown by a radius, as [`Scene::occupancy`](super::Scene::occupancy) does) lies within that
/// radius of one.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// World position of the corner of cell (0, 0) (m).
    pub origin_m: [f64; 2],
    /// Cell size (m).
    pub resolution_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Row-major (y then x) occupancy.
    pub occupied: Vec<bool>,
}

impl OccupancyGrid {
    /// The grid over `bounds_m` (plus a 0.5 m margin) at `resolution_m` (at least 0.01), every
    /// footprint grown by `radius_m` (at least 0).
    pub(super) fn of_footprints<'a>(
        bounds_m: [f64; 4],
        resolution_m: f64,
        radius_m: f64,
        footprints: impl Iterator<Item = &'a Footprint>,
    ) -> Self {
        let mut grid = Self::empty(bounds_m, resolution_m.max(0.01));
        for f in footprints {
            grid.mark(f, radius_m.max(0.0));
        }
        grid
    }

    fn empty(bounds_m: [f64; 4], resolution_m: f64) -> Self {
        let margin = 0.5;
        let origin_m = [bounds_m[0] - margin, bounds_m[1] - margin];
        let width = ((bounds_m[2] - bounds_m[0] + 2.0 * margin) / resolution_m).ceil() as usize;
        let height = ((bounds_m[3] - bounds_m[1] + 2.0 * margin) / resolution_m).ceil() as usize;
        Self {
            origin_m,
            resolution_m,
            width,
            height,
            occupied: vec![false; width * height],
        }
    }

    /// Cell containing world point `p`, if inside the grid.
    #[must_use]
    pub fn cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let ix = ((p[0] - self.origin_m[0]) / self.resolution_m).floor();
        let iy = ((p[1] - self.origin_m[1]) / self.resolution_m).floor();
        if ix < 0.0 || iy < 0.0 || ix >= self.width as f64 || iy >= self.height as f64 {
            return None;
        }
        Some((ix as usize, iy as usize))
    }

    /// World centre of cell `(ix, iy)`.
    #[must_use]
    pub fn center(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (ix as f64 + 0.5) * self.resolution_m,
            self.origin_m[1] + (iy as f64 + 0.5) * self.resolution_m,
        ]
    }

    /// Whether cell `(ix, iy)` is occupied (outside the grid counts as occupied).
    #[must_use]
    pub fn is_occupied(&self, ix: usize, iy: usize) -> bool {
        ix >= self.width || iy >= self.height || self.occupied[iy * self.width + ix]
    }

    /// Marks every cell whose centre lies within `radius_m` of `footprint`.
    pub(super) fn mark(&mut self, footprint: &Footprint, radius_m: f64) {
        let bb = footprint.aabb();
        let lo = self.cell_clamped([bb[0] - radius_m, bb[1] - radius_m]);
        let hi = self.cell_clamped([bb[2] + radius_m, bb[3] + radius_m]);
        for iy in lo.1..=hi.1 {
            for ix in lo.0..=hi.0 {
                if footprint.distance(self.center(ix, iy)) <= radius_m {
                    self.occupied[iy * self.width + ix] = true;
                }
            }
        }
    }

    fn cell_clamped(&self, p: [f64; 2]) -> (usize, usize) {
        let ix = ((p[0] - self.origin_m[0]) / self.resolution_m)
            .floor()
            .clamp(0.0, (self.width - 1) as f64);
        let iy = ((p[1] - self.origin_m[1]) / self.resolution_m)
            .floor()
            .clamp(0.0, (self.height - 1) as f64);
        (ix as usize, iy as usize)
    }

    /// Cells reachable from `start` through free cells (4-connected); `None` when `start` is
    /// outside or occupied.
    #[must_use]
    pub fn reachable_from(&self, start: [f64; 2]) -> Option<Vec<bool>> {
        let (sx, sy) = self.cell(start)?;
        if self.is_occupied(sx, sy) {
            return None;
        }
        let mut seen = vec![false; self.width * self.height];
        let mut stack = vec![(sx, sy)];
        seen[sy * self.width + sx] = true;
        while let Some((x, y)) = stack.pop() {
            let mut visit = |nx: usize, ny: usize| {
                if nx < self.width && ny < self.height {
                    let i = ny * self.width + nx;
                    if !seen[i] && !self.occupied[i] {
                        seen[i] = true;
                        stack.push((nx, ny));
                    }
                }
            };
            visit(x + 1, y);
            visit(x.wrapping_sub(1), y);
            visit(x, y + 1);
            visit(x, y.wrapping_sub(1));
        }
        Some(seen)
    }

    /// A shortest 8-connected path of free cells from `from` to `to` (breadth first), returned as
    /// world points every `spacing_cells` cells plus the goal; `None` when either end is occupied
    /// or the goal cannot be reached.
    #[must_use]
    pub fn shortest_path(&self, from: [f64; 2], to: [f64; 2], spacing_cells: usize) -> Option<Vec<[f64; 2]>> {
        let (sx, sy) = self.cell(from)?;
        let (gx, gy) = self.cell(to)?;
        if self.is_occupied(sx, sy) || self.is_occupied(gx, gy) {
            return None;
        }
        let idx = |x: usize, y: usize| y * self.width + x;
        let mut parent = vec![usize::MAX; self.width * self.height];
        let mut queue = std::collections::VecDeque::new();
        parent[idx(sx, sy)] = idx(sx, sy);
        queue.push_back((sx, sy));
        while let Some((x, y)) = queue.pop_front() {
            if (x, y) == (gx, gy) {
                break;
            }
            for (dx, dy) in [
                (1i64, 0i64),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let nx = x as i64 + dx;
                let ny = y as i64 + dy;
                if nx < 0 || ny < 0 || nx >= self.width as i64 || ny >= self.height as i64 {
                    continue;
                }
                let (nx, ny) = (nx as usize, ny as usize);
                // No corner cutting: a diagonal move needs both side cells free.
                if self.is_occupied(nx, ny)
                    || self.is_occupied(nx, y)
                    || self.is_occupied(x, ny)
                    || parent[idx(nx, ny)] != usize::MAX
                {
                    continue;
                }
                parent[idx(nx, ny)] = idx(x, y);
                queue.push_back((nx, ny));
            }
        }
        if parent[idx(gx, gy)] == usize::MAX {
            return None;
        }
        let mut cells = vec![idx(gx, gy)];
        while let Some(&c) = cells.last() {
            let p = parent[c];
            if p == c {
                break;
            }
            cells.push(p);
        }
        cells.reverse();
        // Keep a waypoint at most `spacing_cells` along, earlier if the straight segment to it
        // would leave free cells (so following the segments never cuts a corner).
        let at = |c: usize| self.center(c % self.width, c / self.width);
        let step = spacing_cells.max(1);
        let mut out = Vec::new();
        let mut i = 0;
        while i + 1 < cells.len() {
            let mut j = (i + step).min(cells.len() - 1);
            while j > i + 1 && !self.segment_free(at(cells[i]), at(cells[j])) {
                j -= 1;
            }
            out.push(at(cells[j]));
            i = j;
        }
        out.push(to);
        Some(out)
    }

    /// Whether every cell along the segment `a`–`b` (sampled at a quarter cell) is free.
    #[must_use]
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / (self.resolution_m * 0.25)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let f = k as f64 / n as f64;
            let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
            self.cell(p).is_some_and(|(x, y)| !self.is_occupied(x, y))
        })
    }

    /// The free cell nearest to `p` within `max_m` (centre of the cell), if any.
    #[must_use]
    pub fn nearest_free(&self, p: [f64; 2], max_m: f64) -> Option<[f64; 2]> {
        let r = (max_m / self.resolution_m).ceil() as i64;
        let (cx, cy) = self.cell_clamped(p);
        let mut best: Option<(f64, [f64; 2])> = None;
        for dy in -r..=r {
            for dx in -r..=r {
                let x = cx as i64 + dx;
                let y = cy as i64 + dy;
                if x < 0
                    || y < 0
                    || x >= self.width as i64
                    || y >= self.height as i64
                    || self.is_occupied(x as usize, y as usize)
                {
                    continue;
                }
                let c = self.center(x as usize, y as usize);
                let d = (c[0] - p[0]).hypot(c[1] - p[1]);
                if d <= max_m && best.is_none_or(|b| d < b.0) {
                    best = Some((d, c));
                }
            }
        }
        best.map(|b| b.1)
    }
}

/// For each room, whether some reached cell's centre lies in it.
#[must_use]
pub fn rooms_reached(grid: &OccupancyGrid, seen: &[bool], rooms: &[Room]) -> Vec<bool> {
    let mut out = vec![false; rooms.len()];
    for iy in 0..grid.height {
        for ix in 0..grid.width {
            if seen[iy * grid.width + ix] {
                let c = grid.center(ix, iy);
                for (k, r) in rooms.iter().enumerate() {
                    if !out[k] && r.contains(c) {
                        out[k] = true;
                    }
                }
            }
        }
    }
    out
}
