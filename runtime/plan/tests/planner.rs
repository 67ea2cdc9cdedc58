//! The planner on hand-made grids: goal snapping, start handling, degenerate grids, configuration.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]

use lookaround_plan::{
    Cell, Grid, PlanError, Planner, PlannerConfig, Point2, Pose2, Search, Smoothing, SmoothingConfig,
};

const O: Point2 = Point2::new(0.0, 0.0);

fn pose(x_m: f64, y_m: f64) -> Pose2 {
    Pose2 {
        x_m,
        y_m,
        yaw_rad: 0.0,
    }
}

/// Radius 0: traversable = free, so expectations can be read off the drawing (1 m cells).
fn point_robot() -> PlannerConfig {
    PlannerConfig {
        robot_radius_m: 0.0,
        corner_offset_m: 0.0,
        node_merge_m: 1.0,
        ..PlannerConfig::default()
    }
}

const ROOM: &str = "\
#########
#.......#
#.......#
#...#...#
#...#...#
#...#...#
#.......#
#########";

#[test]
fn goal_in_an_obstacle_snaps_to_the_closest_reachable_cell() {
    let grid = Grid::from_ascii(ROOM, 1.0, O).unwrap();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    // The pillar is x = 4, y = 2..=4. A goal at (4.3, 3.5) lies in it; the closest free centre is (3.5, 3.5).
    let path = planner.plan(pose(1.5, 3.5), Point2::new(4.3, 3.5)).unwrap();
    assert_eq!(path.raw.goal, Point2::new(3.5, 3.5));
    assert!((path.raw.goal_snap_m - 0.8).abs() < 1e-9);
    assert_eq!(path.raw.search, Search::Direct);
    // A goal outside the grid (unknown) snaps to the nearest reachable centre inside.
    let path = planner.plan(pose(1.5, 3.5), Point2::new(20.0, 1.5)).unwrap();
    assert_eq!(path.raw.goal, Point2::new(7.5, 1.5));
    // A goal in free space stays where it is.
    let path = planner.plan(pose(1.5, 3.5), Point2::new(6.2, 3.1)).unwrap();
    assert_eq!(path.raw.goal, Point2::new(6.2, 3.1));
    assert_eq!(path.raw.goal_snap_m, 0.0);
    // Round the pillar's top or bottom: two corner nodes, and the path is the shorter way round.
    assert_eq!(
        path.raw.search,
        Search::VisibilityGraph { corner_nodes: 2 },
        "{:?}",
        path.raw.waypoints
    );
}

#[test]
fn goal_in_another_component_snaps_into_the_start_component() {
    let grid = Grid::from_ascii(
        "\
#######
#..#..#
#..#..#
#######",
        1.0,
        O,
    )
    .unwrap();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let path = planner.plan(pose(1.5, 1.5), Point2::new(5.5, 1.5)).unwrap();
    assert_eq!(path.raw.goal, Point2::new(2.5, 1.5));
    let strict = Planner::new(
        &grid,
        PlannerConfig {
            max_goal_snap_m: 1.0,
            ..point_robot()
        },
    )
    .unwrap();
    let err = strict.plan(pose(1.5, 1.5), Point2::new(5.5, 1.5)).unwrap_err();
    assert!(matches!(err, PlanError::GoalUnreachable { snap_m, .. } if (snap_m - 3.0).abs() < 1e-9));
    assert!(err.to_string().contains("max_goal_snap_m"), "{err}");
}

#[test]
fn unknown_space_is_never_crossed_even_when_it_is_the_shortcut() {
    // The direct line crosses the unknown gap in the wall; the path must go round through the door.
    let grid = Grid::from_ascii(
        "\
###########
#.........#
#.........#
####??#.###
#.........#
#.........#
###########",
        1.0,
        O,
    )
    .unwrap();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let path = planner.plan(pose(4.5, 1.5), Point2::new(4.5, 5.5)).unwrap();
    assert!(path.raw.waypoints.len() > 2);
    for w in path.waypoints.windows(2) {
        assert!(planner.segment_is_clear(w[0], w[1]));
    }
    assert!(
        path.raw.waypoints.iter().any(|p| p.x_m > 6.9),
        "goes through the door at x = 7: {:?}",
        path.raw.waypoints
    );
}

