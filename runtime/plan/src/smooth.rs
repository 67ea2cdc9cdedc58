//! Path smoothing by a small QP (clarabel): densify the raw path, then move each point by `δ` to minimise
//! `w_s·Σ‖p[i-1] − 2p[i] + p[i+1]‖² + w_d·Σ‖δ[i]‖²` with each `δ[i]` inside a box whose cells are all
//! traversable, so clearance is kept by construction; the result is checked segment by segment anyway.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::grid::{GridGeometry, Point2};
use crate::visibility::segment_clear;

/// How paths are smoothed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothingConfig {
    /// false: keep the raw visibility-graph path.
    pub enabled: bool,
    /// Spacing of the points the raw path is densified into, m, > 0 (the raw waypoints
    /// are kept among them).
    pub spacing_m: f64,
    /// Most points in one QP, 3..=10000; a longer path is densified more coarsely.
    pub max_points: usize,
    /// Weight of the squared second differences (smoothness), > 0.
    pub smoothness_weight: f64,
    /// Weight of the squared deviation from the raw path, > 0.
    pub deviation_weight: f64,
    /// Largest move of a point along x or y, m, >= 0 (and never into a non-traversable cell).
    pub max_deviation_m: f64,
    /// Iteration limit of the interior-point solver, >= 1.
    pub max_iterations: u32,
}

impl Default for SmoothingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            spacing_m: 0.1,
            max_points: 200,
            smoothness_weight: 1.0,
            deviation_weight: 0.05,
            max_deviation_m: 0.25,
            max_iterations: 50,
        }
    }
}

impl SmoothingConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |field, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value: v.to_string(),
                    expected: "a finite number > 0",
                })
            }
        };
        positive("smoothing.spacing_m", self.spacing_m)?;
        positive("smoothing.smoothness_weight", self.smoothness_weight)?;
        positive("smoothing.deviation_weight", self.deviation_weight)?;
        if !(self.max_deviation_m.is_finite() && self.max_deviation_m >= 0.0) {
            return Err(ConfigError {
                field: "smoothing.max_deviation_m",
                value: self.max_deviation_m.to_string(),
                expected: "a finite number >= 0",
            });
        }
        if !(3..=10_000).contains(&self.max_points) {
            return Err(ConfigError {
                field: "smoothing.max_points",
                value: self.max_points.to_string(),
                expected: "an integer in 3..=10000",
            });
        }
        if self.max_iterations == 0 {
            return Err(ConfigError {
                field: "smoothing.max_iterations",
                value: "0".into(),
                expected: "an integer >= 1",
            });
        }
        Ok(())
    }
}

/// Which path came out of smoothing.
#[derive(Debug, Clone, PartialEq)]
pub enum Smoothing {
    /// The QP's solution: every segment checked collision-free.
    Qp {
        /// Points in the QP (fixed ones included).
        points: usize,
        /// Solver iterations.
        iterations: u32,
    },
    /// Smoothing is disabled in the configuration.
    Disabled,
    /// The path has no interior point that may move (two points, or no room anywhere).
    NothingToSmooth,
    /// The solver did not solve; the raw path is used.
    SolverFailed(String),
    /// The solution crossed a blocked cell (possible between two boxes); the raw path is used.
    Collided,
}

/// Points along `raw` at most `spacing_m` apart (fewer if that would exceed `max_points`), every raw
/// waypoint included.
fn densify(raw: &[Point2], config: &SmoothingConfig) -> Vec<Point2> {
    let total_m: f64 = raw.windows(2).map(|w| w[0].distance_m(w[1])).sum();
    let budget = config.max_points.saturating_sub(raw.len()).max(1) as f64;
    let spacing_m = config.spacing_m.max(total_m / budget);
    let mut out = Vec::with_capacity(config.max_points + raw.len());
    for w in raw.windows(2) {
        let pieces = ((w[0].distance_m(w[1]) / spacing_m).ceil() as usize).max(1);
        for k in 0..pieces {
            let t = k as f64 / pieces as f64;
            out.push(Point2::new(
                w[0].x_m + t * (w[1].x_m - w[0].x_m),
                w[0].y_m + t * (w[1].y_m - w[0].y_m),
            ));
        }
    }
    if let Some(&last) = raw.last() {
        out.push(last);
    }
    out
}

