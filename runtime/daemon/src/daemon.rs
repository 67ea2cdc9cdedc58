//! The daemon of `lookaround run`: frames in, semantic map, policy, planner, goals out.
//!
//! One thread: each turn of the loop takes what arrived on the input ports (waiting a few milliseconds for
//! a frame), fuses every frame that is ready, counts steps from the robot's motion, replans when it is
//! time, and publishes GOAL, STATUS (1 Hz) and DISAGREEMENT (low rate). Work that cannot keep up is dropped
//! at the input queues (oldest first, counted), never queued without bound.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use lcm_types::lookaround::{Counter, DisagreementMap, Goal, ObjectSummary, StageLatency, Status};
use lookaround_ports::{OutputPort, Ports};
use lookaround_queue::KeyframeConfig;

use crate::config::{DaemonConfig, PortsConfig};
use crate::error::DaemonError;
use crate::goals::GoalSource;
use crate::health::{Health, Present, Tally};
use crate::inputs::Inputs;
use crate::navigate::{Navigator, goal_message};
use crate::service::{ReloadReport, reloadable};
use crate::timing::{percentile, push_bounded, wall_ns};

/// What the daemon reports about its outputs (the goal loop counts in `nav.counters`).
#[derive(Debug, Default, Clone)]
pub struct DaemonCounters {
    /// Messages our own output ports could not send (too large, carrier error).
    pub send_errors: u64,
    /// Configuration reloads (SIGHUP) that parsed and were applied, in part or whole.
    pub reloads: u64,
    /// Reloads refused whole because the file did not read or parse.
    pub reloads_failed: u64,
    /// Notifications to the service manager that could not be sent (its queue full, no socket).
    pub notify_errors: u64,
    pub last_send_error: Option<String>,
}

/// The daemon's state.
#[derive(Debug)]
pub struct Daemon {
    pub config: DaemonConfig,
    pub inputs: Inputs,
    goal_port: OutputPort<Goal>,
    status_port: OutputPort<Status>,
    disagreement_port: OutputPort<DisagreementMap>,
    source: GoalSource,
    /// The LCM instance under the ports, for its drop counters in STATUS.
    lcm: Option<std::sync::Arc<lookaround_lcm::Lcm>>,
    pub counters: DaemonCounters,
    /// The goal → plan → step loop: steps, replans, goals, trajectory.
    pub nav: Navigator,
    next_status: Instant,
    next_disagreement: Instant,
    replan_ns: VecDeque<u64>,
    policy_ns: VecDeque<u64>,
    /// What STATUS says of it all ([`crate::health`]).
    health: Health,
    /// Odometry history resets seen so far: a new one means the pose may have teleported.
    resets_seen: u64,
}

impl Daemon {
    /// The daemon over `inputs` (opened, and recording if it should): loads the policy `config` names and
    /// opens the output ports bound in `bindings`. A wrong model or config is an error here, at start.
    pub fn new(
        ports: &mut Ports,
        bindings: &PortsConfig,
        inputs: Inputs,
        config: &DaemonConfig,
    ) -> Result<Self, DaemonError> {
        let d = config.clone();
        d.validate()?;
        let source = GoalSource::open(d.policy, &d, inputs.map.config().topdown.k)?;
        let p = bindings;
        let now = Instant::now();
        Ok(Self {
            nav: Navigator::new(&d, &inputs.map.explored_view()),
            goal_port: ports.output("/lookaround/goal:o", &p.goal)?,
            status_port: ports.output("/lookaround/status:o", &p.status)?,
            disagreement_port: ports.output("/lookaround/disagreement:o", &p.disagreement)?,
            config: d,
            inputs,
            source,
            lcm: ports.lcm_instance().cloned(),
            counters: DaemonCounters::default(),
            next_status: now,
            next_disagreement: now,
            replan_ns: VecDeque::new(),
            policy_ns: VecDeque::new(),
            health: Health::new(config.health.clone(), now),
            resets_seen: 0,
        })
    }

