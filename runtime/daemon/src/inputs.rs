//! The input half of the daemon, shared by `lookaround run` and `lookaround map`: ports → synchroniser →
//! semantic map, and the fused keyframes on to the frame queue when recording.

use std::time::{Duration, Instant};

use lcm_types::lookaround::{Detections, Odometry, RgbdFrame};
use lookaround_map::{FrameStats, MapConfig, SemanticMap};
use lookaround_ports::{InputPort, PortError, Ports};
use lookaround_queue::QueueConfig;

use crate::config::PortsConfig;
use crate::error::DaemonError;
use crate::ingest::Ingest;
use crate::recorder::{Recorder, map_snapshot};
use crate::sync::{SyncConfig, Synchroniser};
use crate::timing::{push_bounded, wall_ns};

/// Counters of the input half beyond the synchroniser's own.
#[derive(Debug, Default, Clone)]
pub struct InputCounters {
    pub frames_received: u64,
    pub detections_received: u64,
    pub odometry_received: u64,
    pub frames_fused: u64,
    /// Frames the map or the conversion refused, by STATUS counter name.
    pub rejected: std::collections::BTreeMap<&'static str, u64>,
    /// The last refusal, for the logs and STATUS.
    pub last_rejection: Option<String>,
}

/// Ports, synchroniser, conversion buffers and the map.
#[derive(Debug)]
pub struct Inputs {
    rgbd: InputPort<RgbdFrame>,
    odometry: InputPort<Odometry>,
    detections: InputPort<Detections>,
    ended: [bool; 3],
    pub sync: Synchroniser,
    ingest: Ingest,
    pub map: SemanticMap,
    pub counters: InputCounters,
    /// The robot base at the last fused frame, odometry frame.
    pub last_pose: Option<nalgebra::Isometry3<f64>>,
    /// Capture time of the last fused frame, ns: the map's time (map snapshots carry it).
    pub last_fused_stamp_ns: Option<i64>,
    /// Where fused keyframes are kept for the nightly self-training (`lookaround run` with `[queue]`).
    pub recorder: Option<Recorder>,
    clock: Instant,
    /// Per-frame fusion time, for STATUS latencies (nanoseconds, newest last, bounded).
    pub fuse_ns: std::collections::VecDeque<u64>,
    /// Frame arrival to map updated, nanoseconds (newest last, bounded).
    pub arrival_to_fused_ns: std::collections::VecDeque<u64>,
    arrivals: std::collections::VecDeque<(i64, Instant)>,
    /// When each input last delivered a message, in `lookaround_daemon::health::INPUTS` order (rgbd,
    /// odometry, detections).
    pub last_arrival: [Option<Instant>; 3],
}

impl Inputs {
    /// Detections left out of fused frames so far, by reason (in the converter or in the map).
    pub fn detection_drops(&self) -> lookaround_map::DetectionDrops {
        self.ingest.detection_drops(&self.map)
    }

    /// Opens the three input ports bound in `bindings` and an empty map configured by `map`; frames are
    /// paired by a synchroniser configured by `sync`. Nothing is recorded until [`Inputs::record`].
    pub fn open(
        ports: &mut Ports,
        bindings: &PortsConfig,
        map: MapConfig,
        sync: SyncConfig,
    ) -> Result<Self, DaemonError> {
        let map = SemanticMap::new(map)?;
        let p = bindings;
        Ok(Self {
            rgbd: ports.input("/lookaround/rgbd:i", &p.rgbd)?,
            odometry: ports.input("/lookaround/odometry:i", &p.odometry)?,
            detections: ports.input("/lookaround/detections:i", &p.detections)?,
            ended: [false; 3],
            sync: Synchroniser::new(sync),
            ingest: Ingest::for_map(&map),
            map,
            counters: InputCounters::default(),
            last_pose: None,
            last_fused_stamp_ns: None,
            recorder: None,
            clock: Instant::now(),
            fuse_ns: Default::default(),
            arrival_to_fused_ns: Default::default(),
            arrivals: Default::default(),
            last_arrival: [None; 3],
        })
    }

    /// Keeps fused keyframes and map snapshots in the frame queue configured by `queue` (opened, and what
    /// a crash left recovered, here).
    pub fn record(&mut self, queue: QueueConfig) -> Result<(), DaemonError> {
        self.record_reporting(queue, &mut |_, _| {})
    }

    /// [`Inputs::record`], calling `before_recovery(part, bytes)` before each unfinished file is recovered.
    pub fn record_reporting(
        &mut self,
        queue: QueueConfig,
        before_recovery: &mut dyn FnMut(&std::path::Path, u64),
    ) -> Result<(), DaemonError> {
        self.recorder = Some(Recorder::open(queue, before_recovery)?);
        Ok(())
    }

    fn now_ns(&self) -> i64 {
        i64::try_from(self.clock.elapsed().as_nanos()).unwrap_or(i64::MAX)
    }

    /// Whether every input has ended (a replayed log is over) and nothing waits.
    pub fn finished(&self) -> bool {
        self.ended.iter().all(|e| *e) && self.sync.pending_frames() == 0
    }

