//! Ground truth written beside a `lookaround sim` run (`--truth-dir`), for evaluating detectors and maps
//! against the scene: `scene.json`, `truth.jsonl` (per frame: pose and every object in view with class,
//! visible and unoccluded pixels, truncation, distance, visible box) and `instance_ids_NNNNNN.npy` (uint16
//! instance id per pixel, 0 = walls and floor).

use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};

use lookaround_sim::{Observation, Scene};

use crate::error::GymError;

/// Ground truth written beside a run, for evaluating detectors and maps against the scene.
#[derive(Debug)]
pub struct TruthWriter {
    dir: PathBuf,
    lines: BufWriter<File>,
}

impl TruthWriter {
    /// Creates `dir` with the scene's `scene.json` and an empty `truth.jsonl`.
    pub fn create(dir: &Path, scene: &Scene) -> Result<Self, GymError> {
        std::fs::create_dir_all(dir).map_err(GymError::io(format!(
            "cannot create --truth-dir {}",
            dir.display()
        )))?;
        let scene_json = dir.join("scene.json");
        scene.save(&scene_json).map_err(|source| GymError::Sim {
            what: format!("cannot write {}", scene_json.display()),
            source,
        })?;
        let path = dir.join("truth.jsonl");
        let file = File::create(&path).map_err(GymError::io(format!("cannot create {}", path.display())))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            lines: BufWriter::new(file),
        })
    }

    /// One frame's line of `truth.jsonl` and its instance-id image.
    pub fn write(&mut self, obs: &Observation, sequence: i64, stamp_ns: i64) -> Result<(), GymError> {
        let instances: Vec<_> = obs
            .truth
            .iter()
            .map(|t| {
                serde_json::json!({
                    "instance_id": t.instance_id,
                    "kind": t.kind.name(),
                    "class": t.kind.class().map(lookaround_sim::ObjectClass::name),
                    "class_id": t.kind.class().map(lookaround_sim::ObjectClass::id),
                    "visible_px": t.visible_px,
                    "amodal_px": t.amodal_px,
                    "truncation": t.truncation,
                    "distance_m": t.distance_m,
                    "visible_box": t.visible_box,
                })
            })
            .collect();
        let ids = format!("instance_ids_{sequence:06}.npy");
        let line = serde_json::json!({
            "sequence": sequence,
            "stamp_ns": stamp_ns,
            "world_pose": [obs.pose.x_m, obs.pose.y_m, obs.pose.yaw_rad],
            "instance_ids": ids,
            "instances": instances,
        });
        writeln!(self.lines, "{line}").map_err(GymError::io("cannot write truth.jsonl"))?;
        let (w, h) = (obs.frame.width() as usize, obs.frame.height() as usize);
        lookaround_map::write_npy_u16(&self.dir.join(&ids), &obs.frame.instance_id, [h, w]).map_err(
            |source| GymError::Map {
                what: format!("cannot write {ids}"),
                source,
            },
        )
    }

    /// Writes what is buffered of `truth.jsonl`.
    pub fn flush(&mut self) -> Result<(), GymError> {
        self.lines
            .flush()
            .map_err(GymError::io("cannot write truth.jsonl"))
    }
}