    /// One turn of the loop.
    pub fn turn(&mut self, wait: Duration) -> Result<(), DaemonError> {
        let fused = self.inputs.pump(wait)?;
        if !fused.is_empty() {
            let resets = self.inputs.sync.counters().odometry_history_resets;
            if resets != self.resets_seen {
                // Odometry started a new history (a restart, a re-initialised base): the jump to the new
                // pose is not motion.
                self.resets_seen = resets;
                self.nav.forget_pose();
            }
            if let Some(odom_from_base) = self.inputs.last_pose {
                self.nav
                    .count_steps(&self.inputs.map.explored_view(), &odom_from_base);
            }
            let idle = self.config.replan_idle_s > 0.0
                && self
                    .nav
                    .since_replan()
                    .is_some_and(|t| t.as_secs_f64() >= self.config.replan_idle_s);
            if self.nav.wants_replan(&self.inputs.map.explored_view()) || idle {
                self.replan();
            }
        }
        let now = Instant::now();
        // Steps change only when a frame is fused; otherwise the totals are read only when a sample is due.
        if !fused.is_empty() || self.health.sample_due(now) {
            let tally = self.tally();
            self.health.observe(now, tally);
        }
        if now >= self.next_status {
            self.next_status = now + Duration::from_secs_f64(self.config.status_period_s.max(0.05));
            let status = self.status();
            let sent = self.status_port.send(&status);
            self.count_send(sent, "STATUS");
        }
        if now >= self.next_disagreement {
            self.next_disagreement =
                now + Duration::from_secs_f64(self.config.disagreement_period_s.max(0.05));
            let map = self.disagreement();
            let sent = self.disagreement_port.send(&map);
            self.count_send(sent, "DISAGREEMENT");
        }
        Ok(())
    }

    fn count_send(&mut self, result: Result<(), lookaround_ports::PortError>, what: &str) {
        if let Err(e) = result {
            self.counters.send_errors += 1;
            self.counters.last_send_error = Some(format!("cannot send {what}: {e}"));
        }
    }

    /// Frames the input half has finished with: fused, refused by the map, or dropped by the synchroniser.
    pub fn frames_accounted(&self) -> u64 {
        self.inputs.counters.frames_fused + self.frames_dropped()
    }

    /// Frames refused by the map or dropped by the synchroniser.
    fn frames_dropped(&self) -> u64 {
        self.inputs.counters.rejected.values().sum::<u64>() + self.inputs.sync.counters().frames_dropped()
    }

    fn replan(&mut self) {
        let started = Instant::now();
        let (source, map, policy_ns) = (&mut self.source, &self.inputs.map, &mut self.policy_ns);
        let result = self
            .nav
            .replan(&map.explored_view(), |grid, planner, start, reached| {
                let (goal, inference) = source.choose(map, grid, planner, start, reached)?;
                if let Some(inference) = inference {
                    push_bounded(policy_ns, inference.as_nanos() as u64);
                }
                Ok(goal)
            });
        let Some(result) = result else { return };
        push_bounded(&mut self.replan_ns, started.elapsed().as_nanos() as u64);
        if let Ok(chosen) = result {
            let goal = goal_message(
                &chosen,
                self.config.policy.name(),
                self.nav.counters.replans,
                wall_ns(),
            );
            let sent = self.goal_port.send(&goal);
            self.count_send(sent, "GOAL");
        }
    }

    /// The totals health judges by.
    fn tally(&self) -> Tally {
        let c = &self.inputs.counters;
        let s = self.inputs.sync.counters();
        let frames_dropped = self.frames_dropped();
        let (mut transport_errors, mut input_queue_drops) = (self.inputs.decode_errors(), 0);
        if let Some(lcm) = &self.lcm {
            let l = lcm.stats();
            transport_errors += l.drops.total() + l.recv_errors;
            input_queue_drops += l.queue_drops;
        }
        let all_drops: u64 = s.drops().map(|(_, v)| v).sum();
        Tally {
            frames_received: c.frames_received,
            frames_fused: c.frames_fused,
            frames_dropped,
            odometry_dropped: all_drops
                .saturating_sub(s.frames_dropped())
                .saturating_sub(s.dropped(crate::sync::DropReason::DetectionsOrphaned)),
            transport_errors,
            input_queue_drops,
            history_resets: s.odometry_history_resets + s.frame_history_resets,
            publisher_conflicts: s.odometry_publisher_conflicts + s.frame_publisher_conflicts,
            send_errors: self.counters.send_errors,
            steps: self.nav.counters.steps,
        }
    }

