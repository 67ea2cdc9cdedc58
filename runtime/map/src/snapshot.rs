//! A snapshot of the map for people and for the frame queue: `objects.json`, `disagreement.npy`, `explored.npy`
//! (K×K little-endian float32, NumPy format 1.0, header written here: it is 10 bytes plus one dict line, not
//! worth a dependency) and figures of both for people ([`crate::figure`]: north up, axes in world metres, a colour
//! bar; H's scale runs from 0 to its largest cell, with the objects' boxes on it). `disagreement.npy` holds H as the
//! map keeps it, the per-cell sum of s(u).

use std::fs;
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::Serialize;

use crate::config::ScoreKind;
use crate::error::MapError;
use crate::figure::{Figure, Layer, Outline, topdown_figure};
use crate::map::{MapStats, ObjectSummary, SemanticMap, TopDownMaps};
use crate::objects::Scores;

/// One object in `objects.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectRecord {
    /// Stable id.
    pub id: u64,
    /// Class name.
    pub class: String,
    /// Class index in the class-score vector.
    pub class_index: usize,
    /// Voxels.
    pub voxels: u32,
    /// Mean of the voxel centres [x, y, z], world metres.
    pub centroid: [f64; 3],
    /// Min corner [x, y, z], world metres.
    pub bbox_min: [f64; 3],
    /// Max corner [x, y, z], world metres.
    pub bbox_max: [f64; 3],
    /// Detections assigned.
    pub observations: u64,
    /// Mean normalised score per class, background included, keyed by class name.
    pub mean_scores: Vec<(String, f64)>,
    /// The four disagreement scores.
    pub scores: Scores,
}

/// Everything a snapshot directory holds, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Objects, by id.
    pub objects: Vec<ObjectRecord>,
    /// H (the per-cell sum) and M over the policy window.
    pub topdown: TopDownMaps,
    /// Which score H holds.
    pub score_kind: ScoreKind,
    /// Map totals at the time of the snapshot.
    pub stats: MapStats,
}

/// Class names by index for the project's convention (six classes + background); other counts get `class_<i>`.
pub fn class_names(classes: usize, background: usize) -> Vec<String> {
    const NAMES: [&str; 6] = ["couch", "potted_plant", "bed", "dining_table", "toilet", "tv"];
    (0..classes)
        .map(|c| {
            if c == background {
                "background".to_string()
            } else if classes == 7 && background == 6 {
                NAMES[c].to_string()
            } else {
                format!("class_{c}")
            }
        })
        .collect()
}

impl SemanticMap {
    /// Takes a snapshot (walks every object's voxels; O(voxels)).
    pub fn snapshot(&self) -> Snapshot {
        let cfg = self.config();
        let names = class_names(cfg.num_classes, cfg.background_class);
        let objects = self.objects().into_iter().map(|o| record(o, &names)).collect();
        Snapshot {
            objects,
            topdown: self.topdown(),
            score_kind: cfg.score_kind,
            stats: self.stats(),
        }
    }
}

fn record(o: ObjectSummary, names: &[String]) -> ObjectRecord {
    ObjectRecord {
        id: o.id,
        class: names[o.class].clone(),
        class_index: o.class,
        voxels: o.voxels,
        centroid: o.centroid_m,
        bbox_min: o.bbox_min_m,
        bbox_max: o.bbox_max_m,
        observations: o.observations,
        mean_scores: names.iter().cloned().zip(o.mean_scores).collect(),
        scores: o.scores,
    }
}

/// `map.json`: what the objects were scored with, and the map's counters when the snapshot was taken.
#[derive(Serialize)]
struct MapFile<'a> {
    score_kind: ScoreKind,
    stats: &'a MapStats,
}

#[derive(Serialize)]
struct ObjectJson<'a> {
    id: u64,
    class: &'a str,
    class_index: usize,
    voxels: u32,
    centroid: [f64; 3],
    bbox_min: [f64; 3],
    bbox_max: [f64; 3],
    observations: u64,
    mean_scores: serde_json::Map<String, serde_json::Value>,
    scores: Scores,
}

