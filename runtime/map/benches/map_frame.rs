//! Whole-frame benchmark of the map on procedurally rendered 640×480 frames (a room with box-shaped objects, ~10
//! masks, 7 class scores), with per-stage p50/p99, frames/s on one core, and the paper's own pipeline (NumPy
//! voxelisation with the max rule + `cc3d` 26-connectivity, `tools/bench/map_peer.py`) on the same frames.
//!
//! Run: `taskset -c 0 cargo bench -p lookaround_map --bench map_frame` (env: `LOOKAROUND_BENCH_FRAMES`, default
//! 120; `LOOKAROUND_BENCH_DIR`, default `$TMPDIR/lookaround_map_bench`; `LOOKAROUND_PYTHON`, default the
//! workspace `.venv/bin/python`).

#![allow(clippy::unwrap_used)] // a benchmark: a failed unwrap is a failed run

#[path = "support/scene.rs"]
mod scene;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use criterion::Criterion;
use lookaround_map::{Detection, Frame, FrameStats, MapConfig, SemanticMap};
use nalgebra::Isometry3;
use scene::{
    Camera, DEPTH_SCALE, OwnedDetection, Scene, as_detections, detect, look_at, map_frame, render, write_npy,
};

struct Rendered {
    depth: Vec<u16>,
    labels: Vec<u8>,
    dets: Vec<OwnedDetection>,
    pose: Isometry3<f64>,
}

fn trajectory(i: usize, n: usize) -> Isometry3<f64> {
    let a = i as f64 / n as f64 * std::f64::consts::TAU;
    let r = 1.0 + 0.15 * (3.0 * a).sin();
    let eye = [3.0 * r * a.cos(), 2.2 * r * a.sin(), 1.2];
    let look = [0.8 * (a + 1.0).cos(), 0.6 * (a + 1.0).sin(), 0.5];
    look_at(eye, look)
}

fn frame<'a>(cam: &Camera, r: &'a Rendered, dets: &'a [Detection<'a>]) -> Frame<'a> {
    map_frame(cam, &r.depth, r.pose, dets)
}

fn detections(r: &Rendered) -> Vec<Detection<'_>> {
    as_detections(&r.dets)
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i]
}

fn write_frames(dir: &Path, cam: &Camera, frames: &[Rendered]) {
    std::fs::create_dir_all(dir).unwrap();
    let (n, h, w) = (frames.len(), cam.height as usize, cam.width as usize);
    let depth: Vec<u8> = frames
        .iter()
        .flat_map(|f| f.depth.iter().flat_map(|d| d.to_le_bytes()))
        .collect();
    write_npy(&dir.join("depth.npy"), "<u2", &[n, h, w], &depth).unwrap();
    // Masks as label images: detection j of a frame is label value (its box index + 1) inside its box.
    let labels: Vec<u8> = frames.iter().flat_map(|f| f.labels.iter().copied()).collect();
    write_npy(&dir.join("labels.npy"), "|u1", &[n, h, w], &labels).unwrap();
    let poses: Vec<u8> = frames
        .iter()
        .flat_map(|f| {
            f.pose
                .to_homogeneous()
                .transpose()
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<_>>()
        })
        .collect();
    write_npy(&dir.join("poses.npy"), "<f8", &[n, 4, 4], &poses).unwrap();
    let k: Vec<u8> = [cam.fx, cam.fy, cam.cx, cam.cy, DEPTH_SCALE]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    write_npy(&dir.join("camera.npy"), "<f8", &[5], &k).unwrap();
    let (mut meta, mut scores, mut count) = (Vec::new(), Vec::new(), 0usize);
    for (i, f) in frames.iter().enumerate() {
        for d in &f.dets {
            let label = d.mask.iter().zip(0..).find(|(m, _)| **m != 0).map(|(_, j)| {
                let (u, v) = (d.x0 + j % d.width, d.y0 + j / d.width);
                f.labels[(v * cam.width + u) as usize]
            });
            for v in [
                i as i32,
                d.x0 as i32,
                d.y0 as i32,
                d.width as i32,
                d.height as i32,
                i32::from(label.unwrap_or(0)),
            ] {
                meta.extend(v.to_le_bytes());
            }
            scores.extend(
                std::iter::once(d.score)
                    .chain(d.class_scores.iter().copied())
                    .flat_map(|v| v.to_le_bytes()),
            );
            count += 1;
        }
    }
    write_npy(&dir.join("det_meta.npy"), "<i4", &[count, 6], &meta).unwrap();
    write_npy(&dir.join("det_scores.npy"), "<f4", &[count, 8], &scores).unwrap();
}

