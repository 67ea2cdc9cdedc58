//! Figures on a [`Canvas`]: axes with ticks in data units, a colour map and its bar, heat maps of grids,
//! polylines and legends. Data y points up; canvas y points down.

use crate::Canvas;

/// Text scale of tick labels, legends and titles (the font's 3×5 pixels at 2×: 8 px per character).
pub const TEXT: i64 = 2;
/// Colour of frames, ticks and labels.
pub const INK: [u8; 3] = [40, 40, 40];
/// Colour of grid lines.
pub const GRID: [u8; 3] = [225, 225, 225];

/// A rectangle of the canvas showing data x in `x.0 ..= x.1` (left to right) and y in `y.0 ..= y.1` (bottom to
/// top).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axes {
    /// Left edge, canvas pixels.
    pub left: i64,
    /// Top edge, canvas pixels.
    pub top: i64,
    /// Width, pixels.
    pub width: i64,
    /// Height, pixels.
    pub height: i64,
    /// Data range along x.
    pub x: (f64, f64),
    /// Data range along y.
    pub y: (f64, f64),
}

impl Axes {
    /// Canvas pixel (x right, y down) of a data point; outside the ranges it lies outside the rectangle.
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        let fx = (x - self.x.0) / span(self.x);
        let fy = (y - self.y.0) / span(self.y);
        (
            self.left as f64 + fx * self.width as f64,
            (self.top + self.height) as f64 - fy * self.height as f64,
        )
    }

    /// Data point at the centre of a canvas pixel.
    pub fn to_data(&self, px: i64, py: i64) -> (f64, f64) {
        let fx = (px - self.left) as f64 + 0.5;
        let fy = (self.top + self.height - py) as f64 - 0.5;
        (
            self.x.0 + fx / self.width as f64 * span(self.x),
            self.y.0 + fy / self.height as f64 * span(self.y),
        )
    }

    /// Whether a canvas pixel is inside the rectangle.
    pub fn contains(&self, px: i64, py: i64) -> bool {
        (self.left..self.left + self.width).contains(&px) && (self.top..self.top + self.height).contains(&py)
    }

    /// Grid lines at the ticks (drawn first, under the data).
    pub fn grid(&self, c: &mut Canvas) {
        for t in ticks(self.x.0, self.x.1, self.max_x_ticks()) {
            let (x, _) = self.to_px(t, self.y.0);
            c.line((x, self.top as f64), (x, (self.top + self.height) as f64), GRID);
        }
        for t in ticks(self.y.0, self.y.1, self.max_y_ticks()) {
            let (_, y) = self.to_px(self.x.0, t);
            c.line((self.left as f64, y), ((self.left + self.width) as f64, y), GRID);
        }
    }

    /// The frame, ticks with their values below and left of it, the x label under the ticks and the y label
    /// above the frame's top-left corner.
    pub fn frame(&self, c: &mut Canvas, x_label: &str, y_label: &str) {
        let (l, t, r, b) = (
            self.left,
            self.top,
            self.left + self.width,
            self.top + self.height,
        );
        c.rect(l - 1, t - 1, r, b, INK);
        let x_ticks = ticks(self.x.0, self.x.1, self.max_x_ticks());
        for &v in &x_ticks {
            let (x, _) = self.to_px(v, self.y.0);
            let x = x.round() as i64;
            c.line((x as f64, b as f64), (x as f64, (b + 5) as f64), INK);
            let label = tick_label(v, &x_ticks);
            c.text(
                x - Canvas::text_width(&label, TEXT) / 2,
                b + 9,
                &label,
                TEXT,
                INK,
                None,
            );
        }
        let y_ticks = ticks(self.y.0, self.y.1, self.max_y_ticks());
        for &v in &y_ticks {
            let (_, y) = self.to_px(self.x.0, v);
            let y = y.round() as i64;
            c.line(((l - 6) as f64, y as f64), ((l - 1) as f64, y as f64), INK);
            let label = tick_label(v, &y_ticks);
            c.text(
                l - 10 - Canvas::text_width(&label, TEXT),
                y - 5,
                &label,
                TEXT,
                INK,
                None,
            );
        }
        c.text(
            l + self.width / 2 - Canvas::text_width(x_label, TEXT) / 2,
            b + 26,
            x_label,
            TEXT,
            INK,
            None,
        );
        c.text(l - 4, t - 16, y_label, TEXT, INK, None);
    }

    fn max_x_ticks(&self) -> usize {
        usize::try_from(self.width / 70).unwrap_or(2).max(2)
    }

    fn max_y_ticks(&self) -> usize {
        usize::try_from(self.height / 40).unwrap_or(2).max(2)
    }
}

