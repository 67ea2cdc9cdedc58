//! Procedurally generated explored homes (rooms, walls with doorways, furniture, unseen patches), for the
//! planner's benchmark and tests and for anyone who needs a plausible grid without a simulator.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::GridError;
use crate::grid::{Cell, Grid, Point2};

/// What kind of home to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct HomeSpec {
    /// Seed: the same spec gives the same home.
    pub seed: u64,
    /// Side of the square home, metres (outer walls included).
    pub side_m: f64,
    /// Cell size, metres.
    pub resolution_m: f64,
    /// Rooms are split until no side exceeds this, metres.
    pub max_room_m: f64,
    /// Wall thickness, metres.
    pub wall_m: f64,
    /// Doorway width, metres.
    pub door_m: f64,
    /// Furniture blocks per room, at most.
    pub furniture_per_room: usize,
    /// Unknown patches (unseen corners, under furniture) per room, at most.
    pub unknown_per_room: usize,
    /// Unknown margin around the outer walls, metres (the world beyond the walls was never seen).
    pub margin_m: f64,
}

impl Default for HomeSpec {
    fn default() -> Self {
        Self {
            seed: 1,
            side_m: 25.0,
            resolution_m: 0.05,
            max_room_m: 6.0,
            wall_m: 0.1,
            door_m: 0.9,
            furniture_per_room: 3,
            unknown_per_room: 2,
            margin_m: 0.5,
        }
    }
}

/// A generated home.
#[derive(Debug, Clone)]
pub struct Home {
    /// The grid: free floor, occupied walls and furniture, unknown outside and in unseen patches.
    pub grid: Grid,
    /// Each room's interior as (min corner, max corner), map frame.
    pub rooms: Vec<(Point2, Point2)>,
}

/// A rectangle of cells, `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

