//! `lookaround demo`: the embedded default. The simulated robot and the daemon in one process, talking
//! over LCM on loopback (or the in-process `memq://` carrier where multicast does not work), exploring
//! one test scene; at the end a summary, a picture from above and the map snapshot.
//!
//! The two halves run in lockstep — the simulator publishes a step, the daemon fuses it and perhaps
//! replans, the simulator takes the goal — so a run is reproducible and no frame is lost to scheduling.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use lookaround_lcm::Lcm;
use lookaround_ports::Ports;
use lookaround_sim::picture::{CLASS_COLOURS, PlanView};
use lookaround_sim::{ObjectKind, Scene, SceneSplit, Sim};
use serde_json::json;

use crate::config::Config;
use crate::daemon::{Daemon, PolicyKind};
use crate::pipeline::percentile;
use crate::sim::{Driver, SimPorts, Walk};

/// The demo's own multicast group and port (not LCM's default, so it never mixes with a robot's traffic),
/// TTL 0 (never leaves the host) and a receive buffer for whole frames.
pub const DEMO_URL: &str = "udpm://239.255.76.67:7671?ttl=0&recv_buf_size=16777216";

/// Arguments of `lookaround demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file; defaults if absent (`[lcm] url` is replaced by the demo's loopback URL).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Steps (actions) to explore for.
    #[arg(long, default_value_t = 300)]
    pub steps: u64,
    /// Policy, overriding `[daemon] policy`.
    #[arg(long)]
    pub policy: Option<PolicyKind>,
    /// Which test scene (index into the test split), unless --scene-seed is given.
    #[arg(long, default_value_t = 0)]
    pub test_scene: u64,
    /// Scene seed, overriding --test-scene.
    #[arg(long)]
    pub scene_seed: Option<u64>,
    /// Directory for demo.png, summary.json and snapshot/.
    #[arg(long, default_value = "demo-out")]
    pub out_dir: PathBuf,
    /// How simulator and daemon talk: `auto` (LCM on loopback if multicast works, else memq), `udpm`
    /// or `memq`.
    #[arg(long, default_value = "auto")]
    pub carrier: Carrier,
    /// Keep keyframes in the frame queue under OUT_DIR/queue (MCAP), as `lookaround run` does with `[queue]`.
    #[arg(long)]
    pub record: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Carrier {
    Auto,
    Udpm,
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
fn open_carrier(carrier: Carrier) -> anyhow::Result<(Arc<Lcm>, Arc<Lcm>, String)> {
    let udpm = || -> anyhow::Result<(Arc<Lcm>, Arc<Lcm>, String)> {
        // Two instances, two sockets: the halves talk over the network stack as two processes would.
        let sim = Arc::new(Lcm::new(DEMO_URL)?);
        let daemon = Arc::new(Lcm::new(DEMO_URL)?);
        Ok((
            sim,
            daemon,
            format!("LCM over loopback multicast ({DEMO_URL}); watch it with `lcm-spy`"),
        ))
    };
    let memq = |why: &str| -> anyhow::Result<(Arc<Lcm>, Arc<Lcm>, String)> {
        let lcm = Arc::new(Lcm::new("memq://")?);
        Ok((
            Arc::clone(&lcm),
            lcm,
            format!("the in-process memq:// carrier{why}"),
        ))
    };
    match carrier {
        Carrier::Udpm => {
            multicast_works(DEMO_URL).map_err(|e| {
                anyhow::anyhow!(
                    "multicast on loopback does not work: {e}. As root: `ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo`, or use --carrier memq"
                )
            })?;
            udpm()
        }
        Carrier::Memq => memq(""),
        Carrier::Auto => match multicast_works(DEMO_URL) {
            Ok(()) => udpm(),
            Err(e) => memq(&format!(
                " (multicast on loopback does not work here: {e}; `ip route add 224.0.0.0/4 dev lo` as root enables it)"
            )),
        },
    }
}

/// Scene target objects with a map object of the same class on them, and map objects on no target of
/// their class.
fn found_objects(scene: &Scene, objects: &[lookaround_map::ObjectSummary]) -> (usize, usize, usize) {
    let targets: Vec<_> = scene
        .objects
        .iter()
        .filter_map(|o| match o.kind {
            ObjectKind::Target(c) => Some((c.id(), o.bounds().aabb())),
            ObjectKind::Distractor(_) => None,
        })
        .collect();
    let on = |aabb: &[f64; 4], c: &[f64; 3]| {
        let m = 0.25;
        c[0] >= aabb[0] - m && c[0] <= aabb[2] + m && c[1] >= aabb[1] - m && c[1] <= aabb[3] + m
    };
    let found = targets
        .iter()
        .filter(|(class, aabb)| {
            objects
                .iter()
                .any(|o| o.class == *class && on(aabb, &o.centroid_m))
        })
        .count();
    let stray = objects
        .iter()
        .filter(|o| {
            !targets
                .iter()
                .any(|(class, aabb)| o.class == *class && on(aabb, &o.centroid_m))
        })
        .count();
    (found, targets.len(), stray)
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(policy) = args.policy {
        config.daemon.policy = policy;
    }
    config.sim.scene_seed = match args.scene_seed {
        Some(seed) => seed,
        None => SceneSplit::Test.seed(args.test_scene)?,
    };
    if args.record {
        let queue = config.queue.take().unwrap_or_default();
        config.queue = Some(lookaround_queue::QueueConfig {
            dir: args.out_dir.join("queue"),
            ..queue
        });
    }
    let mut sim = Sim::new(config.sim.clone()).context("cannot start the simulator")?;
    let (sim_lcm, daemon_lcm, carrier) = open_carrier(args.carrier)?;
    let mut sim_ports = SimPorts::open(&mut Ports::with_lcm(sim_lcm), &config)?;
    let mut daemon = Daemon::new(&mut Ports::with_lcm(daemon_lcm), &config)?;
    let mut driver = Driver::new(Walk::Goals, 0);
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("cannot create --out-dir {}", args.out_dir.display()))?;

    let scene = sim.scene().clone();
    let targets = scene
        .objects
        .iter()
        .filter(|o| matches!(o.kind, ObjectKind::Target(_)))
        .count();
    let cam = &config.sim.camera;
    println!(
        "demo: test scene {} ({} rooms, {} target objects), camera {}x{}, policy {}, {} steps",
        config.sim.scene_seed,
        scene.rooms.len(),
        targets,
        cam.width,
        cam.height,
        config.daemon.policy.name(),
        args.steps
    );
    println!("demo: simulator and daemon talk over {carrier}");

    let started = Instant::now();
    let start_ns = crate::daemon::wall_ns();
    let mut truth_path = vec![[sim.robot().pose().x_m, sim.robot().pose().y_m]];
    let mut lost = 0u64;
    let every = (args.steps / 10).max(1);
    for step in 0..args.steps {
        let obs = crate::sim::step_and_publish(&mut sim, &mut driver, &mut sim_ports, step, start_ns)?;
        truth_path.push([obs.pose.x_m, obs.pose.y_m]);

        // The daemon takes the step: wait until the frame is accounted for (fused, rejected or dropped).
        let replans_before = daemon.nav.counters.replans;
        let deadline = Instant::now() + Duration::from_secs(2);
        while daemon.frames_accounted() < step + 1 - lost {
            if Instant::now() >= deadline {
                lost += 1;
                break;
            }
            daemon.turn(Duration::from_millis(5))?;
        }
        if daemon.nav.counters.replans > replans_before {
            // Give the new GOAL the moment it needs to cross the carrier.
            if let Some(goal) = sim_ports.goal.recv(Duration::from_millis(200))? {
                driver.set_goal(&goal);
            }
        }
        if (step + 1) % every == 0 || step + 1 == args.steps {
            println!(
                "  step {:>4}/{}  explored {:>6.1} m²  objects {:>3}  replans {:>3}  fuse p50 {:.1} ms",
                step + 1,
                args.steps,
                daemon.inputs.map.explored_m2(),
                daemon.inputs.map.stats().objects,
                daemon.nav.counters.replans,
                percentile(&daemon.inputs.fuse_ns, 50.0) as f64 / 1e6
            );
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    daemon.turn(Duration::ZERO)?;
    if let Some(line) = daemon.inputs.finish_recording() {
        eprintln!("demo: {line}");
    }
    let queue = daemon.inputs.recorder.as_ref().map(|r| {
        let (q, last_error) = r.stats();
        json!({
            "dir": args.out_dir.join("queue"),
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

    let objects = daemon.inputs.map.objects();
    let (found, present, stray) = found_objects(&scene, &objects);
    let kind = daemon.inputs.map.config().score_kind;
    let torn = objects.iter().filter(|o| o.scores.count > 1.0).count();
    let status = daemon.status();
    let ms = |q: &std::collections::VecDeque<u64>, p: f64| percentile(q, p) as f64 / 1e6;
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

    let snapshot_dir = args.out_dir.join("snapshot");
    daemon
        .inputs
        .map
        .snapshot()
        .write_to_dir(&snapshot_dir)
        .with_context(|| format!("cannot write the snapshot to {}", snapshot_dir.display()))?;
    let png = args.out_dir.join("demo.png");
    picture(&scene, &daemon, &truth_path, &objects).save(&png)?;

    let summary = json!({
        "scene_seed": config.sim.scene_seed,
        "policy": config.daemon.policy.name(),
        "carrier": if carrier.starts_with("LCM") { "udpm" } else { "memq" },
        "steps": args.steps,
        "seconds": elapsed,
        "frames_fused": daemon.inputs.counters.frames_fused,
        "frames_lost": lost,
        "explored_m2": daemon.inputs.map.explored_m2(),
        "objects_in_map": objects.len(),
        "targets_present": present,
        "targets_found": found,
        "objects_on_no_target": stray,
        "objects_with_several_classes": torn,
        "total_disagreement": daemon.inputs.map.total_disagreement(),
        "score_kind": format!("{kind:?}").to_lowercase(),
        "replans": daemon.nav.counters.replans,
        "replans_failed": daemon.nav.counters.replans_failed,
        "goals_reached": daemon.nav.counters.goals_reached,
        "goals": daemon.nav.goals.iter().map(|g| [g.goal.x_m, g.goal.y_m]).collect::<Vec<_>>(),
        "fuse_ms": {"p50": ms(&daemon.inputs.fuse_ns, 50.0), "p99": ms(&daemon.inputs.fuse_ns, 99.0)},
        "arrival_to_fused_ms": {"p50": ms(&daemon.inputs.arrival_to_fused_ns, 50.0), "p99": ms(&daemon.inputs.arrival_to_fused_ns, 99.0)},
        "replan_ms": {"p50": replan50, "p99": replan99},
        "health": status.health_detail,
        "queue": queue,
    });
    let summary_path = args.out_dir.join("summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", summary_path.display()))?;

    println!(
        "demo: done in {elapsed:.1} s ({:.1} steps/s)",
        args.steps as f64 / elapsed.max(1e-9)
    );
    println!("  explored       {:.1} m²", daemon.inputs.map.explored_m2());
    println!(
        "  objects        {found} of {present} target objects found; {} objects in the map, {stray} on no object of their class",
        objects.len()
    );
    println!(
        "  disagreement   total {:.2} ({kind:?}); {torn} objects were given more than one class",
        daemon.inputs.map.total_disagreement()
    );
    println!(
        "  replans        {} ({} failed), {} goals reached",
        daemon.nav.counters.replans, daemon.nav.counters.replans_failed, daemon.nav.counters.goals_reached
    );
    println!(
        "  latency        fuse p50 {:.1} / p99 {:.1} ms; frame arrival to map updated p50 {:.1} / p99 {:.1} ms; replan p50 {replan50:.1} / p99 {replan99:.1} ms",
        ms(&daemon.inputs.fuse_ns, 50.0),
        ms(&daemon.inputs.fuse_ns, 99.0),
        ms(&daemon.inputs.arrival_to_fused_ns, 50.0),
        ms(&daemon.inputs.arrival_to_fused_ns, 99.0),
    );
    if drops.is_empty() && lost == 0 {
        println!("  drops          none");
    } else {
        println!("  drops          {} lost in transit; {}", lost, drops.join(", "));
    }
    if let Some(e) = &daemon.nav.counters.last_replan_error {
        println!("  last replan error: {e}");
    }
    if let Some(q) = &queue {
        println!(
            "  frame queue    {} keyframes ({} dropped while the writer was busy), {:.1} MB in {}",
            q["keyframes"],
            q["keyframes_dropped_busy"],
            q["bytes_on_disk"].as_f64().unwrap_or(0.0) / 1e6,
            args.out_dir.join("queue").display()
        );
    }
    println!("  picture        {}", png.display());
    println!(
        "  snapshot       {}/ (objects.json, disagreement.npy, explored.npy and PNGs)",
        snapshot_dir.display()
    );
    println!("  summary        {}", summary_path.display());
    Ok(())
}

/// The scene from above with H, the robot's path, the goals and the objects the map found.
fn picture(
    scene: &Scene,
    daemon: &Daemon,
    truth_path: &[[f64; 2]],
    objects: &[lookaround_map::ObjectSummary],
) -> lookaround_sim::picture::Canvas {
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
                let h = maps.disagreement[r as usize * maps.k + c as usize];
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
