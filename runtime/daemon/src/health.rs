//! The daemon's health: a small state machine over what it can observe now and over a sliding window.
//!
//! STATUS says `HEALTH_OK` or `HEALTH_DEGRADED` with the reasons in `health_detail`, each as `cause: words`
//! (`stale_rgbd: no rgbd message for 4.2 s (daemon.health.stale_rgbd_s = 3)`). Every rule below is
//! judged afresh at each STATUS, from the present state or from what changed over the last
//! [`HealthConfig::window_s`], so health returns to ok by itself once its cause clears — nothing is
//! cumulative since start. (`HEALTH_FAILED` is not sent: a daemon that cannot go on exits non-zero and
//! systemd restarts it.)
//!
//! | cause | degraded while | clears when |
//! |---|---|---|
//! | `storage` | the frame queue is not recording (write error, free disk under the floor, writer gone) | recording resumes |
//! | `stale_rgbd`, `stale_odometry`, `stale_detections` | nothing arrived on the input for `stale_*_s` (since start, too) | a message arrives |
//! | `publisher_conflict` | a second publisher interleaved on odometry or frames in the window | a window without one |
//! | `replan_failing` | the last replan failed | a replan succeeds |
//! | `stuck` | frames are fused but the robot has not moved one step for `stuck_s` | it moves a step |
//! | `frame_drops` | more than `max_frame_drop_fraction` of the window's frames were dropped or refused | the fraction falls |
//! | `transport_errors` | decode, reassembly and receive errors above `max_error_rate_hz` over the window | the rate falls |
//! | `overload` | input queues dropped messages above `max_error_rate_hz` (the loop is behind) | the rate falls |
//! | `time_jump` | a stream's history was reset (a clock stepped back, a restart) in the window | a window without one |
//! | `odometry_drops` | odometry refused (ahead, bad pose, out of reach, backwards) above `max_error_rate_hz` | the rate falls |
//! | `send_errors` | an output port failed to send in the window | a window without one |
//!
//! Not for: counting (the counters live where the events happen; this module only reads their totals).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use serde::Deserialize;

use crate::error::DaemonError;

/// `[daemon.health]`: when STATUS says degraded.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct HealthConfig {
    /// No RGB-D frame for this long is stale, s, >= 0; 0 = not watched.
    pub stale_rgbd_s: f64,
    /// No odometry for this long is stale, s, >= 0; 0 = not watched.
    pub stale_odometry_s: f64,
    /// No detections for this long is stale, s, >= 0; 0 = not watched (a robot without a detector node).
    pub stale_detections_s: f64,
    /// The window the rate and fraction rules look back over, s, 1..=3600.
    pub window_s: f64,
    /// Frames dropped or refused over the window, as a fraction of those received in it, above which health
    /// is degraded, 0..=1.
    pub max_frame_drop_fraction: f64,
    /// Transport errors, input-queue drops and refused odometry each, per second over the window, above which
    /// health is degraded, >= 0.
    pub max_error_rate_hz: f64,
    /// Frames fused while the robot has not moved a step for this long is stuck, s, >= 0; 0 = not watched. The
    /// daemon replans every replan_idle_s meanwhile.
    pub stuck_s: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            stale_rgbd_s: 3.0,
            stale_odometry_s: 3.0,
            // The learned detector runs at ~5 Hz on this class of CPU; ten seconds of nothing is a dead node.
            stale_detections_s: 10.0,
            window_s: 10.0,
            max_frame_drop_fraction: 0.2,
            max_error_rate_hz: 1.0,
            stuck_s: 60.0,
        }
    }
}

