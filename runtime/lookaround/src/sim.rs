//! `lookaround sim`: the simulated robot as drivers would run it — it publishes RGB-D, odometry and
//! detections on their ports and follows the goals the daemon sends.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use lcm_types::lookaround::{Detection, Detections, Goal, MaskRle, Odometry, RgbdFrame};
use lookaround_daemon::pose::{odometry_message, pose_from_isometry};
use lookaround_ports::{InputPort, OutputPort, Ports};
use lookaround_sim::{Action, Observation, PathFollower, Sim};
use rand::{RngExt as _, SeedableRng as _};

use crate::config::Config;

/// Arguments of `lookaround sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (`[lcm]`, `[ports]` and `[sim]` are used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// LCM URL, overriding `[lcm] url` (e.g. `file:///tmp/sim.lcmlog?mode=w` to record a log).
    #[arg(long)]
    pub url: Option<String>,
    /// Scene seed, overriding `[sim] scene_seed`.
    #[arg(long)]
    pub scene_seed: Option<u64>,
    /// Number of steps (actions) to run.
    #[arg(long, default_value_t = 300)]
    pub steps: u64,
    /// How the robot moves: `goals` (follow GOAL messages; turn in place while there is none), `random`
    /// (a random walk), or `spin` (turn in place).
    #[arg(long, default_value = "goals")]
    pub walk: Walk,
    /// Steps per second of wall time; 0 runs as fast as it can.
    #[arg(long, default_value_t = 5.0)]
    pub rate_hz: f64,
    /// Seed of the random walk.
    #[arg(long, default_value_t = 0)]
    pub walk_seed: u64,
    /// Write ground truth for evaluation here: `scene.json`, `truth.jsonl` (per frame: pose and every
    /// object in view with class, visible and unoccluded pixels, truncation, distance, visible box) and
    /// `instance_ids_NNNNNN.npy` (uint16 instance id per pixel, 0 = walls and floor).
    #[arg(long)]
    pub truth_dir: Option<PathBuf>,
}

/// Ground truth written beside a run, for evaluating detectors and maps against the scene.
struct TruthWriter {
    dir: PathBuf,
    lines: std::io::BufWriter<std::fs::File>,
}

