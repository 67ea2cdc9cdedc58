//! What a scene is made of: rooms, doors, and furniture built from solids.
//!
//! Plain data (serialised as-is into `scene.json`); how they are generated lives in the sibling
//! modules.

use serde::{Deserialize, Serialize};

use crate::appearance::ObjectAppearance;
use crate::class::ObjectKind;
use crate::geometry::{Footprint, Pose2, Prism};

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
    /// The two rooms it joins (indices into [`Scene::rooms`](super::Scene::rooms)).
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
