//! `lookaround demo`, the embedded default: the simulated robot and the daemon in one process, talking
//! over LCM on loopback (or the in-process `memq://` carrier where multicast does not work), exploring
//! one test scene; at the end a summary, a picture from above and the map snapshot.
//!
//! The two halves run in lockstep — the simulator publishes a step, the daemon fuses it and perhaps
//! replans, the simulator takes the goal — so a run is reproducible and no frame is lost to scheduling.
//! Which target objects the map found is [`crate::truth`]'s rule, as in the gym's evaluation report.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use lookaround_daemon::simulated::{self, Driver, SimPorts, Walk};
use lookaround_daemon::sync::SyncConfig;
use lookaround_daemon::timing::{percentile, wall_ns};
use lookaround_daemon::{Daemon, DaemonConfig, DaemonError, Inputs, PortsConfig};
use lookaround_lcm::Lcm;
use lookaround_map::MapConfig;
use lookaround_ports::Ports;
use lookaround_queue::QueueConfig;
use lookaround_sim::picture::{CLASS_COLOURS, PlanView};
use lookaround_sim::{ObjectKind, Scene, Sim, SimConfig};
use serde_json::json;

use crate::error::GymError;
use crate::truth::{self, PseudoLabels};
use crate::truth_files::TruthWriter;

/// The demo's own multicast group and port (not LCM's default, so it never mixes with a robot's traffic),
/// TTL 0 (never leaves the host) and a receive buffer for whole frames.
pub const DEMO_URL: &str = "udpm://239.255.76.67:7671?ttl=0&recv_buf_size=16777216";

/// How simulator and daemon talk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Carrier {
    /// LCM on loopback if multicast works, else memq.
    Auto,
    /// LCM over loopback multicast, two sockets.
    Udpm,
    /// The in-process `memq://` carrier.
    Memq,
}

/// Whether LCM multicast on loopback delivers to ourselves, within a short wait.
fn multicast_works(url: &str) -> Result<(), String> {
    let lcm = Lcm::new(url).map_err(|e| e.to_string())?;
    let sub = lcm
        .subscribe("LOOKAROUND_DEMO_PROBE")
        .map_err(|e| e.to_string())?;
    for _ in 0..3 {
        lcm.publish("LOOKAROUND_DEMO_PROBE", b"probe")
            .map_err(|e| e.to_string())?;
        if sub.recv_timeout(Duration::from_millis(200)).is_ok() {
            return Ok(());
        }
    }
    Err("a probe sent to the group did not come back within 0.6 s".into())
}

/// The LCM instances of the simulator and the daemon, and what to tell the user.
fn open_carrier(carrier: Carrier, url: &str) -> Result<(Arc<Lcm>, Arc<Lcm>, String), GymError> {
    let udpm = || -> Result<(Arc<Lcm>, Arc<Lcm>, String), GymError> {
        // Two instances, two sockets: the halves talk over the network stack as two processes would.
        let sim = Arc::new(Lcm::new(url).map_err(lcm_error)?);
        let daemon = Arc::new(Lcm::new(url).map_err(lcm_error)?);
        Ok((
            sim,
            daemon,
            format!(
                "LCM over loopback multicast ({url}); watch it with `tools/lcm-spy --lcm-url='{}'`",
                url.split('&').next().unwrap_or(url)
            ),
        ))
    };
    let memq = |why: &str| -> Result<(Arc<Lcm>, Arc<Lcm>, String), GymError> {
        let lcm = Arc::new(Lcm::new("memq://").map_err(lcm_error)?);
        Ok((
            Arc::clone(&lcm),
            lcm,
            format!("the in-process memq:// carrier{why}"),
        ))
    };
    match carrier {
        Carrier::Udpm => {
            multicast_works(url).map_err(|e| {
                GymError::Carrier(format!(
                    "multicast on loopback does not work: {e}. As root: `ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo`, or use --carrier memq"
                ))
            })?;
            udpm()
        }
        Carrier::Memq => memq(""),
        Carrier::Auto => match multicast_works(url) {
            Ok(()) => udpm(),
            Err(e) => memq(&format!(
                " (multicast on loopback does not work here: {e}; `ip route add 224.0.0.0/4 dev lo` as root enables it)"
            )),
        },
    }
}

