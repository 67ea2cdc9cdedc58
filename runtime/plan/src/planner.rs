//! The planner: inflate, label components, build the visibility graph once per grid; then per query snap
//! the goal, search with A*, and smooth with the QP.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, PlanError};
use crate::graph::{edge_cost, heuristic_cost};
use crate::grid::{Cell, CellIx, CellRect, Grid, GridGeometry, Point2, Pose2};
use crate::inflate::{inflate, label_components};
use crate::line::supercover;
use crate::smooth::{Smoothing, SmoothingConfig, smooth};
use crate::visibility::{NodeRules, VisibilityGraph, centre, segment_clear};

/// How paths are planned. Every field has a default; unknown keys are rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Radius of the disc holding the robot's footprint, m, >= 0. Every point of a path keeps this distance
    /// from occupied and unknown cells (except the segment escaping from a start too close to one).
    pub robot_radius_m: f64,
    /// Extra distance beyond robot_radius_m at which corner nodes are placed, m, >= 0.
    pub corner_offset_m: f64,
    /// Corner nodes closer than this are merged into one, m, >= 0.
    pub node_merge_m: f64,
    /// Most graph nodes, 1..=20000; above it the merge distance doubles until the count fits (this bounds
    /// the quadratic edge build).
    pub max_nodes: usize,
    /// From a free start too close to an obstacle, the path first goes to the nearest cell with clearance
    /// within this distance along a free straight line, m, >= 0.
    pub start_escape_m: f64,
    /// A goal farther than this from the closest reachable cell is an error instead of being snapped,
    /// m, >= 0; inf always snaps (the paper's rule: the closest reachable position).
    pub max_goal_snap_m: f64,
    /// Smoothing of the planned path by a small QP.
    pub smoothing: SmoothingConfig,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.18,
            corner_offset_m: 0.02,
            node_merge_m: 0.15,
            max_nodes: 1500,
            start_escape_m: 0.3,
            max_goal_snap_m: f64::INFINITY,
            smoothing: SmoothingConfig::default(),
        }
    }
}

impl PlannerConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let non_negative = |field, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value: v.to_string(),
                    expected: "a finite number >= 0",
                })
            }
        };
        non_negative("robot_radius_m", self.robot_radius_m)?;
        non_negative("corner_offset_m", self.corner_offset_m)?;
        non_negative("node_merge_m", self.node_merge_m)?;
        non_negative("start_escape_m", self.start_escape_m)?;
        if self.max_goal_snap_m.is_nan() || self.max_goal_snap_m < 0.0 {
            return Err(ConfigError {
                field: "max_goal_snap_m",
                value: self.max_goal_snap_m.to_string(),
                expected: "a number >= 0 or inf",
            });
        }
        if !(1..=20_000).contains(&self.max_nodes) {
            return Err(ConfigError {
                field: "max_nodes",
                value: self.max_nodes.to_string(),
                expected: "an integer in 1..=20000",
            });
        }
        self.smoothing.validate()
    }
}

/// What the graph build found and how long each part took.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BuildStats {
    /// Convex corners of the non-free space that yielded a node position (before merging).
    pub corners: usize,
    /// Graph nodes after merging.
    pub nodes: usize,
    /// Corner-to-corner edges.
    pub edges: usize,
    /// Traversable cells.
    pub traversable_cells: usize,
    /// Time to inflate obstacles.
    pub inflate: Duration,
    /// Time to label connected components.
    pub components: Duration,
    /// Time to place nodes and test edges.
    pub graph: Duration,
}

/// How the raw path was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// Start and goal see each other: a single segment.
    Direct,
    /// A* over the visibility graph.
    VisibilityGraph {
        /// Graph nodes expanded into the path (corner nodes only).
        corner_nodes: usize,
    },
    /// The visibility graph had no path although the goal is in the start's component (possible after
    /// node merging in cluttered space): 8-connected grid A*, then shortcut by line of sight.
    GridFallback,
}

