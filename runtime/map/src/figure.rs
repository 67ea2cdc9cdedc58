//! The snapshot's pictures: H and M over the policy window as figures a person reads without the code —
//! north up, axes in world metres, a colour bar in the map's units, and on H the objects' boxes in class
//! colours with a legend. The arrays themselves are the snapshot's `.npy` files.

use lookaround_picture::Canvas;
use lookaround_picture::plot::{self, Axes, INK, PALETTE, TEXT};

use crate::config::ScoreKind;
use crate::map::TopDownMaps;

/// Which map a figure shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layer {
    /// H: per cell the sum of s(u) over the objects in its column.
    Disagreement,
    /// M: explored fraction × 0.5, the agent's cells 1.
    Explored,
}

/// An object as the figure of H draws it: its box from above, in its class's colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outline<'a> {
    /// Class index in the class-score vector (picks the colour).
    pub class_index: usize,
    /// Class name, for the legend.
    pub class: &'a str,
    /// Min corner [x, y], world metres.
    pub min_xy: [f64; 2],
    /// Max corner [x, y], world metres.
    pub max_xy: [f64; 2],
}

/// A figure and where its plot lies on it (for overlays and tests).
#[derive(Debug, Clone)]
pub struct Figure {
    pub canvas: Canvas,
    /// The plot: data x and y in world metres over the window.
    pub plot: Axes,
    /// The colour scale's range: a cell of value `v` is drawn at `(v - lo) / (hi - lo)` of the map.
    pub range: (f64, f64),
}

/// Side of the plot in pixels is K × this, at least 512 pixels for the paper's K = 128.
fn cell_px(k: usize) -> i64 {
    i64::try_from((512 / k.max(1)).max(1)).unwrap_or(1)
}

/// Draws `layer` of `maps`; on H the `objects` as boxes (those outside the window are clipped).
pub fn topdown_figure(
    maps: &TopDownMaps,
    objects: &[Outline<'_>],
    layer: Layer,
    score_kind: ScoreKind,
) -> Figure {
    let k = maps.k;
    let side = i64::try_from(k).unwrap_or(0) * cell_px(k);
    let (left, top) = (90, 56);
    let legend_rows = if layer == Layer::Disagreement { 3 * 16 } else { 16 };
    let width = left + side + 150;
    let height = top + side + 56 + legend_rows + 8;
    let mut canvas = Canvas::new(
        usize::try_from(width).unwrap_or(0),
        usize::try_from(height).unwrap_or(0),
        [255, 255, 255],
    );
    let extent = k as f64 * maps.cell_m;
    let [x0, y0] = maps.window_min_xy_m;
    let axes = Axes {
        left,
        top,
        width: side,
        height: side,
        x: (x0, x0 + extent),
        y: (y0, y0 + extent),
    };
    let (cells, map, label, title): (&[f32], plot::ColourMap, String, String) = match layer {
        Layer::Disagreement => {
            let max = maps.disagreement.iter().fold(0.0f32, |a, b| a.max(*b));
            (
                &maps.disagreement,
                plot::viridis,
                format!("H ({})", score_kind.name()),
                format!(
                    "DISAGREEMENT H: SUM OF {} OVER A CELL'S OBJECTS, MAX {max:.3}",
                    score_kind.name()
                ),
            )
        }
        Layer::Explored => (
            &maps.explored,
            plot::grey,
            "M".to_owned(),
            "EXPLORED M: 0.5 X EXPLORED FRACTION, AGENT 1".to_owned(),
        ),
    };
    let range = match layer {
        Layer::Disagreement => {
            let max = f64::from(maps.disagreement.iter().fold(0.0f32, |a, b| a.max(*b)));
            (0.0, if max > 0.0 { max } else { maps.score_max.max(1e-6) })
        }
        Layer::Explored => (0.0, 1.0),
    };
    canvas.text(left - 4, 12, &title, TEXT, INK, None);
    plot::heatmap(&mut canvas, &axes, cells, k, range.0, range.1, map);
    axes.frame(&mut canvas, "X (M)", "Y (M)");
    let bar = Axes {
        left: left + side + 40,
        top,
        width: 18,
        height: side,
        x: (0.0, 1.0),
        y: range,
    };
    plot::colour_bar(&mut canvas, &bar, range.0, range.1, &label, map);
    let legend_top = top + side + 56;
    if layer == Layer::Disagreement {
        let mut classes: Vec<(usize, &str)> = Vec::new();
        // A white rim two pixels outside each box keeps it visible on any colour of the map.
        let rim = 2.0 * extent / side as f64;
        for o in objects {
            let colour = PALETTE[o.class_index % PALETTE.len()];
            let [bx0, by0] = o.min_xy;
            let [bx1, by1] = o.max_xy;
            let outline = |d: f64| {
                let (a0, b0, a1, b1) = (bx0 - d, by0 - d, bx1 + d, by1 + d);
                [(a0, b0), (a1, b0), (a1, b1), (a0, b1), (a0, b0)]
            };
            plot::polyline(&mut canvas, &axes, &outline(rim), [255, 255, 255]);
            plot::polyline(&mut canvas, &axes, &outline(0.0), colour);
            if !classes.iter().any(|(c, _)| *c == o.class_index) {
                classes.push((o.class_index, o.class));
            }
        }
        classes.sort_unstable();
        let entries: Vec<(String, [u8; 3])> = classes
            .iter()
            .map(|&(c, name)| (name.to_uppercase(), PALETTE[c % PALETTE.len()]))
            .collect();
        let next = plot::legend(&mut canvas, left, legend_top, width - 10, &entries);
        canvas.text(
            left,
            next,
            &format!(
                "{} OBJECTS, BOXES FROM ABOVE; CELL {:.2} M",
                objects.len(),
                maps.cell_m
            ),
            TEXT,
            INK,
            None,
        );
    } else {
        canvas.text(
            left,
            legend_top,
            &format!("CELL {:.2} M; WINDOW {extent:.1} M", maps.cell_m),
            TEXT,
            INK,
            None,
        );
    }
    Figure {
        canvas,
        plot: axes,
        range,
    }
}
