//! Frontier exploration (Yamauchi 1997): frontier cells are free cells with an unknown 4-neighbour;
//! 8-connected frontier cells form a cluster whose size is its information gain; the next goal is the
//! reachable cluster with the best gain over travel distance.

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, PlanError};
use crate::geodesic::Growth;
use crate::grid::{Cell, CellIx, CellRect, Grid, GridGeometry, Point2, Pose2};
use crate::planner::Planner;

/// How frontier goals are chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct FrontierConfig {
    /// Clusters with fewer frontier cells are ignored (noise at the edge of depth), >= 1.
    pub min_cluster_cells: usize,
    /// Distances below this count as this in gain / distance, m, > 0 (so a cluster under the robot does not
    /// win whatever its size).
    pub distance_floor_m: f64,
    /// A cluster's goal is the reachable cell closest to it within this distance of one of its cells, m, > 0
    /// (frontier cells border unknown space and so are never traversable themselves).
    pub approach_m: f64,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        Self {
            min_cluster_cells: 8,
            distance_floor_m: 0.5,
            approach_m: 0.6,
        }
    }
}

impl FrontierConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (field, v) in [
            ("distance_floor_m", self.distance_floor_m),
            ("approach_m", self.approach_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError {
                    field,
                    value: v.to_string(),
                    expected: "a finite number > 0",
                });
            }
        }
        if self.min_cluster_cells == 0 {
            return Err(ConfigError {
                field: "min_cluster_cells",
                value: "0".into(),
                expected: "an integer >= 1",
            });
        }
        Ok(())
    }
}

/// One 8-connected group of frontier cells.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierCluster {
    /// Its cells, in scan order (row by row from the smallest y).
    pub cells: Vec<CellIx>,
    /// Mean of the cells' centres, map frame.
    pub centroid: Point2,
    /// The cell closest to the centroid (the centroid of a curved frontier can lie off it).
    pub representative: CellIx,
}

impl FrontierCluster {
    /// Information gain: the number of frontier cells.
    pub fn gain_cells(&self) -> usize {
        self.cells.len()
    }
}

/// The chosen frontier goal and what it was chosen among.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierGoal {
    /// Where to go: a reachable cell's centre next to the chosen cluster.
    pub goal: Point2,
    /// Index of the chosen cluster in `clusters`.
    pub cluster: usize,
    /// Its gain, cells.
    pub gain_cells: usize,
    /// Travel distance to `goal`, metres.
    pub distance_m: f64,
    /// `gain_cells / max(distance_m, distance_floor_m)`.
    pub score: f64,
    /// Every cluster found, whatever its size or reachability.
    pub clusters: Vec<FrontierCluster>,
}

