//! The udpm provider against itself on loopback: self-delivery, sharing a port between instances, the
//! receive buffer the kernel granted, hostile datagrams counted by reason, and typed helpers.

#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

mod common;

use std::net::UdpSocket;
use std::time::Duration;

use common::{RGBD_BYTES, pattern, require_loopback_multicast, test_url};
use lcm_types::{DecodeError, Message};
use lookaround_lcm::{Lcm, LcmError, RecvError};

const WAIT: Duration = Duration::from_secs(5);

#[test]
fn own_messages_come_back_small_and_fragmented() {
    require_loopback_multicast();
    let lcm = Lcm::new(&test_url(7615)).unwrap();
    let sub = lcm.subscribe("SELF_.*").unwrap();
    let big = pattern(RGBD_BYTES, 1);
    lcm.publish("SELF_SMALL", b"tiny").unwrap();
    lcm.publish("SELF_BIG", &big).unwrap();
    lcm.publish("NOT_SELF", b"ignored").unwrap();
    let first = sub.recv_timeout(WAIT).unwrap();
    let second = sub.recv_timeout(WAIT).unwrap();
    assert_eq!(
        (first.channel.as_ref(), first.payload.as_ref()),
        ("SELF_SMALL", &b"tiny"[..])
    );
    assert_eq!(second.channel.as_ref(), "SELF_BIG");
    assert!(
        second.payload.as_ref() == big.as_slice(),
        "fragmented self-delivery corrupted"
    );
    let stats = lcm.stats();
    assert_eq!(stats.messages_published, 3);
    assert!(
        stats.recv_buffer.granted_bytes >= 8 << 20,
        "recv_buf_size not applied: {:?}",
        stats.recv_buffer
    );
    assert_eq!(stats.reassembly_bytes_in_use, 0);
}

#[test]
fn two_instances_share_a_port() {
    require_loopback_multicast();
    let url = test_url(7616);
    let a = Lcm::new(&url).unwrap();
    let b = Lcm::new(&url).unwrap();
    let sub_a = a.subscribe("SHARED").unwrap();
    let sub_b = b.subscribe("SHARED").unwrap();
    a.publish("SHARED", b"from a").unwrap();
    assert_eq!(sub_a.recv_timeout(WAIT).unwrap().payload.as_ref(), b"from a");
    assert_eq!(sub_b.recv_timeout(WAIT).unwrap().payload.as_ref(), b"from a");
}

#[test]
fn hostile_datagrams_are_counted_and_harmless() {
    require_loopback_multicast();
    let port = 7617;
    let lcm = Lcm::new(&test_url(port)).unwrap();
    let sub = lcm.subscribe(".*").unwrap();
    let raw = UdpSocket::bind("0.0.0.0:0").unwrap();
    raw.set_multicast_ttl_v4(0).unwrap();
    let group = ("239.255.76.67", port);
    let mut huge = b"LC03\0\0\0\x01".to_vec();
    huge.extend_from_slice(&u32::MAX.to_be_bytes()); // payload_size 4 GiB
    huge.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0xff, 0xff]);
    huge.extend_from_slice(b"H\0data");
    let mut many = b"LC03\0\0\0\x02".to_vec();
    many.extend_from_slice(&10u32.to_be_bytes()); // 10 bytes in 65535 fragments
    many.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0xff, 0xff]);
    many.extend_from_slice(b"M\0x");
    let hostile: [&[u8]; 5] = [b"XXXXXXXXXXXX", b"LC0", b"LC02\0\0\0\x01NO_NUL", &huge, &many];
    for datagram in hostile {
        raw.send_to(datagram, group).unwrap();
    }
    lcm.publish("AFTER", b"still alive").unwrap();
    let m = sub.recv_timeout(WAIT).unwrap();
    assert_eq!(m.channel.as_ref(), "AFTER");
    let drops = lcm.stats().drops;
    assert_eq!(
        (
            drops.bad_magic,
            drops.short_packet,
            drops.channel_unterminated,
            drops.payload_too_large,
            drops.bad_fragment_count
        ),
        (1, 1, 1, 1, 1),
        "{drops:?}"
    );
}

