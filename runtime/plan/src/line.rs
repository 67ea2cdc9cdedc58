//! Exact grid traversal of a straight segment (a supercover line): every cell the segment touches.

/// Visits every cell that the segment from `a` to `b` (continuous cell coordinates: cell (i, j) spans
/// [i, i+1) × [j, j+1)) passes through, in order from `a`'s cell to `b`'s cell. Where the segment
/// passes exactly through a cell corner, both side cells are visited too, so consecutive visited cells
/// are 4-neighbours and a robot cannot slip diagonally between two blocked cells.
///
/// `visit` returns `false` to stop early; the function then returns `false`. Non-finite input visits
/// nothing and returns `false`.
pub fn supercover(a: [f64; 2], b: [f64; 2], mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    /// Relative tolerance for "the segment crosses a vertical and a horizontal cell edge at once".
    const CORNER_EPS: f64 = 1e-9;
    if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
        return false;
    }
    let (mut ix, mut iy) = (a[0].floor() as i64, a[1].floor() as i64);
    let (end_x, end_y) = (b[0].floor() as i64, b[1].floor() as i64);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let step_x: i64 = if end_x > ix { 1 } else { -1 };
    let step_y: i64 = if end_y > iy { 1 } else { -1 };
    let t_delta_x = if dx != 0.0 { 1.0 / dx.abs() } else { f64::INFINITY };
    let t_delta_y = if dy != 0.0 { 1.0 / dy.abs() } else { f64::INFINITY };
    let mut t_max_x = if dx > 0.0 {
        (ix as f64 + 1.0 - a[0]) / dx
    } else if dx < 0.0 {
        (a[0] - ix as f64) / -dx
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy > 0.0 {
        (iy as f64 + 1.0 - a[1]) / dy
    } else if dy < 0.0 {
        (a[1] - iy as f64) / -dy
    } else {
        f64::INFINITY
    };
    if !visit(ix, iy) {
        return false;
    }
    while ix != end_x || iy != end_y {
        // Never step past the end cell along an axis, whatever rounding says.
        let x_done = ix == end_x;
        let y_done = iy == end_y;
        let corner = !x_done && !y_done && (t_max_x - t_max_y).abs() <= CORNER_EPS * t_max_x.max(1.0);
        if corner {
            if !visit(ix + step_x, iy) || !visit(ix, iy + step_y) {
                return false;
            }
            ix += step_x;
            iy += step_y;
            t_max_x += t_delta_x;
            t_max_y += t_delta_y;
        } else if !x_done && (y_done || t_max_x < t_max_y) {
            ix += step_x;
            t_max_x += t_delta_x;
        } else {
            iy += step_y;
            t_max_y += t_delta_y;
        }
        if !visit(ix, iy) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(a: [f64; 2], b: [f64; 2]) -> Vec<(i64, i64)> {
        let mut out = Vec::new();
        supercover(a, b, |x, y| {
            out.push((x, y));
            true
        });
        out
    }

    #[test]
    fn horizontal_and_single_cell() {
        assert_eq!(cells([0.5, 0.5], [2.5, 0.5]), vec![(0, 0), (1, 0), (2, 0)]);
        assert_eq!(cells([0.2, 0.7], [0.9, 0.1]), vec![(0, 0)]);
    }

    #[test]
    fn diagonal_through_corners_visits_both_sides() {
        assert_eq!(
            cells([0.5, 0.5], [2.5, 2.5]),
            vec![(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)]
        );
    }

    #[test]
    fn shallow_line_matches_brute_force() {
        // Brute force: a cell is touched when the segment meets its closed square.
        let (a, b) = ([0.3, 0.6], [7.9, 3.2]);
        let got = cells(a, b);
        for x in -1..10 {
            for y in -1..5 {
                let touched = (0..=20_000).any(|k| {
                    let t = f64::from(k) / 20_000.0;
                    let (px, py) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
                    px >= x as f64 && px < (x + 1) as f64 && py >= y as f64 && py < (y + 1) as f64
                });
                assert_eq!(touched, got.contains(&(x, y)), "cell ({x}, {y})");
            }
        }
        for w in got.windows(2) {
            assert_eq!(
                (w[0].0 - w[1].0).abs() + (w[0].1 - w[1].1).abs(),
                1,
                "4-connected"
            );
        }
    }

    #[test]
    fn stops_early_and_rejects_nan() {
        let mut n = 0;
        assert!(!supercover([0.5, 0.5], [9.5, 0.5], |_, _| {
            n += 1;
            n < 3
        }));
        assert_eq!(n, 3);
        assert!(!supercover([f64::NAN, 0.0], [1.0, 1.0], |_, _| true));
    }
}
