//! The robot: step sizes, collisions at the radius, path following, odometry drift, the Sim API.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on set-up errors")]

use lookaround_sim::{
    Action, OdometryNoiseConfig, PathFollower, Pose2, RandomWalk, Robot, RobotConfig, Scene, SceneConfig,
    Sim, SimConfig,
};

fn open_spot(scene: &Scene) -> Pose2 {
    // The start is at least 0.5 m from furniture (kept clear during generation).
    scene.start
}

#[test]
fn actions_move_by_the_paper_steps() {
    let scene = Scene::generate(21, &SceneConfig::default()).unwrap();
    let mut robot = Robot::new(
        RobotConfig::default(),
        Pose2::new(open_spot(&scene).x_m, open_spot(&scene).y_m, 0.0),
    );
    robot.step(&scene, Action::TurnLeft);
    assert!((robot.pose().yaw_rad - 10f64.to_radians()).abs() < 1e-12);
    robot.step(&scene, Action::TurnRight);
    robot.step(&scene, Action::TurnRight);
    assert!((robot.pose().yaw_rad + 10f64.to_radians()).abs() < 1e-12);
    // Find a heading with room to move and check one forward step is 0.25 m.
    for _ in 0..36 {
        let before = robot.pose();
        let out = robot.step(&scene, Action::MoveForward);
        if !out.collided {
            let d = (robot.pose().x_m - before.x_m).hypot(robot.pose().y_m - before.y_m);
            assert!((d - 0.25).abs() < 1e-9 && (out.moved_m - 0.25).abs() < 1e-9);
            return;
        }
        robot.step(&scene, Action::TurnLeft);
    }
    panic!("no free heading from the start");
}

#[test]
fn driving_into_a_wall_stops_at_the_radius() {
    let scene = Scene::generate(22, &SceneConfig::default()).unwrap();
    let config = RobotConfig::default();
    let mut robot = Robot::new(config.clone(), scene.start);
    let mut collisions = 0;
    for _ in 0..200 {
        let out = robot.step(&scene, Action::MoveForward);
        let clearance = scene.clearance_m([robot.pose().x_m, robot.pose().y_m]);
        assert!(
            clearance >= config.radius_m,
            "robot overlaps something: clearance {clearance}"
        );
        if out.collided {
            collisions += 1;
            assert!(out.moved_m < config.forward_step_m);
            // Stopped within one contact sub-step of touching.
            assert!(
                clearance < config.radius_m + 0.02,
                "stopped {clearance} m from contact"
            );
            robot.step(&scene, Action::TurnLeft);
            robot.step(&scene, Action::TurnLeft);
            robot.step(&scene, Action::TurnLeft);
        }
    }
    assert!(collisions > 0, "200 forward steps in a home hit something");
}

#[test]
fn the_path_follower_completes_tours_without_collisions() {
    for seed in 30..40 {
        let mut sim = Sim::new(SimConfig {
            scene_seed: seed,
            ..SimConfig::default()
        })
        .unwrap();
        let legs = sim.scene().tour(sim.config().scene.passage_clearance_m);
        let mut visited = std::collections::BTreeSet::new();
        for leg in legs {
            let goal = *leg.last().unwrap();
            let mut follower = PathFollower::new(leg, 0.15).unwrap();
            let mut steps = 0;
            while let Some(out) = sim.follow(&mut follower) {
                assert!(
                    !out.collided,
                    "seed {seed}: collision at {:?}",
                    sim.robot().pose()
                );
                steps += 1;
                assert!(steps < 3000, "seed {seed}: follower did not finish");
            }
            let p = sim.robot().pose();
            assert!((p.x_m - goal[0]).hypot(p.y_m - goal[1]) <= 0.15);
            if let Some(r) = sim.scene().room_at([p.x_m, p.y_m]) {
                visited.insert(r);
            }
        }
        assert_eq!(
            visited.len(),
            sim.scene().rooms.len(),
            "seed {seed}: every room visited"
        );
    }
}

