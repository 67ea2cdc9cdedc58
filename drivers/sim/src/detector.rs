//! The synthetic detector: Mask R-CNN-like outputs whose errors depend on the view.
//!
//! For every object with enough visible pixels it forms a difficulty from distance, occluded share,
//! truncation at the image border and pixel size, and a *view hardness* from the viewing azimuth
//! around the object. View hardness is a per-object seeded sum of a few Fourier terms of the
//! azimuth, passed through a steep sigmoid at a per-object quantile: it is smooth in the viewpoint,
//! so two glances from nearby spots agree, but each object has hard sectors where the score mass
//! moves to a plausible confuser class (couch↔bed, dining table↔bed, tv↔dining table, …). Which of
//! the object's two confusers wins also varies smoothly with azimuth. Distractors reach a class
//! score only from their own hard sectors. A small per-frame noise makes repeated glances differ a
//! little. Masks are the visible pixels with boundary noise; boxes come from the mask, jittered.
//! The model and its parameters are written out in `drivers/sim/README.md`.

use serde::{Deserialize, Serialize};

use crate::camera::{CameraConfig, Intrinsics};
use crate::class::{BACKGROUND_INDEX, DistractorKind, NUM_CLASSES, NUM_SCORES, ObjectClass, ObjectKind};
use crate::error::SimError;
use crate::geometry::{Pose2, wrap_angle};
use crate::render::{InstancePixels, RgbdFrame};
use crate::rng::{self, Rng};
use crate::scene::Scene;

/// The detector's parameters; every term is documented in the crate README.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Seed of the per-object error model and of the per-frame noise.
    pub seed: u64,
    /// Fewest visible pixels for an object to be considered, at 640 x 480 (scaled with image area).
    pub min_visible_px: u32,
    /// Detections whose best class score is below this are not reported, 0..<1.
    pub min_score: f32,
    /// Distance at which the distance term starts, m, >= 0.
    pub near_m: f64,
    /// Distance at which the distance term saturates, m; near_m < far_m <= 50.
    pub far_m: f64,
    /// Weight of distance in the geometric difficulty.
    pub distance_weight: f64,
    /// Weight of the occluded share (1 - visible / amodal pixels) in the geometric difficulty.
    pub occlusion_weight: f64,
    /// Weight of the share of the projected box outside the image in the geometric difficulty.
    pub truncation_weight: f64,
    /// Weight of small pixel size in the geometric difficulty.
    pub size_weight: f64,
    /// Visible pixels (at 640 x 480) from which size stops mattering, > 1.
    pub size_easy_px: f64,
    /// Fourier terms of the view-hardness function of azimuth, 1..=8.
    pub view_harmonics: u32,
    /// Mean share of the azimuth circle that is hard for an object.
    pub hard_view_share: f64,
    /// Confusion share added by a fully hard view.
    pub view_confusion: f64,
    /// Confusion share added by full geometric difficulty.
    pub geometric_confusion: f64,
    /// Largest per-object constant confusion share (drawn uniformly up to this).
    pub instance_confusion_max: f64,
    /// How much geometric difficulty removes foreground mass (missed detections).
    pub miss_gain: f64,
    /// How much a hard view removes foreground mass.
    pub view_miss: f64,
    /// Standard deviation of the per-frame noise on confusion and objectness.
    pub frame_noise_sigma: f64,
    /// Log-normal sigma of the per-entry noise on the score vector.
    pub score_noise_sigma: f64,
    /// Foreground mass a distractor reaches from its hardest view at no geometric difficulty.
    pub distractor_peak: f64,
    /// Largest probability of flipping a mask boundary pixel (scaled up with difficulty).
    pub mask_boundary_flip: f64,
    /// Standard deviation of box side jitter, as a share of the box size at full difficulty.
    pub box_jitter: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            min_visible_px: 150,
            min_score: 0.3,
            near_m: 1.5,
            far_m: 7.0,
            distance_weight: 0.35,
            occlusion_weight: 0.45,
            truncation_weight: 0.5,
            size_weight: 0.25,
            size_easy_px: 6000.0,
            view_harmonics: 3,
            hard_view_share: 0.3,
            view_confusion: 0.7,
            geometric_confusion: 0.6,
            instance_confusion_max: 0.15,
            miss_gain: 0.7,
            view_miss: 0.2,
            frame_noise_sigma: 0.05,
            score_noise_sigma: 0.15,
            distractor_peak: 0.6,
            mask_boundary_flip: 0.35,
            box_jitter: 0.06,
        }
    }
}

