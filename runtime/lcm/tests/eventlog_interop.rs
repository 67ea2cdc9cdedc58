//! Event logs against the real tools: a log written by `lcm-logger` (C core) is replayed by our `file://`
//! provider, a log we write through `file://...?mode=w` is read by the real `lcm.EventLog`, and the real
//! `lcm-logplayer` plays a log we wrote onto udpm, where we receive it.

#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

use common::{
    Peer, RGBD_BYTES, crc32, lcm_tool, parse_report, pattern, require_loopback_multicast, test_url,
};
use lookaround_lcm::{Lcm, LogLimits, LogReader, RecvError};

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("lookaround_lcm_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn events_in(path: &std::path::Path) -> Vec<lookaround_lcm::LogEvent> {
    match LogReader::open(path, LogLimits::default()) {
        Ok(reader) => reader.map_while(Result::ok).collect(),
        Err(_) => Vec::new(),
    }
}

#[test]
fn log_from_lcm_logger_replays_through_file_provider() {
    require_loopback_multicast();
    let url = test_url(7613);
    let dir = temp_dir("logger");
    let log_path = dir.join("from_logger.lcmlog");
    let lcm = Lcm::new(&url).unwrap();

    let mut command = Command::new(lcm_tool("lcm-logger"));
    command
        .arg(format!("--lcm-url={url}"))
        .args(["--channel", "LOGTEST_.*", "--flush-interval=50", "-f", "-q"])
        .arg(&log_path);
    let _logger = Peer::spawn("lcm-logger", command);

    // Publish a marker until the logger has demonstrably subscribed (it shows in its flushed log).
    let ready_by = Instant::now() + Duration::from_secs(15);
    while !events_in(&log_path).iter().any(|e| e.channel == "LOGTEST_WARMUP") {
        assert!(
            Instant::now() < ready_by,
            "lcm-logger never logged the warm-up message"
        );
        lcm.publish("LOGTEST_WARMUP", b"w").unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    let small = pattern(64, 3);
    let big = pattern(RGBD_BYTES, 4);
    let logged = |events: &[lookaround_lcm::LogEvent], channel: &str, data: &[u8]| {
        events.iter().any(|e| e.channel == channel && e.data == data)
    };
    let done_by = Instant::now() + Duration::from_secs(15);
    loop {
        let events = events_in(&log_path);
        if logged(&events, "LOGTEST_SMALL", &small) && logged(&events, "LOGTEST_BIG", &big) {
            break;
        }
        assert!(
            Instant::now() < done_by,
            "lcm-logger did not log both test messages"
        );
        lcm.publish("LOGTEST_SMALL", &small).unwrap();
        lcm.publish("LOGTEST_BIG", &big).unwrap();
        std::thread::sleep(Duration::from_millis(300));
    }

    // Replay through the provider, as fast as the subscriber takes it.
    let replay = Lcm::new(&format!("file://{}?speed=0", log_path.display())).unwrap();
    let sub = replay.subscribe("LOGTEST_(SMALL|BIG)").unwrap();
    let (mut saw_small, mut saw_big, mut last_time_us) = (false, false, i64::MIN);
    loop {
        match sub.recv_timeout(Duration::from_secs(10)) {
            Ok(m) => {
                assert!(m.recv_time_us >= last_time_us, "replay out of recorded order");
                last_time_us = m.recv_time_us;
                saw_small |= m.channel.as_ref() == "LOGTEST_SMALL" && m.payload.as_ref() == small.as_slice();
                saw_big |= m.channel.as_ref() == "LOGTEST_BIG" && m.payload.as_ref() == big.as_slice();
            }
            Err(RecvError::Ended) => break,
            Err(RecvError::Timeout) => panic!("replay stalled"),
        }
    }
    assert!(saw_small && saw_big, "replay lost a logged message");
    let stats = replay.stats();
    assert_eq!(stats.log.corrupt_records, 0, "{stats:?}");
    assert!(stats.log.events >= 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn log_we_write_is_read_by_python_eventlog() {
    let dir = temp_dir("writer");
    let log_path = dir.join("ours.lcmlog");
    let payloads: Vec<(String, Vec<u8>)> = vec![
        ("LOOKAROUND_STATUS".into(), pattern(10, 1)),
        ("LOOKAROUND_RGBD".into(), pattern(RGBD_BYTES, 2)),
        ("X".into(), Vec::new()),
    ];
    {
        let writer = Lcm::new(&format!("file://{}?mode=w", log_path.display())).unwrap();
        for (channel, data) in &payloads {
            writer.publish(channel, data).unwrap();
        }
        assert_eq!(writer.stats().log_events_written, 3);
        assert!(writer.subscribe(".*").is_ok());
    }
    let mut reader = Peer::python(&["log-read", log_path.to_str().unwrap()]);
    for (i, (channel, data)) in payloads.iter().enumerate() {
        let line = reader
            .line(Duration::from_secs(15))
            .unwrap_or_else(|| panic!("EventLog stopped after {i} events"));
        let r = parse_report(&line).unwrap();
        assert_eq!(
            (r.channel.as_str(), r.size, r.crc32),
            (channel.as_str(), data.len(), crc32(data))
        );
        assert!(line.contains(&format!("\"eventnum\": {i}")), "{line}");
    }
    assert!(
        reader.wait_success(Duration::from_secs(15)),
        "lcm.EventLog failed on our log"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn read_only_log_refuses_publish() {
    let dir = temp_dir("readonly");
    let log_path = dir.join("empty.lcmlog");
    std::fs::write(&log_path, b"").unwrap();
    let lcm = Lcm::new(&format!("file://{}", log_path.display())).unwrap();
    assert!(matches!(
        lcm.publish("A", b""),
        Err(lookaround_lcm::LcmError::ReadOnly { .. })
    ));
    let sub = lcm.subscribe(".*").unwrap();
    assert_eq!(
        sub.recv_timeout(Duration::from_secs(10)).unwrap_err(),
        RecvError::Ended
    );
    let missing = Lcm::new(&format!("file://{}/nope.lcmlog", dir.display())).unwrap_err();
    assert!(missing.to_string().contains("nope.lcmlog"), "{missing}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn lcm_logplayer_plays_our_log_to_us() {
    require_loopback_multicast();
    let url = test_url(7607);
    let dir = temp_dir("logplayer");
    let log_path = dir.join("ours_for_player.lcmlog");
    let big = pattern(RGBD_BYTES, 8);
    {
        let writer = Lcm::new(&format!("file://{}?mode=w", log_path.display())).unwrap();
        for _ in 0..3 {
            writer.publish("PLAYED_SMALL", b"hello").unwrap();
            writer.publish("PLAYED_BIG", &big).unwrap();
        }
    }
    let lcm = Lcm::new(&url).unwrap();
    let sub = lcm.subscribe("PLAYED_.*").unwrap();
    let mut command = Command::new(lcm_tool("lcm-logplayer"));
    command
        .arg(format!("--lcm-url={url}"))
        .arg("--speed=1")
        .arg(&log_path);
    let mut player = Peer::spawn("lcm-logplayer", command);
    let (mut small, mut large) = (0, 0);
    while small + large < 6 {
        let Ok(m) = sub.recv_timeout(Duration::from_secs(10)) else {
            break;
        };
        match m.channel.as_ref() {
            "PLAYED_SMALL" if m.payload.as_ref() == b"hello" => small += 1,
            "PLAYED_BIG" if m.payload.as_ref() == big.as_slice() => large += 1,
            other => panic!("unexpected or corrupted message on {other}"),
        }
    }
    // UDP may lose a burst under load; at least one of each must arrive intact.
    assert!(
        small >= 1 && large >= 1,
        "lcm-logplayer delivered {small} small and {large} big messages"
    );
    assert!(
        player.wait_success(Duration::from_secs(20)),
        "lcm-logplayer failed on our log"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