fn run_peer(dir: &Path) -> Option<serde_json::Value> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python =
        std::env::var_os("LOOKAROUND_PYTHON").map_or_else(|| root.join(".venv/bin/python"), PathBuf::from);
    let script = root.join("tools/bench/map_peer.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(dir)
        .env("OMP_NUM_THREADS", "1")
        .output();
    match out {
        Ok(o) if o.status.success() => serde_json::from_slice(&o.stdout).ok(),
        Ok(o) => {
            eprintln!("map_peer.py failed: {}", String::from_utf8_lossy(&o.stderr));
            None
        }
        Err(e) => {
            eprintln!("cannot run {}: {e}", python.display());
            None
        }
    }
}

fn main() {
    let n: usize = std::env::var("LOOKAROUND_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);
    let dir = std::env::var_os("LOOKAROUND_BENCH_DIR").map_or_else(
        || std::env::temp_dir().join("lookaround_map_bench"),
        PathBuf::from,
    );
    let scene = Scene::room(22, 3);
    let cam = Camera::hfov79(640, 480);
    let t = Instant::now();
    let frames: Vec<Rendered> = (0..n)
        .map(|i| {
            let pose = trajectory(i, n);
            let (mut depth, mut labels) = (Vec::new(), Vec::new());
            render(&scene, &cam, &pose, 15.0, &mut depth, &mut labels);
            let dets = detect(&scene, &cam, &pose, &labels, 100);
            Rendered {
                depth,
                labels,
                dets,
                pose,
            }
        })
        .collect();
    let masks: usize = frames.iter().map(|f| f.dets.len()).sum();
    let mask_px: usize = frames
        .iter()
        .flat_map(|f| f.dets.iter().map(|d| d.mask.iter().filter(|m| **m != 0).count()))
        .sum();
    println!(
        "rendered {n} frames 640x480 in {:.1} s: {:.1} masks/frame, {:.0} mask px/frame",
        t.elapsed().as_secs_f64(),
        masks as f64 / n as f64,
        mask_px as f64 / n as f64
    );

    // Per-stage figures over one pass on a fresh map (the map grows as in an episode), then a second pass
    // (revisits) for the whole-frame figure in steady state.
    let mut map = SemanticMap::new(MapConfig::default()).unwrap();
    let mut td = map.topdown();
    let mut stages: Vec<[f64; 7]> = Vec::new();
    for pass in 0..2 {
        for f in &frames {
            let dets = detections(f);
            let t0 = Instant::now();
            let s: FrameStats = map.fuse(&frame(&cam, f, &dets)).unwrap();
            let t1 = Instant::now();
            map.topdown_into(&mut td);
            let t2 = Instant::now();
            let ms = |ns: u64| ns as f64 / 1e6;
            let hm = ms(s.topdown_ns) + (t2 - t1).as_secs_f64() * 1e3;
            stages.push([
                ms(s.lift_ns),
                ms(s.voxel_ns),
                ms(s.objects_ns),
                ms(s.free_space_ns),
                hm,
                (t2 - t0).as_secs_f64() * 1e3,
                f64::from(pass),
            ]);
        }
    }
    let names = [
        "lift",
        "voxel update",
        "objects",
        "free space",
        "H/M (scores, dirty columns, K×K)",
        "whole frame",
    ];
    let mut report = serde_json::Map::new();
    for pass in 0..2 {
        println!(
            "pass {} ({}):",
            pass + 1,
            if pass == 0 { "fresh map" } else { "revisit" }
        );
        println!("  {:<34} {:>9} {:>9}", "stage", "p50 ms", "p99 ms");
        for (k, name) in names.iter().enumerate() {
            let mut v: Vec<f64> = stages
                .iter()
                .filter(|s| s[6] == f64::from(pass))
                .map(|s| s[k])
                .collect();
            let (p50, p99) = (percentile(&mut v, 0.5), percentile(&mut v, 0.99));
            println!("  {name:<34} {p50:>9.3} {p99:>9.3}");
            report.insert(
                format!(
                    "pass{}_{}_p50_ms",
                    pass + 1,
                    name.split(' ').next().unwrap_or(name)
                ),
                p50.into(),
            );
            report.insert(
                format!(
                    "pass{}_{}_p99_ms",
                    pass + 1,
                    name.split(' ').next().unwrap_or(name)
                ),
                p99.into(),
            );
        }
        let total: f64 = stages
            .iter()
            .filter(|s| s[6] == f64::from(pass))
            .map(|s| s[5])
            .sum();
        println!("  frames/s on one core: {:.0}", n as f64 / (total / 1e3));
    }
    let s = map.stats();
    println!(
        "map after 2 passes: {} voxels, {} objects, {} blocks of {}, {:.1} m² explored",
        s.voxels,
        s.objects,
        s.blocks_in_use,
        s.block_capacity,
        map.explored_m2()
    );
    let snap_dir = dir.join("snapshot");
    map.snapshot().write_to_dir(&snap_dir).unwrap();

    write_frames(&dir, &cam, &frames);
    if let Some(peer) = run_peer(&dir) {
        let peer_p50 = peer["frame_ms_p50"].as_f64().unwrap_or(f64::NAN);
        let mut ours: Vec<f64> = stages.iter().filter(|s| s[6] == 0.0).map(|s| s[5]).collect();
        let mut ours_core: Vec<f64> = stages
            .iter()
            .filter(|s| s[6] == 0.0)
            .map(|s| s[0] + s[1] + s[2])
            .collect();
        let (o50, c50) = (percentile(&mut ours, 0.5), percentile(&mut ours_core, 0.5));
        println!(
            "paper pipeline (NumPy max-rule voxelisation + cc3d 26-conn, same frames): p50 {:.2} ms, p99 {:.2} ms, {} voxels, {} components at the end",
            peer_p50,
            peer["frame_ms_p99"].as_f64().unwrap_or(f64::NAN),
            peer["voxels"],
            peer["components"]
        );
        println!(
            "ratio peer p50 / ours p50: whole frame (free space and H/M included) {:.1}x; lift+voxel+objects {:.1}x",
            peer_p50 / o50,
            peer_p50 / c50
        );
        report.insert("peer".into(), peer);
        report.insert("ratio_whole_frame_p50".into(), (peer_p50 / o50).into());
        report.insert("ratio_lift_voxel_objects_p50".into(), (peer_p50 / c50).into());
    }
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_vec_pretty(&report).unwrap(),
    )
    .unwrap();
    println!("frames, snapshot and report.json in {}", dir.display());

    let mut c = Criterion::default().configure_from_args().sample_size(20);
    let mut i = 0usize;
    c.bench_function("fuse_640x480_frame_with_topdown", |b| {
        b.iter(|| {
            let f = &frames[i % frames.len()];
            i += 1;
            let dets = detections(f);
            map.fuse(&frame(&cam, f, &dets)).unwrap();
            map.topdown_into(&mut td);
        });
    });
    c.final_summary();
}