/// Generates a home: a square of outer walls split recursively into rooms, one doorway per dividing wall
/// (so every room is reachable), furniture kept off the walls and doorways, unseen patches, and unknown
/// space around it all. The grid's origin is (0, 0). Errors when the spec asks for a grid that cannot be
/// built (too large, bad resolution).
pub fn home(spec: &HomeSpec) -> Result<Home, GridError> {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let res = spec.resolution_m;
    let cells = |m: f64| (m / res).round().max(1.0) as usize;
    let margin = cells(spec.margin_m);
    let side = cells(spec.side_m) + 2 * margin;
    let wall = cells(spec.wall_m);
    let door = cells(spec.door_m);
    let mut grid = Grid::filled(side, side, res, Point2::new(0.0, 0.0), Cell::Unknown)?;
    let fill = |grid: &mut Grid, r: Rect, c: Cell| {
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                grid.set((x, y), c);
            }
        }
    };
    let outer = Rect {
        x0: margin,
        y0: margin,
        x1: side - margin,
        y1: side - margin,
    };
    fill(&mut grid, outer, Cell::Occupied);
    let inner = Rect {
        x0: outer.x0 + wall,
        y0: outer.y0 + wall,
        x1: outer.x1.saturating_sub(wall),
        y1: outer.y1.saturating_sub(wall),
    };
    fill(&mut grid, inner, Cell::Free);
    if inner.x1 <= inner.x0 || inner.y1 <= inner.y0 {
        return Ok(Home {
            grid,
            rooms: Vec::new(),
        });
    }
    // Split rooms; remember doorways so later walls do not run into them.
    let max_room = cells(spec.max_room_m);
    let mut doors: Vec<Rect> = Vec::new();
    let mut todo = vec![inner];
    let mut rooms = Vec::new();
    while let Some(r) = todo.pop() {
        let (w, h) = (r.x1 - r.x0, r.y1 - r.y0);
        if w.max(h) <= max_room || w.min(h) < 2 * door {
            rooms.push(r);
            continue;
        }
        let vertical = w >= h;
        let span = if vertical { w } else { h };
        let lo = span * 2 / 5;
        let hi = span * 3 / 5;
        let mut at = lo + rng.random_range(0..=(hi - lo));
        for _ in 0..16 {
            let candidate = lo + rng.random_range(0..=(hi - lo));
            let wall_rect = if vertical {
                Rect {
                    x0: r.x0 + candidate,
                    y0: r.y0.saturating_sub(wall),
                    x1: r.x0 + candidate + wall,
                    y1: r.y1 + wall,
                }
            } else {
                Rect {
                    x0: r.x0.saturating_sub(wall),
                    y0: r.y0 + candidate,
                    x1: r.x1 + wall,
                    y1: r.y0 + candidate + wall,
                }
            };
            at = candidate;
            if !doors.iter().any(|d| overlaps(d, &wall_rect, 4)) {
                break;
            }
        }
        let along = if vertical { h } else { w };
        let door_at = wall + rng.random_range(0..=along.saturating_sub(door + 2 * wall));
        let (wall_rect, door_rect, a, b);
        if vertical {
            wall_rect = Rect {
                x0: r.x0 + at,
                y0: r.y0,
                x1: r.x0 + at + wall,
                y1: r.y1,
            };
            door_rect = Rect {
                x0: r.x0 + at,
                y0: r.y0 + door_at,
                x1: r.x0 + at + wall,
                y1: r.y0 + door_at + door,
            };
            a = Rect { x1: r.x0 + at, ..r };
            b = Rect {
                x0: r.x0 + at + wall,
                ..r
            };
        } else {
            wall_rect = Rect {
                x0: r.x0,
                y0: r.y0 + at,
                x1: r.x1,
                y1: r.y0 + at + wall,
            };
            door_rect = Rect {
                x0: r.x0 + door_at,
                y0: r.y0 + at,
                x1: r.x0 + door_at + door,
                y1: r.y0 + at + wall,
            };
            a = Rect { y1: r.y0 + at, ..r };
            b = Rect {
                y0: r.y0 + at + wall,
                ..r
            };
        }
        fill(&mut grid, wall_rect, Cell::Occupied);
        fill(&mut grid, door_rect, Cell::Free);
        doors.push(door_rect);
        todo.push(a);
        todo.push(b);
    }
    // Furniture and unseen patches, kept `keep` cells off the walls and away from doorways so that every
    // room stays connected for a robot of up to 0.25 m radius.
    let keep = cells(0.6);
    for r in &rooms {
        let (w, h) = (r.x1 - r.x0, r.y1 - r.y0);
        if w <= 2 * keep + 2 || h <= 2 * keep + 2 {
            continue;
        }
        let place = |rng: &mut ChaCha8Rng, min_m: f64, max_m: f64| {
            let bw = cells(min_m + rng.random::<f64>() * (max_m - min_m)).min(w - 2 * keep - 1);
            let bh = cells(min_m + rng.random::<f64>() * (max_m - min_m)).min(h - 2 * keep - 1);
            let x0 = r.x0 + keep + rng.random_range(0..=(w - 2 * keep - bw));
            let y0 = r.y0 + keep + rng.random_range(0..=(h - 2 * keep - bh));
            Rect {
                x0,
                y0,
                x1: x0 + bw,
                y1: y0 + bh,
            }
        };
        let furniture = rng.random_range(0..=spec.furniture_per_room);
        for _ in 0..furniture {
            let b = place(&mut rng, 0.4, 1.6);
            if !doors.iter().any(|d| overlaps(d, &b, keep * 2)) {
                fill(&mut grid, b, Cell::Occupied);
            }
        }
        let unknown = rng.random_range(0..=spec.unknown_per_room);
        for _ in 0..unknown {
            let b = place(&mut rng, 0.2, 0.7);
            if !doors.iter().any(|d| overlaps(d, &b, keep * 2)) {
                fill(&mut grid, b, Cell::Unknown);
            }
        }
    }
    let g = *grid.geometry();
    let rooms = rooms
        .iter()
        .map(|r| (g.center_of((r.x0, r.y0)), g.center_of((r.x1 - 1, r.y1 - 1))))
        .collect();
    Ok(Home { grid, rooms })
}

/// Whether two rectangles come within `gap` cells of each other.
fn overlaps(a: &Rect, b: &Rect, gap: usize) -> bool {
    a.x0 < b.x1 + gap && b.x0 < a.x1 + gap && a.y0 < b.y1 + gap && b.y0 < a.y1 + gap
}