impl DetectorConfig {
    /// Checks ranges.
    ///
    /// # Errors
    /// [`SimError::Config`] naming the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, value: f64, allowed: &'static str| {
            Err(SimError::Config {
                field,
                value: value.to_string(),
                allowed,
            })
        };
        if !(0.0..1.0).contains(&self.min_score) {
            return bad("detector.min_score", f64::from(self.min_score), "0 ..< 1");
        }
        if !(self.near_m >= 0.0 && self.far_m > self.near_m && self.far_m <= 50.0) {
            return bad("detector.far_m", self.far_m, "near_m < far_m <= 50");
        }
        if !(1..=8).contains(&self.view_harmonics) {
            return bad(
                "detector.view_harmonics",
                f64::from(self.view_harmonics),
                "1 ..= 8",
            );
        }
        if self.size_easy_px.is_nan() || self.size_easy_px <= 1.0 {
            return bad("detector.size_easy_px", self.size_easy_px, "> 1");
        }
        for (field, v) in [
            ("detector.hard_view_share", self.hard_view_share),
            ("detector.distance_weight", self.distance_weight),
            ("detector.occlusion_weight", self.occlusion_weight),
            ("detector.truncation_weight", self.truncation_weight),
            ("detector.size_weight", self.size_weight),
            ("detector.view_confusion", self.view_confusion),
            ("detector.geometric_confusion", self.geometric_confusion),
            ("detector.instance_confusion_max", self.instance_confusion_max),
            ("detector.miss_gain", self.miss_gain),
            ("detector.view_miss", self.view_miss),
            ("detector.frame_noise_sigma", self.frame_noise_sigma),
            ("detector.score_noise_sigma", self.score_noise_sigma),
            ("detector.distractor_peak", self.distractor_peak),
            ("detector.mask_boundary_flip", self.mask_boundary_flip),
            ("detector.box_jitter", self.box_jitter),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, v, "0 ..= 1");
            }
        }
        Ok(())
    }
}

/// A binary instance mask cropped to `[u0, v0] .. [u0 + width, v0 + height)`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Mask {
    /// Left column of the crop (px).
    pub u0: u32,
    /// Top row of the crop (px).
    pub v0: u32,
    /// Crop width (px).
    pub width: u32,
    /// Crop height (px).
    pub height: u32,
    /// Row-major bits of the crop, `width * height` long.
    pub bits: Vec<bool>,
}

impl Mask {
    /// Whether image pixel `(u, v)` is in the mask.
    #[must_use]
    pub fn contains(&self, u: u32, v: u32) -> bool {
        if u < self.u0 || v < self.v0 || u >= self.u0 + self.width || v >= self.v0 + self.height {
            return false;
        }
        self.bits[((v - self.v0) * self.width + (u - self.u0)) as usize]
    }

    /// Number of pixels in the mask.
    #[must_use]
    pub fn area_px(&self) -> usize {
        self.bits.iter().filter(|b| **b).count()
    }

    /// The mask as a full image of `width * height` bits.
    #[must_use]
    pub fn to_full(&self, width: u32, height: u32) -> Vec<bool> {
        let mut out = vec![false; (width * height) as usize];
        for dv in 0..self.height {
            for du in 0..self.width {
                let (u, v) = (self.u0 + du, self.v0 + dv);
                if u < width && v < height && self.bits[(dv * self.width + du) as usize] {
                    out[(v * width + u) as usize] = true;
                }
            }
        }
        out
    }
}

/// One detection, in the form a Mask R-CNN head gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Best foreground class (0..=5).
    pub class_id: u8,
    /// Its score, `class_scores[class_id]`.
    pub score: f32,
    /// Normalised scores: six classes then background, summing to 1.
    pub class_scores: [f32; NUM_SCORES],
    /// Box `[x0, y0, x1, y1]` in pixels (x1, y1 exclusive edges).
    pub box_px: [f32; 4],
    /// Instance mask.
    pub mask: Mask,
    /// Ground truth: the object that produced it (a real detector would not know).
    pub gt_instance_id: u16,
}

