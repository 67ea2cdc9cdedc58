//! The frame queue on its own thread. The daemon picks keyframes (by motion and rate) and hands them, and
//! the map snapshots it takes, over a bounded channel; it never waits for the disk. When the writer falls
//! behind, keyframes and periodic snapshots are dropped and counted, never queued without bound; the
//! session-end snapshot waits for room.

use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

use lcm_types::lookaround::{Detections, MapSnapshot, ObjectSnapshot, Odometry, RgbdFrame};
use lookaround_map::SemanticMap;
use lookaround_queue::{FrameQueue, Keyframer, QueueConfig, QueueStats, Recovery};

use crate::error::DaemonError;
use crate::pose::odometry_message;
use crate::sync::Synced;

/// Keyframes waiting for the writer thread, at most (each about 1.5 MB at 640×480).
const PENDING_KEYFRAMES: usize = 4;

/// MCAP topics of the three records of a keyframe (our default LCM channel names).
pub const RGBD_TOPIC: &str = "LOOKAROUND_RGBD";
pub const DETECTIONS_TOPIC: &str = "LOOKAROUND_DETECTIONS";
pub const ODOMETRY_TOPIC: &str = "LOOKAROUND_ODOM";
/// MCAP topic of the map snapshots.
pub const MAP_TOPIC: &str = "LOOKAROUND_MAP";

struct Keyframe {
    frame: RgbdFrame,
    detections: Option<Detections>,
    odometry: Odometry,
}

/// What the writer thread is handed.
enum Job {
    Keyframe(Box<Keyframe>),
    Snapshot(Box<MapSnapshot>),
}

/// What the writer thread reports.
#[derive(Debug, Default, Clone)]
struct Shared {
    stats: QueueStats,
    last_error: Option<String>,
    /// Why the queue is not recording right now (`FrameQueue::stopped_reason`), `None` while it records.
    stopped: Option<String>,
}

/// The daemon's end of the frame queue.
#[derive(Debug)]
pub struct Recorder {
    tx: Option<SyncSender<Job>>,
    keyframer: Keyframer,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
    budget_bytes: u64,
    /// Map time between periodic map snapshots, ns (None: only at session end).
    snapshot_period_ns: Option<i64>,
    /// Map time of the next periodic snapshot, set by the first keyframe.
    next_snapshot_ns: Option<i64>,
    /// Keyframes dropped because the writer was still busy with earlier ones.
    pub dropped_busy: u64,
    /// Keyframes handed to the writer.
    pub keyframes: u64,
    /// Map snapshots handed to the writer.
    pub snapshots: u64,
    /// Periodic map snapshots dropped because the writer was busy.
    pub snapshots_dropped_busy: u64,
}

impl std::fmt::Debug for Keyframe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Keyframe(sequence {})", self.frame.sequence)
    }
}

