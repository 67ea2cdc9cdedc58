//! Trajectories drawn over the plan of a scene, one panel each (`lookaround gym --draw-trajectories`, for
//! the policy comparison's pictures).

use std::path::Path;

use lookaround_picture::Canvas;
use lookaround_sim::picture::PlanView;
use lookaround_sim::{Scene, SceneConfig};

use crate::error::GymError;

/// Largest `--draw-trajectories` file read, bytes.
const MAX_DRAW_FILE_BYTES: u64 = 64 << 20;
/// Most panels one picture takes.
const MAX_PANELS: usize = 64;

/// What `--draw-trajectories` reads.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawFile {
    /// The scene to draw on.
    pub scene_seed: u64,
    /// The line above the panels.
    #[serde(default)]
    pub title: String,
    /// One per trajectory.
    pub panels: Vec<DrawPanel>,
}

/// One trajectory of a [`DrawFile`], world metres.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawPanel {
    /// The caption under the panel.
    pub label: String,
    /// The path.
    pub path_xy_m: Vec<[f64; 2]>,
    /// The goals, drawn as crosses.
    #[serde(default)]
    pub goals_xy_m: Vec<[f64; 2]>,
}

/// Columns of the trajectory picture.
const PANEL_COLUMNS: usize = 4;
/// Width of the plan in one panel, pixels.
const PANEL_WIDTH_PX: f64 = 420.0;

/// One panel per trajectory, each the plan of the scene (rooms, walls, objects by class) with the path
/// (black, the start a green disc, the end a red one), the goals (blue crosses) and its label; a title above.
pub fn draw_trajectories(scene: &Scene, file: &DrawFile) -> Canvas {
    let width_m = (scene.bounds_m[2] - scene.bounds_m[0]).max(1.0);
    let px_per_m = (PANEL_WIDTH_PX / width_m).clamp(10.0, 120.0);
    let plan = PlanView::new(scene, px_per_m);
    let (pw, ph) = (plan.canvas.width, plan.canvas.height);
    let columns = file.panels.len().clamp(1, PANEL_COLUMNS);
    let rows = file.panels.len().div_ceil(columns).max(1);
    let (gap, title_px) = (8, 30);
    let mut out = Canvas::new(
        columns * (pw + gap) + gap,
        title_px + rows * (ph + gap),
        [255, 255, 255],
    );
    out.text(10, 8, &file.title, 3, [0, 0, 0], None);
    for (n, panel) in file.panels.iter().enumerate() {
        let mut view = plan.clone();
        for w in panel.path_xy_m.windows(2) {
            let (a, b) = (view.to_px(w[0]), view.to_px(w[1]));
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                view.canvas
                    .line((a.0 + dx, a.1 + dy), (b.0 + dx, b.1 + dy), [0, 0, 0]);
            }
        }
        for g in &panel.goals_xy_m {
            let (x, y) = view.to_px(*g);
            for d in -4..=4 {
                let d = f64::from(d);
                view.canvas.put((x + d) as i64, (y + d) as i64, [0, 90, 255]);
                view.canvas.put((x + d) as i64, (y - d) as i64, [0, 90, 255]);
            }
        }
        let disc = |view: &mut PlanView, p: Option<&[f64; 2]>, c: [u8; 3]| {
            if let Some(p) = p {
                let (x, y) = view.to_px(*p);
                for dy in -4i64..=4 {
                    for dx in -4i64..=4 {
                        if dx * dx + dy * dy <= 16 {
                            view.canvas.put(x as i64 + dx, y as i64 + dy, c);
                        }
                    }
                }
            }
        };
        disc(&mut view, panel.path_xy_m.first(), [0, 170, 0]);
        disc(&mut view, panel.path_xy_m.last(), [220, 0, 0]);
        view.class_legend();
        view.caption(&panel.label);
        let (x0, y0) = (
            gap + (n % columns) * (pw + gap),
            title_px + (n / columns) * (ph + gap),
        );
        out.blit(x0, y0, pw, ph, &view.canvas.rgb);
    }
    out
}

/// `lookaround gym --draw-trajectories FILE --out PNG`: reads `path` (bounded in size and panels), draws
/// its trajectories over the scene `scene_config` generates for its seed, and writes the PNG `out`.
pub fn draw_file(scene_config: &SceneConfig, path: &Path, out: &Path) -> Result<(), GymError> {
    let bad = |what: String| GymError::DrawFile {
        path: path.to_path_buf(),
        what,
    };
    let cannot_read = || format!("cannot read --draw-trajectories {}", path.display());
    let size = std::fs::metadata(path)
        .map_err(GymError::io(cannot_read()))?
        .len();
    if size > MAX_DRAW_FILE_BYTES {
        return Err(bad(format!(
            "{size} bytes, expected at most {MAX_DRAW_FILE_BYTES}"
        )));
    }
    let text = std::fs::read_to_string(path).map_err(GymError::io(cannot_read()))?;
    let file: DrawFile =
        serde_json::from_str(&text).map_err(|e| bad(format!("not the expected JSON: {e}")))?;
    if !(1..=MAX_PANELS).contains(&file.panels.len()) {
        return Err(bad(format!(
            "{} panels, expected 1 to {MAX_PANELS}",
            file.panels.len()
        )));
    }
    let scene = Scene::generate(file.scene_seed, scene_config).map_err(|source| GymError::Sim {
        what: format!("cannot generate scene {}", file.scene_seed),
        source,
    })?;
    draw_trajectories(&scene, &file)
        .save(out)
        .map_err(|source| GymError::Picture {
            what: format!("cannot write {}", out.display()),
            source,
        })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;

    #[test]
    fn the_picture_has_one_panel_per_trajectory() {
        let scene = Scene::generate(1_100_000, &SceneConfig::default()).unwrap();
        let panel = |label: &str| DrawPanel {
            label: label.into(),
            path_xy_m: vec![
                [scene.start.x_m, scene.start.y_m],
                [scene.start.x_m + 1.0, scene.start.y_m],
            ],
            goals_xy_m: vec![[scene.start.x_m + 1.0, scene.start.y_m]],
        };
        let file = |n: usize| DrawFile {
            scene_seed: scene.seed,
            title: "t".into(),
            panels: (0..n).map(|i| panel(&i.to_string())).collect(),
        };
        let one = draw_trajectories(&scene, &file(1));
        let ten = draw_trajectories(&scene, &file(10));
        // Panels of the one-panel picture's size, four to a row.
        let (pw, ph) = (one.width - 16, one.height - 38);
        assert_eq!((ten.width, ten.height), (4 * (pw + 8) + 8, 30 + 3 * (ph + 8)));
        // The path is drawn: black pixels in the first panel where the plan has none.
        let plain = draw_trajectories(
            &scene,
            &DrawFile {
                panels: vec![DrawPanel {
                    label: String::new(),
                    path_xy_m: vec![],
                    goals_xy_m: vec![],
                }],
                ..file(1)
            },
        );
        assert_ne!(one.rgb, plain.rgb);
    }
}