impl HealthConfig {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), DaemonError> {
        let bad = crate::error::bad_number;
        for (key, v) in [
            ("daemon.health.stale_rgbd_s", self.stale_rgbd_s),
            ("daemon.health.stale_odometry_s", self.stale_odometry_s),
            ("daemon.health.stale_detections_s", self.stale_detections_s),
            ("daemon.health.stuck_s", self.stuck_s),
            ("daemon.health.max_error_rate_hz", self.max_error_rate_hz),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, v, "a finite number >= 0 (0: not watched)");
            }
        }
        if !(self.window_s.is_finite() && (1.0..=3600.0).contains(&self.window_s)) {
            return bad("daemon.health.window_s", self.window_s, "1 to 3600 seconds");
        }
        if !(0.0..=1.0).contains(&self.max_frame_drop_fraction) {
            return bad(
                "daemon.health.max_frame_drop_fraction",
                self.max_frame_drop_fraction,
                "a fraction from 0 to 1",
            );
        }
        Ok(())
    }
}

/// Running totals the rules take differences of (each counted where it happens).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    pub frames_received: u64,
    pub frames_fused: u64,
    /// Frames the synchroniser dropped or the map refused.
    pub frames_dropped: u64,
    /// Odometry samples the synchroniser refused.
    pub odometry_dropped: u64,
    /// Decode errors on the ports, reassembly drops and receive errors of the transport.
    pub transport_errors: u64,
    /// Messages dropped at full input queues.
    pub input_queue_drops: u64,
    /// Odometry and frame history resets.
    pub history_resets: u64,
    /// Odometry and frame publisher conflicts.
    pub publisher_conflicts: u64,
    pub send_errors: u64,
    pub steps: u64,
}

impl Tally {
    fn since(&self, base: &Tally) -> Tally {
        let d = |a: u64, b: u64| a.saturating_sub(b);
        Tally {
            frames_received: d(self.frames_received, base.frames_received),
            frames_fused: d(self.frames_fused, base.frames_fused),
            frames_dropped: d(self.frames_dropped, base.frames_dropped),
            odometry_dropped: d(self.odometry_dropped, base.odometry_dropped),
            transport_errors: d(self.transport_errors, base.transport_errors),
            input_queue_drops: d(self.input_queue_drops, base.input_queue_drops),
            history_resets: d(self.history_resets, base.history_resets),
            publisher_conflicts: d(self.publisher_conflicts, base.publisher_conflicts),
            send_errors: d(self.send_errors, base.send_errors),
            steps: d(self.steps, base.steps),
        }
    }
}

/// The inputs a rule can go stale on, in [`Present::last_arrival`] order.
pub const INPUTS: [&str; 3] = ["rgbd", "odometry", "detections"];

/// What holds right now, beside the totals.
#[derive(Debug, Clone, Default)]
pub struct Present<'a> {
    /// When each input last delivered a message ([`INPUTS`] order); `None` if never.
    pub last_arrival: [Option<Instant>; 3],
    /// Why the last replan failed, if the last one did.
    pub replan_error: Option<&'a str>,
    /// Why the frame queue is not recording, if it is configured and is not.
    pub storage: Option<&'a str>,
    /// The map's last refusal of a frame (quoted with the frame-drop rule).
    pub last_rejection: Option<&'a str>,
}

/// One reason for degraded health.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reason {
    /// The cause's name in the table of the module doc (`stale_rgbd`, `frame_drops`, …).
    pub cause: &'static str,
    /// In words, with the figures and the key that sets the threshold.
    pub detail: String,
}

/// The verdict: ok when `reasons` is empty.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Verdict {
    pub reasons: Vec<Reason>,
}

impl Verdict {
    pub fn is_ok(&self) -> bool {
        self.reasons.is_empty()
    }

    /// Whether `cause` is among the reasons.
    pub fn has(&self, cause: &str) -> bool {
        self.reasons.iter().any(|r| r.cause == cause)
    }

    /// `health_detail`: "ok", or every reason as `cause: words`, most urgent first, separated by "; "
    /// (the cause names are the module table's, for grep and for tools).
    pub fn detail(&self) -> String {
        if self.is_ok() {
            return "ok".into();
        }
        let parts: Vec<String> = self
            .reasons
            .iter()
            .map(|r| format!("{}: {}", r.cause, r.detail))
            .collect();
        parts.join("; ")
    }
}

/// Samples kept per window (the window's resolution is `window_s / SAMPLES_PER_WINDOW`).
const SAMPLES_PER_WINDOW: u32 = 20;

