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
//!
//! # Time
//!
//! Stamps come from senders; the receiver's clock ([`Clock`], injected) judges them. Each input stream
//! (odometry, frames) has a history: the messages accepted so far. A message fits it when its stamp is
//! after the history's newest and, for odometry, its pose is reachable from the newest pose at
//! [`SyncConfig::max_speed_m_s`]. Then:
//!
//! - A stamp *ahead* — more than [`SyncConfig::max_future_ns`] past the stream's last accepted stamp plus
//!   the receiver time elapsed since it arrived (for a stream's first message: past the receiver's clock)
//!   — is dropped and counted (`dropped_odometry_ahead`, `dropped_frame_ahead`), never adopted. A stream
//!   may run faster than the receiver's clock (a simulator stepping ahead, a log replayed at full speed)
//!   as long as no single step leads by more than the tolerance.
//! - A message behind the history by at most `max_future_ns` (and, for odometry, within reach of the
//!   history's sample nearest in time) is late or reordered: dropped and counted
//!   (`dropped_odometry_backwards`, `dropped_out_of_order`), nothing more; a clock stepped back by less
//!   than that heals by itself once its stamps pass the history's newest.
//! - A message that does not fit otherwise (further behind, or an odometry pose out of reach) is dropped
//!   and counted (`dropped_odometry_backwards`, `dropped_odometry_jump`, `dropped_out_of_order`). When
//!   [`SyncConfig::reset_after_messages`] such messages in a row are consistent with one another, the
//!   stream has moved to a new history (a clock stepped back, a log started, a simulator restarted, a
//!   stream that was ahead when the receiver started): the old history is cleared, as tf2's buffer clears
//!   on a jump back in time, the last of them starts the new one, and `*_history_resets` counts it. So
//!   recovery needs no restart and one stray message changes nothing.
//! - A second publisher on a channel shows as messages that do not fit interleaved with messages that
//!   do: a run of non-fitting messages interrupted by fitting ones and then continued is counted in
//!   `*_publisher_conflicts`; the history that was there first is kept.
//! - A frame carries no pose, so a second camera whose clock is close to the first's would fit by its
//!   stamps alone; one publisher numbers its frames in capture order, so a frame fits only when its
//!   `sequence` is in step with its stamp: above the numbers of the frames stamped before it, below those
//!   stamped after, and not further ahead than [`MAX_FRAME_RATE_HZ`] frames per second of stamp time
//!   could make it. A restarted camera numbering from 0 again is a run like any other new history.

use std::collections::VecDeque;

use lcm_types::lookaround::{Detections, Odometry, RgbdFrame};
use nalgebra::{Isometry3, Translation3, Vector3};
use serde::Deserialize;

use crate::pose::isometry_from_pose;

/// More frames per second of stamp time than any camera we fuse gives: a frame whose sequence leads the
/// previous frame's by more than this rate allows (plus two) is another publisher's.
pub const MAX_FRAME_RATE_HZ: f64 = 1000.0;

/// The receiver's clock that stamps are judged against.
pub trait Clock: std::fmt::Debug + Send {
    /// Now, in nanoseconds since the Unix epoch (the time base of message stamps).
    fn now_ns(&self) -> i64;
}

/// The system's real-time clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_ns(&self) -> i64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
    }
}

/// Bounds and deadlines of the synchroniser.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SyncConfig {
    /// Largest gap between two odometry samples that a frame's pose is interpolated across, ns (0.2 s).
    pub max_odometry_gap_ns: i64,
    /// How long a frame waits, on the arrival clock, for its detections and for odometry past its capture
    /// time, ns (0.5 s). This bounds the delay a frame can add.
    pub deadline_ns: i64,
    /// true: a frame whose detections missed the deadline is passed on without them (its depth still maps
    /// free space); false: it is dropped.
    pub depth_only_without_detections: bool,
    /// Frames waiting at most; when full, the oldest is dropped.
    pub max_pending_frames: usize,
    /// Detections waiting for their frame at most; when full, the oldest are dropped.
    pub max_pending_detections: usize,
    /// Odometry samples kept (512 is about 5 s at 100 Hz).
    pub odometry_capacity: usize,
    /// How far a stream's stamp may lead its previous accepted stamp beyond the receiver time elapsed between
    /// the two, ns (2 s); further ahead is dropped as ahead of the receiver's clock (one bad stamp cannot
    /// stop fusion).
    pub max_future_ns: i64,
    /// Consecutive, mutually consistent messages that do not fit a stream's history after which the history
    /// is replaced by theirs (a jump back in time, a restarted sender).
    pub reset_after_messages: u32,
    /// Fastest the robot base moves, m/s: an odometry sample further from the newest than this allows (plus
    /// 0.1 m) does not fit the history (a teleport, or another publisher's robot).
    pub max_speed_m_s: f64,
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
            max_future_ns: 2_000_000_000,
            reset_after_messages: 5,
            max_speed_m_s: 10.0,
        }
    }
}