/// The configuration sections the demo reads: every daemon section and `[sim]`.
#[derive(Debug, Clone, Default)]
pub struct DemoSections {
    /// `[ports]`: both halves bind the same channels.
    pub ports: PortsConfig,
    /// `[sync]`.
    pub sync: SyncConfig,
    /// `[map]`.
    pub map: MapConfig,
    /// `[daemon]`.
    pub daemon: DaemonConfig,
    /// `[sim]` (its `scene_seed` is the scene explored).
    pub sim: SimConfig,
    /// `[queue]`: record keyframes as `lookaround run` does; `None`, no recording.
    pub queue: Option<QueueConfig>,
    /// The LCM URL of the multicast carrier (`None`: [`DEMO_URL`]); a `udpm://` URL, for watching the demo
    /// from another tool on a group and port of one's choosing.
    pub url: Option<String>,
}

/// The simulated robot and the daemon in lockstep, talking over a real carrier.
#[derive(Debug)]
pub struct Demo {
    config: DemoSections,
    sim: Sim,
    sim_ports: SimPorts,
    driver: Driver,
    /// The daemon, as `lookaround run` runs it.
    pub daemon: Daemon,
    scene: Scene,
    /// What the carrier is, for people.
    pub carrier: String,
    truth_path: Vec<[f64; 2]>,
    /// The map frame (odometry) in the world, at the last observation.
    world_from_odom: nalgebra::Isometry3<f64>,
    /// Frames the daemon did not account for within 2 s.
    pub lost: u64,
    started: Instant,
    start_ns: i64,
    /// Ground truth of every step, when asked for ([`Demo::write_truth`]).
    truth: Option<TruthWriter>,
}

/// What [`Demo::finish`] leaves: the lines for people, and where the files went.
#[derive(Debug)]
pub struct DemoEnd {
    /// The frame queue's final word, when recording (for the log).
    pub recording: Option<String>,
    /// The summary for people, one line each (stdout).
    pub lines: Vec<String>,
}

impl Demo {
    /// Starts the simulator on `config.sim.scene_seed`, opens the carrier and both halves' ports, and
    /// creates `out_dir`.
    pub fn new(config: DemoSections, carrier: Carrier, out_dir: &Path) -> Result<Self, GymError> {
        let sim = Sim::new(config.sim.clone()).map_err(GymError::SimStart)?;
        let url = config.url.clone().unwrap_or_else(|| DEMO_URL.to_owned());
        let (sim_lcm, daemon_lcm, carrier) = open_carrier(carrier, &url)?;
        let sim_ports =
            SimPorts::open(&mut Ports::with_lcm(sim_lcm), &config.ports).map_err(DaemonError::Port)?;
        let mut daemon_ports = Ports::with_lcm(daemon_lcm);
        let mut inputs = Inputs::open(
            &mut daemon_ports,
            &config.ports,
            config.map.clone(),
            config.sync.clone(),
        )?;
        if let Some(queue) = config.queue.clone() {
            inputs.record(queue)?;
        }
        let daemon = Daemon::new(&mut daemon_ports, &config.ports, inputs, &config.daemon)?;
        std::fs::create_dir_all(out_dir).map_err(GymError::io(format!(
            "cannot create --out-dir {}",
            out_dir.display()
        )))?;
        let scene = sim.scene().clone();
        let pose = sim.robot().pose();
        Ok(Self {
            truth_path: vec![[pose.x_m, pose.y_m]],
            world_from_odom: nalgebra::Isometry3::identity(),
            config,
            sim,
            sim_ports,
            driver: Driver::new(Walk::Goals, 0),
            daemon,
            scene,
            carrier,
            lost: 0,
            started: Instant::now(),
            start_ns: wall_ns(),
            truth: None,
        })
    }

    /// Writes the simulator's ground truth of every following step into `dir`, as `lookaround sim
    /// --truth-dir` does (`scene.json`, `truth.jsonl`, instance-id images).
    pub fn write_truth(&mut self, dir: &Path) -> Result<(), GymError> {
        self.truth = Some(TruthWriter::create(dir, &self.scene)?);
        Ok(())
    }

