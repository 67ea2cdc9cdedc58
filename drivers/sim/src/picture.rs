//! The plan of a scene from above (rooms, walls, objects coloured by class and labelled) on a
//! [`lookaround_picture::Canvas`]. The `pictures` example and `lookaround demo` draw on top of it.

use lookaround_picture::Canvas;

use crate::class::{ObjectClass, ObjectKind};
use crate::scene::Scene;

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