/// Slack added to the distance [`SyncConfig::max_speed_m_s`] allows between two odometry samples, m.
const JUMP_SLACK_M: f64 = 0.1;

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
    /// A frame older than one already passed on (and not yet a new history), or waiting when the frames
    /// moved to a new history.
    FrameOutOfOrder,
    /// Too many frames waiting; the oldest went.
    FrameQueueFull,
    /// Detections whose frame never came (or was dropped), or that waited past capacity.
    DetectionsOrphaned,
    /// Odometry whose time is not after the newest sample's (and not yet a new history).
    OdometryTimeBackwards,
    /// Odometry whose pose is not finite or whose quaternion is not unit.
    OdometryBadPose,
    /// A frame stamped ahead of the receiver's clock beyond [`SyncConfig::max_future_ns`].
    FrameAhead,
    /// The odometry that would have placed the frame came but was refused for a bad pose; counted
    /// instead of a gap or lateness.
    FrameOdometryRefused,
    /// Odometry stamped ahead of the receiver's clock beyond [`SyncConfig::max_future_ns`].
    OdometryAhead,
    /// Odometry whose pose is out of reach of the newest at [`SyncConfig::max_speed_m_s`].
    OdometryJump,
}

impl DropReason {
    pub const ALL: [DropReason; 14] = [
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
        Self::FrameAhead,
        Self::FrameOdometryRefused,
        Self::OdometryAhead,
        Self::OdometryJump,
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
            Self::FrameAhead => "dropped_frame_ahead",
            Self::FrameOdometryRefused => "dropped_frame_odometry_refused",
            Self::OdometryAhead => "dropped_odometry_ahead",
            Self::OdometryJump => "dropped_odometry_jump",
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
    /// Times the odometry history was replaced by a new one (see the module doc, Time).
    pub odometry_history_resets: u64,
    /// Times the frame history was replaced by a new one.
    pub frame_history_resets: u64,
    /// Interleavings of odometry that cannot all be true: a second publisher.
    pub odometry_publisher_conflicts: u64,
    /// Interleavings of frames from two time lines: a second publisher.
    pub frame_publisher_conflicts: u64,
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

    /// The time-line counters (resets and conflicts) by their STATUS names.
    pub fn time_events(&self) -> [(&'static str, u64); 4] {
        [
            ("odometry_history_resets", self.odometry_history_resets),
            ("frame_history_resets", self.frame_history_resets),
            ("odometry_publisher_conflicts", self.odometry_publisher_conflicts),
            ("frame_publisher_conflicts", self.frame_publisher_conflicts),
        ]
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
        DropReason::DetectionsOrphaned
            | DropReason::OdometryTimeBackwards
            | DropReason::OdometryBadPose
            | DropReason::OdometryAhead
            | DropReason::OdometryJump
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
    /// An odometry sample that would have placed this frame was refused for a bad pose.
    odometry_refused: bool,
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

/// How a message stands to its stream's history, as the caller sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fit {
    /// After the newest, and (odometry) within reach of it.
    Fits,
    /// Behind the newest by no more than the tolerance: late or reordered; dropped, not a new history.
    Late,
    /// Further behind, or out of reach: maybe a new history.
    Foreign,
}

/// What the time line made of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// It fits the history: use it.
    Fits,
    /// Stamped ahead of the receiver's clock: drop it.
    Ahead,
    /// It does not fit the history: drop it.
    Foreign,
    /// It completes a run of consistent non-fitting messages: clear the history and start a new one
    /// with it.
    Reset,
}

/// The last of a run of messages that did not fit a stream's history.
#[derive(Debug, Clone, Copy)]
struct Run {
    stamp_ns: i64,
    received_ns: i64,
    position_m: Option<Vector3<f64>>,
    /// The frame's `sequence` (frames only).
    sequence: Option<i64>,
    /// Messages of the run since the last one that fit the history.
    consecutive: u32,
    /// A message fitting the history came since the run's last message.
    interrupted: bool,
}

/// One stream's time as the receiver judges it (see the module doc, Time).
#[derive(Debug, Default)]
struct Timeline {
    /// Stamp and receiver time of the last message accepted.
    anchor: Option<(i64, i64)>,
    run: Option<Run>,
}

/// Limits a [`Timeline`] judges with, from [`SyncConfig`].
#[derive(Debug, Clone, Copy)]
struct Limits {
    max_future_ns: i64,
    reset_after_messages: u32,
    max_speed_m_s: f64,
}

impl Limits {
    fn of(config: &SyncConfig) -> Self {
        Self {
            max_future_ns: config.max_future_ns,
            reset_after_messages: config.reset_after_messages.max(1),
            max_speed_m_s: config.max_speed_m_s,
        }
    }

    /// Whether a base at `from` can be at `to` `dt_ns` later.
    fn reachable(&self, from: Option<Vector3<f64>>, to: Option<Vector3<f64>>, dt_ns: i64) -> bool {
        match (from, to) {
            (Some(a), Some(b)) => (b - a).norm() <= self.max_speed_m_s * dt_ns as f64 * 1e-9 + JUMP_SLACK_M,
            _ => true,
        }
    }

    /// How a message at `stamp_ns` stands to a history whose newest is `newest_ns`; `reachable` whether it
    /// is within reach of the history (odometry: of the newest sample, or of the sample nearest in time
    /// for a message behind the newest; `true` for frames).
    fn fit(&self, stamp_ns: i64, newest_ns: Option<i64>, reachable: bool) -> Fit {
        match newest_ns {
            Some(newest) if stamp_ns <= newest => {
                if reachable && newest.saturating_sub(stamp_ns) <= self.max_future_ns {
                    Fit::Late
                } else {
                    Fit::Foreign
                }
            }
            _ if reachable => Fit::Fits,
            _ => Fit::Foreign,
        }
    }

    /// Whether `stamp_ns`, received at `received_ns`, leads `(since_stamp_ns, since_received_ns)` by more
    /// than the tolerance.
    fn ahead(&self, stamp_ns: i64, received_ns: i64, since: (i64, i64)) -> bool {
        let expected = since.0.saturating_add(received_ns.saturating_sub(since.1).max(0));
        stamp_ns > expected.saturating_add(self.max_future_ns)
    }
}

/// The counters a [`Timeline`] moves.
struct TimeCounters<'a> {
    resets: &'a mut u64,
    conflicts: &'a mut u64,
}

impl Timeline {
    /// Judges a message stamped `stamp_ns` and received at `received_ns` (receiver's clock); `fit` is how
    /// it stands to the stream's history, `position_m` is its pose's position (odometry only), `sequence`
    /// its number (frames only).
    #[allow(clippy::too_many_arguments)] // one message's facts, the limits and the counters it moves
    fn judge(
        &mut self,
        stamp_ns: i64,
        received_ns: i64,
        fit: Fit,
        position_m: Option<Vector3<f64>>,
        sequence: Option<i64>,
        limits: &Limits,
        counters: TimeCounters<'_>,
    ) -> Verdict {
        let ahead = limits.ahead(
            stamp_ns,
            received_ns,
            self.anchor.unwrap_or((received_ns, received_ns)),
        );
        if fit == Fit::Late {
            return Verdict::Foreign;
        }
        if fit == Fit::Fits && !ahead {
            if let Some(run) = &mut self.run {
                run.consecutive = 0;
                run.interrupted = true;
            }
            self.anchor = Some((stamp_ns, received_ns));
            return Verdict::Fits;
        }
        let continued = self.run.filter(|run| {
            stamp_ns > run.stamp_ns
                && !limits.ahead(stamp_ns, received_ns, (run.stamp_ns, run.received_ns))
                && limits.reachable(run.position_m, position_m, stamp_ns - run.stamp_ns)
                && in_step(run.sequence.zip(sequence), stamp_ns - run.stamp_ns)
        });
        let consecutive = match continued {
            Some(run) => {
                if run.interrupted {
                    *counters.conflicts += 1;
                }
                run.consecutive + 1
            }
            None => 1,
        };
        if consecutive >= limits.reset_after_messages {
            self.run = None;
            self.anchor = Some((stamp_ns, received_ns));
            *counters.resets += 1;
            return Verdict::Reset;
        }
        self.run = Some(Run {
            stamp_ns,
            received_ns,
            position_m,
            sequence,
            consecutive,
            interrupted: false,
        });
        if ahead { Verdict::Ahead } else { Verdict::Foreign }
    }
}

/// Whether a frame numbered `later` and stamped `dt_ns` after one numbered `earlier` (the pair, if both are
/// known) can come from the same camera: a larger number, by no more than [`MAX_FRAME_RATE_HZ`] allows.
fn in_step(numbers: Option<(i64, i64)>, dt_ns: i64) -> bool {
    numbers.is_none_or(|(earlier, later)| {
        let most = (MAX_FRAME_RATE_HZ * dt_ns.max(0) as f64 * 1e-9) as i64 + 2;
        later > earlier && later - earlier <= most
    })
}

/// The synchroniser. Single-threaded: the daemon's input stage owns it.
#[derive(Debug)]
pub struct Synchroniser {
    config: SyncConfig,
    limits: Limits,
    clock: Box<dyn Clock>,
    odometry: VecDeque<(i64, Isometry3<f64>)>,
    odometry_time: Timeline,
    /// Stamp of the newest odometry sample refused for a bad pose.
    odometry_refused_ns: Option<i64>,
    frames: VecDeque<PendingFrame>,
    frame_time: Timeline,
    detections: VecDeque<PendingDetections>,
    last_passed: Option<(i64, i64)>,
    counters: SyncCounters,
}

impl Synchroniser {
    /// A synchroniser judging stamps against the system clock.
    pub fn new(config: SyncConfig) -> Self {
        Self::with_clock(config, Box::new(SystemClock))
    }

