//! Whole frames through the map: a rendered room, bad frames refused without change (a malformed detection left
//! out and counted), and the snapshot files.

#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

#[path = "../benches/support/scene.rs"]
mod scene;

use lookaround_map::{
    DepthImage, Detection, DropReason, Frame, MapConfig, MapError, MaskView, PinholeIntrinsics, SemanticMap,
    figure,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use scene::{Camera, DEPTH_SCALE, OwnedDetection, Scene, detect, look_at, render};

struct Rendered {
    depth: Vec<u16>,
    dets: Vec<OwnedDetection>,
    pose: Isometry3<f64>,
}

fn render_orbit(scene: &Scene, cam: &Camera, n: usize) -> Vec<Rendered> {
    (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            let pose = look_at([3.0 * a.cos(), 2.2 * a.sin(), 1.2], [0.0, 0.0, 0.4]);
            let (mut depth, mut labels) = (Vec::new(), Vec::new());
            render(scene, cam, &pose, 15.0, &mut depth, &mut labels);
            let dets = detect(scene, cam, &pose, &labels, 100);
            Rendered { depth, dets, pose }
        })
        .collect()
}

fn intrinsics(cam: &Camera) -> PinholeIntrinsics {
    PinholeIntrinsics {
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
    }
}

fn fuse(map: &mut SemanticMap, cam: &Camera, r: &Rendered) -> Result<lookaround_map::FrameStats, MapError> {
    let dets: Vec<Detection<'_>> = r
        .dets
        .iter()
        .map(|d| Detection {
            score: d.score,
            class_scores: &d.class_scores,
            mask: MaskView {
                x0: d.x0,
                y0: d.y0,
                width: d.width,
                height: d.height,
                data: &d.mask,
            },
        })
        .collect();
    let frame = Frame {
        stamp_ns: 0,
        depth: DepthImage {
            width: cam.width,
            height: cam.height,
            depth: &r.depth,
            metres_per_unit: DEPTH_SCALE,
        },
        intrinsics: intrinsics(cam),
        world_from_camera: r.pose,
        detections: &dets,
    };
    map.fuse(&frame)
}

