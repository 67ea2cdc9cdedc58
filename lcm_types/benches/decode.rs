//! Decode throughput of the two largest messages: a 640x480 RGB-D frame and 10 detections with masks.
//! `tools/bench/decode_vs_python.py` decodes the same bytes with the lcm-gen Python types; BENCHMARKS.md in
//! this crate records both.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lcm_types::Message;
use lcm_types::examples;
use lcm_types::lookaround::{Detections, RgbdFrame};

fn decode(c: &mut Criterion) {
    let frame = examples::rgbd_frame(640, 480, 7).encode_to_vec();
    let dets = examples::detections(10, 7).encode_to_vec();
    let mut group = c.benchmark_group("decode");
    group.throughput(Throughput::Bytes(frame.len() as u64));
    group.bench_function("rgbd_frame_640x480", |b| {
        b.iter(|| RgbdFrame::decode(std::hint::black_box(&frame)))
    });
    group.throughput(Throughput::Bytes(dets.len() as u64));
    group.bench_function("detections_10_masks", |b| {
        b.iter(|| Detections::decode(std::hint::black_box(&dets)))
    });
    group.finish();

    let mut group = c.benchmark_group("encode");
    let frame_msg = examples::rgbd_frame(640, 480, 7);
    let dets_msg = examples::detections(10, 7);
    group.throughput(Throughput::Bytes(frame.len() as u64));
    group.bench_function("rgbd_frame_640x480", |b| {
        b.iter(|| std::hint::black_box(&frame_msg).encode_to_vec())
    });
    group.throughput(Throughput::Bytes(dets.len() as u64));
    group.bench_function("detections_10_masks", |b| {
        b.iter(|| std::hint::black_box(&dets_msg).encode_to_vec())
    });
    group.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