fn span((lo, hi): (f64, f64)) -> f64 {
    let s = hi - lo;
    if s.is_finite() && s != 0.0 { s } else { 1.0 }
}

/// At most `max` round values (1, 2 or 5 × 10ⁿ apart) within `lo ..= hi`; none for an empty or non-finite
/// range.
pub fn ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if !(lo.is_finite() && hi.is_finite()) || max == 0 {
        return Vec::new();
    }
    if hi == lo {
        return vec![lo];
    }
    let raw = (hi - lo) / max as f64;
    let power = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|s| (hi - lo) / s <= max as f64)
        .unwrap_or(10.0 * power);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// A tick's value with as many decimals as its neighbours' spacing needs (0.25 m apart: two).
pub fn tick_label(v: f64, all: &[f64]) -> String {
    let step = all
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(f64::INFINITY, f64::min);
    // The fewest decimals that write the spacing exactly (0.25 needs two, 0.5 one).
    let decimals = (0..=6)
        .find(|&d| {
            let scaled = step * 10f64.powi(d);
            !step.is_finite() || (scaled - scaled.round()).abs() < 1e-6 * scaled.max(1.0)
        })
        .unwrap_or(6) as usize;
    let text = format!("{v:.decimals$}");
    // "-0" reads as a bug.
    if text.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        text.trim_start_matches('-').to_owned()
    } else {
        text
    }
}

/// A colour map: 0 → low, 1 → high.
pub type ColourMap = fn(f64) -> [u8; 3];

/// Viridis-like perceptual map (dark blue → green → yellow), nine stops linearly interpolated; values are
/// clamped to 0..=1 and NaN is the low end.
pub fn viridis(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    interpolate(&STOPS, t)
}

/// White → black, for fractions (explored area).
pub fn grey(t: f64) -> [u8; 3] {
    interpolate(&[[255.0; 3], [20.0; 3]], t)
}

fn interpolate(stops: &[[f64; 3]], t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    [0, 1, 2].map(|k| (a[k] + f * (b[k] - a[k])).round().clamp(0.0, 255.0) as u8)
}

/// Paints a K×K grid (row-major, row = y index, row 0 at the bottom) over `axes`, which must span the grid's
/// extent; a cell's value `v` is drawn as `map((v - lo) / (hi - lo))`. Grids whose cell count is not K² are
/// not drawn.
pub fn heatmap(c: &mut Canvas, axes: &Axes, cells: &[f32], k: usize, lo: f64, hi: f64, map: ColourMap) {
    if k == 0 || k.checked_mul(k) != Some(cells.len()) {
        return;
    }
    let range = if hi > lo { hi - lo } else { 1.0 };
    for py in axes.top..axes.top + axes.height {
        let fy = (axes.top + axes.height - py) as f64 - 0.5;
        let row = ((fy / axes.height as f64) * k as f64)
            .floor()
            .clamp(0.0, (k - 1) as f64) as usize;
        for px in axes.left..axes.left + axes.width {
            let fx = (px - axes.left) as f64 + 0.5;
            let col = ((fx / axes.width as f64) * k as f64)
                .floor()
                .clamp(0.0, (k - 1) as f64) as usize;
            let v = f64::from(cells[row * k + col]);
            c.put(px, py, map((v - lo) / range));
        }
    }
}

/// A vertical colour bar from `lo` (bottom) to `hi` (top) with ticks on its right and `label` above it.
pub fn colour_bar(c: &mut Canvas, bar: &Axes, lo: f64, hi: f64, label: &str, map: ColourMap) {
    let range = if hi > lo { hi - lo } else { 1.0 };
    for py in bar.top..bar.top + bar.height {
        let f = ((bar.top + bar.height - py) as f64 - 0.5) / bar.height as f64;
        for px in bar.left..bar.left + bar.width {
            c.put(px, py, map(f));
        }
    }
    c.rect(
        bar.left - 1,
        bar.top - 1,
        bar.left + bar.width,
        bar.top + bar.height,
        INK,
    );
    let scale = Axes {
        y: (lo, if hi > lo { hi } else { lo + range }),
        ..*bar
    };
    let all = ticks(
        scale.y.0,
        scale.y.1,
        usize::try_from(bar.height / 40).unwrap_or(2).max(2),
    );
    for &v in &all {
        let (_, y) = scale.to_px(0.0, v);
        let y = y.round() as i64;
        let r = bar.left + bar.width;
        c.line((r as f64, y as f64), ((r + 4) as f64, y as f64), INK);
        c.text(r + 8, y - 5, &tick_label(v, &all), TEXT, INK, None);
    }
    c.text(bar.left - 4, bar.top - 16, label, TEXT, INK, None);
}

