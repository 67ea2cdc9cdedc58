//! The daemon's goal → plan → step loop as plain data, shared by `lookaround run` ([`crate::Daemon`], fed
//! by the ports) and `lookaround gym` (`lookaround_gym`, fed by the simulator in-process): steps counted
//! from the robot's motion, cells assumed free where the robot has been, the planner's grid cut from the
//! explored map, when to replan, and planning to the goal a goal source ([`crate::goals`]) chose.
//!
//! The loop reads the map only through its explored grid ([`ExploredView`]), so a test can hand it any
//! grid. Not for: ports, or messages beyond the GOAL it describes.

use std::f64::consts::{PI, TAU};
use std::time::Instant;

use lcm_types::lookaround::Goal;
use lookaround_map::{CELL_FREE, CELL_OCCUPIED, ExploredView, TopDownMaps};
use lookaround_plan::{Cell, Grid, Planner, Point2, Pose2};

use crate::config::DaemonConfig;
use crate::error::DaemonError;

/// What the loop counts.
#[derive(Debug, Default, Clone)]
pub struct NavCounters {
    pub steps: u64,
    pub replans: u64,
    pub replans_failed: u64,
    pub goals_reached: u64,
    pub paths_blocked: u64,
    pub last_replan_error: Option<String>,
}

/// A goal as the loop chose it, for summaries and pictures.
#[derive(Debug, Clone)]
pub struct ChosenGoal {
    pub goal: Point2,
    pub path: Vec<Point2>,
    /// Path length when chosen, metres.
    pub length_m: f64,
}

/// The loop's state between two frames.
#[derive(Debug)]
pub struct Navigator {
    config: DaemonConfig,
    pub counters: NavCounters,
    pub goals: Vec<ChosenGoal>,
    pub trajectory: Vec<Point2>,
    /// Explored-grid cells within `assume_free_radius_m` of where the robot has been, row-major like the
    /// map's explored grid; stamped as the robot moves, read by every replan.
    assumed_free: Vec<bool>,
    /// Where the last disc was stamped into `assumed_free`.
    last_stamp: Option<Point2>,
    /// Goals reached (frontier goals near these are not chosen again).
    reached: Vec<Point2>,
    current: Option<ChosenGoal>,
    steps_since_replan: u32,
    /// After a failed replan, the step count at which to try again.
    retry_at_step: u64,
    last_pose: Option<Pose2>,
    travelled_m: f64,
    turned_rad: f64,
    last_step_at: Instant,
    /// When the last replan was asked for (successful or not).
    last_replan_at: Option<Instant>,
    /// Whether the last replan failed.
    failing: bool,
}

const MAX_KEPT_GOALS: usize = 4096;
const MAX_TRAJECTORY: usize = 100_000;
/// The robot moves this far between two stamps of `assume_free_radius_m` discs, metres.
const STAMP_SPACING_M: f64 = 0.25;

impl Navigator {
    /// A loop that has seen nothing yet, for a map whose explored grid is `view` (it sizes the assumed-free
    /// mask).
    pub fn new(config: &DaemonConfig, view: &ExploredView<'_>) -> Self {
        Self {
            config: config.clone(),
            counters: NavCounters::default(),
            goals: Vec::new(),
            trajectory: Vec::new(),
            assumed_free: vec![false; view.state.len()],
            last_stamp: None,
            reached: Vec::new(),
            current: None,
            steps_since_replan: 0,
            retry_at_step: 0,
            last_pose: None,
            travelled_m: 0.0,
            turned_rad: 0.0,
            last_step_at: Instant::now(),
            last_replan_at: None,
            failing: false,
        }
    }

    /// Why the last replan failed, while no replan has succeeded since.
    pub fn replan_error(&self) -> Option<&str> {
        self.failing
            .then_some(self.counters.last_replan_error.as_deref())
            .flatten()
    }

    /// Time since the last replan was asked for (`None` before the first).
    pub fn since_replan(&self) -> Option<std::time::Duration> {
        self.last_replan_at.map(|t| t.elapsed())
    }

    /// Forgets the last pose, so the next one starts the motion count afresh: the pose teleported (a
    /// simulator restarted, odometry re-initialised) and the jump is not motion.
    pub fn forget_pose(&mut self) {
        self.last_pose = None;
        self.last_stamp = None;
    }

    /// Takes a reloaded configuration: later steps, replans and plans use it; the goal in hand, the
    /// trajectory and the assumed-free cells are kept.
    pub fn set_config(&mut self, config: &DaemonConfig) {
        self.config = config.clone();
    }

    /// The robot's pose in the map frame, once a frame was fused.
    pub fn pose(&self) -> Option<Pose2> {
        self.last_pose
    }