#[test]
fn start_errors_say_why() {
    let grid = Grid::from_ascii(ROOM, 1.0, O).unwrap();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    assert!(matches!(
        planner.plan(pose(-3.0, 1.0), Point2::new(2.5, 2.5)),
        Err(PlanError::StartOutsideGrid { .. })
    ));
    let err = planner.plan(pose(4.5, 3.5), Point2::new(2.5, 2.5)).unwrap_err();
    assert_eq!(
        err,
        PlanError::StartNotFree {
            x_m: 4.5,
            y_m: 3.5,
            ix: 4,
            iy: 3
        }
    );
    assert!(err.to_string().contains("not free"));
    assert!(matches!(
        planner.plan(pose(f64::NAN, 1.0), Point2::new(2.5, 2.5)),
        Err(PlanError::NotFinite { what: "start", .. })
    ));
    assert!(matches!(
        planner.plan(pose(1.5, 1.5), Point2::new(f64::INFINITY, 2.5)),
        Err(PlanError::NotFinite { what: "goal", .. })
    ));
}

#[test]
fn a_start_too_close_to_a_wall_escapes_first() {
    // 0.1 m cells; a 2 m × 1 m room; robot radius 0.2 m. The start hugs the left wall.
    let mut text = String::new();
    text.push_str(&"#".repeat(22));
    text.push('\n');
    for _ in 0..10 {
        text.push('#');
        text.push_str(&".".repeat(20));
        text.push_str("#\n");
    }
    text.push_str(&"#".repeat(22));
    let grid = Grid::from_ascii(&text, 0.1, O).unwrap();
    let config = PlannerConfig {
        robot_radius_m: 0.2,
        ..PlannerConfig::default()
    };
    let planner = Planner::new(&grid, config.clone()).unwrap();
    let path = planner.plan(pose(0.15, 0.6), Point2::new(1.8, 0.6)).unwrap();
    assert!(path.raw.start_escaped);
    assert_eq!(path.waypoints[0], Point2::new(0.15, 0.6));
    assert!(
        path.raw.waypoints[1].x_m >= 0.35,
        "escape cell has clearance: {:?}",
        path.raw.waypoints
    );
    // With no escape allowed it is an error.
    let strict = Planner::new(
        &grid,
        PlannerConfig {
            start_escape_m: 0.0,
            ..config
        },
    )
    .unwrap();
    assert!(matches!(
        strict.plan(pose(0.15, 0.6), Point2::new(1.8, 0.6)),
        Err(PlanError::StartInCollision { .. })
    ));
}

#[test]
fn degenerate_grids_give_errors_not_panics() {
    for cell in [Cell::Free, Cell::Occupied, Cell::Unknown] {
        let grid = Grid::new(1, 1, 0.05, O, vec![cell]).unwrap();
        for config in [point_robot(), PlannerConfig::default()] {
            let planner = Planner::new(&grid, config).unwrap();
            let result = planner.plan(pose(0.025, 0.025), Point2::new(0.025, 0.025));
            match cell {
                // A point robot on a single free cell is already there.
                Cell::Free if planner.config().robot_radius_m == 0.0 => {
                    let path = result.unwrap();
                    assert_eq!(path.raw.search, Search::Direct);
                    assert_eq!(path.length_m, 0.0);
                }
                Cell::Free => assert!(matches!(result, Err(PlanError::StartInCollision { .. }))),
                _ => assert!(matches!(result, Err(PlanError::StartNotFree { .. }))),
            }
            assert!(matches!(
                planner.plan(pose(5.0, 5.0), Point2::new(0.0, 0.0)),
                Err(PlanError::StartOutsideGrid { .. })
            ));
        }
    }
    let unknown = Grid::filled(200, 100, 0.05, Point2::new(-3.0, 7.0), Cell::Unknown).unwrap();
    let planner = Planner::new(&unknown, PlannerConfig::default()).unwrap();
    assert_eq!(planner.stats().traversable_cells, 0);
    assert_eq!(planner.stats().nodes, 0);
    assert!(matches!(
        planner.plan(pose(1.0, 9.0), Point2::new(2.0, 9.0)),
        Err(PlanError::StartNotFree { .. })
    ));
    // A one-row corridor narrower than the robot.
    let corridor = Grid::filled(50, 1, 0.05, O, Cell::Free).unwrap();
    let planner = Planner::new(&corridor, PlannerConfig::default()).unwrap();
    assert!(matches!(
        planner.plan(pose(0.5, 0.02), Point2::new(2.0, 0.02)),
        Err(PlanError::StartInCollision { .. })
    ));
}