/// The result of the search, before smoothing.
#[derive(Debug, Clone, PartialEq)]
pub struct RawPath {
    /// Waypoints from the start to the (snapped) goal, map frame.
    pub waypoints: Vec<Point2>,
    /// How it was found.
    pub search: Search,
    /// The goal as asked.
    pub requested_goal: Point2,
    /// The goal used: `requested_goal` if it was reachable, else the centre of the closest reachable cell.
    pub goal: Point2,
    /// Distance from `requested_goal` to `goal`, metres (0 when not snapped).
    pub goal_snap_m: f64,
    /// Whether the start was too close to an obstacle and the path first escapes to a cell with clearance.
    pub start_escaped: bool,
    /// Path length, metres.
    pub length_m: f64,
}

/// A planned path.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Waypoints to follow, map frame: the smoothed points, or the raw ones if smoothing was not used.
    pub waypoints: Vec<Point2>,
    /// Length of `waypoints`, metres.
    pub length_m: f64,
    /// Which path `waypoints` is.
    pub smoothing: Smoothing,
    /// The search result it came from.
    pub raw: RawPath,
}

/// Length of a polyline, metres.
pub fn polyline_length_m(points: &[Point2]) -> f64 {
    points.windows(2).map(|w| w[0].distance_m(w[1])).sum()
}

/// A planner for one grid snapshot: cheap to query many times, rebuilt when the map changes.
#[derive(Debug, Clone)]
pub struct Planner {
    config: PlannerConfig,
    geometry: GridGeometry,
    free: Vec<bool>,
    traversable: Vec<bool>,
    labels: Vec<u32>,
    /// The grid's [`Grid::known_bounds`] (empty when none): every traversable cell lies in it.
    known: CellRect,
    visibility: VisibilityGraph,
    stats: BuildStats,
}