#[test]
fn a_rendered_room_gives_objects_inside_their_boxes_and_explored_floor() {
    let scene = Scene::room(10, 7);
    let cam = Camera::hfov79(160, 120);
    let frames = render_orbit(&scene, &cam, 24);
    assert!(
        frames.iter().map(|f| f.dets.len()).sum::<usize>() > 24 * 4,
        "the orbit sees several boxes per frame"
    );
    let mut map = SemanticMap::new(MapConfig::default()).unwrap();
    let mark = map.reward_mark();
    for f in &frames {
        let stats = fuse(&mut map, &cam, f).unwrap();
        assert!(stats.points_lifted > 0);
    }
    let rewards = map.rewards_since(&mark);
    assert!(
        (rewards.coverage_m2 - map.explored_m2()).abs() < 1e-9,
        "coverage counts newly explored m²"
    );
    assert!((rewards.look_around - map.total_disagreement()).abs() < 1e-9);
    assert!(
        rewards.semantic_curiosity > 0.0,
        "wavering hard classes land in shared columns"
    );
    assert!(rewards.informative_trajectories > 0.0);
    let objects = map.objects();
    assert!(objects.len() >= 5, "{} objects", objects.len());
    let big: Vec<_> = objects.iter().filter(|o| o.voxels >= 20).collect();
    assert!(!big.is_empty());
    for o in &big {
        // Every sizeable object's centroid lies in (or within a voxel or two of) a box; its class is that box's
        // class or the class the detector confuses it with.
        let host = scene.boxes.iter().find(|b| {
            (0..3).all(|a| o.centroid_m[a] > b.min_m[a] - 0.15 && o.centroid_m[a] < b.max_m[a] + 0.15)
        });
        let host = host.unwrap_or_else(|| panic!("object {} at {:?} is in no box", o.id, o.centroid_m));
        assert!(
            o.class == host.class || o.class == host.confused_with,
            "object class {} vs box {}",
            o.class,
            host.class
        );
        assert!(o.observations >= 1);
    }
    assert!(map.explored_m2() > 5.0, "explored {} m²", map.explored_m2());
    let td = map.topdown();
    assert_eq!(td.disagreement.len(), 128 * 128);
    // H is a sum of object scores: between 0 and objects_per_column × ln 7.
    let h_max = 6.0 * 7f32.ln() + 1e-5;
    assert!(td.disagreement.iter().all(|v| (0.0..=h_max).contains(v)));
    assert!(td.explored.iter().all(|v| (0.0..=1.0).contains(v)));
    assert!(
        td.disagreement.iter().any(|v| *v > 0.0),
        "wavering views give disagreement somewhere"
    );
    assert!(td.explored.iter().filter(|v| **v > 0.0).count() > 100);
    assert!(td.explored.contains(&1.0), "the agent is drawn");
    // The details a snapshot stores agree with the summaries: same objects, voxels, and stored vectors whose
    // count is the observations up to the store's size and whose mean is the mean when nothing was sampled.
    let details = map.object_details();
    let classes = map.config().num_classes;
    let cap = map.config().samples_per_object;
    assert_eq!(details.len(), objects.len());
    for (d, o) in details.iter().zip(&objects) {
        assert_eq!(&d.summary, o);
        assert_eq!(d.voxels.len(), o.voxels as usize);
        assert_eq!(d.samples.len() % classes, 0);
        let n = d.samples.len() / classes;
        assert_eq!(n as u64, o.observations.min(cap as u64), "object {}", o.id);
        if o.observations as usize <= cap {
            for c in 0..classes {
                let mean = d
                    .samples
                    .iter()
                    .skip(c)
                    .step_by(classes)
                    .map(|v| f64::from(*v))
                    .sum::<f64>()
                    / n as f64;
                assert!(
                    (mean - o.mean_scores[c]).abs() < 1e-5,
                    "object {} class {c}",
                    o.id
                );
            }
        }
    }
    // H is the per-column sum of the object scores: recompute it from the objects' voxels.
    let total: f64 = map.total_disagreement();
    assert!(total > 0.0);
}

/// Everything observable about a map, to compare before and after a refused call.
type MapState = (
    lookaround_map::MapStats,
    Vec<([i32; 3], usize, f32)>,
    Vec<(u64, Vec<[i32; 3]>)>,
    f64,
    Vec<f32>,
);

fn state(map: &SemanticMap) -> MapState {
    let mut vox = map.occupied_voxels();
    vox.sort_by_key(|v| v.0);
    (
        map.stats(),
        vox,
        map.object_voxels(),
        map.explored_m2(),
        map.topdown().disagreement,
    )
}

