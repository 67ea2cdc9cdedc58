//! The goal loop as a library: when [`Navigator`] asks again (schedule, goal reached, path blocked, a
//! failed plan), and each [`GoalSource`], on the synthetic homes of `lookaround_plan`.

#![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose

use lookaround_daemon::navigate::ChosenGoal;
use lookaround_daemon::{DaemonConfig, DaemonError, GoalSource, Navigator, PolicyKind};
use lookaround_map::{CELL_FREE, CELL_OCCUPIED, CELL_UNKNOWN, ExploredView, MapConfig, SemanticMap};
use lookaround_plan::synthetic::{HomeSpec, home};
use lookaround_plan::{Cell, PlanError, Planner, Point2, Pose2};
use nalgebra::{Isometry3, Vector3};

/// A synthetic home as the map's explored grid.
struct World {
    state: Vec<u8>,
    side: usize,
    cell_m: f64,
    min_xy_m: [f64; 2],
}

impl World {
    fn home(seed: u64) -> Self {
        let grid = home(&HomeSpec {
            seed,
            ..HomeSpec::default()
        })
        .unwrap()
        .grid;
        let g = *grid.geometry();
        assert_eq!(g.width, g.height, "the loop's grid is square");
        let state = grid
            .cells()
            .iter()
            .map(|c| match c {
                Cell::Free => CELL_FREE,
                Cell::Occupied => CELL_OCCUPIED,
                Cell::Unknown => CELL_UNKNOWN,
            })
            .collect();
        Self {
            state,
            side: g.width,
            cell_m: g.resolution_m,
            min_xy_m: [g.origin_m.x_m, g.origin_m.y_m],
        }
    }

    fn view(&self) -> ExploredView<'_> {
        ExploredView {
            side: self.side,
            cell_m: self.cell_m,
            min_xy_m: self.min_xy_m,
            state: &self.state,
        }
    }

    /// The centre of the first cell (row by row) with free cells all around it for 0.5 m.
    fn clear_spot(&self) -> Point2 {
        let r = (0.5 / self.cell_m).ceil() as i64;
        let view = self.view();
        let n = self.side as i64;
        for j in r..n - r {
            for i in r..n - r {
                let clear = (-r..=r).all(|dj| (-r..=r).all(|di| view.get(i + di, j + dj) == Some(CELL_FREE)));
                if clear {
                    return Point2::new(
                        self.min_xy_m[0] + (i as f64 + 0.5) * self.cell_m,
                        self.min_xy_m[1] + (j as f64 + 0.5) * self.cell_m,
                    );
                }
            }
        }
        panic!("no clear spot in the home");
    }

    /// Marks the cell holding `p` occupied.
    fn occupy(&mut self, p: Point2) {
        let i = ((p.x_m - self.min_xy_m[0]) / self.cell_m).floor() as usize;
        let j = ((p.y_m - self.min_xy_m[1]) / self.cell_m).floor() as usize;
        self.state[j * self.side + i] = CELL_OCCUPIED;
    }
}

fn at(p: Point2, yaw_rad: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(p.x_m, p.y_m, 0.0), Vector3::z() * yaw_rad)
}

/// A loop that has seen the robot at `start` and planned to a goal of `kind`.
fn with_goal(
    kind: PolicyKind,
    world: &World,
    config: &DaemonConfig,
    start: Point2,
) -> (Navigator, ChosenGoal) {
    let view = world.view();
    let mut nav = Navigator::new(config, &view);
    nav.count_steps(&view, &at(start, 0.0));
    let map = SemanticMap::new(MapConfig::default()).unwrap();
    let mut source = GoalSource::open(kind, config, 128).unwrap();
    let chosen = nav
        .replan(&view, |grid, planner, start, reached| {
            Ok(source.choose(&map, grid, planner, start, reached)?.0)
        })
        .expect("the robot has a pose")
        .unwrap();
    (nav, chosen)
}