/// The health state: the totals sampled over the last window and when the robot last stepped.
#[derive(Debug)]
pub struct Health {
    config: HealthConfig,
    started: Instant,
    /// `(when, totals)`, oldest first: the newest sample at least a window old, then the ones after it.
    samples: VecDeque<(Instant, Tally)>,
    /// When `steps` last changed (or the start).
    last_step: (Instant, u64),
}

impl Health {
    /// Health of a daemon that starts at `now` with every total at zero.
    pub fn new(config: HealthConfig, now: Instant) -> Self {
        Self {
            config,
            started: now,
            samples: VecDeque::from([(now, Tally::default())]),
            last_step: (now, 0),
        }
    }

    /// Takes a reloaded configuration (the samples are kept).
    pub fn set_config(&mut self, config: &HealthConfig) {
        self.config = config.clone();
    }

    fn window(&self) -> Duration {
        Duration::from_secs_f64(self.config.window_s)
    }

    /// Whether [`Health::observe`] would keep a sample at `now` (the last is a window's resolution old).
    pub fn sample_due(&self, now: Instant) -> bool {
        let resolution = self.window() / SAMPLES_PER_WINDOW;
        self.samples
            .back()
            .is_none_or(|(t, _)| now.saturating_duration_since(*t) >= resolution)
    }

    /// Records the totals at `now`: call when a sample is due ([`Health::sample_due`]) or the robot may
    /// have stepped (a frame was fused); samples closer than the window's resolution are not kept.
    pub fn observe(&mut self, now: Instant, tally: Tally) {
        if tally.steps != self.last_step.1 {
            self.last_step = (now, tally.steps);
        }
        if !self.sample_due(now) {
            return;
        }
        self.samples.push_back((now, tally));
        // Keep one sample at least a window old as the base; drop the ones before it.
        let cutoff = now.checked_sub(self.window());
        while let (Some(cutoff), Some((t, _))) = (cutoff, self.samples.get(1))
            && *t <= cutoff
        {
            self.samples.pop_front();
        }
        // Bounded whatever the caller does (a reload that shrank the window, a clock that stalls).
        while self.samples.len() > 4 * SAMPLES_PER_WINDOW as usize {
            self.samples.pop_front();
        }
    }

