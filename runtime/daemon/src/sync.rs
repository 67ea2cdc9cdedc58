//! Pairing each RGB-D frame with its detections and with a pose interpolated from odometry.
//!
//! A frame is fused only with what belongs to it: the detections whose `frame_sequence` and `stamp_ns`
//! equal the frame's, and the odometry pose at its capture time, interpolated between the two samples
//! around it. When that cannot be had — the odometry has a gap over [`SyncConfig::max_odometry_gap_ns`],
//! the frame is older than all odometry kept, or its detections miss the deadline — the frame is dropped
//! and the reason counted ([`DropReason`]); optionally a frame whose detections never came is passed on
//! depth-only. Nothing is guessed.
//!
//! Frames leave in capture order: only the oldest waiting frame can leave, and it waits at most
//! [`SyncConfig::deadline_ns`] (on the arrival clock the caller passes in), so the delay is bounded.
//! Every queue here has a fixed capacity; when one is full the oldest entry goes, counted.

use std::collections::VecDeque;

use lcm_types::lookaround::{Detections, Odometry, RgbdFrame};
use nalgebra::{Isometry3, Translation3};
use serde::Deserialize;

use crate::pose::isometry_from_pose;

/// Bounds and deadlines of the synchroniser.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyncConfig {
    /// Largest gap between two odometry samples across which a pose is interpolated, in nanoseconds.
    pub max_odometry_gap_ns: i64,
    /// How long a frame waits (arrival clock) for its detections and for odometry past its capture time.
    pub deadline_ns: i64,
    /// Pass on a frame whose detections missed the deadline without detections (its depth still maps free
    /// space) instead of dropping it.
    pub depth_only_without_detections: bool,
    /// Frames waiting at most; when full, the oldest is dropped.
    pub max_pending_frames: usize,
    /// Detections waiting for their frame at most; when full, the oldest are dropped.
    pub max_pending_detections: usize,
    /// Odometry samples kept (at 100 Hz, 512 is about 5 s of history).
    pub odometry_capacity: usize,
}

impl Default for SyncConfig {
    fn default() -> Self {
        Self {
            max_odometry_gap_ns: 200_000_000,
            deadline_ns: 500_000_000,
            depth_only_without_detections: false,
            max_pending_frames: 4,
            max_pending_detections: 16,
            odometry_capacity: 512,
        }
    }
}

/// Why a frame, detections or odometry sample was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DropReason {
    /// The odometry samples around the frame's time are further apart than allowed.
    FrameOdometryGap,
    /// The frame is older than every odometry sample kept.
    FrameOlderThanOdometry,
    /// No odometry sample after the frame's time arrived before the deadline.
    FrameOdometryLate,
    /// The frame's detections did not arrive before the deadline.
    FrameNoDetections,
    /// A frame with the sequence number of one already passed on or waiting.
    FrameDuplicate,
    /// A frame older than one already passed on.
    FrameOutOfOrder,
    /// Too many frames waiting; the oldest went.
    FrameQueueFull,
    /// Detections whose frame never came (or was dropped), or that waited past capacity.
    DetectionsOrphaned,
    /// Odometry whose time is not after the previous sample's.
    OdometryTimeBackwards,
    /// Odometry whose pose is not finite or whose quaternion is not unit.
    OdometryBadPose,
}

impl DropReason {
    pub const ALL: [DropReason; 10] = [
        Self::FrameOdometryGap,
        Self::FrameOlderThanOdometry,
        Self::FrameOdometryLate,
        Self::FrameNoDetections,
        Self::FrameDuplicate,
        Self::FrameOutOfOrder,
        Self::FrameQueueFull,
        Self::DetectionsOrphaned,
        Self::OdometryTimeBackwards,
        Self::OdometryBadPose,
    ];

    /// The counter name in STATUS.
    pub fn name(self) -> &'static str {
        match self {
            Self::FrameOdometryGap => "dropped_odometry_gap",
            Self::FrameOlderThanOdometry => "dropped_older_than_odometry",
            Self::FrameOdometryLate => "dropped_odometry_late",
            Self::FrameNoDetections => "dropped_no_detections",
            Self::FrameDuplicate => "dropped_duplicate_frame",
            Self::FrameOutOfOrder => "dropped_out_of_order",
            Self::FrameQueueFull => "dropped_frame_queue_full",
            Self::DetectionsOrphaned => "dropped_orphan_detections",
            Self::OdometryTimeBackwards => "dropped_odometry_backwards",
            Self::OdometryBadPose => "dropped_odometry_bad_pose",
        }
    }
}