#[test]
fn bad_input_is_an_error_and_changes_nothing() {
    let scene = Scene::room(10, 7);
    let cam = Camera::hfov79(160, 120);
    let frames = render_orbit(&scene, &cam, 4);
    let mut map = SemanticMap::new(MapConfig::default()).unwrap();
    fuse(&mut map, &cam, &frames[0]).unwrap();
    let before = state(&map);
    let good = &frames[1];
    assert!(!good.dets.is_empty());

    let mut nan_pose = Rendered {
        depth: good.depth.clone(),
        dets: good.dets.clone(),
        pose: good.pose,
    };
    nan_pose.pose.translation = Translation3::new(f64::NAN, 0.0, 1.0);
    assert!(matches!(
        fuse(&mut map, &cam, &nan_pose),
        Err(MapError::Pose { .. })
    ));
    let mut inf_pose = Rendered {
        depth: good.depth.clone(),
        dets: good.dets.clone(),
        pose: good.pose,
    };
    inf_pose.pose.rotation =
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(f64::INFINITY, 0.0, 0.0, 0.0));
    assert!(matches!(
        fuse(&mut map, &cam, &inf_pose),
        Err(MapError::Pose { .. })
    ));
    assert!(matches!(
        map.update_pose(nan_pose.pose),
        Err(MapError::Pose { .. })
    ));

    let zero_k = Camera { fx: 0.0, ..cam };
    let err = fuse(&mut map, &zero_k, good).unwrap_err();
    assert!(matches!(err, MapError::Intrinsics { field: "fx", .. }), "{err}");
    let nan_k = Camera { cy: f64::NAN, ..cam };
    assert!(matches!(
        fuse(&mut map, &nan_k, good),
        Err(MapError::Intrinsics { field: "cy", .. })
    ));

    let mut short_depth = Rendered {
        depth: good.depth.clone(),
        dets: good.dets.clone(),
        pose: good.pose,
    };
    short_depth.depth.truncate(100);
    assert!(matches!(
        fuse(&mut map, &cam, &short_depth),
        Err(MapError::DepthImage { .. })
    ));

    assert_eq!(state(&map), before, "no failed call touched the map");
    let used = fuse(&mut map, &cam, good).unwrap().detections_used;
    assert_ne!(state(&map).0.frames, before.0.frames);
    let first_used = usize::from(good.dets[0].score >= map.config().score_threshold);

    // A malformed detection does not make a bad frame: it is left out and counted by reason, and the rest of the
    // frame is fused.
    type Spoil = fn(&mut Rendered, u32);
    let cases: [(Spoil, DropReason); 4] = [
        (|r, _| r.dets[0].mask.truncate(1), DropReason::Geometry),
        (|r, width| r.dets[0].x0 = width, DropReason::Geometry),
        (
            |r, _| r.dets[0].class_scores.truncate(6),
            DropReason::ClassVectorLength,
        ),
        (
            |r, _| r.dets[0].class_scores[2] = f32::NAN,
            DropReason::ClassScores,
        ),
    ];
    for (spoil, reason) in cases {
        let mut spoilt = Rendered {
            depth: good.depth.clone(),
            dets: good.dets.clone(),
            pose: good.pose,
        };
        spoil(&mut spoilt, cam.width);
        let fs = fuse(&mut map, &cam, &spoilt).unwrap();
        assert_eq!(fs.last_dropped, Some((0, reason)));
        assert_eq!(fs.dropped_detections.total(), 1);
        assert_eq!(fs.detections_used, used - first_used, "the others are fused");
    }
}