/// Half-width (metres) of the largest axis-aligned box around `p` whose cells are all traversable, at most
/// `max_m`. A point at cell `c` moved by at most `k` cells along each axis stays in cells `c ± k`.
fn box_half_width_m(g: &GridGeometry, traversable: &[bool], p: Point2, max_m: f64) -> f64 {
    let Some((cx, cy)) = g.cell_at(p) else {
        return 0.0;
    };
    let (cx, cy) = (cx as i64, cy as i64);
    let ok = |x: i64, y: i64| g.contains(x, y) && traversable[y as usize * g.width + x as usize];
    if !ok(cx, cy) {
        return 0.0;
    }
    let k_max = (max_m / g.resolution_m).floor() as i64;
    let mut k = 0;
    while k < k_max {
        let r = k + 1;
        let ring_ok = (-r..=r)
            .all(|d| ok(cx + d, cy - r) && ok(cx + d, cy + r) && ok(cx - r, cy + d) && ok(cx + r, cy + d));
        if !ring_ok {
            break;
        }
        k = r;
    }
    k as f64 * g.resolution_m
}

/// Smooths `raw` (whose segments cross only traversable cells). Returns the path to use and which it is.
pub(crate) fn smooth(
    g: &GridGeometry,
    traversable: &[bool],
    raw: &[Point2],
    config: &SmoothingConfig,
) -> (Vec<Point2>, Smoothing) {
    if !config.enabled {
        return (raw.to_vec(), Smoothing::Disabled);
    }
    let points = densify(raw, config);
    let n = points.len();
    let mut half_m: Vec<f64> = points
        .iter()
        .map(|&p| box_half_width_m(g, traversable, p, config.max_deviation_m))
        .collect();
    if n <= 2 {
        return (raw.to_vec(), Smoothing::NothingToSmooth);
    }
    half_m[0] = 0.0;
    half_m[n - 1] = 0.0;
    if half_m.iter().all(|&b| b == 0.0) {
        return (raw.to_vec(), Smoothing::NothingToSmooth);
    }
    // Points whose boxes are too coarse for their segments (possible when the path is long and the spacing
    // grows) are pinned and the QP solved again, a bounded number of times.
    let mut iterations_total = 0;
    for _ in 0..=REPAIR_ROUNDS {
        let (smoothed, iterations) = match solve(&points, &half_m, config) {
            Ok(s) => s,
            Err(reason) => return (raw.to_vec(), Smoothing::SolverFailed(reason)),
        };
        iterations_total += iterations;
        let cell = |p: Point2| g.to_cell_coords(p);
        let colliding: Vec<usize> = (0..n - 1)
            .filter(|&i| !segment_clear(g, traversable, cell(smoothed[i]), cell(smoothed[i + 1])))
            .collect();
        if colliding.is_empty() {
            return (
                smoothed,
                Smoothing::Qp {
                    points: n,
                    iterations: iterations_total,
                },
            );
        }
        for i in colliding {
            half_m[i] = 0.0;
            half_m[i + 1] = 0.0;
        }
    }
    (raw.to_vec(), Smoothing::Collided)
}

/// Re-solves after pinning the points of colliding segments, at most this many times.
const REPAIR_ROUNDS: usize = 3;