#[test]
fn qp_smoothing_reports_what_was_used() {
    let grid = Grid::from_ascii(ROOM, 1.0, O).unwrap();
    let smooth_config = PlannerConfig {
        robot_radius_m: 0.0,
        corner_offset_m: 0.0,
        smoothing: SmoothingConfig {
            spacing_m: 0.25,
            max_deviation_m: 1.0,
            ..SmoothingConfig::default()
        },
        ..PlannerConfig::default()
    };
    let planner = Planner::new(&grid, smooth_config.clone()).unwrap();
    let path = planner.plan(pose(1.5, 3.5), Point2::new(6.5, 3.5)).unwrap();
    assert!(
        matches!(path.smoothing, Smoothing::Qp { .. }),
        "{:?}",
        path.smoothing
    );
    assert!(
        path.length_m <= path.raw.length_m + 1e-9,
        "smoothing does not lengthen a taut path much"
    );
    for w in path.waypoints.windows(2) {
        assert!(planner.segment_is_clear(w[0], w[1]));
    }
    let mut off = smooth_config;
    off.smoothing.enabled = false;
    let planner = Planner::new(&grid, off).unwrap();
    let path = planner.plan(pose(1.5, 3.5), Point2::new(6.5, 3.5)).unwrap();
    assert_eq!(path.smoothing, Smoothing::Disabled);
    assert_eq!(path.waypoints, path.raw.waypoints);
}

#[test]
fn config_reads_toml_with_defaults_and_rejects_unknown_keys() {
    let config: PlannerConfig =
        toml::from_str("robot_radius_m = 0.25\n[smoothing]\nspacing_m = 0.2\n").unwrap();
    assert_eq!(config.robot_radius_m, 0.25);
    assert_eq!(config.smoothing.spacing_m, 0.2);
    assert_eq!(config.node_merge_m, PlannerConfig::default().node_merge_m);
    let err = toml::from_str::<PlannerConfig>("robot_radius = 0.25\n").unwrap_err();
    assert!(err.to_string().contains("robot_radius"), "{err}");
    let err = toml::from_str::<PlannerConfig>("[smoothing]\nspcing_m = 1\n").unwrap_err();
    assert!(err.to_string().contains("spcing_m"), "{err}");
    let grid = Grid::from_ascii(ROOM, 1.0, O).unwrap();
    let bad = PlannerConfig {
        robot_radius_m: -1.0,
        ..PlannerConfig::default()
    };
    let err = Planner::new(&grid, bad).unwrap_err();
    assert_eq!(err.field, "robot_radius_m");
    assert!(err.to_string().contains("-1"), "{err}");
    let bad = PlannerConfig {
        smoothing: SmoothingConfig {
            max_points: 1,
            ..SmoothingConfig::default()
        },
        ..PlannerConfig::default()
    };
    assert_eq!(
        Planner::new(&grid, bad).unwrap_err().field,
        "smoothing.max_points"
    );
}
