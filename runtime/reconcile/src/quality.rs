//! Pseudo-label quality against the simulator's truth (`lookaround sim --truth-dir`, `lookaround demo
//! --truth-dir`): per keyframe, the labels are compared with the renderer's instance ids and classes, and
//! so are the raw detections of the same keyframe.
//!
//! Truth objects: the instances of a target class with pixels in the frame; those under the labels'
//! minimum pixel count are *ignored* (a prediction matching one, mask IoU ≥ 0.5, counts neither way).
//! Walls, floor and distractors are not objects: a prediction on them is a false positive.
//!
//! Metrics (summed over keyframes, then divided):
//! - mask IoU: predictions and truth objects are paired one-to-one, class-agnostic, greedily by mask IoU
//!   (largest first); the mean over truth objects of their pair's IoU, 0 for a truth object left unpaired;
//! - class accuracy: among pairs with mask IoU ≥ 0.5, the share whose class is right;
//! - box precision and recall at IoU 0.5: pairs of the same class, one-to-one, greedily by box IoU ≥ 0.5;
//!   true positives over predictions and over truth objects. Boxes: the mask's box for labels and truth,
//!   the detector's own box for raw detections (what self-training would train on).

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufRead as _, BufReader, Read as _};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::ReconcileError;

/// One object of one truth line.
#[derive(Debug, Clone)]
struct TruthInstance {
    instance_id: u16,
    class_id: Option<usize>,
}

#[derive(Debug, Clone)]
struct TruthFrame {
    ids_file: String,
    instances: Vec<TruthInstance>,
}

/// The truth directory of one simulator run: `truth.jsonl` indexed by frame sequence; the instance-id
/// images are read one at a time.
#[derive(Debug)]
pub struct Truth {
    dir: PathBuf,
    frames: HashMap<i64, TruthFrame>,
}

/// A truth frame's instance ids and classes, ready to compare against.
#[derive(Debug)]
pub struct TruthImage {
    width: u32,
    ids: Vec<u16>,
    classes: HashMap<u16, usize>,
}

/// A prediction to score: its class, its pixels (row-major indices) and its box in continuous pixel
/// coordinates `[x0, y0, x1, y1)`.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// Class id (the map's).
    pub class_id: usize,
    /// Row-major pixel indices.
    pub pixels: Vec<u32>,
    /// `[x0, y0, x1, y1]`, pixels.
    pub box_px: [f64; 4],
}

/// Sums over keyframes for one source of labels.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Tally {
    /// Keyframes compared.
    pub frames: u64,
    /// Truth objects (not ignored).
    pub truths: u64,
    /// Predictions (those matching an ignored truth object left out).
    pub predictions: u64,
    /// Sum over truth objects of their pair's mask IoU.
    pub iou_sum: f64,
    /// Pairs with mask IoU ≥ 0.5.
    pub mask_matches: u64,
    /// Of those, right class.
    pub class_correct: u64,
    /// Same-class box pairs at IoU ≥ 0.5.
    pub box_tp: u64,
}

fn ratio(a: f64, b: u64) -> f64 {
    if b == 0 { f64::NAN } else { a / b as f64 }
}

impl Tally {
    /// Mean mask IoU over truth objects.
    pub fn mask_iou(&self) -> f64 {
        ratio(self.iou_sum, self.truths)
    }
    /// Class accuracy over mask pairs at IoU ≥ 0.5.
    pub fn class_accuracy(&self) -> f64 {
        ratio(self.class_correct as f64, self.mask_matches)
    }
    /// Box precision at IoU 0.5.
    pub fn box_precision(&self) -> f64 {
        ratio(self.box_tp as f64, self.predictions)
    }
    /// Box recall at IoU 0.5.
    pub fn box_recall(&self) -> f64 {
        ratio(self.box_tp as f64, self.truths)
    }

