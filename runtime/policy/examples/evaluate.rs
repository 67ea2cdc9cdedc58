//! Runs an exported policy on inputs from a file, exactly as the daemon's `onnx` policy does, and prints one
//! goal per case: for the torch–tract parity test (`models/tests/test_policy_parity.py`).
//!
//! ```text
//! cargo run -p lookaround_policy --example evaluate -- MODEL.onnx K CASES.bin
//! ```
//!
//! `CASES.bin` holds cases back to back, each an `f64` yaw (radians) then `f32` × 2K² (H then M, row-major),
//! little-endian. Output: per case a line `u v orientation_bin std_u std_v` (the goal, and the Gaussian's
//! standard deviation in logit space, NaN for a model without it; 9 significant digits).

use std::path::PathBuf;

use lookaround_policy::{OnnxPolicy, PolicyInput, orientation_bin};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, k, cases] = args.as_slice() else {
        return Err("usage: evaluate MODEL.onnx K CASES.bin".into());
    };
    let k: usize = k.parse().map_err(|e| format!("K {k:?}: {e}"))?;
    let data = std::fs::read(PathBuf::from(cases))?;
    let case_bytes = 8 + 4 * 2 * k * k;
    if data.len() % case_bytes != 0 {
        return Err(format!(
            "{cases}: {} bytes is not a whole number of {case_bytes}-byte cases",
            data.len()
        )
        .into());
    }
    let mut policy = OnnxPolicy::load(&PathBuf::from(model), k)?;
    for case in data.chunks_exact(case_bytes) {
        let (yaw, planes) = case.split_at(8);
        let yaw_rad = f64::from_le_bytes(yaw.try_into()?);
        let values: Vec<f32> = planes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let (disagreement, explored) = values.split_at(k * k);
        let out = policy.run(&PolicyInput {
            disagreement,
            explored,
            yaw_rad,
        })?;
        let std = out.logit_std.unwrap_or([f32::NAN; 2]);
        println!(
            "{:.9e} {:.9e} {} {:.9e} {:.9e}",
            out.goal.u,
            out.goal.v,
            orientation_bin(yaw_rad),
            std[0],
            std[1]
        );
    }
    Ok(())
}
