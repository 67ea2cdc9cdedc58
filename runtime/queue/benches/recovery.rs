//! Time to recover an unfinished file (what `FrameQueue::open` does before the daemon is ready), by the
//! zstd level it was written at. Each run writes `--frames` 640×480 RGB-D frames with camera-like noise
//! (±4 colour levels, ±8 mm depth: the queue README's worst case) into a `*.mcap.part`, leaves it as a
//! kill -9 would, and times the next open. Prints one line per level: file size, seconds, MB/s.
//!
//!     cargo bench -p lookaround_queue --bench recovery -- [--frames 8] [--levels 1,3,19]
//!
//! Without `--bench` (as `cargo test --all-targets` runs it) it does one frame at level 1.

#![allow(
    clippy::unwrap_used,
    reason = "a benchmark fails loudly; nothing here is data from outside"
)]

use std::time::Instant;

use lcm_types::examples;
use lookaround_queue::{FrameQueue, QueueConfig};

const START_NS: i64 = 1_700_000_000_000_000_000;

/// xorshift noise on every colour byte and every valid depth pixel.
fn roughen(frame: &mut lcm_types::lookaround::RgbdFrame, seed: u64) {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    frame
        .color_rgb8
        .iter_mut()
        .for_each(|b| *b = b.wrapping_add((next() % 9) as u8).wrapping_sub(4));
    for px in frame.depth_z16.chunks_exact_mut(2) {
        let depth = u16::from_le_bytes([px[0], px[1]]);
        if depth > 0 {
            px.copy_from_slice(
                &depth
                    .wrapping_add((next() % 17) as u16)
                    .wrapping_sub(8)
                    .to_le_bytes(),
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let benching = args.iter().any(|a| a == "--bench");
    let frames: u32 = value("--frames").map_or(if benching { 8 } else { 1 }, |v| v.parse().unwrap());
    let levels: Vec<u32> = value("--levels")
        .unwrap_or_else(|| if benching { "1,3,19" } else { "1" }.to_owned())
        .split(',')
        .map(|l| l.parse().unwrap())
        .collect();
    for level in levels {
        let dir = tempfile::tempdir().unwrap();
        let config = QueueConfig {
            dir: dir.path().to_path_buf(),
            zstd_level: level,
            free_floor_bytes: 0,
            ..QueueConfig::default()
        };
        let mut queue = FrameQueue::open_at(config.clone(), START_NS).unwrap();
        let write_started = Instant::now();
        for i in 0..frames {
            let mut frame = examples::rgbd_frame(640, 480, i64::from(i));
            roughen(&mut frame, u64::from(i) + 1);
            let t = START_NS as u64 + u64::from(i) * 500_000_000;
            queue.write_message("LOOKAROUND_RGBD", &frame, t).unwrap();
        }
        queue.flush().unwrap();
        let write_s = write_started.elapsed().as_secs_f64();
        let part = queue.current_file().unwrap().to_path_buf();
        // As kill -9 does: no summary, no rename.
        std::mem::forget(queue);
        let bytes = std::fs::metadata(&part).unwrap().len();
        let started = Instant::now();
        let queue = FrameQueue::open_at(config, START_NS + 1).unwrap();
        let recover_s = started.elapsed().as_secs_f64();
        assert_eq!(queue.stats().files_recovered, 1);
        println!(
            "zstd_level={level:<2} frames={frames} part_bytes={bytes} write_s={write_s:.2} recover_s={recover_s:.3} \
             recover_MB_per_s={:.1}",
            bytes as f64 / 1e6 / recover_s
        );
    }
}
