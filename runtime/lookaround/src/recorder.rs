//! The frame queue on its own thread. The daemon picks keyframes (by motion and rate) and hands them over
//! a bounded channel; it never waits for the disk. When the writer falls behind, keyframes are dropped
//! and counted, never queued without bound.

use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

use anyhow::Context as _;
use lcm_types::lookaround::{Detections, Odometry, RgbdFrame};
use lookaround_daemon::pose::odometry_message;
use lookaround_daemon::sync::Synced;
use lookaround_queue::{FrameQueue, Keyframer, QueueConfig, QueueStats};

/// Keyframes waiting for the writer thread, at most (each about 1.5 MB at 640×480).
const PENDING_KEYFRAMES: usize = 4;

/// MCAP topics of the three records of a keyframe (our default LCM channel names).
pub const RGBD_TOPIC: &str = "LOOKAROUND_RGBD";
pub const DETECTIONS_TOPIC: &str = "LOOKAROUND_DETECTIONS";
pub const ODOMETRY_TOPIC: &str = "LOOKAROUND_ODOM";

struct Keyframe {
    frame: RgbdFrame,
    detections: Option<Detections>,
    odometry: Odometry,
}

/// What the writer thread reports.
#[derive(Debug, Default, Clone)]
struct Shared {
    stats: QueueStats,
    last_error: Option<String>,
}

/// The daemon's end of the frame queue.
#[derive(Debug)]
pub struct Recorder {
    tx: Option<SyncSender<Keyframe>>,
    keyframer: Keyframer,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
    budget_bytes: u64,
    /// Keyframes dropped because the writer was still busy with earlier ones.
    pub dropped_busy: u64,
    /// Keyframes handed to the writer.
    pub keyframes: u64,
}

impl std::fmt::Debug for Keyframe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Keyframe(sequence {})", self.frame.sequence)
    }
}

impl Recorder {
    /// Opens the queue (recovering what a crash left) here, so a bad directory stops the start, then starts
    /// the writer thread.
    pub fn open(config: QueueConfig) -> anyhow::Result<Self> {
        config.validate().context("in [queue]")?;
        let dir = config.dir.clone();
        let budget_bytes = config.budget_bytes;
        let keyframer = Keyframer::new(&config.keyframe);
        let mut queue = FrameQueue::open(config)
            .with_context(|| format!("cannot open the frame queue in {}", dir.display()))?;
        let shared = Arc::new(Mutex::new(Shared {
            stats: queue.stats(),
            last_error: None,
        }));
        let (tx, rx) = std::sync::mpsc::sync_channel::<Keyframe>(PENDING_KEYFRAMES);
        let report = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("frame-queue".into())
            .spawn(move || {
                for k in rx {
                    let t = u64::try_from(k.frame.stamp_ns).unwrap_or(0);
                    let mut result = queue.write_message(ODOMETRY_TOPIC, &k.odometry, t);
                    if result.is_ok() {
                        result = queue.write_message(RGBD_TOPIC, &k.frame, t);
                    }
                    if let (Ok(_), Some(d)) = (&result, &k.detections) {
                        result = queue.write_message(DETECTIONS_TOPIC, d, t);
                    }
                    let mut s = report.lock().unwrap_or_else(PoisonError::into_inner);
                    s.stats = queue.stats();
                    if let Err(e) = result {
                        s.last_error = Some(e.to_string());
                    }
                }
                // The daemon is stopping: finish the chunk in hand and close the file.
                let closed = queue.close();
                let mut s = report.lock().unwrap_or_else(PoisonError::into_inner);
                match closed {
                    Ok(stats) => s.stats = stats,
                    Err(e) => s.last_error = Some(format!("closing the queue: {e}")),
                }
            })
            .context("cannot start the frame-queue thread")?;
        Ok(Self {
            tx: Some(tx),
            keyframer,
            shared,
            thread: Some(thread),
            budget_bytes,
            dropped_busy: 0,
            keyframes: 0,
        })
    }

    /// Offers a fused frame: kept if it is a keyframe and the writer has room.
    pub fn offer(&mut self, synced: &Synced) {
        if !self
            .keyframer
            .check_isometry(&synced.odom_from_base, synced.frame.stamp_ns)
        {
            return;
        }
        let Some(tx) = &self.tx else { return };
        let keyframe = Keyframe {
            frame: synced.frame.clone(),
            detections: synced.detections.clone(),
            odometry: odometry_message(synced.frame.stamp_ns, &synced.odom_from_base),
        };
        match tx.try_send(keyframe) {
            Ok(()) => self.keyframes += 1,
            Err(TrySendError::Full(_)) => self.dropped_busy += 1,
            Err(TrySendError::Disconnected(_)) => {
                self.dropped_busy += 1;
                self.tx = None;
                let mut s = self.shared.lock().unwrap_or_else(PoisonError::into_inner);
                s.last_error
                    .get_or_insert_with(|| "the frame-queue thread stopped".into());
            }
        }
    }

    /// The writer's counters and its last error.
    pub fn stats(&self) -> (QueueStats, Option<String>) {
        let s = self.shared.lock().unwrap_or_else(PoisonError::into_inner);
        (s.stats, s.last_error.clone())
    }

    /// The disk budget, bytes.
    pub fn budget_bytes(&self) -> u64 {
        self.budget_bytes
    }

    /// Writes what is pending, closes the file and stops the thread.
    pub fn finish(&mut self) -> (QueueStats, Option<String>) {
        self.tx = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
        self.stats()
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.finish();
    }
}
