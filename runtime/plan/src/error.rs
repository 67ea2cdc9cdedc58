//! The crate's typed errors: one for building a grid, one for asking it for a path or a goal.

use thiserror::Error;

/// Why a [`crate::Grid`] could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GridError {
    /// Width or height is zero.
    #[error("grid is empty: width {width} × height {height} cells; both must be at least 1")]
    Empty {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
    },
    /// More cells than [`crate::grid::MAX_CELLS`].
    #[error("grid of {width} × {height} cells exceeds the limit of {max_cells} cells")]
    TooLarge {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
        /// The limit.
        max_cells: usize,
    },
    /// The cell vector does not hold `width * height` cells.
    #[error("grid has {got} cells but width {width} × height {height} needs {expected}")]
    CellCount {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
        /// `width * height`.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// The resolution is not a finite positive number of metres.
    #[error("grid resolution_m is {0}; expected a finite number > 0")]
    Resolution(f64),
    /// The origin is not finite.
    #[error("grid origin_m is ({0}, {1}); expected finite coordinates")]
    Origin(f64, f64),
    /// A character of an ASCII grid is not one of `.`, `#`, `?`.
    #[error(
        "ascii grid: row {row}, column {column} holds {found:?}; expected '.' (free), '#' (occupied) or '?' (unknown)"
    )]
    AsciiCell {
        /// Row from the top of the text (0-based).
        row: usize,
        /// Column (0-based).
        column: usize,
        /// The offending character.
        found: char,
    },
    /// Rows of an ASCII grid differ in length.
    #[error("ascii grid: row {row} has {got} columns, the first row has {expected}")]
    AsciiRagged {
        /// Row from the top of the text (0-based).
        row: usize,
        /// The first row's length.
        expected: usize,
        /// This row's length.
        got: usize,
    },
}

/// Why no path or goal could be produced.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlanError {
    /// A coordinate or a configuration value is not a finite number.
    #[error("{what} is not finite: ({x}, {y})")]
    NotFinite {
        /// Which input.
        what: &'static str,
        /// Its x (or the value).
        x: f64,
        /// Its y (or the value again).
        y: f64,
    },
    /// The start position lies outside the grid.
    #[error("start ({x_m:.3}, {y_m:.3}) m lies outside the grid")]
    StartOutsideGrid {
        /// Start x in the map frame.
        x_m: f64,
        /// Start y in the map frame.
        y_m: f64,
    },
    /// The start cell is occupied or unknown.
    #[error("start ({x_m:.3}, {y_m:.3}) m is in cell ({ix}, {iy}), which is not free")]
    StartNotFree {
        /// Start x in the map frame.
        x_m: f64,
        /// Start y in the map frame.
        y_m: f64,
        /// Cell column.
        ix: usize,
        /// Cell row.
        iy: usize,
    },
    /// The start cell is free but closer to an obstacle than the robot's radius, and no cell with clearance
    /// lies within `start_escape_m` along a free straight line.
    #[error(
        "start ({x_m:.3}, {y_m:.3}) m is within the robot's radius of an obstacle and no cell with clearance lies within {escape_m} m"
    )]
    StartInCollision {
        /// Start x in the map frame.
        x_m: f64,
        /// Start y in the map frame.
        y_m: f64,
        /// The search radius used.
        escape_m: f64,
    },
    /// The closest reachable cell to the goal is farther than `max_goal_snap_m`.
    #[error(
        "goal ({x_m:.3}, {y_m:.3}) m is unreachable: the closest reachable cell is {snap_m:.3} m away, more than max_goal_snap_m = {max_m} m"
    )]
    GoalUnreachable {
        /// Goal x in the map frame.
        x_m: f64,
        /// Goal y in the map frame.
        y_m: f64,
        /// Distance to the closest reachable cell.
        snap_m: f64,
        /// The configured limit.
        max_m: f64,
    },
    /// The goal lies in the start's component yet no path was found: a bug, reported rather than hidden.
    #[error("no path to ({x_m:.3}, {y_m:.3}) m although it is in the start's component (a planner bug)")]
    NoPath {
        /// Goal x in the map frame.
        x_m: f64,
        /// Goal y in the map frame.
        y_m: f64,
    },
    /// No frontier cluster of at least the minimum size is reachable.
    #[error("no reachable frontier: {clusters} clusters of at least {min_cells} cells, none reachable")]
    NoFrontier {
        /// Clusters found that were big enough.
        clusters: usize,
        /// The configured minimum size.
        min_cells: usize,
    },
}

/// A configuration value out of range.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("config {field} = {value}: expected {expected}")]
pub struct ConfigError {
    /// The offending key, as in the TOML file.
    pub field: &'static str,
    /// The value given.
    pub value: String,
    /// What is allowed.
    pub expected: &'static str,
}
