//! The planner of Look Around on the robot: given a top-down grid of free / occupied / unknown cells, the
//! robot's pose and a goal in the map frame, a collision-free path of waypoints in metres — or a typed error
//! saying why there is none. Also the two classical goal pickers the paper compares against: frontier
//! exploration (Yamauchi 1997) and random reachable goals.
//!
//! The pipeline (paper Sec. 3.1): obstacles and unknown space are inflated by the robot's radius; a
//! visibility graph has a node just outside every convex corner of the inflated obstacles and an edge
//! wherever the straight segment crosses only traversable cells (exact supercover traversal); the goal is
//! snapped to the closest reachable cell; A* finds the shortest node sequence; a small QP (clarabel)
//! smooths it inside boxes of traversable cells, falling back to the raw path when it cannot.
//!
//! Not for: transport, messages, the voxel map, following the path. The daemon converts the semantic
//! map's top-down grid into a [`Grid`] and the resulting [`Path`] into a message.
//!
//! Thread safety: a [`Planner`] is immutable after [`Planner::new`]; share it freely across threads.

mod error;
mod frontier;
mod geodesic;
mod graph;
mod grid;
mod inflate;
mod line;
mod planner;
mod random;
mod smooth;
pub mod synthetic;
mod visibility;

pub use error::{ConfigError, GridError, PlanError};
pub use frontier::{
    FrontierCluster, FrontierConfig, FrontierGoal, frontier_clusters, frontier_goal, frontier_goal_avoiding,
};
pub use geodesic::DistanceField;
pub use graph::{COST_UNITS_PER_M, WeightedGraph, edge_cost, heuristic_cost};
pub use grid::{Cell, CellIx, CellRect, Grid, GridGeometry, MAX_CELLS, Point2, Pose2};
pub use line::supercover;
pub use planner::{BuildStats, Path, Planner, PlannerConfig, RawPath, Search, polyline_length_m};
pub use random::{RandomConfig, RandomGoals};
pub use smooth::{Smoothing, SmoothingConfig};
