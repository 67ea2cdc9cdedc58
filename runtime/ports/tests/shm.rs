//! The iceoryx2 carrier through real shared memory: in one process and across two.
#![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose

use std::process::Command;
use std::time::Duration;

use lcm_types::{DecodeError, Message};
use lookaround_ports::{Binding, PortError, Ports, ShmBinding};

/// A test-only message: a fingerprint of our choosing and a byte body.
#[derive(Debug, Clone, PartialEq)]
struct Blob<const FP: u64>(Vec<u8>);

impl<const FP: u64> Message for Blob<FP> {
    const TYPE_NAME: &'static str = "test.blob_t";
    const FINGERPRINT: u64 = FP;
    fn encoded_size(&self) -> usize {
        8 + self.0.len()
    }
    fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&FP.to_be_bytes());
        out.extend_from_slice(&self.0);
    }
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let Some((fp, body)) = bytes.split_first_chunk::<8>() else {
            return Err(DecodeError::Truncated {
                type_name: Self::TYPE_NAME,
                offset: 0,
                needed: 8,
                available: bytes.len(),
            });
        };
        let found = u64::from_be_bytes(*fp);
        if found != FP {
            return Err(DecodeError::Fingerprint {
                type_name: Self::TYPE_NAME,
                expected: FP,
                found,
            });
        }
        Ok(Self(body.to_vec()))
    }
}

type Frame = Blob<0x1234_5678_9abc_def0>;
type Other = Blob<0x0fed_cba9_8765_4321>;

fn unique_service(tag: &str) -> String {
    format!("lookaround-test/{tag}/{}", std::process::id())
}

fn frame_like(len: usize, seed: u8) -> Vec<u8> {
    (0..len)
        .map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed))
        .collect()
}

#[test]
fn a_camera_sized_frame_crosses_shared_memory_intact() {
    let binding = Binding::Iceoryx2(ShmBinding::new(unique_service("frame")));
    let mut ports = Ports::new();
    let mut rx = ports.input::<Frame>("/test/rgbd:i", &binding).unwrap();
    let mut tx = ports.output::<Frame>("/test/rgbd:o", &binding).unwrap();
    let sent: Frame = Blob(frame_like(640 * 480 * 5, 7));
    tx.send(&sent).unwrap();
    let got = rx
        .recv(Duration::from_secs(5))
        .unwrap()
        .expect("a frame within 5 s");
    assert_eq!(got, sent);
    assert_eq!(rx.stats().messages, 1);
    assert_eq!(
        rx.recv(Duration::from_millis(20)).unwrap(),
        None,
        "exactly one message was sent"
    );
}

#[test]
fn a_wrong_type_on_a_port_is_counted_not_delivered() {
    let binding = Binding::Iceoryx2(ShmBinding::new(unique_service("wrongtype")));
    let mut ports = Ports::new();
    let mut rx = ports.input::<Frame>("/test/in:i", &binding).unwrap();
    let mut wrong = ports.output::<Other>("/test/out:o", &binding).unwrap();
    wrong.send(&Blob(vec![1, 2, 3])).unwrap();
    assert_eq!(rx.recv(Duration::from_millis(200)).unwrap(), None);
    assert_eq!(rx.stats().decode_errors, 1);
    assert!(matches!(rx.last_error(), Some(DecodeError::Fingerprint { .. })));
}

#[test]
fn a_message_over_the_budget_is_an_error_naming_the_service() {
    let mut binding = ShmBinding::new(unique_service("budget"));
    binding.max_message_bytes = 1024;
    let mut ports = Ports::new();
    let mut tx = ports
        .output::<Frame>("/test/out:o", &Binding::Iceoryx2(binding.clone()))
        .unwrap();
    let err = tx.send(&Blob(vec![0; 2000])).unwrap_err();
    assert!(
        matches!(
            err,
            PortError::TooLarge {
                len: 2008,
                max: 1024,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains(&binding.service));
}

#[test]
fn direction_suffix_must_match_the_end_opened() {
    let binding = Binding::Iceoryx2(ShmBinding::new(unique_service("dir")));
    let err = Ports::new()
        .output::<Frame>("/test/rgbd:i", &binding)
        .unwrap_err();
    assert!(err.to_string().contains("/test/rgbd:i"), "{err}");
}

/// The child half of `frames_cross_between_processes`: runs only when the parent sets the variable.
#[test]
fn child_publisher() {
    let Ok(service) = std::env::var("LOOKAROUND_TEST_SHM_CHILD") else {
        return;
    };
    let binding = Binding::Iceoryx2(ShmBinding::new(service));
    let mut tx = Ports::new().output::<Frame>("/child/frames:o", &binding).unwrap();
    // The parent's reader exists before we start; send a numbered sequence slowly enough for depth 2.
    for i in 0..20u8 {
        tx.send(&Blob(frame_like(100_000, i))).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn frames_cross_between_processes() {
    let service = unique_service("xproc");
    let mut binding = ShmBinding::new(service.clone());
    binding.queue_depth = 32;
    let binding = Binding::Iceoryx2(binding);
    let mut rx = Ports::new().input::<Frame>("/parent/frames:i", &binding).unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_publisher", "--nocapture"])
        .env("LOOKAROUND_TEST_SHM_CHILD", &service)
        .spawn()
        .unwrap();
    let mut seen = Vec::new();
    while seen.len() < 20 {
        match rx.recv(Duration::from_secs(10)).unwrap() {
            Some(frame) => seen.push(frame),
            None => break,
        }
    }
    assert!(child.wait().unwrap().success());
    assert_eq!(
        seen.len(),
        20,
        "every frame of the child arrives (queue depth 32 > 20 sent)"
    );
    for (i, frame) in seen.iter().enumerate() {
        assert_eq!(
            frame.0,
            frame_like(100_000, i as u8),
            "frame {i} intact and in order"
        );
    }
}
