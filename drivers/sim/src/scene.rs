//! Procedural homes: a seed becomes rooms, walls with doorways, corridors and furniture.
//!
//! Generation runs in stages, each from its own seeded stream: floor plan (rooms by binary space
//! partition, or two rows of rooms along a corridor), doors (a spanning tree over room adjacency
//! plus a few extra), walls (room edges merged per line, door gaps cut), furniture placed by room
//! type, and finally appearance from an [`AppearanceDomain`]. Every placement is checked against
//! walls, door keep-out zones and other furniture, and undone if it would cut a room off from the
//! robot's start (checked on the robot-radius-inflated occupancy grid).

use serde::{Deserialize, Serialize};

use crate::appearance::{AppearanceDomain, ObjectAppearance, StructureAppearance};
use crate::class::{DistractorKind, ObjectClass, ObjectKind};
use crate::error::SimError;
use crate::geometry::{Footprint, Pose2, Prism};
use crate::rng::{self, Rng};

/// Disjoint scene-seed ranges for training, validation and testing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneSplit {
    /// Seeds `0 .. 1_000_000`.
    Train,
    /// Seeds `1_000_000 .. 1_100_000`.
    Val,
    /// Seeds `1_100_000 .. 1_200_000`.
    Test,
}

impl SceneSplit {
    /// The half-open seed range of the split.
    #[must_use]
    pub fn range(self) -> std::ops::Range<u64> {
        match self {
            Self::Train => 0..1_000_000,
            Self::Val => 1_000_000..1_100_000,
            Self::Test => 1_100_000..1_200_000,
        }
    }

    /// The `index`-th scene seed of the split.
    ///
    /// # Errors
    /// [`SimError::SeedOutOfSplit`] when the split has fewer seeds than `index + 1`.
    pub fn seed(self, index: u64) -> Result<u64, SimError> {
        let r = self.range();
        let seed = r.start.checked_add(index).filter(|s| *s < r.end);
        seed.ok_or(SimError::SeedOutOfSplit {
            split: self,
            index,
            len: r.end - r.start,
        })
    }

    /// Which split a seed belongs to, if any.
    #[must_use]
    pub fn of(seed: u64) -> Option<Self> {
        [Self::Train, Self::Val, Self::Test]
            .into_iter()
            .find(|s| s.range().contains(&seed))
    }
}

/// What a room is used for; it decides the furniture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomKind {
    /// Couch, tv, plants, chairs; the dining table too when there is no kitchen.
    LivingRoom,
    /// Dining table with chairs, cabinets.
    Kitchen,
    /// Bed, sometimes a tv.
    Bedroom,
    /// Toilet.
    Bathroom,
    /// Chair, shelves, sometimes a couch or a tv.
    Office,
    /// A passage joining rooms.
    Corridor,
}

/// A room: an axis-aligned rectangle between wall centre lines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// Use of the room.
    pub kind: RoomKind,
    /// `[min_x, min_y, max_x, max_y]` of the wall centre lines (m).
    pub rect_m: [f64; 4],
}

impl Room {
    /// Centre (m).
    #[must_use]
    pub fn center(&self) -> [f64; 2] {
        [
            (self.rect_m[0] + self.rect_m[2]) / 2.0,
            (self.rect_m[1] + self.rect_m[3]) / 2.0,
        ]
    }

    /// Floor area between wall centre lines (m²).
    #[must_use]
    pub fn area_m2(&self) -> f64 {
        (self.rect_m[2] - self.rect_m[0]) * (self.rect_m[3] - self.rect_m[1])
    }

    /// Whether a point lies in the room's rectangle.
    #[must_use]
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.rect_m[0] && p[0] <= self.rect_m[2] && p[1] >= self.rect_m[1] && p[1] <= self.rect_m[3]
    }
}

/// A doorway: a gap in the wall between two rooms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Door {
    /// The two rooms it joins (indices into [`Scene::rooms`]).
    pub rooms: [usize; 2],
    /// Centre of the gap on the wall line (m).
    pub center_m: [f64; 2],
    /// Clear width of the gap (m).
    pub width_m: f64,
    /// True when the wall runs along x (the door is passed in the y direction).
    pub wall_along_x: bool,
}

/// Which material of its object a part wears.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartRole {
    /// The body.
    Main,
    /// Bedding, screen, foliage, cushions.
    Secondary,
}

/// One solid of an object, in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Part {
    /// The solid.
    pub prism: Prism,
    /// Its material.
    pub role: PartRole,
}

/// A piece of furniture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// Ground-truth instance id, `1..`, equal to the object's index + 1 (0 means "no object").
    pub instance_id: u16,
    /// Class or distractor kind.
    pub kind: ObjectKind,
    /// Index of the room it stands in.
    pub room: usize,
    /// Pose of the object frame: origin at the footprint centre on the floor, +x is its front.
    pub pose: Pose2,
    /// Bounding size in the object frame: `[depth along x, width along y, height]` (m).
    pub size_m: [f64; 3],
    /// The solids it is built from.
    pub parts: Vec<Part>,
    /// Its materials.
    pub appearance: ObjectAppearance,
}

impl Object {
    /// The bounding rectangle of the footprint in the world.
    #[must_use]
    pub fn bounds(&self) -> Footprint {
        Footprint::Rect {
            cx_m: self.pose.x_m,
            cy_m: self.pose.y_m,
            hx_m: self.size_m[0] / 2.0,
            hy_m: self.size_m[1] / 2.0,
            yaw_rad: self.pose.yaw_rad,
        }
    }

    /// Centre of the bounding box in the world (m).
    #[must_use]
    pub fn center_m(&self) -> [f64; 3] {
        [self.pose.x_m, self.pose.y_m, self.size_m[2] / 2.0]
    }
}

