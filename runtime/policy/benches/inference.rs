//! One policy decision at K = 128 with the shipped network (issue 5 target: 2.5 ms or less).
#![allow(clippy::unwrap_used)] // reason: a benchmark fails loudly on purpose

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lookaround_policy::{OnnxPolicy, PolicyInput};

fn inference(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/policies/untrained.onnx");
    let mut policy = OnnxPolicy::load(&path, 128).unwrap();
    let h: Vec<f32> = (0..128 * 128).map(|i| (i % 97) as f32 / 97.0).collect();
    let m: Vec<f32> = (0..128 * 128).map(|i| f32::from(u8::from(i % 5 < 2))).collect();
    c.bench_function("policy_onnx_k128", |b| {
        b.iter(|| {
            policy
                .goal(&PolicyInput {
                    disagreement: &h,
                    explored: &m,
                    yaw_rad: 1.0,
                })
                .unwrap()
        })
    });
}

criterion_group!(benches, inference);
criterion_main!(benches);
