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
    cost: Vec<u64>,
    start: CellIx,
}

impl DistanceField {
    /// The field from `start` (its cell, or the escape cell when the start is too close to an obstacle).
    pub fn new(planner: &Planner, start: Point2) -> Result<Self, PlanError> {
        let (start, _) = planner.start_cell(start)?;
        let g = *planner.geometry();
        let traversable = planner.traversable();
        let mut cost = vec![u64::MAX; g.len()];
        let mut heap = BinaryHeap::new();
        let s = g.index(start);
        cost[s] = 0;
        heap.push(Reverse((0u64, s)));
        let (w, h) = (g.width as i64, g.height as i64);
        let ok = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && traversable[(y * w + x) as usize];
        while let Some(Reverse((c, i))) = heap.pop() {
            if c > cost[i] {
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
                    if next < cost[j] {
                        cost[j] = next;
                        heap.push(Reverse((next, j)));
                    }
                }
            }
        }
        Ok(Self {
            geometry: g,
            cost,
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
        (c != u64::MAX).then(|| c as f64 / STRAIGHT as f64 * self.geometry.resolution_m)
    }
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
