//! Scenes are valid homes: reachable rooms, furniture clear of walls and of each other, all six
//! classes across a set, files that round-trip and reject bad input.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on set-up errors")]

use std::collections::BTreeSet;

use lookaround_sim::scene::{RoomKind, rooms_reached};
use lookaround_sim::{AppearanceDomain, ObjectClass, Scene, SceneConfig, SceneSplit, SimError};

fn scene_set(split: SceneSplit, n: u64) -> Vec<Scene> {
    let cfg = SceneConfig::default();
    (0..n)
        .map(|i| Scene::generate(split.seed(i).unwrap(), &cfg).unwrap())
        .collect()
}

#[test]
fn every_room_is_reachable_from_the_start() {
    let cfg = SceneConfig::default();
    for scene in scene_set(SceneSplit::Train, 30) {
        let grid = scene.occupancy(cfg.grid_resolution_m, cfg.passage_clearance_m);
        let seen = grid
            .reachable_from([scene.start.x_m, scene.start.y_m])
            .expect("start is free");
        let reached = rooms_reached(&grid, &seen, &scene.rooms);
        assert!(
            reached.iter().all(|r| *r),
            "seed {}: rooms reached {reached:?}",
            scene.seed
        );
        assert!(scene.clearance_m([scene.start.x_m, scene.start.y_m]) >= cfg.passage_clearance_m);
    }
}

#[test]
fn homes_have_two_to_six_rooms_walls_doors_and_sometimes_corridors() {
    let scenes = scene_set(SceneSplit::Train, 40);
    let mut corridors = 0;
    let mut counts = BTreeSet::new();
    for s in &scenes {
        let rooms = s.rooms.iter().filter(|r| r.kind != RoomKind::Corridor).count();
        assert!((2..=6).contains(&rooms), "seed {}: {rooms} rooms", s.seed);
        counts.insert(rooms);
        corridors += usize::from(s.rooms.iter().any(|r| r.kind == RoomKind::Corridor));
        assert!(
            s.doors.len() >= s.rooms.len() - 1,
            "seed {}: doors form at least a spanning tree",
            s.seed
        );
        assert!(s.walls.len() >= 4);
        for (i, r) in s.rooms.iter().enumerate() {
            let shortest = (r.rect_m[2] - r.rect_m[0]).min(r.rect_m[3] - r.rect_m[1]);
            assert!(shortest >= 1.3, "seed {} room {i} is {shortest} m narrow", s.seed);
        }
    }
    assert!(counts.len() >= 4, "room counts vary: {counts:?}");
    assert!(corridors > 0, "some homes have a corridor");
}

#[test]
fn furniture_is_clear_of_walls_and_other_furniture_and_in_its_room() {
    for scene in scene_set(SceneSplit::Val, 25) {
        for o in &scene.objects {
            let room = &scene.rooms[o.room];
            for p in &o.parts {
                for q in p.prism.footprint.outline() {
                    assert!(
                        room.contains(q),
                        "seed {}: {} part outside its room",
                        scene.seed,
                        o.kind.name()
                    );
                }
                for w in &scene.walls {
                    assert!(
                        !w.footprint.overlaps(&p.prism.footprint, 0.0),
                        "seed {}: {} intersects a wall",
                        scene.seed,
                        o.kind.name()
                    );
                }
                assert!(p.prism.z0_m >= 0.0 && p.prism.z1_m <= scene.wall_height_m);
            }
            for other in scene.objects.iter().filter(|x| x.instance_id > o.instance_id) {
                assert!(
                    !o.bounds().overlaps(&other.bounds(), 0.0),
                    "seed {}: objects {} and {} overlap",
                    scene.seed,
                    o.instance_id,
                    other.instance_id
                );
            }
        }
        for (i, o) in scene.objects.iter().enumerate() {
            assert_eq!(usize::from(o.instance_id), i + 1);
        }
    }
}

#[test]
fn all_six_classes_and_distractors_occur_and_furniture_follows_rooms() {
    let scenes = scene_set(SceneSplit::Test, 20);
    let mut classes = BTreeSet::new();
    let mut distractors = 0;
    for s in &scenes {
        for o in &s.objects {
            match o.kind.class() {
                Some(c) => {
                    classes.insert(c);
                    let room = s.rooms[o.room].kind;
                    match c {
                        ObjectClass::Bed => assert_eq!(room, RoomKind::Bedroom),
                        ObjectClass::Toilet => assert_eq!(room, RoomKind::Bathroom),
                        ObjectClass::DiningTable => {
                            assert!(matches!(room, RoomKind::Kitchen | RoomKind::LivingRoom))
                        }
                        _ => {}
                    }
                }
                None => distractors += 1,
            }
        }
    }
    assert_eq!(classes.len(), 6, "classes seen: {classes:?}");
    assert!(
        distractors > scenes.len(),
        "{distractors} distractors in {} scenes",
        scenes.len()
    );
}

#[test]
fn scene_files_round_trip_and_bad_files_are_named_errors() {
    let dir = std::env::temp_dir().join(format!("lookaround_sim_scene_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = Scene::generate(42, &SceneConfig::default()).unwrap();
    let path = dir.join("scene.json");
    scene.save(&path).unwrap();
    assert_eq!(Scene::load(&path).unwrap(), scene);

    let text = std::fs::read_to_string(&path).unwrap();
    let unknown = dir.join("unknown.json");
    std::fs::write(&unknown, text.replacen("\"seed\"", "\"colour\": 1, \"seed\"", 1)).unwrap();
    assert!(matches!(Scene::load(&unknown), Err(SimError::SceneFormat { .. })));

    let mut broken = scene.clone();
    broken.objects[0].instance_id = 9;
    let bad_ids = dir.join("bad_ids.json");
    broken.save(&bad_ids).unwrap();
    let e = Scene::load(&bad_ids).unwrap_err();
    assert!(
        matches!(e, SimError::InvalidScene { .. }) && e.to_string().contains("instance_id"),
        "{e}"
    );

    assert!(matches!(
        Scene::load(&dir.join("missing.json")),
        Err(SimError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn restyling_changes_materials_not_geometry() {
    let cfg = SceneConfig::default();
    let a = Scene::generate(7, &cfg).unwrap();
    let mut b = a.clone();
    b.restyle(&AppearanceDomain::shifted());
    assert_eq!(a.walls, b.walls);
    assert_eq!(a.objects.len(), b.objects.len());
    let changed = a
        .objects
        .iter()
        .zip(&b.objects)
        .filter(|(x, y)| x.parts == y.parts && x.appearance != y.appearance)
        .count();
    assert_eq!(changed, a.objects.len());
    assert_eq!(b.appearance_domain, "shifted");
}

#[test]
fn config_rejects_unknown_keys_and_bad_values() {
    let err = toml::from_str::<SceneConfig>("rooms_max = 4\nflavour = 1\n").unwrap_err();
    assert!(err.to_string().contains("flavour"), "{err}");
    let cfg: SceneConfig = toml::from_str("rooms_min = 3\nrooms_max = 9\n").unwrap();
    let e = Scene::generate(1, &cfg).unwrap_err();
    assert!(e.to_string().contains("rooms_max"), "{e}");
}
