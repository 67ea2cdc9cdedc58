//! One policy decision at K = 128 with the shipped network, by each engine (issue 18 target: 1 ms or less on
//! one core). Each engine is timed alone here; `examples/engines.rs` interleaves them for a fair ratio on a
//! machine whose speed drifts, and `tools/bench/policy_peer.py` times onnxruntime on the same model.
#![allow(clippy::unwrap_used)] // reason: a benchmark fails loudly on purpose

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lookaround_policy::{Engine, OnnxPolicy, PolicyInput};

fn inference(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/policies/untrained.onnx");
    let h: Vec<f32> = (0..128 * 128).map(|i| (i % 97) as f32 / 97.0).collect();
    let m: Vec<f32> = (0..128 * 128).map(|i| f32::from(u8::from(i % 5 < 2))).collect();
    for (name, engine) in [
        ("policy_native_k128", Engine::Auto),
        ("policy_tract_k128", Engine::Tract),
    ] {
        let mut policy = OnnxPolicy::load_with(&path, 128, engine).unwrap();
        eprintln!("{name}: {}", policy.engine());
        c.bench_function(name, |b| {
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
}

criterion_group!(benches, inference);
criterion_main!(benches);