/// How homes are generated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Fewest rooms in a home, corridor not counted (at least 2).
    pub rooms_min: usize,
    /// Most rooms in a home, corridor not counted (at most 6).
    pub rooms_max: usize,
    /// Range of floor area per room used to size the home (m²).
    pub room_area_m2: [f64; 2],
    /// Shortest side a room may have (m).
    pub room_min_side_m: f64,
    /// Probability that a home of 4 or more rooms is laid out along a corridor.
    pub corridor_probability: f64,
    /// Corridor width between wall centre lines (m).
    pub corridor_width_m: f64,
    /// Wall height (m); also the ceiling height.
    pub wall_height_m: f64,
    /// Wall thickness (m).
    pub wall_thickness_m: f64,
    /// Clear width of a doorway (m).
    pub door_width_m: f64,
    /// Probability of a door between adjacent rooms beyond those the spanning tree needs.
    pub extra_door_probability: f64,
    /// Expected number of distractors per 10 m² of room floor.
    pub distractors_per_10m2: f64,
    /// Every room stays reachable from the start for a disk of this radius (m): the robot's
    /// radius plus the worst deviation of the path follower (0.18 + 0.19).
    pub passage_clearance_m: f64,
    /// Resolution of the occupancy grid used for reachability (m per cell).
    pub grid_resolution_m: f64,
    /// Appearance domain the materials are drawn from.
    pub appearance: AppearanceDomain,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            rooms_min: 2,
            rooms_max: 6,
            room_area_m2: [10.0, 20.0],
            room_min_side_m: 2.6,
            corridor_probability: 0.5,
            corridor_width_m: 1.4,
            wall_height_m: 2.5,
            wall_thickness_m: 0.1,
            door_width_m: 0.9,
            extra_door_probability: 0.3,
            distractors_per_10m2: 1.2,
            passage_clearance_m: 0.37,
            grid_resolution_m: 0.05,
            appearance: AppearanceDomain::home(),
        }
    }
}

impl SceneConfig {
    /// Checks ranges.
    ///
    /// # Errors
    /// [`SimError::Config`] naming the field, its value and what is allowed.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, value: String, allowed: &'static str| {
            Err(SimError::Config {
                field,
                value,
                allowed,
            })
        };
        if !(2..=6).contains(&self.rooms_min) || self.rooms_max < self.rooms_min || self.rooms_max > 6 {
            return bad(
                "scene.rooms_min/rooms_max",
                format!("{}..{}", self.rooms_min, self.rooms_max),
                "2 <= rooms_min <= rooms_max <= 6",
            );
        }
        if !(self.room_area_m2[0] >= 7.0
            && self.room_area_m2[1] >= self.room_area_m2[0]
            && self.room_area_m2[1] <= 60.0)
        {
            return bad(
                "scene.room_area_m2",
                format!("{:?}", self.room_area_m2),
                "7 <= lo <= hi <= 60",
            );
        }
        if !(2.0..=5.0).contains(&self.room_min_side_m) {
            return bad(
                "scene.room_min_side_m",
                self.room_min_side_m.to_string(),
                "2.0 ..= 5.0",
            );
        }
        if !(0.05..=0.3).contains(&self.wall_thickness_m) {
            return bad(
                "scene.wall_thickness_m",
                self.wall_thickness_m.to_string(),
                "0.05 ..= 0.3",
            );
        }
        if !(2.0..=4.0).contains(&self.wall_height_m) {
            return bad(
                "scene.wall_height_m",
                self.wall_height_m.to_string(),
                "2.0 ..= 4.0",
            );
        }
        if !(0.1..=0.6).contains(&self.passage_clearance_m) {
            return bad(
                "scene.passage_clearance_m",
                self.passage_clearance_m.to_string(),
                "0.1 ..= 0.6",
            );
        }
        if !(self.door_width_m >= 2.0 * self.passage_clearance_m + 0.1 && self.door_width_m <= 2.0) {
            return bad(
                "scene.door_width_m",
                self.door_width_m.to_string(),
                "2 * passage_clearance_m + 0.1 ..= 2.0",
            );
        }
        if !(self.corridor_width_m >= 2.0 * self.passage_clearance_m + 0.3 && self.corridor_width_m <= 3.0) {
            return bad(
                "scene.corridor_width_m",
                self.corridor_width_m.to_string(),
                "2 * passage_clearance_m + 0.3 ..= 3.0",
            );
        }
        if !(0.02..=0.2).contains(&self.grid_resolution_m) {
            return bad(
                "scene.grid_resolution_m",
                self.grid_resolution_m.to_string(),
                "0.02 ..= 0.2",
            );
        }
        for (field, p) in [
            ("scene.corridor_probability", self.corridor_probability),
            ("scene.extra_door_probability", self.extra_door_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(field, p.to_string(), "0 ..= 1");
            }
        }
        if !(0.0..=5.0).contains(&self.distractors_per_10m2) {
            return bad(
                "scene.distractors_per_10m2",
                self.distractors_per_10m2.to_string(),
                "0 ..= 5",
            );
        }
        Ok(())
    }
}

/// A home: rooms, doors, walls, furniture, the robot's start and the building's materials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The seed it was generated from.
    pub seed: u64,
    /// `[min_x, min_y, max_x, max_y]` of the outer wall centre lines (m).
    pub bounds_m: [f64; 4],
    /// Wall and ceiling height (m).
    pub wall_height_m: f64,
    /// Wall thickness (m).
    pub wall_thickness_m: f64,
    /// Rooms.
    pub rooms: Vec<Room>,
    /// Doorways.
    pub doors: Vec<Door>,
    /// Wall solids (floor to ceiling).
    pub walls: Vec<Prism>,
    /// Furniture, `objects[i].instance_id == i + 1`.
    pub objects: Vec<Object>,
    /// Where the robot starts.
    pub start: Pose2,
    /// Materials of walls, floor and ceiling.
    pub structure: StructureAppearance,
    /// Name of the appearance domain the materials came from.
    pub appearance_domain: String,
}

/// A top-down occupancy grid: a cell is occupied when any wall or furniture footprint covers its centre,
/// or (for [`OccupancyGrid::inflated`]) lies within a radius of one.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// World position of the corner of cell (0, 0) (m).
    pub origin_m: [f64; 2],
    /// Cell size (m).
    pub resolution_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Row-major (y then x) occupancy.
    pub occupied: Vec<bool>,
}

impl OccupancyGrid {
    fn empty(bounds_m: [f64; 4], resolution_m: f64) -> Self {
        let margin = 0.5;
        let origin_m = [bounds_m[0] - margin, bounds_m[1] - margin];
        let width = ((bounds_m[2] - bounds_m[0] + 2.0 * margin) / resolution_m).ceil() as usize;
        let height = ((bounds_m[3] - bounds_m[1] + 2.0 * margin) / resolution_m).ceil() as usize;
        Self {
            origin_m,
            resolution_m,
            width,
            height,
            occupied: vec![false; width * height],
        }
    }

