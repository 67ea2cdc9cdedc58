//! Furniture, room by room: the robot's start first, then each room's pieces by its use, a dining
//! table with chairs where people eat, and distractors by floor area.
//!
//! Every placement is tried at a few poses and kept only when it fits: inside its room, clear of
//! walls, door keep-out zones and other furniture, and leaving every room reachable from the start
//! on the occupancy grid grown by the passage clearance. What each piece looks like is
//! [`super::catalogue`]'s; the bare rooms are [`super::layout`]'s.

use crate::appearance::AppearanceDomain;
use crate::class::{DistractorKind, ObjectClass, ObjectKind};
use crate::geometry::{Footprint, Pose2, Prism};
use crate::rng::Rng;

use super::catalogue::build_object;
use super::config::SceneConfig;
use super::elements::{Object, Part, RoomKind};
use super::layout::Layout;
use super::occupancy::{OccupancyGrid, rooms_reached};

const COUCH: ObjectKind = ObjectKind::Target(ObjectClass::Couch);
const TV: ObjectKind = ObjectKind::Target(ObjectClass::Tv);
const BED: ObjectKind = ObjectKind::Target(ObjectClass::Bed);
const TOILET: ObjectKind = ObjectKind::Target(ObjectClass::Toilet);
const PLANT: ObjectKind = ObjectKind::Target(ObjectClass::PottedPlant);
const DINING_TABLE: ObjectKind = ObjectKind::Target(ObjectClass::DiningTable);
const CABINET: ObjectKind = ObjectKind::Distractor(DistractorKind::Cabinet);
const SHELF: ObjectKind = ObjectKind::Distractor(DistractorKind::Shelf);
const CHAIR: ObjectKind = ObjectKind::Distractor(DistractorKind::Chair);

/// A furnished home: where the robot starts and the furniture, `objects[i].instance_id == i + 1`.
#[derive(Debug, Clone)]
pub(super) struct Furnished {
    /// Where the robot starts.
    pub start: Pose2,
    /// Furniture.
    pub objects: Vec<Object>,
}

/// Furnishes `layout` from the stream `seed`.
pub(super) fn furnish(layout: &Layout, cfg: &SceneConfig, seed: u64) -> Furnished {
    let mut furnisher = Furnisher::new(layout, cfg, seed);
    furnisher.run();
    Furnished {
        start: furnisher.start,
        objects: furnisher.objects,
    }
}

/// Places furniture room by room, keeping doors clear and every room reachable.
struct Furnisher<'a> {
    layout: &'a Layout,
    rng: Rng,
    passage_clearance_m: f64,
    wall_thickness_m: f64,
    distractors_per_10m2: f64,
    /// Walls and the furniture placed so far, grown by the passage clearance.
    inflated: OccupancyGrid,
    /// Door keep-out rectangles, and the start's disk once it is chosen.
    keep_out: Vec<Footprint>,
    start: Pose2,
    objects: Vec<Object>,
}

/// Where to put a piece: back against a wall, or free standing.
#[derive(Debug, Clone, Copy)]
enum Placement {
    AgainstWall,
    Free,
    /// Facing a point from a distance range (couch facing the tv).
    Facing([f64; 2], f64, f64),
}

impl<'a> Furnisher<'a> {
    fn new(layout: &'a Layout, cfg: &SceneConfig, seed: u64) -> Self {
        let inflated = OccupancyGrid::of_footprints(
            layout.bounds_m,
            cfg.grid_resolution_m,
            cfg.passage_clearance_m,
            layout.walls.iter().map(|w| &w.footprint),
        );
        let keep_out = layout
            .doors
            .iter()
            .map(|d| {
                let (hx, hy) = if d.wall_along_x {
                    (d.width_m / 2.0 + 0.2, 0.8)
                } else {
                    (0.8, d.width_m / 2.0 + 0.2)
                };
                Footprint::Rect {
                    cx_m: d.center_m[0],
                    cy_m: d.center_m[1],
                    hx_m: hx,
                    hy_m: hy,
                    yaw_rad: 0.0,
                }
            })
            .collect();
        Self {
            layout,
            rng: Rng::new(seed),
            passage_clearance_m: cfg.passage_clearance_m,
            wall_thickness_m: cfg.wall_thickness_m,
            distractors_per_10m2: cfg.distractors_per_10m2,
            inflated,
            keep_out,
            start: Pose2::default(),
            objects: Vec::new(),
        }
    }

