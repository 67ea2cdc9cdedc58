//! The queue against real files: what it writes reads back through the `mcap` crate's reader, files rotate and
//! stay under the budget oldest-first, and a file cut anywhere recovers exactly its complete chunks.
#![allow(
    clippy::unwrap_used,
    reason = "tests: a failure should stop the test where it happens"
)]

use std::path::{Path, PathBuf};

use lcm_types::Message;
use lcm_types::lookaround::{Goal, Odometry};
use lookaround_queue::{FrameQueue, QueueConfig, Record, Recovery, Written, files};
use proptest::test_runner::{Config, TestRunner};

const T0_NS: u64 = 1_700_000_000_000_000_000;
const SESSION_NS: i64 = 1_700_000_000_000_000_000;
/// Largest record the tests' readers buffer.
const LIMIT: usize = 64 << 20;

/// Small files and chunks so a few hundred kilobytes exercise everything.
fn small_config(dir: &Path) -> QueueConfig {
    QueueConfig {
        dir: dir.to_path_buf(),
        file_max_bytes: 64 * 1024,
        chunk_bytes: 8 * 1024,
        budget_bytes: 256 * 1024,
        free_floor_bytes: 0,
        ..QueueConfig::default()
    }
}

/// Bytes that zstd cannot shrink, so file sizes follow payload sizes.
fn noise(len: usize, seed: u64) -> Vec<u8> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u8
        })
        .collect()
}

/// A raw record on channel `NOISE` (not an LCM message; the queue does not decode what it stores).
fn write_noise(queue: &mut FrameQueue, i: u64, len: usize, step_ns: u64) -> Written {
    let data = noise(len, i);
    queue
        .write(&Record {
            channel: "NOISE",
            type_name: "lookaround.noise_t",
            schema_text: "package lookaround; struct noise_t { byte b[4]; }",
            fingerprint: 0x0123_4567_89ab_cdef,
            log_time_ns: T0_NS + i * step_ns,
            data: &data,
        })
        .unwrap()
}

/// (topic, log time, payload) of every message of a complete file, in file order.
fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

fn complete(dir: &Path) -> Vec<PathBuf> {
    files::list(dir, files::COMPLETE).unwrap()
}

#[test]
fn lcm_messages_read_back_with_schema_fingerprint_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let mut queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS).unwrap();
    let goals: Vec<Goal> = (0..20)
        .map(|i| Goal {
            x_m: f64::from(i),
            policy_name: "random".into(),
            ..Goal::default()
        })
        .collect();
    for (i, goal) in goals.iter().enumerate() {
        let t = T0_NS + i as u64 * 1_000_000;
        assert_eq!(
            queue.write_message("LOOKAROUND_GOAL", goal, t).unwrap(),
            Written::Kept
        );
        queue
            .write_message("LOOKAROUND_ODOM", &Odometry::default(), t)
            .unwrap();
    }
    assert!(
        queue
            .current_file()
            .is_some_and(|p| p.to_string_lossy().ends_with(".mcap.part"))
    );
    let stats = queue.close().unwrap();
    assert_eq!(stats.messages_written, 40);
    let files = complete(dir.path());
    assert_eq!(files.len(), 1);
    assert!(files[0].ends_with("session-20231114T221320Z-00000.mcap"));
    assert_eq!(stats.bytes_written, std::fs::metadata(&files[0]).unwrap().len());

    let bytes = std::fs::read(&files[0]).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(!summary.chunk_indexes.is_empty());
    assert!(summary.chunk_indexes.iter().all(|c| c.compression == "zstd"));
    assert_eq!(summary.stats.unwrap().message_count, 40);
    let mut decoded = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "lcm");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "lcm");
        if m.channel.topic == "LOOKAROUND_GOAL" {
            assert_eq!(schema.name, Goal::TYPE_NAME);
            assert!(
                std::str::from_utf8(&schema.data)
                    .unwrap()
                    .contains("struct goal_t")
            );
            assert_eq!(
                m.channel.metadata["fingerprint"],
                format!("0x{:016x}", Goal::FINGERPRINT)
            );
            decoded.push(Goal::decode(&m.data).unwrap());
        }
    }
    assert_eq!(decoded, goals);
}