    /// The lines that open the demo, for people.
    pub fn header(&self, steps: u64) -> [String; 2] {
        let targets = self
            .scene
            .objects
            .iter()
            .filter(|o| matches!(o.kind, ObjectKind::Target(_)))
            .count();
        let cam = &self.config.sim.camera;
        [
            format!(
                "demo: test scene {} ({} rooms, {} target objects), camera {}x{}, policy {}, {} steps",
                self.config.sim.scene_seed,
                self.scene.rooms.len(),
                targets,
                cam.width,
                cam.height,
                self.config.daemon.policy.name(),
                steps
            ),
            format!("demo: simulator and daemon talk over {}", self.carrier),
        ]
    }

    /// Step `step` (from 0): the simulator acts and publishes, then the daemon takes the frame — it waits
    /// until the frame is accounted for (fused, rejected or dropped; lost after 2 s) — and the simulator
    /// takes a new goal at once.
    pub fn step(&mut self, step: u64) -> Result<(), GymError> {
        let obs = simulated::step_and_publish(
            &mut self.sim,
            &mut self.driver,
            &mut self.sim_ports,
            step,
            self.start_ns,
        )
        .map_err(DaemonError::Port)?;
        if let Some(truth) = &mut self.truth {
            truth.write(&obs, step as i64, self.start_ns + obs.stamp_ns as i64)?;
        }
        self.truth_path.push([obs.pose.x_m, obs.pose.y_m]);
        self.world_from_odom = obs.world_from_base * obs.odom_from_base.inverse();
        let daemon = &mut self.daemon;
        let replans_before = daemon.nav.counters.replans;
        let deadline = Instant::now() + Duration::from_secs(2);
        while daemon.frames_accounted() < step + 1 - self.lost {
            if Instant::now() >= deadline {
                self.lost += 1;
                break;
            }
            daemon.turn(Duration::from_millis(5))?;
        }
        if daemon.nav.counters.replans > replans_before {
            // Give the new GOAL the moment it needs to cross the carrier.
            if let Some(goal) = self
                .sim_ports
                .goal
                .recv(Duration::from_millis(200))
                .map_err(DaemonError::Port)?
            {
                self.driver.set_goal(&goal);
            }
        }
        Ok(())
    }

    /// One progress line after `done` of `steps` steps.
    pub fn progress(&self, done: u64, steps: u64) -> String {
        let d = &self.daemon;
        format!(
            "  step {:>4}/{}  explored {:>6.1} m²  objects {:>3}  replans {:>3}  fuse p50 {:.1} ms",
            done,
            steps,
            d.inputs.map.explored_m2(),
            d.inputs.map.stats().objects,
            d.nav.counters.replans,
            percentile(&d.inputs.fuse_ns, 50.0) as f64 / 1e6
        )
    }

