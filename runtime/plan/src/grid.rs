//! The planner's input: a plain top-down grid of free / occupied / unknown cells in the map frame.

use crate::error::GridError;

/// The largest grid accepted: 4096 × 4096 cells (205 m square at 0.05 m).
pub const MAX_CELLS: usize = 4096 * 4096;

/// What is known about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cell {
    /// Seen and empty: the robot may drive here (subject to clearance).
    Free,
    /// Seen and blocked.
    Occupied,
    /// Never seen. The planner never treats it as free.
    Unknown,
}

/// A position in the map frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point2 {
    /// x in the map frame, metres.
    pub x_m: f64,
    /// y in the map frame, metres.
    pub y_m: f64,
}

impl Point2 {
    /// A point from its coordinates in metres.
    pub const fn new(x_m: f64, y_m: f64) -> Self {
        Self { x_m, y_m }
    }

    /// Euclidean distance in metres.
    pub fn distance_m(self, other: Self) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }

    pub(crate) fn is_finite(self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite()
    }
}

/// The robot's planar pose in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// x in the map frame, metres.
    pub x_m: f64,
    /// y in the map frame, metres.
    pub y_m: f64,
    /// Heading about +z from the map's +x axis, radians. The planner treats the robot as a disc, so paths
    /// do not depend on it; frontier selection breaks ties by it.
    pub yaw_rad: f64,
}

impl Pose2 {
    /// The position part.
    pub const fn position(self) -> Point2 {
        Point2::new(self.x_m, self.y_m)
    }
}

/// A cell index (column, row).
pub type CellIx = (usize, usize);

/// Size, resolution and placement of a grid; shared by the grid and everything derived from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridGeometry {
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Edge length of one square cell, metres.
    pub resolution_m: f64,
    /// Map-frame position of the corner of cell (0, 0) with the smallest x and y, metres.
    pub origin_m: Point2,
}

impl GridGeometry {
    /// Row-major index of a cell.
    pub fn index(&self, (ix, iy): CellIx) -> usize {
        iy * self.width + ix
    }

    /// Cell of a row-major index.
    pub fn cell_of_index(&self, index: usize) -> CellIx {
        (index % self.width, index / self.width)
    }

    /// The continuous cell coordinates of a map-frame point (cell (i, j) spans [i, i+1) × [j, j+1)).
    pub fn to_cell_coords(&self, p: Point2) -> [f64; 2] {
        [
            (p.x_m - self.origin_m.x_m) / self.resolution_m,
            (p.y_m - self.origin_m.y_m) / self.resolution_m,
        ]
    }

    /// The cell holding a map-frame point, or `None` outside the grid (or for a non-finite point).
    pub fn cell_at(&self, p: Point2) -> Option<CellIx> {
        let [u, v] = self.to_cell_coords(p);
        if !(u.is_finite() && v.is_finite()) || u < 0.0 || v < 0.0 {
            return None;
        }
        let (ix, iy) = (u.floor(), v.floor());
        // Both are non-negative and finite here; the comparison keeps the cast in range.
        if ix >= self.width as f64 || iy >= self.height as f64 {
            return None;
        }
        Some((ix as usize, iy as usize))
    }

    /// Map-frame centre of a cell.
    pub fn center_of(&self, (ix, iy): CellIx) -> Point2 {
        Point2::new(
            self.origin_m.x_m + (ix as f64 + 0.5) * self.resolution_m,
            self.origin_m.y_m + (iy as f64 + 0.5) * self.resolution_m,
        )
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the grid has no cells (never true for a validated grid).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether signed cell coordinates lie inside the grid.
    pub fn contains(&self, ix: i64, iy: i64) -> bool {
        ix >= 0 && iy >= 0 && (ix as u64) < self.width as u64 && (iy as u64) < self.height as u64
    }
}

/// A top-down grid: per cell free, occupied or unknown, row-major with row 0 at the smallest y.
#[derive(Debug, Clone)]
pub struct Grid {
    geometry: GridGeometry,
    cells: Vec<Cell>,
    /// A rectangle holding every cell that is not unknown (the smallest at construction; [`Grid::set`] only
    /// grows it); `None` while every cell is unknown.
    known: Option<CellRect>,
}

impl PartialEq for Grid {
    fn eq(&self, other: &Self) -> bool {
        self.geometry == other.geometry && self.cells == other.cells
    }
}

/// A half-open rectangle of cells: columns `x0..x1`, rows `y0..y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl CellRect {
    /// Grown by `margin` cells on every side, within a grid of `width` × `height`.
    pub fn grown(self, margin: usize, width: usize, height: usize) -> Self {
        Self {
            x0: self.x0.saturating_sub(margin),
            y0: self.y0.saturating_sub(margin),
            x1: (self.x1 + margin).min(width),
            y1: (self.y1 + margin).min(height),
        }
    }

