//! A real recorded session: the simulator and the daemon in lockstep (`lookaround_gym::demo`, in-process
//! `memq://` carrier) explore a test home for 60 steps while the frame queue records and the simulator
//! writes its truth; the session is reconciled, the dataset read back and decoded, and the labels scored
//! against the renderer's instances.

#![allow(clippy::unwrap_used, clippy::expect_used)] // reason: tests fail loudly on purpose

use std::path::Path;

use lookaround_gym::demo::{Carrier, Demo, DemoSections};
use lookaround_map::MapConfig;
use lookaround_queue::{KeyframeConfig, QueueConfig};
use lookaround_reconcile::quality::Truth;
use lookaround_reconcile::{ReconcileConfig, Settings, reconcile};
use lookaround_sim::SceneSplit;
use serde_json::Value;

const STEPS: u64 = 60;

/// Records one session into `dir/queue` and its truth into `dir/truth`.
fn record(dir: &Path) {
    let mut sections = DemoSections::default();
    sections.sim.scene_seed = SceneSplit::Test.seed(0).unwrap();
    sections.sim.camera.width = 320;
    sections.sim.camera.height = 240;
    sections.queue = Some(QueueConfig {
        dir: dir.join("queue"),
        keyframe: KeyframeConfig {
            max_rate_hz: 100.0,
            ..KeyframeConfig::default()
        },
        ..QueueConfig::default()
    });
    let mut demo = Demo::new(sections, Carrier::Memq, &dir.join("demo")).unwrap();
    demo.write_truth(&dir.join("truth")).unwrap();
    for step in 0..STEPS {
        demo.step(step).unwrap();
    }
    demo.finish(STEPS, &dir.join("demo")).unwrap();
}

/// COCO's compressed RLE string back to counts (the inverse of pycocotools' `rleToString`).
fn counts_of(s: &str) -> Vec<i64> {
    let b = s.as_bytes();
    let (mut counts, mut p) = (Vec::<i64>::new(), 0);
    while p < b.len() {
        let (mut x, mut k) = (0i64, 0);
        loop {
            let c = i64::from(b[p]) - 48;
            x |= (c & 0x1f) << (5 * k);
            let more = c & 0x20 != 0;
            p += 1;
            k += 1;
            if !more {
                if c & 0x10 != 0 {
                    x |= -1 << (5 * k);
                }
                break;
            }
        }
        if counts.len() > 2 {
            x += counts[counts.len() - 2];
        }
        counts.push(x);
    }
    counts
}

