//! The `file://` provider in one process: replay order, `start_timestamp`, lossless replay into a small
//! queue, corrupt records skipped and counted, and shutdown while a replay waits.

#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

use std::path::PathBuf;
use std::time::Duration;

use lookaround_lcm::{Lcm, LogWriter, Overflow, RecvError, SubscribeOptions};

fn log_with(name: &str, events: &[(i64, &str, Vec<u8>)]) -> PathBuf {
    let path = std::env::temp_dir().join(format!("lookaround_lcm_{name}_{}.lcmlog", std::process::id()));
    let mut w = LogWriter::create(&path, false).unwrap();
    for (t, channel, data) in events {
        w.write_event(*t, channel, data).unwrap();
    }
    path
}

fn drain(sub: &lookaround_lcm::Subscription) -> Vec<(String, Vec<u8>, i64)> {
    let mut got = Vec::new();
    loop {
        match sub.recv_timeout(Duration::from_secs(10)) {
            Ok(m) => got.push((m.channel.to_string(), m.payload.to_vec(), m.recv_time_us)),
            Err(RecvError::Ended) => return got,
            Err(RecvError::Timeout) => panic!("replay stalled after {} events", got.len()),
        }
    }
}

#[test]
fn replay_is_ordered_and_lossless_into_a_tiny_queue() {
    let events: Vec<(i64, &str, Vec<u8>)> = (0..200).map(|i| (1_000 + i, "R", vec![i as u8; 100])).collect();
    let path = log_with("lossless", &events);
    let lcm = Lcm::new(&format!("file://{}?speed=0", path.display())).unwrap();
    let sub = lcm
        .subscribe_with(
            "R",
            SubscribeOptions {
                queue_capacity: 1,
                overflow: Overflow::DropNewest,
                fingerprint: None,
            },
        )
        .unwrap();
    let got = drain(&sub);
    assert_eq!(got.len(), 200);
    for (i, (channel, data, time_us)) in got.iter().enumerate() {
        assert_eq!(
            (channel.as_str(), data[0], *time_us),
            ("R", i as u8, 1_000 + i as i64)
        );
    }
    assert_eq!(sub.dropped(), 0);
    assert_eq!(lcm.stats().log.events, 200);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn start_timestamp_skips_earlier_events() {
    let events = vec![(10, "A", vec![1]), (20, "A", vec![2]), (30, "A", vec![3])];
    let path = log_with("start", &events);
    let lcm = Lcm::new(&format!("file://{}?speed=0&start_timestamp=20", path.display())).unwrap();
    let sub = lcm.subscribe("A").unwrap();
    let got: Vec<u8> = drain(&sub).into_iter().map(|(_, d, _)| d[0]).collect();
    assert_eq!(got, [2, 3]);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn corrupt_records_are_skipped_and_counted() {
    let events = vec![
        (1, "A", b"first".to_vec()),
        (2, "A", b"second".to_vec()),
        (3, "A", b"third".to_vec()),
    ];
    let path = log_with("corrupt", &events);
    let mut bytes = std::fs::read(&path).unwrap();
    let second = 28 + 1 + 5;
    bytes[second + 20..second + 24].copy_from_slice(&(-7i32).to_be_bytes()); // channel length -7
    std::fs::write(&path, &bytes).unwrap();
    let lcm = Lcm::new(&format!("file://{}?speed=0", path.display())).unwrap();
    let sub = lcm.subscribe(".*").unwrap();
    let got: Vec<Vec<u8>> = drain(&sub).into_iter().map(|(_, d, _)| d).collect();
    assert_eq!(got, [b"first".to_vec(), b"third".to_vec()]);
    assert_eq!(lcm.stats().log.corrupt_records, 1);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn dropping_during_a_blocked_replay_returns() {
    let events: Vec<(i64, &str, Vec<u8>)> = (0..50).map(|i| (i, "B", vec![0; 10])).collect();
    let path = log_with("blocked", &events);
    let lcm = Lcm::new(&format!("file://{}?speed=0", path.display())).unwrap();
    let sub = lcm
        .subscribe_with(
            "B",
            SubscribeOptions {
                queue_capacity: 1,
                overflow: Overflow::DropOldest,
                fingerprint: None,
            },
        )
        .unwrap();
    // Open the gate, take one message, and leave the replay waiting for room in the full queue.
    sub.recv_timeout(Duration::from_secs(10)).unwrap();
    drop(lcm);
    drop(sub);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn paced_replay_delivers_everything_in_order() {
    // speed=1000 compresses 0.5 s of recorded time to ~0.5 ms; only order and completeness are checked.
    let events: Vec<(i64, &str, Vec<u8>)> = (0..20).map(|i| (i * 25_000, "P", vec![i as u8])).collect();
    let path = log_with("paced", &events);
    let lcm = Lcm::new(&format!("file://{}?speed=1000", path.display())).unwrap();
    let sub = lcm.subscribe("P").unwrap();
    let got: Vec<u8> = drain(&sub).into_iter().map(|(_, d, _)| d[0]).collect();
    assert_eq!(got, (0..20).collect::<Vec<u8>>());
    std::fs::remove_file(&path).unwrap();
}
