//! Obstacle inflation (the robot's clearance) and the connected components of what is left.

use crate::grid::{Cell, Grid, GridGeometry};

/// Per cell, whether the robot (a disc of `radius_m`) may be anywhere in it: the cell is free and every
/// point of it is at least `radius_m` from every occupied or unknown cell (and from outside the grid, which
/// counts as unknown). Unknown space is never traversable.
///
/// Exact on the grid: a cell is blocked when the smallest distance between its square and a non-free
/// square is below `radius_m`. Per axis the gap between squares `d` cells apart is `max(|d| − 1, 0)`, so
/// the blocked offsets are a 3 × 3 square dilated by a disc: first every non-free cell is grown by its 8
/// neighbours (set `D`), then a cell is blocked when a cell of `D` lies at centre distance below the
/// radius. The second step runs per row (distance to the nearest `D` cell along the row, two sweeps)
/// and then over a vertical window of ±radius rows, O(cells × radius).
pub(crate) fn inflate(grid: &Grid, radius_m: f64) -> Vec<bool> {
    let g = *grid.geometry();
    // Only what has been seen can be traversable: inflate the rectangle holding it, one unknown cell
    // around it so none of it lies on the rectangle's edge (outside a grid counts as unknown, so the
    // rectangle on its own inflates as the whole grid does).
    let Some(known) = grid.known_bounds() else {
        return vec![false; g.len()];
    };
    let r = known.grown(1, g.width, g.height);
    if r.size() == (g.width, g.height) {
        return inflate_whole(grid, radius_m);
    }
    let (rw, rh) = r.size();
    let cells = grid.cells();
    let part: Vec<Cell> = (r.y0..r.y1)
        .flat_map(|y| cells[y * g.width + r.x0..y * g.width + r.x1].iter().copied())
        .collect();
    let Ok(part) = Grid::new(rw, rh, g.resolution_m, g.origin_m, part) else {
        return inflate_whole(grid, radius_m);
    };
    let inflated = inflate_whole(&part, radius_m);
    let mut traversable = vec![false; g.len()];
    for (y, row) in (r.y0..r.y1).zip(inflated.chunks_exact(rw)) {
        traversable[y * g.width + r.x0..y * g.width + r.x1].copy_from_slice(row);
    }
    traversable
}

/// [`inflate`] over every cell of `grid`.
fn inflate_whole(grid: &Grid, radius_m: f64) -> Vec<bool> {
    let g = *grid.geometry();
    let (w, h) = (g.width, g.height);
    let reach = radius_m.max(0.0) / g.resolution_m;
    let cells = grid.cells();
    let mut traversable: Vec<bool> = cells.iter().map(|&c| c == Cell::Free).collect();
    if reach <= 0.0 {
        return traversable;
    }
    // D: non-free cells and their 8-neighbours, with outside the grid non-free. Row pass, then column pass.
    let mut grown_x = vec![false; w * h];
    for (row_in, row_out) in traversable.chunks_exact(w).zip(grown_x.chunks_exact_mut(w)) {
        for x in 0..w {
            let left = x == 0 || !row_in[x - 1];
            let right = x + 1 == w || !row_in[x + 1];
            row_out[x] = !row_in[x] || left || right;
        }
    }
    let mut grown = vec![false; w * h];
    for y in 0..h {
        let here = &grown_x[y * w..(y + 1) * w];
        let out = &mut grown[y * w..(y + 1) * w];
        if y == 0 || y + 1 == h {
            out.fill(true);
            continue;
        }
        let (below, above) = (&grown_x[(y - 1) * w..y * w], &grown_x[(y + 1) * w..(y + 2) * w]);
        for x in 0..w {
            out[x] = here[x] | below[x] | above[x];
        }
    }
    // Per row: distance along x (cells, centre to centre) to the nearest D cell, saturated at `cap`.
    let k = reach.ceil() as usize;
    let cap = u16::try_from(k + 1).unwrap_or(u16::MAX);
    let mut along = vec![cap; w * h];
    for (row, d_row) in along.chunks_exact_mut(w).zip(grown.chunks_exact(w)) {
        let mut last = cap;
        for x in 0..w {
            last = if d_row[x] {
                0
            } else {
                last.saturating_add(1).min(cap)
            };
            row[x] = last;
        }
        let mut last = cap;
        for x in (0..w).rev() {
            last = if d_row[x] {
                0
            } else {
                last.saturating_add(1).min(cap)
            };
            row[x] = row[x].min(last);
        }
    }
    // limit[dy]: a D cell `dx` cells along row y ± dy blocks when dx < limit[dy] (dx² + dy² < reach²).
    let reach_sq = reach * reach;
    let limit: Vec<u16> = (0..=k)
        .map(|dy| {
            let dy = dy as f64;
            (0..=k + 1)
                .take_while(|&dx| (dx as f64).powi(2) + dy * dy < reach_sq)
                .count() as u16
        })
        .collect();
    // The border cells are in D (outside is non-free), and outside cells are farther from any cell than
    // the border, so the window over the grid's own rows covers them.
    for y in 0..h {
        let out = &mut traversable[y * w..(y + 1) * w];
        for (dy, &lim) in limit.iter().enumerate() {
            if lim == 0 {
                break;
            }
            for yy in [y.checked_sub(dy), (dy > 0 && y + dy < h).then_some(y + dy)]
                .into_iter()
                .flatten()
            {
                let src = &along[yy * w..(yy + 1) * w];
                for x in 0..w {
                    out[x] &= src[x] >= lim;
                }
            }
        }
    }
    traversable
}

