//! `lookaround run`: the daemon. Frames in, semantic map, policy, planner, goals out.
//!
//! One thread: each turn of the loop takes what arrived on the input ports (waiting a few milliseconds for
//! a frame), fuses every frame that is ready, counts steps from the robot's motion, replans when it is
//! time, and publishes GOAL, STATUS (1 Hz) and DISAGREEMENT (low rate). Work that cannot keep up is dropped
//! at the input queues (oldest first, counted), never queued without bound.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use lcm_types::lookaround::{Counter, DisagreementMap, Goal, ObjectSummary, StageLatency, Status};
use lookaround_plan::{FrontierConfig, PlannerConfig, RandomConfig};
use lookaround_ports::{OutputPort, Ports};
use serde::Deserialize;

use crate::config::Config;
use crate::navigate::{GoalSource, Navigator, OnnxConfig, goal_message};
use crate::pipeline::{Inputs, percentile, push_bounded};

/// Which policy chooses the long-term goals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// The exported policy network (`model_path`), run with tract: Look Around or a learned baseline.
    Onnx,
    /// A random reachable goal (the paper's Random baseline).
    Random,
    /// Classical frontier exploration (Yamauchi 1997).
    Frontier,
}

impl PolicyKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Onnx => "onnx",
            Self::Random => "random",
            Self::Frontier => "frontier",
        }
    }
}

/// `[daemon]`: when to replan, with what, and how often to report.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonConfig {
    /// Which policy chooses goals.
    pub policy: PolicyKind,
    /// The ONNX policy network (for `policy = "onnx"`), relative to the working directory.
    pub model_path: PathBuf,
    /// Ask the policy for a new goal after this many steps (paper: N_replanning = 40).
    pub replan_steps: u32,
    /// One step is this much travelled distance, metres (the paper's forward step: 0.25)...
    pub step_distance_m: f64,
    /// ...or this much turning, degrees (the paper's turn: 10)...
    pub step_turn_deg: f64,
    /// ...or this much time, seconds (0 = steps are motion only).
    pub step_period_s: f64,
    /// The goal counts as reached within this distance, metres.
    pub goal_reached_m: f64,
    /// Side of the square of explored space around the robot the planner works in, metres.
    pub plan_window_m: f64,
    /// The camera cannot see the floor close to the base (under 1.4 m for the paper's camera at 0.88 m),
    /// so the planner takes unknown cells within this radius of where the robot has been as free; cells
    /// seen occupied stay occupied. Metres; 0 turns it off.
    pub assume_free_radius_m: f64,
    /// STATUS period, seconds.
    pub status_period_s: f64,
    /// DISAGREEMENT period, seconds (H and M for people and plots).
    pub disagreement_period_s: f64,
    /// The visibility-graph planner.
    pub planner: PlannerConfig,
    /// Frontier exploration (for `policy = "frontier"`).
    pub frontier: FrontierConfig,
    /// Random goals (for `policy = "random"`).
    pub random: RandomConfig,
    /// How the network's goals are taken (for `policy = "onnx"`).
    pub onnx: OnnxConfig,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            policy: PolicyKind::Frontier,
            model_path: PathBuf::from("models/policies/untrained.onnx"),
            replan_steps: 40,
            step_distance_m: 0.25,
            step_turn_deg: 10.0,
            step_period_s: 0.0,
            goal_reached_m: 0.35,
            plan_window_m: 25.6,
            assume_free_radius_m: 0.8,
            status_period_s: 1.0,
            disagreement_period_s: 5.0,
            planner: PlannerConfig::default(),
            frontier: FrontierConfig::default(),
            random: RandomConfig::default(),
            onnx: OnnxConfig::default(),
        }
    }
}