impl TruthWriter {
    fn create(dir: &std::path::Path, scene: &lookaround_sim::Scene) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create --truth-dir {}", dir.display()))?;
        scene.save(&dir.join("scene.json"))?;
        let path = dir.join("truth.jsonl");
        let file =
            std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            lines: std::io::BufWriter::new(file),
        })
    }

    fn write(&mut self, obs: &Observation, sequence: i64, stamp_ns: i64) -> anyhow::Result<()> {
        use std::io::Write as _;
        let instances: Vec<_> = obs
            .truth
            .iter()
            .map(|t| {
                serde_json::json!({
                    "instance_id": t.instance_id,
                    "kind": t.kind.name(),
                    "class": t.kind.class().map(lookaround_sim::ObjectClass::name),
                    "class_id": t.kind.class().map(lookaround_sim::ObjectClass::id),
                    "visible_px": t.visible_px,
                    "amodal_px": t.amodal_px,
                    "truncation": t.truncation,
                    "distance_m": t.distance_m,
                    "visible_box": t.visible_box,
                })
            })
            .collect();
        let ids = format!("instance_ids_{sequence:06}.npy");
        let line = serde_json::json!({
            "sequence": sequence,
            "stamp_ns": stamp_ns,
            "world_pose": [obs.pose.x_m, obs.pose.y_m, obs.pose.yaw_rad],
            "instance_ids": ids,
            "instances": instances,
        });
        writeln!(self.lines, "{line}").context("cannot write truth.jsonl")?;
        let (w, h) = (obs.frame.width() as usize, obs.frame.height() as usize);
        lookaround_map::write_npy_u16(&self.dir.join(&ids), &obs.frame.instance_id, [h, w])?;
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Walk {
    Goals,
    Random,
    Spin,
}

/// The simulator's ports.
#[derive(Debug)]
pub struct SimPorts {
    pub rgbd: OutputPort<RgbdFrame>,
    pub odometry: OutputPort<Odometry>,
    pub detections: OutputPort<Detections>,
    pub goal: InputPort<Goal>,
}

impl SimPorts {
    pub fn open(ports: &mut Ports, config: &Config) -> anyhow::Result<Self> {
        let p = &config.ports;
        Ok(Self {
            rgbd: ports.output("/sim/rgbd:o", &p.rgbd)?,
            odometry: ports.output("/sim/odometry:o", &p.odometry)?,
            detections: ports.output("/sim/detections:o", &p.detections)?,
            goal: ports.input("/sim/goal:i", &p.goal)?,
        })
    }
}

/// What the simulated robot does between observations: follows the latest goal's path, or walks.
#[derive(Debug)]
pub struct Driver {
    walk: Walk,
    follower: Option<PathFollower>,
    rng: rand::rngs::StdRng,
    reach_m: f64,
    /// GOAL messages taken.
    pub goals_received: u64,
    /// GOAL messages whose path could not be followed.
    pub goals_rejected: u64,
}

impl Driver {
    pub fn new(walk: Walk, seed: u64) -> Self {
        Self {
            walk,
            follower: None,
            rng: rand::rngs::StdRng::seed_from_u64(seed),
            reach_m: 0.2,
            goals_received: 0,
            goals_rejected: 0,
        }
    }

    /// Takes a new goal: its path replaces the one being followed.
    pub fn set_goal(&mut self, goal: &Goal) {
        self.goals_received += 1;
        let mut waypoints: Vec<[f64; 2]> = goal.path_xy_m.clone();
        if waypoints.is_empty() {
            waypoints.push([goal.x_m, goal.y_m]);
        }
        match PathFollower::new(waypoints, self.reach_m) {
            Ok(f) => self.follower = Some(f),
            Err(_) => {
                self.goals_rejected += 1;
                self.follower = None;
            }
        }
    }

    /// The next action and whether the current path is done.
    pub fn next_action(&mut self, sim: &Sim) -> Action {
        match self.walk {
            Walk::Spin => Action::TurnLeft,
            Walk::Random => match self.rng.random_range(0..10) {
                0..=5 => Action::MoveForward,
                6 | 7 => Action::TurnLeft,
                _ => Action::TurnRight,
            },
            Walk::Goals => match &mut self.follower {
                // Goals are in the odometry frame, so the robot follows them by its odometry, as a real one does.
                Some(f) if !f.is_done() => f.next_action(&sim.robot().odom(), sim.robot().config()),
                // No goal yet, or the last one reached: look around in place until the next one.
                _ => Action::TurnLeft,
            },
        }
    }
}

/// Publishes one observation: odometry first (at the frame's time, so the frame's pose is known when it
/// arrives), then the frame, then its detections.
pub fn publish(ports: &mut SimPorts, obs: &Observation, sequence: i64, stamp_ns: i64) -> anyhow::Result<()> {
    ports.odometry.send(&odometry(obs, stamp_ns))?;
    ports.rgbd.send(&rgbd_frame(obs, sequence, stamp_ns))?;
    ports.detections.send(&detections(obs, sequence, stamp_ns))?;
    Ok(())
}

/// The observation's odometry as a driver publishes it (the odometry frame is the map frame).
pub fn odometry(obs: &Observation, stamp_ns: i64) -> Odometry {
    odometry_message(stamp_ns, &obs.odom_from_base)
}

/// The observation's colour and depth as a RealSense driver publishes them.
pub fn rgbd_frame(obs: &Observation, sequence: i64, stamp_ns: i64) -> RgbdFrame {
    let f = &obs.frame;
    let k = intrinsics(obs);
    let depth_z16: Vec<u8> = f.depth_z16.iter().flat_map(|d| d.to_le_bytes()).collect();
    RgbdFrame {
        stamp_ns,
        sequence,
        frame_id: "camera_color_optical_frame".into(),
        width: k.width as i32,
        height: k.height as i32,
        fx_px: k.fx,
        fy_px: k.fy,
        cx_px: k.cx,
        cy_px: k.cy,
        distortion_model: "none".into(),
        num_distortion: 0,
        distortion: Vec::new(),
        depth_scale_m: f.depth_scale_m,
        base_frame_id: "base_link".into(),
        base_from_camera: pose_from_isometry(&obs.base_from_camera),
        color_size: f.rgb8.len() as i32,
        color_rgb8: f.rgb8.clone(),
        depth_size: depth_z16.len() as i32,
        depth_z16,
    }
}

/// The synthetic detector's output as a detector node publishes it.
pub fn detections(obs: &Observation, sequence: i64, stamp_ns: i64) -> Detections {
    let k = intrinsics(obs);
    let detections: Vec<Detection> = obs
        .detections
        .iter()
        .map(|d| Detection {
            class_id: i16::from(d.class_id),
            score: d.score,
            num_scores: d.class_scores.len() as i16,
            class_scores: d.class_scores.to_vec(),
            box_xyxy_px: d.box_px,
            mask: MaskRle::from_mask(
                d.mask.u0 as i32,
                d.mask.v0 as i32,
                d.mask.width as i32,
                d.mask.height as i32,
                &d.mask.bits,
            )
            .unwrap_or_default(),
        })
        .collect();
    let class_names: Vec<String> = lookaround_sim::ObjectClass::ALL
        .iter()
        .map(|c| c.name().to_owned())
        .collect();
    Detections {
        stamp_ns,
        frame_sequence: sequence,
        width: k.width as i32,
        height: k.height as i32,
        detector_name: "lookaround-sim synthetic detector".into(),
        num_classes: class_names.len() as i16,
        class_names,
        num_detections: detections.len() as i32,
        detections,
    }
}

/// The frame's intrinsics; a frame always has them once rendered (an empty default frame has zeros).
fn intrinsics(obs: &Observation) -> lookaround_sim::Intrinsics {
    obs.frame.intrinsics.unwrap_or(lookaround_sim::Intrinsics {
        width: 0,
        height: 0,
        fx: 0.0,
        fy: 0.0,
        cx: 0.0,
        cy: 0.0,
    })
}

/// One step of the simulated robot: take the goals that arrived, act, observe, publish. The frame is
/// stamped `start_ns` plus simulated time.
pub fn step_and_publish(
    sim: &mut Sim,
    driver: &mut Driver,
    ports: &mut SimPorts,
    step: u64,
    start_ns: i64,
) -> anyhow::Result<Observation> {
    while let Some(goal) = ports.goal.recv(Duration::ZERO)? {
        driver.set_goal(&goal);
    }
    let action = driver.next_action(sim);
    sim.step(action);
    let obs = sim.observe();
    publish(ports, &obs, step as i64, start_ns + obs.stamp_ns as i64)?;
    Ok(obs)
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(url) = &args.url {
        config.lcm.url.clone_from(url);
    }
    if let Some(seed) = args.scene_seed {
        config.sim.scene_seed = seed;
    }
    let lcm = Arc::new(
        lookaround_lcm::Lcm::new(&config.lcm.url)
            .with_context(|| format!("cannot open LCM URL {:?}", config.lcm.url))?,
    );
    let mut ports = Ports::with_lcm(Arc::clone(&lcm));
    let mut sim_ports = SimPorts::open(&mut ports, &config)?;
    let mut sim = Sim::new(config.sim.clone()).context("cannot start the simulator")?;
    let mut driver = Driver::new(args.walk, args.walk_seed);
    let mut truth = args
        .truth_dir
        .as_deref()
        .map(|dir| TruthWriter::create(dir, sim.scene()))
        .transpose()?;
    let period = (args.rate_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / args.rate_hz));
    let start_ns = crate::daemon::wall_ns();
    let started = Instant::now();
    eprintln!(
        "sim: scene {} ({} objects), {} steps, walk {:?}, publishing on {}",
        config.sim.scene_seed,
        sim.scene().objects.len(),
        args.steps,
        args.walk,
        if config.lcm.url.is_empty() {
            "the default LCM URL"
        } else {
            &config.lcm.url
        }
    );
    for step in 0..args.steps {
        let obs = step_and_publish(&mut sim, &mut driver, &mut sim_ports, step, start_ns)?;
        if let Some(truth) = &mut truth {
            truth.write(&obs, step as i64, start_ns + obs.stamp_ns as i64)?;
        }
        if let Some(period) = period {
            let due = started + period.mul_f64((step + 1) as f64);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
    }
    if let Some(truth) = &mut truth {
        use std::io::Write as _;
        truth.lines.flush().context("cannot write truth.jsonl")?;
    }
    eprintln!(
        "sim: done, {} steps in {:.1} s, {} goals received ({} rejected)",
        args.steps,
        started.elapsed().as_secs_f64(),
        driver.goals_received,
        driver.goals_rejected
    );
    Ok(())
}
