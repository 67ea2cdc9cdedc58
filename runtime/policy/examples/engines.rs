//! The two engines side by side on one model: decisions interleaved (native, tract, native, …) so that
//! both see the same machine, medians and the ratio printed. The criterion bench (`benches/inference.rs`)
//! times each alone; on a shared machine whose speed drifts between seconds, this is the fair comparison.
//!
//! `cargo run --release -p lookaround_policy --example engines -- [MODEL] [DECISIONS]`
#![allow(clippy::unwrap_used)] // reason: a measurement fails loudly on purpose

use std::path::PathBuf;
use std::time::Instant;

use lookaround_policy::{Engine, OnnxPolicy, PolicyInput};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let model = args.next().map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/policies/lookaround-entropy.onnx"),
        PathBuf::from,
    );
    let decisions: usize = args.next().map_or(Ok(2000), |n| n.parse())?;
    let k = 128;
    let mut native = OnnxPolicy::load_with(&model, k, Engine::Auto)?;
    let mut tract = OnnxPolicy::load_with(&model, k, Engine::Tract)?;
    println!(
        "model {}\nnative: {}\ntract: {}",
        model.display(),
        native.engine(),
        tract.engine()
    );
    let h: Vec<f32> = (0..k * k).map(|i| (i % 97) as f32 / 97.0).collect();
    let m: Vec<f32> = (0..k * k).map(|i| f32::from(u8::from(i % 5 < 2))).collect();
    let input = PolicyInput {
        disagreement: &h,
        explored: &m,
        yaw_rad: 1.0,
    };
    let (mut a, mut b) = (Vec::with_capacity(decisions), Vec::with_capacity(decisions));
    for i in 0..decisions + 100 {
        let t = Instant::now();
        let ga = native.run(&input)?;
        let ta = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let gb = tract.run(&input)?;
        let tb = t.elapsed().as_secs_f64() * 1e3;
        if i >= 100 {
            a.push(ta);
            b.push(tb);
        }
        assert!((ga.goal.u - gb.goal.u).abs() <= 1e-5 && (ga.goal.v - gb.goal.v).abs() <= 1e-5);
    }
    let q = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p) as usize]
    };
    let (a50, a10, a90) = (q(&mut a, 0.5), q(&mut a, 0.1), q(&mut a, 0.9));
    let (b50, b10, b90) = (q(&mut b, 0.5), q(&mut b, 0.1), q(&mut b, 0.9));
    println!("{decisions} decisions each, interleaved, ms: p10 / median / p90");
    println!("  native {a10:.3} / {a50:.3} / {a90:.3}");
    println!("  tract  {b10:.3} / {b50:.3} / {b90:.3}");
    println!("  tract / native (medians): {:.2}", b50 / a50);
    Ok(())
}
