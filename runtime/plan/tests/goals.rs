//! Frontier detection and selection on hand-made grids, and the seeded random goal picker.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]

use lookaround_plan::{
    CellIx, FrontierConfig, Grid, PlanError, Planner, PlannerConfig, Point2, Pose2, RandomConfig,
    RandomGoals, frontier_clusters, frontier_goal, frontier_goal_avoiding,
};

const O: Point2 = Point2::new(0.0, 0.0);

fn point_robot() -> PlannerConfig {
    PlannerConfig {
        robot_radius_m: 0.0,
        corner_offset_m: 0.0,
        ..PlannerConfig::default()
    }
}

fn pose(x_m: f64, y_m: f64, yaw_rad: f64) -> Pose2 {
    Pose2 { x_m, y_m, yaw_rad }
}

/// Rows are drawn top (largest y) first; `cells` lists (x, y) from the bottom.
#[test]
fn frontier_cells_and_8_connected_clusters_are_exact() {
    let grid = Grid::from_ascii(
        "\
#########
#...#???#
#...#.?.#
#.....#.#
#??.....#
#########",
        1.0,
        O,
    )
    .unwrap();
    let clusters = frontier_clusters(&grid);
    let cells: Vec<Vec<CellIx>> = clusters.iter().map(|c| c.cells.clone()).collect();
    // Unknown cells: (5..=7, 4), (6, 3), (1..=2, 1). Free cells with an unknown 4-neighbour: (5, 3) and
    // (7, 3) beside the top-right pocket, two cells apart and so two clusters; (1, 2), (2, 2) and (3, 1)
    // around the bottom-left pair, one cluster since (2, 2) and (3, 1) touch diagonally.
    assert_eq!(
        cells,
        vec![vec![(3, 1), (1, 2), (2, 2)], vec![(5, 3)], vec![(7, 3)]],
        "{clusters:#?}"
    );
    assert_eq!(clusters[0].gain_cells(), 3);
    assert_eq!(clusters[0].representative, (2, 2));
}

#[test]
fn a_fully_explored_room_has_no_frontier() {
    let grid = Grid::from_ascii("#####\n#...#\n#...#\n#####", 1.0, O).unwrap();
    assert!(frontier_clusters(&grid).is_empty());
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let err = frontier_goal(&grid, &planner, pose(1.5, 1.5, 0.0), &FrontierConfig::default()).unwrap_err();
    assert_eq!(
        err,
        PlanError::NoFrontier {
            clusters: 0,
            min_cells: 8
        }
    );
}

/// A corridor with a big frontier far to the east and a small one near the start to the west.
fn corridor() -> Grid {
    Grid::from_ascii(
        "\
##????################????????
#.............................
#.............................
##############################",
        1.0,
        O,
    )
    .unwrap()
}

#[test]
fn frontier_goal_trades_gain_for_distance() {
    let grid = corridor();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let config = FrontierConfig {
        min_cluster_cells: 2,
        distance_floor_m: 0.5,
        approach_m: 1.5,
    };
    // Clusters: the top gap x = 2..=5 (4 cells in row y = 2) and the east block x = 22..=29 in row 2
    // plus the open east end (x = 29, rows 1..=2, outside counts as unknown).
    let goal = frontier_goal(&grid, &planner, pose(3.5, 1.5, 0.0), &config).unwrap();
    assert_eq!(goal.clusters.len(), 2);
    // Near the small one: 4 cells at ~1 m beats ~9 cells at ~20 m.
    assert_eq!(goal.gain_cells, 4);
    assert!(goal.goal.x_m < 6.0, "{goal:?}");
    // Far from both, closer to the big one: the big one wins.
    let goal = frontier_goal(&grid, &planner, pose(18.5, 1.5, 0.0), &config).unwrap();
    assert!(goal.gain_cells > 4);
    assert!(goal.goal.x_m > 20.0, "{goal:?}");
    assert!(goal.distance_m > 0.0 && goal.score > 0.0);
    // With a minimum size above 4, the small one is ignored even from next to it.
    let big_only = FrontierConfig {
        min_cluster_cells: 5,
        ..config
    };
    let goal = frontier_goal(&grid, &planner, pose(3.5, 1.5, 0.0), &big_only).unwrap();
    assert!(goal.goal.x_m > 20.0);
}

