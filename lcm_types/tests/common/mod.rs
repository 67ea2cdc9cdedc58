//! Deterministic example messages of every lookaround type and every fixture type, shared by the tests.

#![allow(dead_code, reason = "each test binary uses a different part")]

pub mod fixture_types;
pub mod reference_encoder;

use std::path::{Path, PathBuf};

use lcm_types::codec::{Field, JsonStyle};
use lcm_types::examples;
use lcm_types::lookaround::*;
use lcm_types::{DecodeError, Message};

use self::fixture_types::fixtures as fx;
use self::fixture_types::fixtures_other as fx_other;

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The parsed `.lcm` files of `dir` (relative to the workspace root).
pub fn schema(dir: &str) -> lcmgen::Schema {
    let dir = workspace_root().join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "lcm"))
        .collect();
    files.sort();
    let refs: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    let sources = lcmgen::read_files(&refs, |p| p.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
    lcmgen::load(sources).unwrap_or_else(|e| panic!("{e}"))
}

/// Every type of `schema` with its fingerprint and a decode + re-encode function, from the example cases
/// (which cover every type).
/// Decodes bytes as one type and encodes the result again.
pub type Reencode = fn(&[u8]) -> Result<Vec<u8>, DecodeError>;

pub fn types_with_codecs(
    schema: &lcmgen::Schema,
    cases: &[Case],
) -> Vec<(lcmgen::model::TypeName, u64, Reencode)> {
    schema
        .structs
        .iter()
        .map(|s| {
            let name = s.name.to_string();
            let fp = lcmgen::fingerprint::fingerprint(schema, &s.name).unwrap_or_else(|| panic!("{name}"));
            let case = cases
                .iter()
                .find(|c| c.type_name == name)
                .unwrap_or_else(|| panic!("no example of {name}"));
            (s.name.clone(), fp, case.reencode)
        })
        .collect()
}

/// One encoded example.
pub struct Case {
    pub type_name: &'static str,
    pub bytes: Vec<u8>,
    /// The value in full (every array element, exact floats), for rebuilding it in Python; `None` for the
    /// big frame, checked by decode and re-encode only.
    pub json: Option<serde_json::Value>,
    /// Decodes bytes as this case's type and encodes the result again.
    pub reencode: Reencode,
}

fn reencode<T: Message>(bytes: &[u8]) -> Result<Vec<u8>, DecodeError> {
    T::decode(bytes).map(|m| m.encode_to_vec())
}

fn case<T: Message + Field + PartialEq + std::fmt::Debug>(value: &T) -> Case {
    let bytes = value.encode_to_vec();
    assert_eq!(
        bytes.len(),
        value.encoded_size(),
        "encoded_size of {}",
        T::TYPE_NAME
    );
    assert_eq!(
        value.validate(),
        Ok(()),
        "example of {} is consistent",
        T::TYPE_NAME
    );
    assert_eq!(
        T::decode(&bytes).as_ref(),
        Ok(value),
        "Rust round trip of {}",
        T::TYPE_NAME
    );
    Case {
        type_name: T::TYPE_NAME,
        bytes,
        json: Some(value.to_json_with(&JsonStyle::FULL)),
        reencode: reencode::<T>,
    }
}

fn len<T>(v: &[T]) -> i32 {
    i32::try_from(v.len()).unwrap_or(i32::MAX)
}

