//! Writes pictures of a simulated home: a labelled top-down plan and camera frames (RGB, depth,
//! detections overlaid).
//!
//! `cargo run -p lookaround_sim --example pictures -- --out DIR [--seed N] [--width W --height H]`
//! also writes the scene as `scene.json` (loadable with `Scene::load`).

use std::path::{Path, PathBuf};

use lookaround_picture::Canvas;
use lookaround_sim::picture::{CLASS_COLOURS, PlanView};
use lookaround_sim::{
    Action, CameraConfig, CameraPreset, ObjectClass, Observation, PathFollower, Scene, Sim, SimConfig,
};

fn top_down(scene: &Scene, trajectory: &[[f64; 2]], path: &Path) -> Result<(), String> {
    let mut view = PlanView::new(scene, 48.0);
    view.polyline(trajectory, [255, 0, 0]);
    let (sx, sy) = view.to_px([scene.start.x_m, scene.start.y_m]);
    let yaw = scene.start.yaw_rad;
    view.canvas.line(
        (sx, sy),
        (sx + 14.0 * yaw.cos(), sy - 14.0 * yaw.sin()),
        [255, 0, 0],
    );
    view.class_legend();
    view.caption(&format!(
        "scene {}  grey: distractor  red: start and path",
        scene.seed
    ));
    view.canvas.save(path).map_err(|e| e.to_string())
}

fn frames_png(obs: &Observation, path: &Path) -> Result<(), String> {
    let (w, h) = (obs.frame.width() as usize, obs.frame.height() as usize);
    let mut c = Canvas::new(3 * w + 20, h + 16, [255, 255, 255]);
    c.blit(0, 0, w, h, &obs.frame.rgb8);
    let depth_rgb: Vec<u8> = obs
        .frame
        .depth_z16
        .iter()
        .flat_map(|&d| {
            if d == 0 {
                [0, 0, 0]
            } else {
                let z = (f64::from(d) * obs.frame.depth_scale_m / 8.0).clamp(0.0, 1.0);
                // Near is warm, far is cool.
                [
                    (255.0 * (1.0 - z)) as u8,
                    (255.0 * (1.0 - (2.0 * z - 1.0).abs())) as u8,
                    (255.0 * z) as u8,
                ]
            }
        })
        .collect();
    c.blit(w + 10, 0, w, h, &depth_rgb);
    let ox = 2 * w + 20;
    c.blit(ox, 0, w, h, &obs.frame.rgb8);
    for d in &obs.detections {
        let col = CLASS_COLOURS[usize::from(d.class_id)];
        for v in d.mask.v0..d.mask.v0 + d.mask.height {
            for u in d.mask.u0..d.mask.u0 + d.mask.width {
                if d.mask.contains(u, v) {
                    c.blend((ox as u32 + u) as i64, i64::from(v), col, 0.45);
                }
            }
        }
        let [x0, y0, x1, y1] = d.box_px.map(|v| v as i64);
        c.rect(ox as i64 + x0, y0, ox as i64 + x1 - 1, y1 - 1, col);
        let name = ObjectClass::from_id(usize::from(d.class_id)).map_or("?", ObjectClass::name);
        let label = format!("{name} {:.2}", d.score);
        c.text(ox as i64 + x0 + 2, y0 + 2, &label, 1, [255, 255, 255], Some(col));
    }
    c.text(2, (h + 4) as i64, "rgb", 2, [0, 0, 0], None);
    c.text((w + 12) as i64, (h + 4) as i64, "depth 0-8 m", 2, [0, 0, 0], None);
    c.text((ox + 2) as i64, (h + 4) as i64, "detections", 2, [0, 0, 0], None);
    c.save(path).map_err(|e| e.to_string())
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let get = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let out =
        PathBuf::from(get("--out").ok_or("usage: pictures --out DIR [--seed N] [--width W --height H]")?);
    let seed: u64 = get("--seed")
        .map_or(Ok(4), |s| s.parse())
        .map_err(|e| format!("--seed: {e}"))?;
    let width: u32 = get("--width")
        .map_or(Ok(320), |s| s.parse())
        .map_err(|e| format!("--width: {e}"))?;
    let height: u32 = get("--height")
        .map_or(Ok(240), |s| s.parse())
        .map_err(|e| format!("--height: {e}"))?;
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let config = SimConfig {
        scene_seed: seed,
        camera: CameraConfig::preset(CameraPreset::Habitat, width, height),
        ..SimConfig::default()
    };
    let mut sim = Sim::new(config).map_err(|e| e.to_string())?;
    // Tour every room; at each stop turn a full circle and keep the view with most detections.
    let legs = sim.scene().tour(sim.config().scene.passage_clearance_m);
    let mut trajectory = vec![[sim.robot().pose().x_m, sim.robot().pose().y_m]];
    let mut obs = Observation::default();
    for (k, leg) in legs.iter().enumerate().take(legs.len().saturating_sub(1)) {
        let mut follower = PathFollower::new(leg.clone(), 0.15).map_err(|e| e.to_string())?;
        while sim.follow(&mut follower).is_some() {
            let p = sim.robot().pose();
            trajectory.push([p.x_m, p.y_m]);
        }
        let mut best: Option<(usize, Observation)> = None;
        for _ in 0..36 {
            sim.step(Action::TurnLeft);
            sim.observe_into(&mut obs);
            if best.as_ref().is_none_or(|b| obs.detections.len() > b.0) {
                best = Some((obs.detections.len(), obs.clone()));
            }
        }
        if let Some((n, view)) = best {
            let name = out.join(format!("frame_stop{k}.png"));
            frames_png(&view, &name)?;
            println!("{} ({n} detections)", name.display());
        }
    }
    let scene_file = out.join("scene.json");
    sim.scene().save(&scene_file).map_err(|e| e.to_string())?;
    println!("{}", scene_file.display());
    let plan = out.join("scene_top_down.png");
    top_down(sim.scene(), &trajectory, &plan)?;
    println!("{}", plan.display());
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("pictures: {e}");
        std::process::exit(1);
    }
}