#[test]
fn files_rotate_by_size_and_by_duration() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(dir.path());
    let mut queue = FrameQueue::open_at(config.clone(), SESSION_NS).unwrap();
    for i in 0..60 {
        write_noise(&mut queue, i, 3000, 1_000_000);
    }
    let stats = queue.close().unwrap();
    let files = complete(dir.path());
    assert!(files.len() >= 3, "{} files", files.len());
    assert_eq!(stats.files_rotated, files.len() as u64 - 1);
    for f in &files {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(
            len < config.file_max_bytes + 3000 + 16 * 1024,
            "{} is {len} bytes",
            f.display()
        );
    }
    let all: usize = files.iter().map(|f| messages(f).len()).sum();
    assert_eq!(all, 60);

    let dir = tempfile::tempdir().unwrap();
    let config = QueueConfig {
        file_max_s: 1.0,
        ..small_config(dir.path())
    };
    let mut queue = FrameQueue::open_at(config, SESSION_NS).unwrap();
    for i in 0..10 {
        write_noise(&mut queue, i, 100, 300_000_000);
    }
    queue.close().unwrap();
    let counts: Vec<usize> = complete(dir.path()).iter().map(|f| messages(f).len()).collect();
    assert_eq!(counts, [4, 4, 2], "0.3 s apart, no file spans 1 s");
}

#[test]
fn budget_deletes_oldest_first_and_the_newest_survive() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(dir.path());
    let mut queue = FrameQueue::open_at(config.clone(), SESSION_NS).unwrap();
    let total = 400;
    for i in 0..total {
        write_noise(&mut queue, i, 3000, 1_000_000);
    }
    let stats = queue.close().unwrap();
    let files = complete(dir.path());
    assert!(stats.files_deleted_for_budget > 0);
    let on_disk: u64 = files.iter().map(|f| std::fs::metadata(f).unwrap().len()).sum();
    assert!(on_disk <= config.budget_bytes, "{on_disk} bytes on disk");
    let seqs: Vec<u32> = files
        .iter()
        .map(|f| {
            let name = f.file_name().unwrap().to_str().unwrap();
            name["session-20231114T221320Z-".len()..][..5].parse().unwrap()
        })
        .collect();
    let newest = stats.files_rotated as u32;
    assert_eq!(*seqs.last().unwrap(), newest, "the last file written is kept");
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "a contiguous run of the newest: {seqs:?}"
    );
    assert_eq!(
        seqs.len() as u64 + stats.files_deleted_for_budget,
        u64::from(newest) + 1
    );
    let last = messages(files.last().unwrap());
    assert_eq!(
        last.last().unwrap().2,
        noise(3000, total - 1),
        "the newest message survives"
    );

    // A later session in the same directory keeps honouring the budget, and deletes the old session first.
    let mut queue = FrameQueue::open_at(config.clone(), SESSION_NS + 3_600_000_000_000).unwrap();
    for i in 0..200 {
        write_noise(&mut queue, i, 3000, 1_000_000);
    }
    queue.close().unwrap();
    let names: Vec<String> = complete(dir.path())
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| n.starts_with("session-20231114T231320Z")),
        "{names:?}"
    );
}

#[test]
fn a_killed_writer_loses_at_most_the_open_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let config = QueueConfig {
        chunk_bytes: 32 * 1024,
        ..small_config(dir.path())
    };
    let mut queue = FrameQueue::open_at(config.clone(), SESSION_NS).unwrap();
    for i in 0..10 {
        write_noise(&mut queue, i, 500, 1_000_000);
    }
    queue.flush().unwrap();
    for i in 10..15 {
        write_noise(&mut queue, i, 500, 1_000_000);
    }
    // As kill -9 does: no destructor, buffered bytes never reach the file.
    std::mem::forget(queue);
    assert_eq!(files::list(dir.path(), files::PART).unwrap().len(), 1);

    let queue = FrameQueue::open_at(config, SESSION_NS + 1).unwrap();
    assert_eq!(queue.stats().files_recovered, 1);
    let Recovery::Recovered { path, messages: kept } = &queue.recoveries()[0] else {
        panic!("{:?}", queue.recoveries());
    };
    assert_eq!(*kept, 10, "the flushed chunk is kept, the open one is lost");
    let payloads: Vec<Vec<u8>> = messages(path).into_iter().map(|m| m.2).collect();
    assert_eq!(payloads, (0..10).map(|i| noise(500, i)).collect::<Vec<_>>());
    assert!(files::list(dir.path(), files::PART).unwrap().is_empty());
}