    fn run(&mut self) {
        self.place_start();
        let layout = self.layout;
        let rooms = &layout.rooms;
        let has_kitchen = rooms.iter().any(|r| r.kind == RoomKind::Kitchen);
        for (room, r) in rooms.iter().enumerate() {
            let area = r.area_m2();
            match r.kind {
                RoomKind::LivingRoom => self.living_room(room, area),
                RoomKind::Kitchen => self.kitchen(room),
                RoomKind::Bedroom => self.bedroom(room),
                RoomKind::Bathroom => self.bathroom(room),
                RoomKind::Office => self.office(room),
                RoomKind::Corridor => {
                    let plants = i64::from(self.rng.chance(0.5));
                    self.plants(room, plants);
                }
            }
            if r.kind == RoomKind::Kitchen || (r.kind == RoomKind::LivingRoom && !has_kitchen) {
                self.dining(room);
            }
            if r.kind != RoomKind::Corridor {
                self.distractors(room, area);
            }
        }
    }

    /// The start: a free spot near the living-room centre (or the first room's), kept clear of
    /// furniture.
    fn place_start(&mut self) {
        let rooms = &self.layout.rooms;
        let start_room = rooms
            .iter()
            .position(|r| r.kind == RoomKind::LivingRoom)
            .unwrap_or(0);
        let centre = rooms[start_room].center();
        let start_xy = self.free_spot_near(centre);
        self.start = Pose2::new(
            start_xy[0],
            start_xy[1],
            self.rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        );
        self.keep_out.push(Footprint::Disk {
            cx_m: start_xy[0],
            cy_m: start_xy[1],
            radius_m: 0.5,
        });
    }

    /// A tv on a wall, a couch facing it, a second couch in a large room, one or two plants.
    fn living_room(&mut self, room: usize, area: f64) {
        let tv = self.place(room, TV, Placement::AgainstWall);
        let couch_at = match tv {
            Some(i) => Placement::Facing([self.objects[i].pose.x_m, self.objects[i].pose.y_m], 1.8, 3.2),
            None => Placement::AgainstWall,
        };
        if self.place(room, COUCH, couch_at).is_none() {
            self.place(room, COUCH, Placement::AgainstWall);
        }
        if area > 18.0 && self.rng.chance(0.3) {
            self.place(room, COUCH, Placement::AgainstWall);
        }
        let plants = self.rng.int(1, 2);
        self.plants(room, plants);
    }

    /// One to three cabinets, perhaps a plant.
    fn kitchen(&mut self, room: usize) {
        for _ in 0..self.rng.int(1, 3) {
            self.place(room, CABINET, Placement::AgainstWall);
        }
        let plants = self.rng.int(0, 1);
        self.plants(room, plants);
    }

    /// A bed, sometimes a tv and a plant.
    fn bedroom(&mut self, room: usize) {
        self.place(room, BED, Placement::AgainstWall);
        if self.rng.chance(0.4) {
            self.place(room, TV, Placement::AgainstWall);
        }
        let plants = i64::from(self.rng.chance(0.4));
        self.plants(room, plants);
    }

    /// A toilet, sometimes a cabinet and a plant.
    fn bathroom(&mut self, room: usize) {
        self.place(room, TOILET, Placement::AgainstWall);
        if self.rng.chance(0.5) {
            self.place(room, CABINET, Placement::AgainstWall);
        }
        let plants = i64::from(self.rng.chance(0.3));
        self.plants(room, plants);
    }

    /// A shelf, sometimes a couch, a tv and a plant.
    fn office(&mut self, room: usize) {
        self.place(room, SHELF, Placement::AgainstWall);
        if self.rng.chance(0.3) {
            self.place(room, COUCH, Placement::AgainstWall);
        }
        if self.rng.chance(0.3) {
            self.place(room, TV, Placement::AgainstWall);
        }
        let plants = self.rng.int(0, 1);
        self.plants(room, plants);
    }

