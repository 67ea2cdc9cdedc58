//! Writes the benchmark messages (a 640x480 RGB-D frame, 10 detections with masks) to a directory and times
//! their decode here, printing one JSON line per message. `tools/bench/decode_vs_python.py` runs this and
//! then decodes the same files with the lcm-gen Python types, so both figures come from one run.
//!
//! Usage: `cargo run --release -p lcm_types --example decode_timing -- OUT_DIR`

use std::path::PathBuf;
use std::time::Instant;

use lcm_types::Message;
use lcm_types::examples;
use lcm_types::lookaround::{Detections, RgbdFrame};

/// Median nanoseconds of `decode` over `reps` runs, after a warm-up.
fn time_decode<T: Message>(bytes: &[u8], reps: usize) -> Result<f64, lcm_types::DecodeError> {
    for _ in 0..reps / 10 + 1 {
        std::hint::black_box(T::decode(std::hint::black_box(bytes))?);
    }
    let mut samples: Vec<f64> = Vec::with_capacity(reps);
    for _ in 0..reps {
        let start = Instant::now();
        std::hint::black_box(T::decode(std::hint::black_box(bytes))?);
        samples.push(start.elapsed().as_nanos() as f64);
    }
    samples.sort_by(f64::total_cmp);
    Ok(samples[samples.len() / 2])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = PathBuf::from(std::env::args().nth(1).ok_or("usage: decode_timing OUT_DIR")?);
    std::fs::create_dir_all(&out_dir)?;
    let frame = examples::rgbd_frame(640, 480, 7).encode_to_vec();
    let dets = examples::detections(10, 7).encode_to_vec();
    std::fs::write(out_dir.join("rgbd_frame_640x480.bin"), &frame)?;
    std::fs::write(out_dir.join("detections_10_masks.bin"), &dets)?;
    let runs = [
        (
            "rgbd_frame_640x480",
            "lookaround.rgbd_frame_t",
            frame.len(),
            time_decode::<RgbdFrame>(&frame, 300)?,
        ),
        (
            "detections_10_masks",
            "lookaround.detections_t",
            dets.len(),
            time_decode::<Detections>(&dets, 3000)?,
        ),
    ];
    for (name, type_name, bytes, ns) in runs {
        println!(
            "{}",
            serde_json::json!({ "name": name, "type": type_name, "bytes": bytes, "rust_ns_per_decode": ns })
        );
    }
    Ok(())
}
