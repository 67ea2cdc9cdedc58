//! Writes pictures of a simulated home: a labelled top-down plan and camera frames (RGB, depth,
//! detections overlaid).
//!
//! `cargo run -p lookaround_sim --example pictures -- --out DIR [--seed N] [--width W --height H]`
//! also writes the scene as `scene.json` (loadable with `Scene::load`).

use std::path::{Path, PathBuf};

use lookaround_sim::{
    Action, CameraConfig, CameraPreset, ObjectKind, Observation, PathFollower, Scene, Sim, SimConfig,
};

/// A 3×5 bitmap font: each glyph is five rows of three bits (MSB left).
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [6, 1, 2, 4, 7],
        '3' => [6, 1, 2, 1, 6],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 6, 1, 6],
        '6' => [3, 4, 7, 5, 7],
        '7' => [7, 1, 2, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 6],
        '.' => [0, 0, 0, 0, 2],
        '_' => [0, 0, 0, 0, 7],
        '-' => [0, 0, 7, 0, 0],
        ':' => [0, 2, 0, 2, 0],
        _ => [0; 5],
    }
}

/// An RGB canvas.
struct Canvas {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Self {
            width,
            height,
            rgb: fill.iter().copied().cycle().take(width * height * 3).collect(),
        }
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    fn blend(&mut self, x: i64, y: i64, c: [u8; 3], alpha: f32) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            for (out, src) in self.rgb[i..i + 3].iter_mut().zip(c) {
                *out = (f32::from(*out) * (1.0 - alpha) + f32::from(src) * alpha) as u8;
            }
        }
    }

    fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for x in x0..=x1 {
            self.put(x, y0, c);
            self.put(x, y1, c);
        }
        for y in y0..=y1 {
            self.put(x0, y, c);
            self.put(x1, y, c);
        }
    }

    fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, c: [u8; 3], bg: Option<[u8; 3]>) {
        if let Some(bg) = bg {
            let w = s.chars().count() as i64 * 4 * scale;
            for yy in y - scale..y + 6 * scale {
                for xx in x - scale..x + w {
                    self.put(xx, yy, bg);
                }
            }
        }
        for (i, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.put(
                                    x + (i as i64 * 4 + col) * scale + dx,
                                    y + row as i64 * scale + dy,
                                    c,
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    fn blit(&mut self, x0: usize, y0: usize, w: usize, h: usize, rgb: &[u8]) {
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) * 3;
                self.put((x0 + x) as i64, (y0 + y) as i64, [rgb[i], rgb[i + 1], rgb[i + 2]]);
            }
        }
    }

    fn save(&self, path: &Path) -> Result<(), String> {
        let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        w.write_image_data(&self.rgb).map_err(|e| e.to_string())
    }
}

fn class_colour(kind: ObjectKind) -> [u8; 3] {
    match kind {
        ObjectKind::Target(c) => [
            [230, 80, 60],
            [60, 170, 60],
            [70, 110, 230],
            [200, 150, 40],
            [40, 190, 200],
            [180, 70, 200],
        ][c.id()],
        ObjectKind::Distractor(_) => [150, 150, 150],
    }
}

const CLASS_COLOURS: [[u8; 3]; 6] = [
    [230, 80, 60],
    [60, 170, 60],
    [70, 110, 230],
    [200, 150, 40],
    [40, 190, 200],
    [180, 70, 200],
];
const CLASS_NAMES: [&str; 6] = ["couch", "potted_plant", "bed", "dining_table", "toilet", "tv"];

