//! The LCM carrier over the in-process `memq://` provider and over real loopback multicast.
#![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose

use std::sync::Arc;
use std::time::Duration;

use lcm_types::{DecodeError, Message};
use lookaround_lcm::Lcm;
use lookaround_ports::{Binding, LcmBinding, PortError, Ports};

#[derive(Debug, Clone, PartialEq)]
struct Note(Vec<u8>);

impl Message for Note {
    const TYPE_NAME: &'static str = "test.note_t";
    const FINGERPRINT: u64 = 0x1122_3344_5566_7788;
    fn encoded_size(&self) -> usize {
        8 + self.0.len()
    }
    fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&Self::FINGERPRINT.to_be_bytes());
        out.extend_from_slice(&self.0);
    }
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        match bytes.split_first_chunk::<8>() {
            Some((fp, body)) if u64::from_be_bytes(*fp) == Self::FINGERPRINT => Ok(Self(body.to_vec())),
            Some((fp, _)) => Err(DecodeError::Fingerprint {
                type_name: Self::TYPE_NAME,
                expected: Self::FINGERPRINT,
                found: u64::from_be_bytes(*fp),
            }),
            None => Err(DecodeError::Truncated {
                type_name: Self::TYPE_NAME,
                offset: 0,
                needed: 8,
                available: bytes.len(),
            }),
        }
    }
}

fn round_trip(url: &str, payload_len: usize) {
    let lcm = Arc::new(Lcm::new(url).unwrap());
    let mut ports = Ports::with_lcm(lcm);
    let binding = Binding::Lcm(LcmBinding::new("TEST_PORTS_NOTE"));
    let mut rx = ports.input::<Note>("/test/note:i", &binding).unwrap();
    let mut tx = ports.output::<Note>("/test/note:o", &binding).unwrap();
    let sent = Note((0..payload_len).map(|i| (i % 251) as u8).collect());
    tx.send(&sent).unwrap();
    assert_eq!(rx.recv(Duration::from_secs(5)).unwrap(), Some(sent));
}

#[test]
fn memq_carries_a_port() {
    round_trip("memq://", 1000);
}

#[test]
fn loopback_multicast_carries_a_fragmented_port_message() {
    round_trip("udpm://239.255.76.67:7681?ttl=0&recv_buf_size=8388608", 300_000);
}

#[test]
fn channel_names_are_not_patterns() {
    let lcm = Arc::new(Lcm::new("memq://").unwrap());
    let mut ports = Ports::with_lcm(Arc::clone(&lcm));
    let mut rx = ports
        .input::<Note>("/test/dot:i", &Binding::Lcm(LcmBinding::new("A.B")))
        .unwrap();
    lcm.publish("AXB", &Note(vec![1]).encode_to_vec()).unwrap();
    assert_eq!(
        rx.recv(Duration::from_millis(100)).unwrap(),
        None,
        "'.' in a channel is literal"
    );
}

#[test]
fn an_lcm_binding_without_an_lcm_instance_is_a_clear_error() {
    let err = Ports::new()
        .input::<Note>("/test/x:i", &Binding::Lcm(LcmBinding::new("X")))
        .unwrap_err();
    assert!(matches!(err, PortError::NoLcm { .. }), "{err}");
    assert!(err.to_string().contains("/test/x:i"));
}