/// Counters of the synchroniser.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SyncCounters {
    /// Frames passed on with detections.
    pub frames_synced: u64,
    /// Frames passed on depth-only.
    pub frames_depth_only: u64,
    drops: [u64; DropReason::ALL.len()],
}

impl SyncCounters {
    pub fn dropped(&self, reason: DropReason) -> u64 {
        self.drops[reason as usize]
    }

    /// Every drop counter by its STATUS name.
    pub fn drops(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        DropReason::ALL.iter().map(|r| (r.name(), self.dropped(*r)))
    }

    /// Frames dropped, whatever the reason.
    pub fn frames_dropped(&self) -> u64 {
        DropReason::ALL
            .iter()
            .filter(|r| is_frame_drop(**r))
            .map(|r| self.dropped(*r))
            .sum()
    }

    fn count(&mut self, reason: DropReason) {
        self.drops[reason as usize] += 1;
    }
}

fn is_frame_drop(reason: DropReason) -> bool {
    !matches!(
        reason,
        DropReason::DetectionsOrphaned | DropReason::OdometryTimeBackwards | DropReason::OdometryBadPose
    )
}

/// A frame with everything it is fused with.
#[derive(Debug, Clone)]
pub struct Synced {
    pub frame: RgbdFrame,
    /// `None` when passed on depth-only.
    pub detections: Option<Detections>,
    /// The robot base in the odometry frame at the frame's capture time.
    pub odom_from_base: Isometry3<f64>,
}

#[derive(Debug)]
struct PendingFrame {
    frame: RgbdFrame,
    detections: Option<Detections>,
    arrived_ns: i64,
}

#[derive(Debug)]
struct PendingDetections {
    detections: Detections,
}

enum PoseAt {
    Ready(Isometry3<f64>),
    Wait,
    Never(DropReason),
}

/// The synchroniser. Single-threaded: the daemon's input stage owns it.
#[derive(Debug)]
pub struct Synchroniser {
    config: SyncConfig,
    odometry: VecDeque<(i64, Isometry3<f64>)>,
    frames: VecDeque<PendingFrame>,
    detections: VecDeque<PendingDetections>,
    last_passed: Option<(i64, i64)>,
    counters: SyncCounters,
}

impl Synchroniser {
    pub fn new(config: SyncConfig) -> Self {
        Self {
            odometry: VecDeque::with_capacity(config.odometry_capacity.max(2)),
            frames: VecDeque::with_capacity(config.max_pending_frames.max(1)),
            detections: VecDeque::with_capacity(config.max_pending_detections.max(1)),
            config,
            last_passed: None,
            counters: SyncCounters::default(),
        }
    }

    pub fn counters(&self) -> &SyncCounters {
        &self.counters
    }

    /// Frames waiting now.
    pub fn pending_frames(&self) -> usize {
        self.frames.len()
    }

    /// Adds one odometry sample; samples must come in time order.
    pub fn push_odometry(&mut self, odometry: &Odometry) {
        let Ok(pose) = isometry_from_pose(&odometry.pose) else {
            self.counters.count(DropReason::OdometryBadPose);
            return;
        };
        if self.odometry.back().is_some_and(|(t, _)| odometry.stamp_ns <= *t) {
            self.counters.count(DropReason::OdometryTimeBackwards);
            return;
        }
        if self.odometry.len() >= self.config.odometry_capacity.max(2) {
            self.odometry.pop_front();
        }
        self.odometry.push_back((odometry.stamp_ns, pose));
    }

    /// Adds a frame that arrived at `now_ns` (arrival clock).
    pub fn push_frame(&mut self, frame: RgbdFrame, now_ns: i64) {
        let key = (frame.sequence, frame.stamp_ns);
        if let Some((sequence, stamp)) = self.last_passed {
            if frame.sequence == sequence || frame.stamp_ns == stamp {
                self.counters.count(DropReason::FrameDuplicate);
                return;
            }
            if frame.stamp_ns < stamp {
                self.counters.count(DropReason::FrameOutOfOrder);
                return;
            }
        }
        if self.frames.iter().any(|p| p.frame.sequence == key.0) {
            self.counters.count(DropReason::FrameDuplicate);
            return;
        }
        if self.frames.len() >= self.config.max_pending_frames.max(1) {
            self.drop_front_frame(DropReason::FrameQueueFull);
        }
        // Keep capture order even if frames arrive reordered.
        let at = self.frames.partition_point(|p| p.frame.stamp_ns < frame.stamp_ns);
        let mut pending = PendingFrame {
            frame,
            detections: None,
            arrived_ns: now_ns,
        };
        if let Some(i) = self
            .detections
            .iter()
            .position(|d| matches(&pending.frame, &d.detections))
        {
            pending.detections = self.detections.remove(i).map(|d| d.detections);
        }
        self.frames.insert(at, pending);
    }