#[test]
fn a_recorded_session_reconciles_into_a_dataset_that_beats_the_floor() {
    let tmp = tempfile::tempdir().unwrap();
    record(tmp.path());
    let sessions = lookaround_queue::sessions(&tmp.path().join("queue")).unwrap();
    assert_eq!(sessions.len(), 1);
    let truth = Truth::load(&tmp.path().join("truth")).unwrap();
    assert_eq!(truth.frames() as u64, STEPS);
    let (reconcile_cfg, map) = (ReconcileConfig::default(), MapConfig::default());
    let settings = Settings {
        reconcile: &reconcile_cfg,
        map: &map,
        record_limit_bytes: QueueConfig::default().record_limit_bytes(),
        truth: Some(&truth),
    };
    let out = tmp.path().join("dataset");
    let report = reconcile(&sessions, &out, &settings).unwrap();
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    let s = &report.sessions[0];
    assert_eq!(s.skipped, 0, "{}", s.summary);
    assert_eq!(s.summary["snapshot"]["reason"], "session_end");

    // The dataset reads back: every image exists, every mask decodes to its area and box.
    let coco: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("annotations.json")).unwrap()).unwrap();
    let images = coco["images"].as_array().unwrap();
    let annotations = coco["annotations"].as_array().unwrap();
    assert!(images.len() >= 10, "{} keyframes in {STEPS} steps", images.len());
    assert!(!annotations.is_empty());
    assert_eq!(coco["categories"].as_array().unwrap().len(), 6);
    for im in images {
        assert!(
            out.join("images")
                .join(im["file_name"].as_str().unwrap())
                .is_file()
        );
    }
    for a in annotations {
        let seg = &a["segmentation"];
        let (h, w) = (seg["size"][0].as_i64().unwrap(), seg["size"][1].as_i64().unwrap());
        let counts = counts_of(seg["counts"].as_str().unwrap());
        assert_eq!(counts.iter().sum::<i64>(), w * h);
        let (mut at, mut area, mut cols) = (0i64, 0i64, Vec::new());
        for (i, c) in counts.iter().enumerate() {
            if i % 2 == 1 {
                area += c;
                cols.push(at / h);
                cols.push((at + c - 1) / h);
            }
            at += c;
        }
        assert_eq!(area, a["area"].as_i64().unwrap());
        let bbox = a["bbox"].as_array().unwrap();
        assert_eq!(cols.iter().min().copied(), bbox[0].as_i64());
        assert_eq!(
            cols.iter().max().copied(),
            Some(bbox[0].as_i64().unwrap() + bbox[2].as_i64().unwrap() - 1)
        );
        assert_eq!(a["mean_class_scores"].as_array().unwrap().len(), 7);
        assert!(a["category_id"].as_i64().unwrap() < 6);
    }

    // Quality: measured on this home (2026-12-17) mask IoU 0.78, box precision 0.92 and recall 0.81 for the
    // labels against 0.25 / 1.00 / 0.26 for the raw detections at 0.5; the floors leave room for a changed
    // trajectory, while a wrong pose, frame convention or occlusion rule falls far below them, and labels
    // that are no better than the detector's own fail the comparison.
    let q = report.quality.unwrap();
    for line in q.lines() {
        println!("{line}");
    }
    let r = &q.reconciled;
    assert!(r.truths > 0 && r.predictions > 0);
    assert!(
        r.mask_iou() > FLOOR_MASK_IOU,
        "reconciled mask IoU {} (table: {:?})",
        r.mask_iou(),
        q.lines()
    );
    assert!(r.box_precision() > FLOOR_BOX_PRECISION, "{:?}", q.lines());
    assert!(r.mask_iou() > q.raw_explore.mask_iou(), "{:?}", q.lines());
    assert!(r.box_recall() > q.raw_explore.box_recall(), "{:?}", q.lines());

    // `min_voxels` and `min_observations`: objects under them give no label anywhere, and say so; with both
    // at 1 every object in view gives one.
    let keep_all = ReconcileConfig {
        min_voxels: 1,
        min_observations: 1,
        ..ReconcileConfig::default()
    };
    let run = |cfg: &ReconcileConfig, name: &str| {
        let settings = Settings {
            reconcile: cfg,
            truth: None,
            ..settings
        };
        let out = tmp.path().join(name);
        reconcile(&sessions, &out, &settings).unwrap().sessions.remove(0)
    };
    let all = run(&keep_all, "dataset-all").annotations;
    assert!(all >= annotations.len() as u64);
    for (cfg, expect_none) in [
        (
            ReconcileConfig {
                min_observations: 3,
                ..keep_all.clone()
            },
            false,
        ),
        (
            ReconcileConfig {
                min_observations: u64::MAX,
                ..keep_all.clone()
            },
            true,
        ),
        (
            ReconcileConfig {
                min_voxels: usize::MAX,
                ..keep_all.clone()
            },
            true,
        ),
        (ReconcileConfig::default(), false),
    ] {
        let name = format!("dataset-v{}-o{}", cfg.min_voxels, cfg.min_observations);
        let s = run(&cfg, &name);
        let dropped = s.summary["objects_dropped_few_views"].as_u64().unwrap()
            + s.summary["objects_dropped_few_voxels"].as_u64().unwrap();
        assert_eq!(s.annotations + dropped, all, "{}", s.summary);
        assert_eq!(s.annotations == 0, expect_none, "{}", s.summary);
        assert_eq!(s.images, images.len() as u64, "frames are kept, only labels go");
    }
}

/// Floors of the test (see the comment at their use).
const FLOOR_MASK_IOU: f64 = 0.6;
const FLOOR_BOX_PRECISION: f64 = 0.7;
