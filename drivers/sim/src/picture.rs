//! Pictures for people: an RGB canvas with a tiny bitmap font, and the plan of a scene from above
//! (rooms, walls, objects coloured by class and labelled). The `pictures` example and `lookaround demo`
//! draw on top of it.

use std::path::Path;

use crate::class::{ObjectClass, ObjectKind};
use crate::error::SimError;
use crate::scene::Scene;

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

/// An RGB canvas with the few drawing operations pictures of the project need.
#[derive(Debug, Clone)]
pub struct Canvas {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Row-major RGB bytes.
    pub rgb: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with one colour.
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Self {
            width,
            height,
            rgb: fill.iter().copied().cycle().take(width * height * 3).collect(),
        }
    }

    /// Sets one pixel; outside the canvas is ignored.
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Mixes `c` into one pixel with weight `alpha`.
    pub fn blend(&mut self, x: i64, y: i64, c: [u8; 3], alpha: f32) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            for (out, src) in self.rgb[i..i + 3].iter_mut().zip(c) {
                *out = (f32::from(*out) * (1.0 - alpha) + f32::from(src) * alpha) as u8;
            }
        }
    }

    /// The outline of a rectangle, corners inclusive.
    pub fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for x in x0..=x1 {
            self.put(x, y0, c);
            self.put(x, y1, c);
        }
        for y in y0..=y1 {
            self.put(x0, y, c);
            self.put(x1, y, c);
        }
    }

    /// Text in the 3×5 font at `scale` pixels per font pixel, optionally on a background box.
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, c: [u8; 3], bg: Option<[u8; 3]>) {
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

    /// Copies a `w`×`h` RGB image with its top-left corner at (`x0`, `y0`).
    pub fn blit(&mut self, x0: usize, y0: usize, w: usize, h: usize, rgb: &[u8]) {
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) * 3;
                self.put((x0 + x) as i64, (y0 + y) as i64, [rgb[i], rgb[i + 1], rgb[i + 2]]);
            }
        }
    }

    /// A line segment between two points, in pixels.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().clamp(1.0, 1e5) as usize;
        for t in 0..=n {
            let f = t as f64 / n as f64;
            self.put((a.0 + f * (b.0 - a.0)) as i64, (a.1 + f * (b.1 - a.1)) as i64, c);
        }
    }

    /// Writes the canvas as an 8-bit RGB PNG.
    pub fn save(&self, path: &Path) -> Result<(), SimError> {
        let io = |e: &dyn std::fmt::Display| SimError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        let file = std::fs::File::create(path).map_err(|e| io(&e))?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| io(&e))?;
        w.write_image_data(&self.rgb).map_err(|e| io(&e))
    }
}

/// The colour of a target class in every picture (index = class id).
pub const CLASS_COLOURS: [[u8; 3]; 6] = [
    [230, 80, 60],
    [60, 170, 60],
    [70, 110, 230],
    [200, 150, 40],
    [40, 190, 200],
    [180, 70, 200],
];

/// The colour an object is drawn in: its class colour, grey for distractors.
pub fn class_colour(kind: ObjectKind) -> [u8; 3] {
    match kind {
        ObjectKind::Target(c) => CLASS_COLOURS[c.id()],
        ObjectKind::Distractor(_) => [150, 150, 150],
    }
}

/// A scene drawn from above, with the mapping from world metres to canvas pixels for overlays.
#[derive(Debug, Clone)]
pub struct PlanView {
    /// The picture; the bottom `LEGEND_PX` rows are left for a legend.
    pub canvas: Canvas,
    /// Scale, pixels per metre.
    pub px_per_m: f64,
    margin_px: f64,
    bounds_m: [f64; 4],
}

impl PlanView {
    /// Rows below the plan kept for the legend.
    pub const LEGEND_PX: usize = 80;