    /// The sums and the four figures, for the report.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        v["mask_iou"] = self.mask_iou().into();
        v["class_accuracy"] = self.class_accuracy().into();
        v["box_precision_50"] = self.box_precision().into();
        v["box_recall_50"] = self.box_recall().into();
        v
    }

    /// Scores one keyframe's predictions against its truth.
    pub fn add(&mut self, truth: &TruthImage, min_pixels: u32, predictions: &[Prediction]) {
        self.frames += 1;
        // Per truth object: pixels and box.
        let mut objects: Vec<(u16, usize, u32, [u32; 4])> = Vec::new();
        let mut slot: HashMap<u16, usize> = HashMap::new();
        for (i, id) in truth.ids.iter().enumerate() {
            let Some(class) = truth.classes.get(id) else {
                continue;
            };
            let (x, y) = (i as u32 % truth.width, i as u32 / truth.width);
            let s = *slot.entry(*id).or_insert_with(|| {
                objects.push((*id, *class, 0, [x, y, x, y]));
                objects.len() - 1
            });
            let o = &mut objects[s];
            o.2 += 1;
            o.3 = [o.3[0].min(x), o.3[1].min(y), o.3[2].max(x), o.3[3].max(y)];
        }
        let ignored = |t: usize| objects[t].2 < min_pixels;
        // Mask IoU of every overlapping (prediction, truth) pair.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (p, pred) in predictions.iter().enumerate() {
            let mut inter: HashMap<usize, u32> = HashMap::new();
            for px in &pred.pixels {
                if let Some(s) = truth.ids.get(*px as usize).and_then(|id| slot.get(id)) {
                    *inter.entry(*s).or_default() += 1;
                }
            }
            for (t, n) in inter {
                let union = pred.pixels.len() as f64 + f64::from(objects[t].2) - f64::from(n);
                pairs.push((f64::from(n) / union, p, t));
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut pred_done, mut truth_done) = (vec![false; predictions.len()], vec![false; objects.len()]);
        let mut pred_ignored = vec![false; predictions.len()];
        for &(iou, p, t) in &pairs {
            if pred_done[p] || truth_done[t] {
                continue;
            }
            pred_done[p] = true;
            truth_done[t] = true;
            if ignored(t) {
                pred_ignored[p] = iou >= 0.5;
                continue;
            }
            self.iou_sum += iou;
            if iou >= 0.5 {
                self.mask_matches += 1;
                self.class_correct += u64::from(predictions[p].class_id == objects[t].1);
            }
        }
        self.truths += (0..objects.len()).filter(|t| !ignored(*t)).count() as u64;
        self.predictions += pred_ignored.iter().filter(|i| !**i).count() as u64;
        // Boxes, same class.
        let mut box_pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (p, pred) in predictions.iter().enumerate() {
            for (t, o) in objects.iter().enumerate() {
                if o.1 != pred.class_id || ignored(t) || pred_ignored[p] {
                    continue;
                }
                let b = o.3.map(f64::from);
                let iou = box_iou(&pred.box_px, &[b[0], b[1], b[2] + 1.0, b[3] + 1.0]);
                if iou >= 0.5 {
                    box_pairs.push((iou, p, t));
                }
            }
        }
        box_pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut pred_done, mut truth_done) = (vec![false; predictions.len()], vec![false; objects.len()]);
        for &(_, p, t) in &box_pairs {
            if !pred_done[p] && !truth_done[t] {
                pred_done[p] = true;
                truth_done[t] = true;
                self.box_tp += 1;
            }
        }
    }
}

fn box_iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