    /// After `steps` steps: closes the recording, writes `out_dir`/snapshot/, demo.png and summary.json,
    /// and returns the summary for people.
    pub fn finish(mut self, steps: u64, out_dir: &Path) -> Result<DemoEnd, GymError> {
        let elapsed = self.started.elapsed().as_secs_f64();
        if let Some(truth) = &mut self.truth {
            truth.flush()?;
        }
        let daemon = &mut self.daemon;
        daemon.turn(Duration::ZERO)?;
        let recording = daemon.inputs.finish_recording();
        let daemon = &self.daemon;
        let queue = daemon.inputs.recorder.as_ref().map(|r| {
            let (q, last_error) = r.stats();
            json!({
                "dir": out_dir.join("queue"),
                "keyframes": r.keyframes,
                "keyframes_dropped_busy": r.dropped_busy,
                "map_snapshots": r.snapshots,
                "messages_written": q.messages_written,
                "message_bytes": q.message_bytes,
                "bytes_written": q.bytes_written,
                "bytes_on_disk": q.queue_bytes,
                "last_error": last_error,
            })
        });

        let map = &daemon.inputs.map;
        let objects = map.objects();
        let placements = truth::place_objects(
            &self.scene,
            &objects,
            &map.object_voxels(),
            map.config().voxel_size_m,
            &self.world_from_odom,
        );
        let labels = PseudoLabels::check(&self.scene, &objects, &placements);
        let (found, present, stray) = (
            labels.targets_found,
            labels.targets_present,
            labels.objects_wrong(),
        );
        let kind = map.config().score_kind;
        let torn = objects.iter().filter(|o| o.scores.count > 1.0).count();
        let status = daemon.status();
        let ms = |q: &VecDeque<u64>, p: f64| percentile(q, p) as f64 / 1e6;
        let latency = |name: &str| {
            status
                .stages
                .iter()
                .find(|s| s.name == name)
                .map_or((0.0, 0.0), |s| (s.p50_ns as f64 / 1e6, s.p99_ns as f64 / 1e6))
        };
        let (replan50, replan99) = latency("replan");
        let drops: Vec<String> = status
            .counters
            .iter()
            .filter(|c| c.name.starts_with("dropped_") || c.name.starts_with("rejected_"))
            .filter(|c| c.value > 0)
            .map(|c| format!("{} {}", c.name, c.value))
            .collect();

        let snapshot_dir = out_dir.join("snapshot");
        map.snapshot()
            .write_to_dir(&snapshot_dir)
            .map_err(|source| GymError::Map {
                what: format!("cannot write the snapshot to {}", snapshot_dir.display()),
                source,
            })?;
        let png = out_dir.join("demo.png");
        picture(&self.scene, daemon, &self.truth_path, &objects)
            .save(&png)
            .map_err(|source| GymError::Picture {
                what: format!("cannot write {}", png.display()),
                source,
            })?;

        let nav = &daemon.nav.counters;
        let (inputs, lost) = (&daemon.inputs, self.lost);
        let summary = json!({
            "scene_seed": self.config.sim.scene_seed,
            "policy": self.config.daemon.policy.name(),
            "carrier": if self.carrier.starts_with("LCM") { "udpm" } else { "memq" },
            "steps": steps,
            "seconds": elapsed,
            "frames_fused": inputs.counters.frames_fused,
            "frames_lost": lost,
            "explored_m2": map.explored_m2(),
            "objects_in_map": objects.len(),
            "targets_present": present,
            "targets_found": found,
            "objects_on_no_target": stray,
            "objects_with_several_classes": torn,
            "total_disagreement": map.total_disagreement(),
            "score_kind": format!("{kind:?}").to_lowercase(),
            "replans": nav.replans,
            "replans_failed": nav.replans_failed,
            "goals_reached": nav.goals_reached,
            "goals": daemon.nav.goals.iter().map(|g| [g.goal.x_m, g.goal.y_m]).collect::<Vec<_>>(),
            "fuse_ms": {"p50": ms(&inputs.fuse_ns, 50.0), "p99": ms(&inputs.fuse_ns, 99.0)},
            "arrival_to_fused_ms": {"p50": ms(&inputs.arrival_to_fused_ns, 50.0), "p99": ms(&inputs.arrival_to_fused_ns, 99.0)},
            "replan_ms": {"p50": replan50, "p99": replan99},
            "health": status.health_detail,
            "queue": queue,
        });
        let summary_path = out_dir.join("summary.json");
        let text = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
        std::fs::write(&summary_path, text)
            .map_err(GymError::io(format!("cannot write {}", summary_path.display())))?;

        let mut lines = vec![
            format!(
                "demo: done in {elapsed:.1} s ({:.1} steps/s)",
                steps as f64 / elapsed.max(1e-9)
            ),
            format!("  explored       {:.1} m²", map.explored_m2()),
            format!(
                "  objects        {found} of {present} target objects found; {} objects in the map, {stray} on no object of their class",
                objects.len()
            ),
            format!(
                "  disagreement   total {:.2} ({kind:?}); {torn} objects were given more than one class",
                map.total_disagreement()
            ),
            format!(
                "  replans        {} ({} failed), {} goals reached",
                nav.replans, nav.replans_failed, nav.goals_reached
            ),
            format!(
                "  latency        fuse p50 {:.1} / p99 {:.1} ms; frame arrival to map updated p50 {:.1} / p99 {:.1} ms; replan p50 {replan50:.1} / p99 {replan99:.1} ms",
                ms(&inputs.fuse_ns, 50.0),
                ms(&inputs.fuse_ns, 99.0),
                ms(&inputs.arrival_to_fused_ns, 50.0),
                ms(&inputs.arrival_to_fused_ns, 99.0),
            ),
        ];
        if drops.is_empty() && lost == 0 {
            lines.push("  drops          none".into());
        } else {
            lines.push(format!(
                "  drops          {} lost in transit; {}",
                lost,
                drops.join(", ")
            ));
        }
        if let Some(e) = &nav.last_replan_error {
            lines.push(format!("  last replan error: {e}"));
        }
        if let Some(q) = &queue {
            lines.push(format!(
                "  frame queue    {} keyframes ({} dropped while the writer was busy), {:.1} MB in {}",
                q["keyframes"],
                q["keyframes_dropped_busy"],
                q["bytes_on_disk"].as_f64().unwrap_or(0.0) / 1e6,
                out_dir.join("queue").display()
            ));
        }
        lines.push(format!("  picture        {}", png.display()));
        lines.push(format!(
            "  snapshot       {}/ (objects.json, disagreement.npy, explored.npy and PNGs)",
            snapshot_dir.display()
        ));
        lines.push(format!("  summary        {}", summary_path.display()));
        Ok(DemoEnd { recording, lines })
    }
}