    /// Draws rooms (tinted), walls and objects (class colours) of `scene`, with room names and target
    /// labels, at `px_per_m`.
    pub fn new(scene: &Scene, px_per_m: f64) -> Self {
        let margin = 20.0;
        let b = scene.bounds_m;
        let w = ((b[2] - b[0]) * px_per_m + 2.0 * margin) as usize;
        let h = ((b[3] - b[1]) * px_per_m + 2.0 * margin) as usize + Self::LEGEND_PX;
        let mut view = Self {
            canvas: Canvas::new(w, h, [255, 255, 255]),
            px_per_m,
            margin_px: margin,
            bounds_m: b,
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
            let (x0, y1) = view.to_px([room.rect_m[0], room.rect_m[1]]);
            let (x1, y0) = view.to_px([room.rect_m[2], room.rect_m[3]]);
            for y in y0 as i64..y1 as i64 {
                for x in x0 as i64..x1 as i64 {
                    view.canvas.put(x, y, tint);
                }
            }
        }
        for y in 0..h - Self::LEGEND_PX {
            for x in 0..w {
                let world = view.to_world(x as f64, y as f64);
                if scene.walls.iter().any(|wall| wall.footprint.contains(world)) {
                    view.canvas.put(x as i64, y as i64, [40, 40, 40]);
                } else if let Some(o) = scene
                    .objects
                    .iter()
                    .find(|o| o.parts.iter().any(|p| p.prism.footprint.contains(world)))
                {
                    view.canvas.put(x as i64, y as i64, class_colour(o.kind));
                }
            }
        }
        for room in &scene.rooms {
            let (x, y) = view.to_px([room.rect_m[0] + 0.15, room.rect_m[3] - 0.15]);
            view.canvas.text(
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
                let (x, y) = view.to_px([o.pose.x_m, o.pose.y_m]);
                let name = cl.name();
                view.canvas.text(
                    x as i64 - name.len() as i64 * 4,
                    y as i64 - 5,
                    name,
                    2,
                    [0, 0, 0],
                    Some([255, 255, 255]),
                );
            }
        }
        view
    }

    /// Canvas pixel (x right, y down) of a world point (x, y in metres).
    pub fn to_px(&self, p: [f64; 2]) -> (f64, f64) {
        let b = self.bounds_m;
        (
            (p[0] - b[0]) * self.px_per_m + self.margin_px,
            (b[3] - p[1]) * self.px_per_m + self.margin_px,
        )
    }

    /// World point (metres) at a canvas pixel.
    pub fn to_world(&self, x: f64, y: f64) -> [f64; 2] {
        let b = self.bounds_m;
        [
            b[0] + (x - self.margin_px) / self.px_per_m,
            b[3] - (y - self.margin_px) / self.px_per_m,
        ]
    }

    /// A polyline of world points.
    pub fn polyline(&mut self, points: &[[f64; 2]], c: [u8; 3]) {
        for w in points.windows(2) {
            let (a, b) = (self.to_px(w[0]), self.to_px(w[1]));
            self.canvas.line(a, b, c);
        }
    }

    /// The class colour key in the legend's first rows.
    pub fn class_legend(&mut self) {
        let w = self.canvas.width as i64;
        let mut ly = (self.canvas.height - Self::LEGEND_PX + 18) as i64;
        let mut lx = 10;
        for class in ObjectClass::ALL {
            let name = class.name();
            for y in ly..ly + 10 {
                for x in lx..lx + 10 {
                    self.canvas.put(x, y, CLASS_COLOURS[class.id()]);
                }
            }
            self.canvas.text(lx + 14, ly, name, 2, [0, 0, 0], None);
            lx += 24 + name.len() as i64 * 8;
            if lx > w - 130 {
                lx = 10;
                ly += 16;
            }
        }
    }

    /// A caption in the legend's last row.
    pub fn caption(&mut self, text: &str) {
        let y = (self.canvas.height - 14) as i64;
        self.canvas.text(10, y, text, 2, [80, 80, 80], None);
    }
}