impl Recorder {
    /// Opens the queue (recovering what a crash left) here, so a bad directory stops the start, then starts
    /// the writer thread.
    ///
    /// `before_recovery(part, bytes)` is called before each unfinished file is recovered (a service extends
    /// its start timeout by what that file will take: see [`crate::service::Notifier::extend_for_recovery`]).
    pub fn open(
        config: QueueConfig,
        before_recovery: &mut dyn FnMut(&std::path::Path, u64),
    ) -> Result<Self, DaemonError> {
        config.validate().map_err(DaemonError::QueueConfig)?;
        let dir = config.dir.clone();
        let budget_bytes = config.budget_bytes;
        let snapshot_period_ns =
            (config.map_snapshot_period_s > 0.0).then_some((config.map_snapshot_period_s * 1e9) as i64);
        let keyframer = Keyframer::new(&config.keyframe);
        let now_ns = crate::timing::wall_ns();
        let mut queue = FrameQueue::open_reporting(config, now_ns, before_recovery)
            .map_err(|source| DaemonError::QueueOpen { dir, source })?;
        for recovery in queue.recoveries() {
            match recovery {
                Recovery::Recovered { path, messages } => tracing::warn!(
                    "frame queue: recovered {messages} messages of an unfinished file into {}",
                    path.display()
                ),
                Recovery::SetAside { path } => tracing::warn!(
                    "frame queue: nothing readable in an unfinished file; set aside as {}",
                    path.display()
                ),
                Recovery::Removed { path } => tracing::info!(
                    "frame queue: removed an unfinished file with nothing complete in it: {}",
                    path.display()
                ),
            }
        }
        let shared = Arc::new(Mutex::new(Shared {
            stats: queue.stats(),
            last_error: None,
            stopped: queue.stopped_reason(),
        }));
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(PENDING_KEYFRAMES);
        let report = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("frame-queue".into())
            .spawn(move || {
                for job in rx {
                    let result = match job {
                        Job::Keyframe(k) => {
                            let t = u64::try_from(k.frame.stamp_ns).unwrap_or(0);
                            let mut result = queue.write_message(ODOMETRY_TOPIC, &k.odometry, t);
                            if result.is_ok() {
                                result = queue.write_message(RGBD_TOPIC, &k.frame, t);
                            }
                            if let (Ok(_), Some(d)) = (&result, &k.detections) {
                                result = queue.write_message(DETECTIONS_TOPIC, d, t);
                            }
                            result
                        }
                        Job::Snapshot(m) => {
                            let t = u64::try_from(m.stamp_ns).unwrap_or(0);
                            queue.write_message(MAP_TOPIC, &*m, t)
                        }
                    };
                    let mut s = report.lock().unwrap_or_else(PoisonError::into_inner);
                    s.stats = queue.stats();
                    s.stopped = queue.stopped_reason();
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
            .map_err(|source| DaemonError::QueueThread { source })?;
        Ok(Self {
            tx: Some(tx),
            keyframer,
            shared,
            thread: Some(thread),
            budget_bytes,
            snapshot_period_ns,
            next_snapshot_ns: None,
            dropped_busy: 0,
            keyframes: 0,
            snapshots: 0,
            snapshots_dropped_busy: 0,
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
        let stamp_ns = keyframe.frame.stamp_ns;
        match tx.try_send(Job::Keyframe(Box::new(keyframe))) {
            Ok(()) => {
                self.keyframes += 1;
                if self.next_snapshot_ns.is_none() {
                    self.next_snapshot_ns = self.snapshot_period_ns.map(|p| stamp_ns.saturating_add(p));
                }
            }
            Err(TrySendError::Full(_)) => self.dropped_busy += 1,
            Err(TrySendError::Disconnected(_)) => {
                self.dropped_busy += 1;
                self.writer_stopped();
            }
        }
    }

    /// Whether a periodic map snapshot is due at map time `map_ns` (the capture time of the last fused
    /// frame; so a replayed log is snapshotted as it was recorded). Never before the first keyframe: an
    /// idle robot records nothing. The caller then builds one and hands it to [`Recorder::offer_snapshot`].
    pub fn snapshot_due(&self, map_ns: i64) -> bool {
        self.tx.is_some() && self.next_snapshot_ns.is_some_and(|t| map_ns >= t)
    }

    /// Hands a map snapshot to the writer. `wait`: block until there is room (the session-end snapshot);
    /// otherwise a busy writer drops it and counts it.
    pub fn offer_snapshot(&mut self, snapshot: MapSnapshot, wait: bool) {
        self.next_snapshot_ns = self
            .snapshot_period_ns
            .map(|p| snapshot.stamp_ns.saturating_add(p));
        let Some(tx) = &self.tx else { return };
        let job = Job::Snapshot(Box::new(snapshot));
        // Err(true): the writer thread is gone; Err(false): it is busy.
        let sent = if wait {
            tx.send(job).map_err(|_| true)
        } else {
            tx.try_send(job)
                .map_err(|e| matches!(e, TrySendError::Disconnected(_)))
        };
        match sent {
            Ok(()) => self.snapshots += 1,
            Err(gone) => {
                self.snapshots_dropped_busy += 1;
                if gone {
                    self.writer_stopped();
                }
            }
        }
    }

    fn writer_stopped(&mut self) {
        self.tx = None;
        let mut s = self.shared.lock().unwrap_or_else(PoisonError::into_inner);
        s.last_error
            .get_or_insert_with(|| "the frame-queue thread stopped".into());
        s.stopped = Some("the frame-queue thread stopped; nothing is recorded until a restart".into());
    }

    /// Why nothing is being recorded right now (a write error, free disk under the floor, the writer
    /// gone); `None` while recording works. Unlike the last error, this clears when recording resumes.
    pub fn stopped_reason(&self) -> Option<String> {
        let s = self.shared.lock().unwrap_or_else(PoisonError::into_inner);
        s.stopped.clone()
    }

    /// Whether anything was recorded this session (a session-end snapshot belongs only to such a session).
    pub fn recorded_anything(&self) -> bool {
        self.keyframes > 0
    }

    /// Takes reloaded keyframe thresholds (the next frame is compared with the last keyframe afresh).
    pub fn set_keyframe(&mut self, config: &lookaround_queue::KeyframeConfig) {
        self.keyframer = Keyframer::new(config);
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

/// The map as a snapshot message for the queue: every object with its voxels and stored class scores, and H
/// and M as the policy reads them. Walks every object's voxels (O(voxels)); taken every
/// `map_snapshot_period_s` and at session end, not per frame.
pub fn map_snapshot(map: &SemanticMap, reason: &str, stamp_ns: i64) -> MapSnapshot {
    let config = map.config();
    let classes = config.num_classes;
    let names = lookaround_map::class_names(classes, config.background_class);
    let maps = map.topdown();
    let objects: Vec<ObjectSnapshot> = map
        .object_details()
        .into_iter()
        .map(|d| {
            let o = d.summary;
            let sampled: Vec<Vec<f32>> = d
                .samples
                .chunks_exact(classes.max(1))
                .map(<[f32]>::to_vec)
                .collect();
            ObjectSnapshot {
                id: i64::try_from(o.id).unwrap_or(i64::MAX),
                class_id: o.class as i16,
                num_scores: classes as i16,
                num_observations: i64::try_from(o.observations).unwrap_or(i64::MAX),
                mean_class_scores: o.mean_scores.iter().map(|v| *v as f32).collect(),
                num_samples: sampled.len() as i32,
                sampled_class_scores: sampled,
                entropy: o.scores.entropy as f32,
                cosine: o.scores.cosine as f32,
                euclidean: o.scores.euclidean as f32,
                count: o.scores.count as f32,
                num_voxels: d.voxels.len() as i32,
                voxels: d.voxels,
            }
        })
        .collect();
    MapSnapshot {
        stamp_ns,
        frame_id: "odom".into(),
        reason: reason.into(),
        voxel_size_m: config.voxel_size_m,
        num_classes: names.len() as i16,
        class_names: names,
        score_kind: config.score_kind.name().into(),
        size_cells: maps.k as i32,
        resolution_m: maps.cell_m,
        origin_xy_m: maps.window_min_xy_m,
        num_cells: (maps.k * maps.k) as i32,
        disagreement: maps.disagreement,
        explored: maps.explored,
        agent_yaw_rad: maps.agent_yaw_rad,
        num_objects: objects.len() as i32,
        objects,
    }
}