    /// A free-standing dining table with chairs around it.
    fn dining(&mut self, room: usize) {
        if let Some(t) = self.place(room, DINING_TABLE, Placement::Free) {
            self.chairs_around(room, t);
        }
    }

    /// About `distractors_per_10m2` per 10 m² of chairs, cabinets, shelves and lamps.
    fn distractors(&mut self, room: usize, area: f64) {
        let expected = self.distractors_per_10m2 * area / 10.0;
        let count = (expected + self.rng.range(-0.5, 0.5)).round().max(0.0) as usize;
        for _ in 0..count {
            let d = [
                DistractorKind::Chair,
                DistractorKind::Cabinet,
                DistractorKind::Shelf,
                DistractorKind::Lamp,
            ][self.rng.weighted(&[0.3, 0.25, 0.25, 0.2])];
            let how = if matches!(d, DistractorKind::Chair | DistractorKind::Lamp) {
                Placement::Free
            } else {
                Placement::AgainstWall
            };
            self.place(room, ObjectKind::Distractor(d), how);
        }
    }

    fn plants(&mut self, room: usize, count: i64) {
        for _ in 0..count {
            let how = if self.rng.chance(0.6) {
                Placement::AgainstWall
            } else {
                Placement::Free
            };
            self.place(room, PLANT, how);
        }
    }