#[test]
fn unreadable_leftovers_are_set_aside_never_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let part = dir.path().join("session-20231114T221320Z-00000.mcap.part");
    std::fs::write(&part, b"not an mcap file at all").unwrap();
    let queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS).unwrap();
    assert_eq!(queue.stats().files_set_aside, 1);
    let corrupt = dir.path().join("session-20231114T221320Z-00000.mcap.corrupt");
    assert_eq!(std::fs::read(&corrupt).unwrap(), b"not an mcap file at all");
    assert!(!part.exists());
    drop(queue);
    assert!(corrupt.exists(), "still there after the next session");
}

#[test]
fn below_the_free_disk_floor_recording_stops_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let config = QueueConfig {
        free_floor_bytes: u64::MAX / 4,
        ..small_config(dir.path())
    };
    let mut queue = FrameQueue::open_at(config, SESSION_NS).unwrap();
    assert_eq!(write_noise(&mut queue, 0, 100, 1), Written::DroppedLowDisk);
    assert_eq!(write_noise(&mut queue, 1, 100, 1), Written::DroppedLowDisk);
    let stats = queue.stats();
    assert!(stats.low_disk);
    assert_eq!(stats.recording_stopped_low_disk, 1);
    assert_eq!(stats.messages_dropped_low_disk, 2);
    assert_eq!(stats.messages_written, 0);
    drop(queue);
    assert!(
        std::fs::read_dir(dir.path()).unwrap().next().is_none(),
        "no file was started"
    );
}

/// Cuts a complete file at arbitrary offsets and recovers each cut as a `.part`: exactly the messages of the
/// chunks that end at or before the cut come back, in order; with none, the file (cut short, not damaged)
/// is removed.
#[test]
fn recovery_of_a_cut_file_keeps_exactly_the_complete_chunks() {
    let source_dir = tempfile::tempdir().unwrap();
    let mut queue = FrameQueue::open_at(small_config(source_dir.path()), SESSION_NS).unwrap();
    for i in 0..24 {
        write_noise(&mut queue, i, 700 + (i as usize * 131) % 900, 1_000_000);
        if i % 2 == 0 {
            queue
                .write_message("LOOKAROUND_ODOM", &Odometry::default(), T0_NS + i)
                .unwrap();
        }
    }
    queue.close().unwrap();
    let source = complete(source_dir.path()).remove(0);
    let bytes = std::fs::read(&source).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() >= 3);

    let mut runner = TestRunner::new(Config {
        cases: 64,
        ..Config::default()
    });
    runner
        .run(&(0..=bytes.len()), |cut| {
            let expected: Vec<(String, u64, Vec<u8>)> = summary
                .chunk_indexes
                .iter()
                .filter(|c| c.chunk_start_offset + c.chunk_length <= cut as u64)
                .flat_map(|c| summary.stream_chunk(&bytes, c).unwrap())
                .map(|m| {
                    let m = m.unwrap();
                    (m.channel.topic.clone(), m.log_time, m.data.into_owned())
                })
                .collect();
            let dir = tempfile::tempdir().unwrap();
            let part = dir.path().join("session-20231114T221320Z-00003.mcap.part");
            std::fs::write(&part, &bytes[..cut]).unwrap();
            let queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS).unwrap();
            match queue.recoveries() {
                [Recovery::Recovered { path, messages: n }] => {
                    assert_eq!(*n as usize, expected.len());
                    assert_eq!(messages(path), expected, "cut at {cut}");
                    assert!(
                        mcap::Summary::read(&std::fs::read(path).unwrap())
                            .unwrap()
                            .is_some()
                    );
                }
                [Recovery::Removed { path }] => {
                    assert!(
                        expected.is_empty(),
                        "cut at {cut} lost {} messages",
                        expected.len()
                    );
                    assert!(!path.exists());
                }
                other => panic!("cut at {cut}: {other:?}"),
            }
            assert!(!part.exists());
            Ok(())
        })
        .unwrap();
}