    /// The smallest rectangle holding both.
    pub fn union(self, other: Self) -> Self {
        Self {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// Columns, rows.
    pub fn size(&self) -> (usize, usize) {
        (self.x1 - self.x0, self.y1 - self.y0)
    }
}

/// The smallest rectangle holding every cell of `cells` (row-major, `width` wide) that is not unknown.
fn known_bounds(cells: &[Cell], width: usize) -> Option<CellRect> {
    let mut known: Option<CellRect> = None;
    for (y, row) in cells.chunks_exact(width).enumerate() {
        let Some(first) = row.iter().position(|&c| c != Cell::Unknown) else {
            continue;
        };
        let last = row.iter().rposition(|&c| c != Cell::Unknown).unwrap_or(first);
        let row = CellRect {
            x0: first,
            y0: y,
            x1: last + 1,
            y1: y + 1,
        };
        known = Some(known.map_or(row, |r| r.union(row)));
    }
    known
}

impl Grid {
    /// A grid from its cells (row-major, `cells[iy * width + ix]`, row 0 at the smallest y).
    pub fn new(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin_m: Point2,
        cells: Vec<Cell>,
    ) -> Result<Self, GridError> {
        if width == 0 || height == 0 {
            return Err(GridError::Empty { width, height });
        }
        let expected = width
            .checked_mul(height)
            .filter(|&n| n <= MAX_CELLS)
            .ok_or(GridError::TooLarge {
                width,
                height,
                max_cells: MAX_CELLS,
            })?;
        if cells.len() != expected {
            return Err(GridError::CellCount {
                width,
                height,
                expected,
                got: cells.len(),
            });
        }
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::Resolution(resolution_m));
        }
        if !origin_m.is_finite() {
            return Err(GridError::Origin(origin_m.x_m, origin_m.y_m));
        }
        let known = known_bounds(&cells, width);
        Ok(Self {
            geometry: GridGeometry {
                width,
                height,
                resolution_m,
                origin_m,
            },
            cells,
            known,
        })
    }

    /// A grid with every cell set to `cell`.
    pub fn filled(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin_m: Point2,
        cell: Cell,
    ) -> Result<Self, GridError> {
        let n = width
            .checked_mul(height)
            .filter(|&n| n <= MAX_CELLS)
            .ok_or(GridError::TooLarge {
                width,
                height,
                max_cells: MAX_CELLS,
            })?;
        Self::new(width, height, resolution_m, origin_m, vec![cell; n])
    }

    /// A grid drawn as text: `.` free, `#` occupied, `?` unknown; the first line is the top row (largest
    /// y), as the map looks from above. Blank lines and surrounding whitespace are ignored.
    pub fn from_ascii(text: &str, resolution_m: f64, origin_m: Point2) -> Result<Self, GridError> {
        let rows: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        let width = rows.first().map_or(0, |r| r.chars().count());
        let height = rows.len();
        if width == 0 || height == 0 {
            return Err(GridError::Empty { width, height });
        }
        if width.saturating_mul(height) > MAX_CELLS {
            return Err(GridError::TooLarge {
                width,
                height,
                max_cells: MAX_CELLS,
            });
        }
        let mut cells = vec![Cell::Unknown; width * height];
        for (row, line) in rows.iter().enumerate() {
            let got = line.chars().count();
            if got != width {
                return Err(GridError::AsciiRagged {
                    row,
                    expected: width,
                    got,
                });
            }
            let iy = height - 1 - row;
            for (column, c) in line.chars().enumerate() {
                cells[iy * width + column] = match c {
                    '.' => Cell::Free,
                    '#' => Cell::Occupied,
                    '?' => Cell::Unknown,
                    found => return Err(GridError::AsciiCell { row, column, found }),
                };
            }
        }
        Self::new(width, height, resolution_m, origin_m, cells)
    }

