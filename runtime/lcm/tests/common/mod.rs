//! Shared helpers of the cross-process tests: the repo's Python and Java peers, payload patterns, and the
//! loopback-multicast precondition (which fails loudly, never skips).

#![allow(dead_code, reason = "each test binary uses its own subset of the helpers")]
#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

/// Bytes of a 640×480 RGB-D frame: rgb8 colour plus z16 depth.
pub const RGBD_BYTES: usize = 640 * 480 * 3 + 640 * 480 * 2;

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

pub fn venv_bin(name: &str) -> PathBuf {
    let path = repo_root().join(".venv/bin").join(name);
    assert!(
        path.exists(),
        "{} is missing: create the virtualenv with `python3 -m venv .venv && .venv/bin/pip install -r tools/requirements.txt`",
        path.display()
    );
    path
}

/// A tool binary the pip package `lcm` ships (the `.venv/bin` entries are Python wrappers that leave the
/// real binary running when killed).
pub fn lcm_tool(name: &str) -> PathBuf {
    let path = repo_root()
        .join(".venv/lib/python3.11/site-packages/bin")
        .join(name);
    assert!(
        path.exists(),
        "{} is missing: `.venv/bin/pip install lcm==1.5.3` ships it",
        path.display()
    );
    path
}

pub fn peer_script() -> PathBuf {
    repo_root().join("tests/transport/lcm_peer.py")
}

/// Fails the test with the two `ip` commands when loopback multicast is not set up.
pub fn require_loopback_multicast() {
    if let Err(e) = lookaround_lcm::check_loopback_multicast() {
        panic!("{e}");
    }
}

/// A udpm URL on a port of the test's own, with a receive buffer big enough for 1.5 MB frames.
pub fn test_url(port: u16) -> String {
    format!("udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=8388608")
}

/// Byte i is (31 i + seed) mod 256, as `pattern()` in tests/transport/lcm_peer.py.
pub fn pattern(size: usize, seed: u8) -> Vec<u8> {
    (0..size)
        .map(|i| (i.wrapping_mul(31) as u8).wrapping_add(seed))
        .collect()
}

pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// A child process whose stdout lines arrive on a channel; killed when dropped.
pub struct Peer {
    child: Child,
    lines: Receiver<String>,
    name: String,
}

impl Peer {
    pub fn spawn(name: &str, mut command: Command) -> Peer {
        let mut child = command
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Peer {
            child,
            lines,
            name: name.to_owned(),
        }
    }

    pub fn python(args: &[&str]) -> Peer {
        let mut command = Command::new(venv_bin("python"));
        command.arg(peer_script()).args(args);
        Peer::spawn(&format!("lcm_peer.py {}", args.first().unwrap_or(&"")), command)
    }

    /// The next stdout line, or `None` after `timeout` (or when the peer closed stdout).
    pub fn line(&self, timeout: Duration) -> Option<String> {
        self.lines.recv_timeout(timeout).ok()
    }

    /// Waits for a line equal to `READY` (skipping others) within `timeout`.
    pub fn wait_ready(&self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while let Some(line) = self.line(deadline.saturating_duration_since(Instant::now())) {
            if line == "READY" {
                return;
            }
        }
        panic!("{} did not print READY within {timeout:?}", self.name);
    }

    /// Waits for the process to exit within `timeout`; true if it exited with status 0.
    pub fn wait_success(&mut self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status.success();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// A JSON line of lcm_peer.py: {"channel", "size", "crc32", ...}; parsed without a JSON crate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Report {
    pub channel: String,
    pub size: usize,
    pub crc32: u32,
}

pub fn parse_report(line: &str) -> Option<Report> {
    let field = |key: &str| -> Option<&str> {
        let start = line.find(&format!("\"{key}\": "))? + key.len() + 4;
        let rest = &line[start..];
        let end = rest.find([',', '}']).unwrap_or(rest.len());
        Some(rest[..end].trim().trim_matches('"'))
    };
    Some(Report {
        channel: field("channel")?.to_owned(),
        size: field("size")?.parse().ok()?,
        crc32: field("crc32")?.parse().ok()?,
    })
}
