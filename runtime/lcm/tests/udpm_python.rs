//! Round trips over udpm on loopback between this crate and the real Python `lcm` (C core) in another
//! process, both directions, one small (LC02) and one 640×480 RGB-D-sized (LC03, 24 fragments) message.

#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

mod common;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use common::{Peer, RGBD_BYTES, crc32, parse_report, pattern, require_loopback_multicast, test_url};
use lookaround_lcm::Lcm;

const SMALL_BYTES: usize = 100;

#[test]
fn python_receives_what_we_publish() {
    require_loopback_multicast();
    let url = test_url(7610);
    let lcm = Lcm::new(&url).unwrap();
    let peer = Peer::python(&[
        "receive",
        "--url",
        &url,
        "--channel",
        "TO_PY",
        "--count",
        "2",
        "--timeout",
        "20",
    ]);
    peer.wait_ready(Duration::from_secs(15));

    let small = pattern(SMALL_BYTES, 1);
    let big = pattern(RGBD_BYTES, 2);
    let want: BTreeSet<(usize, u32)> = [(small.len(), crc32(&small)), (big.len(), crc32(&big))].into();
    let mut got = BTreeSet::new();
    // UDP may lose a burst; publish again (at most 10 rounds) until Python reported both.
    for _round in 0..10 {
        lcm.publish("TO_PY", &small).unwrap();
        lcm.publish("TO_PY", &big).unwrap();
        let deadline = Instant::now() + Duration::from_secs(1);
        while let Some(line) = peer.line(deadline.saturating_duration_since(Instant::now())) {
            let r = parse_report(&line).unwrap_or_else(|| panic!("unexpected line from Python: {line}"));
            assert_eq!(r.channel, "TO_PY");
            assert!(
                want.contains(&(r.size, r.crc32)),
                "Python got bytes we did not send: {r:?}"
            );
            got.insert((r.size, r.crc32));
        }
        if got == want {
            break;
        }
    }
    assert_eq!(got, want, "Python did not receive both messages");
    let stats = lcm.stats();
    assert!(stats.datagrams_sent > RGBD_BYTES.div_ceil(lookaround_lcm::wire::FRAGMENT_MAX_BYTES) as u64);
}

#[test]
fn we_receive_what_python_publishes() {
    require_loopback_multicast();
    let url = test_url(7611);
    let lcm = Lcm::new(&url).unwrap();
    let sub = lcm.subscribe("FROM_PY").unwrap();
    let sizes = format!("{SMALL_BYTES},{RGBD_BYTES}");
    let _peer = Peer::python(&[
        "publish",
        "--url",
        &url,
        "--channel",
        "FROM_PY",
        "--sizes",
        &sizes,
        "--seed",
        "5",
        "--repeat",
        "10",
        "--interval",
        "0.2",
    ]);
    let small = pattern(SMALL_BYTES, 5);
    let big = pattern(RGBD_BYTES, 5);
    let (mut got_small, mut got_big) = (false, false);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !(got_small && got_big) && Instant::now() < deadline {
        let Ok(m) = sub.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        assert_eq!(m.channel.as_ref(), "FROM_PY");
        match m.payload.len() {
            SMALL_BYTES => got_small |= m.payload.as_ref() == small.as_slice(),
            RGBD_BYTES => got_big |= m.payload.as_ref() == big.as_slice(),
            other => panic!("unexpected payload of {other} bytes"),
        }
    }
    assert!(got_small, "no intact {SMALL_BYTES}-byte message from Python");
    assert!(
        got_big,
        "no intact {RGBD_BYTES}-byte fragmented message from Python"
    );
    let stats = lcm.stats();
    assert_eq!(
        stats.drops.bad_magic + stats.drops.fragment_out_of_range + stats.drops.overlap,
        0,
        "{stats:?}"
    );
}

#[test]
fn python_echoes_back_to_us() {
    require_loopback_multicast();
    let url = test_url(7612);
    let lcm = Lcm::new(&url).unwrap();
    let sub = lcm.subscribe("ECHO_BACK").unwrap();
    let peer = Peer::python(&[
        "echo",
        "--url",
        &url,
        "--channel",
        "ECHO_OUT",
        "--out",
        "ECHO_BACK",
        "--count",
        "2",
        "--timeout",
        "20",
    ]);
    peer.wait_ready(Duration::from_secs(15));
    let big = pattern(RGBD_BYTES, 9);
    let mut echoed = false;
    for _round in 0..10 {
        lcm.publish("ECHO_OUT", &big).unwrap();
        if let Ok(m) = sub.recv_timeout(Duration::from_secs(1)) {
            echoed = m.payload.as_ref() == big.as_slice();
            break;
        }
    }
    assert!(
        echoed,
        "the 1.5 MB message did not come back intact through Python"
    );
}
