//! Render + detect one frame at three resolutions, and whole in-process steps (action + observe).
//!
//! `cargo bench -p lookaround_sim --bench sim_frame`

#![allow(
    clippy::unwrap_used,
    reason = "benchmark set-up on fixed, valid configuration"
)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lookaround_sim::{Action, CameraConfig, CameraPreset, Observation, Sim, SimConfig};

fn sim_at(width: u32, height: u32) -> Sim {
    let config = SimConfig {
        scene_seed: 3,
        camera: CameraConfig::preset(CameraPreset::Habitat, width, height),
        ..SimConfig::default()
    };
    let mut sim = Sim::new(config).unwrap();
    // Face into the room rather than a wall.
    for _ in 0..9 {
        sim.step(Action::TurnLeft);
    }
    sim
}

fn render_detect(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_detect");
    for (w, h) in [(160, 120), (320, 240), (640, 480)] {
        let mut sim = sim_at(w, h);
        let mut obs = Observation::default();
        group.bench_function(format!("{w}x{h}"), |b| {
            b.iter(|| {
                sim.observe_into(&mut obs);
                black_box(obs.detections.len())
            });
        });
    }
    group.finish();
}

fn steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("step_observe");
    for (w, h) in [(160, 120), (640, 480)] {
        let mut sim = sim_at(w, h);
        let mut obs = Observation::default();
        let actions = [
            Action::MoveForward,
            Action::TurnLeft,
            Action::MoveForward,
            Action::TurnRight,
            Action::TurnRight,
        ];
        let mut k = 0;
        group.bench_function(format!("{w}x{h}"), |b| {
            b.iter(|| {
                let out = sim.step(actions[k % actions.len()]);
                if out.collided {
                    sim.step(Action::TurnLeft);
                }
                k += 1;
                sim.observe_into(&mut obs);
                black_box(obs.detections.len())
            });
        });
    }
    group.bench_function("step_only", |b| {
        let mut sim = sim_at(160, 120);
        let mut k = 0usize;
        b.iter(|| {
            k += 1;
            black_box(sim.step(if k.is_multiple_of(3) {
                Action::TurnLeft
            } else {
                Action::MoveForward
            }))
        });
    });
    group.bench_function("reset_new_scene", |b| {
        let mut sim = sim_at(160, 120);
        let mut seed = 0u64;
        b.iter(|| {
            seed += 1;
            sim.reset(seed).unwrap();
        });
    });
    group.finish();
}

criterion_group!(benches, render_detect, steps);
criterion_main!(benches);
