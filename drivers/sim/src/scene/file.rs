//! Reading and writing `scene.json`, and the structural checks a loaded file must pass.

use crate::error::SimError;
use crate::geometry::Footprint;

use super::Scene;

impl Scene {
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