impl Truth {
    /// Reads `dir/truth.jsonl`.
    pub fn load(dir: &Path) -> Result<Self, ReconcileError> {
        let path = dir.join("truth.jsonl");
        let bad = |what: String| ReconcileError::Truth {
            path: path.clone(),
            what,
        };
        let file = File::open(&path).map_err(|e| bad(format!("cannot open: {e}")))?;
        let mut frames = HashMap::new();
        for (n, line) in BufReader::new(file).lines().enumerate() {
            let line = line.map_err(|e| bad(format!("line {}: {e}", n + 1)))?;
            let v: serde_json::Value =
                serde_json::from_str(&line).map_err(|e| bad(format!("line {}: {e}", n + 1)))?;
            let field = |k: &str| bad(format!("line {}: no `{k}`", n + 1));
            let sequence = v["sequence"].as_i64().ok_or_else(|| field("sequence"))?;
            let ids_file = v["instance_ids"]
                .as_str()
                .ok_or_else(|| field("instance_ids"))?
                .to_string();
            let instances = v["instances"]
                .as_array()
                .ok_or_else(|| field("instances"))?
                .iter()
                .filter_map(|i| {
                    Some(TruthInstance {
                        instance_id: u16::try_from(i["instance_id"].as_u64()?).ok()?,
                        class_id: i["class_id"].as_u64().and_then(|c| usize::try_from(c).ok()),
                    })
                })
                .collect();
            frames.insert(sequence, TruthFrame { ids_file, instances });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            frames,
        })
    }

    /// Frames in the truth.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// The truth of frame `sequence` for a `width` x `height` keyframe; `Ok(None)` if the run has no line
    /// for it.
    pub fn image(
        &self,
        sequence: i64,
        width: u32,
        height: u32,
    ) -> Result<Option<TruthImage>, ReconcileError> {
        let Some(frame) = self.frames.get(&sequence) else {
            return Ok(None);
        };
        let path = self.dir.join(&frame.ids_file);
        let ids = read_npy_u16(&path, [height as usize, width as usize])?;
        let classes = frame
            .instances
            .iter()
            .filter_map(|i| Some((i.instance_id, i.class_id?)))
            .collect();
        Ok(Some(TruthImage { width, ids, classes }))
    }
}

/// A C-order little-endian uint16 `.npy` (format 1.0) of exactly `shape`, as `lookaround_map::write_npy_u16`
/// writes it.
fn read_npy_u16(path: &Path, shape: [usize; 2]) -> Result<Vec<u16>, ReconcileError> {
    let bad = |what: String| ReconcileError::Truth {
        path: path.to_path_buf(),
        what,
    };
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| bad(format!("cannot read: {e}")))?;
    if bytes.len() < 10 || &bytes[..8] != b"\x93NUMPY\x01\x00" {
        return Err(bad("not a NumPy 1.0 file".into()));
    }
    let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = std::str::from_utf8(bytes.get(10..10 + header_len).unwrap_or_default()).unwrap_or_default();
    let want = format!("'shape': ({}, {})", shape[0], shape[1]);
    if !header.contains("'descr': '<u2'")
        || !header.contains("'fortran_order': False")
        || !header.contains(&want)
    {
        return Err(bad(format!("header {header:?}: expected <u2, C order, {want}")));
    }
    let data = &bytes[10 + header_len..];
    if data.len() != shape[0] * shape[1] * 2 {
        return Err(bad(format!(
            "{} data bytes, expected {}",
            data.len(),
            shape[0] * shape[1] * 2
        )));
    }
    Ok(data
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect())
}

/// The three sources compared.
#[derive(Debug, Clone, Copy, Default)]
pub struct Quality {
    /// The reconciled pseudo-labels (what `annotations.json` holds).
    pub reconciled: Tally,
    /// The raw detections with score ≥ the map's `score_threshold` (what the map fused).
    pub raw_explore: Tally,
    /// The raw detections with score ≥ 0.7 (the paper's pseudo-label threshold: self-training's labels).
    pub raw_confident: Tally,
    /// The explore threshold used.
    pub explore_threshold: f32,
    /// Keyframes without a truth line.
    pub frames_without_truth: u64,
}

/// Score threshold of the paper's pseudo-labels (self-training's labels).
pub const CONFIDENT_SCORE: f32 = 0.7;

