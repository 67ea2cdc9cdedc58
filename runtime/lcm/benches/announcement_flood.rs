//! Delivery of real frames while a hostile sender floods the group with fragment *announcements*: LC03
//! datagrams (fragment 0 of 65,535, no data) each claiming a 16 MiB message, from `--sources` sockets in
//! turn, each datagram a new sequence number, on a channel nobody subscribes to (`--on unwanted`, channel
//! `X`: 22 bytes, only the cost of opening the message) or on the frames' own channel (`--on wanted`: the
//! announcements stay in flight and compete with the frames for buffers and budget). Real 1,536,000-byte frames (24
//! fragments) are published at `--hz` by a second `Lcm` instance; our receiver (the `udpm` provider, real
//! sockets on loopback multicast) counts the frames that arrive whole. One run per announcement rate.
//!
//!     cargo bench -p lookaround_lcm --bench announcement_flood -- [--seconds 8] [--hz 10]
//!         [--rates 0,250,1000,2000] [--sources 16] [--on unwanted|wanted]
//!
//! Without `--bench` (as `cargo test --all-targets` runs it) it does a one-second smoke run at 250/s.

#![allow(
    clippy::unwrap_used,
    reason = "a benchmark fails loudly; nothing here is data from outside"
)]

use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use lookaround_lcm::wire::MAGIC_LONG;
use lookaround_lcm::{Lcm, Overflow, RecvError, SubscribeOptions};

const FRAME_BYTES: usize = 640 * 480 * 3 + 640 * 480 * 2;
const CHANNEL: &str = "FLOOD_RGBD";
const GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 76, 67);
const CLAIMED_BYTES: u32 = 16 << 20;

/// An announcement: LC03 header, fragment 0 of 65,535, `channel`, no payload.
fn announcement(seqno: u32, channel: &str) -> Vec<u8> {
    let mut d = vec![0u8; 20];
    d[0..4].copy_from_slice(&MAGIC_LONG.to_be_bytes());
    d[4..8].copy_from_slice(&seqno.to_be_bytes());
    d[8..12].copy_from_slice(&CLAIMED_BYTES.to_be_bytes());
    // fragment_offset 0 (bytes 12..16), fragment_no 0 (16..18)
    d[18..20].copy_from_slice(&u16::MAX.to_be_bytes());
    d.extend_from_slice(channel.as_bytes());
    d.push(0);
    d
}

/// Sends `rate` announcements a second, round-robin over `sources` sockets, until `stop`.
fn flood(port: u16, rate: u32, sources: usize, channel: &str, stop: &AtomicBool, sent: &AtomicU64) {
    if rate == 0 {
        return;
    }
    let sockets: Vec<UdpSocket> = (0..sources)
        .map(|_| {
            let s = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
            s.set_multicast_ttl_v4(0).unwrap();
            s.set_multicast_loop_v4(true).unwrap();
            s
        })
        .collect();
    let to = SocketAddrV4::new(GROUP, port);
    let start = Instant::now();
    let mut n: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        let due = start.elapsed().as_secs_f64() * f64::from(rate);
        while (n as f64) < due {
            let socket = &sockets[n as usize % sockets.len()];
            // A full socket buffer drops the datagram: that is the sender's loss, not counted as sent.
            if socket.send_to(&announcement(n as u32, channel), to).is_ok() {
                sent.fetch_add(1, Ordering::Relaxed);
            }
            n += 1;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

struct Run {
    frames_sent: u64,
    frames_received: u64,
    announcements_sent: u64,
    evicted: u64,
    superseded: u64,
    peak_bytes: usize,
}

fn run(port: u16, frames: u64, hz: f64, rate: u32, sources: usize, channel: &'static str) -> Run {
    let url = format!("udpm://{GROUP}:{port}?ttl=0&recv_buf_size=8388608");
    let receiver = Lcm::new(&url).unwrap();
    let options = SubscribeOptions {
        queue_capacity: 64,
        overflow: Overflow::DropOldest,
        fingerprint: None,
    };
    let sub = receiver.subscribe_with(CHANNEL, options).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let announcements = Arc::new(AtomicU64::new(0));
    let attacker = {
        let (stop, announcements) = (Arc::clone(&stop), Arc::clone(&announcements));
        std::thread::spawn(move || flood(port, rate, sources, channel, &stop, &announcements))
    };
    let counter = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut seen = vec![false; frames as usize];
            loop {
                match sub.recv_timeout(Duration::from_millis(100)) {
                    Ok(m) if m.payload.len() == FRAME_BYTES => {
                        let index = u64::from_be_bytes(m.payload[0..8].try_into().unwrap());
                        if let Some(slot) = seen.get_mut(index as usize) {
                            *slot = true;
                        }
                    }
                    Ok(_) => {}
                    Err(RecvError::Timeout) if stop.load(Ordering::SeqCst) => break,
                    Err(RecvError::Timeout) => {}
                    Err(RecvError::Ended) => break,
                }
            }
            seen.iter().filter(|s| **s).count() as u64
        })
    };
    // Let the flood reach its rate before the first frame.
    std::thread::sleep(Duration::from_millis(300));
    let publisher = Lcm::new(&url).unwrap();
    let mut frame: Vec<u8> = (0..FRAME_BYTES).map(|i| (i * 7) as u8).collect();
    let start = Instant::now();
    for index in 0..frames {
        let due = start + Duration::from_secs_f64(index as f64 / hz);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        frame[0..8].copy_from_slice(&index.to_be_bytes());
        publisher.publish(CHANNEL, &frame).unwrap();
    }
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::SeqCst);
    attacker.join().unwrap();
    let frames_received = counter.join().unwrap();
    let stats = receiver.stats();
    Run {
        frames_sent: frames,
        frames_received,
        announcements_sent: announcements.load(Ordering::Relaxed),
        evicted: stats.drops.evicted_incomplete,
        superseded: stats.drops.superseded_incomplete,
        peak_bytes: stats.reassembly_peak_bytes,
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
    if let Err(e) = lookaround_lcm::check_loopback_multicast() {
        panic!("{e}");
    }
    let hz: f64 = value("--hz").map_or(10.0, |v| v.parse().unwrap());
    let seconds: f64 = value("--seconds").map_or(if benching { 8.0 } else { 1.0 }, |v| v.parse().unwrap());
    let sources: usize = value("--sources").map_or(16, |v| v.parse().unwrap());
    let rates: Vec<u32> = value("--rates")
        .unwrap_or_else(|| if benching { "0,250,1000,2000" } else { "250" }.to_owned())
        .split(',')
        .map(|r| r.parse().unwrap())
        .collect();
    let on = value("--on").unwrap_or_else(|| "unwanted".to_owned());
    let channel = match on.as_str() {
        "unwanted" => "X",
        "wanted" => CHANNEL,
        other => panic!("--on {other}: expected unwanted or wanted"),
    };
    // A port of its own, so a run beside other tests on the default group does not mix with them.
    let port = 17_000 + (std::process::id() % 1000) as u16;
    let frames = (hz * seconds).round() as u64;
    for rate in rates {
        let r = run(port, frames, hz, rate, sources, channel);
        println!(
            "on={on:<8} announcements/s={rate:<5} sources={sources} frames {}/{} announcements_sent={} evicted_incomplete={} \
             superseded_incomplete={} peak_reassembly_bytes={}",
            r.frames_received, r.frames_sent, r.announcements_sent, r.evicted, r.superseded, r.peak_bytes,
        );
    }
}