    /// Adds detections that arrived at `now_ns`.
    pub fn push_detections(&mut self, detections: Detections, _now_ns: i64) {
        if let Some(p) = self.frames.iter_mut().find(|p| matches(&p.frame, &detections)) {
            if p.detections.is_none() {
                p.detections = Some(detections);
            } else {
                self.counters.count(DropReason::DetectionsOrphaned);
            }
            return;
        }
        if self
            .last_passed
            .is_some_and(|(_, stamp)| detections.stamp_ns <= stamp)
        {
            // Its frame has been passed on or dropped already.
            self.counters.count(DropReason::DetectionsOrphaned);
            return;
        }
        if self.detections.len() >= self.config.max_pending_detections.max(1) {
            self.detections.pop_front();
            self.counters.count(DropReason::DetectionsOrphaned);
        }
        self.detections.push_back(PendingDetections { detections });
    }

    /// The next frame ready to fuse, if any; frames past their deadline are dropped (or passed on
    /// depth-only) on the way.
    pub fn poll(&mut self, now_ns: i64) -> Option<Synced> {
        loop {
            let front = self.frames.front()?;
            let expired = now_ns.saturating_sub(front.arrived_ns) > self.config.deadline_ns;
            match self.pose_at(front.frame.stamp_ns) {
                PoseAt::Never(reason) => {
                    self.drop_front_frame(reason);
                    continue;
                }
                PoseAt::Wait if expired => {
                    self.drop_front_frame(DropReason::FrameOdometryLate);
                    continue;
                }
                PoseAt::Wait => return None,
                PoseAt::Ready(odom_from_base) => {
                    if front.detections.is_none() && !expired {
                        return None;
                    }
                    let pending = self.frames.pop_front()?;
                    if pending.detections.is_none() && !self.config.depth_only_without_detections {
                        self.counters.count(DropReason::FrameNoDetections);
                        self.forget_detections_up_to(pending.frame.stamp_ns);
                        self.last_passed = Some((pending.frame.sequence, pending.frame.stamp_ns));
                        continue;
                    }
                    self.last_passed = Some((pending.frame.sequence, pending.frame.stamp_ns));
                    self.forget_detections_up_to(pending.frame.stamp_ns);
                    if pending.detections.is_some() {
                        self.counters.frames_synced += 1;
                    } else {
                        self.counters.frames_depth_only += 1;
                    }
                    return Some(Synced {
                        frame: pending.frame,
                        detections: pending.detections,
                        odom_from_base,
                    });
                }
            }
        }
    }

    fn drop_front_frame(&mut self, reason: DropReason) {
        if let Some(p) = self.frames.pop_front() {
            self.counters.count(reason);
            // Its own detections go with it; they are not counted as orphans.
            self.last_passed = Some((p.frame.sequence, p.frame.stamp_ns));
            self.forget_detections_up_to(p.frame.stamp_ns);
        }
    }

    fn forget_detections_up_to(&mut self, stamp_ns: i64) {
        let before = self.detections.len();
        self.detections.retain(|d| d.detections.stamp_ns > stamp_ns);
        for _ in self.detections.len()..before {
            self.counters.count(DropReason::DetectionsOrphaned);
        }
    }

    fn pose_at(&self, stamp_ns: i64) -> PoseAt {
        let Some(&(newest, _)) = self.odometry.back() else {
            return PoseAt::Wait;
        };
        let Some(&(oldest, _)) = self.odometry.front() else {
            return PoseAt::Wait;
        };
        if stamp_ns < oldest {
            return PoseAt::Never(DropReason::FrameOlderThanOdometry);
        }
        if stamp_ns > newest {
            return PoseAt::Wait;
        }
        let after = self.odometry.partition_point(|(t, _)| *t < stamp_ns);
        let Some(&(t1, p1)) = self.odometry.get(after) else {
            return PoseAt::Wait;
        };
        if t1 == stamp_ns {
            return PoseAt::Ready(p1);
        }
        let Some(&(t0, p0)) = after.checked_sub(1).and_then(|i| self.odometry.get(i)) else {
            return PoseAt::Never(DropReason::FrameOlderThanOdometry);
        };
        if t1 - t0 > self.config.max_odometry_gap_ns {
            return PoseAt::Never(DropReason::FrameOdometryGap);
        }
        PoseAt::Ready(interpolate(&p0, &p1, (stamp_ns - t0) as f64 / (t1 - t0) as f64))
    }
}