    /// The STATUS message now.
    pub fn status(&self) -> Status {
        let c = &self.inputs.counters;
        let s = self.inputs.sync.counters();
        let map = self.inputs.map.stats();
        let mut counters: Vec<(String, u64)> = vec![
            ("frames_received".into(), c.frames_received),
            ("detections_received".into(), c.detections_received),
            ("odometry_received".into(), c.odometry_received),
            ("frames_synced".into(), s.frames_synced),
            ("frames_depth_only".into(), s.frames_depth_only),
            ("port_decode_errors".into(), self.inputs.decode_errors()),
            ("steps".into(), self.nav.counters.steps),
            ("replans".into(), self.nav.counters.replans),
            ("replans_failed".into(), self.nav.counters.replans_failed),
            ("goals_reached".into(), self.nav.counters.goals_reached),
            ("paths_blocked".into(), self.nav.counters.paths_blocked),
            ("send_errors".into(), self.counters.send_errors),
            ("config_reloads".into(), self.counters.reloads),
            ("config_reloads_failed".into(), self.counters.reloads_failed),
            ("notify_errors".into(), self.counters.notify_errors),
            ("objects".into(), map.objects as u64),
            ("blocks_evicted".into(), map.evicted_blocks),
        ];
        if let Some(lcm) = &self.lcm {
            // Under overload the input queues drop their oldest messages; the transport counts them.
            let l = lcm.stats();
            counters.push(("lcm_queue_drops".into(), l.queue_drops));
            counters.push(("lcm_reassembly_drops".into(), l.drops.total()));
            counters.push(("lcm_recv_errors".into(), l.recv_errors));
        }
        counters.extend(s.drops().map(|(n, v)| (n.to_owned(), v)));
        counters.extend(s.time_events().map(|(n, v)| (n.to_owned(), v)));
        counters.extend(c.rejected.iter().map(|(n, v)| ((*n).to_owned(), *v)));
        counters.extend(
            self.inputs
                .detection_drops()
                .counters()
                .map(|(n, v)| (n.to_owned(), v)),
        );
        let mut queue_used_bytes = 0;
        let mut queue_budget_bytes = 0;
        if let Some(recorder) = &self.inputs.recorder {
            let (q, _) = recorder.stats();
            queue_used_bytes = q.queue_bytes;
            queue_budget_bytes = recorder.budget_bytes();
            for (name, value) in [
                ("queue_keyframes", recorder.keyframes),
                ("queue_keyframes_dropped_busy", recorder.dropped_busy),
                ("queue_map_snapshots", recorder.snapshots),
                (
                    "queue_map_snapshots_dropped_busy",
                    recorder.snapshots_dropped_busy,
                ),
                ("queue_messages_written", q.messages_written),
                ("queue_bytes_written", q.bytes_written),
                ("queue_files_rotated", q.files_rotated),
                ("queue_files_deleted_for_budget", q.files_deleted_for_budget),
                ("queue_files_recovered", q.files_recovered),
                ("queue_files_set_aside", q.files_set_aside),
                ("queue_files_recovered_empty", q.files_recovered_empty),
                ("queue_files_removed_empty", q.files_removed_empty),
                (
                    "queue_recording_stopped_write_error",
                    q.recording_stopped_write_error,
                ),
                (
                    "queue_messages_dropped_write_error",
                    q.messages_dropped_write_error,
                ),
                ("queue_write_errors", q.write_errors),
                ("queue_messages_dropped_low_disk", q.messages_dropped_low_disk),
            ] {
                counters.push((name.into(), value));
            }
        }
        let dropped = self.frames_dropped();
        let storage = self
            .inputs
            .recorder
            .as_ref()
            .and_then(|r| r.stopped_reason())
            .map(|why| format!("frame queue: {why}"));
        let present = Present {
            last_arrival: self.inputs.last_arrival,
            replan_error: self.nav.replan_error(),
            storage: storage.as_deref(),
            last_rejection: c.last_rejection.as_deref(),
        };
        let verdict = self.health.judge(Instant::now(), &self.tally(), &present);
        let health = if verdict.is_ok() {
            Status::HEALTH_OK
        } else {
            Status::HEALTH_DEGRADED
        };
        let detail = verdict.detail();
        let stage = |name: &str, q: &VecDeque<u64>| StageLatency {
            name: name.into(),
            p50_ns: percentile(q, 50.0) as i64,
            p99_ns: percentile(q, 99.0) as i64,
            samples: q.len() as i64,
        };
        let stages = vec![
            stage("fuse", &self.inputs.fuse_ns),
            stage("arrival_to_fused", &self.inputs.arrival_to_fused_ns),
            stage("policy", &self.policy_ns),
            stage("replan", &self.replan_ns),
        ];
        Status {
            stamp_ns: wall_ns(),
            health,
            health_detail: detail,
            frames_fused: c.frames_fused as i64,
            frames_dropped: dropped as i64,
            num_counters: counters.len() as i16,
            counters: counters
                .into_iter()
                .map(|(name, value)| Counter {
                    name,
                    value: value as i64,
                })
                .collect(),
            map_used_bytes: (map.fixed_bytes + map.blocks_in_use * lookaround_map::BLOCK_BYTES) as i64,
            map_budget_bytes: self.inputs.map.config().budget_bytes as i64,
            queue_used_bytes: queue_used_bytes as i64,
            queue_budget_bytes: queue_budget_bytes as i64,
            num_stages: stages.len() as i16,
            stages,
        }
    }