#[test]
fn goals_near_places_already_reached_are_avoided() {
    let grid = corridor();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let config = FrontierConfig {
        min_cluster_cells: 2,
        distance_floor_m: 0.5,
        approach_m: 1.5,
    };
    let start = pose(3.5, 1.5, 0.0);
    let near = frontier_goal(&grid, &planner, start, &config).unwrap();
    assert_eq!(near.gain_cells, 4);
    // Nothing to avoid: the same answer.
    assert_eq!(
        frontier_goal_avoiding(&grid, &planner, start, &config, &[]).unwrap(),
        near
    );
    // The robot stood at that goal and the small frontier stayed: a goal at least approach_m away.
    let other = frontier_goal_avoiding(&grid, &planner, start, &config, &[near.goal]).unwrap();
    assert!(other.goal.distance_m(near.goal) >= config.approach_m, "{other:?}");
    // The robot has been all along the west end: the big frontier far east is next.
    let west: Vec<Point2> = (0..8)
        .flat_map(|x| [1.5, 2.5].map(|y| Point2::new(0.5 + f64::from(x), y)))
        .collect();
    let next = frontier_goal_avoiding(&grid, &planner, start, &config, &west).unwrap();
    assert!(next.goal.x_m > 20.0, "{next:?}");
    // Avoiding that too: another goal at least approach_m from each, or no frontier left.
    let avoid: Vec<Point2> = west.iter().copied().chain([next.goal]).collect();
    match frontier_goal_avoiding(&grid, &planner, start, &config, &avoid) {
        Ok(g) => assert!(
            avoid.iter().all(|a| a.distance_m(g.goal) >= config.approach_m),
            "{g:?}"
        ),
        Err(e) => assert!(matches!(e, PlanError::NoFrontier { .. }), "{e:?}"),
    }
}

#[test]
fn unreachable_frontiers_are_skipped() {
    // The frontier on the right is behind a wall.
    let grid = Grid::from_ascii(
        "\
##########
#...#....?
#...#....?
##########",
        1.0,
        O,
    )
    .unwrap();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let config = FrontierConfig {
        min_cluster_cells: 1,
        ..FrontierConfig::default()
    };
    let err = frontier_goal(&grid, &planner, pose(1.5, 1.5, 0.0), &config).unwrap_err();
    assert_eq!(
        err,
        PlanError::NoFrontier {
            clusters: 1,
            min_cells: 1
        }
    );
    let goal = frontier_goal(&grid, &planner, pose(6.5, 1.5, 0.0), &config).unwrap();
    assert!(goal.goal.x_m > 5.0);
}

#[test]
fn random_goals_are_reachable_seeded_and_repeatable() {
    let grid = Grid::from_ascii(
        "\
############
#....#.....#
#....#.....#
#..........#
#....#.....#
############
#..........#
############",
        1.0,
        O,
    )
    .unwrap();
    let planner = Planner::new(&grid, point_robot()).unwrap();
    let start = pose(1.5, 3.5, 0.0);
    let draw = |seed| {
        let mut goals = RandomGoals::new(RandomConfig {
            seed,
            min_distance_m: 2.0,
        });
        (0..50)
            .map(|_| goals.next_goal(&planner, start).unwrap())
            .collect::<Vec<_>>()
    };
    let a = draw(7);
    assert_eq!(a, draw(7));
    assert_ne!(a, draw(8));
    for goal in &a {
        // In the start's room pair, never in the sealed bottom corridor, at least 2 m away.
        assert!(goal.y_m > 1.0, "{goal:?}");
        assert!(goal.distance_m(start.position()) >= 2.0);
        let path = planner.plan(start, *goal).unwrap();
        assert_eq!(path.raw.goal_snap_m, 0.0, "the goal needs no snapping");
    }
    // Every reachable region gets drawn eventually: both rooms appear.
    assert!(a.iter().any(|g| g.x_m > 6.0) && a.iter().any(|g| g.x_m < 5.0));
}