fn matches(frame: &RgbdFrame, detections: &Detections) -> bool {
    frame.sequence == detections.frame_sequence && frame.stamp_ns == detections.stamp_ns
}

/// Linear in translation, spherical in rotation; `s` in [0, 1].
fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    Isometry3::from_parts(Translation3::from(t), a.rotation.slerp(&b.rotation, s))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;
    use lcm_types::lookaround::Pose3;
    use proptest::prelude::*;

    const MS: i64 = 1_000_000;

    fn frame(sequence: i64, stamp_ns: i64) -> RgbdFrame {
        RgbdFrame {
            sequence,
            stamp_ns,
            ..RgbdFrame::default()
        }
    }

    fn dets(sequence: i64, stamp_ns: i64) -> Detections {
        Detections {
            frame_sequence: sequence,
            stamp_ns,
            ..Detections::default()
        }
    }

    fn odom(stamp_ns: i64, x_m: f64) -> Odometry {
        Odometry {
            stamp_ns,
            pose: Pose3 {
                position_m: [x_m, 0.0, 0.0],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            ..Odometry::default()
        }
    }

    fn sync() -> Synchroniser {
        Synchroniser::new(SyncConfig::default())
    }

    #[test]
    fn a_frame_gets_its_detections_and_an_interpolated_pose() {
        let mut s = sync();
        s.push_odometry(&odom(0, 0.0));
        s.push_frame(frame(1, 25 * MS), 0);
        assert!(s.poll(0).is_none(), "no odometry after the frame yet");
        s.push_detections(dets(1, 25 * MS), 0);
        assert!(s.poll(0).is_none(), "still no odometry after the frame");
        s.push_odometry(&odom(100 * MS, 1.0));
        let out = s.poll(1).unwrap();
        assert_eq!(out.frame.sequence, 1);
        assert!(out.detections.is_some());
        assert!((out.odom_from_base.translation.vector.x - 0.25).abs() < 1e-12);
        assert_eq!(s.counters().frames_synced, 1);
    }

    #[test]
    fn detections_may_come_before_their_frame() {
        let mut s = sync();
        s.push_odometry(&odom(0, 0.0));
        s.push_odometry(&odom(50 * MS, 0.0));
        s.push_detections(dets(7, 10 * MS), 0);
        s.push_frame(frame(7, 10 * MS), 0);
        assert!(s.poll(0).unwrap().detections.is_some());
    }

    #[test]
    fn an_odometry_gap_drops_the_frame_with_its_reason() {
        let mut s = sync();
        s.push_odometry(&odom(0, 0.0));
        s.push_odometry(&odom(500 * MS, 1.0));
        s.push_frame(frame(1, 250 * MS), 0);
        s.push_detections(dets(1, 250 * MS), 0);
        assert!(s.poll(0).is_none());
        assert_eq!(s.counters().dropped(DropReason::FrameOdometryGap), 1);
        assert_eq!(s.pending_frames(), 0);
    }

    #[test]
    fn missing_detections_drop_after_the_deadline_or_pass_depth_only() {
        for depth_only in [false, true] {
            let mut s = Synchroniser::new(SyncConfig {
                depth_only_without_detections: depth_only,
                ..SyncConfig::default()
            });
            s.push_odometry(&odom(0, 0.0));
            s.push_odometry(&odom(100 * MS, 0.0));
            s.push_frame(frame(1, 50 * MS), 0);
            assert!(s.poll(400 * MS).is_none(), "within the deadline it waits");
            let out = s.poll(600 * MS);
            assert_eq!(out.is_some(), depth_only);
            assert_eq!(
                s.counters().dropped(DropReason::FrameNoDetections),
                u64::from(!depth_only)
            );
            assert_eq!(s.counters().frames_depth_only, u64::from(depth_only));
        }
    }

    #[test]
    fn odometry_that_stops_drops_the_frame_at_the_deadline() {
        let mut s = sync();
        s.push_odometry(&odom(0, 0.0));
        s.push_frame(frame(1, 50 * MS), 0);
        s.push_detections(dets(1, 50 * MS), 0);
        assert!(s.poll(100 * MS).is_none());
        assert!(s.poll(501 * MS).is_none());
        assert_eq!(s.counters().dropped(DropReason::FrameOdometryLate), 1);
    }

    #[test]
    fn duplicates_reordering_and_time_going_backwards_are_counted() {
        let mut s = sync();
        s.push_odometry(&odom(0, 0.0));
        s.push_odometry(&odom(100 * MS, 0.0));
        s.push_odometry(&odom(100 * MS, 5.0));
        s.push_odometry(&odom(90 * MS, 5.0));
        assert_eq!(s.counters().dropped(DropReason::OdometryTimeBackwards), 2);
        s.push_odometry(&Odometry {
            stamp_ns: 200 * MS,
            ..Odometry::default()
        });
        assert_eq!(
            s.counters().dropped(DropReason::OdometryBadPose),
            1,
            "a zero quaternion is not a pose"
        );

        // Frames 2 and 1 arrive reordered: both leave, in capture order.
        s.push_frame(frame(2, 20 * MS), 0);
        s.push_frame(frame(1, 10 * MS), 0);
        s.push_frame(frame(1, 10 * MS), 0);
        assert_eq!(s.counters().dropped(DropReason::FrameDuplicate), 1);
        s.push_detections(dets(2, 20 * MS), 0);
        s.push_detections(dets(1, 10 * MS), 0);
        assert_eq!(s.poll(0).unwrap().frame.sequence, 1);
        assert_eq!(s.poll(0).unwrap().frame.sequence, 2);
        s.push_frame(frame(2, 20 * MS), 0);
        s.push_frame(frame(0, 5 * MS), 0);
        assert_eq!(s.counters().dropped(DropReason::FrameDuplicate), 2);
        assert_eq!(s.counters().dropped(DropReason::FrameOutOfOrder), 1);
    }

    #[test]
    fn queues_are_bounded_and_drop_the_oldest() {
        let mut s = sync();
        for i in 0..10 {
            s.push_frame(frame(i, i * MS), 0);
            s.push_detections(dets(100 + i, (100 + i) * MS), 0);
        }
        assert_eq!(s.pending_frames(), 4);
        assert_eq!(s.counters().dropped(DropReason::FrameQueueFull), 6);
        for i in 10..30 {
            s.push_detections(dets(100 + i, (100 + i) * MS), 0);
        }
        assert!(s.counters().dropped(DropReason::DetectionsOrphaned) >= 14);
    }

    #[test]
    fn frames_older_than_all_odometry_are_dropped() {
        let mut s = sync();
        s.push_odometry(&odom(100 * MS, 0.0));
        s.push_frame(frame(1, 50 * MS), 0);
        s.push_detections(dets(1, 50 * MS), 0);
        assert!(s.poll(0).is_none());
        assert_eq!(s.counters().dropped(DropReason::FrameOlderThanOdometry), 1);
    }

    proptest! {
        /// Whatever the arrival order, every frame is passed on once or dropped with a reason, frames
        /// leave in capture order, and a frame is never paired with another frame's detections.
        #[test]
        fn every_frame_is_accounted_for(
            order in Just((0..40usize).collect::<Vec<_>>()).prop_shuffle(),
            lose_detections in proptest::collection::vec(any::<bool>(), 20),
            odom_gap_at in 0..20i64,
        ) {
            let mut s = sync();
            // Events: 20 frames, 20 detections, odometry every 10 ms over 0..2 s with one 300 ms hole.
            for k in 0..=200 {
                let t = k * 10 * MS;
                let hole = odom_gap_at * 100 * MS..odom_gap_at * 100 * MS + 300 * MS;
                if !hole.contains(&t) { s.push_odometry(&odom(t, t as f64 * 1e-9)); }
            }
            let mut now = 0;
            let mut out = Vec::new();
            for e in order {
                let i = (e % 20) as i64;
                let stamp = 50 * MS + i * 100 * MS;
                if e < 20 { s.push_frame(frame(i, stamp), now); }
                else if !lose_detections[i as usize] { s.push_detections(dets(i, stamp), now); }
                now += MS;
                while let Some(x) = s.poll(now) { out.push(x); }
            }
            now += 10 * SyncConfig::default().deadline_ns;
            while let Some(x) = s.poll(now) { out.push(x); }
            let c = s.counters();
            prop_assert_eq!(out.len() as u64 + c.frames_dropped(), 20);
            prop_assert_eq!(s.pending_frames(), 0);
            for w in out.windows(2) { prop_assert!(w[0].frame.stamp_ns < w[1].frame.stamp_ns); }
            for x in &out {
                let d = x.detections.as_ref().unwrap();
                prop_assert_eq!(d.frame_sequence, x.frame.sequence);
                prop_assert!(!lose_detections[x.frame.sequence as usize]);
                let want_x = x.frame.stamp_ns as f64 * 1e-9;
                prop_assert!((x.odom_from_base.translation.vector.x - want_x).abs() < 1e-9);
            }
        }
    }
}