    /// The verdict at `now` for the totals `tally` and what holds in `present`.
    pub fn judge(&self, now: Instant, tally: &Tally, present: &Present<'_>) -> Verdict {
        let c = &self.config;
        let mut reasons = Vec::new();
        let mut push = |cause: &'static str, detail: String| reasons.push(Reason { cause, detail });
        let (base_at, base) = self
            .samples
            .front()
            .copied()
            .unwrap_or((self.started, Tally::default()));
        let d = tally.since(&base);
        let span_s = now.saturating_duration_since(base_at).as_secs_f64().max(1e-3);
        let over = format!("in the last {span_s:.0} s");
        let allowed = c.max_error_rate_hz * span_s;

        if let Some(why) = present.storage {
            push("storage", why.to_owned());
        }
        let stale = [c.stale_rgbd_s, c.stale_odometry_s, c.stale_detections_s];
        let causes = ["stale_rgbd", "stale_odometry", "stale_detections"];
        let keys = ["stale_rgbd_s", "stale_odometry_s", "stale_detections_s"];
        for i in 0..INPUTS.len() {
            if stale[i] <= 0.0 {
                continue;
            }
            let since = present.last_arrival[i].unwrap_or(self.started);
            let age_s = now.saturating_duration_since(since).as_secs_f64();
            if age_s > stale[i] {
                let when = if present.last_arrival[i].is_some() {
                    format!("for {age_s:.1} s")
                } else {
                    format!("since start ({age_s:.1} s)")
                };
                push(
                    causes[i],
                    format!(
                        "no {} message {when} (daemon.health.{} = {})",
                        INPUTS[i], keys[i], stale[i]
                    ),
                );
            }
        }
        if d.publisher_conflicts > 0 {
            push(
                "publisher_conflict",
                format!(
                    "a second publisher: {} interleavings that cannot both be true {over} (see *_publisher_conflicts)",
                    d.publisher_conflicts
                ),
            );
        }
        if let Some(error) = present.replan_error {
            push("replan_failing", format!("the last replan failed: {error}"));
        }
        let still_s = now.saturating_duration_since(self.last_step.0).as_secs_f64();
        if c.stuck_s > 0.0 && still_s > c.stuck_s && d.frames_fused > 0 {
            push(
                "stuck",
                format!(
                    "the robot has not moved a step for {still_s:.0} s while frames are fused (daemon.health.stuck_s = {})",
                    c.stuck_s
                ),
            );
        }
        if d.frames_received > 0
            && d.frames_dropped as f64 > c.max_frame_drop_fraction * d.frames_received as f64
        {
            let last = present
                .last_rejection
                .map(|r| format!("; last refusal: {r}"))
                .unwrap_or_default();
            push(
                "frame_drops",
                format!(
                    "{} of {} frames dropped {over} (daemon.health.max_frame_drop_fraction = {}; see the dropped_* counters{last})",
                    d.frames_dropped, d.frames_received, c.max_frame_drop_fraction
                ),
            );
        }
        for (cause, n, what) in [
            (
                "transport_errors",
                d.transport_errors,
                "decode, reassembly or receive errors",
            ),
            (
                "overload",
                d.input_queue_drops,
                "messages dropped at full input queues (the loop is behind)",
            ),
            (
                "odometry_drops",
                d.odometry_dropped,
                "odometry samples refused (see dropped_odometry_*)",
            ),
        ] {
            if n as f64 > allowed {
                push(
                    cause,
                    format!(
                        "{n} {what} {over} (daemon.health.max_error_rate_hz = {})",
                        c.max_error_rate_hz
                    ),
                );
            }
        }
        if d.history_resets > 0 {
            push(
                "time_jump",
                format!(
                    "{} stream histories reset {over}: stamps jumped (a clock stepped, a sender restarted)",
                    d.history_resets
                ),
            );
        }
        if d.send_errors > 0 {
            push(
                "send_errors",
                format!("{} messages could not be sent {over}", d.send_errors),
            );
        }
        Verdict { reasons }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A health machine at t0 with the defaults and a 10 s window, and every input fresh at `t`.
    fn fresh(t: Instant) -> Present<'static> {
        Present {
            last_arrival: [Some(t); 3],
            ..Present::default()
        }
    }

    fn secs(t0: Instant, s: f64) -> Instant {
        t0 + Duration::from_secs_f64(s)
    }

    /// A robot that has run `s` seconds at 10 frames/s, one step per second, nothing wrong.
    fn running(s: u64) -> Tally {
        Tally {
            frames_received: 10 * s,
            frames_fused: 10 * s,
            steps: s,
            ..Tally::default()
        }
    }

    /// Runs a healthy robot for `s` seconds, observing every 0.5 s, with `fault` added from `from_s` on.
    fn run(h: &mut Health, t0: Instant, s: u64, from_s: u64, fault: impl Fn(&mut Tally, u64)) -> Tally {
        let mut tally = Tally::default();
        for half in 0..=2 * s {
            let t = half / 2;
            tally = running(t);
            if t >= from_s {
                fault(&mut tally, t - from_s);
            }
            h.observe(secs(t0, half as f64 * 0.5), tally);
        }
        tally
    }

    #[test]
    fn a_healthy_robot_is_ok() {
        let t0 = Instant::now();
        let mut h = Health::new(HealthConfig::default(), t0);
        let tally = run(&mut h, t0, 30, 0, |_, _| {});
        let v = h.judge(secs(t0, 30.0), &tally, &fresh(secs(t0, 30.0)));
        assert!(v.is_ok(), "{}", v.detail());
        assert_eq!(v.detail(), "ok");
    }