#[test]
fn reading_back_lists_sessions_counts_topics_and_reads_a_cut_file_to_its_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let config = QueueConfig {
        chunk_bytes: 32 * 1024,
        budget_bytes: 4 << 20,
        ..small_config(dir.path())
    };
    // Session one: closed, rotated into several files.
    let mut queue = FrameQueue::open_at(config.clone(), SESSION_NS).unwrap();
    for i in 0..200 {
        write_noise(&mut queue, i, 1000, 1_000_000);
    }
    let odom = Odometry {
        stamp_ns: 5,
        ..Odometry::default()
    };
    queue
        .write_message("LOOKAROUND_ODOM", &odom, T0_NS + 500_000_000)
        .unwrap();
    queue.close().unwrap();
    // Session two: killed with one flushed chunk and one open.
    let mut queue = FrameQueue::open_at(config, SESSION_NS + 3_600_000_000_000).unwrap();
    for i in 0..10 {
        write_noise(&mut queue, i, 1000, 1_000_000);
    }
    queue.flush().unwrap();
    for i in 10..15 {
        write_noise(&mut queue, i, 1000, 1_000_000);
    }
    std::mem::forget(queue);

    let sessions = lookaround_queue::sessions(dir.path()).unwrap();
    let names: Vec<&str> = sessions.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["session-20231114T221320Z", "session-20231114T231320Z"]);
    let first: Vec<_> = sessions[0]
        .files
        .iter()
        .map(|p| lookaround_queue::inspect(p, LIMIT).unwrap())
        .collect();
    assert!(first.len() >= 2, "session one rotated: {first:?}");
    assert!(
        first
            .iter()
            .all(|f| f.state == lookaround_queue::FileState::Complete && f.stopped.is_none())
    );
    let noise_total: u64 = first.iter().map(|f| f.count("NOISE")).sum();
    assert_eq!(noise_total, 200, "every message of the session is counted once");
    assert_eq!(first.iter().map(|f| f.count("LOOKAROUND_ODOM")).sum::<u64>(), 1);
    let last = first.last().unwrap();
    assert_eq!(last.topics["LOOKAROUND_ODOM"].type_name, "lookaround.odometry_t");
    assert_eq!(first[0].time_range_ns.unwrap().0, T0_NS);
    assert_eq!(last.time_range_ns.unwrap().1, T0_NS + 500_000_000);
    // The message reads back with its declared fingerprint, and decodes.
    let mut seen = Vec::new();
    let end = lookaround_queue::read_messages::<()>(&last.path, LIMIT, |m| {
        if m.topic == "LOOKAROUND_ODOM" {
            assert_eq!(m.fingerprint, Some(Odometry::FINGERPRINT));
            seen.push(Odometry::decode(m.data).unwrap());
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(end, Ok(lookaround_queue::End::Complete));
    assert_eq!(seen, [odom]);

    // The killed session's .part reads as far as its flushed chunk, and says where it stopped.
    assert_eq!(sessions[1].files.len(), 1);
    let part = lookaround_queue::inspect(&sessions[1].files[0], LIMIT).unwrap();
    assert_eq!(part.state, lookaround_queue::FileState::Part);
    assert_eq!(part.count("NOISE"), 10);
    assert!(part.stopped.is_some(), "{part:?}");
    // A reader callback's error stops the reading and comes back.
    let stopped = lookaround_queue::read_messages(&first[0].path, LIMIT, |_| Err("enough")).unwrap();
    assert_eq!(stopped, Err("enough"));
}

// ---- Faults: a full disk, empty leftovers, verification, session names ----

/// A small tmpfs mounted for one test (the test runs as root), unmounted when dropped.
struct SmallFs {
    dir: tempfile::TempDir,
}

impl SmallFs {
    /// `None` (with the reason printed) where mounting is not allowed.
    fn mount(bytes: u64) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let status = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir.path())
            .status();
        match status {
            Ok(s) if s.success() => Some(Self { dir }),
            other => {
                eprintln!(
                    "SKIPPED: cannot mount a {bytes}-byte tmpfs on {} ({other:?}); needs root",
                    dir.path().display()
                );
                None
            }
        }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Fills the filesystem with one file; returns its path.
    fn fill(&self) -> PathBuf {
        use std::io::Write as _;
        let path = self.path().join("filler");
        let mut f = std::fs::File::create(&path).unwrap();
        let block = vec![0xA5u8; 4096];
        while f.write_all(&block).is_ok() {}
        let _ = f.sync_all();
        path
    }
}

impl Drop for SmallFs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(self.dir.path()).status();
    }
}