    /// Turns the robot's motion to `odom_from_base` (the pose of the frame just fused into the map whose
    /// explored grid is `view`) into policy steps: one per `step_distance_m` travelled or `step_turn_deg`
    /// turned, or per `step_period_s` of time where configured.
    pub fn count_steps(&mut self, view: &ExploredView<'_>, odom_from_base: &nalgebra::Isometry3<f64>) {
        let t = odom_from_base.translation.vector;
        let (_, _, yaw_rad) = odom_from_base.rotation.euler_angles();
        let pose = Pose2 {
            x_m: t.x,
            y_m: t.y,
            yaw_rad,
        };
        if let Some(last) = self.last_pose {
            self.travelled_m += last.position().distance_m(pose.position());
            let dyaw = (pose.yaw_rad - last.yaw_rad + PI).rem_euclid(TAU) - PI;
            self.turned_rad += dyaw.abs();
        }
        if self.trajectory.len() < MAX_TRAJECTORY {
            self.trajectory.push(pose.position());
        }
        self.stamp_assumed_free(view, pose.position());
        self.last_pose = Some(pose);
        let (step_m, step_rad) = (
            self.config.step_distance_m,
            self.config.step_turn_deg.to_radians(),
        );
        loop {
            if self.travelled_m >= step_m {
                self.travelled_m -= step_m;
            } else if self.turned_rad >= step_rad * 0.999 {
                self.turned_rad = (self.turned_rad - step_rad).max(0.0);
            } else if !(self.config.step_period_s > 0.0
                && self.last_step_at.elapsed().as_secs_f64() >= self.config.step_period_s)
            {
                break;
            }
            self.last_step_at = Instant::now();
            self.counters.steps += 1;
            self.steps_since_replan += 1;
        }
    }

    /// Whether it is time to ask the goal source again: no goal (and the retry step has come), the
    /// scheduled `replan_steps` are done, the goal is reached, or its path now crosses an occupied cell.
    /// Counts reached goals and blocked paths.
    pub fn wants_replan(&mut self, view: &ExploredView<'_>) -> bool {
        match &self.current {
            None => self.counters.steps >= self.retry_at_step,
            Some(_) if self.steps_since_replan >= self.config.replan_steps => true,
            Some(goal) => {
                // A goal that snapped to where the robot already stands (a policy pointing into space not
                // yet explored) is kept until the next scheduled replan, not "reached" at once.
                let reached = goal.length_m >= self.config.goal_reached_m
                    && self
                        .pose()
                        .is_some_and(|p| p.position().distance_m(goal.goal) < self.config.goal_reached_m);
                if reached {
                    self.counters.goals_reached += 1;
                    if self.reached.len() < MAX_KEPT_GOALS {
                        self.reached.push(goal.goal);
                    }
                }
                let blocked = !reached && path_blocked(view, &goal.path);
                if blocked {
                    self.counters.paths_blocked += 1;
                }
                reached || blocked
            }
        }
    }