    /// Size, resolution and placement.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// All cells, row-major.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// A rectangle holding every cell that is not unknown, `None` when all are: the planner's passes
    /// look only inside it (grown by what each pass needs), since everything outside is unknown, which
    /// is never traversable, a corner or a frontier.
    pub fn known_bounds(&self) -> Option<CellRect> {
        self.known
    }

    /// The cell at (ix, iy), `None` outside.
    pub fn get(&self, (ix, iy): CellIx) -> Option<Cell> {
        if ix < self.geometry.width && iy < self.geometry.height {
            self.cells.get(self.geometry.index((ix, iy))).copied()
        } else {
            None
        }
    }

    /// Sets the cell at (ix, iy); outside the grid nothing happens and `false` is returned.
    pub fn set(&mut self, (ix, iy): CellIx, cell: Cell) -> bool {
        if ix < self.geometry.width && iy < self.geometry.height {
            let i = self.geometry.index((ix, iy));
            self.cells[i] = cell;
            if cell != Cell::Unknown {
                let here = CellRect {
                    x0: ix,
                    y0: iy,
                    x1: ix + 1,
                    y1: iy + 1,
                };
                self.known = Some(self.known.map_or(here, |r| r.union(here)));
            }
            true
        } else {
            false
        }
    }

    /// The cell holding a map-frame point; cells outside the grid are [`Cell::Unknown`].
    pub fn cell_at_point(&self, p: Point2) -> Cell {
        self.geometry
            .cell_at(p)
            .and_then(|c| self.get(c))
            .unwrap_or(Cell::Unknown)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]
    use super::*;

    #[test]
    fn ascii_top_row_is_largest_y() {
        let g = Grid::from_ascii("#?\n..", 0.5, Point2::new(1.0, 2.0)).unwrap();
        assert_eq!(g.get((0, 1)), Some(Cell::Occupied));
        assert_eq!(g.get((1, 1)), Some(Cell::Unknown));
        assert_eq!(g.get((0, 0)), Some(Cell::Free));
        assert_eq!(g.geometry().cell_at(Point2::new(1.6, 2.9)), Some((1, 1)));
        assert_eq!(g.geometry().cell_at(Point2::new(0.9, 2.1)), None);
        assert_eq!(g.geometry().center_of((1, 0)), Point2::new(1.75, 2.25));
    }

    #[test]
    fn bad_grids_are_typed_errors() {
        let o = Point2::new(0.0, 0.0);
        assert!(matches!(
            Grid::new(0, 3, 0.1, o, vec![]),
            Err(GridError::Empty { .. })
        ));
        assert!(matches!(
            Grid::new(2, 2, 0.1, o, vec![Cell::Free; 3]),
            Err(GridError::CellCount {
                expected: 4,
                got: 3,
                ..
            })
        ));
        assert!(matches!(
            Grid::new(1, 1, f64::NAN, o, vec![Cell::Free]),
            Err(GridError::Resolution(_))
        ));
        assert!(matches!(
            Grid::filled(1 << 20, 1 << 20, 0.1, o, Cell::Free),
            Err(GridError::TooLarge { .. })
        ));
        assert!(matches!(
            Grid::from_ascii("..\n.", 0.1, o),
            Err(GridError::AsciiRagged { row: 1, .. })
        ));
        assert!(matches!(
            Grid::from_ascii(".x", 0.1, o),
            Err(GridError::AsciiCell { found: 'x', .. })
        ));
        assert!(matches!(
            Grid::from_ascii("", 0.1, o),
            Err(GridError::Empty { .. })
        ));
    }
}