/// Every session file of `dir`, in any state.
fn session_files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.unwrap().file_name().into_string().ok())
        .filter(|n| n.starts_with("session-"))
        .collect();
    names.sort();
    names
}

#[test]
fn a_full_disk_costs_one_file_and_recording_resumes_when_it_frees() {
    let Some(fs) = SmallFs::mount(1 << 20) else { return };
    let mut queue = FrameQueue::open_at(small_config(fs.path()), SESSION_NS).unwrap();
    queue.set_retry_interval(std::time::Duration::ZERO);
    for i in 0..20 {
        assert_eq!(write_noise(&mut queue, i, 1000, 1_000_000), Written::Kept);
    }
    let filler = fs.fill();
    let mut errors = 0;
    for i in 20..220 {
        let data = noise(1000, i);
        let record = Record {
            channel: "NOISE",
            type_name: "lookaround.noise_t",
            schema_text: "package lookaround; struct noise_t { byte b[4]; }",
            fingerprint: 0x0123_4567_89ab_cdef,
            log_time_ns: T0_NS + i * 1_000_000,
            data: &data,
        };
        match queue.write(&record) {
            Ok(Written::Kept) | Ok(Written::DroppedAfterError) => {}
            Ok(other) => panic!("{other:?}"),
            Err(_) => errors += 1,
        }
    }
    let stats = queue.stats();
    assert_eq!(errors, 1, "one error, then recording stops: {stats:?}");
    assert_eq!(stats.recording_stopped_write_error, 1);
    assert!(stats.write_error_stop);
    assert!(stats.messages_dropped_write_error > 100);
    assert!(queue.stopped_reason().unwrap().contains("write error"));
    let during = session_files(fs.path());
    assert!(during.len() <= 2, "files while the disk was full: {during:?}");

    std::fs::remove_file(&filler).unwrap();
    for i in 220..240 {
        assert_eq!(write_noise(&mut queue, i, 1000, 1_000_000), Written::Kept);
    }
    assert!(queue.stopped_reason().is_none(), "resumed");
    assert!(!queue.stats().write_error_stop);
    queue.close().unwrap();
    let after = session_files(fs.path());
    assert!(after.len() <= 3, "files after the episode: {after:?}");

    let reopened = FrameQueue::open_at(small_config(fs.path()), SESSION_NS + 1).unwrap();
    assert_eq!(reopened.stats().files_set_aside, 0);
    drop(reopened);
    let names = session_files(fs.path());
    assert!(!names.iter().any(|n| n.ends_with(files::CORRUPT)), "{names:?}");
    assert!(!names.iter().any(|n| n.ends_with(files::PART)), "{names:?}");
    let kept: usize = complete(fs.path()).iter().map(|p| messages(p).len()).sum();
    assert!(
        kept >= 20,
        "the records before and after the full disk are kept: {kept}"
    );
}