    fn chairs_around(&mut self, room: usize, table: usize) {
        let t = self.objects[table].clone();
        let n = self.rng.int(2, 4);
        let sides = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)];
        for &(sx, sy) in sides.iter().take(n as usize) {
            let chair_depth = 0.5;
            let off_x = sx * (t.size_m[0] / 2.0 + chair_depth / 2.0 + 0.05);
            let off_y = sy * (t.size_m[1] / 2.0 + chair_depth / 2.0 + 0.05);
            let p = t.pose.transform([off_x, off_y]);
            // The chair faces the table: its front (+x) points back at the table centre.
            let yaw = (t.pose.y_m - p[1]).atan2(t.pose.x_m - p[0]) + self.rng.range(-0.15, 0.15);
            let pose = Pose2::new(p[0], p[1], yaw);
            self.try_put(room, CHAIR, pose);
        }
    }

    fn free_spot_near(&mut self, c: [f64; 2]) -> [f64; 2] {
        for ring in 0..40 {
            let rad = f64::from(ring) * 0.1;
            for k in 0..16 {
                let a = f64::from(k) * std::f64::consts::TAU / 16.0;
                let p = [c[0] + rad * a.cos(), c[1] + rad * a.sin()];
                if let Some((ix, iy)) = self.inflated.cell(p)
                    && !self.inflated.is_occupied(ix, iy)
                {
                    return p;
                }
            }
        }
        c
    }

    /// Tries a few poses for `kind` in `room`; returns the object index when placed.
    fn place(&mut self, room: usize, kind: ObjectKind, how: Placement) -> Option<usize> {
        let seed = self.rng.next_u64();
        let (size, _) = build_object(kind, seed);
        for _ in 0..40 {
            let pose = self.draw_pose(room, kind, how, size);
            if let Some(i) = self.put_with_seed(room, kind, pose, seed) {
                return Some(i);
            }
        }
        None
    }

    /// One candidate pose for a piece of `size` placed `how` in `room`.
    fn draw_pose(&mut self, room: usize, kind: ObjectKind, how: Placement, size: [f64; 3]) -> Pose2 {
        let rect = self.layout.rooms[room].rect_m;
        let inner = self.wall_thickness_m / 2.0 + 0.03;
        let (x0, y0, x1, y1) = (rect[0] + inner, rect[1] + inner, rect[2] - inner, rect[3] - inner);
        match how {
            Placement::AgainstWall => {
                let side = self.rng.int(0, 3);
                let gap = self.rng.range(0.01, 0.05) + size[0] / 2.0;
                let jitter = self.rng.range(-0.04, 0.04);
                match side {
                    0 => Pose2::new(x0 + gap, self.rng.range(y0, y1), jitter),
                    1 => Pose2::new(x1 - gap, self.rng.range(y0, y1), std::f64::consts::PI + jitter),
                    2 => Pose2::new(
                        self.rng.range(x0, x1),
                        y0 + gap,
                        std::f64::consts::FRAC_PI_2 + jitter,
                    ),
                    _ => Pose2::new(
                        self.rng.range(x0, x1),
                        y1 - gap,
                        -std::f64::consts::FRAC_PI_2 + jitter,
                    ),
                }
            }
            Placement::Free => {
                let yaw = if kind == DINING_TABLE {
                    f64::from(self.rng.int(0, 3) as i32) * std::f64::consts::FRAC_PI_2
                        + self.rng.range(-0.2, 0.2)
                } else {
                    self.rng.range(-std::f64::consts::PI, std::f64::consts::PI)
                };
                Pose2::new(self.rng.range(x0, x1), self.rng.range(y0, y1), yaw)
            }
            Placement::Facing(target, dmin, dmax) => {
                let a = self.rng.range(-std::f64::consts::PI, std::f64::consts::PI);
                let d = self.rng.range(dmin, dmax);
                let p = [target[0] + d * a.cos(), target[1] + d * a.sin()];
                Pose2::new(
                    p[0],
                    p[1],
                    (target[1] - p[1]).atan2(target[0] - p[0]) + self.rng.range(-0.1, 0.1),
                )
            }
        }
    }

    fn try_put(&mut self, room: usize, kind: ObjectKind, pose: Pose2) -> Option<usize> {
        let seed = self.rng.next_u64();
        self.put_with_seed(room, kind, pose, seed)
    }

    /// Adds the object if it fits (see [`Furnisher::fits`]) and every room stays reachable from
    /// the start.
    fn put_with_seed(&mut self, room: usize, kind: ObjectKind, pose: Pose2, seed: u64) -> Option<usize> {
        let (size, local_parts) = build_object(kind, seed);
        let bounds = Footprint::Rect {
            cx_m: pose.x_m,
            cy_m: pose.y_m,
            hx_m: size[0] / 2.0,
            hy_m: size[1] / 2.0,
            yaw_rad: pose.yaw_rad,
        };
        if !self.fits(room, &bounds) {
            return None;
        }
        let parts: Vec<Part> = local_parts
            .iter()
            .map(|p| Part {
                prism: Prism {
                    footprint: p.prism.footprint.placed(&pose),
                    ..p.prism
                },
                role: p.role,
            })
            .collect();
        let before = self.inflated.clone();
        for p in &parts {
            self.inflated.mark(&p.prism.footprint, self.passage_clearance_m);
        }
        if !self.all_rooms_reachable() {
            self.inflated = before;
            return None;
        }
        let instance_id = u16::try_from(self.objects.len() + 1).ok()?;
        self.objects.push(Object {
            instance_id,
            kind,
            room,
            pose,
            size_m: size,
            parts,
            appearance: AppearanceDomain::home().object(kind, seed),
        });
        Some(self.objects.len() - 1)
    }

    /// Whether a piece with bounding rectangle `bounds` lies inside `room` and clear of walls,
    /// door keep-out zones and the furniture placed so far.
    fn fits(&self, room: usize, bounds: &Footprint) -> bool {
        let rect = self.layout.rooms[room].rect_m;
        let inner = self.wall_thickness_m / 2.0 + 0.005;
        let inside = bounds.outline().iter().all(|p| {
            p[0] > rect[0] + inner
                && p[0] < rect[2] - inner
                && p[1] > rect[1] + inner
                && p[1] < rect[3] - inner
        });
        inside
            && !self
                .layout
                .walls
                .iter()
                .any(|w| w.footprint.overlaps(bounds, 0.005))
            && !self.keep_out.iter().any(|k| k.overlaps(bounds, 0.0))
            && !self.objects.iter().any(|o| o.bounds().overlaps(bounds, 0.04))
    }

    fn all_rooms_reachable(&self) -> bool {
        let Some(seen) = self.inflated.reachable_from([self.start.x_m, self.start.y_m]) else {
            return false;
        };
        rooms_reached(&self.inflated, &seen, &self.layout.rooms)
            .iter()
            .all(|r| *r)
    }
}