    /// Decode errors on the input ports (wrong type on a channel, truncated messages).
    pub fn decode_errors(&self) -> u64 {
        self.rgbd.stats().decode_errors
            + self.odometry.stats().decode_errors
            + self.detections.stats().decode_errors
    }

    /// Takes what has arrived (waiting up to `wait` for a frame), fuses every frame that is ready, and
    /// returns the stats of the frames fused.
    pub fn pump(&mut self, wait: Duration) -> Result<Vec<FrameStats>, PortError> {
        loop {
            match self.odometry.recv(Duration::ZERO) {
                Ok(Some(o)) => {
                    self.counters.odometry_received += 1;
                    self.last_arrival[1] = Some(Instant::now());
                    self.sync.push_odometry(&o);
                }
                Ok(None) => break,
                Err(PortError::Ended { .. }) => {
                    self.ended[1] = true;
                    break;
                }
                Err(e) => return Err(e),
            }
        }
        loop {
            match self.detections.recv(Duration::ZERO) {
                Ok(Some(d)) => {
                    self.counters.detections_received += 1;
                    self.last_arrival[2] = Some(Instant::now());
                    let now = self.now_ns();
                    self.sync.push_detections(d, now);
                }
                Ok(None) => break,
                Err(PortError::Ended { .. }) => {
                    self.ended[2] = true;
                    break;
                }
                Err(e) => return Err(e),
            }
        }
        // A frame waiting for its detections is fused as soon as they come: wait for the next frame only
        // briefly then, so the pairing is not delayed by a whole `wait`.
        let wait = if self.ended[0] {
            Duration::ZERO
        } else if self.sync.pending_frames() > 0 {
            wait.min(Duration::from_millis(1))
        } else {
            wait
        };
        match self.rgbd.recv(wait) {
            Ok(Some(frame)) => {
                self.counters.frames_received += 1;
                self.last_arrival[0] = Some(Instant::now());
                let now = self.now_ns();
                if self.arrivals.len() >= 64 {
                    self.arrivals.pop_front();
                }
                self.arrivals.push_back((frame.sequence, Instant::now()));
                self.sync.push_frame(frame, now);
            }
            Ok(None) => {}
            Err(PortError::Ended { .. }) => self.ended[0] = true,
            Err(e) => return Err(e),
        }
        // A finished log: let the last frames through their deadline instead of waiting for it.
        let now = if self.ended.iter().all(|e| *e) {
            i64::MAX / 2
        } else {
            self.now_ns()
        };
        let mut fused = Vec::new();
        while let Some(synced) = self.sync.poll(now) {
            let started = Instant::now();
            match self.ingest.fuse(&mut self.map, &synced) {
                Ok(stats) => {
                    self.counters.frames_fused += 1;
                    self.last_pose = Some(synced.odom_from_base);
                    self.last_fused_stamp_ns = Some(synced.frame.stamp_ns);
                    if let Some(recorder) = &mut self.recorder {
                        recorder.offer(&synced);
                    }
                    push_bounded(&mut self.fuse_ns, started.elapsed().as_nanos() as u64);
                    if let Some(i) = self
                        .arrivals
                        .iter()
                        .position(|(s, _)| *s == synced.frame.sequence)
                    {
                        let (_, arrived) = self.arrivals[i];
                        push_bounded(&mut self.arrival_to_fused_ns, arrived.elapsed().as_nanos() as u64);
                    }
                    fused.push(stats);
                }
                Err(e) => {
                    *self.counters.rejected.entry(e.counter()).or_default() += 1;
                    self.counters.last_rejection = Some(e.to_string());
                }
            }
        }
        // Map time moves only when a frame is fused.
        if !fused.is_empty()
            && let (Some(recorder), Some(map_ns)) = (&mut self.recorder, self.last_fused_stamp_ns)
            && recorder.snapshot_due(map_ns)
        {
            let snapshot = map_snapshot(&self.map, "periodic", map_ns);
            recorder.offer_snapshot(snapshot, false);
        }
        Ok(fused)
    }

    /// The map's time: the capture time of the last fused frame (so a replayed log's snapshots sit among its
    /// frames), else now.
    fn map_time_ns(&self) -> i64 {
        self.last_fused_stamp_ns.unwrap_or_else(wall_ns)
    }

    /// Ends the recording session, if there is one: a last map snapshot (when anything was recorded),
    /// then what is pending written and the file closed. Returns the recorder's final word, for the log.
    pub fn finish_recording(&mut self) -> Option<String> {
        let map_ns = self.map_time_ns();
        let recorder = self.recorder.as_mut()?;
        if recorder.recorded_anything() {
            let snapshot = map_snapshot(&self.map, "session_end", map_ns);
            recorder.offer_snapshot(snapshot, true);
        }
        let (q, last_error) = recorder.finish();
        Some(format!(
            "frame queue closed: {} keyframes, {} map snapshots, {} messages, {:.1} MB on disk{}",
            recorder.keyframes,
            recorder.snapshots,
            q.messages_written,
            q.queue_bytes as f64 / 1e6,
            last_error
                .map(|e| format!("; last error: {e}"))
                .unwrap_or_default()
        ))
    }
}
