//! The frame queue: the keyframes the robot keeps for the nightly fine-tune, as bounded, crash-safe MCAP files.
//!
//! For: deciding which frames are keyframes ([`Keyframer`]: travelled distance, turned angle, a rate cap), and
//! writing LCM-encoded messages (RGB-D frames, detections, odometry, map snapshots) into session files that
//! rotate by size and duration, stay under a disk budget (oldest complete files deleted first), stop recording
//! when free disk falls below a floor, and survive a crash ([`FrameQueue`], [`recover_part`]). Every record
//! is readable by the standard MCAP tools: message and schema encoding `lcm`, the `.lcm` source as schema
//! data, the fingerprint in the channel metadata.
//!
//! Reading back: every message of a file in order ([`read_messages`], which also reads what a crash left),
//! a file's topics, counts and time range ([`inspect`]), the sessions of a directory ([`sessions`]), and
//! the check the nightly job starts with ([`verify`]: set-aside files reported, not failing).
//!
//! Not for: transport (the daemon hands plain records in; this crate knows no LCM URL or port), decoding or
//! exporting for people (`lookaround queue` does that), or threads (the caller owns the thread; see
//! [`FrameQueue`]).
//!
//! Crash-safety rule: a file is written as `*.mcap.part` and renamed to `*.mcap` only once its summary is
//! synced; every finished chunk is synced; so a kill or power cut loses at most the chunk being written, and
//! the next [`FrameQueue::open`] rewrites the complete chunks of every `*.mcap.part` into a proper `*.mcap`
//! (removes it if it ended before its first chunk was complete; renames it `*.mcap.corrupt` if it is
//! damaged with nothing readable: never deletes that).

mod config;
mod error;
pub mod files;
mod keyframe;
mod queue;
mod read;
mod recover;
mod verify;

pub use config::{KeyframeConfig, QueueConfig};
pub use error::QueueError;
pub use files::{FINGERPRINT_KEY, LCM_ENCODING};
pub use keyframe::{Keyframer, Pose2};
pub use queue::{FrameQueue, MAX_CHANNELS, QueueStats, RETRY_INTERVAL, Record, Written, free_bytes};
pub use read::{
    End, FileInfo, FileState, MessageView, Session, TopicCount, inspect, read_messages, session_of, sessions,
    sessions_of_files,
};
pub use recover::{RECOVERY_ZSTD_LEVEL, Recovery, recover_part};
pub use verify::{FileVerdict, Verdict, VerifyReport, verify, verify_file};
