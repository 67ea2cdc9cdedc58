//! 640×480 RGB-D-sized messages (1 536 000 bytes, 24 LC03 fragments) at 30 Hz over udpm on loopback:
//! messages received and lost, and end-to-end latency (publisher's clock written into the payload, read
//! when the subscriber dequeues the message) at p50 / p99 / max.
//!
//! Peers: `rust` (a second `Lcm` instance with its own sockets publishes) and `python` (the real Python
//! `lcm` on the C core publishes, tests/transport/lcm_peer.py). Our receiver in both cases.
//!
//!     cargo bench -p lookaround_lcm --bench rgbd_loopback -- [--seconds 30] [--hz 30] [--peer rust|python|both]
//!         [--recv-buf BYTES]   (receiver's recv_buf_size; default 8388608, 0 = the kernel default)
//!
//! Without `--bench` (as `cargo test --all-targets` runs it) it does a ten-frame smoke run of the rust peer.

#![allow(
    clippy::unwrap_used,
    reason = "a benchmark fails loudly; nothing here is data from outside"
)]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use lookaround_lcm::{Lcm, Overflow, RecvError, SubscribeOptions};

const FRAME_BYTES: usize = 640 * 480 * 3 + 640 * 480 * 2;
const CHANNEL: &str = "BENCH_RGBD";

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

struct Outcome {
    sent: u64,
    received: u64,
    latencies_ns: Vec<u64>,
    publish_ns: Vec<u64>,
    queue_drops: u64,
    reassembly_drops: u64,
    granted_bytes: usize,
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64 / 1e6
}

fn receive(url: &str, frames: u64, publish: impl FnOnce() -> (u64, Vec<u64>)) -> Outcome {
    let lcm = Lcm::new(url).unwrap();
    let options = SubscribeOptions {
        queue_capacity: 64,
        overflow: Overflow::DropOldest,
        fingerprint: None,
    };
    let sub = lcm.subscribe_with(CHANNEL, options).unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let consumer = {
        let done = Arc::clone(&done);
        std::thread::spawn(move || {
            let mut latencies_ns = Vec::with_capacity(frames as usize);
            let mut seen = vec![false; frames as usize];
            loop {
                match sub.recv_timeout(Duration::from_millis(100)) {
                    Ok(m) => {
                        let t = now_ns();
                        let seq = u64::from_be_bytes(m.payload[0..8].try_into().unwrap());
                        let sent_ns = u64::from_be_bytes(m.payload[8..16].try_into().unwrap());
                        if let Some(slot) = seen.get_mut(seq as usize)
                            && !*slot
                        {
                            *slot = true;
                            latencies_ns.push(t.saturating_sub(sent_ns));
                        }
                    }
                    Err(RecvError::Timeout) if done.load(Ordering::SeqCst) => break,
                    Err(RecvError::Timeout) => {}
                    Err(RecvError::Ended) => break,
                }
            }
            latencies_ns
        })
    };
    let (sent, publish_ns) = publish();
    std::thread::sleep(Duration::from_millis(500));
    done.store(true, Ordering::SeqCst);
    let latencies_ns = consumer.join().unwrap();
    let stats = lcm.stats();
    Outcome {
        sent,
        received: latencies_ns.len() as u64,
        latencies_ns,
        publish_ns,
        queue_drops: stats.queue_drops,
        reassembly_drops: stats.drops.total(),
        granted_bytes: stats.recv_buffer.granted_bytes,
    }
}

fn rust_publisher(url: &str, frames: u64, hz: f64) -> (u64, Vec<u64>) {
    let lcm = Lcm::new(url).unwrap();
    let mut frame: Vec<u8> = (0..FRAME_BYTES).map(|i| (i * 31) as u8).collect();
    let period = Duration::from_secs_f64(1.0 / hz);
    let start = Instant::now();
    let mut publish_ns = Vec::with_capacity(frames as usize);
    for seq in 0..frames {
        let due = start + period * seq as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        frame[0..8].copy_from_slice(&seq.to_be_bytes());
        frame[8..16].copy_from_slice(&now_ns().to_be_bytes());
        let t0 = Instant::now();
        lcm.publish(CHANNEL, &frame).unwrap();
        publish_ns.push(t0.elapsed().as_nanos() as u64);
    }
    (frames, publish_ns)
}

fn python_publisher(url: &str, frames: u64, hz: f64) -> (u64, Vec<u64>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let seconds = frames as f64 / hz;
    let mut child = Command::new(root.join(".venv/bin/python"))
        .arg(root.join("tests/transport/lcm_peer.py"))
        .args([
            "bench-publish",
            "--url",
            url,
            "--channel",
            CHANNEL,
            "--size",
            &FRAME_BYTES.to_string(),
        ])
        .args(["--hz", &hz.to_string(), "--seconds", &seconds.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("cannot start tests/transport/lcm_peer.py with .venv/bin/python");
    let mut sent = 0;
    for line in BufReader::new(child.stdout.take().unwrap())
        .lines()
        .map_while(Result::ok)
    {
        if let Some(n) = line.strip_prefix("{\"sent\": ").and_then(|s| s.strip_suffix('}')) {
            sent = n.parse().unwrap();
        }
    }
    assert!(child.wait().unwrap().success(), "the Python publisher failed");
    (sent, Vec::new())
}

fn report(peer: &str, hz: f64, o: &mut Outcome) {
    o.latencies_ns.sort_unstable();
    o.publish_ns.sort_unstable();
    let lost = o.sent - o.received;
    println!(
        "peer={peer:<6} hz={hz} sent={} received={} lost={} ({:.2}%) latency_ms p50={:.2} p99={:.2} max={:.2} \
         publish_call_ms p50={:.2} p99={:.2} queue_drops={} reassembly_drops={} rcvbuf_granted={}",
        o.sent,
        o.received,
        lost,
        100.0 * lost as f64 / o.sent.max(1) as f64,
        percentile(&o.latencies_ns, 0.5),
        percentile(&o.latencies_ns, 0.99),
        percentile(&o.latencies_ns, 1.0),
        percentile(&o.publish_ns, 0.5),
        percentile(&o.publish_ns, 0.99),
        o.queue_drops,
        o.reassembly_drops,
        o.granted_bytes,
    );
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
    let hz: f64 = value("--hz").map_or(30.0, |v| v.parse().unwrap());
    let seconds: f64 = value("--seconds").map_or(30.0, |v| v.parse().unwrap());
    let peer = value("--peer").unwrap_or_else(|| "both".to_owned());
    if let Err(e) = lookaround_lcm::check_loopback_multicast() {
        panic!("{e}");
    }
    let recv_buf: usize = value("--recv-buf").map_or(8 << 20, |v| v.parse().unwrap());
    let url = |port: u16| match recv_buf {
        0 => format!("udpm://239.255.76.67:{port}?ttl=0"),
        bytes => format!("udpm://239.255.76.67:{port}?ttl=0&recv_buf_size={bytes}"),
    };
    let frames = if benching {
        (hz * seconds).round() as u64
    } else {
        10
    };
    if peer == "rust" || peer == "both" || !benching {
        let url = url(7690);
        let mut o = receive(&url, frames, || rust_publisher(&url, frames, hz));
        report("rust", hz, &mut o);
    }
    if benching && (peer == "python" || peer == "both") {
        let url = url(7691);
        let mut o = receive(&url, frames, || python_publisher(&url, frames, hz));
        report("python", hz, &mut o);
    }
}
