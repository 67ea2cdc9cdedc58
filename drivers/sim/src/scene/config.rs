//! How homes are generated: [`SceneConfig`], its defaults and its range checks.

use serde::{Deserialize, Serialize};

use crate::appearance::AppearanceDomain;
use crate::error::SimError;

/// How homes are generated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Fewest rooms in a home, corridor not counted; 2 <= rooms_min <= rooms_max.
    pub rooms_min: usize,
    /// Most rooms in a home, corridor not counted; at most 6.
    pub rooms_max: usize,
    /// Range [lo, hi] of floor area per room used to size the home, m^2; 7 <= lo <= hi <= 60.
    pub room_area_m2: [f64; 2],
    /// Shortest side a room may have, m, 2..=5.
    pub room_min_side_m: f64,
    /// Probability that a home of 4 or more rooms is laid out along a corridor, 0..=1.
    pub corridor_probability: f64,
    /// Corridor width between wall centre lines, m; 2 * passage_clearance_m + 0.3 ..= 3.
    pub corridor_width_m: f64,
    /// Wall height, also the ceiling height, m, 2..=4.
    pub wall_height_m: f64,
    /// Wall thickness, m, 0.05..=0.3.
    pub wall_thickness_m: f64,
    /// Clear width of a doorway, m; 2 * passage_clearance_m + 0.1 ..= 2.
    pub door_width_m: f64,
    /// Probability of a door between adjacent rooms beyond those needed to join them all, 0..=1.
    pub extra_door_probability: f64,
    /// Expected distractors (chairs, cabinets, shelves, lamps) per 10 m^2 of floor, 0..=5.
    pub distractors_per_10m2: f64,
    /// Every room stays reachable from the start for a disc of this radius, m, 0.1..=0.6: the robot's radius
    /// plus the path follower's worst deviation (0.18 + 0.19).
    pub passage_clearance_m: f64,
    /// Cell of the occupancy grid used to check reachability, m, 0.02..=0.2.
    pub grid_resolution_m: f64,
    /// The appearance domain materials are drawn from (this is the "home" domain).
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