/// Ground truth for one object seen in a frame (at least one visible pixel); serialisable for
/// evaluation exports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InstanceTruth {
    /// Instance id (as in the id buffer).
    pub instance_id: u16,
    /// What it is.
    pub kind: ObjectKind,
    /// Pixels where it is the first surface.
    pub visible_px: u32,
    /// Pixels it would cover unoccluded, inside the image.
    pub amodal_px: u32,
    /// Share of its projected bounding box outside the image (0..1).
    pub truncation: f64,
    /// Horizontal distance from the camera to its centre (m).
    pub distance_m: f64,
    /// Azimuth of the camera around the object, in the object's frame (rad; 0 = from the front).
    pub view_azimuth_rad: f64,
    /// Visible box `[u0, v0, u1, v1]`, inclusive pixel indices.
    pub visible_box: [u32; 4],
    /// The detector's geometric difficulty (0..1).
    pub difficulty: f64,
    /// The detector's view hardness at this azimuth (0..1).
    pub view_hardness: f64,
}

#[derive(Debug, Clone)]
struct ObjectModel {
    amp: Vec<f64>,
    phase: Vec<f64>,
    threshold: f64,
    selector_amp: Vec<f64>,
    selector_phase: Vec<f64>,
    partners: [usize; 2],
    instance_confusion: f64,
}

/// Plausible confusions: for each true class, relative weights of the other classes.
const CONFUSION: [[f64; NUM_CLASSES]; NUM_CLASSES] = [
    // couch: bed, dining table
    [0.0, 0.08, 0.55, 0.2, 0.05, 0.12],
    // potted plant: toilet, couch, tv
    [0.2, 0.0, 0.1, 0.2, 0.3, 0.2],
    // bed: couch, dining table
    [0.55, 0.05, 0.0, 0.3, 0.05, 0.05],
    // dining table: bed, couch, tv
    [0.3, 0.1, 0.35, 0.0, 0.05, 0.2],
    // toilet: potted plant, couch
    [0.3, 0.35, 0.1, 0.1, 0.0, 0.15],
    // tv: dining table, couch
    [0.3, 0.1, 0.2, 0.35, 0.05, 0.0],
];

/// Which classes a distractor is mistaken for, with relative weights.
fn distractor_looks(kind: DistractorKind) -> [f64; NUM_CLASSES] {
    match kind {
        DistractorKind::Chair => [0.5, 0.05, 0.05, 0.3, 0.1, 0.0],
        DistractorKind::Cabinet => [0.05, 0.0, 0.15, 0.35, 0.05, 0.4],
        DistractorKind::Shelf => [0.2, 0.05, 0.05, 0.1, 0.0, 0.6],
        DistractorKind::Lamp => [0.0, 0.75, 0.0, 0.0, 0.1, 0.15],
    }
}

/// The synthetic detector for one scene.
#[derive(Debug, Clone)]
pub struct Detector {
    config: DetectorConfig,
    models: Vec<ObjectModel>,
}

fn fourier(amp: &[f64], phase: &[f64], a: f64) -> f64 {
    amp.iter()
        .zip(phase)
        .enumerate()
        .map(|(k, (m, p))| m * ((k as f64 + 1.0) * a + p).cos())
        .sum()
}