    /// A synchroniser judging stamps against `clock`.
    pub fn with_clock(config: SyncConfig, clock: Box<dyn Clock>) -> Self {
        Self {
            odometry: VecDeque::with_capacity(config.odometry_capacity.max(2)),
            frames: VecDeque::with_capacity(config.max_pending_frames.max(1)),
            detections: VecDeque::with_capacity(config.max_pending_detections.max(1)),
            limits: Limits::of(&config),
            config,
            clock,
            odometry_time: Timeline::default(),
            odometry_refused_ns: None,
            frame_time: Timeline::default(),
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

    /// Adds one odometry sample, judged against the receiver's clock and the odometry history.
    pub fn push_odometry(&mut self, odometry: &Odometry) {
        let stamp_ns = odometry.stamp_ns;
        let Ok(pose) = isometry_from_pose(&odometry.pose) else {
            self.counters.count(DropReason::OdometryBadPose);
            self.odometry_refused(stamp_ns);
            return;
        };
        let position_m = Some(pose.translation.vector);
        let newest = self.odometry.back();
        let behind = newest.is_some_and(|(t, _)| stamp_ns <= *t);
        // Ahead of the history: reachable from its newest sample. Behind it: from the sample nearest in
        // time, so a late sample of the same robot fits and one of another robot (its clock close to
        // ours) does not — that one is a second publisher, not a reordering.
        let reference = if behind {
            let i = self.odometry.partition_point(|(t, _)| *t < stamp_ns);
            [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|k| self.odometry.get(k))
                .min_by_key(|(t, _)| (stamp_ns - *t).unsigned_abs())
        } else {
            newest
        };
        let reachable = reference.is_none_or(|(t, p)| {
            self.limits
                .reachable(Some(p.translation.vector), position_m, (stamp_ns - *t).abs())
        });
        let fit = self.limits.fit(stamp_ns, newest.map(|(t, _)| *t), reachable);
        let counters = TimeCounters {
            resets: &mut self.counters.odometry_history_resets,
            conflicts: &mut self.counters.odometry_publisher_conflicts,
        };
        let received_ns = self.clock.now_ns();
        match self.odometry_time.judge(
            stamp_ns,
            received_ns,
            fit,
            position_m,
            None,
            &self.limits,
            counters,
        ) {
            Verdict::Fits => {}
            Verdict::Ahead => return self.counters.count(DropReason::OdometryAhead),
            Verdict::Foreign if behind => return self.counters.count(DropReason::OdometryTimeBackwards),
            Verdict::Foreign => return self.counters.count(DropReason::OdometryJump),
            Verdict::Reset => self.odometry.clear(),
        }
        if self.odometry.len() >= self.config.odometry_capacity.max(2) {
            self.odometry.pop_front();
        }
        self.odometry.push_back((stamp_ns, pose));
    }

    /// Whether `frame`'s number is in step with its stamp among the frames passed on and pending: the
    /// newest frame stamped before it and the oldest stamped after it must bracket it (see [`in_step`]).
    fn numbered_in_step(&self, frame: &RgbdFrame) -> bool {
        let known = || {
            self.last_passed
                .into_iter()
                .chain(self.frames.iter().map(|p| (p.frame.sequence, p.frame.stamp_ns)))
        };
        let before = known()
            .filter(|&(_, stamp)| stamp < frame.stamp_ns)
            .max_by_key(|&(_, stamp)| stamp);
        let after = known()
            .filter(|&(_, stamp)| stamp > frame.stamp_ns)
            .min_by_key(|&(_, stamp)| stamp);
        let before_ok = before.is_none_or(|(s, t)| in_step(Some((s, frame.sequence)), frame.stamp_ns - t));
        let after_ok = after.is_none_or(|(s, t)| in_step(Some((frame.sequence, s)), t - frame.stamp_ns));
        before_ok && after_ok
    }

    /// A new frame history: what waits belongs to the old one and goes, counted as out of order.
    fn restart_frames(&mut self) {
        for _ in self.frames.drain(..) {
            self.counters.count(DropReason::FrameOutOfOrder);
        }
        for _ in self.detections.drain(..) {
            self.counters.count(DropReason::DetectionsOrphaned);
        }
        self.last_passed = None;
    }

    /// Marks the frames an odometry sample refused at `stamp_ns` would have placed.
    fn odometry_refused(&mut self, stamp_ns: i64) {
        self.odometry_refused_ns = Some(stamp_ns);
        let gap = self.config.max_odometry_gap_ns;
        for p in &mut self.frames {
            if would_place(p.frame.stamp_ns, stamp_ns, gap) {
                p.odometry_refused = true;
            }
        }
    }

    /// Adds a frame that arrived at `now_ns` (arrival clock), judged against the receiver's clock and the
    /// frames passed on.
    pub fn push_frame(&mut self, frame: RgbdFrame, now_ns: i64) {
        if let Some((sequence, stamp)) = self.last_passed
            && (frame.sequence == sequence || frame.stamp_ns == stamp)
        {
            self.counters.count(DropReason::FrameDuplicate);
            return;
        }
        if self.frames.iter().any(|p| p.frame.sequence == frame.sequence) {
            self.counters.count(DropReason::FrameDuplicate);
            return;
        }
        let mut fit = self
            .limits
            .fit(frame.stamp_ns, self.last_passed.map(|(_, t)| t), true);
        if fit == Fit::Fits && !self.numbered_in_step(&frame) {
            fit = Fit::Foreign;
        }
        let counters = TimeCounters {
            resets: &mut self.counters.frame_history_resets,
            conflicts: &mut self.counters.frame_publisher_conflicts,
        };
        let received_ns = self.clock.now_ns();
        match self.frame_time.judge(
            frame.stamp_ns,
            received_ns,
            fit,
            None,
            Some(frame.sequence),
            &self.limits,
            counters,
        ) {
            Verdict::Fits => {}
            Verdict::Ahead => return self.counters.count(DropReason::FrameAhead),
            Verdict::Foreign => return self.counters.count(DropReason::FrameOutOfOrder),
            Verdict::Reset => self.restart_frames(),
        }
        if self.frames.len() >= self.config.max_pending_frames.max(1) {
            self.drop_front_frame(DropReason::FrameQueueFull);
        }
        // Keep capture order even if frames arrive reordered.
        let at = self.frames.partition_point(|p| p.frame.stamp_ns < frame.stamp_ns);
        let odometry_refused = self
            .odometry_refused_ns
            .is_some_and(|t| would_place(frame.stamp_ns, t, self.config.max_odometry_gap_ns));
        let mut pending = PendingFrame {
            frame,
            detections: None,
            arrived_ns: now_ns,
            odometry_refused,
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
                    let reason = if front.odometry_refused && reason == DropReason::FrameOdometryGap {
                        DropReason::FrameOdometryRefused
                    } else {
                        reason
                    };
                    self.drop_front_frame(reason);
                    continue;
                }
                PoseAt::Wait if expired => {
                    let reason = if front.odometry_refused {
                        DropReason::FrameOdometryRefused
                    } else {
                        DropReason::FrameOdometryLate
                    };
                    self.drop_front_frame(reason);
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

/// Whether an odometry sample at `odometry_ns` is one a frame at `frame_ns` needs: at or after it, within
/// the largest gap a pose is interpolated across.
fn would_place(frame_ns: i64, odometry_ns: i64, max_gap_ns: i64) -> bool {
    (frame_ns..=frame_ns.saturating_add(max_gap_ns)).contains(&odometry_ns)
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

    // ---- Time: stamps against the receiver's clock, jumps, a second publisher ----

    /// The receiver's clock, set by the test.
    #[derive(Debug, Clone, Default)]
    struct TestClock(std::sync::Arc<std::sync::atomic::AtomicI64>);

    impl TestClock {
        fn set(&self, ns: i64) {
            self.0.store(ns, std::sync::atomic::Ordering::Relaxed);
        }
    }

    impl Clock for TestClock {
        fn now_ns(&self) -> i64 {
            self.0.load(std::sync::atomic::Ordering::Relaxed)
        }
    }

    /// Receiver time at the start of each scenario, ns since the epoch.
    const T0: i64 = 1_700_000_000_000_000_000;
    const DAY: i64 = 86_400_000_000_000;

    fn timed(clock: &TestClock) -> Synchroniser {
        Synchroniser::with_clock(SyncConfig::default(), Box::new(clock.clone()))
    }

    /// A robot publishing odometry at 100 Hz and frames with detections at 10 Hz over receiver time
    /// [from_ns, to_ns), each stamped `stamp_offset_ns` away from the receiver's clock, at x = `x_m`.
    /// Returns the frames fused.
    struct Robot {
        sequence: i64,
        fused: Vec<Synced>,
    }

    impl Robot {
        fn new() -> Self {
            Self {
                sequence: 0,
                fused: Vec::new(),
            }
        }

        fn drive(
            &mut self,
            s: &mut Synchroniser,
            clock: &TestClock,
            from_ns: i64,
            to_ns: i64,
            stamp_offset_ns: i64,
            x_m: f64,
        ) -> usize {
            let before = self.fused.len();
            let mut t = from_ns;
            while t < to_ns {
                clock.set(T0 + t);
                let stamp = T0 + t + stamp_offset_ns;
                s.push_odometry(&odom(stamp, x_m));
                if t % (100 * MS) == 0 {
                    self.sequence += 1;
                    s.push_frame(frame(self.sequence, stamp), t);
                    s.push_detections(dets(self.sequence, stamp), t);
                }
                while let Some(x) = s.poll(t) {
                    self.fused.push(x);
                }
                t += 10 * MS;
            }
            self.fused.len() - before
        }
    }

    #[test]
    fn an_odometry_sample_a_day_ahead_does_not_stop_fusion() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        assert!(robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0) >= 9);
        s.push_odometry(&odom(T0 + 1_000 * MS + DAY, 0.0));
        let after = robot.drive(&mut s, &clock, 1_000 * MS, 3_000 * MS, 0, 0.0);
        assert!(after >= 19, "{after} frames fused after the stamp a day ahead");
        let c = s.counters();
        assert_eq!(c.dropped(DropReason::OdometryAhead), 1, "dropped, never adopted");
        assert_eq!(c.dropped(DropReason::OdometryTimeBackwards), 0);
        assert_eq!(
            (c.odometry_history_resets, c.odometry_publisher_conflicts),
            (0, 0)
        );
    }

    #[test]
    fn a_frame_a_day_ahead_does_not_stop_fusion() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        assert!(robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0) >= 9);
        robot.sequence += 1;
        s.push_frame(frame(robot.sequence, T0 + 1_000 * MS + DAY), 1_000 * MS);
        s.push_detections(dets(robot.sequence, T0 + 1_000 * MS + DAY), 1_000 * MS);
        let after = robot.drive(&mut s, &clock, 1_000 * MS, 3_000 * MS, 0, 0.0);
        assert!(after >= 19, "{after} frames fused after the frame a day ahead");
        let c = s.counters();
        assert_eq!(c.dropped(DropReason::FrameAhead), 1);
        assert_eq!(c.dropped(DropReason::FrameOutOfOrder), 0);
        assert_eq!(
            c.dropped(DropReason::DetectionsOrphaned),
            0,
            "its detections wait, then go with age"
        );
        assert_eq!(c.frame_history_resets, 0);
    }

    #[test]
    fn a_log_from_a_minute_earlier_takes_over_after_consistent_messages() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        assert!(robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0) >= 9);
        // Every input now comes from a log recorded a minute earlier.
        let after = robot.drive(&mut s, &clock, 1_000 * MS, 4_000 * MS, -60_000 * MS, 0.0);
        assert!(after >= 20, "{after} frames of the earlier log fused");
        let c = s.counters();
        assert_eq!((c.odometry_history_resets, c.frame_history_resets), (1, 1));
        let n = u64::from(SyncConfig::default().reset_after_messages) - 1;
        assert_eq!(
            c.dropped(DropReason::OdometryTimeBackwards),
            n,
            "the messages before the reset"
        );
        assert!(c.dropped(DropReason::FrameOutOfOrder) >= n);
        assert_eq!(
            c.odometry_publisher_conflicts, 0,
            "one switch is not two publishers"
        );
    }