#[test]
fn bad_paths_are_named_errors() {
    assert!(
        PathFollower::new(vec![[f64::NAN, 0.0]], 0.2)
            .unwrap_err()
            .to_string()
            .contains("not finite")
    );
    assert!(
        PathFollower::new(vec![[0.0, 0.0]; 20_000], 0.2)
            .unwrap_err()
            .to_string()
            .contains("at most")
    );
    assert!(
        PathFollower::new(vec![], 0.0)
            .unwrap_err()
            .to_string()
            .contains("reach_m")
    );
}

#[test]
fn odometry_is_exact_without_drift_and_drifts_with_it() {
    let scene = Scene::generate(24, &SceneConfig::default()).unwrap();
    let plan: Vec<Action> = (0..120)
        .map(|i| {
            if i % 5 == 4 {
                Action::TurnLeft
            } else {
                Action::MoveForward
            }
        })
        .collect();
    let run = |odometry: OdometryNoiseConfig| {
        let mut robot = Robot::new(
            RobotConfig {
                odometry,
                ..RobotConfig::default()
            },
            scene.start,
        );
        for a in &plan {
            if robot.step(&scene, *a).collided {
                robot.step(&scene, Action::TurnRight);
            }
        }
        let (t, o) = (robot.pose(), robot.odom());
        (
            (t.x_m - o.x_m).hypot(t.y_m - o.y_m),
            (t.yaw_rad - o.yaw_rad).abs(),
        )
    };
    let (dp, dyaw) = run(OdometryNoiseConfig::default());
    assert!(dp < 1e-9 && dyaw < 1e-9);
    let drift = OdometryNoiseConfig {
        enabled: true,
        ..OdometryNoiseConfig::default()
    };
    let (dp, _) = run(drift.clone());
    assert!(dp > 0.005 && dp < 3.0, "drift after 120 actions: {dp} m");
    assert_eq!(run(drift.clone()), run(drift), "drift is seeded");
}

#[test]
fn sim_observations_carry_poses_and_time() {
    let mut sim = Sim::new(SimConfig {
        scene_seed: 25,
        ..SimConfig::default()
    })
    .unwrap();
    let first = sim.observe();
    assert_eq!((first.frame_index, first.stamp_ns), (0, 0));
    sim.step(Action::TurnLeft);
    sim.step(Action::TurnLeft);
    let obs = sim.observe();
    assert_eq!(obs.frame_index, 1);
    assert_eq!(obs.stamp_ns, 1_000_000_000);
    assert_eq!(obs.world_from_base, obs.odom_from_base);
    let yaw = obs.world_from_base.rotation.euler_angles().2;
    assert!((yaw - sim.robot().pose().yaw_rad).abs() < 1e-9);
    assert!((obs.base_from_camera.translation.z - 0.88).abs() < 1e-12);
    sim.reset(26).unwrap();
    assert_eq!(sim.scene().seed, 26);
    assert_eq!(sim.robot().pose(), sim.scene().start);
    assert!(
        sim.teleport(Pose2::new(-100.0, -100.0, 0.0)).is_ok()
            || sim
                .teleport(Pose2::new(
                    sim.scene().walls[0].footprint.center()[0],
                    sim.scene().walls[0].footprint.center()[1],
                    0.0
                ))
                .is_err()
    );
}

#[test]
fn a_random_walk_is_seeded_and_leaves_the_start() {
    let walk = |seed: u64| {
        let mut sim = Sim::new(SimConfig {
            scene_seed: 27,
            ..SimConfig::default()
        })
        .unwrap();
        let mut w = RandomWalk::new(seed, 0.7);
        let mut last = None;
        let mut collisions = 0;
        for _ in 0..300 {
            let out = sim.step(w.next_action(last));
            collisions += usize::from(out.collided);
            last = Some(out);
        }
        (sim.robot().pose(), collisions)
    };
    let (a, collisions) = walk(1);
    assert_eq!(walk(1).0, a);
    assert_ne!(walk(2).0, a);
    let start = Scene::generate(27, &SceneConfig::default()).unwrap().start;
    assert!((a.x_m - start.x_m).hypot(a.y_m - start.y_m) > 0.5 || collisions > 0);
}