impl Snapshot {
    /// The picture of one layer, as `write_to_dir` saves it: H with the objects' boxes, or M.
    pub fn figure(&self, layer: Layer) -> Figure {
        let outlines: Vec<Outline<'_>> = self
            .objects
            .iter()
            .map(|o| Outline {
                class_index: o.class_index,
                class: &o.class,
                min_xy: [o.bbox_min[0], o.bbox_min[1]],
                max_xy: [o.bbox_max[0], o.bbox_max[1]],
            })
            .collect();
        topdown_figure(&self.topdown, &outlines, layer, self.score_kind)
    }

    /// Writes `objects.json` (a list of objects), `map.json` (score kind and map counters),
    /// `disagreement.npy`, `explored.npy`, `disagreement.png` and `explored.png` into `dir` (created if
    /// missing).
    pub fn write_to_dir(&self, dir: &Path) -> Result<(), MapError> {
        fs::create_dir_all(dir).map_err(|source| MapError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let k = self.topdown.k;
        write_npy_f32(&dir.join("disagreement.npy"), &self.topdown.disagreement, [k, k])?;
        write_npy_f32(&dir.join("explored.npy"), &self.topdown.explored, [k, k])?;
        for (layer, name) in [
            (Layer::Disagreement, "disagreement.png"),
            (Layer::Explored, "explored.png"),
        ] {
            self.figure(layer)
                .canvas
                .save(&dir.join(name))
                .map_err(|source| MapError::Picture { source })?;
        }
        let objects: Vec<ObjectJson<'_>> = self
            .objects
            .iter()
            .map(|o| ObjectJson {
                id: o.id,
                class: &o.class,
                class_index: o.class_index,
                voxels: o.voxels,
                centroid: o.centroid,
                bbox_min: o.bbox_min,
                bbox_max: o.bbox_max,
                observations: o.observations,
                mean_scores: o
                    .mean_scores
                    .iter()
                    .map(|(n, v)| (n.clone(), serde_json::Value::from(*v)))
                    .collect(),
                scores: o.scores,
            })
            .collect();
        write_json(&dir.join("objects.json"), &objects)?;
        let map = MapFile {
            score_kind: self.score_kind,
            stats: &self.stats,
        };
        write_json(&dir.join("map.json"), &map)
    }
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), MapError> {
    let json = serde_json::to_vec_pretty(value).map_err(|source| MapError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    fs::write(path, json).map_err(|source| MapError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a C-order little-endian float32 array in NumPy `.npy` format 1.0.
pub fn write_npy_f32(path: &Path, data: &[f32], shape: [usize; 2]) -> Result<(), MapError> {
    write_npy(path, "<f4", shape, data.iter().flat_map(|v| v.to_le_bytes()))
}

/// Writes a C-order little-endian uint16 array in NumPy `.npy` format 1.0 (instance-id images).
pub fn write_npy_u16(path: &Path, data: &[u16], shape: [usize; 2]) -> Result<(), MapError> {
    write_npy(path, "<u2", shape, data.iter().flat_map(|v| v.to_le_bytes()))
}

fn write_npy(
    path: &Path,
    descr: &str,
    shape: [usize; 2],
    bytes: impl Iterator<Item = u8>,
) -> Result<(), MapError> {
    let io = |source| MapError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}, {}), }}",
        shape[0], shape[1]
    );
    // Magic (6) + version (2) + header length (2) + header, padded with spaces and a newline to a multiple of 64.
    let total = (10 + header.len() + 1).div_ceil(64) * 64;
    while 10 + header.len() + 1 < total {
        header.push(' ');
    }
    header.push('\n');
    let mut w = BufWriter::new(fs::File::create(path).map_err(io)?);
    w.write_all(b"\x93NUMPY\x01\x00").map_err(io)?;
    w.write_all(&(header.len() as u16).to_le_bytes()).map_err(io)?;
    w.write_all(header.as_bytes()).map_err(io)?;
    let bytes: Vec<u8> = bytes.collect();
    w.write_all(&bytes).map_err(io)?;
    w.flush().map_err(io)
}
