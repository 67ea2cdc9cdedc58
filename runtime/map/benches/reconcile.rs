//! The projection of Disagreement Reconciliation (`VoxelIndex::project`) on procedurally rendered 640×480
//! frames: the room of `map_frame` is explored along its trajectory and fused into a map, the map's object
//! voxels are indexed, and every frame is labelled again from them; per-frame p50/p99 and the share of pixels
//! that got an object.
//!
//! Run: `cargo bench -p lookaround_map --bench reconcile` (env: `LOOKAROUND_BENCH_FRAMES`, default
//! 60).

#![allow(clippy::unwrap_used)] // a benchmark: a failed unwrap is a failed run

#[path = "support/scene.rs"]
mod scene;

use std::time::Instant;

use lookaround_map::{MapConfig, Projection, SemanticMap, VoxelIndex};
use scene::{Camera, Scene, as_detections, detect, look_at, map_frame, render};

fn main() {
    let n: usize = std::env::var("LOOKAROUND_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    let scene = Scene::room(22, 3);
    let cam = Camera::hfov79(640, 480);
    let config = MapConfig::default();
    let mut map = SemanticMap::new(config.clone()).unwrap();
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        let a = i as f64 / n as f64 * std::f64::consts::TAU;
        let pose = look_at(
            [3.0 * a.cos(), 2.2 * a.sin(), 1.2],
            [0.8 * (a + 1.0).cos(), 0.6 * (a + 1.0).sin(), 0.5],
        );
        let (mut depth, mut labels) = (Vec::new(), Vec::new());
        render(&scene, &cam, &pose, 15.0, &mut depth, &mut labels);
        let owned = detect(&scene, &cam, &pose, &labels, 100);
        let dets = as_detections(&owned);
        map.fuse(&map_frame(&cam, &depth, pose, &dets)).unwrap();
        frames.push((depth, pose));
    }
    let objects = map.object_voxels();
    let lists: Vec<&[[i32; 3]]> = objects.iter().map(|(_, v)| v.as_slice()).collect();
    let t = Instant::now();
    let index = VoxelIndex::new(config.voxel_size_m, &lists, config.budget_bytes).unwrap();
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut out = Projection::default();
    let mut ms = Vec::with_capacity(n);
    let mut labelled = 0usize;
    for (depth, pose) in &frames {
        let frame = map_frame(&cam, depth, *pose, &[]);
        let t = Instant::now();
        index.project(&frame, &config, 0.1, &mut out).unwrap();
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        labelled += out.labels.iter().filter(|l| **l != 0).count();
    }
    ms.sort_by(f64::total_cmp);
    let at = |p: f64| ms[((ms.len() as f64 - 1.0) * p).round() as usize];
    println!(
        "reconcile projection, {n} frames 640x480, {} objects, {} voxels, index {:.1} KiB built in {build_ms:.2} ms: \
         p50 {:.2} ms, p99 {:.2} ms per frame; {:.1} % of pixels labelled",
        index.objects(),
        index.voxels(),
        index.reserved_bytes() as f64 / 1024.0,
        at(0.5),
        at(0.99),
        100.0 * labelled as f64 / (n * 640 * 480) as f64
    );
}
