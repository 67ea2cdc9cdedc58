//! Procedural homes: a seed becomes rooms, walls with doorways, corridors and furniture.
//!
//! Generation runs in stages, each from its own seeded stream: the bare home (`layout.rs`: floor
//! plan by binary space partition or two rows of rooms along a corridor, doors on a spanning tree
//! over room adjacency plus a few extra, walls merged per line with the door gaps cut), then
//! furniture placed by room type (`furnish.rs`, each piece built by the `catalogue.rs` recipe for
//! its kind), and finally appearance from an [`AppearanceDomain`]. Every placement is checked
//! against walls, door keep-out zones and other furniture, and undone if it would cut a room off
//! from the robot's start (checked on the robot-radius-inflated [`OccupancyGrid`]).
//!
//! Files under `scene/`, arrows pointing down the list: `file.rs` (`scene.json` and its checks, an
//! `impl Scene`); `furnish.rs`; `layout.rs`; `catalogue.rs` and `occupancy.rs`; `elements.rs` (the
//! plain data a scene is made of) and `config.rs`. This file holds the [`Scene`], its generation in
//! stage order and its queries, and uses them all; none of them uses this file but `file.rs`, whose
//! methods this file never calls.

mod catalogue;
mod config;
mod elements;
mod file;
mod furnish;
mod layout;
mod occupancy;

use serde::{Deserialize, Serialize};

pub use self::catalogue::build_object;
pub use self::config::SceneConfig;
pub use self::elements::{Door, Object, Part, PartRole, Room, RoomKind};
pub use self::occupancy::{OccupancyGrid, rooms_reached};

use crate::appearance::{AppearanceDomain, StructureAppearance};
use crate::error::SimError;
use crate::geometry::{Footprint, Pose2, Prism};
use crate::rng;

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

impl Scene {
    /// Generates the home for `seed`.
    ///
    /// # Errors
    /// [`SimError::Config`] when `config` is out of range.
    pub fn generate(seed: u64, config: &SceneConfig) -> Result<Self, SimError> {
        config.validate()?;
        let layout = layout::lay_out(seed, config);
        let furnished = furnish::furnish(&layout, config, rng::hash(&[seed, 0x6675_726e]));
        let layout::Layout {
            bounds_m,
            rooms,
            doors,
            walls,
        } = layout;
        let mut scene = Self {
            seed,
            bounds_m,
            wall_height_m: config.wall_height_m,
            wall_thickness_m: config.wall_thickness_m,
            rooms,
            doors,
            walls,
            objects: furnished.objects,
            start: furnished.start,
            structure: config.appearance.structure(seed),
            appearance_domain: config.appearance.name.clone(),
        };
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
        OccupancyGrid::of_footprints(self.bounds_m, resolution_m, radius_m, self.footprints())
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generation_is_deterministic() {
        let cfg = SceneConfig::default();
        let a = Scene::generate(17, &cfg).expect("scene");
        let b = Scene::generate(17, &cfg).expect("scene");
        let c = Scene::generate(18, &cfg).expect("scene");
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
