//! Decoding never allocates beyond what the input can hold: a counting global allocator records the peak of
//! live heap bytes while decoding, for hostile inputs (a small buffer announcing a huge array) and for random
//! valid messages of every type. This binary holds a single test so no other thread allocates meanwhile.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose
#![allow(unsafe_code)] // a GlobalAlloc wrapper is unsafe by definition; it only forwards to System and counts

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::reference_encoder::Encoder;
use lcm_types::Message;
use lcm_types::lookaround::{Detections, DisagreementMap, RgbdFrame, Status};

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call forwards to `System` with the same arguments; the counters do not touch the memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: same layout as given to us.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Heap bytes allocated at the peak of `f`, above what was live before it.
fn peak_during(f: impl FnOnce()) -> usize {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    f();
    PEAK.load(Ordering::Relaxed) - before
}

/// Rust values take more room than their wire form (a `String` is 24 bytes plus its text for at least 5 wire
/// bytes; a `Vec` element that takes no wire bytes counts as one byte), so the bound is a fixed multiple.
const PER_INPUT_BYTE: usize = 32;
const SLACK_BYTES: usize = 4096;

fn set_i32(bytes: &mut [u8], offset: usize, value: i32) {
    bytes[offset..offset + 4].copy_from_slice(&value.to_be_bytes());
}

#[test]
fn decode_allocation_is_bounded_by_input() {
    assert!(
        peak_during(|| drop(std::hint::black_box(vec![0u8; 1 << 16]))) >= 1 << 16,
        "the counter counts"
    );

    // A frame header announcing 2^31-1 colour bytes, in a buffer of ~150 bytes.
    let frame = RgbdFrame::default().encode_to_vec();
    let color_size_at = frame.len() - 8; // color_size, color (empty), depth_size, depth (empty)
    for huge in [i32::MAX, i32::MAX / 2, 1 << 20, -1, i32::MIN] {
        let mut hostile = frame.clone();
        set_i32(&mut hostile, color_size_at, huge);
        let mut result = None;
        let peak = peak_during(|| result = Some(RgbdFrame::decode(&hostile)));
        assert!(result.unwrap().is_err(), "length {huge} accepted");
        assert!(
            peak <= SLACK_BYTES,
            "{peak} bytes allocated for a {}-byte input announcing {huge}",
            hostile.len()
        );
    }

    // Detections announcing i32::MAX detections / status announcing i16::MAX counters.
    let dets = Detections::default().encode_to_vec();
    let mut hostile = dets.clone();
    set_i32(&mut hostile, dets.len() - 4, i32::MAX);
    let peak = peak_during(|| assert!(Detections::decode(&hostile).is_err()));
    assert!(peak <= SLACK_BYTES, "{peak}");
    let map = DisagreementMap {
        num_cells: 0,
        ..DisagreementMap::default()
    }
    .encode_to_vec();
    let mut hostile = map.clone();
    set_i32(&mut hostile, map.len() - 8, i32::MAX); // num_cells
    let peak = peak_during(|| assert!(DisagreementMap::decode(&hostile).is_err()));
    assert!(peak <= SLACK_BYTES, "{peak}");
    let status = Status::default().encode_to_vec();
    let mut hostile = status.clone();
    hostile[status.len() - 2..].copy_from_slice(&i16::MAX.to_be_bytes()); // num_stages
    let peak = peak_during(|| assert!(Status::decode(&hostile).is_err()));
    assert!(peak <= SLACK_BYTES, "{peak}");

    // Random valid messages of every type: the peak stays a fixed multiple of the input. Fixture lengths stay
    // at 8 or less: fixtures.nested_t carries zero-byte elements, which decode counts as one byte each of
    // what is left (the documented limit), and only ~40 bytes follow them.
    for (schema, cases, max_len) in [
        (common::schema("lcm_types/lcm"), common::lookaround_cases(), 64),
        (
            common::schema("tools/lcmgen/tests/fixtures"),
            common::fixture_cases(),
            8,
        ),
    ] {
        let types = common::types_with_codecs(&schema, &cases);
        drop(cases);
        for seed in 0..16 {
            for (name, fp, codec) in &types {
                let bytes = Encoder::new(&schema, seed, max_len).message(name, *fp);
                // `codec` decodes and re-encodes: the re-encode allocates about the input again, hence the 2.
                let mut ok = false;
                let peak = peak_during(|| ok = (codec)(&bytes).is_ok());
                assert!(ok, "{name} seed {seed}");
                let bound = PER_INPUT_BYTE * bytes.len() * 2 + SLACK_BYTES;
                assert!(
                    peak <= bound,
                    "{name}: {peak} bytes for a {}-byte message (bound {bound})",
                    bytes.len()
                );
            }
        }
    }
}
