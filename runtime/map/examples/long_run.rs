//! Long run: 10,000 frames of an exploring trajectory that sweeps an open 44 m field of boxes and then sweeps it
//! back (every place is revisited), with a map budget far smaller than the field needs. Prints resident memory
//! (VmRSS, VmHWM from /proc/self/status), blocks, evictions and objects every 1,000 frames.
//!
//! Run: `cargo run --release -p lookaround_map --example long_run -- [frames] [budget_mib]` (defaults 10000, 16).
//! Frames are 320×240 (rendering, not the map, is the cost of this run; the memory bound does not depend on it).

#![allow(clippy::unwrap_used)] // an example run: a failed unwrap is a failed run

#[path = "../benches/support/scene.rs"]
mod scene;

use std::time::Instant;

use lookaround_map::{DepthImage, Detection, Frame, MapConfig, MaskView, PinholeIntrinsics, SemanticMap};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use scene::{Camera, DEPTH_SCALE, Scene, detect, look_at, render};

fn status_kib(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Serpentine over the field (rows 4 m apart), out and back, 0.1 m per frame; position and heading.
fn trajectory(i: usize) -> ([f64; 2], f64) {
    let (half, spacing, step) = (20.0, 4.0, 0.1);
    let rows = (2.0 * half / spacing) as usize + 1;
    let row_len = 2.0 * half;
    let sweep = rows as f64 * row_len + (rows - 1) as f64 * spacing;
    let mut s = (i as f64 * step) % (2.0 * sweep);
    let back = s > sweep;
    if back {
        s = 2.0 * sweep - s;
    }
    let seg = row_len + spacing;
    let row = ((s / seg) as usize).min(rows - 1);
    let along = s - row as f64 * seg;
    let y = -half + row as f64 * spacing;
    let (x, mut heading, y) = if along <= row_len {
        let dir = if row.is_multiple_of(2) { 1.0 } else { -1.0 };
        (
            -half * dir + along * dir,
            if dir > 0.0 { 0.0 } else { std::f64::consts::PI },
            y,
        )
    } else {
        let x = if row.is_multiple_of(2) { half } else { -half };
        (x, std::f64::consts::FRAC_PI_2, y + (along - row_len))
    };
    if back {
        heading += std::f64::consts::PI;
    }
    // Look around: the head sweeps ±40° as the robot drives.
    ([x, y], heading + 0.7 * (i as f64 * 0.05).sin())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(10_000);
    let budget_mib: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(16);
    let cam = Camera::hfov79(320, 240);
    let scene = Scene::field(44.0, 3.0, 11);
    let config = MapConfig {
        budget_bytes: budget_mib << 20,
        max_image_pixels: (cam.width * cam.height) as usize,
        max_objects: 4096,
        ..MapConfig::default()
    };
    let mut map = SemanticMap::new(config).unwrap();
    let s0 = map.stats();
    println!(
        "budget {} MiB = {} B; reserved {} B; {} blocks of {} B; {} boxes in the field",
        budget_mib,
        s0.budget_bytes,
        s0.reserved_bytes,
        s0.block_capacity,
        lookaround_map::BLOCK_BYTES,
        scene.boxes.len()
    );
    println!(
        "{:>6} {:>10} {:>10} {:>7} {:>9} {:>10} {:>8} {:>9}",
        "frame", "VmRSS KiB", "VmHWM KiB", "blocks", "evicted", "voxels", "objects", "map ms/f"
    );
    let (mut depth, mut labels) = (Vec::new(), Vec::new());
    let mut map_s = 0.0;
    let t_all = Instant::now();
    for i in 0..frames {
        let (xy, heading) = trajectory(i);
        let eye = [xy[0], xy[1], 1.2];
        let target = [xy[0] + 3.0 * heading.cos(), xy[1] + 3.0 * heading.sin(), 0.2];
        let pose = look_at(eye, target);
        render(&scene, &cam, &pose, 10.0, &mut depth, &mut labels);
        let dets = detect(&scene, &cam, &pose, &labels, 100);
        let views: Vec<Detection<'_>> = dets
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
        let base = Isometry3::from_parts(
            Vector3::new(xy[0], xy[1], 0.0).into(),
            UnitQuaternion::from_euler_angles(0.0, 0.0, heading),
        );
        let t = Instant::now();
        map.update_pose(base).unwrap();
        map.fuse(&Frame {
            stamp_ns: i as i64 * 100_000_000,
            depth: DepthImage {
                width: cam.width,
                height: cam.height,
                depth: &depth,
                metres_per_unit: DEPTH_SCALE,
            },
            intrinsics: PinholeIntrinsics {
                fx: cam.fx,
                fy: cam.fy,
                cx: cam.cx,
                cy: cam.cy,
            },
            world_from_camera: pose,
            detections: &views,
        })
        .unwrap();
        let _ = map.topdown();
        map_s += t.elapsed().as_secs_f64();
        if (i + 1).is_multiple_of(1000) || i == 0 {
            let s = map.stats();
            println!(
                "{:>6} {:>10} {:>10} {:>7} {:>9} {:>10} {:>8} {:>9.3}",
                i + 1,
                status_kib("VmRSS:"),
                status_kib("VmHWM:"),
                s.blocks_in_use,
                s.evicted_blocks,
                s.voxels,
                s.objects,
                map_s * 1e3 / (i + 1) as f64
            );
            assert!(s.reserved_bytes <= s.budget_bytes);
        }
    }
    let s = map.stats();
    println!(
        "done: {frames} frames in {:.0} s; budget {} B; reserved {} B; peak RSS (VmHWM) {} KiB; evicted {} blocks / {} voxels; dropped {} points, {} voxels; {:.0} m² explored",
        t_all.elapsed().as_secs_f64(),
        s.budget_bytes,
        s.reserved_bytes,
        status_kib("VmHWM:"),
        s.evicted_blocks,
        s.evicted_voxels,
        s.dropped_points,
        s.dropped_voxels,
        map.explored_m2()
    );
}