impl DaemonConfig {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        let positive = [
            ("daemon.step_distance_m", self.step_distance_m),
            ("daemon.step_turn_deg", self.step_turn_deg),
            ("daemon.goal_reached_m", self.goal_reached_m),
            ("daemon.status_period_s", self.status_period_s),
            ("daemon.disagreement_period_s", self.disagreement_period_s),
        ];
        anyhow::ensure!(
            self.assume_free_radius_m.is_finite() && (0.0..=3.0).contains(&self.assume_free_radius_m),
            "daemon.assume_free_radius_m = {}: expected 0 to 3 metres",
            self.assume_free_radius_m
        );
        for (key, v) in positive {
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "{key} = {v}: expected a finite number above 0"
            );
        }
        anyhow::ensure!(
            self.step_period_s.is_finite() && self.step_period_s >= 0.0,
            "daemon.step_period_s = {}: expected 0 (off) or a positive number of seconds",
            self.step_period_s
        );
        anyhow::ensure!(
            self.replan_steps >= 1,
            "daemon.replan_steps = 0: expected at least 1 step between replans"
        );
        anyhow::ensure!(
            self.plan_window_m.is_finite() && (2.0..=200.0).contains(&self.plan_window_m),
            "daemon.plan_window_m = {}: expected 2 to 200 metres",
            self.plan_window_m
        );
        self.planner
            .validate()
            .map_err(|e| anyhow::anyhow!("in [daemon.planner]: {e}"))?;
        self.frontier
            .validate()
            .map_err(|e| anyhow::anyhow!("in [daemon.frontier]: {e}"))?;
        Ok(())
    }
}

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
}

impl Daemon {
    /// Opens the ports and loads the policy; a wrong model or config is an error here, at start.
    pub fn new(ports: &mut Ports, config: &Config) -> anyhow::Result<Self> {
        let d = config.daemon.clone();
        d.validate()?;
        let mut inputs = Inputs::open(ports, config, config.sync.clone())?;
        inputs.recorder = config
            .queue
            .clone()
            .map(crate::recorder::Recorder::open)
            .transpose()?;
        let source = GoalSource::open(d.policy, &d, config.map.topdown.k)?;
        let p = &config.ports;
        let now = Instant::now();
        Ok(Self {
            nav: Navigator::new(&d, &inputs.map),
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
        })
    }

