//! Frontier detection and selection on hand-made grids, and the seeded random goal picker.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]

use lookaround_plan::synthetic::{HomeSpec, home};
use lookaround_plan::{
    CellIx, DistanceField, FrontierConfig, FrontierGoal, Grid, PlanError, Planner, PlannerConfig, Point2,
    Pose2, RandomConfig, RandomGoals, frontier_clusters, frontier_goal, frontier_goal_avoiding,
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

/// The frontier goal as the whole-window rule states it: every cell around each sampled cluster cell tested
/// on its own, reachability and travel distance from a [`DistanceField`] grown over the whole window. The
/// picker prunes all three; it must give exactly this answer.
fn frontier_goal_by_the_rule(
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
    let mut best: Option<(f64, f64, usize, CellIx, f64)> = None;
    for (k, cluster) in clusters.iter().enumerate() {
        if cluster.gain_cells() < config.min_cluster_cells {
            continue;
        }
        big += 1;
        let stride = cluster.cells.len().div_ceil(64).max(1);
        let samples =
            std::iter::once(cluster.representative).chain(cluster.cells.iter().copied().step_by(stride));
        let mut approach: Option<(f64, CellIx)> = None;
        for (sx, sy) in samples {
            let anchor = g.center_of((sx, sy));
            for y in (sy as i64 - reach).max(0)..=(sy as i64 + reach).min(g.height as i64 - 1) {
                for x in (sx as i64 - reach).max(0)..=(sx as i64 + reach).min(g.width as i64 - 1) {
                    let c = (x as usize, y as usize);
                    if g.center_of(c).distance_m(anchor) > config.approach_m || field.distance_m(c).is_none()
                    {
                        continue;
                    }
                    let centre = g.center_of(c);
                    if avoid.iter().any(|a| a.distance_m(centre) < config.approach_m) {
                        continue;
                    }
                    let d_rep = centre.distance_m(g.center_of(cluster.representative));
                    if approach.is_none_or(|(d, _)| d_rep < d) {
                        approach = Some((d_rep, c));
                    }
                }
            }
        }
        let Some((_, cell)) = approach else { continue };
        let distance_m = field.distance_m(cell).unwrap();
        let score = cluster.gain_cells() as f64 / distance_m.max(config.distance_floor_m);
        let to = g.center_of(cell);
        let heading = (to.y_m - start.y_m).atan2(to.x_m - start.x_m);
        let w = (heading - start.yaw_rad).rem_euclid(std::f64::consts::TAU);
        let turn = if w > std::f64::consts::PI {
            w - std::f64::consts::TAU
        } else {
            w
        }
        .abs();
        if best.is_none_or(|(s, t, ..)| score > s || (score == s && turn < t)) {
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

#[test]
fn the_pruned_frontier_picker_gives_the_rules_goal() {
    let mut compared = 0;
    for seed in 0..6 {
        let home = home(&HomeSpec {
            seed,
            side_m: 12.0,
            unknown_per_room: 3,
            ..HomeSpec::default()
        })
        .unwrap();
        let planner = Planner::new(&home.grid, PlannerConfig::default()).unwrap();
        let g = *home.grid.geometry();
        let traversable: Vec<CellIx> = (0..g.len())
            .map(|i| g.cell_of_index(i))
            .filter(|&c| planner.is_traversable(c))
            .collect();
        for draw in 0..6u64 {
            let pick = |k: u64| {
                traversable[((seed * 7919 + draw * 104_729 + k * 15_485_863) as usize) % traversable.len()]
            };
            let s = g.center_of(pick(0));
            let start = pose(s.x_m, s.y_m, draw as f64 - 2.5);
            // Nothing avoided, then places reached scattered over the home (some near frontiers).
            let avoid: Vec<Point2> = (1..=draw * 3).map(|k| g.center_of(pick(k))).collect();
            for config in [
                FrontierConfig::default(),
                FrontierConfig {
                    min_cluster_cells: 2,
                    distance_floor_m: 2.0,
                    approach_m: 0.25, // offsets (3, 4) lie on the circle: rounding decides them
                },
            ] {
                let pruned = frontier_goal_avoiding(&home.grid, &planner, start, &config, &avoid);
                let rule = frontier_goal_by_the_rule(&home.grid, &planner, start, &config, &avoid);
                assert_eq!(pruned, rule, "home seed {seed}, draw {draw}, {config:?}");
                compared += usize::from(rule.is_ok());
            }
        }
    }
    assert!(compared > 50, "only {compared} of 72 cases had a frontier goal");
}

#[test]
fn of_two_approach_cells_as_near_the_first_the_rule_meets_wins() {
    // One unknown cell in a room: its four free neighbours are the cluster, the representative is the one
    // below it, (4, 2). With a clearance of half a cell, the traversable cells are columns 2 to 6 of rows 2..=6
    // but not the 3 × 3 around the unknown one; (2, 2) and (6, 2) are both exactly 2 m from the representative, on its disc's circle.
    let grid = Grid::from_ascii(
        "\
#########
#.......#
#.......#
#.......#
#.......#
#...?...#
#.......#
#.......#
#########",
        1.0,
        O,
    )
    .unwrap();
    let config = PlannerConfig {
        robot_radius_m: 0.5,
        corner_offset_m: 0.0,
        ..PlannerConfig::default()
    };
    let planner = Planner::new(&grid, config).unwrap();
    let frontier = FrontierConfig {
        min_cluster_cells: 4,
        distance_floor_m: 0.5,
        approach_m: 2.0,
    };
    for start in [pose(2.5, 4.5, 0.0), pose(6.5, 4.5, 0.0), pose(6.5, 2.5, 3.0)] {
        let goal = frontier_goal(&grid, &planner, start, &frontier).unwrap();
        assert_eq!(goal.clusters[goal.cluster].representative, (4, 2));
        // The representative's disc is met first, in scan order: (2, 2) before (6, 2), wherever the robot is.
        assert_eq!(goal.goal, Point2::new(2.5, 2.5), "from {start:?}");
        assert_eq!(
            Ok(goal),
            frontier_goal_by_the_rule(&grid, &planner, start, &frontier, &[])
        );
    }
}