pub fn lookaround_cases() -> Vec<Case> {
    let pose = Pose3 {
        position_m: [1.0, -2.5, 0.25],
        orientation_xyzw: [0.0, 0.0, 0.382_683_4, 0.923_879_5],
    };
    let mut unicode_frame = examples::rgbd_frame(3, 2, 9);
    unicode_frame.frame_id = "kamera_ø_相机_📷".into();
    unicode_frame.distortion_model = "none".into();
    unicode_frame.num_distortion = 0;
    unicode_frame.distortion.clear();
    let mut cov = [[0.0; 6]; 6];
    for (i, row) in cov.iter_mut().enumerate() {
        row[i] = 0.01 * (i + 1) as f64;
    }
    let odom = Odometry {
        stamp_ns: 1_700_000_000_123_456_789,
        frame_id: "odom".into(),
        child_frame_id: "base_link".into(),
        pose: pose.clone(),
        twist: Twist3 {
            linear_m_s: [0.25, 0.0, 0.0],
            angular_rad_s: [0.0, 0.0, -0.174_532_9],
        },
        pose_covariance: cov,
        twist_covariance: cov,
    };
    let dets = examples::detections(3, 5);
    let path = vec![[0.0, 0.0], [0.5, 0.25], [1.0, 1.0]];
    let goal = Goal {
        stamp_ns: 42,
        frame_id: "map".into(),
        x_m: 1.0,
        y_m: 1.0,
        num_waypoints: len(&path),
        path_xy_m: path,
        policy_name: "ppo_disagreement".into(),
        replan_count: 3,
        steps_since_replan: 17,
    };
    let counters = vec![
        Counter {
            name: "frames_fused".into(),
            value: 1200,
        },
        Counter {
            name: "dropped_no_pose".into(),
            value: 3,
        },
        Counter {
            name: "dropped_queue_full".into(),
            value: 0,
        },
    ];
    let stages = vec![
        StageLatency {
            name: "lift".into(),
            p50_ns: 1_200_000,
            p99_ns: 4_500_000,
            samples: 300,
        },
        StageLatency {
            name: "fuse".into(),
            p50_ns: 800_000,
            p99_ns: 2_000_000,
            samples: 300,
        },
    ];
    let status = Status {
        stamp_ns: 7,
        health: Status::HEALTH_DEGRADED,
        health_detail: "queue 95 % full — dropping".into(),
        frames_fused: 1200,
        frames_dropped: 3,
        num_counters: 3,
        counters,
        map_used_bytes: 100 << 20,
        map_budget_bytes: 512 << 20,
        queue_used_bytes: 3 << 30,
        queue_budget_bytes: 8 << 30,
        num_stages: 2,
        stages,
    };
    let object = |id: i32, class_id: i16| ObjectSummary {
        id,
        class_id,
        voxel_count: 250 + id,
        bbox_min_m: [0.5, 1.0, 0.0],
        bbox_max_m: [1.5, 2.0, 0.8],
        num_views: 12,
        num_scores: 7,
        mean_class_scores: vec![0.5, 0.2, 0.1, 0.05, 0.05, 0.05, 0.05],
        disagreement: 1.4,
    };
    let cells: Vec<f32> = (0..64).map(|i| if i % 9 == 0 { 1.4 } else { 0.0 }).collect();
    let dmap = DisagreementMap {
        stamp_ns: 99,
        frame_id: "map".into(),
        size_cells: 8,
        resolution_m: 0.1,
        origin_xy_m: [-0.4, -0.4],
        num_cells: len(&cells),
        disagreement: cells,
        explored: (0..64).map(|i| (i % 3) as f32 * 0.5).collect(),
        num_objects: 2,
        objects: vec![object(1, 0), object(2, 5)],
    };
    let snapshot_object = ObjectSnapshot {
        id: 1 << 40,
        class_id: 3,
        num_scores: 7,
        num_observations: 40,
        mean_class_scores: vec![0.1, 0.1, 0.1, 0.5, 0.1, 0.05, 0.05],
        num_samples: 2,
        sampled_class_scores: vec![
            vec![0.0, 0.2, 0.1, 0.6, 0.0, 0.05, 0.05],
            vec![0.2, 0.0, 0.1, 0.4, 0.2, 0.05, 0.05],
        ],
        entropy: 1.5,
        cosine: 0.1,
        euclidean: 0.3,
        count: 2.0,
        num_voxels: 3,
        voxels: vec![[10, -4, 0], [11, -4, 0], [11, -4, 1]],
    };
    let snapshot = MapSnapshot {
        stamp_ns: 1_700_000_000_000_000_001,
        frame_id: "odom".into(),
        reason: "session_end".into(),
        voxel_size_m: 0.05,
        num_classes: 7,
        class_names: [
            "couch",
            "potted_plant",
            "bed",
            "dining_table",
            "toilet",
            "tv",
            "background",
        ]
        .map(String::from)
        .to_vec(),
        score_kind: "entropy".into(),
        size_cells: 4,
        resolution_m: 0.1,
        origin_xy_m: [-0.2, 0.0],
        num_cells: 16,
        disagreement: (0..16).map(|i| i as f32 / 16.0).collect(),
        explored: (0..16).map(|i| (i % 2) as f32 * 0.5).collect(),
        agent_yaw_rad: -1.25,
        num_objects: 1,
        objects: vec![snapshot_object],
    };
    let mut cases = vec![
        case(&Pose3::default()),
        case(&pose),
        case(&Twist3 {
            linear_m_s: [1.0, 2.0, 3.0],
            angular_rad_s: [-1.0, -2.0, -3.0],
        }),
        case(&RgbdFrame::default()),
        case(&examples::rgbd_frame(4, 3, 1)),
        case(&unicode_frame),
        case(&odom),
        case(&Odometry::default()),
        case(&MaskRle::default()),
        case(&dets.detections[0].mask),
        case(&dets.detections[1]),
        case(&Detection::default()),
        case(&dets),
        case(&examples::detections(0, 6)),
        case(&goal),
        case(&Goal::default()),
        case(&status.counters[0]),
        case(&status.stages[0]),
        case(&status),
        case(&Status::default()),
        case(&dmap.objects[0]),
        case(&dmap),
        case(&DisagreementMap::default()),
        case(&snapshot.objects[0]),
        case(&snapshot),
        case(&MapSnapshot::default()),
    ];
    let mut big = case(&examples::rgbd_frame(640, 480, 2));
    big.json = None;
    cases.push(big);
    cases
}