    /// Asks `choose` for a goal (given the planner's grid, the planner, the robot's pose and the goals
    /// reached so far) and plans a path to it. `None` before the first frame. After a failure the loop has
    /// no goal and asks again one step later.
    pub fn replan<F>(&mut self, view: &ExploredView<'_>, choose: F) -> Option<Result<ChosenGoal, DaemonError>>
    where
        F: FnOnce(&Grid, &Planner, Pose2, &[Point2]) -> Result<Point2, DaemonError>,
    {
        let start = self.pose()?;
        let result = self.choose_and_plan(view, start, choose);
        self.steps_since_replan = 0;
        self.last_replan_at = Some(Instant::now());
        self.failing = result.is_err();
        match &result {
            Ok(chosen) => {
                self.counters.replans += 1;
                if self.goals.len() < MAX_KEPT_GOALS {
                    self.goals.push(chosen.clone());
                }
                self.current = Some(chosen.clone());
            }
            Err(e) => {
                self.counters.replans_failed += 1;
                self.counters.last_replan_error = Some(e.to_string());
                self.current = None;
                // Look again after the robot has moved (or turned) one step.
                self.retry_at_step = self.counters.steps + 1;
            }
        }
        Some(result)
    }

    fn choose_and_plan<F>(
        &self,
        view: &ExploredView<'_>,
        start: Pose2,
        choose: F,
    ) -> Result<ChosenGoal, DaemonError>
    where
        F: FnOnce(&Grid, &Planner, Pose2, &[Point2]) -> Result<Point2, DaemonError>,
    {
        let grid = self.plan_grid(view, start.position())?;
        let planner = Planner::new(&grid, self.config.planner.clone())?;
        let goal = choose(&grid, &planner, start, &self.reached)?;
        let path = planner.plan(start, goal)?;
        let goal = path.waypoints.last().copied().unwrap_or(goal);
        Ok(ChosenGoal {
            goal,
            length_m: path.length_m,
            path: path.waypoints,
        })
    }

    /// Marks the cells within `assume_free_radius_m` of `p`, once the robot has moved `STAMP_SPACING_M` since
    /// the last stamp (so the work per frame is one disc at most, and none while it stands still).
    fn stamp_assumed_free(&mut self, view: &ExploredView<'_>, p: Point2) {
        let (cell_m, n, min_xy_m) = (view.cell_m, view.side as i64, view.min_xy_m);
        if self.last_stamp.is_some_and(|s| s.distance_m(p) < STAMP_SPACING_M) {
            return;
        }
        self.last_stamp = Some(p);
        let r = (self.config.assume_free_radius_m / cell_m).round() as i64;
        let ci = ((p.x_m - min_xy_m[0]) / cell_m).floor() as i64;
        let cj = ((p.y_m - min_xy_m[1]) / cell_m).floor() as i64;
        for j in (cj - r).max(0)..=(cj + r).min(n - 1) {
            for i in (ci - r).max(0)..=(ci + r).min(n - 1) {
                if (i - ci).pow(2) + (j - cj).pow(2) <= r * r {
                    self.assumed_free[(j * n + i) as usize] = true;
                }
            }
        }
    }

    /// The explored space around the robot as the planner's grid.
    fn plan_grid(&self, view: &ExploredView<'_>, centre: Point2) -> Result<Grid, DaemonError> {
        let side = ((self.config.plan_window_m / view.cell_m).round() as usize).clamp(16, 4096);
        let i0 = ((centre.x_m - view.min_xy_m[0]) / view.cell_m).floor() as i64 - side as i64 / 2;
        let j0 = ((centre.y_m - view.min_xy_m[1]) / view.cell_m).floor() as i64 - side as i64 / 2;
        let n = view.side as i64;
        let mut cells = Vec::with_capacity(side * side);
        // Row by row: the window's columns that fall on the map, and unknown either side of them.
        let (i_lo, i_hi) = (i0.clamp(0, n), (i0 + side as i64).clamp(0, n));
        for j in j0..j0 + side as i64 {
            if !(0..n).contains(&j) || i_lo >= i_hi {
                cells.resize(cells.len() + side, Cell::Unknown);
                continue;
            }
            let row = (j * n) as usize;
            let (lo, hi) = (row + i_lo as usize, row + i_hi as usize);
            cells.resize(cells.len() + (i_lo - i0) as usize, Cell::Unknown);
            cells.extend(view.state[lo..hi].iter().zip(&self.assumed_free[lo..hi]).map(
                |(&state, &assumed_free)| match state {
                    CELL_FREE => Cell::Free,
                    CELL_OCCUPIED => Cell::Occupied,
                    // Unknown, but the robot has stood within assume_free_radius_m of it.
                    _ if assumed_free => Cell::Free,
                    _ => Cell::Unknown,
                },
            ));
            cells.resize(cells.len() + (i0 + side as i64 - i_hi) as usize, Cell::Unknown);
        }
        let origin = Point2::new(
            view.min_xy_m[0] + i0 as f64 * view.cell_m,
            view.min_xy_m[1] + j0 as f64 * view.cell_m,
        );
        Ok(Grid::new(side, side, view.cell_m, origin, cells)?)
    }
}

/// The map-frame point of a policy's goal `(u, v)` in [0, 1]² of the window `maps` was cut from: `u` along
/// the window's columns (world x), `v` along its rows (world y).
pub fn window_goal(maps: &TopDownMaps, u: f32, v: f32) -> Point2 {
    let side_m = maps.cell_m * maps.k as f64;
    Point2::new(
        maps.window_min_xy_m[0] + f64::from(u) * side_m,
        maps.window_min_xy_m[1] + f64::from(v) * side_m,
    )
}

/// The GOAL message of a chosen goal (odometry frame).
pub fn goal_message(chosen: &ChosenGoal, policy_name: &str, replan_count: u64, stamp_ns: i64) -> Goal {
    Goal {
        stamp_ns,
        frame_id: "odom".into(),
        x_m: chosen.goal.x_m,
        y_m: chosen.goal.y_m,
        num_waypoints: chosen.path.len() as i32,
        path_xy_m: chosen.path.iter().map(|p| [p.x_m, p.y_m]).collect(),
        policy_name: policy_name.into(),
        replan_count: replan_count as i64,
        steps_since_replan: 0,
    }
}

/// Whether a path now crosses a cell the map has seen occupied.
fn path_blocked(view: &ExploredView<'_>, path: &[Point2]) -> bool {
    path.windows(2).any(|w| {
        let (a, b) = (w[0], w[1]);
        let n = (a.distance_m(b) / (view.cell_m * 0.5)).ceil().max(1.0) as usize;
        (0..=n).any(|k| {
            let s = k as f64 / n as f64;
            let x = a.x_m + (b.x_m - a.x_m) * s;
            let y = a.y_m + (b.y_m - a.y_m) * s;
            view.at_m(x, y) == Some(CELL_OCCUPIED)
        })
    })
}