#[test]
fn the_loop_asks_first_then_after_replan_steps() {
    let world = World::home(1);
    let view = world.view();
    let config = DaemonConfig::default();
    let mut nav = Navigator::new(&config, &view);
    assert!(nav.wants_replan(&view), "no goal yet: ask");
    assert!(
        nav.replan(&view, |_, _, _, _| unreachable!()).is_none(),
        "no pose, no plan"
    );
    let start = world.clear_spot();
    let (mut nav, chosen) = with_goal(PolicyKind::Frontier, &world, &config, start);
    assert!(!chosen.path.is_empty() && chosen.length_m > 0.0);
    assert!(!nav.wants_replan(&view), "a fresh goal is kept");
    // Turning in place 10° is one step; the goal is asked again after replan_steps of them.
    for k in 1..=config.replan_steps {
        nav.count_steps(&view, &at(start, f64::from(k) * 10f64.to_radians()));
        assert_eq!(
            nav.wants_replan(&view),
            k == config.replan_steps,
            "after {k} steps"
        );
    }
    let c = &nav.counters;
    assert_eq!(
        (c.steps, c.replans, c.goals_reached, c.paths_blocked),
        (40, 1, 0, 0)
    );
}

#[test]
fn a_goal_reached_asks_again_and_is_counted() {
    let world = World::home(2);
    let view = world.view();
    let config = DaemonConfig {
        replan_steps: 100_000,
        ..DaemonConfig::default()
    };
    // A random goal lies at least `[daemon.random] min_distance_m` away (a frontier may be underfoot).
    let (mut nav, chosen) = with_goal(PolicyKind::Random, &world, &config, world.clear_spot());
    assert!(chosen.length_m >= config.goal_reached_m, "{chosen:?}");
    let near = Point2::new(chosen.goal.x_m + 0.5 * config.goal_reached_m, chosen.goal.y_m);
    nav.count_steps(&view, &at(near, 0.0));
    assert!(nav.wants_replan(&view));
    assert_eq!((nav.counters.goals_reached, nav.counters.paths_blocked), (1, 0));
}

#[test]
fn a_path_through_a_cell_now_occupied_asks_again() {
    let mut world = World::home(3);
    let config = DaemonConfig::default();
    let (mut nav, chosen) = with_goal(PolicyKind::Random, &world, &config, world.clear_spot());
    assert!(!nav.wants_replan(&world.view()));
    let (a, b) = (chosen.path[0], chosen.path[1]);
    world.occupy(Point2::new((a.x_m + b.x_m) / 2.0, (a.y_m + b.y_m) / 2.0));
    assert!(
        nav.wants_replan(&world.view()),
        "the path now crosses an occupied cell"
    );
    assert_eq!((nav.counters.paths_blocked, nav.counters.goals_reached), (1, 0));
}

#[test]
fn a_failed_replan_is_counted_and_retried_one_step_later() {
    let world = World::home(4);
    let view = world.view();
    let config = DaemonConfig::default();
    let start = world.clear_spot();
    let mut nav = Navigator::new(&config, &view);
    nav.count_steps(&view, &at(start, 0.0));
    let failed = nav.replan(&view, |_, _, _, _| {
        Err(DaemonError::Plan(PlanError::NoFrontier {
            clusters: 0,
            min_cells: 1,
        }))
    });
    assert!(matches!(failed, Some(Err(_))));
    let c = &nav.counters;
    assert_eq!((c.replans, c.replans_failed), (0, 1));
    assert!(
        c.last_replan_error
            .as_deref()
            .unwrap()
            .contains("no reachable frontier")
    );
    assert!(!nav.wants_replan(&view), "not before the robot moved a step");
    assert!(nav.replan_error().is_some(), "failing while no replan succeeded");
    nav.count_steps(&view, &at(start, 10f64.to_radians()));
    assert!(nav.wants_replan(&view), "one step later");
    let ok = nav.replan(&view, |_, _, p, _| Ok(p.position()));
    assert!(matches!(ok, Some(Ok(_))));
    assert!(nav.replan_error().is_none(), "a replan succeeded");
    assert!(nav.since_replan().is_some());
}