impl Quality {
    /// The table for people.
    pub fn lines(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "{:<28} {:>6} {:>6} {:>6} {:>9} {:>10} {:>9} {:>9}",
            "labels", "frames", "truth", "preds", "mask IoU", "class acc", "box P@.5", "box R@.5"
        )];
        let rows = [
            ("reconciled (map)".to_string(), &self.reconciled),
            (
                format!("raw detections, score >= {}", self.explore_threshold),
                &self.raw_explore,
            ),
            (
                format!("raw detections, score >= {CONFIDENT_SCORE}"),
                &self.raw_confident,
            ),
        ];
        for (name, t) in rows {
            lines.push(format!(
                "{name:<28} {:>6} {:>6} {:>6} {:>9.3} {:>10.3} {:>9.3} {:>9.3}",
                t.frames,
                t.truths,
                t.predictions,
                t.mask_iou(),
                t.class_accuracy(),
                t.box_precision(),
                t.box_recall()
            ));
        }
        lines
    }

    /// The report's `quality` object.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "reconciled": self.reconciled.to_json(),
            "raw_detections_explore": self.raw_explore.to_json(),
            "raw_detections_confident": self.raw_confident.to_json(),
            "explore_threshold": self.explore_threshold,
            "confident_threshold": CONFIDENT_SCORE,
            "frames_without_truth": self.frames_without_truth,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(width: u32, ids: Vec<u16>, classes: &[(u16, usize)]) -> TruthImage {
        TruthImage {
            width,
            ids,
            classes: classes.iter().copied().collect(),
        }
    }

    #[test]
    fn a_perfect_label_scores_one_and_a_wrong_class_loses_class_and_box() {
        // 4x2 image: object 7 (class 2) on the left half, object 9 (distractor, no class) on the right.
        let t = truth(4, vec![7, 7, 9, 9, 7, 7, 9, 9], &[(7, 2)]);
        let good = Prediction {
            class_id: 2,
            pixels: vec![0, 1, 4, 5],
            box_px: [0.0, 0.0, 2.0, 2.0],
        };
        let mut tally = Tally::default();
        tally.add(&t, 1, std::slice::from_ref(&good));
        assert_eq!(
            (tally.truths, tally.predictions, tally.mask_matches, tally.box_tp),
            (1, 1, 1, 1)
        );
        assert!((tally.mask_iou() - 1.0).abs() < 1e-12);
        let mut wrong = Tally::default();
        let on_distractor = Prediction {
            class_id: 2,
            pixels: vec![2, 3],
            box_px: [2.0, 0.0, 4.0, 1.0],
        };
        wrong.add(&t, 1, &[Prediction { class_id: 0, ..good }, on_distractor]);
        assert_eq!(
            (
                wrong.predictions,
                wrong.mask_matches,
                wrong.class_correct,
                wrong.box_tp
            ),
            (2, 1, 0, 0)
        );
        assert_eq!(wrong.box_precision(), 0.0);
    }

    #[test]
    fn half_a_mask_is_iou_one_half_and_small_truth_is_ignored() {
        let t = truth(4, vec![7, 7, 7, 7, 0, 0, 0, 3], &[(7, 1), (3, 1)]);
        let half = Prediction {
            class_id: 1,
            pixels: vec![0, 1],
            box_px: [0.0, 0.0, 2.0, 1.0],
        };
        let on_small = Prediction {
            class_id: 1,
            pixels: vec![7],
            box_px: [3.0, 1.0, 4.0, 2.0],
        };
        let mut tally = Tally::default();
        tally.add(&t, 2, &[half, on_small]);
        // Object 3 has 1 pixel < 2: ignored, and so is the prediction on it.
        assert_eq!((tally.truths, tally.predictions), (1, 1));
        assert!((tally.mask_iou() - 0.5).abs() < 1e-12);
        assert_eq!((tally.mask_matches, tally.box_tp), (1, 1));
    }
}