/// A polyline of data points, drawn only inside `axes`; NaN points break it.
pub fn polyline(c: &mut Canvas, axes: &Axes, points: &[(f64, f64)], colour: [u8; 3]) {
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        if [a.0, a.1, b.0, b.1].iter().any(|v| v.is_nan()) {
            continue;
        }
        let (pa, pb) = (axes.to_px(a.0, a.1), axes.to_px(b.0, b.1));
        let n = (pb.0 - pa.0)
            .abs()
            .max((pb.1 - pa.1).abs())
            .ceil()
            .clamp(1.0, 1e5) as usize;
        for i in 0..=n {
            let f = i as f64 / n as f64;
            let (x, y) = (
                (pa.0 + f * (pb.0 - pa.0)).round() as i64,
                (pa.1 + f * (pb.1 - pa.1)).round() as i64,
            );
            for (dx, dy) in [(0, 0), (0, 1)] {
                if axes.contains(x + dx, y + dy) {
                    c.put(x + dx, y + dy, colour);
                }
            }
        }
    }
}

/// Colour swatches with names, left to right from (`x`, `y`), wrapping before `right`; returns the y below the
/// last row.
pub fn legend(c: &mut Canvas, x: i64, y: i64, right: i64, entries: &[(String, [u8; 3])]) -> i64 {
    let (mut lx, mut ly) = (x, y);
    for (name, colour) in entries {
        let w = 16 + Canvas::text_width(name, TEXT) + 18;
        if lx + w > right && lx > x {
            lx = x;
            ly += 16;
        }
        for yy in ly..ly + 10 {
            for xx in lx..lx + 10 {
                c.put(xx, yy, *colour);
            }
        }
        c.text(lx + 14, ly, name, TEXT, INK, None);
        lx += w;
    }
    ly + 16
}

/// Distinct colours for series and classes, in order.
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(ticks(-12.8, 12.8, 6), vec![-10.0, -5.0, 0.0, 5.0, 10.0]);
        let small = ticks(0.013, 0.061, 4);
        assert!(small.iter().all(|v| (0.013..=0.061).contains(v)), "{small:?}");
        assert_eq!(small.len(), 3, "0.02 apart: {small:?}");
        assert!(ticks(f64::NAN, 1.0, 4).is_empty());
        assert_eq!(ticks(3.0, 3.0, 4), vec![3.0]);
        assert_eq!(tick_label(0.25, &[0.0, 0.25, 0.5]), "0.25");
        assert_eq!(tick_label(-0.0, &[-5.0, 0.0, 5.0]), "0");
        assert_eq!(tick_label(-5.0, &[-5.0, 0.0, 5.0]), "-5");
    }

    #[test]
    fn axes_map_data_to_pixels_and_back() {
        let a = Axes {
            left: 50,
            top: 20,
            width: 100,
            height: 200,
            x: (-5.0, 5.0),
            y: (0.0, 20.0),
        };
        assert_eq!(a.to_px(-5.0, 0.0), (50.0, 220.0));
        assert_eq!(a.to_px(5.0, 20.0), (150.0, 20.0));
        let (x, y) = a.to_data(50, 219);
        assert!((x - -4.95).abs() < 1e-9 && (y - 0.05).abs() < 1e-9);
    }

    #[test]
    fn a_heatmap_puts_row_zero_at_the_bottom() {
        let mut c = Canvas::new(4, 4, [255, 255, 255]);
        let a = Axes {
            left: 0,
            top: 0,
            width: 4,
            height: 4,
            x: (0.0, 2.0),
            y: (0.0, 2.0),
        };
        // Row 0 (bottom) = [1, 0], row 1 (top) = [0, 0].
        heatmap(&mut c, &a, &[1.0, 0.0, 0.0, 0.0], 2, 0.0, 1.0, grey);
        let px = |x: usize, y: usize| &c.rgb[(y * 4 + x) * 3..(y * 4 + x) * 3 + 3];
        assert_eq!(px(0, 3), grey(1.0));
        assert_eq!(px(3, 3), grey(0.0));
        assert_eq!(px(0, 0), grey(0.0));
        // A grid of the wrong size leaves the canvas as it was.
        let before = c.rgb.clone();
        heatmap(&mut c, &a, &[1.0; 3], 2, 0.0, 1.0, viridis);
        assert_eq!(c.rgb, before);
    }

    #[test]
    fn colour_maps_clamp_and_take_nan_as_low() {
        assert_eq!(viridis(-1.0), viridis(0.0));
        assert_eq!(viridis(2.0), [253, 231, 37]);
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(grey(0.0), [255, 255, 255]);
    }
}
