//! The visibility graph: nodes just outside the convex corners of the obstacles, inflated by the robot's
//! radius, and an edge wherever the straight segment between two nodes crosses only traversable cells.

use crate::graph::{WeightedGraph, edge_cost};
use crate::grid::{Cell, CellIx, CellRect, Grid, GridGeometry};
use crate::line::supercover;

/// The four diagonal directions, as bits of [`Node::directions`].
const DIAGONALS: [(i64, i64); 4] = [(1, 1), (-1, 1), (-1, -1), (1, -1)];

/// A graph node: a traversable cell just outside one or more convex obstacle corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Node {
    /// The node's cell; the node sits at its centre.
    pub cell: CellIx,
    /// Bit `k` set: the node lies outside a corner whose free side faces `DIAGONALS[k]`.
    pub directions: u8,
    /// The connected component (of traversable cells) the node is in.
    pub label: u32,
}

impl Node {
    /// Whether the line through this node along `v` (cell units) is tangent to one of its corners: a
    /// shortest path bends only around an obstacle it touches, so a segment that points into the corner's
    /// quadrant (or straight away from it) is never part of one. A straight line through a corner
    /// whose obstacle occupies the quadrant opposite `(dx, dy)` is tangent iff `(vx·dx)·(vy·dy) ≤ 0`.
    pub(crate) fn tangent(&self, v: [f64; 2]) -> bool {
        DIAGONALS.iter().enumerate().any(|(k, &(dx, dy))| {
            self.directions & (1 << k) != 0 && (v[0] * dx as f64) * (v[1] * dy as f64) <= 0.0
        })
    }
}

/// How nodes are placed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NodeRules {
    /// Robot radius, metres.
    pub radius_m: f64,
    /// Extra distance beyond the radius, metres.
    pub corner_offset_m: f64,
    /// Bucket edge for merging nearby nodes, metres.
    pub merge_m: f64,
    /// Most nodes kept; the merge bucket doubles until the count fits.
    pub max_nodes: usize,
}

/// Nodes plus the corner-to-corner edges; start and goal edges are added per query by the planner.
#[derive(Debug, Clone)]
pub(crate) struct VisibilityGraph {
    pub nodes: Vec<Node>,
    pub graph: WeightedGraph,
    /// Corners found before merging (obstacle corners and pocket corners).
    pub corners: usize,
}

/// Whether the segment between two points (continuous cell coordinates) crosses only traversable cells.
pub(crate) fn segment_clear(g: &GridGeometry, traversable: &[bool], a: [f64; 2], b: [f64; 2]) -> bool {
    supercover(a, b, |x, y| {
        g.contains(x, y) && traversable[y as usize * g.width + x as usize]
    })
}

/// Finds the node cells: for every convex corner of the non-free space (a non-free cell whose two
/// orthogonal neighbours and diagonal neighbour towards `(dx, dy)` are free), walk outwards along the
/// diagonal to the first traversable cell whose square is at least `radius_m + corner_offset_m` from the
/// corner cell along *each* axis. That is the corner of the obstacle grown by the robot's clearance, where
/// a shortest path bends around it; being clear along each axis (not only along the diagonal) means the
/// two nodes of one obstacle side see each other along that side, which a node on the rounded corner of
/// a disc inflation would not.
fn corner_nodes(grid: &Grid, traversable: &[bool], labels: &[u32], rules: &NodeRules) -> (Vec<Node>, usize) {
    let g = *grid.geometry();
    let w = g.width;
    let cells = grid.cells();
    let free = |x: i64, y: i64| g.contains(x, y) && cells[y as usize * w + x as usize] == Cell::Free;
    let reach_cells = (rules.radius_m + rules.corner_offset_m).max(0.0) / g.resolution_m;
    // Cell k along the diagonal is k − 1 cells clear of the corner cell along each axis.
    let k_first = reach_cells.ceil() as i64 + 1;
    let k_last = k_first + 2;
    let mut found: Vec<(usize, u8)> = Vec::new();
    // A corner cell has a free neighbour: it lies within one cell of what has been seen.
    let Some(seen) = grid.known_bounds().map(|r| r.grown(1, w, g.height)) else {
        return (Vec::new(), 0);
    };
    for (y, row) in cells.chunks_exact(w).enumerate().take(seen.y1).skip(seen.y0) {
        let y = y as i64;
        for xu in seen.x0..seen.x1 {
            // Fast path, over the row's slice: a corner cell is non-free with a free neighbour along x.
            let free_at = |x: usize| row[x] == Cell::Free;
            if free_at(xu) || !((xu > 0 && free_at(xu - 1)) || (xu + 1 < w && free_at(xu + 1))) {
                continue;
            }
            let x = xu as i64;
            for (bit, &(dx, dy)) in DIAGONALS.iter().enumerate() {
                if !(free(x + dx, y) && free(x, y + dy) && free(x + dx, y + dy)) {
                    continue;
                }
                let node = (k_first..=k_last)
                    .map(|k| (x + k * dx, y + k * dy))
                    .find(|&(px, py)| g.contains(px, py) && traversable[py as usize * w + px as usize]);
                if let Some((px, py)) = node {
                    found.push((py as usize * w + px as usize, 1 << bit));
                }
            }
        }
    }
    let obstacle_corners = found.len();
    let pocket = pocket_corners(&g, traversable, &found, rules, seen);
    let corners = obstacle_corners + pocket.len();
    // Obstacle-corner nodes first, so a bucket shared with a pocket corner keeps the better-placed node.
    found.extend(pocket);
    let mut merge_m = rules.merge_m.max(g.resolution_m);
    loop {
        let nodes = merge(&g, &found, labels, merge_m);
        if nodes.len() <= rules.max_nodes.max(1) {
            return (nodes, corners);
        }
        merge_m *= 2.0;
    }
}