impl Planner {
    /// Inflates `grid`, labels its components and builds the visibility graph.
    pub fn new(grid: &Grid, config: PlannerConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let geometry = *grid.geometry();
        let t0 = Instant::now();
        let traversable = inflate(grid, config.robot_radius_m);
        let t1 = Instant::now();
        let labels = label_components(&geometry, &traversable);
        let t2 = Instant::now();
        let rules = NodeRules {
            radius_m: config.robot_radius_m,
            corner_offset_m: config.corner_offset_m,
            merge_m: config.node_merge_m,
            max_nodes: config.max_nodes,
        };
        let visibility = VisibilityGraph::build(grid, &traversable, &labels, &rules);
        let t3 = Instant::now();
        let stats = BuildStats {
            corners: visibility.corners,
            nodes: visibility.nodes.len(),
            edges: visibility.graph.edge_count(),
            traversable_cells: traversable.iter().filter(|&&t| t).count(),
            inflate: t1 - t0,
            components: t2 - t1,
            graph: t3 - t2,
        };
        let free = grid.cells().iter().map(|&c| c == Cell::Free).collect();
        let known = grid.known_bounds().unwrap_or(CellRect {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
        });
        Ok(Self {
            config,
            geometry,
            free,
            traversable,
            labels,
            known,
            visibility,
            stats,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The grid's geometry.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// What the build found and how long it took.
    pub fn stats(&self) -> BuildStats {
        self.stats
    }

    /// Graph node positions (map frame), for display.
    pub fn node_positions(&self) -> Vec<Point2> {
        self.visibility
            .nodes
            .iter()
            .map(|n| self.geometry.center_of(n.cell))
            .collect()
    }

    /// Whether the robot may stand anywhere in this cell (free, with clearance). Outside: `false`.
    pub fn is_traversable(&self, cell: CellIx) -> bool {
        cell.0 < self.geometry.width
            && cell.1 < self.geometry.height
            && self.traversable[self.geometry.index(cell)]
    }

    /// Whether the segment from `a` to `b` crosses only traversable cells.
    pub fn segment_is_clear(&self, a: Point2, b: Point2) -> bool {
        segment_clear(
            &self.geometry,
            &self.traversable,
            self.geometry.to_cell_coords(a),
            self.geometry.to_cell_coords(b),
        )
    }

    /// The traversable cell the planner starts from for `start`, and whether it had to escape to it.
    /// Errors when the start is not finite, outside the grid, not free, or boxed in.
    pub fn start_cell(&self, start: Point2) -> Result<(CellIx, bool), PlanError> {
        if !start.is_finite() {
            return Err(PlanError::NotFinite {
                what: "start",
                x: start.x_m,
                y: start.y_m,
            });
        }
        let cell = self.geometry.cell_at(start).ok_or(PlanError::StartOutsideGrid {
            x_m: start.x_m,
            y_m: start.y_m,
        })?;
        let index = self.geometry.index(cell);
        if !self.free[index] {
            return Err(PlanError::StartNotFree {
                x_m: start.x_m,
                y_m: start.y_m,
                ix: cell.0,
                iy: cell.1,
            });
        }
        if self.traversable[index] {
            return Ok((cell, false));
        }
        self.escape(start, cell)
            .map(|c| (c, true))
            .ok_or(PlanError::StartInCollision {
                x_m: start.x_m,
                y_m: start.y_m,
                escape_m: self.config.start_escape_m,
            })
    }

    /// The nearest traversable cell within `start_escape_m` whose centre the start sees over free cells.
    fn escape(&self, start: Point2, cell: CellIx) -> Option<CellIx> {
        let g = &self.geometry;
        let k = (self.config.start_escape_m / g.resolution_m).ceil() as i64;
        let (cx, cy) = (cell.0 as i64, cell.1 as i64);
        let s = g.to_cell_coords(start);
        let mut best: Option<(f64, CellIx)> = None;
        for y in (cy - k).max(0)..=(cy + k).min(g.height as i64 - 1) {
            for x in (cx - k).max(0)..=(cx + k).min(g.width as i64 - 1) {
                let c = (x as usize, y as usize);
                if !self.traversable[g.index(c)] {
                    continue;
                }
                let d = start.distance_m(g.center_of(c));
                if d > self.config.start_escape_m || best.is_some_and(|(bd, _)| bd <= d) {
                    continue;
                }
                let free_line = supercover(s, centre(c), |x, y| {
                    g.contains(x, y) && self.free[y as usize * g.width + x as usize]
                });
                if free_line {
                    best = Some((d, c));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// The component label of the start's (escape) cell.
    fn label_of(&self, cell: CellIx) -> u32 {
        self.labels[self.geometry.index(cell)]
    }

    /// Where a goal is taken: the goal itself if it lies in a traversable cell of the start's component,
    /// else the centre of the closest such cell. Returns the point and the snap distance.
    pub fn snap_goal(&self, start_cell: CellIx, goal: Point2) -> Result<(Point2, f64), PlanError> {
        if !goal.is_finite() {
            return Err(PlanError::NotFinite {
                what: "goal",
                x: goal.x_m,
                y: goal.y_m,
            });
        }
        let label = self.label_of(start_cell);
        if let Some(c) = self.geometry.cell_at(goal)
            && self.labels[self.geometry.index(c)] == label
        {
            return Ok((goal, 0.0));
        }
        let g = &self.geometry;
        let [gu, gv] = g.to_cell_coords(goal);
        let mut best = (f64::INFINITY, start_cell);
        // Labelled cells are traversable, so they lie in the rectangle of what has been seen.
        for y in self.known.y0..self.known.y1 {
            let row = &self.labels[y * g.width..(y + 1) * g.width];
            for x in (self.known.x0..self.known.x1).filter(|&x| row[x] == label) {
                let d2 = (x as f64 + 0.5 - gu).powi(2) + (y as f64 + 0.5 - gv).powi(2);
                if d2 < best.0 {
                    best = (d2, (x, y));
                }
            }
        }
        let snapped = g.center_of(best.1);
        let snap_m = goal.distance_m(snapped);
        if snap_m > self.config.max_goal_snap_m {
            return Err(PlanError::GoalUnreachable {
                x_m: goal.x_m,
                y_m: goal.y_m,
                snap_m,
                max_m: self.config.max_goal_snap_m,
            });
        }
        Ok((snapped, snap_m))
    }

    /// The raw path from `start` to `goal` (snapped): the search part of a replan.
    pub fn search(&self, start: Pose2, goal: Point2) -> Result<RawPath, PlanError> {
        let start_point = start.position();
        let (start_cell, start_escaped) = self.start_cell(start_point)?;
        let (goal_point, goal_snap_m) = self.snap_goal(start_cell, goal)?;
        let from = if start_escaped {
            self.geometry.center_of(start_cell)
        } else {
            start_point
        };
        let (mut waypoints, search) = self.search_from(from, start_cell, goal_point)?;
        if start_escaped {
            waypoints.insert(0, start_point);
        }
        let length_m = polyline_length_m(&waypoints);
        Ok(RawPath {
            waypoints,
            search,
            requested_goal: goal,
            goal: goal_point,
            goal_snap_m,
            start_escaped,
            length_m,
        })
    }

    /// Search between two points of the same component, `from` in a traversable cell.
    fn search_from(
        &self,
        from: Point2,
        from_cell: CellIx,
        goal: Point2,
    ) -> Result<(Vec<Point2>, Search), PlanError> {
        if self.segment_is_clear(from, goal) {
            return Ok((vec![from, goal], Search::Direct));
        }
        let g = &self.geometry;
        let label = self.label_of(from_cell);
        let nodes = &self.visibility.nodes;
        let n = nodes.len();
        let (start_id, goal_id) = (n, n + 1);
        let (s, t) = (g.to_cell_coords(from), g.to_cell_coords(goal));
        let cost_to = |p: [f64; 2], q: [f64; 2]| edge_cost((q[0] - p[0]).hypot(q[1] - p[1]) * g.resolution_m);
        // Edges from a query point to the corner nodes it sees. No tangency pruning here: a query point can
        // sit in a corner's quadrant one cell off the corner, where the continuous argument does not hold.
        let query_edges = |p: [f64; 2]| -> Vec<Option<u64>> {
            nodes
                .iter()
                .map(|node| {
                    let c = centre(node.cell);
                    (node.label == label && segment_clear(g, &self.traversable, p, c)).then(|| cost_to(p, c))
                })
                .collect()
        };
        let start_edges = query_edges(s);
        let goal_edges = query_edges(t);
        let position = |id: usize| match id {
            i if i < n => centre(nodes[i].cell),
            i if i == start_id => s,
            _ => t,
        };
        let successors = |id: usize| -> Vec<(usize, u64)> {
            if id == start_id {
                start_edges
                    .iter()
                    .enumerate()
                    .filter_map(|(i, c)| c.map(|c| (i, c)))
                    .collect()
            } else if id < n {
                let mut out: Vec<(usize, u64)> = self.visibility.graph.neighbours(id).to_vec();
                if let Some(c) = goal_edges[id] {
                    out.push((goal_id, c));
                }
                out
            } else {
                Vec::new()
            }
        };
        let heuristic = |id: usize| {
            let p = position(id);
            heuristic_cost((t[0] - p[0]).hypot(t[1] - p[1]) * g.resolution_m)
        };
        let found = self
            .visibility
            .graph
            .shortest_path_with(start_id, goal_id, successors, heuristic);
        if let Some((ids, _)) = found {
            let corner_nodes = ids.len().saturating_sub(2);
            let mut points: Vec<Point2> = ids
                .iter()
                .map(|&id| match id {
                    i if i == start_id => from,
                    i if i == goal_id => goal,
                    i => g.center_of(nodes[i].cell),
                })
                .collect();
            let directions: Vec<u8> = ids
                .iter()
                .map(|&id| if id < n { nodes[id].directions } else { 0 })
                .collect();
            self.tighten(&mut points, &directions);
            return Ok((self.shortcut(&points), Search::VisibilityGraph { corner_nodes }));
        }
        match self.grid_fallback(from, from_cell, goal) {
            Some(points) => Ok((points, Search::GridFallback)),
            None => Err(PlanError::NoPath {
                x_m: goal.x_m,
                y_m: goal.y_m,
            }),
        }
    }

    /// Slides each corner node of a path towards its obstacle corner, one diagonal cell at a time, while that
    /// shortens the path and both of its segments stay clear. Nodes sit where a disc robot clears the corner along both axes (so nodes
    /// of one side see each other); the path itself may bend closer, on the rounded corner.
    fn tighten(&self, points: &mut [Point2], directions: &[u8]) {
        const DIAGONALS: [(f64, f64); 4] = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
        let step_m = self.geometry.resolution_m;
        let max_steps = ((self.config.robot_radius_m + self.config.corner_offset_m) / step_m).ceil() as usize;
        for i in 1..points.len().saturating_sub(1) {
            for (bit, &(dx, dy)) in DIAGONALS.iter().enumerate() {
                if directions[i] & (1 << bit) == 0 {
                    continue;
                }
                for _ in 0..max_steps {
                    let moved = Point2::new(points[i].x_m - dx * step_m, points[i].y_m - dy * step_m);
                    let local = |p: Point2| points[i - 1].distance_m(p) + p.distance_m(points[i + 1]);
                    let shorter = local(moved) < local(points[i]);
                    if !(shorter
                        && self.segment_is_clear(points[i - 1], moved)
                        && self.segment_is_clear(moved, points[i + 1]))
                    {
                        break;
                    }
                    points[i] = moved;
                }
            }
        }
    }

    /// Greedy line-of-sight shortcut: from each kept point, on to the farthest later point it sees.
    fn shortcut(&self, points: &[Point2]) -> Vec<Point2> {
        let mut out = Vec::with_capacity(points.len());
        let Some(&first) = points.first() else {
            return out;
        };
        out.push(first);
        let mut i = 0;
        while i + 1 < points.len() {
            let mut j = points.len() - 1;
            while j > i + 1 && !self.segment_is_clear(points[i], points[j]) {
                j -= 1;
            }
            out.push(points[j]);
            i = j;
        }
        out
    }

    /// 8-connected A* over traversable cells (no corner cutting) with flat arrays for costs and parents
    /// (octile heuristic, exact on an open grid, so admissible). The cell sequence, start to goal.
    fn grid_astar(&self, from: CellIx, to: CellIx) -> Option<Vec<CellIx>> {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        const STRAIGHT: u64 = 10_000;
        const DIAGONAL: u64 = 14_143; // ⌈√2 · 10 000⌉: never shorter than the true length
        let g = &self.geometry;
        let (w, h) = (g.width as i64, g.height as i64);
        let ok =
            |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && self.traversable[(y * w + x) as usize];
        let (gx, gy) = (to.0 as i64, to.1 as i64);
        let heuristic = |x: i64, y: i64| {
            let (ax, ay) = ((x - gx).unsigned_abs(), (y - gy).unsigned_abs());
            STRAIGHT * ax.max(ay) + (DIAGONAL - STRAIGHT) * ax.min(ay)
        };
        let mut cost = vec![u64::MAX; g.len()];
        let mut parent = vec![u32::MAX; g.len()];
        let mut heap = BinaryHeap::new();
        let (start, goal) = (g.index(from), g.index(to));
        cost[start] = 0;
        heap.push(Reverse((heuristic(from.0 as i64, from.1 as i64), 0u64, start)));
        while let Some(Reverse((_, c, i))) = heap.pop() {
            if i == goal {
                let mut cells = vec![g.cell_of_index(goal)];
                let mut at = goal;
                while at != start {
                    at = parent[at] as usize;
                    cells.push(g.cell_of_index(at));
                }
                cells.reverse();
                return Some(cells);
            }
            if c > cost[i] {
                continue;
            }
            let (x, y) = ((i % g.width) as i64, (i / g.width) as i64);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (nx, ny) = (x + dx, y + dy);
                if !ok(nx, ny) {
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
                let j = (ny * w + nx) as usize;
                let next = c + step;
                if next < cost[j] {
                    cost[j] = next;
                    parent[j] = i as u32;
                    heap.push(Reverse((next + heuristic(nx, ny), next, j)));
                }
            }
        }
        None
    }

    /// 8-connected grid A* over traversable cells, shortcut by line of sight.
    fn grid_fallback(&self, from: Point2, from_cell: CellIx, goal: Point2) -> Option<Vec<Point2>> {
        let g = &self.geometry;
        let goal_cell = g.cell_at(goal).unwrap_or(from_cell);
        let cells = self.grid_astar(from_cell, goal_cell)?;
        let mut dense: Vec<Point2> = Vec::with_capacity(cells.len() + 2);
        dense.push(from);
        dense.extend(cells.iter().skip(1).map(|&c| g.center_of(c)));
        dense.push(goal);
        // Greedy shortcut: from each kept point, go as far along the dense path as stays visible.
        let mut out = vec![from];
        let mut i = 0;
        while i + 1 < dense.len() {
            let mut j = i + 1;
            while j + 1 < dense.len() && self.segment_is_clear(dense[i], dense[j + 1]) {
                j += 1;
            }
            out.push(dense[j]);
            i = j;
        }
        Some(out)
    }

    /// The raw path by 8-connected grid A* over traversable cells alone, shortcut by line of sight (the
    /// visibility graph's fallback, public as the baseline it is measured against).
    pub fn grid_search(&self, start: Pose2, goal: Point2) -> Result<RawPath, PlanError> {
        let start_point = start.position();
        let (start_cell, start_escaped) = self.start_cell(start_point)?;
        let (goal_point, goal_snap_m) = self.snap_goal(start_cell, goal)?;
        let from = if start_escaped {
            self.geometry.center_of(start_cell)
        } else {
            start_point
        };
        let mut waypoints = self
            .grid_fallback(from, start_cell, goal_point)
            .ok_or(PlanError::NoPath {
                x_m: goal_point.x_m,
                y_m: goal_point.y_m,
            })?;
        if start_escaped {
            waypoints.insert(0, start_point);
        }
        Ok(RawPath {
            length_m: polyline_length_m(&waypoints),
            waypoints,
            search: Search::GridFallback,
            requested_goal: goal,
            goal: goal_point,
            goal_snap_m,
            start_escaped,
        })
    }

    /// One replan: search, then smooth. The path's first point is the start, its last the (snapped) goal.
    pub fn plan(&self, start: Pose2, goal: Point2) -> Result<Path, PlanError> {
        let raw = self.search(start, goal)?;
        Ok(self.smooth(raw))
    }

    /// Smooths a raw path (the QP part of a replan); the start-escape segment, if any, is kept as it is.
    pub fn smooth(&self, raw: RawPath) -> Path {
        let skip = usize::from(raw.start_escaped);
        let (mut waypoints, smoothing) = smooth(
            &self.geometry,
            &self.traversable,
            &raw.waypoints[skip..],
            &self.config.smoothing,
        );
        if skip == 1 {
            waypoints.insert(0, raw.waypoints[0]);
        }
        Path {
            length_m: polyline_length_m(&waypoints),
            waypoints,
            smoothing,
            raw,
        }
    }

    /// Labels of traversable components (0 = not traversable), row-major; for goal pickers.
    pub(crate) fn labels(&self) -> &[u32] {
        &self.labels
    }

    /// Traversable cells, row-major; for goal pickers.
    pub(crate) fn traversable(&self) -> &[bool] {
        &self.traversable
    }
}