    /// Cell containing world point `p`, if inside the grid.
    #[must_use]
    pub fn cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let ix = ((p[0] - self.origin_m[0]) / self.resolution_m).floor();
        let iy = ((p[1] - self.origin_m[1]) / self.resolution_m).floor();
        if ix < 0.0 || iy < 0.0 || ix >= self.width as f64 || iy >= self.height as f64 {
            return None;
        }
        Some((ix as usize, iy as usize))
    }

    /// World centre of cell `(ix, iy)`.
    #[must_use]
    pub fn center(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (ix as f64 + 0.5) * self.resolution_m,
            self.origin_m[1] + (iy as f64 + 0.5) * self.resolution_m,
        ]
    }

    /// Whether cell `(ix, iy)` is occupied (outside the grid counts as occupied).
    #[must_use]
    pub fn is_occupied(&self, ix: usize, iy: usize) -> bool {
        ix >= self.width || iy >= self.height || self.occupied[iy * self.width + ix]
    }

    /// Marks every cell whose centre lies within `radius_m` of `footprint`.
    fn mark(&mut self, footprint: &Footprint, radius_m: f64) {
        let bb = footprint.aabb();
        let lo = self.cell_clamped([bb[0] - radius_m, bb[1] - radius_m]);
        let hi = self.cell_clamped([bb[2] + radius_m, bb[3] + radius_m]);
        for iy in lo.1..=hi.1 {
            for ix in lo.0..=hi.0 {
                if footprint.distance(self.center(ix, iy)) <= radius_m {
                    self.occupied[iy * self.width + ix] = true;
                }
            }
        }
    }

    fn cell_clamped(&self, p: [f64; 2]) -> (usize, usize) {
        let ix = ((p[0] - self.origin_m[0]) / self.resolution_m)
            .floor()
            .clamp(0.0, (self.width - 1) as f64);
        let iy = ((p[1] - self.origin_m[1]) / self.resolution_m)
            .floor()
            .clamp(0.0, (self.height - 1) as f64);
        (ix as usize, iy as usize)
    }

    /// Cells reachable from `start` through free cells (4-connected); `None` when `start` is
    /// outside or occupied.
    #[must_use]
    pub fn reachable_from(&self, start: [f64; 2]) -> Option<Vec<bool>> {
        let (sx, sy) = self.cell(start)?;
        if self.is_occupied(sx, sy) {
            return None;
        }
        let mut seen = vec![false; self.width * self.height];
        let mut stack = vec![(sx, sy)];
        seen[sy * self.width + sx] = true;
        while let Some((x, y)) = stack.pop() {
            let mut visit = |nx: usize, ny: usize| {
                if nx < self.width && ny < self.height {
                    let i = ny * self.width + nx;
                    if !seen[i] && !self.occupied[i] {
                        seen[i] = true;
                        stack.push((nx, ny));
                    }
                }
            };
            visit(x + 1, y);
            visit(x.wrapping_sub(1), y);
            visit(x, y + 1);
            visit(x, y.wrapping_sub(1));
        }
        Some(seen)
    }
}

impl OccupancyGrid {
    /// A shortest 8-connected path of free cells from `from` to `to` (breadth first), returned as
    /// world points every `spacing_cells` cells plus the goal; `None` when either end is occupied
    /// or the goal cannot be reached.
    #[must_use]
    pub fn shortest_path(&self, from: [f64; 2], to: [f64; 2], spacing_cells: usize) -> Option<Vec<[f64; 2]>> {
        let (sx, sy) = self.cell(from)?;
        let (gx, gy) = self.cell(to)?;
        if self.is_occupied(sx, sy) || self.is_occupied(gx, gy) {
            return None;
        }
        let idx = |x: usize, y: usize| y * self.width + x;
        let mut parent = vec![usize::MAX; self.width * self.height];
        let mut queue = std::collections::VecDeque::new();
        parent[idx(sx, sy)] = idx(sx, sy);
        queue.push_back((sx, sy));
        while let Some((x, y)) = queue.pop_front() {
            if (x, y) == (gx, gy) {
                break;
            }
            for (dx, dy) in [
                (1i64, 0i64),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let nx = x as i64 + dx;
                let ny = y as i64 + dy;
                if nx < 0 || ny < 0 || nx >= self.width as i64 || ny >= self.height as i64 {
                    continue;
                }
                let (nx, ny) = (nx as usize, ny as usize);
                // No corner cutting: a diagonal move needs both side cells free.
                if self.is_occupied(nx, ny)
                    || self.is_occupied(nx, y)
                    || self.is_occupied(x, ny)
                    || parent[idx(nx, ny)] != usize::MAX
                {
                    continue;
                }
                parent[idx(nx, ny)] = idx(x, y);
                queue.push_back((nx, ny));
            }
        }
        if parent[idx(gx, gy)] == usize::MAX {
            return None;
        }
        let mut cells = vec![idx(gx, gy)];
        while let Some(&c) = cells.last() {
            let p = parent[c];
            if p == c {
                break;
            }
            cells.push(p);
        }
        cells.reverse();
        // Keep a waypoint at most `spacing_cells` along, earlier if the straight segment to it
        // would leave free cells (so following the segments never cuts a corner).
        let at = |c: usize| self.center(c % self.width, c / self.width);
        let step = spacing_cells.max(1);
        let mut out = Vec::new();
        let mut i = 0;
        while i + 1 < cells.len() {
            let mut j = (i + step).min(cells.len() - 1);
            while j > i + 1 && !self.segment_free(at(cells[i]), at(cells[j])) {
                j -= 1;
            }
            out.push(at(cells[j]));
            i = j;
        }
        out.push(to);
        Some(out)
    }

    /// Whether every cell along the segment `a`–`b` (sampled at a quarter cell) is free.
    #[must_use]
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / (self.resolution_m * 0.25)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let f = k as f64 / n as f64;
            let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
            self.cell(p).is_some_and(|(x, y)| !self.is_occupied(x, y))
        })
    }

    /// The free cell nearest to `p` within `max_m` (centre of the cell), if any.
    #[must_use]
    pub fn nearest_free(&self, p: [f64; 2], max_m: f64) -> Option<[f64; 2]> {
        let r = (max_m / self.resolution_m).ceil() as i64;
        let (cx, cy) = self.cell_clamped(p);
        let mut best: Option<(f64, [f64; 2])> = None;
        for dy in -r..=r {
            for dx in -r..=r {
                let x = cx as i64 + dx;
                let y = cy as i64 + dy;
                if x < 0
                    || y < 0
                    || x >= self.width as i64
                    || y >= self.height as i64
                    || self.is_occupied(x as usize, y as usize)
                {
                    continue;
                }
                let c = self.center(x as usize, y as usize);
                let d = (c[0] - p[0]).hypot(c[1] - p[1]);
                if d <= max_m && best.is_none_or(|b| d < b.0) {
                    best = Some((d, c));
                }
            }
        }
        best.map(|b| b.1)
    }
}