/// Convex corners of the *blocked* region itself (a traversable cell whose diagonal neighbour is blocked
/// while the two cells beside it are traversable) that no obstacle-corner node within `radius_m +
/// corner_offset_m + merge_m` sees. Most blocked corners are the staircase of an obstacle corner
/// rounded by inflation and are covered by that corner's node; the rest bound pockets made by several
/// obstacles' clearance or by the edge of the map, which no single obstacle corner describes.
fn pocket_corners(
    g: &GridGeometry,
    traversable: &[bool],
    obstacle: &[(usize, u8)],
    rules: &NodeRules,
    seen: CellRect,
) -> Vec<(usize, u8)> {
    let (w, h) = (g.width as i64, g.height as i64);
    let ok = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && traversable[(y * w + x) as usize];
    let suppress_cells = ((rules.radius_m + rules.corner_offset_m + rules.merge_m) / g.resolution_m).max(1.0);
    // Obstacle-corner nodes bucketed by the suppression distance, so each test looks at 3 × 3 buckets.
    let bucket = suppress_cells.ceil() as usize;
    let (bw, bh) = (g.width.div_ceil(bucket), g.height.div_ceil(bucket));
    let mut buckets: Vec<Vec<(usize, usize)>> = vec![Vec::new(); bw * bh];
    for &(index, _) in obstacle {
        let (x, y) = g.cell_of_index(index);
        buckets[(y / bucket) * bw + x / bucket].push((x, y));
    }
    let near_obstacle_node = |x: usize, y: usize| {
        let (bx, by) = (x / bucket, y / bucket);
        (by.saturating_sub(1)..=(by + 1).min(bh - 1)).any(|cy| {
            (bx.saturating_sub(1)..=(bx + 1).min(bw - 1)).any(|cx| {
                buckets[cy * bw + cx].iter().any(|&(nx, ny)| {
                    let (dx, dy) = (nx as f64 - x as f64, ny as f64 - y as f64);
                    dx * dx + dy * dy <= suppress_cells * suppress_cells
                        && segment_clear(g, traversable, centre((nx, ny)), centre((x, y)))
                })
            })
        })
    };
    let mut out = Vec::new();
    let all_ok = vec![true; g.width];
    // Pocket corners are traversable cells, and those lie in what has been seen.
    for y in seen.y0 as i64..seen.y1 as i64 {
        let row = |yy: i64| {
            if yy >= 0 && yy < h {
                &traversable[yy as usize * g.width..(yy as usize + 1) * g.width]
            } else {
                &all_ok[..0]
            }
        };
        let (below, here, above) = (row(y - 1), row(y), row(y + 1));
        for x in seen.x0 as i64..seen.x1 as i64 {
            let xu = x as usize;
            if !here[xu] {
                continue;
            }
            // Fast path: all four diagonal neighbours traversable (outside counts as blocked).
            let diag_ok = |r: &[bool]| xu > 0 && xu + 1 < r.len() && r[xu - 1] && r[xu + 1];
            if diag_ok(below) && diag_ok(above) {
                continue;
            }
            for (bit, &(dx, dy)) in DIAGONALS.iter().enumerate() {
                // Blocked towards (−dx, −dy): the free side, and the bit, face (dx, dy).
                if !ok(x - dx, y - dy)
                    && ok(x - dx, y)
                    && ok(x, y - dy)
                    && !near_obstacle_node(xu, y as usize)
                {
                    out.push(((y * w + x) as usize, 1 << bit));
                }
            }
        }
    }
    out
}