impl Detector {
    /// Draws the per-object error model for `scene`.
    ///
    /// # Errors
    /// [`SimError::Config`] when `config` is out of range.
    pub fn new(scene: &Scene, config: DetectorConfig) -> Result<Self, SimError> {
        config.validate()?;
        let models = scene
            .objects
            .iter()
            .map(|o| {
                let mut r = Rng::new(rng::hash(&[
                    config.seed,
                    scene.seed,
                    u64::from(o.instance_id),
                    0x6465_7465,
                ]));
                let n = config.view_harmonics as usize;
                let draw = |r: &mut Rng| -> (Vec<f64>, Vec<f64>) {
                    let amp: Vec<f64> = (0..n).map(|k| r.range(0.4, 1.0) / (k as f64 + 1.0)).collect();
                    let total: f64 = amp.iter().sum();
                    (
                        amp.iter().map(|a| a / total).collect(),
                        (0..n).map(|_| r.range(0.0, std::f64::consts::TAU)).collect(),
                    )
                };
                let (amp, phase) = draw(&mut r);
                let (selector_amp, selector_phase) = draw(&mut r);
                // Threshold at the quantile that makes this object's hard share close to the target.
                let share = (config.hard_view_share * r.range(0.5, 1.5)).clamp(0.0, 0.95);
                let mut samples: Vec<f64> = (0..128)
                    .map(|i| fourier(&amp, &phase, f64::from(i) * std::f64::consts::TAU / 128.0))
                    .collect();
                samples.sort_by(f64::total_cmp);
                let q = (((1.0 - share) * 127.0).round() as usize).min(127);
                let threshold = samples[q];
                let weights = match o.kind {
                    ObjectKind::Target(c) => CONFUSION[c.id()],
                    ObjectKind::Distractor(d) => distractor_looks(d),
                };
                let first = r.weighted(&weights);
                let mut rest = weights;
                rest[first] = 0.0;
                let second = if rest.iter().any(|w| *w > 0.0) {
                    r.weighted(&rest)
                } else {
                    first
                };
                ObjectModel {
                    amp,
                    phase,
                    threshold,
                    selector_amp,
                    selector_phase,
                    partners: [first, second],
                    instance_confusion: r.range(0.0, config.instance_confusion_max),
                }
            })
            .collect();
        Ok(Self { config, models })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// View hardness (0..1) of object `instance_id` seen from azimuth `azimuth_rad` in its frame.
    #[must_use]
    pub fn view_hardness(&self, instance_id: u16, azimuth_rad: f64) -> f64 {
        let Some(m) = usize::from(instance_id)
            .checked_sub(1)
            .and_then(|i| self.models.get(i))
        else {
            return 0.0;
        };
        let f = fourier(&m.amp, &m.phase, azimuth_rad);
        1.0 / (1.0 + (-(f - m.threshold) / 0.04).exp())
    }

    /// Detects objects in a rendered frame. `world_from_base` is the true pose the frame was
    /// rendered from; `frame_index` seeds the per-frame noise. Fills `detections` and `truth`.
    #[allow(
        clippy::too_many_arguments,
        reason = "plain inputs of one frame, kept apart for the in-process API"
    )]
    pub fn detect(
        &self,
        scene: &Scene,
        camera: &CameraConfig,
        world_from_base: &Pose2,
        frame: &RgbdFrame,
        pixels: &InstancePixels,
        frame_index: u64,
        detections: &mut Vec<Detection>,
        truth: &mut Vec<InstanceTruth>,
    ) {
        detections.clear();
        truth.clear();
        let Some(k) = frame.intrinsics else {
            return;
        };
        let c = &self.config;
        let area_scale = (640.0 * 480.0) / (f64::from(k.width) * f64::from(k.height));
        let min_px = (f64::from(c.min_visible_px) / area_scale).max(4.0);
        let cam_xy = world_from_base.transform([camera.forward_offset_m, 0.0]);
        for o in &scene.objects {
            let id = o.instance_id;
            let idx = usize::from(id);
            let visible = pixels.visible_px.get(idx).copied().unwrap_or(0);
            if visible == 0 {
                continue;
            }
            let amodal = pixels.amodal_px.get(idx).copied().unwrap_or(visible).max(visible);
            let truncation = truncation(&k, camera, world_from_base, o.pose, o.size_m);
            let distance_m = (o.pose.x_m - cam_xy[0]).hypot(o.pose.y_m - cam_xy[1]);
            let local = o.pose.inverse_transform(cam_xy);
            let view_azimuth_rad = wrap_angle(local[1].atan2(local[0]));
            let q_dist = ((distance_m - c.near_m) / (c.far_m - c.near_m)).clamp(0.0, 1.0);
            let q_occ = 1.0 - f64::from(visible) / f64::from(amodal);
            let px_ref = f64::from(visible) * area_scale;
            let q_size =
                (1.0 - (px_ref / 100.0).max(1.0).ln() / (c.size_easy_px / 100.0).ln()).clamp(0.0, 1.0);
            let geo = (c.distance_weight * q_dist
                + c.occlusion_weight * q_occ
                + c.truncation_weight * truncation
                + c.size_weight * q_size)
                .clamp(0.0, 1.0);
            let hard = self.view_hardness(id, view_azimuth_rad);
            truth.push(InstanceTruth {
                instance_id: id,
                kind: o.kind,
                visible_px: visible,
                amodal_px: amodal,
                truncation,
                distance_m,
                view_azimuth_rad,
                visible_box: pixels.visible_box[idx],
                difficulty: geo,
                view_hardness: hard,
            });
            if f64::from(visible) < min_px {
                continue;
            }
            let m = &self.models[idx - 1];
            let mut r = Rng::new(rng::hash(&[c.seed, scene.seed, frame_index, u64::from(id)]));
            let selector = fourier(&m.selector_amp, &m.selector_phase, view_azimuth_rad);
            let confuser = if selector >= 0.0 {
                m.partners[0]
            } else {
                m.partners[1]
            };
            let mut scores = [0.0f64; NUM_SCORES];
            match o.kind {
                ObjectKind::Target(class) => {
                    let conf = (c.view_confusion * hard
                        + c.geometric_confusion * geo
                        + m.instance_confusion
                        + c.frame_noise_sigma * r.normal())
                    .clamp(0.0, 0.95);
                    let fg = (1.0 - c.miss_gain * geo - c.view_miss * hard
                        + c.frame_noise_sigma * r.normal())
                    .clamp(0.02, 0.99);
                    let s_true = fg * (1.0 - conf) * 0.95;
                    let s_conf = fg * conf * 0.8;
                    scores[class.id()] = s_true;
                    scores[confuser] += s_conf;
                    spread(
                        &mut scores,
                        fg - s_true - s_conf,
                        &CONFUSION[class.id()],
                        &[class.id(), confuser],
                    );
                    scores[BACKGROUND_INDEX] = 1.0 - fg;
                }
                ObjectKind::Distractor(kind) => {
                    let fg = (c.distractor_peak * hard * (1.0 - geo) + c.frame_noise_sigma * r.normal())
                        .clamp(0.01, 0.99);
                    scores[confuser] = fg * 0.8;
                    spread(&mut scores, fg * 0.2, &distractor_looks(kind), &[confuser]);
                    scores[BACKGROUND_INDEX] = 1.0 - fg;
                }
            }
            for s in &mut scores {
                *s *= (c.score_noise_sigma * r.normal()).exp();
            }
            let total: f64 = scores.iter().sum();
            let class_scores = scores.map(|s| (s / total.max(1e-12)) as f32);
            let (best, score) = class_scores[..NUM_CLASSES]
                .iter()
                .enumerate()
                .fold((0, 0.0f32), |b, (i, s)| if *s > b.1 { (i, *s) } else { b });
            if score < c.min_score {
                continue;
            }
            let mask = noisy_mask(
                frame,
                id,
                pixels.visible_box[idx],
                c.mask_boundary_flip * (0.3 + 0.7 * geo),
                rng::hash(&[c.seed, frame_index, u64::from(id), 0x6d61]),
            );
            if mask.area_px() == 0 {
                continue;
            }
            let box_px = jittered_box(&mask, &k, c.box_jitter * (0.3 + 0.7 * geo), &mut r);
            detections.push(Detection {
                class_id: best as u8,
                score,
                class_scores,
                box_px,
                mask,
                gt_instance_id: id,
            });
        }
    }
}

