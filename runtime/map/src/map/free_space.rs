//! Free space from the whole depth image: floor cells free, the obstacle band occupied, one top-down ray per
//! sampled column; and the explored grid as planners read it.

use super::SemanticMap;
use crate::input::Frame;
use crate::lift::Lifter;
use crate::topdown::{FREE, OCCUPIED};

/// A read-only view of the explored grid (free / occupied / unknown cells), for planners.
#[derive(Debug, Clone, Copy)]
pub struct ExploredView<'a> {
    /// Cells per side.
    pub side: usize,
    /// Cell edge, metres.
    pub cell_m: f64,
    /// World x, y of the grid's min corner, metres.
    pub min_xy_m: [f64; 2],
    /// Row-major cell states (`CELL_UNKNOWN`, `CELL_FREE`, `CELL_OCCUPIED`), row = y index.
    pub state: &'a [u8],
}

impl ExploredView<'_> {
    /// The state of cell column `i`, row `j`; `None` outside the grid.
    pub fn get(&self, i: i64, j: i64) -> Option<u8> {
        let side = self.side as i64;
        ((0..side).contains(&i) && (0..side).contains(&j)).then(|| self.state[(j * side + i) as usize])
    }

    /// The state of the cell holding world point (x, y); `None` outside the grid.
    pub fn at_m(&self, x_m: f64, y_m: f64) -> Option<u8> {
        let i = ((x_m - self.min_xy_m[0]) / self.cell_m).floor();
        let j = ((y_m - self.min_xy_m[1]) / self.cell_m).floor();
        if i.is_finite() && j.is_finite() {
            self.get(i as i64, j as i64)
        } else {
            None
        }
    }
}

/// Explored-grid cell never seen.
pub const CELL_UNKNOWN: u8 = crate::topdown::UNKNOWN;
/// Explored-grid cell seen empty (floor).
pub const CELL_FREE: u8 = FREE;
/// Explored-grid cell seen blocked (points in the obstacle height band).
pub const CELL_OCCUPIED: u8 = OCCUPIED;

impl SemanticMap {
    pub(super) fn update_free_space(&mut self, frame: &Frame<'_>, lifter: &Lifter) {
        let d = &frame.depth;
        let e = &self.config.explored;
        let (cs, rs) = (e.column_stride_px as usize, e.row_stride_px as usize);
        let (zmin, zmax) = (e.obstacle_min_z_m, e.obstacle_max_z_m);
        let ncols = (d.width as usize).div_ceil(cs);
        self.ray_obstacle_m2.clear();
        self.ray_obstacle_m2.resize(ncols, f64::INFINITY);
        self.ray_floor_m2.clear();
        self.ray_floor_m2.resize(ncols, 0.0);
        let origin = lifter.origin();
        for v in (0..d.height).step_by(rs) {
            let base = lifter.row_base(v);
            let row = &d.depth[v as usize * d.width as usize..][..d.width as usize];
            for (ci, u) in (0..d.width).step_by(cs).enumerate() {
                let Some(p) = lifter.point(&base, u, row[u as usize]) else {
                    continue;
                };
                // Squared horizontal range: the column keeps its farthest floor and nearest obstacle, and the
                // square root (monotone and correctly rounded) is taken once per column below, giving the same
                // metres as a root per pixel would.
                let r2 = (p.x - origin.x).powi(2) + (p.y - origin.y).powi(2);
                if p.z < zmin {
                    if r2 > self.ray_floor_m2[ci] {
                        self.ray_floor_m2[ci] = r2;
                    }
                    if let Some(cell) = self.explored.cell_of(p.x, p.y) {
                        self.raise_cell(cell, FREE);
                    }
                } else if p.z <= zmax {
                    if r2 < self.ray_obstacle_m2[ci] {
                        self.ray_obstacle_m2[ci] = r2;
                    }
                    if let Some(cell) = self.explored.cell_of(p.x, p.y) {
                        self.raise_cell(cell, OCCUPIED);
                    }
                }
            }
        }
        // One top-down ray per sampled column, free up to the nearer of the first obstacle and the farthest floor.
        let step = self.explored.cell_m * 0.5;
        let vc = f64::from(d.height) * 0.5;
        for (ci, u) in (0..d.width).step_by(cs).enumerate() {
            let free_m = self.ray_floor_m2[ci].min(self.ray_obstacle_m2[ci]).sqrt();
            if free_m <= 0.0 {
                continue;
            }
            let ray = lifter.ray(f64::from(u), vc);
            let horiz = (ray.x * ray.x + ray.y * ray.y).sqrt();
            if horiz < 1e-6 {
                continue;
            }
            let (dx, dy) = (ray.x / horiz, ray.y / horiz);
            let steps = (free_m / step) as usize;
            for s in 0..steps {
                let r = s as f64 * step;
                if let Some(cell) = self.explored.cell_of(origin.x + dx * r, origin.y + dy * r) {
                    self.raise_cell(cell, FREE);
                }
            }
        }
    }

    #[inline]
    fn raise_cell(&mut self, cell: usize, state: u8) {
        if self.explored.raise(cell, state) {
            let side = self.explored.side;
            let (i, j) = (cell % side, cell / side);
            let x = self.explored.min_xy_m[0] + (i as f64 + 0.5) * self.explored.cell_m;
            let y = self.explored.min_xy_m[1] + (j as f64 + 0.5) * self.explored.cell_m;
            if let Some(col) = self.columns.column_of(x, y) {
                self.columns.explored[col as usize] = self.columns.explored[col as usize].saturating_add(1);
            }
        }
    }

    /// Explored area (free or occupied cells), m².
    pub fn explored_m2(&self) -> f64 {
        self.explored.known as f64 * self.explored.cell_m * self.explored.cell_m
    }

    /// The explored grid as planners read it.
    pub fn explored_view(&self) -> ExploredView<'_> {
        ExploredView {
            side: self.explored.side,
            cell_m: self.explored.cell_m,
            min_xy_m: self.explored.min_xy_m,
            state: &self.explored.state,
        }
    }
}
