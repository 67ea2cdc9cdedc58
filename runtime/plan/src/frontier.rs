//! Frontier exploration (Yamauchi 1997): frontier cells are free cells with an unknown 4-neighbour;
//! 8-connected frontier cells form a cluster whose size is its information gain; the next goal is the
//! reachable cluster with the best gain over travel distance.

use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, PlanError};
use crate::geodesic::DistanceField;
use crate::grid::{Cell, CellIx, Grid, Point2, Pose2};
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

/// Whether a cell is a frontier cell: free with an unknown 4-neighbour (outside the grid counts as unknown,
/// as it does for the planner).
fn is_frontier(grid: &Grid, x: usize, y: usize) -> bool {
    if grid.get((x, y)) != Some(Cell::Free) {
        return false;
    }
    let unknown = |c: Option<Cell>| c.is_none_or(|c| c == Cell::Unknown);
    let g = grid.geometry();
    x == 0
        || y == 0
        || x + 1 == g.width
        || y + 1 == g.height
        || unknown(grid.get((x - 1, y)))
        || unknown(grid.get((x + 1, y)))
        || unknown(grid.get((x, y - 1)))
        || unknown(grid.get((x, y + 1)))
}

/// All frontier clusters of `grid`, ordered by their first cell in scan order.
pub fn frontier_clusters(grid: &Grid) -> Vec<FrontierCluster> {
    let g = *grid.geometry();
    let frontier: Vec<bool> = (0..g.len())
        .map(|i| {
            let (x, y) = g.cell_of_index(i);
            is_frontier(grid, x, y)
        })
        .collect();
    let mut seen = vec![false; g.len()];
    let mut clusters = Vec::new();
    let mut stack = Vec::new();
    for seed in 0..g.len() {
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
pub fn frontier_goal_avoiding(
    grid: &Grid,
    planner: &Planner,
    start: Pose2,
    config: &FrontierConfig,
    avoid: &[Point2],
) -> Result<FrontierGoal, PlanError> {
    let clusters = frontier_clusters(grid);
    let field = DistanceField::new(planner, start.position())?;
    let g = *grid.geometry();
    let reach = (config.approach_m / g.resolution_m).ceil() as i64;
    let mut big = 0;
    let mut best: Option<(f64, f64, usize, CellIx, f64)> = None; // (score, turn, cluster, cell, distance)
    for (k, cluster) in clusters.iter().enumerate() {
        if cluster.gain_cells() < config.min_cluster_cells {
            continue;
        }
        big += 1;
        let stride = cluster.cells.len().div_ceil(MAX_APPROACH_SAMPLES).max(1);
        let samples =
            std::iter::once(cluster.representative).chain(cluster.cells.iter().copied().step_by(stride));
        let mut approach: Option<(f64, CellIx)> = None;
        for (sx, sy) in samples {
            let anchor = g.center_of((sx, sy));
            for y in (sy as i64 - reach).max(0)..=(sy as i64 + reach).min(g.height as i64 - 1) {
                for x in (sx as i64 - reach).max(0)..=(sx as i64 + reach).min(g.width as i64 - 1) {
                    let c = (x as usize, y as usize);
                    let d_anchor = g.center_of(c).distance_m(anchor);
                    if d_anchor > config.approach_m || field.distance_m(c).is_none() {
                        continue;
                    }
                    let centre = g.center_of(c);
                    if avoid.iter().any(|a| a.distance_m(centre) < config.approach_m) {
                        continue;
                    }
                    let d_rep = g.center_of(c).distance_m(g.center_of(cluster.representative));
                    if approach.is_none_or(|(d, _)| d_rep < d) {
                        approach = Some((d_rep, c));
                    }
                }
            }
        }
        let Some((_, cell)) = approach else { continue };
        let Some(distance_m) = field.distance_m(cell) else {
            continue;
        };
        let score = cluster.gain_cells() as f64 / distance_m.max(config.distance_floor_m);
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

/// An angle wrapped into (−π, π].
fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > std::f64::consts::PI { w - t } else { w }
}