#[test]
fn a_pose_that_teleports_after_forget_pose_is_not_motion() {
    let world = World::home(2);
    let view = world.view();
    let config = DaemonConfig::default();
    let start = world.clear_spot();
    let far = Point2::new(start.x_m + 6.0, start.y_m);
    let mut nav = Navigator::new(&config, &view);
    nav.count_steps(&view, &at(start, 0.0));
    // Without a word, a 6 m jump is 24 steps of motion.
    nav.count_steps(&view, &at(far, 0.0));
    assert_eq!(nav.counters.steps, 24);
    // After an odometry history reset (the daemon calls forget_pose), the jump back is not.
    nav.forget_pose();
    nav.count_steps(&view, &at(start, 0.0));
    assert_eq!(nav.counters.steps, 24);
    nav.count_steps(&view, &at(Point2::new(start.x_m + 0.25, start.y_m), 0.0));
    assert_eq!(nav.counters.steps, 25, "motion after it counts again");
}

/// The goal `kind` (configured by `config`) chooses from `start` in home `seed`, and whether it was timed.
fn goal_of(kind: PolicyKind, config: &DaemonConfig, seed: u64, start: Point2) -> (Point2, bool) {
    let grid = home(&HomeSpec {
        seed,
        ..HomeSpec::default()
    })
    .unwrap()
    .grid;
    let planner = Planner::new(&grid, config.planner.clone()).unwrap();
    let map = SemanticMap::new(MapConfig::default()).unwrap();
    let mut source = GoalSource::open(kind, config, map.config().topdown.k).unwrap();
    assert_eq!(source.kind(), kind);
    let start = Pose2 {
        x_m: start.x_m,
        y_m: start.y_m,
        yaw_rad: 0.0,
    };
    let (goal, inference) = source.choose(&map, &grid, &planner, start, &[]).unwrap();
    if kind == PolicyKind::Onnx {
        // The network's goal is a point of the policy window, wherever that lies.
        let maps = map.topdown();
        let side_m = maps.cell_m * maps.k as f64;
        for (v, lo) in [
            (goal.x_m, maps.window_min_xy_m[0]),
            (goal.y_m, maps.window_min_xy_m[1]),
        ] {
            assert!((lo..=lo + side_m).contains(&v), "{goal:?} outside the window");
        }
    } else {
        let path = planner.plan(start, goal).unwrap();
        assert!(
            path.length_m > 0.0,
            "{kind:?}: {goal:?} is where the robot stands"
        );
        assert_eq!(grid.cell_at_point(goal), Cell::Free, "{kind:?}: {goal:?}");
    }
    (goal, inference.is_some())
}

#[test]
fn each_goal_source_gives_a_goal_of_its_kind_and_the_same_again_for_the_same_seed() {
    let start = World::home(5).clear_spot();
    let model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/policies/untrained.onnx"
    );
    let config = DaemonConfig {
        model_path: model.into(),
        ..DaemonConfig::default()
    };
    for kind in [PolicyKind::Frontier, PolicyKind::Random, PolicyKind::Onnx] {
        let (goal, timed) = goal_of(kind, &config, 5, start);
        assert_eq!(
            timed,
            kind == PolicyKind::Onnx,
            "{kind:?}: only the network is timed"
        );
        assert_eq!(goal_of(kind, &config, 5, start).0, goal, "{kind:?}");
    }
    let (random, _) = goal_of(PolicyKind::Random, &config, 5, start);
    assert!(random.distance_m(start) >= config.random.min_distance_m);
    let reseeded = DaemonConfig {
        random: lookaround_plan::RandomConfig {
            seed: 99,
            ..config.random.clone()
        },
        ..config.clone()
    };
    assert_ne!(goal_of(PolicyKind::Random, &reseeded, 5, start).0, random);
}
