//! Writes a short queue session into a directory, for the Python reader test and for measuring the queue.
//!
//! `cargo run -p lookaround_queue --example write_demo -- DIR [--frames N] [--noise] [--abort-after K]`
//!
//! The robot drives 0.3 m per step; each step publishes odometry, and the keyframes (every step, by the
//! paper's 0.25 m) add a 640×480 RGB-D frame and its detections. `--noise` adds sensor-like noise to the
//! images (the plain synthetic pattern compresses far better than a camera does). `--abort-after K` aborts the
//! process (no destructors, like `kill -9`) after K keyframes, leaving a `*.mcap.part`; the next run
//! recovers it. Prints one JSON line of counters and timings.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use lcm_types::examples;
use lcm_types::lookaround::{Odometry, Pose3};
use lookaround_queue::{FrameQueue, Pose2, QueueConfig};

const STEP_NS: i64 = 500_000_000;
const START_NS: i64 = 1_700_000_000_000_000_000;

struct Args {
    dir: PathBuf,
    frames: u32,
    noise: bool,
    abort_after: Option<u32>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = std::env::args().skip(1);
    let mut parsed = Args {
        dir: PathBuf::new(),
        frames: 12,
        noise: false,
        abort_after: None,
    };
    let number = |v: Option<String>, flag: &str| {
        v.and_then(|s| s.parse::<u32>().ok())
            .ok_or_else(|| format!("{flag} needs a whole number"))
    };
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--frames" => parsed.frames = number(args.next(), "--frames")?,
            "--abort-after" => parsed.abort_after = Some(number(args.next(), "--abort-after")?),
            "--noise" => parsed.noise = true,
            _ if parsed.dir.as_os_str().is_empty() && !arg.starts_with('-') => parsed.dir = arg.into(),
            _ => return Err(format!("unexpected argument {arg:?}")),
        }
    }
    if parsed.dir.as_os_str().is_empty() {
        return Err("usage: write_demo DIR [--frames N] [--noise] [--abort-after K]".into());
    }
    Ok(parsed)
}

/// Adds deterministic noise: ±4 levels of colour, ±8 mm of depth (a D455 at 2 m is noisier).
fn add_noise(bytes: &mut [u8], depth: &mut [u8], seed: u64) {
    let mut state = seed | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for b in bytes.iter_mut() {
        *b = b.wrapping_add((next() % 9) as u8).wrapping_sub(4);
    }
    for px in depth.chunks_exact_mut(2) {
        let value = u16::from_le_bytes([px[0], px[1]]);
        if value != 0 {
            let noisy = value.wrapping_add((next() % 17) as u16).wrapping_sub(8);
            px.copy_from_slice(&noisy.to_le_bytes());
        }
    }
}

fn odometry(step: u32, stamp_ns: i64) -> Odometry {
    Odometry {
        stamp_ns,
        frame_id: "odom".into(),
        child_frame_id: "base_link".into(),
        pose: Pose3 {
            position_m: [0.3 * f64::from(step), 0.0, 0.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        },
        ..Odometry::default()
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args()?;
    let config = QueueConfig {
        dir: args.dir.clone(),
        file_max_bytes: 8 << 20,
        chunk_bytes: 4 << 20,
        budget_bytes: 1 << 30,
        free_floor_bytes: 64 << 20,
        ..QueueConfig::default()
    };
    let mut queue = FrameQueue::open_at(config, START_NS)?;
    let mut frame_time = Duration::ZERO;
    let mut keyframes = 0;
    for step in 0..args.frames {
        let stamp_ns = START_NS + i64::from(step) * STEP_NS;
        let log_time_ns = u64::try_from(stamp_ns)?;
        let odom = odometry(step, stamp_ns);
        queue.write_message("LOOKAROUND_ODOM", &odom, log_time_ns)?;
        let pose = Pose2 {
            x_m: odom.pose.position_m[0],
            y_m: odom.pose.position_m[1],
            yaw_rad: 0.0,
        };
        if !queue.is_keyframe(pose, stamp_ns) {
            continue;
        }
        let mut frame = examples::rgbd_frame(640, 480, i64::from(step));
        frame.stamp_ns = stamp_ns;
        if args.noise {
            add_noise(&mut frame.color_rgb8, &mut frame.depth_z16, u64::from(step) + 1);
        }
        let mut dets = examples::detections(3, i64::from(step));
        dets.stamp_ns = stamp_ns;
        let started = Instant::now();
        queue.write_message("LOOKAROUND_RGBD", &frame, log_time_ns)?;
        frame_time += started.elapsed();
        queue.write_message("LOOKAROUND_DETECTIONS", &dets, log_time_ns)?;
        keyframes += 1;
        if args.abort_after == Some(keyframes) {
            std::process::abort();
        }
    }
    let recovered = queue.stats().files_recovered;
    let set_aside = queue.stats().files_set_aside;
    let stats = queue.close()?;
    let frame_s = frame_time.as_secs_f64();
    let mb = stats.message_bytes as f64 / 1e6;
    println!(
        "{{\"keyframes\": {keyframes}, \"messages_written\": {}, \"message_bytes\": {}, \"bytes_written\": {}, \
         \"compression_ratio\": {:.3}, \"frame_write_ms_mean\": {:.3}, \"mb_per_s_in\": {:.1}, \
         \"files_rotated\": {}, \"files_recovered\": {recovered}, \"files_set_aside\": {set_aside}}}",
        stats.messages_written,
        stats.message_bytes,
        stats.bytes_written,
        stats.message_bytes as f64 / stats.bytes_written.max(1) as f64,
        if keyframes > 0 {
            frame_s * 1e3 / f64::from(keyframes)
        } else {
            0.0
        },
        if frame_s > 0.0 { mb / frame_s } else { 0.0 },
        stats.files_rotated,
    );
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("write_demo: {e}");
        std::process::exit(1);
    }
}