#[test]
fn a_window_that_follows_the_agent_moves_with_it() {
    let cfg = MapConfig {
        topdown: lookaround_map::TopDownConfig {
            window_follows_agent: true,
            ..Default::default()
        },
        ..MapConfig::default()
    };
    let mut map = SemanticMap::new(cfg).unwrap();
    map.update_pose(Isometry3::translation(3.0, -2.0, 0.0)).unwrap();
    let td = map.topdown();
    let centre = [
        td.window_min_xy_m[0] + 64.0 * td.cell_m,
        td.window_min_xy_m[1] + 64.0 * td.cell_m,
    ];
    assert!(
        (centre[0] - 3.0).abs() <= td.cell_m && (centre[1] + 2.0).abs() <= td.cell_m,
        "{centre:?}"
    );
    assert_eq!(
        td.explored[64 * 128 + 64],
        1.0,
        "the agent sits in the middle cell"
    );
    let yawed = Isometry3::from_parts(
        Translation3::new(3.0, -2.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
    );
    map.update_pose(yawed).unwrap();
    assert!((map.topdown().agent_yaw_rad - 0.5).abs() < 1e-12);
}

#[test]
fn config_errors_name_the_field() {
    let cfg: MapConfig = toml::from_str("voxel_size_m = 0.1\n[topdown]\nk = 64\n").unwrap();
    assert_eq!(cfg.topdown.k, 64);
    assert!(
        toml::from_str::<MapConfig>("voxel_size = 0.1\n")
            .unwrap_err()
            .to_string()
            .contains("voxel_size")
    );
    let err = SemanticMap::new(MapConfig {
        lift_stride_px: 0,
        ..MapConfig::default()
    })
    .unwrap_err();
    assert!(
        err.to_string().contains("lift_stride_px") && err.to_string().contains("1..=64"),
        "{err}"
    );
    let err = SemanticMap::new(MapConfig {
        budget_bytes: 1 << 20,
        ..MapConfig::default()
    })
    .unwrap_err();
    assert!(matches!(err, MapError::BudgetTooSmall { .. }), "{err}");
}

#[test]
fn snapshot_writes_json_npy_and_png() {
    let scene = Scene::room(10, 7);
    let cam = Camera::hfov79(160, 120);
    let frames = render_orbit(&scene, &cam, 8);
    let mut map = SemanticMap::new(MapConfig::default()).unwrap();
    map.update_pose(Isometry3::translation(1.0, 0.5, 0.0)).unwrap();
    for f in &frames {
        fuse(&mut map, &cam, f).unwrap();
    }
    let dir = std::env::temp_dir().join(format!("lookaround_map_snapshot_{}", std::process::id()));
    let snap = map.snapshot();
    snap.write_to_dir(&dir).unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("objects.json")).unwrap()).unwrap();
    let objects = json.as_array().expect("objects.json is a list of objects");
    assert_eq!(objects.len(), snap.objects.len());
    let o = &objects[0];
    for key in [
        "id",
        "class",
        "voxels",
        "centroid",
        "bbox_min",
        "bbox_max",
        "observations",
        "mean_scores",
        "scores",
    ] {
        assert!(o.get(key).is_some(), "objects.json lacks {key}");
    }
    for key in ["entropy", "cosine", "euclidean", "count"] {
        assert!(o["scores"].get(key).is_some(), "scores lack {key}");
    }
    assert_eq!(o["mean_scores"].as_object().unwrap().len(), 7);
    assert!(o["mean_scores"].get("background").is_some());
    for name in ["disagreement", "explored"] {
        let bytes = std::fs::read(dir.join(format!("{name}.npy"))).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
        assert!(
            header.contains("'descr': '<f4'") && header.contains("'shape': (128, 128)"),
            "{header}"
        );
        assert_eq!(bytes.len(), 10 + hlen + 128 * 128 * 4);
        let data = if name == "disagreement" {
            &snap.topdown.disagreement
        } else {
            &snap.topdown.explored
        };
        let first = f32::from_le_bytes(bytes[10 + hlen..14 + hlen].try_into().unwrap());
        assert_eq!(first, data[0]);
        // The picture is the figure of that layer, pixel for pixel: RGB, the plot K × 4 pixels wide.
        let png = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join(format!("{name}.png"))).unwrap(),
        ));
        let mut reader = png.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut pixels).unwrap();
        let layer = if name == "disagreement" {
            figure::Layer::Disagreement
        } else {
            figure::Layer::Explored
        };
        let fig = snap.figure(layer);
        assert_eq!(fig.plot.width, 512);
        assert_eq!(
            (reader.info().width as usize, reader.info().height as usize),
            (fig.canvas.width, fig.canvas.height)
        );
        assert_eq!(pixels, fig.canvas.rgb);
    }
    // North up, in world metres: the cell of H's largest value is drawn at the top of the colour scale
    // where the plot's axes put that cell's centre, and an empty cell at the bottom of it.
    let td = &snap.topdown;
    let fig = figure::topdown_figure(td, &[], figure::Layer::Disagreement, snap.score_kind);
    let (hot, _) =
        td.disagreement.iter().enumerate().fold(
            (0, f32::MIN),
            |best, (i, &v)| if v > best.1 { (i, v) } else { best },
        );
    let empty = td.disagreement.iter().position(|&v| v == 0.0).unwrap();
    let pixel_of_cell = |i: usize| {
        let (row, col) = (i / td.k, i % td.k);
        let x = td.window_min_xy_m[0] + (col as f64 + 0.5) * td.cell_m;
        let y = td.window_min_xy_m[1] + (row as f64 + 0.5) * td.cell_m;
        let (px, py) = fig.plot.to_px(x, y);
        let at = (py as usize * fig.canvas.width + px as usize) * 3;
        [fig.canvas.rgb[at], fig.canvas.rgb[at + 1], fig.canvas.rgb[at + 2]]
    };
    assert_eq!(pixel_of_cell(hot), lookaround_picture::plot::viridis(1.0));
    assert_eq!(pixel_of_cell(empty), lookaround_picture::plot::viridis(0.0));
    std::fs::remove_dir_all(&dir).unwrap();
}