/// All frontier clusters of `grid`, ordered by their first cell in scan order. A frontier cell is free with
/// an unknown 4-neighbour; outside the grid counts as unknown, as it does for the planner.
pub fn frontier_clusters(grid: &Grid) -> Vec<FrontierCluster> {
    let g = *grid.geometry();
    let Some(known) = grid.known_bounds() else {
        return Vec::new();
    };
    let frontier = frontier_mask(grid, known);
    let mut seen = vec![false; g.len()];
    let mut clusters = Vec::new();
    let mut stack = Vec::new();
    // Frontier cells are free, so they lie in what has been seen; seeds in scan order.
    let seeds = (known.y0..known.y1).flat_map(|y| (known.x0..known.x1).map(move |x| y * g.width + x));
    for seed in seeds {
        if !frontier[seed] || seen[seed] {
            continue;
        }
        seen[seed] = true;
        stack.push(seed);
        let mut cells = Vec::new();
        while let Some(i) = stack.pop() {
            let (x, y) = g.cell_of_index(i);
            cells.push((x, y));
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if g.contains(nx, ny) {
                        let j = ny as usize * g.width + nx as usize;
                        if frontier[j] && !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        cells.sort_unstable_by_key(|&(x, y)| (y, x));
        let n = cells.len() as f64;
        let (sx, sy) = cells.iter().fold((0.0, 0.0), |(sx, sy), &c| {
            let p = g.center_of(c);
            (sx + p.x_m, sy + p.y_m)
        });
        let centroid = Point2::new(sx / n, sy / n);
        let representative = cells
            .iter()
            .copied()
            .min_by(|&a, &b| {
                g.center_of(a)
                    .distance_m(centroid)
                    .total_cmp(&g.center_of(b).distance_m(centroid))
            })
            .unwrap_or(cells[0]);
        clusters.push(FrontierCluster {
            cells,
            centroid,
            representative,
        });
    }
    clusters
}

/// Per cell, whether it is a frontier cell, row by row over slices (no per-cell bounds checks of the
/// neighbours) and only over `known`, the rectangle outside which every cell is unknown.
fn frontier_mask(grid: &Grid, known: CellRect) -> Vec<bool> {
    let g = *grid.geometry();
    let (w, h) = (g.width, g.height);
    let cells = grid.cells();
    let mut frontier = vec![false; w * h];
    for y in known.y0..known.y1 {
        let row = &cells[y * w..(y + 1) * w];
        let out = &mut frontier[y * w..(y + 1) * w];
        if y == 0 || y + 1 == h {
            for (o, &c) in out.iter_mut().zip(row) {
                *o = c == Cell::Free;
            }
            continue;
        }
        let (below, above) = (&cells[(y - 1) * w..y * w], &cells[(y + 1) * w..(y + 2) * w]);
        for x in known.x0..known.x1 {
            out[x] = row[x] == Cell::Free
                && (x == 0
                    || x + 1 == w
                    || row[x - 1] == Cell::Unknown
                    || row[x + 1] == Cell::Unknown
                    || below[x] == Cell::Unknown
                    || above[x] == Cell::Unknown);
        }
    }
    frontier
}

/// Most cluster cells whose surroundings are searched for an approach cell (evenly spaced through the
/// cluster, the representative first); bounds the work on long frontiers.
const MAX_APPROACH_SAMPLES: usize = 64;

/// The next exploration goal: among clusters of at least `min_cluster_cells`, the reachable one with the
/// largest gain over travel distance; ties go to the one needing the smaller turn from `start.yaw_rad`.
pub fn frontier_goal(
    grid: &Grid,
    planner: &Planner,
    start: Pose2,
    config: &FrontierConfig,
) -> Result<FrontierGoal, PlanError> {
    frontier_goal_avoiding(grid, planner, start, config, &[])
}

/// [`frontier_goal`] without goals within `approach_m` of any point of `avoid`: the places a robot has
/// already reached while their frontier stayed (it cannot be seen from there — under the camera, behind
/// furniture), which would otherwise be chosen again and again.
///
/// The work of one call (it runs at every replan, over the whole plan window): a cluster's approach cell is
/// the reachable cell nearest its representative within `approach_m` of one of its sampled cells; each cell
/// of the union of those discs is looked at once, reachability is the planner's component label, and the
/// places to avoid are one mask drawn per call. Travel distances come from a Dijkstra grown from the start
/// only until no cluster whose approach cell it has not reached could still score as high as the best one
/// it has (a cluster of gain `g` reached at distance `d` or more scores at most `g / max(d, floor)`), so
/// the goal is the one the whole-window field gives (a test compares the two).
pub fn frontier_goal_avoiding(
    grid: &Grid,
    planner: &Planner,
    start: Pose2,
    config: &FrontierConfig,
    avoid: &[Point2],
) -> Result<FrontierGoal, PlanError> {
    let clusters = frontier_clusters(grid);
    let (start_cell, _) = planner.start_cell(start.position())?;
    let g = *grid.geometry();
    let (labels, traversable) = (planner.labels(), planner.traversable());
    let start_label = labels[g.index(start_cell)];
    let reachable = |i: usize| traversable[i] && labels[i] == start_label;
    let avoided = avoided_cells(&g, avoid, config.approach_m);
    let disc = ApproachDisc::new(&g, config.approach_m);
    let mut search = ApproachSearch::default();
    let mut big = 0;
    // (cluster, approach cell) of every big cluster with a reachable approach cell.
    let mut approaches: Vec<(usize, CellIx)> = Vec::new();
    for (k, cluster) in clusters.iter().enumerate() {
        if cluster.gain_cells() < config.min_cluster_cells {
            continue;
        }
        big += 1;
        let stride = cluster.cells.len().div_ceil(MAX_APPROACH_SAMPLES).max(1);
        search.samples.clear();
        search.samples.push(cluster.representative);
        search
            .samples
            .extend(cluster.cells.iter().copied().step_by(stride));
        let usable = |i: usize| reachable(i) && !avoided.get(i).copied().unwrap_or(false);
        if let Some(cell) = search.nearest(&g, &disc, cluster.representative, usable) {
            approaches.push((k, cell));
        }
    }
    let distances = approach_distances(planner, start_cell, &clusters, &approaches, config);
    let mut best: Option<(f64, f64, usize, CellIx, f64)> = None; // (score, turn, cluster, cell, distance)
    for (&(k, cell), distance_m) in approaches.iter().zip(distances) {
        let Some(distance_m) = distance_m else {
            continue;
        };
        let score = clusters[k].gain_cells() as f64 / distance_m.max(config.distance_floor_m);
        let to = g.center_of(cell);
        let heading = (to.y_m - start.y_m).atan2(to.x_m - start.x_m);
        let turn = wrap_angle(heading - start.yaw_rad).abs();
        let better = best.is_none_or(|(s, t, ..)| score > s || (score == s && turn < t));
        if better {
            best = Some((score, turn, k, cell, distance_m));
        }
    }
    let Some((score, _, cluster, cell, distance_m)) = best else {
        return Err(PlanError::NoFrontier {
            clusters: big,
            min_cells: config.min_cluster_cells,
        });
    };
    Ok(FrontierGoal {
        goal: g.center_of(cell),
        cluster,
        gain_cells: clusters[cluster].gain_cells(),
        distance_m,
        score,
        clusters,
    })
}

/// The cell offsets within `approach_m` of a cell's centre: per row offset the half-width of those inside
/// by a wide margin, and apart the few so close to the circle that the test must be made on the cells'
/// centres in metres as the rule states it (rounding decides those).
struct ApproachDisc {
    approach_m: f64,
    /// `ceil(approach_m / resolution)`: no offset reaches farther along either axis.
    reach: i64,
    /// `(dy, b)`: offsets `(-b..=b, dy)` are inside; rows with none are left out.
    rows: Vec<(i64, i64)>,
    /// Offsets on the circle.
    exact: Vec<(i64, i64)>,
}

impl ApproachDisc {
    fn new(g: &GridGeometry, approach_m: f64) -> Self {
        let reach = (approach_m / g.resolution_m).ceil() as i64;
        let margin_m = 1e-9;
        let (mut rows, mut exact) = (Vec::new(), Vec::new());
        for dy in -reach..=reach {
            let mut b = -1;
            for dx in -reach..=reach {
                let d_m = ((dx * dx + dy * dy) as f64).sqrt() * g.resolution_m;
                if d_m <= approach_m - margin_m {
                    b = b.max(dx);
                } else if d_m <= approach_m + margin_m {
                    exact.push((dx, dy));
                }
            }
            if b >= 0 {
                rows.push((dy, b));
            }
        }
        Self {
            approach_m,
            reach,
            rows,
            exact,
        }
    }

    /// Whether `cell` is within `approach_m` of `anchor`, by the same test the rows and the exact offsets
    /// make.
    fn contains(&self, g: &GridGeometry, anchor: CellIx, cell: CellIx) -> bool {
        let (dx, dy) = (cell.0 as i64 - anchor.0 as i64, cell.1 as i64 - anchor.1 as i64);
        self.rows.iter().any(|&(ry, b)| ry == dy && dx.abs() <= b)
            || (self.exact.contains(&(dx, dy)) && self.on_circle_inside(g, anchor, cell))
    }

    /// The rule's own test for an offset on the circle.
    fn on_circle_inside(&self, g: &GridGeometry, anchor: CellIx, cell: CellIx) -> bool {
        g.center_of(cell).distance_m(g.center_of(anchor)) <= self.approach_m
    }
}

/// The approach-cell search of one cluster at a time, its buffers kept between clusters.
#[derive(Default)]
struct ApproachSearch {
    /// The cluster cells whose discs are searched: the representative first.
    samples: Vec<CellIx>,
    /// Per cell of the samples' bounding box (one spare column per row), +1 where a disc's row interval
    /// starts and −1 one past its end: a running sum along a row counts the discs covering a cell.
    cover: Vec<i32>,
    /// Usable cells at the smallest distance to the representative found so far.
    tied: Vec<CellIx>,
}

impl ApproachSearch {
    /// The usable cell nearest `representative` among those within `approach_m` of a sample. Among cells
    /// exactly as near, the one the rule meets first: that of the first sample whose disc holds it, then
    /// in scan order. Each cell of the union of the discs is looked at once.
    fn nearest(
        &mut self,
        g: &GridGeometry,
        disc: &ApproachDisc,
        representative: CellIx,
        usable: impl Fn(usize) -> bool,
    ) -> Option<CellIx> {
        let reach = disc.reach;
        let (w, h) = (g.width as i64, g.height as i64);
        let x0 = (self.samples.iter().map(|c| c.0 as i64).min()? - reach).max(0);
        let x1 = (self.samples.iter().map(|c| c.0 as i64).max()? + reach).min(w - 1);
        let y0 = (self.samples.iter().map(|c| c.1 as i64).min()? - reach).max(0);
        let y1 = (self.samples.iter().map(|c| c.1 as i64).max()? + reach).min(h - 1);
        let stride = (x1 - x0 + 2) as usize;
        self.cover.clear();
        self.cover.resize(stride * (y1 - y0 + 1) as usize, 0);
        let add = |cover: &mut Vec<i32>, y: i64, xa: i64, xb: i64| {
            let (xa, xb) = (xa.max(0), xb.min(w - 1));
            if y < 0 || y >= h || xa > xb {
                return;
            }
            let row = (y - y0) as usize * stride;
            cover[row + (xa - x0) as usize] += 1;
            cover[row + (xb - x0) as usize + 1] -= 1;
        };
        for &s in &self.samples {
            let (sx, sy) = (s.0 as i64, s.1 as i64);
            for &(dy, b) in &disc.rows {
                add(&mut self.cover, sy + dy, sx - b, sx + b);
            }
            for &(dx, dy) in &disc.exact {
                let (x, y) = (sx + dx, sy + dy);
                if g.contains(x, y) && disc.on_circle_inside(g, s, (x as usize, y as usize)) {
                    add(&mut self.cover, y, x, x);
                }
            }
        }
        let rep = g.center_of(representative);
        let mut nearest = f64::INFINITY;
        self.tied.clear();
        for y in y0..=y1 {
            let row = &self.cover[(y - y0) as usize * stride..][..stride];
            let mut covering = 0;
            for (dx, &step) in row[..stride - 1].iter().enumerate() {
                covering += step;
                let c = ((x0 + dx as i64) as usize, y as usize);
                if covering == 0 || !usable(g.index(c)) {
                    continue;
                }
                let d = g.center_of(c).distance_m(rep);
                if d < nearest {
                    nearest = d;
                    self.tied.clear();
                }
                if d == nearest {
                    self.tied.push(c);
                }
            }
        }
        if self.tied.len() <= 1 {
            return self.tied.first().copied();
        }
        // The rule meets cells sample by sample, each sample's disc in scan order: the first sample
        // holding one of the tied cells, and the first of those it holds in scan order (`tied` is in it).
        let samples = &self.samples;
        samples
            .iter()
            .find_map(|&s| self.tied.iter().copied().find(|&c| disc.contains(g, s, c)))
    }
}

/// Per cell, whether its centre lies within `approach_m` of a point of `avoid` (empty when `avoid` is).
fn avoided_cells(g: &GridGeometry, avoid: &[Point2], approach_m: f64) -> Vec<bool> {
    if avoid.is_empty() {
        return Vec::new();
    }
    let mut avoided = vec![false; g.len()];
    let reach = (approach_m / g.resolution_m).ceil() as i64 + 1;
    for &a in avoid {
        let [u, v] = g.to_cell_coords(a);
        if !(u.is_finite() && v.is_finite()) {
            continue;
        }
        let (cx, cy) = (u.floor() as i64, v.floor() as i64);
        for y in (cy - reach).max(0)..=(cy + reach).min(g.height as i64 - 1) {
            for x in (cx - reach).max(0)..=(cx + reach).min(g.width as i64 - 1) {
                let c = (x as usize, y as usize);
                if a.distance_m(g.center_of(c)) < approach_m {
                    avoided[g.index(c)] = true;
                }
            }
        }
    }
    avoided
}

/// Travel distance to each approach cell, `None` for those the search stopped before reaching because
/// their cluster could no longer beat the best score found (see [`frontier_goal_avoiding`]).
fn approach_distances(
    planner: &Planner,
    start_cell: CellIx,
    clusters: &[FrontierCluster],
    approaches: &[(usize, CellIx)],
    config: &FrontierConfig,
) -> Vec<Option<f64>> {
    let g = *planner.geometry();
    let mut distances: Vec<Option<f64>> = vec![None; approaches.len()];
    if approaches.is_empty() {
        return distances;
    }
    let mut is_approach = vec![false; g.len()];
    for &(_, cell) in approaches {
        is_approach[g.index(cell)] = true;
    }
    let gain = |a: usize| clusters[approaches[a].0].gain_cells();
    let mut unreached: Vec<usize> = (0..approaches.len()).collect();
    let mut best_score = f64::NEG_INFINITY;
    let mut most_gain_left = unreached.iter().map(|&a| gain(a)).max().unwrap_or(0);
    let mut growth = Growth::new(planner, start_cell);
    while let Some((i, distance_m)) = growth.settle_next() {
        let floor_distance = distance_m.max(config.distance_floor_m);
        if most_gain_left as f64 / floor_distance < best_score {
            break;
        }
        if !is_approach[i] {
            continue;
        }
        let cell = g.cell_of_index(i);
        unreached.retain(|&a| {
            if approaches[a].1 != cell {
                return true;
            }
            distances[a] = Some(distance_m);
            best_score = best_score.max(gain(a) as f64 / floor_distance);
            false
        });
        if unreached.is_empty() {
            break;
        }
        most_gain_left = unreached.iter().map(|&a| gain(a)).max().unwrap_or(0);
    }
    distances
}

/// An angle wrapped into (−π, π].
fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > std::f64::consts::PI { w - t } else { w }
}