impl Scene {
    /// Generates the home for `seed`.
    ///
    /// # Errors
    /// [`SimError::Config`] when `config` is out of range.
    pub fn generate(seed: u64, config: &SceneConfig) -> Result<Self, SimError> {
        config.validate()?;
        let mut r = Rng::new(rng::hash(&[seed, 0x6c61_796f]));
        let n_rooms = r.int(config.rooms_min as i64, config.rooms_max as i64) as usize;
        let (rects, corridor) = floor_plan(&mut r, n_rooms, config);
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
        let doors = place_doors(&mut r, &rooms, corridor, config);
        let walls = build_walls(&rooms, &doors, config);
        let mut scene = Self {
            seed,
            bounds_m,
            wall_height_m: config.wall_height_m,
            wall_thickness_m: config.wall_thickness_m,
            rooms,
            doors,
            walls,
            objects: Vec::new(),
            start: Pose2::default(),
            structure: config.appearance.structure(seed),
            appearance_domain: config.appearance.name.clone(),
        };
        let mut furnish = Furnisher::new(&scene, config, rng::hash(&[seed, 0x6675_726e]));
        furnish.run(&mut scene);
        scene.restyle(&config.appearance);
        Ok(scene)
    }

    /// Redraws every material from `domain`, keeping the geometry.
    pub fn restyle(&mut self, domain: &AppearanceDomain) {
        self.structure = domain.structure(self.seed);
        for o in &mut self.objects {
            o.appearance = domain.object(o.kind, rng::hash(&[self.seed, u64::from(o.instance_id), 0x6170]));
        }
        self.appearance_domain = domain.name.clone();
    }

    /// The object with ground-truth instance id `id`.
    #[must_use]
    pub fn object(&self, id: u16) -> Option<&Object> {
        self.objects.get(usize::from(id).checked_sub(1)?)
    }

    /// The room containing point `p`, if any.
    #[must_use]
    pub fn room_at(&self, p: [f64; 2]) -> Option<usize> {
        self.rooms.iter().position(|r| r.contains(p))
    }

    /// Every solid footprint: walls first, then all object parts.
    pub fn footprints(&self) -> impl Iterator<Item = &Footprint> {
        self.walls.iter().map(|w| &w.footprint).chain(
            self.objects
                .iter()
                .flat_map(|o| o.parts.iter().map(|p| &p.prism.footprint)),
        )
    }

    /// Distance from `p` to the nearest wall or furniture footprint (m).
    #[must_use]
    pub fn clearance_m(&self, p: [f64; 2]) -> f64 {
        self.footprints()
            .map(|f| f.distance(p))
            .fold(f64::INFINITY, f64::min)
    }

    /// The top-down occupancy grid at `resolution_m`, every footprint grown by `radius_m`
    /// (0 for the plain footprints).
    #[must_use]
    pub fn occupancy(&self, resolution_m: f64, radius_m: f64) -> OccupancyGrid {
        let mut grid = OccupancyGrid::empty(self.bounds_m, resolution_m.max(0.01));
        for f in self.footprints() {
            grid.mark(f, radius_m.max(0.0));
        }
        grid
    }

    /// A scripted tour in legs: from the start to the reachable spot nearest the centre of every
    /// room in index order, then back; each leg ends at its stop. Planned on the occupancy grid
    /// grown by `clearance_m`, one waypoint about every 0.4 m. Rooms without a reachable spot are
    /// skipped.
    #[must_use]
    pub fn tour(&self, clearance_m: f64) -> Vec<Vec<[f64; 2]>> {
        self.tour_through(clearance_m, &[[0.5, 0.5]])
    }

    /// Like [`Scene::tour`], with one stop per entry of `room_points` in every room: each entry is
    /// a position as fractions of the room's extent (`[0.5, 0.5]` is the centre), and the stop is
    /// the reachable spot in the room nearest to it.
    #[must_use]
    pub fn tour_through(&self, clearance_m: f64, room_points: &[[f64; 2]]) -> Vec<Vec<[f64; 2]>> {
        let grid = self.occupancy(0.05, clearance_m);
        let start = [self.start.x_m, self.start.y_m];
        let Some(mut at) = grid.nearest_free(start, 0.5) else {
            return Vec::new();
        };
        let Some(seen) = grid.reachable_from(at) else {
            return Vec::new();
        };
        let mut stops = Vec::new();
        for room in &self.rooms {
            let r = room.rect_m;
            for f in room_points {
                let target = [r[0] + f[0] * (r[2] - r[0]), r[1] + f[1] * (r[3] - r[1])];
                let mut best: Option<(f64, [f64; 2])> = None;
                for iy in 0..grid.height {
                    for ix in 0..grid.width {
                        let p = grid.center(ix, iy);
                        if seen[iy * grid.width + ix] && room.contains(p) {
                            let d = (p[0] - target[0]).hypot(p[1] - target[1]);
                            if best.is_none_or(|b| d < b.0) {
                                best = Some((d, p));
                            }
                        }
                    }
                }
                stops.extend(best.map(|b| b.1));
            }
        }
        stops.push(at);
        let mut out = Vec::new();
        for stop in stops {
            if let Some(path) = grid.shortest_path(at, stop, 8) {
                out.push(path);
                at = stop;
            }
        }
        out
    }