    #[test]
    fn no_input_at_all_is_stale_after_the_threshold_and_ok_once_input_comes() {
        let t0 = Instant::now();
        let h = Health::new(HealthConfig::default(), t0);
        let none = Present::default();
        assert!(h.judge(secs(t0, 2.0), &Tally::default(), &none).is_ok());
        let v = h.judge(secs(t0, 4.0), &Tally::default(), &none);
        assert!(v.has("stale_rgbd") && v.has("stale_odometry") && !v.has("stale_detections"));
        assert!(
            v.detail().contains("no rgbd message since start"),
            "{}",
            v.detail()
        );
        assert!(
            h.judge(secs(t0, 11.0), &Tally::default(), &none)
                .has("stale_detections")
        );
        // One input comes back: only the others stay stale.
        let mut some = Present::default();
        some.last_arrival[0] = Some(secs(t0, 10.5));
        let v = h.judge(secs(t0, 11.0), &Tally::default(), &some);
        assert!(!v.has("stale_rgbd") && v.has("stale_odometry"));
        // A watched-off input is never stale.
        let config = HealthConfig {
            stale_detections_s: 0.0,
            ..HealthConfig::default()
        };
        let h = Health::new(config, t0);
        assert!(
            !h.judge(secs(t0, 100.0), &Tally::default(), &none)
                .has("stale_detections")
        );
    }

    #[test]
    fn an_outage_degrades_and_recovery_clears_it() {
        let t0 = Instant::now();
        let h = Health::new(HealthConfig::default(), t0);
        let last = fresh(secs(t0, 5.0));
        assert!(h.judge(secs(t0, 7.0), &running(7), &last).is_ok());
        let v = h.judge(secs(t0, 20.0), &running(7), &last);
        assert!(v.has("stale_rgbd"));
        assert!(
            v.detail().contains("no rgbd message for 15.0 s"),
            "{}",
            v.detail()
        );
        assert!(
            h.judge(secs(t0, 20.0), &running(7), &fresh(secs(t0, 19.9)))
                .is_ok()
        );
    }

    #[test]
    fn one_dropped_frame_is_not_degraded_forever_and_many_are_degraded_while_they_last() {
        let t0 = Instant::now();
        let mut h = Health::new(HealthConfig::default(), t0);
        // One drop at t = 5 s: within the 20 % allowed.
        let tally = run(&mut h, t0, 30, 5, |t, _| t.frames_dropped = 1);
        assert!(h.judge(secs(t0, 30.0), &tally, &fresh(secs(t0, 30.0))).is_ok());
        // Half the frames dropped from t = 30 s on: degraded within the window, ok a window after it stops.
        let mut h = Health::new(HealthConfig::default(), t0);
        let tally = run(&mut h, t0, 40, 30, |t, k| t.frames_dropped = 5 * k);
        let v = h.judge(secs(t0, 40.0), &tally, &fresh(secs(t0, 40.0)));
        assert!(v.has("frame_drops"), "{}", v.detail());
        let mut later = tally;
        for s in 41..=55 {
            later = Tally {
                frames_dropped: tally.frames_dropped,
                ..running(s)
            };
            h.observe(secs(t0, s as f64), later);
        }
        assert!(h.judge(secs(t0, 55.0), &later, &fresh(secs(t0, 55.0))).is_ok());
    }

    #[test]
    fn error_rates_are_judged_over_the_window() {
        let t0 = Instant::now();
        for (cause, set) in [
            (
                "transport_errors",
                (|t: &mut Tally, n| t.transport_errors = n) as fn(&mut Tally, u64),
            ),
            ("overload", |t, n| t.input_queue_drops = n),
            ("odometry_drops", |t, n| t.odometry_dropped = n),
        ] {
            // Ten a second for a second: 10 in the 10 s window, at the 1 Hz limit, not above it.
            let mut h = Health::new(HealthConfig::default(), t0);
            let tally = run(&mut h, t0, 30, 20, |t, k| set(t, 10 * k.min(1)));
            assert!(
                h.judge(secs(t0, 30.0), &tally, &fresh(secs(t0, 30.0))).is_ok(),
                "{cause}"
            );
            // Ten a second for five seconds: 50, degraded.
            let mut h = Health::new(HealthConfig::default(), t0);
            let tally = run(&mut h, t0, 30, 25, |t, k| set(t, 10 * k));
            let v = h.judge(secs(t0, 30.0), &tally, &fresh(secs(t0, 30.0)));
            assert!(v.has(cause), "{cause}: {}", v.detail());
        }
    }