/// Adds `mass` to the entries not in `skip`, in proportion to `weights`.
fn spread(scores: &mut [f64; NUM_SCORES], mass: f64, weights: &[f64; NUM_CLASSES], skip: &[usize]) {
    let total: f64 = (0..NUM_CLASSES)
        .filter(|i| !skip.contains(i))
        .map(|i| weights[i] + 0.02)
        .sum();
    if total <= 0.0 || mass <= 0.0 {
        return;
    }
    for i in (0..NUM_CLASSES).filter(|i| !skip.contains(i)) {
        scores[i] += mass * (weights[i] + 0.02) / total;
    }
}

/// Share of the object's projected bounding box that falls outside the image.
fn truncation(
    k: &Intrinsics,
    camera: &CameraConfig,
    world_from_base: &Pose2,
    pose: Pose2,
    size_m: [f64; 3],
) -> f64 {
    let (s, c) = world_from_base.yaw_rad.sin_cos();
    let cam = world_from_base.transform([camera.forward_offset_m, 0.0]);
    let (mut u0, mut v0, mut u1, mut v1) =
        (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        let p = pose.transform([sx * size_m[0] / 2.0, sy * size_m[1] / 2.0]);
        let dx = p[0] - cam[0];
        let dy = p[1] - cam[1];
        let z = (c * dx + s * dy).max(0.05);
        let x = s * dx - c * dy;
        // Shifted by half a pixel so the image spans 0 ..= width.
        let u = k.fx * x / z + k.cx + 0.5;
        u0 = u0.min(u);
        u1 = u1.max(u);
        for h in [0.0, size_m[2]] {
            let v = k.fy * (camera.height_m - h) / z + k.cy + 0.5;
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
    }
    let area = (u1 - u0) * (v1 - v0);
    if area <= 0.0 {
        return 0.0;
    }
    let cw = (u1.min(f64::from(k.width)) - u0.max(0.0)).max(0.0);
    let ch = (v1.min(f64::from(k.height)) - v0.max(0.0)).max(0.0);
    (1.0 - cw * ch / area).clamp(0.0, 1.0)
}

/// The object's visible pixels with boundary pixels flipped in 2×2 blocks with probability `p`.
fn noisy_mask(frame: &RgbdFrame, id: u16, vbox: [u32; 4], p: f64, seed: u64) -> Mask {
    let (w, h) = (frame.width(), frame.height());
    let u0 = vbox[0].saturating_sub(1);
    let v0 = vbox[1].saturating_sub(1);
    let u1 = (vbox[2] + 1).min(w - 1);
    let v1 = (vbox[3] + 1).min(h - 1);
    let at = |u: u32, v: u32| frame.instance_id[(v * w + u) as usize] == id;
    let mut bits = Vec::with_capacity(((u1 - u0 + 1) * (v1 - v0 + 1)) as usize);
    let (mut mu0, mut mv0, mut mu1, mut mv1) = (u32::MAX, u32::MAX, 0, 0);
    for v in v0..=v1 {
        for u in u0..=u1 {
            let inside = at(u, v);
            let boundary = (u > 0 && at(u - 1, v) != inside)
                || (u + 1 < w && at(u + 1, v) != inside)
                || (v > 0 && at(u, v - 1) != inside)
                || (v + 1 < h && at(u, v + 1) != inside);
            let on = if boundary && rng::unit(rng::hash(&[seed, u64::from(u / 2), u64::from(v / 2)])) < p {
                !inside
            } else {
                inside
            };
            if on {
                mu0 = mu0.min(u);
                mv0 = mv0.min(v);
                mu1 = mu1.max(u);
                mv1 = mv1.max(v);
            }
            bits.push(on);
        }
    }
    if mu0 == u32::MAX {
        return Mask::default();
    }
    // Crop to the bits that are set.
    let cw = u1 - u0 + 1;
    let mut out = Vec::with_capacity(((mu1 - mu0 + 1) * (mv1 - mv0 + 1)) as usize);
    for v in mv0..=mv1 {
        for u in mu0..=mu1 {
            out.push(bits[((v - v0) * cw + (u - u0)) as usize]);
        }
    }
    Mask {
        u0: mu0,
        v0: mv0,
        width: mu1 - mu0 + 1,
        height: mv1 - mv0 + 1,
        bits: out,
    }
}

fn jittered_box(mask: &Mask, k: &Intrinsics, sigma: f64, r: &mut Rng) -> [f32; 4] {
    let bw = f64::from(mask.width);
    let bh = f64::from(mask.height);
    let x0 = f64::from(mask.u0) + sigma * bw * r.normal();
    let y0 = f64::from(mask.v0) + sigma * bh * r.normal();
    let x1 = f64::from(mask.u0 + mask.width) + sigma * bw * r.normal();
    let y1 = f64::from(mask.v0 + mask.height) + sigma * bh * r.normal();
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    let x0c = x0.clamp(0.0, w - 1.0);
    let y0c = y0.clamp(0.0, h - 1.0);
    [
        x0c as f32,
        y0c as f32,
        x1.clamp(x0c + 1.0, w) as f32,
        y1.clamp(y0c + 1.0, h) as f32,
    ]
}

/// The class a detection would need to be right, for a target object.
#[must_use]
pub fn true_class(scene: &Scene, d: &Detection) -> Option<ObjectClass> {
    scene.object(d.gt_instance_id).and_then(|o| o.kind.class())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly")]
    use super::*;
    use crate::scene::SceneConfig;

    #[test]
    fn confusions_never_name_the_true_class() {
        for (c, row) in CONFUSION.iter().enumerate() {
            assert_eq!(row[c], 0.0);
            assert!(row.iter().sum::<f64>() > 0.9);
        }
    }

    #[test]
    fn view_hardness_is_smooth_and_has_hard_and_easy_sectors() {
        let scene = Scene::generate(3, &SceneConfig::default()).unwrap();
        let det = Detector::new(&scene, DetectorConfig::default()).unwrap();
        let mut hard_share = 0.0;
        for o in &scene.objects {
            let h: Vec<f64> = (0..360)
                .map(|d| det.view_hardness(o.instance_id, f64::from(d).to_radians()))
                .collect();
            let max_jump = h.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
            // A steep but continuous sigmoid: one degree never flips easy to hard.
            assert!(
                max_jump < 0.5,
                "object {}: jump {max_jump} per degree",
                o.instance_id
            );
            hard_share += h.iter().filter(|x| **x > 0.5).count() as f64 / 360.0;
        }
        let mean = hard_share / scene.objects.len() as f64;
        assert!(mean > 0.15 && mean < 0.45, "mean hard share {mean}");
    }
}