/// Labels the 4-connected components of traversable cells: 0 for blocked cells, 1, 2, … otherwise.
/// 4-connectivity matches [`crate::line::supercover`], whose visited cells are 4-neighbours. Works on runs
/// of traversable cells per row, joined to the overlapping runs of the row below by union-find.
pub(crate) fn label_components(g: &GridGeometry, traversable: &[bool]) -> Vec<u32> {
    let w = g.width;
    // Runs as (row, x0, x1) with x1 exclusive; row_start[y] indexes the first run of row y.
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    let mut row_start = Vec::with_capacity(g.height + 1);
    for (y, row) in traversable.chunks_exact(w).enumerate() {
        row_start.push(runs.len());
        let mut x = 0;
        while x < w {
            if row[x] {
                let x0 = x;
                while x < w && row[x] {
                    x += 1;
                }
                runs.push((y, x0, x));
            } else {
                x += 1;
            }
        }
    }
    row_start.push(runs.len());
    let mut parent: Vec<usize> = (0..runs.len()).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for y in 1..g.height {
        let (below, here) = (row_start[y - 1]..row_start[y], row_start[y]..row_start[y + 1]);
        let mut j = below.start;
        for i in here {
            let (_, x0, x1) = runs[i];
            while j < below.end && runs[j].2 <= x0 {
                j += 1;
            }
            let mut k = j;
            while k < below.end && runs[k].1 < x1 {
                let (a, b) = (find(&mut parent, i), find(&mut parent, k));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
                k += 1;
            }
        }
    }
    let mut labels = vec![0u32; traversable.len()];
    let mut label_of_root = vec![0u32; runs.len()];
    let mut next = 0u32;
    for (i, &(y, x0, x1)) in runs.iter().enumerate() {
        let root = find(&mut parent, i);
        if label_of_root[root] == 0 {
            next += 1;
            label_of_root[root] = next;
        }
        labels[y * w + x0..y * w + x1].fill(label_of_root[root]);
    }
    labels
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]
    use super::*;
    use crate::grid::Point2;

    fn render(grid: &Grid, t: &[bool]) -> String {
        let g = grid.geometry();
        (0..g.height)
            .rev()
            .map(|y| {
                (0..g.width)
                    .map(|x| if t[g.index((x, y))] { '.' } else { 'x' })
                    .collect::<String>()
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn a_single_obstacle_blocks_its_disc_and_the_border_band() {
        let mut text = vec![vec!['.'; 11]; 11];
        text[5][5] = '#';
        let text: String = text.iter().map(|r| r.iter().collect::<String>() + "\n").collect();
        let grid = Grid::from_ascii(&text, 1.0, Point2::new(0.0, 0.0)).unwrap();
        // radius 1.2 cells: offsets (2, 1) (gap 1) are blocked, (2, 2) (gap 1.41) and (3, 0) (gap 2) are
        // not; the border band is 2 cells.
        let t = inflate(&grid, 1.2);
        let expected = "\
xxxxxxxxxxx
xxxxxxxxxxx
xx.......xx
xx..xxx..xx
xx.xxxxx.xx
xx.xxxxx.xx
xx.xxxxx.xx
xx..xxx..xx
xx.......xx
xxxxxxxxxxx
xxxxxxxxxxx";
        assert_eq!(render(&grid, &t).replace('\n', "|"), expected.replace('\n', "|"));
    }

    /// The definition, brute force: blocked when any non-free square (outside included) is nearer than
    /// the radius to the cell's square.
    fn reference(grid: &Grid, radius_m: f64) -> Vec<bool> {
        let g = grid.geometry();
        let (w, h) = (g.width as i64, g.height as i64);
        let r = radius_m / g.resolution_m;
        let gap = |d: i64| (d.abs() as f64 - 1.0).max(0.0);
        (0..g.len())
            .map(|i| {
                let (x, y) = g.cell_of_index(i);
                let (x, y) = (x as i64, y as i64);
                let k = r.ceil() as i64 + 2;
                grid.cells()[i] == Cell::Free
                    && (-k..=k).all(|dy| {
                        (-k..=k).all(|dx| {
                            let (px, py) = (x + dx, y + dy);
                            let non_free = !(px >= 0 && py >= 0 && px < w && py < h)
                                || grid.cells()[(py * w + px) as usize] != Cell::Free;
                            !non_free || gap(dx).hypot(gap(dy)) >= r
                        })
                    })
            })
            .collect()
    }

    /// A seeded linear congruential generator's high bits.
    fn lcg(seed: u64) -> impl FnMut() -> u32 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        }
    }

    /// A cell drawn from a random number: 10 % occupied, 10 % unknown, the rest free.
    fn random_cell(draw: u32) -> Cell {
        match draw % 10 {
            0 => Cell::Occupied,
            1 => Cell::Unknown,
            _ => Cell::Free,
        }
    }

    #[test]
    fn a_seen_patch_in_unknown_space_matches_the_definition() {
        // The seen part is inflated on its own rectangle; the answer must be the whole grid's.
        let mut next = lcg(777);
        for case in 0..60 {
            let (w, h) = (8 + next() as usize % 30, 8 + next() as usize % 20);
            let (pw, ph) = (1 + next() as usize % (w - 2), 1 + next() as usize % (h - 2));
            let (px, py) = (next() as usize % (w - pw + 1), next() as usize % (h - ph + 1));
            let mut grid = Grid::filled(w, h, 0.05, Point2::new(3.0, -1.0), Cell::Unknown).unwrap();
            for y in py..py + ph {
                for x in px..px + pw {
                    grid.set((x, y), random_cell(next()));
                }
            }
            let radius_m = f64::from(next() % 300) / 1000.0;
            assert_eq!(
                inflate(&grid, radius_m),
                reference(&grid, radius_m),
                "case {case}, patch {pw}×{ph} at ({px}, {py}) of {w}×{h}, radius {radius_m}"
            );
        }
    }

    #[test]
    fn matches_the_definition_on_random_grids() {
        let mut next = lcg(12345);
        for case in 0..60 {
            let (w, h) = (1 + next() as usize % 23, 1 + next() as usize % 17);
            let cells = (0..w * h).map(|_| random_cell(next())).collect();
            let grid = Grid::new(w, h, 0.05, Point2::new(-1.0, 2.0), cells).unwrap();
            let radius_m = f64::from(next() % 300) / 1000.0;
            assert_eq!(
                inflate(&grid, radius_m),
                reference(&grid, radius_m),
                "case {case}, radius {radius_m}"
            );
        }
    }

    #[test]
    fn components_match_a_flood_fill() {
        let mut next = lcg(777);
        for _ in 0..40 {
            let (w, h) = (1 + next() as usize % 30, 1 + next() as usize % 30);
            let traversable: Vec<bool> = (0..w * h).map(|_| !next().is_multiple_of(3)).collect();
            let g = *Grid::filled(w, h, 1.0, Point2::new(0.0, 0.0), Cell::Free)
                .unwrap()
                .geometry();
            let labels = label_components(&g, &traversable);
            for a in 0..w * h {
                assert_eq!(labels[a] == 0, !traversable[a]);
                if !traversable[a] {
                    continue;
                }
                // Flood fill from a; same label exactly on the cells it reaches.
                let mut seen = vec![false; w * h];
                let mut stack = vec![a];
                seen[a] = true;
                while let Some(i) = stack.pop() {
                    let (x, y) = (i % w, i / w);
                    let mut near = Vec::new();
                    if x > 0 {
                        near.push(i - 1);
                    }
                    if x + 1 < w {
                        near.push(i + 1);
                    }
                    if y > 0 {
                        near.push(i - w);
                    }
                    if y + 1 < h {
                        near.push(i + w);
                    }
                    for j in near {
                        if traversable[j] && !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
                for b in 0..w * h {
                    assert_eq!(seen[b], traversable[b] && labels[b] == labels[a]);
                }
            }
        }
    }

    #[test]
    fn unknown_is_never_traversable_and_components_split_at_walls() {
        let grid = Grid::from_ascii(
            "\
.....#.....
.....#.....
.....?.....",
            1.0,
            Point2::new(0.0, 0.0),
        )
        .unwrap();
        let t = inflate(&grid, 0.0);
        assert!(!t[grid.geometry().index((5, 0))]);
        let labels = label_components(grid.geometry(), &t);
        let l = |x, y| labels[grid.geometry().index((x, y))];
        assert_ne!(l(1, 1), 0);
        assert_ne!(l(1, 1), l(9, 1));
        assert_eq!(l(9, 1), l(8, 0));
    }
}