#[test]
fn empty_unfinished_files_are_removed_not_set_aside() {
    let dir = tempfile::tempdir().unwrap();
    // What a write interrupted before its first chunk leaves: nothing, or the header alone.
    std::fs::write(dir.path().join("session-20231114T221320Z-00000.mcap.part"), b"").unwrap();
    let mut queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS).unwrap();
    assert_eq!(queue.stats().files_recovered_empty, 1, "{:?}", queue.recoveries());
    write_noise(&mut queue, 0, 100, 1);
    let part = queue.current_file().unwrap().to_path_buf();
    std::mem::forget(queue);
    let header_only = std::fs::read(&part).unwrap();
    assert!(!header_only.is_empty());
    let queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS + 1).unwrap();
    assert_eq!(queue.stats().files_set_aside, 0, "{:?}", queue.recoveries());
    assert_eq!(queue.stats().files_recovered_empty, 1);
    assert!(
        queue
            .recoveries()
            .iter()
            .all(|r| matches!(r, Recovery::Removed { .. })),
        "{:?}",
        queue.recoveries()
    );
    drop(queue);
    assert!(
        session_files(dir.path()).is_empty(),
        "{:?}",
        session_files(dir.path())
    );
}

#[test]
fn verify_reports_set_aside_files_without_failing_and_fails_a_damaged_complete_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS).unwrap();
    for i in 0..40 {
        queue
            .write_message("LOOKAROUND_ODOM", &Odometry::default(), T0_NS + i * 1_000_000)
            .unwrap();
    }
    queue.close().unwrap();
    let corrupt = dir.path().join("session-20231114T221319Z-00000.mcap.corrupt");
    std::fs::write(&corrupt, b"not an mcap file at all").unwrap();
    let report = lookaround_queue::verify(dir.path(), &[], LIMIT).unwrap();
    assert_eq!(report.files.len(), 2);
    assert_eq!(report.set_aside(), 1);
    assert!(report.passed(), "{report:?}");
    let good = complete(dir.path()).remove(0);
    let verdict = report.files.iter().find(|f| f.path == good).unwrap();
    assert_eq!(
        (verdict.messages, &verdict.verdict),
        (40, &lookaround_queue::Verdict::Ok)
    );

    // A flipped byte inside the first chunk: its CRC fails.
    let mut bytes = std::fs::read(&good).unwrap();
    let at = bytes.len() / 3;
    bytes[at] ^= 0xFF;
    std::fs::write(&good, &bytes).unwrap();
    let report = lookaround_queue::verify(dir.path(), &[], LIMIT).unwrap();
    assert_eq!(report.bad(), 1, "{report:?}");
    assert!(!report.passed());
}

#[test]
fn two_sessions_started_in_the_same_second_get_different_names() {
    let dir = tempfile::tempdir().unwrap();
    for start in [SESSION_NS, SESSION_NS + 400_000_000] {
        let mut queue = FrameQueue::open_at(small_config(dir.path()), start).unwrap();
        write_noise(&mut queue, 0, 100, 1);
        queue.close().unwrap();
    }
    let sessions = lookaround_queue::sessions(dir.path()).unwrap();
    let names: Vec<&str> = sessions.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["session-20231114T221320Z", "session-20231114T221320Z_01"]);
}

#[test]
fn recovery_reports_each_unfinished_file_before_recovering_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut queue = FrameQueue::open_at(small_config(dir.path()), SESSION_NS).unwrap();
    for i in 0..10 {
        write_noise(&mut queue, i, 1000, 1);
    }
    queue.flush().unwrap();
    let part = queue.current_file().unwrap().to_path_buf();
    std::mem::forget(queue);
    let size = std::fs::metadata(&part).unwrap().len();
    let mut seen = Vec::new();
    let queue = FrameQueue::open_reporting(small_config(dir.path()), SESSION_NS + 1, &mut |p, bytes| {
        seen.push((p.to_path_buf(), bytes));
    })
    .unwrap();
    assert_eq!(seen, [(part, size)]);
    assert_eq!(queue.stats().files_recovered, 1);
}