/// Keeps the first node per square bucket of `merge_m`, OR-ing the corner directions of those merged into
/// it (a looser tangency test only adds candidate edges, never removes a needed one).
fn merge(g: &GridGeometry, found: &[(usize, u8)], labels: &[u32], merge_m: f64) -> Vec<Node> {
    let bucket_cells = ((merge_m / g.resolution_m).round() as usize).max(1);
    let bw = g.width.div_ceil(bucket_cells);
    let bh = g.height.div_ceil(bucket_cells);
    let mut bucket_node: Vec<u32> = vec![u32::MAX; bw * bh];
    let mut nodes: Vec<Node> = Vec::new();
    for &(index, dir) in found {
        let (x, y) = g.cell_of_index(index);
        let b = (y / bucket_cells) * bw + x / bucket_cells;
        let label = labels[index];
        match bucket_node[b] {
            u32::MAX => {
                bucket_node[b] = nodes.len() as u32;
                nodes.push(Node {
                    cell: (x, y),
                    directions: dir,
                    label,
                });
            }
            n if nodes[n as usize].label == label => nodes[n as usize].directions |= dir,
            _ => {}
        }
    }
    nodes
}

/// Centre of a cell in continuous cell coordinates.
pub(crate) fn centre(cell: CellIx) -> [f64; 2] {
    [cell.0 as f64 + 0.5, cell.1 as f64 + 0.5]
}

impl VisibilityGraph {
    /// Builds nodes and corner-to-corner edges.
    pub(crate) fn build(grid: &Grid, traversable: &[bool], labels: &[u32], rules: &NodeRules) -> Self {
        let g = *grid.geometry();
        let (nodes, corners) = corner_nodes(grid, traversable, labels, rules);
        let mut graph = WeightedGraph::with_nodes(nodes.len());
        let centres: Vec<[f64; 2]> = nodes.iter().map(|n| centre(n.cell)).collect();
        for i in 0..nodes.len() {
            for j in (i + 1)..nodes.len() {
                if nodes[i].label != nodes[j].label {
                    continue;
                }
                let (a, b) = (centres[i], centres[j]);
                let v = [b[0] - a[0], b[1] - a[1]];
                if !nodes[i].tangent(v) || !nodes[j].tangent(v) {
                    continue;
                }
                if segment_clear(&g, traversable, a, b) {
                    let length_m = v[0].hypot(v[1]) * g.resolution_m;
                    graph.add_edge(i, j, edge_cost(length_m));
                }
            }
        }
        Self {
            nodes,
            graph,
            corners,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]
    use super::*;
    use crate::grid::Point2;
    use crate::inflate::{inflate, label_components};

    #[test]
    fn a_box_in_a_room_gets_one_node_outside_each_corner() {
        let grid = Grid::from_ascii(
            "\
##############
#............#
#............#
#............#
#.....##.....#
#.....##.....#
#............#
#............#
#............#
##############",
            1.0,
            Point2::new(0.0, 0.0),
        )
        .unwrap();
        let t = inflate(&grid, 0.5);
        let labels = label_components(grid.geometry(), &t);
        let rules = NodeRules {
            radius_m: 0.5,
            corner_offset_m: 0.0,
            merge_m: 1.0,
            max_nodes: 100,
        };
        let vg = VisibilityGraph::build(&grid, &t, &labels, &rules);
        let mut cells: Vec<CellIx> = vg.nodes.iter().map(|n| n.cell).collect();
        cells.sort_unstable();
        // The box occupies x 6..=7, y 4..=5; a node must not touch it even at a corner, so it sits two
        // cells out along each diagonal. The room's corners are concave and get none.
        assert_eq!(cells, vec![(4, 2), (4, 7), (9, 2), (9, 7)]);
        // Around a convex box, each node sees the two nodes on its sides, not the one diagonally across.
        assert_eq!(vg.graph.edge_count(), 4);
    }

    #[test]
    fn tangency_of_a_corner() {
        let n = Node {
            cell: (0, 0),
            directions: 1, // free side towards (+1, +1): obstacle in the (-, -) quadrant
            label: 1,
        };
        assert!(n.tangent([1.0, 0.0]));
        assert!(n.tangent([1.0, -1.0]));
        assert!(!n.tangent([1.0, 1.0]));
        assert!(!n.tangent([-1.0, -2.0]));
    }
}