#[test]
fn bad_channels_and_patterns_are_errors() {
    require_loopback_multicast();
    let lcm = Lcm::new(&test_url(7618)).unwrap();
    let err = lcm.publish(&"C".repeat(64), b"").unwrap_err();
    assert!(matches!(err, LcmError::Encode(_)), "{err}");
    assert!(err.to_string().contains("63"), "{err}");
    assert!(matches!(lcm.subscribe("[unclosed"), Err(LcmError::Subscribe(_))));
    assert!(matches!(
        Lcm::new("udpm://239.255.76.67:7618?bogus=1"),
        Err(LcmError::Url(_))
    ));
}

/// A hand-written message type: fingerprint then one big-endian i64.
#[derive(Debug, Clone, PartialEq)]
struct Counter {
    value: i64,
}

impl Message for Counter {
    const TYPE_NAME: &'static str = "test.counter_t";
    const FINGERPRINT: u64 = 0x0123_4567_89ab_cdef;

    fn encoded_size(&self) -> usize {
        16
    }

    fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&Self::FINGERPRINT.to_be_bytes());
        out.extend_from_slice(&self.value.to_be_bytes());
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let truncated = DecodeError::Truncated {
            type_name: Self::TYPE_NAME,
            offset: 0,
            needed: 16,
            available: bytes.len(),
        };
        let fp: [u8; 8] = bytes
            .get(..8)
            .and_then(|b| b.try_into().ok())
            .ok_or(truncated.clone())?;
        let found = u64::from_be_bytes(fp);
        if found != Self::FINGERPRINT {
            return Err(DecodeError::Fingerprint {
                type_name: Self::TYPE_NAME,
                expected: Self::FINGERPRINT,
                found,
            });
        }
        let value: [u8; 8] = bytes
            .get(8..16)
            .and_then(|b| b.try_into().ok())
            .ok_or(truncated)?;
        Ok(Counter {
            value: i64::from_be_bytes(value),
        })
    }
}

#[test]
fn typed_subscription_decodes_and_counts_errors() {
    for url in ["memq://".to_owned(), test_url(7619)] {
        if url.starts_with("udpm") {
            require_loopback_multicast();
        }
        let lcm = Lcm::new(&url).unwrap();
        let sub = lcm.subscribe_msg::<Counter>("COUNTER").unwrap();
        lcm.publish("COUNTER", b"not a counter").unwrap();
        lcm.publish_msg("COUNTER", &Counter { value: -42 }).unwrap();
        let got = sub.recv_timeout(WAIT).unwrap();
        assert_eq!(got.message, Counter { value: -42 }, "{url}");
        assert_eq!(sub.decode_errors(), 1, "{url}");
        assert!(
            matches!(sub.last_decode_error(), Some(DecodeError::Fingerprint { .. })),
            "{url}"
        );
        assert_eq!(sub.try_recv().unwrap_err(), RecvError::Timeout);
    }
}

fn running_as_root() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let uid_line = status.lines().find(|l| l.starts_with("Uid:")).unwrap();
    uid_line.split_whitespace().nth(2) == Some("0") // effective uid
}

#[test]
fn recv_buf_size_above_rmem_max_is_forced_as_root() {
    require_loopback_multicast();
    let rmem_max: usize = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let requested = 2 * rmem_max;
    let lcm = Lcm::new(&format!(
        "udpm://239.255.76.67:7608?ttl=0&recv_buf_size={requested}"
    ))
    .unwrap();
    let granted = lcm.stats().recv_buffer;
    assert_eq!(granted.requested_bytes, requested);
    if running_as_root() {
        assert!(
            granted.forced && granted.granted_bytes >= 2 * requested,
            "{granted:?}"
        );
    } else {
        assert!(
            !granted.forced && granted.granted_bytes <= 2 * rmem_max,
            "{granted:?}"
        );
    }
}
