//! Travel distance from the start to every reachable cell (8-connected Dijkstra over traversable cells,
//! no corner cutting); the frontier picker ranks clusters by it.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::error::PlanError;
use crate::grid::{CellIx, GridGeometry, Point2};
use crate::planner::Planner;

/// Cost of one straight step in the field's integer units.
const STRAIGHT: u64 = 10_000;
/// Cost of one diagonal step: ⌈√2 · 10 000⌉.
const DIAGONAL: u64 = 14_143;

/// Grid travel distance from one start cell.
#[derive(Debug, Clone)]
pub struct DistanceField {
    geometry: GridGeometry,
    /// Per cell, 1 + its cost ([`Growth`]'s encoding: 0 is not reached).
    cost: Vec<u64>,
    start: CellIx,
}

impl DistanceField {
    /// The field from `start` (its cell, or the escape cell when the start is too close to an obstacle).
    pub fn new(planner: &Planner, start: Point2) -> Result<Self, PlanError> {
        let (start, _) = planner.start_cell(start)?;
        let mut growth = Growth::new(planner, start);
        while growth.settle_next().is_some() {}
        Ok(Self {
            geometry: *planner.geometry(),
            cost: growth.cost,
            start,
        })
    }

    /// The cell the field was grown from.
    pub fn start_cell(&self) -> CellIx {
        self.start
    }

    /// Travel distance to a cell in metres, `None` when unreachable or outside.
    pub fn distance_m(&self, cell: CellIx) -> Option<f64> {
        if cell.0 >= self.geometry.width || cell.1 >= self.geometry.height {
            return None;
        }
        let c = self.cost[self.geometry.index(cell)];
        (c != 0).then(|| metres(c - 1, self.geometry.resolution_m))
    }
}

/// A Dijkstra from one traversable cell, grown one settled cell at a time, so a caller can stop it once
/// what it still wants lies farther than anything it could use (the frontier picker does).
pub(crate) struct Growth<'a> {
    geometry: GridGeometry,
    traversable: &'a [bool],
    /// Per cell, 1 + the best cost found so far, 0 while not reached: zeroed memory, so the pages of cells
    /// a short search never reaches are never touched (the window is a quarter of a million cells).
    cost: Vec<u64>,
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

impl<'a> Growth<'a> {
    /// The search from `start`, a traversable cell of `planner`'s grid.
    pub(crate) fn new(planner: &'a Planner, start: CellIx) -> Self {
        let geometry = *planner.geometry();
        let mut cost = vec![0u64; geometry.len()];
        let mut heap = BinaryHeap::new();
        let s = geometry.index(start);
        cost[s] = 1;
        heap.push(Reverse((0, s as u32)));
        Self {
            geometry,
            traversable: planner.traversable(),
            cost,
            heap,
        }
    }

    /// The next cell whose distance is final, with that distance in metres (cells come in order of
    /// distance); `None` once every reachable cell is settled.
    pub(crate) fn settle_next(&mut self) -> Option<(usize, f64)> {
        let g = self.geometry;
        let (w, h) = (g.width as i64, g.height as i64);
        let traversable = self.traversable;
        let ok = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && traversable[(y * w + x) as usize];
        while let Some(Reverse((c, i))) = self.heap.pop() {
            let i = i as usize;
            if c + 1 > self.cost[i] {
                continue;
            }
            let (x, y) = ((i % g.width) as i64, (i / g.width) as i64);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    if (dx, dy) == (0, 0) || !ok(x + dx, y + dy) {
                        continue;
                    }
                    let step = if dx != 0 && dy != 0 {
                        if !(ok(x + dx, y) && ok(x, y + dy)) {
                            continue;
                        }
                        DIAGONAL
                    } else {
                        STRAIGHT
                    };
                    let j = ((y + dy) * w + x + dx) as usize;
                    let next = c + step;
                    if self.cost[j] == 0 || next + 1 < self.cost[j] {
                        self.cost[j] = next + 1;
                        self.heap.push(Reverse((next, j as u32)));
                    }
                }
            }
            return Some((i, metres(c, g.resolution_m)));
        }
        None
    }
}

/// A cost in the field's integer units as metres.
fn metres(cost: u64, resolution_m: f64) -> f64 {
    cost as f64 / STRAIGHT as f64 * resolution_m
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]
    use super::*;
    use crate::grid::Grid;
    use crate::planner::PlannerConfig;

    #[test]
    fn distance_goes_around_a_wall() {
        let grid = Grid::from_ascii(
            "\
.......
.#####.
.......",
            1.0,
            Point2::new(0.0, 0.0),
        )
        .unwrap();
        let config = PlannerConfig {
            robot_radius_m: 0.0,
            ..PlannerConfig::default()
        };
        let planner = Planner::new(&grid, config).unwrap();
        let field = DistanceField::new(&planner, Point2::new(3.5, 0.5)).unwrap();
        // From (3,0) to (3,2) around the wall's end: no corner cutting past (1,1), so 3 cells to (0,0),
        // 2 up to (0,2), 3 across: 8 cells.
        assert!((field.distance_m((3, 2)).unwrap() - 8.0).abs() < 1e-9);
        assert_eq!(field.distance_m((1, 1)), None);
    }
}