    /// One turn of the loop.
    pub fn turn(&mut self, wait: Duration) -> anyhow::Result<()> {
        let fused = self.inputs.pump(wait)?;
        if !fused.is_empty() {
            if let Some(odom_from_base) = self.inputs.last_pose {
                self.nav.count_steps(&self.inputs.map, &odom_from_base);
            }
            if self.nav.wants_replan(&self.inputs.map) {
                self.replan();
            }
        }
        let now = Instant::now();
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
        let result = self.nav.replan(map, |grid, planner, start, reached| {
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
        counters.extend(c.rejected.iter().map(|(n, v)| ((*n).to_owned(), *v)));
        let mut queue_used_bytes = 0;
        let mut queue_budget_bytes = 0;
        let mut queue_problem = None;
        if let Some(recorder) = &self.inputs.recorder {
            let (q, last_error) = recorder.stats();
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
                ("queue_write_errors", q.write_errors),
                ("queue_messages_dropped_low_disk", q.messages_dropped_low_disk),
            ] {
                counters.push((name.into(), value));
            }
            if q.low_disk {
                queue_problem =
                    Some("recording stopped: free disk below [queue] free_floor_bytes".to_owned());
            } else if let Some(e) = last_error {
                queue_problem = Some(format!("frame queue: {e}"));
            }
        }
        let dropped = self.frames_dropped();
        let (health, detail) = if self.nav.counters.replans == 0 && self.nav.counters.replans_failed > 0 {
            (
                Status::HEALTH_DEGRADED,
                self.nav.counters.last_replan_error.clone().unwrap_or_default(),
            )
        } else if let Some(last) = &c.last_rejection {
            (Status::HEALTH_DEGRADED, format!("frames rejected; last: {last}"))
        } else if let Some(problem) = queue_problem {
            (Status::HEALTH_DEGRADED, problem)
        } else if dropped > 0 {
            (
                Status::HEALTH_DEGRADED,
                format!("{dropped} frames dropped (see the dropped_* counters)"),
            )
        } else {
            (Status::HEALTH_OK, "ok".into())
        };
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

pub(crate) fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// Arguments of `lookaround run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (every section but `[sim]` is used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// LCM URL, overriding `[lcm] url`.
    #[arg(long)]
    pub url: Option<String>,
    /// Policy, overriding `[daemon] policy`.
    #[arg(long)]
    pub policy: Option<PolicyKind>,
    /// Stop after this many seconds (default: until SIGINT or SIGTERM, or until a replayed log ends).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Seconds between the one-line health reports on stderr (0: none).
    #[arg(long, default_value_t = 10.0)]
    pub log_period_s: f64,
}

/// The configuration file as a TOML table (empty without a file), to compare on reload.
fn read_table(path: Option<&std::path::Path>) -> anyhow::Result<toml::Table> {
    use anyhow::Context as _;
    let Some(path) = path else {
        return Ok(toml::Table::new());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
    text.parse()
        .with_context(|| format!("bad config {}", path.display()))
}

/// `lookaround run`: the daemon until stopped.
pub fn run(args: &Args) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(url) = &args.url {
        config.lcm.url.clone_from(url);
    }
    if let Some(policy) = args.policy {
        config.daemon.policy = policy;
    }
    let lcm = Arc::new(
        lookaround_lcm::Lcm::new(&config.lcm.url)
            .with_context(|| format!("cannot open LCM URL {:?}", config.lcm.url))?,
    );
    let mut ports = Ports::with_lcm(lcm);
    let mut daemon = Daemon::new(&mut ports, &config)?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).context("cannot install signal handlers")?;
    }
    let hangup = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGHUP, Arc::clone(&hangup))
        .context("cannot install the SIGHUP handler")?;
    // The running file's keys, to tell a reload what changed (the command line's overrides stay).
    let mut running = read_table(args.config.as_deref())?;
    let mut notifier = crate::service::Notifier::from_env();
    eprintln!(
        "run: policy {}, map budget {:.0} MiB, LCM {}",
        config.daemon.policy.name(),
        config.map.budget_bytes as f64 / 1048576.0,
        if config.lcm.url.is_empty() {
            "default URL"
        } else {
            &config.lcm.url
        }
    );
    let started = Instant::now();
    let deadline = args
        .seconds
        .map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    let log_period = (args.log_period_s > 0.0).then(|| Duration::from_secs_f64(args.log_period_s));
    let mut next_log = started + log_period.unwrap_or_default();
    if let Some(watchdog) = notifier.watchdog() {
        eprintln!("run: systemd watchdog every {:.1} s", watchdog.as_secs_f64());
    }
    notifier.ready(&daemon.one_line());
    while !stop.load(Ordering::Relaxed)
        && !daemon.inputs.finished()
        && deadline.is_none_or(|d| Instant::now() < d)
    {
        daemon.turn(Duration::from_millis(10))?;
        notifier.turned(|| daemon.one_line());
        daemon.counters.notify_errors = notifier.errors;
        if hangup.swap(false, Ordering::Relaxed) {
            notifier.reloading();
            match args.config.as_deref() {
                None => eprintln!("run: SIGHUP: no --config file to reload; nothing changed"),
                Some(path) => match Config::load(path).and_then(|new| Ok((new, read_table(Some(path))?))) {
                    Ok((new, table)) => {
                        let changed = crate::service::changed_keys(&running, &table);
                        let report = daemon.reload(&new, &changed);
                        eprintln!("run: reloaded {}: {}", path.display(), report.line());
                        running = table;
                    }
                    Err(e) => {
                        daemon.counters.reloads_failed += 1;
                        eprintln!("run: SIGHUP: {e:#}; keeping the running configuration");
                    }
                },
            }
            notifier.ready(&daemon.one_line());
        }
        if let Some(period) = log_period.filter(|_| Instant::now() >= next_log) {
            next_log += period;
            eprintln!("run: {}", daemon.one_line());
        }
    }
    notifier.stopping();
    eprintln!("run: stopping; {}", daemon.one_line());
    if let Some(line) = daemon.inputs.finish_recording() {
        eprintln!("run: {line}");
    }
    Ok(())
}

impl Daemon {
    /// Applies what a SIGHUP may change (see `service`): `[daemon]` but the policy kind and model, and
    /// `[queue.keyframe]`. `new` has been parsed and validated; `changed` are the keys that differ from the
    /// running file.
    pub fn reload(&mut self, new: &Config, changed: &[String]) -> crate::service::ReloadReport {
        let mut report = crate::service::ReloadReport::default();
        for key in changed {
            if crate::service::reloadable(key) {
                report.applied.push(key.clone());
            } else {
                report.refused.push(key.clone());
            }
        }
        if report.applied.iter().any(|k| k.starts_with("daemon")) {
            let mut d = new.daemon.clone();
            d.policy = self.config.policy;
            d.model_path.clone_from(&self.config.model_path);
            self.source.reconfigure(&d);
            self.nav.set_config(&d);
            self.config = d;
        }
        if report.applied.iter().any(|k| k.starts_with("queue.keyframe"))
            && let (Some(recorder), Some(queue)) = (&mut self.inputs.recorder, &new.queue)
        {
            recorder.set_keyframe(&queue.keyframe);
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
