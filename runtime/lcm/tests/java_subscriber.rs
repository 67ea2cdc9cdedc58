//! The real `lcm.jar` (the Java library `lcm-spy` runs on) receives our fragmented 640×480 RGB-D-sized
//! message: tests/transport/SizeSubscriber.java is compiled with `javac` into a temporary directory and
//! prints the size and CRC-32 of what it received.

#![allow(clippy::unwrap_used, reason = "a test fails loudly on the first bad value")]

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

use common::{Peer, RGBD_BYTES, crc32, pattern, repo_root, require_loopback_multicast, test_url};
use lookaround_lcm::Lcm;

fn lcm_jar() -> std::path::PathBuf {
    let jar = repo_root().join(".venv/lib/python3.11/site-packages/share/java/lcm.jar");
    assert!(
        jar.exists(),
        "{} is missing: the pip package lcm==1.5.3 ships it",
        jar.display()
    );
    jar
}

#[test]
fn java_lcm_receives_our_fragmented_frame() {
    require_loopback_multicast();
    let url = test_url(7614);
    let jar = lcm_jar();
    let classes = std::env::temp_dir().join(format!("lookaround_lcm_java_{}", std::process::id()));
    std::fs::create_dir_all(&classes).unwrap();
    let javac = Command::new("javac")
        .arg("-cp")
        .arg(&jar)
        .arg("-d")
        .arg(&classes)
        .arg(repo_root().join("tests/transport/SizeSubscriber.java"))
        .status()
        .unwrap_or_else(|e| panic!("cannot run javac (apt-get install default-jdk-headless): {e}"));
    assert!(javac.success(), "javac failed on SizeSubscriber.java");

    let classpath = format!("{}:{}", classes.display(), jar.display());
    let mut command = Command::new("java");
    command.args(["-cp", &classpath, "SizeSubscriber", &url, "TO_JAVA", "2", "30"]);
    let mut java = Peer::spawn("java SizeSubscriber", command);
    java.wait_ready(Duration::from_secs(30));

    let lcm = Lcm::new(&url).unwrap();
    let small = pattern(1000, 6);
    let big = pattern(RGBD_BYTES, 7);
    let want = [
        format!("size {} crc32 {}", small.len(), crc32(&small)),
        format!("size {} crc32 {}", big.len(), crc32(&big)),
    ];
    let mut got: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while got.len() < 2 && Instant::now() < deadline {
        lcm.publish("TO_JAVA", &small).unwrap();
        lcm.publish("TO_JAVA", &big).unwrap();
        while let Some(line) = java.line(Duration::from_millis(500)) {
            assert!(
                want.contains(&line),
                "Java received bytes we did not send: {line}"
            );
            if !got.contains(&line) {
                got.push(line);
            }
        }
    }
    assert!(
        got.contains(&want[1]),
        "Java did not receive the fragmented frame (got {got:?})"
    );
    assert!(
        got.contains(&want[0]),
        "Java did not receive the small message (got {got:?})"
    );
    assert!(
        java.wait_success(Duration::from_secs(10)),
        "the Java subscriber did not exit cleanly"
    );
    std::fs::remove_dir_all(&classes).unwrap();
}