    #[test]
    fn a_stuck_robot_is_degraded_and_moving_again_clears_it() {
        let t0 = Instant::now();
        let mut h = Health::new(HealthConfig::default(), t0);
        // Steps stop at 10 while frames go on.
        let mut tally = Tally::default();
        for s in 0..=80 {
            tally = Tally {
                steps: s.min(10),
                ..running(s)
            };
            h.observe(secs(t0, s as f64), tally);
        }
        let v = h.judge(secs(t0, 80.0), &tally, &fresh(secs(t0, 80.0)));
        assert!(v.has("stuck"), "{}", v.detail());
        tally.steps += 1;
        h.observe(secs(t0, 81.0), tally);
        assert!(
            !h.judge(secs(t0, 81.0), &tally, &fresh(secs(t0, 81.0)))
                .has("stuck")
        );
        // A robot that stands still with no frames at all is stale, not stuck.
        let h = Health::new(HealthConfig::default(), t0);
        assert!(
            !h.judge(secs(t0, 80.0), &Tally::default(), &Present::default())
                .has("stuck")
        );
    }

    #[test]
    fn time_jumps_conflicts_and_send_errors_last_one_window() {
        let t0 = Instant::now();
        for (cause, set) in [
            (
                "time_jump",
                (|t: &mut Tally| t.history_resets = 1) as fn(&mut Tally),
            ),
            ("publisher_conflict", |t| t.publisher_conflicts = 1),
            ("send_errors", |t| t.send_errors = 1),
        ] {
            let mut h = Health::new(HealthConfig::default(), t0);
            let tally = run(&mut h, t0, 25, 20, |t, _| set(t));
            assert!(
                h.judge(secs(t0, 25.0), &tally, &fresh(secs(t0, 25.0))).has(cause),
                "{cause}"
            );
            let mut h = Health::new(HealthConfig::default(), t0);
            let tally = run(&mut h, t0, 40, 20, |t, _| set(t));
            assert!(
                h.judge(secs(t0, 40.0), &tally, &fresh(secs(t0, 40.0))).is_ok(),
                "{cause}"
            );
        }
    }

    #[test]
    fn present_causes_hold_exactly_while_they_are_present() {
        let t0 = Instant::now();
        let h = Health::new(HealthConfig::default(), t0);
        let now = secs(t0, 1.0);
        let mut p = fresh(now);
        p.storage = Some("recording stopped: disk full");
        p.replan_error = Some("no reachable goal");
        let v = h.judge(now, &running(1), &p);
        assert_eq!(
            v.reasons.iter().map(|r| r.cause).collect::<Vec<_>>(),
            ["storage", "replan_failing"]
        );
        assert!(
            v.detail()
                .starts_with("storage: recording stopped: disk full; replan_failing: the last replan failed"),
            "{}",
            v.detail()
        );
        assert!(h.judge(now, &running(1), &fresh(now)).is_ok());
    }

    #[test]
    fn samples_stay_bounded() {
        let t0 = Instant::now();
        let mut h = Health::new(HealthConfig::default(), t0);
        for ms in 0..200_000u64 {
            h.observe(t0 + Duration::from_millis(ms), running(ms / 1000));
        }
        assert!(
            h.samples.len() <= SAMPLES_PER_WINDOW as usize + 2,
            "{}",
            h.samples.len()
        );
    }

    #[test]
    fn bad_thresholds_are_refused_by_key() {
        let bad = HealthConfig {
            max_frame_drop_fraction: 1.5,
            ..HealthConfig::default()
        };
        let e = bad.validate().expect_err("1.5 is not a fraction").to_string();
        assert!(e.contains("daemon.health.max_frame_drop_fraction"), "{e}");
        let bad = HealthConfig {
            stale_rgbd_s: f64::NAN,
            ..HealthConfig::default()
        };
        assert!(bad.validate().is_err());
        assert!(HealthConfig::default().validate().is_ok());
    }
}