pub fn fixture_cases() -> Vec<Case> {
    let prims = fx::Primitives {
        i8: i8::MIN,
        i16: -12345,
        i32: i32::MAX,
        i64: i64::MIN + 1,
        f32: -0.1,
        f64: std::f64::consts::E,
        text: "ünïcødé ✓ \u{1F600}".into(),
        flag: true,
        raw: 255,
        r#type: 3,
    };
    let arrays = fx::Arrays {
        n8: 2,
        n16: 3,
        n32: 1,
        n64: 0,
        fixed: [1.0, 2.0, 3.0, 4.0],
        named_fixed: [0.5; 3],
        var8: vec![-1, 1],
        var16: vec![10, 20, 30],
        var32: vec![0.25],
        var64: vec![],
        bytes: vec![0xab],
        flags: vec![true, false],
        names: vec!["".into(), "b".into(), "日本".into()],
        grid: vec![[1, 2, 3], [4, 5, 6]],
        cube: [
            vec![vec![1, 2], vec![3, 4], vec![5, 6]],
            vec![vec![-1, -2], vec![-3, -4], vec![-5, -6]],
        ],
        labels: [
            vec!["a".into(), "b".into()],
            vec!["c".into(), "d".into()],
            vec!["e".into(), "".into()],
        ],
        planes: [vec![1, 2], vec![254, 255]],
        a: [9.0, 8.0],
        b: 7.0,
        c: vec![6.0],
    };
    let point = |x: f64| fx_other::Point { x, y: -x };
    let inner = |n: usize| fx::Inner {
        n: i32::try_from(n).unwrap_or(0),
        tags: (0..n).map(|i| format!("tag{i}")).collect(),
        at: point(n as f64),
    };
    let nested = fx::Nested {
        stamp_ns: 123,
        one: inner(1),
        again: inner(0),
        count: 2,
        many: vec![inner(2), inner(3)],
        corners: [vec![point(1.0), point(2.0)], vec![point(3.0), point(4.0)]],
        prims: prims.clone(),
        nothings: vec![fx::Empty::default(), fx::Empty::default()],
    };
    let leaf = |label: &str| fx::Tree {
        label: label.into(),
        num_children: 0,
        children: vec![],
    };
    let tree = fx::Tree {
        label: "root".into(),
        num_children: 2,
        children: vec![
            leaf("a"),
            fx::Tree {
                label: "b".into(),
                num_children: 1,
                children: vec![leaf("b1")],
            },
        ],
    };
    let pong = fx::Pong {
        n: 1,
        pings: vec![fx::Ping {
            n: 1,
            pongs: vec![fx::Pong {
                n: 0,
                pings: vec![],
                root: leaf("x"),
            }],
        }],
        root: tree.clone(),
    };
    vec![
        case(&point(0.5)),
        case(&inner(2)),
        case(&prims),
        case(&fx::Primitives::default()),
        case(&fx::Consts { value: fx::Consts::C }),
        case(&arrays),
        case(&fx::Arrays::default()),
        case(&nested),
        case(&fx::Nested::default()),
        case(&tree),
        case(&pong),
        case(&fx::Ping::default()),
        case(&fx::Empty::default()),
        case(&fixture_types::Loose {
            x: 1,
            y: -1,
            values: [[1.0, 2.0], [3.0, 4.0]],
        }),
    ]
}