fn lcm_error(e: lookaround_lcm::LcmError) -> GymError {
    GymError::Carrier(e.to_string())
}

/// The scene from above with H, the robot's path, the goals and the objects the map found.
fn picture(
    scene: &Scene,
    daemon: &Daemon,
    truth_path: &[[f64; 2]],
    objects: &[lookaround_map::ObjectSummary],
) -> lookaround_picture::Canvas {
    // About 900 pixels across whatever the size of the home.
    let width_m = (scene.bounds_m[2] - scene.bounds_m[0]).max(1.0);
    let mut view = PlanView::new(scene, (900.0 / width_m).clamp(30.0, 120.0));
    // H: every window cell with disagreement, as a translucent red over the plan.
    let maps = daemon.inputs.map.topdown();
    let plan_rows = view.canvas.height - PlanView::LEGEND_PX;
    for y in 0..plan_rows {
        for x in 0..view.canvas.width {
            let [wx, wy] = view.to_world(x as f64 + 0.5, y as f64 + 0.5);
            let c = ((wx - maps.window_min_xy_m[0]) / maps.cell_m).floor();
            let r = ((wy - maps.window_min_xy_m[1]) / maps.cell_m).floor();
            if c >= 0.0 && r >= 0.0 && (c as usize) < maps.k && (r as usize) < maps.k {
                // H is a sum of scores: one maximally uncertain object is full strength.
                let h = maps.disagreement[r as usize * maps.k + c as usize] / maps.score_max as f32;
                if h > 0.0 {
                    view.canvas
                        .blend(x as i64, y as i64, [255, 0, 0], 0.25 + 0.6 * h.min(1.0));
                }
            }
        }
    }
    view.polyline(truth_path, [0, 0, 0]);
    for g in &daemon.nav.goals {
        let (x, y) = view.to_px([g.goal.x_m, g.goal.y_m]);
        for d in -5..=5 {
            let d = f64::from(d);
            view.canvas.put((x + d) as i64, (y + d) as i64, [0, 90, 255]);
            view.canvas.put((x + d) as i64, (y - d) as i64, [0, 90, 255]);
        }
    }
    for o in objects {
        let colour = CLASS_COLOURS.get(o.class).copied().unwrap_or([0, 0, 0]);
        let (x0, y0) = view.to_px([o.bbox_min_m[0], o.bbox_max_m[1]]);
        let (x1, y1) = view.to_px([o.bbox_max_m[0], o.bbox_min_m[1]]);
        view.canvas
            .rect(x0 as i64, y0 as i64, x1 as i64, y1 as i64, colour);
        view.canvas
            .rect(x0 as i64 - 1, y0 as i64 - 1, x1 as i64 + 1, y1 as i64 + 1, colour);
    }
    view.class_legend();
    view.caption(&format!(
        "scene {}  black: path  blue x: goals  boxes: objects found  red: disagreement H",
        scene.seed
    ));
    view.canvas
}