    /// Writes the scene as pretty JSON.
    ///
    /// # Errors
    /// [`SimError::Io`] or [`SimError::SceneFormat`].
    pub fn save(&self, path: &std::path::Path) -> Result<(), SimError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| SimError::SceneFormat {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        std::fs::write(path, text).map_err(|e| SimError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// Reads a scene written by [`Scene::save`] and checks it.
    ///
    /// # Errors
    /// [`SimError::Io`], [`SimError::SceneFormat`] or [`SimError::InvalidScene`].
    pub fn load(path: &std::path::Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let scene: Self = serde_json::from_str(&text).map_err(|e| SimError::SceneFormat {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        scene.check()?;
        Ok(scene)
    }

    /// Structural checks a loaded file must pass: ids in order, rooms and objects inside the
    /// bounds, sizes finite and positive, at most `u16::MAX - 1` objects.
    ///
    /// # Errors
    /// [`SimError::InvalidScene`] naming the first problem.
    pub fn check(&self) -> Result<(), SimError> {
        let bad = |what: String| Err(SimError::InvalidScene { reason: what });
        if self.rooms.is_empty() || self.rooms.len() > 64 {
            return bad(format!("{} rooms, expected 1..=64", self.rooms.len()));
        }
        if self.walls.len() > 4096 || self.doors.len() > 1024 {
            return bad(format!(
                "{} walls and {} doors, at most 4096 and 1024",
                self.walls.len(),
                self.doors.len()
            ));
        }
        if self.objects.len() >= usize::from(u16::MAX) {
            return bad(format!(
                "{} objects, at most {}",
                self.objects.len(),
                u16::MAX - 1
            ));
        }
        let b = self.bounds_m;
        if !(b.iter().all(|v| v.is_finite())
            && b[2] > b[0]
            && b[3] > b[1]
            && b[2] - b[0] < 200.0
            && b[3] - b[1] < 200.0)
        {
            return bad(format!("bounds_m {b:?} must be finite, ordered and under 200 m"));
        }
        if !(self.wall_height_m > 0.5 && self.wall_height_m < 10.0) {
            return bad(format!("wall_height_m {} outside 0.5..10", self.wall_height_m));
        }
        for (i, o) in self.objects.iter().enumerate() {
            if usize::from(o.instance_id) != i + 1 {
                return bad(format!(
                    "object {i} has instance_id {}, expected {}",
                    o.instance_id,
                    i + 1
                ));
            }
            if o.room >= self.rooms.len() {
                return bad(format!("object {i} in room {} of {}", o.room, self.rooms.len()));
            }
            if o.parts.is_empty() || o.parts.len() > 64 {
                return bad(format!("object {i} has {} parts, expected 1..=64", o.parts.len()));
            }
        }
        for (i, d) in self.doors.iter().enumerate() {
            if d.rooms.iter().any(|r| *r >= self.rooms.len()) {
                return bad(format!(
                    "door {i} joins rooms {:?} of {}",
                    d.rooms,
                    self.rooms.len()
                ));
            }
        }
        let prisms = self
            .walls
            .iter()
            .chain(self.objects.iter().flat_map(|o| o.parts.iter().map(|p| &p.prism)));
        for p in prisms {
            let ok_f = match p.footprint {
                Footprint::Rect {
                    cx_m,
                    cy_m,
                    hx_m,
                    hy_m,
                    yaw_rad,
                } => {
                    [cx_m, cy_m, yaw_rad].iter().all(|v| v.is_finite())
                        && hx_m > 0.0
                        && hy_m > 0.0
                        && hx_m < 100.0
                        && hy_m < 100.0
                }
                Footprint::Disk { cx_m, cy_m, radius_m } => {
                    cx_m.is_finite() && cy_m.is_finite() && radius_m > 0.0 && radius_m < 100.0
                }
            };
            if !ok_f || p.z1_m <= p.z0_m || !p.z0_m.is_finite() || !p.z1_m.is_finite() {
                return bad(format!("solid {p:?} must have finite positive size and z1 > z0"));
            }
        }
        Ok(())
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
    let min_side = cfg.room_min_side_m;
    if n_rooms >= 4 && r.chance(cfg.corridor_probability) {
        // Two rows of rooms, one on each side of a corridor running along x.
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
        let corridor = rects.len() - 1;
        return (rects, Some(corridor));
    }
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
    (rects, None)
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

fn place_doors(r: &mut Rng, rooms: &[Room], corridor: Option<usize>, cfg: &SceneConfig) -> Vec<Door> {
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
    // Spanning tree grown from the corridor (or the living room) in random edge order.
    let root = corridor.unwrap_or_else(|| {
        rooms
            .iter()
            .position(|x| x.kind == RoomKind::LivingRoom)
            .unwrap_or(0)
    });
    let mut joined = vec![false; n];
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
        if !*c && r.chance(cfg.extra_door_probability) {
            *c = true;
        }
    }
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

/// Wall segments on one line: (runs along x, line coordinate, spans along the line).
type WallLine = (bool, f64, Vec<(f64, f64)>);

fn build_walls(rooms: &[Room], doors: &[Door], cfg: &SceneConfig) -> Vec<Prism> {
    // Collect every room edge as (along_x, line, lo, hi), merge per line, cut door gaps.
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
    let t = cfg.wall_thickness_m;
    let mut walls = Vec::new();
    for (along_x, line, mut spans) in lines {
        spans.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for s in spans {
            match merged.last_mut() {
                Some(last) if s.0 <= last.1 + 1e-6 => last.1 = last.1.max(s.1),
                _ => merged.push(s),
            }
        }
        for d in doors.iter().filter(|d| d.wall_along_x == along_x) {
            let (dl, dc) = if along_x {
                (d.center_m[1], d.center_m[0])
            } else {
                (d.center_m[0], d.center_m[1])
            };
            if (dl - line).abs() > 1e-6 {
                continue;
            }
            let g0 = dc - (d.width_m + t) / 2.0;
            let g1 = dc + (d.width_m + t) / 2.0;
            merged = merged
                .into_iter()
                .flat_map(|(a, b)| [(a, b.min(g0)), (a.max(g1), b)])
                .filter(|(a, b)| b - a > 1e-6)
                .collect();
        }
        for (a, b) in merged {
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
            walls.push(Prism {
                footprint,
                z0_m: 0.0,
                z1_m: cfg.wall_height_m,
            });
        }
    }
    walls
}

/// Places furniture room by room, keeping doors clear and every room reachable.
struct Furnisher {
    rng: Rng,
    passage_clearance_m: f64,
    wall_thickness_m: f64,
    distractors_per_10m2: f64,
    /// Walls only, grown by the robot radius.
    inflated: OccupancyGrid,
    /// Door keep-out rectangles.
    keep_out: Vec<Footprint>,
}

/// Where to put a piece: back against a wall, or free standing.
#[derive(Debug, Clone, Copy)]
enum Placement {
    AgainstWall,
    Free,
    /// Facing a point from a distance range (couch facing the tv).
    Facing([f64; 2], f64, f64),
}

impl Furnisher {
    fn new(scene: &Scene, cfg: &SceneConfig, seed: u64) -> Self {
        let inflated = scene.occupancy(cfg.grid_resolution_m, cfg.passage_clearance_m);
        let keep_out = scene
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
            rng: Rng::new(seed),
            passage_clearance_m: cfg.passage_clearance_m,
            wall_thickness_m: cfg.wall_thickness_m,
            distractors_per_10m2: cfg.distractors_per_10m2,
            inflated,
            keep_out,
        }
    }

    fn run(&mut self, scene: &mut Scene) {
        let start_room = scene
            .rooms
            .iter()
            .position(|r| r.kind == RoomKind::LivingRoom)
            .unwrap_or(0);
        // The start: a free spot near the living-room centre, kept clear of furniture.
        let start_xy = self.free_spot_near(scene.rooms[start_room].center());
        scene.start = Pose2::new(
            start_xy[0],
            start_xy[1],
            self.rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        );
        self.keep_out.push(Footprint::Disk {
            cx_m: start_xy[0],
            cy_m: start_xy[1],
            radius_m: 0.5,
        });
        let has_kitchen = scene.rooms.iter().any(|r| r.kind == RoomKind::Kitchen);
        for room in 0..scene.rooms.len() {
            let kind = scene.rooms[room].kind;
            let area = scene.rooms[room].area_m2();
            let dining_here = kind == RoomKind::Kitchen || (kind == RoomKind::LivingRoom && !has_kitchen);
            match kind {
                RoomKind::LivingRoom => {
                    let tv = self.place(
                        scene,
                        room,
                        ObjectKind::Target(ObjectClass::Tv),
                        Placement::AgainstWall,
                    );
                    let couch_at = match tv {
                        Some(i) => Placement::Facing(
                            [scene.objects[i].pose.x_m, scene.objects[i].pose.y_m],
                            1.8,
                            3.2,
                        ),
                        None => Placement::AgainstWall,
                    };
                    if self
                        .place(scene, room, ObjectKind::Target(ObjectClass::Couch), couch_at)
                        .is_none()
                    {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Target(ObjectClass::Couch),
                            Placement::AgainstWall,
                        );
                    }
                    if area > 18.0 && self.rng.chance(0.3) {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Target(ObjectClass::Couch),
                            Placement::AgainstWall,
                        );
                    }
                    let plants = self.rng.int(1, 2);
                    self.plants(scene, room, plants);
                }
                RoomKind::Kitchen => {
                    for _ in 0..self.rng.int(1, 3) {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Distractor(DistractorKind::Cabinet),
                            Placement::AgainstWall,
                        );
                    }
                    let plants = self.rng.int(0, 1);
                    self.plants(scene, room, plants);
                }
                RoomKind::Bedroom => {
                    self.place(
                        scene,
                        room,
                        ObjectKind::Target(ObjectClass::Bed),
                        Placement::AgainstWall,
                    );
                    if self.rng.chance(0.4) {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Target(ObjectClass::Tv),
                            Placement::AgainstWall,
                        );
                    }
                    let plants = i64::from(self.rng.chance(0.4));
                    self.plants(scene, room, plants);
                }
                RoomKind::Bathroom => {
                    self.place(
                        scene,
                        room,
                        ObjectKind::Target(ObjectClass::Toilet),
                        Placement::AgainstWall,
                    );
                    if self.rng.chance(0.5) {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Distractor(DistractorKind::Cabinet),
                            Placement::AgainstWall,
                        );
                    }
                    let plants = i64::from(self.rng.chance(0.3));
                    self.plants(scene, room, plants);
                }
                RoomKind::Office => {
                    self.place(
                        scene,
                        room,
                        ObjectKind::Distractor(DistractorKind::Shelf),
                        Placement::AgainstWall,
                    );
                    if self.rng.chance(0.3) {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Target(ObjectClass::Couch),
                            Placement::AgainstWall,
                        );
                    }
                    if self.rng.chance(0.3) {
                        self.place(
                            scene,
                            room,
                            ObjectKind::Target(ObjectClass::Tv),
                            Placement::AgainstWall,
                        );
                    }
                    let plants = self.rng.int(0, 1);
                    self.plants(scene, room, plants);
                }
                RoomKind::Corridor => {
                    let plants = i64::from(self.rng.chance(0.5));
                    self.plants(scene, room, plants);
                }
            }
            if dining_here
                && let Some(t) = self.place(
                    scene,
                    room,
                    ObjectKind::Target(ObjectClass::DiningTable),
                    Placement::Free,
                )
            {
                self.chairs_around(scene, room, t);
            }
            if kind != RoomKind::Corridor {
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
                    self.place(scene, room, ObjectKind::Distractor(d), how);
                }
            }
        }
    }

    fn plants(&mut self, scene: &mut Scene, room: usize, count: i64) {
        for _ in 0..count {
            let how = if self.rng.chance(0.6) {
                Placement::AgainstWall
            } else {
                Placement::Free
            };
            self.place(scene, room, ObjectKind::Target(ObjectClass::PottedPlant), how);
        }
    }

    fn chairs_around(&mut self, scene: &mut Scene, room: usize, table: usize) {
        let t = scene.objects[table].clone();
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
            self.try_put(scene, room, ObjectKind::Distractor(DistractorKind::Chair), pose);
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
    fn place(&mut self, scene: &mut Scene, room: usize, kind: ObjectKind, how: Placement) -> Option<usize> {
        let seed = self.rng.next_u64();
        let (size, _) = build_object(kind, seed);
        let rect = scene.rooms[room].rect_m;
        let inner = self.wall_thickness_m / 2.0 + 0.03;
        let (x0, y0, x1, y1) = (rect[0] + inner, rect[1] + inner, rect[2] - inner, rect[3] - inner);
        for _ in 0..40 {
            let pose = match how {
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
                    let yaw = if matches!(kind, ObjectKind::Target(ObjectClass::DiningTable)) {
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
            };
            if let Some(i) = self.put_with_seed(scene, room, kind, pose, seed) {
                return Some(i);
            }
        }
        None
    }

    fn try_put(&mut self, scene: &mut Scene, room: usize, kind: ObjectKind, pose: Pose2) -> Option<usize> {
        let seed = self.rng.next_u64();
        self.put_with_seed(scene, room, kind, pose, seed)
    }

    /// Adds the object if it fits: inside the room, clear of walls, doors, furniture, and every
    /// room stays reachable from the start.
    fn put_with_seed(
        &mut self,
        scene: &mut Scene,
        room: usize,
        kind: ObjectKind,
        pose: Pose2,
        seed: u64,
    ) -> Option<usize> {
        let (size, local_parts) = build_object(kind, seed);
        let bounds = Footprint::Rect {
            cx_m: pose.x_m,
            cy_m: pose.y_m,
            hx_m: size[0] / 2.0,
            hy_m: size[1] / 2.0,
            yaw_rad: pose.yaw_rad,
        };
        let rect = scene.rooms[room].rect_m;
        let inner = self.wall_thickness_m / 2.0 + 0.005;
        let inside = bounds.outline().iter().all(|p| {
            p[0] > rect[0] + inner
                && p[0] < rect[2] - inner
                && p[1] > rect[1] + inner
                && p[1] < rect[3] - inner
        });
        if !inside {
            return None;
        }
        if scene.walls.iter().any(|w| w.footprint.overlaps(&bounds, 0.005))
            || self.keep_out.iter().any(|k| k.overlaps(&bounds, 0.0))
        {
            return None;
        }
        if scene.objects.iter().any(|o| o.bounds().overlaps(&bounds, 0.04)) {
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
        if !self.all_rooms_reachable(scene) {
            self.inflated = before;
            return None;
        }
        let instance_id = u16::try_from(scene.objects.len() + 1).ok()?;
        scene.objects.push(Object {
            instance_id,
            kind,
            room,
            pose,
            size_m: size,
            parts,
            appearance: AppearanceDomain::home().object(kind, seed),
        });
        Some(scene.objects.len() - 1)
    }

    fn all_rooms_reachable(&self, scene: &Scene) -> bool {
        let Some(seen) = self.inflated.reachable_from([scene.start.x_m, scene.start.y_m]) else {
            return false;
        };
        rooms_reached(&self.inflated, &seen, &scene.rooms)
            .iter()
            .all(|r| *r)
    }
}

/// For each room, whether some reached cell's centre lies in it.
#[must_use]
pub fn rooms_reached(grid: &OccupancyGrid, seen: &[bool], rooms: &[Room]) -> Vec<bool> {
    let mut out = vec![false; rooms.len()];
    for iy in 0..grid.height {
        for ix in 0..grid.width {
            if seen[iy * grid.width + ix] {
                let c = grid.center(ix, iy);
                for (k, r) in rooms.iter().enumerate() {
                    if !out[k] && r.contains(c) {
                        out[k] = true;
                    }
                }
            }
        }
    }
    out
}

fn rect(x0: f64, x1: f64, y0: f64, y1: f64, z0: f64, z1: f64) -> Prism {
    Prism {
        footprint: Footprint::Rect {
            cx_m: (x0 + x1) / 2.0,
            cy_m: (y0 + y1) / 2.0,
            hx_m: (x1 - x0) / 2.0,
            hy_m: (y1 - y0) / 2.0,
            yaw_rad: 0.0,
        },
        z0_m: z0,
        z1_m: z1,
    }
}

fn disk(cx: f64, cy: f64, radius: f64, z0: f64, z1: f64) -> Prism {
    Prism {
        footprint: Footprint::Disk {
            cx_m: cx,
            cy_m: cy,
            radius_m: radius,
        },
        z0_m: z0,
        z1_m: z1,
    }
}

/// An object's size `[depth, width, height]` and parts in its own frame (origin at the footprint
/// centre, front towards +x), drawn from `seed`.
#[must_use]
pub fn build_object(kind: ObjectKind, seed: u64) -> ([f64; 3], Vec<Part>) {
    use PartRole::{Main, Secondary};
    let mut r = Rng::new(rng::hash(&[seed, 0x7368_6170]));
    let mut parts: Vec<(Prism, PartRole)> = Vec::new();
    let size = match kind {
        ObjectKind::Target(ObjectClass::Couch) => {
            let w = r.range(1.6, 2.4);
            let d = r.range(0.8, 1.0);
            let seat_h = r.range(0.4, 0.48);
            let back_h = r.range(0.8, 0.95);
            let arm_h = r.range(0.55, 0.68);
            let aw = r.range(0.14, 0.22);
            let bt = r.range(0.16, 0.24);
            let (hx, hy) = (d / 2.0, w / 2.0);
            parts.push((rect(-hx, -hx + bt, -hy, hy, 0.0, back_h), Main));
            parts.push((rect(-hx + bt, hx, -hy + aw, hy - aw, 0.0, seat_h), Secondary));
            parts.push((rect(-hx + bt, hx, hy - aw, hy, 0.0, arm_h), Main));
            parts.push((rect(-hx + bt, hx, -hy, -hy + aw, 0.0, arm_h), Main));
            [d, w, back_h]
        }
        ObjectKind::Target(ObjectClass::Bed) => {
            let w = if r.chance(0.4) {
                r.range(0.9, 1.2)
            } else {
                r.range(1.4, 1.9)
            };
            let l = r.range(1.95, 2.15);
            let base_h = r.range(0.25, 0.35);
            let top = base_h + r.range(0.18, 0.28);
            let head_h = r.range(0.9, 1.25);
            let (hx, hy) = (l / 2.0, w / 2.0);
            parts.push((rect(-hx, hx, -hy, hy, 0.0, base_h), Main));
            parts.push((
                rect(-hx + 0.06, hx - 0.03, -hy + 0.03, hy - 0.03, base_h, top),
                Secondary,
            ));
            parts.push((rect(-hx, -hx + 0.06, -hy, hy, 0.0, head_h), Main));
            parts.push((
                rect(-hx + 0.1, -hx + 0.45, -hy + 0.1, hy - 0.1, top, top + 0.12),
                Secondary,
            ));
            if r.chance(0.4) {
                parts.push((rect(hx - 0.05, hx, -hy, hy, 0.0, top + 0.1), Main));
            }
            [l, w, head_h]
        }
        ObjectKind::Target(ObjectClass::DiningTable) => {
            let h = r.range(0.72, 0.78);
            if r.chance(0.25) {
                let rad = r.range(0.5, 0.65);
                parts.push((disk(0.0, 0.0, rad, h - 0.04, h), Main));
                parts.push((disk(0.0, 0.0, 0.06, 0.0, h - 0.04), Secondary));
                parts.push((disk(0.0, 0.0, 0.25, 0.0, 0.03), Secondary));
                [2.0 * rad, 2.0 * rad, h]
            } else {
                let l = r.range(1.2, 2.0);
                let w = r.range(0.75, 1.0);
                let leg = r.range(0.025, 0.045);
                let (hx, hy) = (l / 2.0, w / 2.0);
                parts.push((rect(-hx, hx, -hy, hy, h - 0.04, h), Main));
                for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    parts.push((
                        disk(sx * (hx - 0.08), sy * (hy - 0.08), leg, 0.0, h - 0.04),
                        Secondary,
                    ));
                }
                [l, w, h]
            }
        }
        ObjectKind::Target(ObjectClass::Toilet) => {
            let d = r.range(0.62, 0.74);
            let tank_w = r.range(0.38, 0.5);
            let tank_d = r.range(0.16, 0.22);
            let bowl_r = r.range(0.17, 0.21);
            let hx = d / 2.0;
            parts.push((
                rect(
                    -hx,
                    -hx + tank_d,
                    -tank_w / 2.0,
                    tank_w / 2.0,
                    0.35,
                    r.range(0.75, 0.85),
                ),
                Main,
            ));
            let bx = (-hx + tank_d + bowl_r).min(hx - bowl_r);
            parts.push((disk(bx, 0.0, bowl_r * 0.7, 0.0, 0.25), Main));
            parts.push((disk(bx, 0.0, bowl_r, 0.25, 0.4), Main));
            parts.push((disk(bx, 0.0, bowl_r + 0.01, 0.4, 0.43), Secondary));
            parts.push((rect(-hx, -hx + tank_d, -0.1, 0.1, 0.0, 0.35), Main));
            [d, tank_w.max(2.0 * bowl_r + 0.02), 0.85]
        }
        ObjectKind::Target(ObjectClass::Tv) => {
            let w = r.range(0.8, 1.5);
            let h = w * 9.0 / 16.0;
            let z0 = r.range(0.5, 0.9);
            let depth = r.range(0.05, 0.09);
            let base_d = 0.25;
            parts.push((rect(-depth / 2.0, 0.0, -w / 2.0, w / 2.0, z0, z0 + h), Main));
            parts.push((
                rect(
                    0.0,
                    depth / 2.0,
                    -w / 2.0 + 0.025,
                    w / 2.0 - 0.025,
                    z0 + 0.025,
                    z0 + h - 0.025,
                ),
                Secondary,
            ));
            parts.push((rect(-0.03, 0.03, -0.04, 0.04, 0.03, z0), Main));
            parts.push((rect(-base_d / 2.0, base_d / 2.0, -0.2, 0.2, 0.0, 0.03), Main));
            [base_d, w, z0 + h]
        }
        ObjectKind::Target(ObjectClass::PottedPlant) => {
            let pot_r = r.range(0.12, 0.22);
            let pot_h = r.range(0.25, 0.45);
            parts.push((disk(0.0, 0.0, pot_r, 0.0, pot_h), Main));
            let crown = r.range(0.3, 0.9);
            let n = r.int(3, 5);
            let mut reach: f64 = pot_r;
            for k in 0..n {
                let f = f64::from(k as i32) / f64::from(n as i32);
                let rad = r.range(0.15, 0.32) * (1.0 - 0.4 * f);
                let ox = r.range(-0.08, 0.08);
                let oy = r.range(-0.08, 0.08);
                reach = reach.max(rad + ox.hypot(oy));
                parts.push((
                    disk(ox, oy, rad, pot_h + f * crown * 0.8, pot_h + (f + 0.45) * crown),
                    Secondary,
                ));
            }
            [2.0 * reach, 2.0 * reach, pot_h + 1.45 * crown]
        }
        ObjectKind::Distractor(DistractorKind::Chair) => {
            let s = r.range(0.42, 0.5);
            let seat_h = r.range(0.43, 0.48);
            let back_h = r.range(0.8, 0.95);
            let h = s / 2.0;
            parts.push((rect(-h, h, -h, h, seat_h - 0.04, seat_h), Secondary));
            for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                parts.push((
                    disk(sx * (h - 0.03), sy * (h - 0.03), 0.02, 0.0, seat_h - 0.04),
                    Main,
                ));
            }
            parts.push((rect(-h, -h + 0.04, -h, h, seat_h, back_h), Main));
            [s, s, back_h]
        }
        ObjectKind::Distractor(DistractorKind::Cabinet) => {
            let d = r.range(0.35, 0.6);
            let w = r.range(0.5, 1.4);
            let h = r.range(0.5, 1.0);
            parts.push((rect(-d / 2.0, d / 2.0, -w / 2.0, w / 2.0, 0.0, h - 0.03), Main));
            parts.push((
                rect(-d / 2.0, d / 2.0 + 0.01, -w / 2.0, w / 2.0, h - 0.03, h),
                Secondary,
            ));
            [d + 0.02, w, h]
        }
        ObjectKind::Distractor(DistractorKind::Shelf) => {
            let d = r.range(0.28, 0.4);
            let w = r.range(0.6, 1.2);
            let h = r.range(1.2, 2.0);
            let boards = r.int(3, 5);
            parts.push((rect(-d / 2.0, d / 2.0, -w / 2.0, -w / 2.0 + 0.03, 0.0, h), Main));
            parts.push((rect(-d / 2.0, d / 2.0, w / 2.0 - 0.03, w / 2.0, 0.0, h), Main));
            parts.push((
                rect(-d / 2.0, -d / 2.0 + 0.02, -w / 2.0 + 0.03, w / 2.0 - 0.03, 0.0, h),
                Secondary,
            ));
            for k in 0..=boards {
                let z = h * f64::from(k as i32) / f64::from(boards as i32);
                parts.push((
                    rect(
                        -d / 2.0 + 0.02,
                        d / 2.0,
                        -w / 2.0 + 0.03,
                        w / 2.0 - 0.03,
                        (z - 0.02).max(0.0),
                        (z - 0.02).max(0.0) + 0.02,
                    ),
                    Main,
                ));
            }
            [d, w, h]
        }
        ObjectKind::Distractor(DistractorKind::Lamp) => {
            let h = r.range(1.3, 1.7);
            let shade = r.range(0.16, 0.25);
            parts.push((disk(0.0, 0.0, 0.15, 0.0, 0.03), Main));
            parts.push((disk(0.0, 0.0, 0.015, 0.03, h - 0.25), Main));
            parts.push((disk(0.0, 0.0, shade, h - 0.3, h), Secondary));
            [2.0 * shade, 2.0 * shade, h]
        }
    };
    let parts = parts
        .into_iter()
        .map(|(prism, role)| Part { prism, role })
        .collect();
    (size, parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_are_disjoint() {
        let t = SceneSplit::Train.range();
        let v = SceneSplit::Val.range();
        let e = SceneSplit::Test.range();
        assert!(t.end <= v.start && v.end <= e.start);
        assert_eq!(
            SceneSplit::of(SceneSplit::Val.seed(3).expect("in range")),
            Some(SceneSplit::Val)
        );
        assert!(SceneSplit::Test.seed(100_000).is_err());
    }

    #[test]
    fn generation_is_deterministic() {
        let cfg = SceneConfig::default();
        let a = Scene::generate(17, &cfg).expect("scene");
        let b = Scene::generate(17, &cfg).expect("scene");
        let c = Scene::generate(18, &cfg).expect("scene");
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn objects_stay_inside_their_bounds() {
        for seed in 0..5 {
            let (size, parts) = build_object(ObjectKind::Target(ObjectClass::ALL[seed % 6]), seed as u64);
            let b = Footprint::Rect {
                cx_m: 0.0,
                cy_m: 0.0,
                hx_m: size[0] / 2.0 + 1e-9,
                hy_m: size[1] / 2.0 + 1e-9,
                yaw_rad: 0.0,
            };
            for p in parts {
                let bb = p.prism.footprint.aabb();
                assert!(
                    b.contains([bb[0], bb[1]]) && b.contains([bb[2], bb[3]]),
                    "{:?} outside {size:?}",
                    p.prism
                );
                assert!(p.prism.z1_m <= size[2] + 1e-9);
            }
        }
    }
}