    /// The DISAGREEMENT message now: H and M of the policy window and every object.
    pub fn disagreement(&self) -> DisagreementMap {
        let maps = self.inputs.map.topdown();
        let kind = self.inputs.map.config().score_kind;
        let objects: Vec<ObjectSummary> = self
            .inputs
            .map
            .objects()
            .iter()
            .map(|o| ObjectSummary {
                id: o.id as i32,
                class_id: o.class as i16,
                voxel_count: o.voxels as i32,
                bbox_min_m: o.bbox_min_m,
                bbox_max_m: o.bbox_max_m,
                num_views: o.observations as i32,
                num_scores: o.mean_scores.len() as i16,
                mean_class_scores: o.mean_scores.iter().map(|v| *v as f32).collect(),
                disagreement: lookaround_map::score_of(&o.scores, kind) as f32,
            })
            .collect();
        DisagreementMap {
            stamp_ns: wall_ns(),
            frame_id: "odom".into(),
            size_cells: maps.k as i32,
            resolution_m: maps.cell_m,
            origin_xy_m: maps.window_min_xy_m,
            num_cells: (maps.k * maps.k) as i32,
            disagreement: maps.disagreement,
            explored: maps.explored,
            num_objects: objects.len() as i32,
            objects,
        }
    }
}

impl Daemon {
    /// Applies what a SIGHUP may change (see [`crate::service`]): `[daemon]` but the policy kind and
    /// model, and `[queue.keyframe]`. `daemon` and `keyframe` are the new file's sections, parsed and
    /// validated; `changed` are the keys that differ from the running file.
    pub fn reload(
        &mut self,
        daemon: &DaemonConfig,
        keyframe: Option<&KeyframeConfig>,
        changed: &[String],
    ) -> ReloadReport {
        let mut report = ReloadReport::default();
        for key in changed {
            if reloadable(key) {
                report.applied.push(key.clone());
            } else {
                report.refused.push(key.clone());
            }
        }
        if report.applied.iter().any(|k| k.starts_with("daemon")) {
            let mut d = daemon.clone();
            d.policy = self.config.policy;
            d.model_path.clone_from(&self.config.model_path);
            self.source.reconfigure(&d);
            self.nav.set_config(&d);
            self.health.set_config(&d.health);
            self.config = d;
        }
        if report.applied.iter().any(|k| k.starts_with("queue.keyframe"))
            && let (Some(recorder), Some(keyframe)) = (&mut self.inputs.recorder, keyframe)
        {
            recorder.set_keyframe(keyframe);
        }
        self.counters.reloads += 1;
        report
    }

    /// Health in one line, for logs.
    pub fn one_line(&self) -> String {
        let s = self.status();
        format!(
            "{} ({}); {} frames fused, {} dropped; {} objects; {} steps, {} replans ({} failed); fuse p50 {:.1} ms",
            match s.health {
                Status::HEALTH_OK => "ok",
                Status::HEALTH_DEGRADED => "degraded",
                _ => "error",
            },
            s.health_detail,
            s.frames_fused,
            s.frames_dropped,
            self.inputs.map.stats().objects,
            self.nav.counters.steps,
            self.nav.counters.replans,
            self.nav.counters.replans_failed,
            percentile(&self.inputs.fuse_ns, 50.0) as f64 / 1e6
        )
    }
}
