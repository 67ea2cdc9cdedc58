//! The bare home: floor plan, room uses, doors and walls, from the scene seed's own stream.
//!
//! Rooms come from a binary space partition, or as two rows along a corridor; doors from a spanning
//! tree over room adjacency (corridor doors first) plus a few extra; walls from room edges merged per
//! line with the door gaps cut. Furniture is [`super::furnish`]'s.

use crate::geometry::{Footprint, Prism};
use crate::rng::{self, Rng};

use super::config::SceneConfig;
use super::elements::{Door, Room, RoomKind};

/// Rooms, doors and walls of a home, before furniture.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    /// `[min_x, min_y, max_x, max_y]` of the outer wall centre lines (m).
    pub bounds_m: [f64; 4],
    /// Rooms.
    pub rooms: Vec<Room>,
    /// Doorways.
    pub doors: Vec<Door>,
    /// Wall solids (floor to ceiling).
    pub walls: Vec<Prism>,
}

/// Lays out the home for `seed`.
pub(super) fn lay_out(seed: u64, cfg: &SceneConfig) -> Layout {
    let mut r = Rng::new(rng::hash(&[seed, 0x6c61_796f]));
    let n_rooms = r.int(cfg.rooms_min as i64, cfg.rooms_max as i64) as usize;
    let (rects, corridor) = floor_plan(&mut r, n_rooms, cfg);
    let kinds = room_kinds(&rects, corridor);
    let rooms: Vec<Room> = rects
        .iter()
        .zip(&kinds)
        .map(|(rect, kind)| Room {
            kind: *kind,
            rect_m: *rect,
        })
        .collect();
    let bounds_m = rects.iter().fold(
        [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
        |b, r| [b[0].min(r[0]), b[1].min(r[1]), b[2].max(r[2]), b[3].max(r[3])],
    );
    let doors = place_doors(&mut r, &rooms, corridor, cfg);
    let walls = build_walls(&rooms, &doors, cfg);
    Layout {
        bounds_m,
        rooms,
        doors,
        walls,
    }
}

type Rect = [f64; 4];

fn round_dm(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

/// Room rectangles and the index of the corridor, if any.
fn floor_plan(r: &mut Rng, n_rooms: usize, cfg: &SceneConfig) -> (Vec<Rect>, Option<usize>) {
    let area: f64 = (0..n_rooms)
        .map(|_| r.range(cfg.room_area_m2[0], cfg.room_area_m2[1]))
        .sum();
    if n_rooms >= 4 && r.chance(cfg.corridor_probability) {
        let rects = corridor_plan(r, n_rooms, area, cfg);
        let corridor = rects.len() - 1;
        return (rects, Some(corridor));
    }
    (partition_plan(r, n_rooms, area, cfg.room_min_side_m), None)
}

/// Two rows of rooms, one on each side of a corridor running along x; the corridor comes last.
fn corridor_plan(r: &mut Rng, n_rooms: usize, area: f64, cfg: &SceneConfig) -> Vec<Rect> {
    let min_side = cfg.room_min_side_m;
    let n_low = n_rooms / 2;
    let n_high = n_rooms - n_low;
    let depth_low = round_dm(r.range(min_side + 0.4, min_side + 2.4));
    let depth_high = round_dm(r.range(min_side + 0.4, min_side + 2.4));
    let length = round_dm((area / (depth_low + depth_high)).max(n_high as f64 * (min_side + 0.4)));
    let cw = cfg.corridor_width_m;
    let mut rects = Vec::new();
    for (n, y0, y1) in [
        (n_low, 0.0, depth_low),
        (n_high, depth_low + cw, depth_low + cw + depth_high),
    ] {
        let cuts = split_line(r, 0.0, length, n, min_side);
        for w in cuts.windows(2) {
            rects.push([w[0], y0, w[1], y1]);
        }
    }
    rects.push([0.0, depth_low, length, depth_low + cw]);
    rects
}

/// One rectangle of about `area` split into `n_rooms` (binary space partition: the largest piece
/// that can be split, across its longer side); fewer when no piece can be split any more.
fn partition_plan(r: &mut Rng, n_rooms: usize, area: f64, min_side: f64) -> Vec<Rect> {
    let aspect = r.range(1.0, 1.6);
    let width = round_dm((area * aspect).sqrt().max(2.0 * min_side + 0.4));
    let height = round_dm((area / width).max(min_side + 0.4));
    let mut rects = vec![[0.0, 0.0, width, height]];
    while rects.len() < n_rooms {
        // Split the largest rectangle that can be split along its longer side.
        let mut order: Vec<usize> = (0..rects.len()).collect();
        order.sort_by(|a, b| rect_area(&rects[*b]).total_cmp(&rect_area(&rects[*a])));
        let Some(&i) = order.iter().find(|&&i| {
            let rr = rects[i];
            (rr[2] - rr[0]).max(rr[3] - rr[1]) >= 2.0 * min_side
        }) else {
            break;
        };
        let rr = rects[i];
        let along_x = rr[2] - rr[0] >= rr[3] - rr[1];
        let (lo, hi) = if along_x { (rr[0], rr[2]) } else { (rr[1], rr[3]) };
        let lo_cut = lo + min_side;
        let hi_cut = hi - min_side;
        let mid = round_dm(
            r.range(lo_cut.min(hi_cut), hi_cut.max(lo_cut))
                .clamp(lo_cut, hi_cut),
        );
        let (a, b) = if along_x {
            ([rr[0], rr[1], mid, rr[3]], [mid, rr[1], rr[2], rr[3]])
        } else {
            ([rr[0], rr[1], rr[2], mid], [rr[0], mid, rr[2], rr[3]])
        };
        rects[i] = a;
        rects.push(b);
    }
    rects
}

/// `n + 1` cut positions from `lo` to `hi`, pieces at least `min` long.
fn split_line(r: &mut Rng, lo: f64, hi: f64, n: usize, min: f64) -> Vec<f64> {
    let weights: Vec<f64> = (0..n).map(|_| r.range(0.7, 1.3)).collect();
    let total: f64 = weights.iter().sum();
    let free = (hi - lo) - n as f64 * min;
    let mut cuts = vec![lo];
    let mut x = lo;
    for (k, w) in weights.iter().enumerate() {
        x += min + free * w / total;
        cuts.push(if k + 1 == n { hi } else { round_dm(x) });
    }
    cuts
}

fn rect_area(r: &Rect) -> f64 {
    (r[2] - r[0]) * (r[3] - r[1])
}

fn room_kinds(rects: &[Rect], corridor: Option<usize>) -> Vec<RoomKind> {
    let mut order: Vec<usize> = (0..rects.len()).filter(|i| Some(*i) != corridor).collect();
    order.sort_by(|a, b| {
        rect_area(&rects[*b])
            .total_cmp(&rect_area(&rects[*a]))
            .then(a.cmp(b))
    });
    let plan: &[RoomKind] = match order.len() {
        0 | 1 => &[RoomKind::LivingRoom],
        2 => &[RoomKind::LivingRoom, RoomKind::Bedroom],
        3 => &[RoomKind::LivingRoom, RoomKind::Bedroom, RoomKind::Bathroom],
        4 => &[
            RoomKind::LivingRoom,
            RoomKind::Kitchen,
            RoomKind::Bedroom,
            RoomKind::Bathroom,
        ],
        5 => &[
            RoomKind::LivingRoom,
            RoomKind::Kitchen,
            RoomKind::Bedroom,
            RoomKind::Bedroom,
            RoomKind::Bathroom,
        ],
        _ => &[
            RoomKind::LivingRoom,
            RoomKind::Kitchen,
            RoomKind::Bedroom,
            RoomKind::Office,
            RoomKind::Bedroom,
            RoomKind::Bathroom,
        ],
    };
    let mut kinds = vec![RoomKind::Corridor; rects.len()];
    for (rank, &i) in order.iter().enumerate() {
        kinds[i] = plan.get(rank).copied().unwrap_or(RoomKind::Office);
    }
    kinds
}

/// The shared wall segment of two rooms: (wall along x, line coordinate, lo, hi).
fn shared_edge(a: &Rect, b: &Rect) -> Option<(bool, f64, f64, f64)> {
    let eps = 1e-6;
    for (ya, yb) in [(a[3], b[1]), (a[1], b[3])] {
        if (ya - yb).abs() < eps {
            let lo = a[0].max(b[0]);
            let hi = a[2].min(b[2]);
            if hi > lo {
                return Some((true, ya, lo, hi));
            }
        }
    }
    for (xa, xb) in [(a[2], b[0]), (a[0], b[2])] {
        if (xa - xb).abs() < eps {
            let lo = a[1].max(b[1]);
            let hi = a[3].min(b[3]);
            if hi > lo {
                return Some((false, xa, lo, hi));
            }
        }
    }
    None
}

/// A wall edge two rooms share that is long enough for a door: the rooms and
/// (wall along x, line coordinate, lo, hi).
type DoorEdge = (usize, usize, (bool, f64, f64, f64));

/// Doors: a spanning tree over the rooms' shared edges plus extra ones, each at a random spot
/// along its edge.
fn place_doors(r: &mut Rng, rooms: &[Room], corridor: Option<usize>, cfg: &SceneConfig) -> Vec<Door> {
    let edges = door_edges(rooms, cfg);
    let chosen = choose_door_edges(r, &edges, rooms, corridor, cfg.extra_door_probability);
    let mut doors = Vec::new();
    for (k, &(i, j, (along_x, line, lo, hi))) in edges.iter().enumerate() {
        if !chosen[k] {
            continue;
        }
        let half = (cfg.door_width_m + cfg.wall_thickness_m) / 2.0 + 0.2;
        let c = r.range(lo + half, hi - half);
        let center_m = if along_x { [c, line] } else { [line, c] };
        doors.push(Door {
            rooms: [i, j],
            center_m,
            width_m: cfg.door_width_m,
            wall_along_x: along_x,
        });
    }
    doors
}

/// Every pair of rooms whose shared edge fits a door with its frame and some wall on each side.
fn door_edges(rooms: &[Room], cfg: &SceneConfig) -> Vec<DoorEdge> {
    let n = rooms.len();
    let need = cfg.door_width_m + cfg.wall_thickness_m + 0.4;
    let mut edges = Vec::new();
    for i in 0..n {
        for j in (i + 1)..n {
            if let Some(e) = shared_edge(&rooms[i].rect_m, &rooms[j].rect_m)
                && e.3 - e.2 >= need
            {
                edges.push((i, j, e));
            }
        }
    }
    edges
}

/// Which edges get a door: a spanning tree grown from the corridor (or the living room) in random
/// edge order, then each other edge with probability `extra_probability`.
fn choose_door_edges(
    r: &mut Rng,
    edges: &[DoorEdge],
    rooms: &[Room],
    corridor: Option<usize>,
    extra_probability: f64,
) -> Vec<bool> {
    let root = corridor.unwrap_or_else(|| {
        rooms
            .iter()
            .position(|x| x.kind == RoomKind::LivingRoom)
            .unwrap_or(0)
    });
    let mut joined = vec![false; rooms.len()];
    joined[root] = true;
    let mut chosen = vec![false; edges.len()];
    loop {
        let frontier: Vec<usize> = (0..edges.len())
            .filter(|&k| joined[edges[k].0] != joined[edges[k].1])
            .collect();
        if frontier.is_empty() {
            break;
        }
        // Prefer corridor doors so every room along it opens onto it.
        let corridor_first: Vec<usize> = frontier
            .iter()
            .copied()
            .filter(|&k| Some(edges[k].0) == corridor || Some(edges[k].1) == corridor)
            .collect();
        let pool = if corridor_first.is_empty() {
            &frontier
        } else {
            &corridor_first
        };
        let k = pool[r.int(0, pool.len() as i64 - 1) as usize];
        chosen[k] = true;
        joined[edges[k].0] = true;
        joined[edges[k].1] = true;
    }
    for c in &mut chosen {
        if !*c && r.chance(extra_probability) {
            *c = true;
        }
    }
    chosen
}

/// Wall segments on one line: (runs along x, line coordinate, spans along the line).
type WallLine = (bool, f64, Vec<(f64, f64)>);

/// Floor-to-ceiling walls on every room edge, merged per line, with the door gaps cut.
fn build_walls(rooms: &[Room], doors: &[Door], cfg: &SceneConfig) -> Vec<Prism> {
    let t = cfg.wall_thickness_m;
    let mut walls = Vec::new();
    for (along_x, line, spans) in wall_lines(rooms) {
        let merged = cut_door_gaps(merge_spans(spans), doors, along_x, line, t);
        for (a, b) in merged {
            walls.push(wall(along_x, line, a, b, t, cfg.wall_height_m));
        }
    }
    walls
}

/// Every room edge, grouped by the line it lies on.
fn wall_lines(rooms: &[Room]) -> Vec<WallLine> {
    let mut lines: Vec<WallLine> = Vec::new();
    let mut add = |along_x: bool, line: f64, lo: f64, hi: f64| {
        if let Some(entry) = lines
            .iter_mut()
            .find(|e| e.0 == along_x && (e.1 - line).abs() < 1e-6)
        {
            entry.2.push((lo, hi));
        } else {
            lines.push((along_x, line, vec![(lo, hi)]));
        }
    };
    for room in rooms {
        let [x0, y0, x1, y1] = room.rect_m;
        add(true, y0, x0, x1);
        add(true, y1, x0, x1);
        add(false, x0, y0, y1);
        add(false, x1, y0, y1);
    }
    lines
}

/// Overlapping or touching spans of one line joined.
fn merge_spans(mut spans: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut merged: Vec<(f64, f64)> = Vec::new();
    for s in spans {
        match merged.last_mut() {
            Some(last) if s.0 <= last.1 + 1e-6 => last.1 = last.1.max(s.1),
            _ => merged.push(s),
        }
    }
    merged
}

/// The spans of one wall line with the gap of every door on it (door width plus the wall
/// thickness) cut out.
fn cut_door_gaps(
    mut spans: Vec<(f64, f64)>,
    doors: &[Door],
    along_x: bool,
    line: f64,
    thickness_m: f64,
) -> Vec<(f64, f64)> {
    for d in doors.iter().filter(|d| d.wall_along_x == along_x) {
        let (dl, dc) = if along_x {
            (d.center_m[1], d.center_m[0])
        } else {
            (d.center_m[0], d.center_m[1])
        };
        if (dl - line).abs() > 1e-6 {
            continue;
        }
        let g0 = dc - (d.width_m + thickness_m) / 2.0;
        let g1 = dc + (d.width_m + thickness_m) / 2.0;
        spans = spans
            .into_iter()
            .flat_map(|(a, b)| [(a, b.min(g0)), (a.max(g1), b)])
            .filter(|(a, b)| b - a > 1e-6)
            .collect();
    }
    spans
}

/// The wall solid over `a..b` on a line, grown by half the thickness at each end so corners close.
fn wall(along_x: bool, line: f64, a: f64, b: f64, thickness_m: f64, height_m: f64) -> Prism {
    let t = thickness_m;
    let half_len = (b - a) / 2.0 + t / 2.0;
    let c = (a + b) / 2.0;
    let footprint = if along_x {
        Footprint::Rect {
            cx_m: c,
            cy_m: line,
            hx_m: half_len,
            hy_m: t / 2.0,
            yaw_rad: 0.0,
        }
    } else {
        Footprint::Rect {
            cx_m: line,
            cy_m: c,
            hx_m: t / 2.0,
            hy_m: half_len,
            yaw_rad: 0.0,
        }
    };
    Prism {
        footprint,
        z0_m: 0.0,
        z1_m: height_m,
    }
}