fn top_down(scene: &Scene, trajectory: &[[f64; 2]], path: &Path) -> Result<(), String> {
    let px_per_m = 48.0;
    let margin = 20.0;
    let b = scene.bounds_m;
    let w = ((b[2] - b[0]) * px_per_m + 2.0 * margin) as usize;
    let h = ((b[3] - b[1]) * px_per_m + 2.0 * margin) as usize + 80;
    let mut c = Canvas::new(w, h, [255, 255, 255]);
    let to_px = |p: [f64; 2]| {
        (
            (p[0] - b[0]) * px_per_m + margin,
            (b[3] - p[1]) * px_per_m + margin,
        )
    };
    for (k, room) in scene.rooms.iter().enumerate() {
        let tint = [
            [250, 240, 225],
            [235, 245, 250],
            [245, 235, 250],
            [230, 250, 240],
            [250, 250, 230],
            [240, 240, 240],
        ][k % 6];
        let (x0, y1) = to_px([room.rect_m[0], room.rect_m[1]]);
        let (x1, y0) = to_px([room.rect_m[2], room.rect_m[3]]);
        for y in y0 as i64..y1 as i64 {
            for x in x0 as i64..x1 as i64 {
                c.put(x, y, tint);
            }
        }
    }
    for y in 0..h - 80 {
        for x in 0..w {
            let world = [
                b[0] + (x as f64 - margin) / px_per_m,
                b[3] - (y as f64 - margin) / px_per_m,
            ];
            if scene.walls.iter().any(|wall| wall.footprint.contains(world)) {
                c.put(x as i64, y as i64, [40, 40, 40]);
            } else if let Some(o) = scene
                .objects
                .iter()
                .find(|o| o.parts.iter().any(|p| p.prism.footprint.contains(world)))
            {
                c.put(x as i64, y as i64, class_colour(o.kind));
            }
        }
    }
    for w2 in trajectory.windows(2) {
        let (ax, ay) = to_px(w2[0]);
        let (bx, by) = to_px(w2[1]);
        for t in 0..=20 {
            let f = f64::from(t) / 20.0;
            c.put(
                (ax + f * (bx - ax)) as i64,
                (ay + f * (by - ay)) as i64,
                [255, 0, 0],
            );
        }
    }
    for room in &scene.rooms {
        let (x, y) = to_px([room.rect_m[0] + 0.15, room.rect_m[3] - 0.15]);
        c.text(
            x as i64,
            y as i64,
            &format!("{:?}", room.kind),
            1,
            [120, 120, 120],
            None,
        );
    }
    for o in &scene.objects {
        if let ObjectKind::Target(cl) = o.kind {
            let (x, y) = to_px([o.pose.x_m, o.pose.y_m]);
            let name = cl.name();
            c.text(
                x as i64 - name.len() as i64 * 4,
                y as i64 - 5,
                name,
                2,
                [0, 0, 0],
                Some([255, 255, 255]),
            );
        }
    }
    let (sx, sy) = to_px([scene.start.x_m, scene.start.y_m]);
    for d in 0..14 {
        let f = f64::from(d);
        c.put(
            (sx + f * scene.start.yaw_rad.cos()) as i64,
            (sy - f * scene.start.yaw_rad.sin()) as i64,
            [255, 0, 0],
        );
    }
    let mut ly = (h - 62) as i64;
    let mut lx = 10;
    for (i, name) in CLASS_NAMES.iter().enumerate() {
        for y in ly..ly + 10 {
            for x in lx..lx + 10 {
                c.put(x, y, CLASS_COLOURS[i]);
            }
        }
        c.text(lx + 14, ly, name, 2, [0, 0, 0], None);
        lx += 24 + name.len() as i64 * 8;
        if lx > w as i64 - 130 {
            lx = 10;
            ly += 16;
        }
    }
    c.text(
        10,
        (h - 14) as i64,
        &format!("scene {}  grey: distractor  red: start and path", scene.seed),
        2,
        [80, 80, 80],
        None,
    );
    c.save(path)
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
        let label = format!("{} {:.2}", CLASS_NAMES[usize::from(d.class_id)], d.score);
        c.text(ox as i64 + x0 + 2, y0 + 2, &label, 1, [255, 255, 255], Some(col));
    }
    c.text(2, (h + 4) as i64, "rgb", 2, [0, 0, 0], None);
    c.text((w + 12) as i64, (h + 4) as i64, "depth 0-8 m", 2, [0, 0, 0], None);
    c.text((ox + 2) as i64, (h + 4) as i64, "detections", 2, [0, 0, 0], None);
    c.save(path)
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