/// Solves the QP for the offsets of the points with a box wider than zero; returns the moved points and
/// the solver's iteration count, or why it failed.
fn solve(points: &[Point2], half_m: &[f64], config: &SmoothingConfig) -> Result<(Vec<Point2>, u32), String> {
    let n = points.len();
    // Variables: the offsets of the points that may move (box wider than zero), x block then y block.
    let movable: Vec<usize> = (0..n).filter(|&i| half_m[i] > 0.0).collect();
    if movable.is_empty() {
        return Ok((points.to_vec(), 0));
    }
    let m = movable.len();
    let mut var_of = vec![usize::MAX; n];
    for (v, &i) in movable.iter().enumerate() {
        var_of[i] = v;
    }
    // Full Hessian of one coordinate's objective (pentadiagonal): H = 2(w_s·DᵀD + w_d·I); the linear term
    // is 2·w_s·Dᵀ(D·p̂). Fixed points have δ = 0 and drop out of both.
    let (ws, wd) = (config.smoothness_weight, config.deviation_weight);
    let mut band = vec![[2.0 * wd, 0.0, 0.0]; n]; // band[i][k] = H[i][i + k]
    let mut linear = [vec![0.0f64; n], vec![0.0f64; n]];
    let coefficients = [1.0, -2.0, 1.0];
    for r in 1..n - 1 {
        let idx = [r - 1, r, r + 1];
        for a in 0..3 {
            for b in a..3 {
                band[idx[a]][b - a] += 2.0 * ws * coefficients[a] * coefficients[b];
            }
        }
        let dx = points[r - 1].x_m - 2.0 * points[r].x_m + points[r + 1].x_m;
        let dy = points[r - 1].y_m - 2.0 * points[r].y_m + points[r + 1].y_m;
        for a in 0..3 {
            linear[0][idx[a]] += 2.0 * ws * coefficients[a] * dx;
            linear[1][idx[a]] += 2.0 * ws * coefficients[a] * dy;
        }
    }
    // Upper triangle of P over the movable variables, in CSC (column by column, rows ascending).
    let mut colptr = Vec::with_capacity(2 * m + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for block in 0..2 {
        for &i in &movable {
            for k in (0..3).rev() {
                if k <= i {
                    let j = i - k; // row point j ≤ column point i, H[j][i] = band[j][k]
                    if var_of[j] != usize::MAX && band[j][k] != 0.0 {
                        rowval.push(block * m + var_of[j]);
                        nzval.push(band[j][k]);
                    }
                }
            }
            colptr.push(rowval.len());
        }
    }
    let p_matrix = CscMatrix::new(2 * m, 2 * m, colptr, rowval, nzval);
    let q: Vec<f64> = (0..2)
        .flat_map(|c| movable.iter().map(move |&i| (c, i)))
        .map(|(c, i)| linear[c][i])
        .collect();
    // Constraints δ ≤ b and −δ ≤ b: A = [I; −I], one column per variable with two entries.
    let mut a_colptr = Vec::with_capacity(2 * m + 1);
    let mut a_rowval = Vec::with_capacity(4 * m);
    let mut a_nzval = Vec::with_capacity(4 * m);
    a_colptr.push(0);
    for v in 0..2 * m {
        a_rowval.extend([v, 2 * m + v]);
        a_nzval.extend([1.0, -1.0]);
        a_colptr.push(a_rowval.len());
    }
    let a_matrix = CscMatrix::new(4 * m, 2 * m, a_colptr, a_rowval, a_nzval);
    let bounds: Vec<f64> = (0..2)
        .flat_map(|_| (0..2).flat_map(|_| movable.iter().map(|&i| half_m[i])))
        .collect();
    let cones = [NonnegativeConeT(4 * m)];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: config.max_iterations,
        // Micrometre accuracy is plenty for a path.
        tol_gap_abs: 1e-6,
        tol_gap_rel: 1e-6,
        tol_feas: 1e-6,
        ..DefaultSettings::default()
    };
    let mut solver = match DefaultSolver::new(&p_matrix, &q, &a_matrix, &bounds, &cones, settings) {
        Ok(s) => s,
        Err(e) => return Err(e.to_string()),
    };
    solver.solve();
    let status = solver.solution.status;
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(format!("{status:?}"));
    }
    let delta = &solver.solution.x;
    let mut smoothed = points.to_vec();
    for (v, &i) in movable.iter().enumerate() {
        let b = half_m[i];
        smoothed[i].x_m += delta[v].clamp(-b, b);
        smoothed[i].y_m += delta[m + v].clamp(-b, b);
    }
    Ok((smoothed, solver.info.iterations))
}