    #[test]
    fn a_stream_running_faster_than_the_receiver_clock_is_not_ahead() {
        // A simulator stepping 0.1 s of stamps per 40 ms of receiver time (2.5 times real time), for 20 s
        // of stamps.
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut fused = 0;
        for k in 0..2_000i64 {
            clock.set(T0 + k * 4 * MS);
            s.push_odometry(&odom(T0 + k * 10 * MS, 0.0));
            if k % 10 == 5 {
                s.push_frame(frame(k, T0 + k * 10 * MS), k * 4 * MS);
                s.push_detections(dets(k, T0 + k * 10 * MS), k * 4 * MS);
            }
            while s.poll(k * 4 * MS).is_some() {
                fused += 1;
            }
        }
        assert!(fused >= 199, "{fused} of 200 fused");
        assert_eq!(s.counters().frames_dropped(), 0);
        assert_eq!(s.counters().dropped(DropReason::OdometryAhead), 0);
    }

    #[test]
    fn a_stream_already_ahead_when_the_receiver_starts_is_taken_after_consistent_messages() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        let fused = robot.drive(&mut s, &clock, 0, 2_000 * MS, 60_000 * MS, 0.0);
        assert!(fused >= 10, "{fused} frames fused");
        let c = s.counters();
        assert_eq!((c.odometry_history_resets, c.frame_history_resets), (1, 1));
        assert_eq!(c.dropped(DropReason::OdometryAhead), 4);
    }

    #[test]
    fn a_teleport_starts_a_new_odometry_history() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        assert!(robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0) >= 9);
        let after = robot.drive(&mut s, &clock, 1_000 * MS, 3_000 * MS, 0, 50.0);
        assert!(after >= 17, "{after} frames fused after the teleport");
        assert!(robot.fused.iter().all(|x| {
            let x_m = x.odom_from_base.translation.vector.x;
            x_m == 0.0 || x_m == 50.0
        }));
        let c = s.counters();
        assert_eq!(c.odometry_history_resets, 1);
        assert_eq!(c.dropped(DropReason::OdometryJump), 4);
    }

    #[test]
    fn a_bad_odometry_pose_drops_its_frame_under_one_reason() {
        let mut s = sync();
        s.push_odometry(&odom(0, 0.0));
        s.push_frame(frame(1, 50 * MS), 0);
        s.push_detections(dets(1, 50 * MS), 0);
        s.push_odometry(&odom(100 * MS, f64::NAN));
        assert!(s.poll(600 * MS).is_none());
        assert_eq!(s.counters().dropped(DropReason::OdometryBadPose), 1);
        assert_eq!(s.counters().frames_dropped(), 1);
        assert_eq!(
            s.counters().dropped(DropReason::FrameOdometryLate),
            0,
            "odometry after the frame came; it was refused, not late"
        );
        assert_eq!(s.counters().dropped(DropReason::FrameOdometryRefused), 1);
    }

    #[test]
    fn a_second_odometry_publisher_elsewhere_does_not_move_the_robot() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut fused = Vec::new();
        // Publisher A (the robot, at x = 0, with frames 7 ms after its samples) and B (another simulator
        // at x = 20 m, 5 ms after A's samples) interleave with stamps on the same clock.
        for k in 0..200 {
            let t = k * 10 * MS;
            clock.set(T0 + t);
            s.push_odometry(&odom(T0 + t, 0.0));
            s.push_odometry(&odom(T0 + t + 5 * MS, 20.0));
            if k % 10 == 0 {
                s.push_frame(frame(k, T0 + t + 7 * MS), t);
                s.push_detections(dets(k, T0 + t + 7 * MS), t);
            }
            while let Some(x) = s.poll(t) {
                fused.push(x);
            }
        }
        assert!(fused.len() >= 15, "{} frames fused", fused.len());
        for x in &fused {
            let x_m = x.odom_from_base.translation.vector.x;
            assert!(
                x_m.abs() < 1e-9,
                "frame {} fused at x = {x_m} m",
                x.frame.sequence
            );
        }
        let c = s.counters();
        assert_eq!(c.dropped(DropReason::OdometryJump), 200, "every sample of B");
        assert!(c.odometry_publisher_conflicts >= 199, "{c:?}");
        assert_eq!(c.odometry_history_resets, 0);
        assert_eq!(
            s.counters().time_events()[2],
            ("odometry_publisher_conflicts", c.odometry_publisher_conflicts)
        );
    }

    #[test]
    fn a_second_simulator_started_later_is_a_conflict() {
        // What two `lookaround sim` on one URL look like: each stamps start + simulated time (0.5 s per
        // step at 10 steps a second), so the first runs ahead of the second by what it has done so far.
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let sim = |start_ns: i64, step: i64| start_ns + step * 500 * MS;
        for k in 0..100i64 {
            let t = k * 100 * MS;
            clock.set(T0 + t);
            s.push_odometry(&odom(sim(T0, k), 6.1));
            s.push_frame(frame(k, sim(T0, k)), t);
            if k >= 40 {
                let j = k - 40;
                clock.set(T0 + t + 50 * MS);
                s.push_odometry(&odom(sim(T0 + 4_000 * MS, j), 2.65));
                s.push_frame(frame(j, sim(T0 + 4_000 * MS, j)), t + 50 * MS);
            }
            while s.poll(t).is_some() {}
        }
        let c = s.counters();
        assert!(c.odometry_publisher_conflicts >= 50, "{c:?}");
        assert!(c.frame_publisher_conflicts >= 50, "{c:?}");
    }

    #[test]
    fn a_second_robot_whose_clock_is_close_is_a_conflict_not_a_reordering() {
        // Robot B at x = 20 m stamps 1 s behind robot A: within the reordering tolerance, out of reach.
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        robot.drive(&mut s, &clock, 0, 2_000 * MS, 0, 0.0);
        for k in 0..20 {
            let t = 2_000 * MS + k * 100 * MS;
            robot.drive(&mut s, &clock, t, t + 100 * MS, 0, 0.0);
            s.push_odometry(&odom(T0 + t - 1_000 * MS, 20.0));
        }
        let c = s.counters();
        assert!(c.odometry_publisher_conflicts >= 19, "{c:?}");
        assert_eq!(c.odometry_history_resets, 0);
        assert!(robot.fused.len() >= 35, "{} fused", robot.fused.len());
    }

    #[test]
    fn interleaved_frames_from_an_older_time_line_are_a_conflict() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        let mut t = 0;
        while t < 2_000 * MS {
            robot.drive(&mut s, &clock, t, t + 100 * MS, 0, 0.0);
            // A second camera replaying a log from a minute earlier on the same channel.
            s.push_frame(frame(10_000 + t / MS, T0 + t - 60_000 * MS), t);
            t += 100 * MS;
        }
        assert!(robot.fused.len() >= 18, "{} fused", robot.fused.len());
        let c = s.counters();
        assert!(c.frame_publisher_conflicts >= 18, "{c:?}");
        assert_eq!(c.frame_history_resets, 0);
    }

    #[test]
    fn a_second_camera_on_the_same_clock_is_a_conflict_and_none_of_its_frames_is_fused() {
        // Robot B's frames are stamped 30 ms after robot A's, on the same clock: by stamps alone each fits.
        // Numbered from 0 (started later) or far ahead (running for hours), they are out of step with A's.
        for b_first in [0, 1_000_000] {
            let clock = TestClock::default();
            let mut s = timed(&clock);
            let mut robot = Robot::new();
            robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0);
            let mut t = 1_000 * MS;
            let mut b = b_first;
            while t < 3_000 * MS {
                robot.drive(&mut s, &clock, t, t + 100 * MS, 0, 0.0);
                s.push_frame(frame(b, T0 + t + 30 * MS), t + 30 * MS);
                s.push_detections(dets(b, T0 + t + 30 * MS), t + 30 * MS);
                b += 1;
                t += 100 * MS;
            }
            robot.drive(&mut s, &clock, t, t + 500 * MS, 0, 0.0);
            let foreign = robot
                .fused
                .iter()
                .filter(|x| x.frame.stamp_ns % (100 * MS) != 0)
                .count();
            assert_eq!(foreign, 0, "robot B's frames fused (B numbered from {b_first})");
            assert!(
                robot.fused.len() >= 33,
                "{} of robot A's 35 frames fused",
                robot.fused.len()
            );
            let c = s.counters();
            assert!(c.frame_publisher_conflicts >= 15, "{c:?}");
            assert_eq!(c.frame_history_resets, 0, "{c:?}");
        }
    }

    #[test]
    fn a_camera_restarted_numbering_from_zero_is_a_new_history() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0);
        robot.sequence = 0;
        let fused = robot.drive(&mut s, &clock, 1_000 * MS, 3_000 * MS, 0, 0.0);
        let c = s.counters();
        assert_eq!(c.frame_history_resets, 1, "{c:?}");
        assert!(fused >= 14, "{fused} fused after the restart");
    }

    #[test]
    fn one_stray_old_message_is_dropped_and_is_not_a_conflict() {
        let clock = TestClock::default();
        let mut s = timed(&clock);
        let mut robot = Robot::new();
        robot.drive(&mut s, &clock, 0, 1_000 * MS, 0, 0.0);
        s.push_odometry(&odom(T0 + 1_000 * MS - 60_000 * MS, 0.0));
        let after = robot.drive(&mut s, &clock, 1_000 * MS, 2_000 * MS, 0, 0.0);
        assert!(after >= 9);
        let c = s.counters();
        assert_eq!(c.dropped(DropReason::OdometryTimeBackwards), 1);
        assert_eq!(
            (c.odometry_publisher_conflicts, c.odometry_history_resets),
            (0, 0)
        );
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
