//! Reconciling sessions into one COCO dataset: per session the snapshot is chosen and indexed, then its
//! keyframes are read one at a time, projected, and written (PNG, annotations, raw detections).
//!
//! A session that cannot be labelled (unreadable files, no snapshot, wrong class names, an index over
//! budget) is reported and counted, and the next session is reconciled; a keyframe that cannot be labelled
//! (a record that does not decode, no depth, no odometry, a bad pose) is skipped and counted. Only failing
//! to write the output stops the run.

use std::collections::HashSet;
use std::path::PathBuf;
use std::time::Instant;

use lcm_types::lookaround::{Detections, ObjectSnapshot, RgbdFrame};
use lookaround_daemon::pose::isometry_from_pose;
use lookaround_map::{DepthImage, Frame, MapConfig, PinholeIntrinsics, Projection, VoxelIndex};
use lookaround_queue::Session;
use serde_json::{Value, json};

use crate::coco::{self, DatasetWriter, column_major_runs, segmentation};
use crate::config::ReconcileConfig;
use crate::error::ReconcileError;
use crate::objects::{Label, LabelObject, label_objects};
use crate::quality::{CONFIDENT_SCORE, Prediction, Quality, Truth};
use crate::session::{Assembler, Keyframe, choose_snapshot, read_session};

/// Reasons named per session, at most (the count is always complete).
const MAX_NAMED: usize = 20;

/// What one session gave.
#[derive(Debug, Clone, Default)]
pub struct SessionReport {
    /// The session name (the file stem before the sequence number).
    pub name: String,
    /// Its files.
    pub files: Vec<PathBuf>,
    /// The report's per-session object (snapshot used, counts, timing, skips).
    pub summary: Value,
    /// Keyframes labelled.
    pub images: u64,
    /// Annotations written.
    pub annotations: u64,
    /// Keyframes skipped.
    pub skipped: u64,
    /// Median time per keyframe for the projection alone, and for everything (decode, projection, masks,
    /// PNG, JSON), ms.
    pub ms_per_keyframe: (f64, f64),
}

/// What a run gave.
#[derive(Debug, Default)]
pub struct Report {
    /// Sessions reconciled.
    pub sessions: Vec<SessionReport>,
    /// Sessions that could not be: (name, error).
    pub failed: Vec<(String, String)>,
    /// Quality against truth, when a truth directory was given.
    pub quality: Option<Quality>,
}

/// Everything one run needs besides the sessions.
#[derive(Debug)]
pub struct Settings<'a> {
    /// `[reconcile]`.
    pub reconcile: &'a ReconcileConfig,
    /// `[map]` as the sessions were recorded with: class names, depth range, frame bounds, budget.
    pub map: &'a MapConfig,
    /// Largest record read from a session file (`QueueConfig::record_limit_bytes`).
    pub record_limit_bytes: usize,
    /// The simulator's truth for the (single) session, to score the labels with.
    pub truth: Option<&'a Truth>,
}

/// Reconciles `sessions` into the dataset directory `out` (absent or empty).
pub fn reconcile(
    sessions: &[Session],
    out: &std::path::Path,
    settings: &Settings<'_>,
) -> Result<Report, ReconcileError> {
    settings
        .reconcile
        .validate()
        .map_err(|what| ReconcileError::Truth {
            path: PathBuf::from("[reconcile]"),
            what,
        })?;
    let mut writer = DatasetWriter::create(out)?;
    let mut report = Report {
        quality: settings.truth.map(|_| Quality {
            explore_threshold: settings.map.score_threshold,
            ..Quality::default()
        }),
        ..Report::default()
    };
    let class_names = lookaround_map::class_names(settings.map.num_classes, settings.map.background_class);
    for session in sessions {
        match reconcile_session(
            session,
            &class_names,
            settings,
            &mut writer,
            report.quality.as_mut(),
        ) {
            Ok(s) => report.sessions.push(s),
            Err(ReconcileError::Write { path, source }) => {
                return Err(ReconcileError::Write { path, source });
            }
            Err(ReconcileError::Png { path, source }) => return Err(ReconcileError::Png { path, source }),
            Err(e) => report.failed.push((session.name.clone(), e.to_string())),
        }
    }
    let mut head = serde_json::Map::new();
    head.insert(
        "info".into(),
        json!({"description": "lookaround pseudo-labels (Disagreement Reconciliation)"}),
    );
    head.insert(
        "categories".into(),
        coco::categories(&class_names, settings.map.background_class),
    );
    head.insert("reconcile".into(), summary(&report, settings, &writer));
    writer.finish(&head)?;
    Ok(report)
}

/// The top-level `reconcile` object of `annotations.json`.
fn summary(report: &Report, settings: &Settings<'_>, writer: &DatasetWriter) -> Value {
    let cfg = settings.reconcile;
    json!({
        "tolerance_m": cfg.tolerance_m,
        "tolerance_rule": "own voxel, else the nearest object-voxel centre among its 26 neighbours within tolerance_m",
        "min_pixels_at_640x480": cfg.min_pixels,
        "min_observations": cfg.min_observations,
        "min_voxels": cfg.min_voxels,
        "merge_touching": cfg.merge_touching,
        "floor_max_z_m": cfg.floor_max_z_m,
        "depth_range_m": [settings.map.depth_min_m, settings.map.depth_max_m],
        "class_names": lookaround_map::class_names(settings.map.num_classes, settings.map.background_class),
        "images": writer.images,
        "annotations": writer.annotations,
        "raw_detections": writer.detections,
        "sessions": report.sessions.iter().map(|s| s.summary.clone()).collect::<Vec<_>>(),
        "sessions_failed": report.failed.iter().map(|(n, e)| json!({"session": n, "error": e})).collect::<Vec<_>>(),
        "quality": report.quality.as_ref().map(Quality::to_json),
    })
}

/// The snapshot's objects usable as labels, and their voxel lists.
fn check_snapshot<'s>(
    chosen: &'s crate::session::ChosenSnapshot,
    class_names: &[String],
    background: usize,
) -> Result<(Vec<&'s ObjectSnapshot>, u64), ReconcileError> {
    let s = &chosen.snapshot;
    if s.class_names != class_names {
        return Err(ReconcileError::ClassNames {
            path: chosen.file.clone(),
            stamp_ns: s.stamp_ns,
            found: s.class_names.clone(),
            expected: class_names.to_vec(),
        });
    }
    let mut bad = 0u64;
    let objects = s
        .objects
        .iter()
        .filter(|o| {
            let ok = usize::try_from(o.class_id).is_ok_and(|c| c < class_names.len() && c != background)
                && o.mean_class_scores.len() == class_names.len();
            bad += u64::from(!ok);
            ok
        })
        .collect();
    Ok((objects, bad))
}

fn median_ms(ns: &mut [u64]) -> f64 {
    if ns.is_empty() {
        return f64::NAN;
    }
    ns.sort_unstable();
    ns[ns.len() / 2] as f64 / 1e6
}

/// Per-session state while its keyframes stream through.
struct Labeller<'a> {
    session: &'a Session,
    settings: &'a Settings<'a>,
    objects: Vec<LabelObject>,
    index: VoxelIndex,
    projection: Projection,
    depth: Vec<u16>,
    runs: Vec<u32>,
    mask: Vec<bool>,
    used_names: HashSet<String>,
    skipped: u64,
    skipped_named: Vec<String>,
    images: u64,
    annotations: u64,
    dropped_small: u64,
    dropped_few_views: u64,
    dropped_few_voxels: u64,
    detections: u64,
    project_ns: Vec<u64>,
    total_ns: Vec<u64>,
}

/// Why a keyframe is skipped.
struct Skip(String);

fn reconcile_session(
    session: &Session,
    class_names: &[String],
    settings: &Settings<'_>,
    writer: &mut DatasetWriter,
    mut quality: Option<&mut Quality>,
) -> Result<SessionReport, ReconcileError> {
    let chosen = choose_snapshot(session, settings.record_limit_bytes)?;
    let background = settings.map.background_class;
    let (objects, bad_objects) = check_snapshot(&chosen, class_names, background)?;
    let budget = match settings.reconcile.index_budget_bytes {
        0 => settings.map.budget_bytes,
        b => b,
    };
    let mut rules = label_objects(
        &objects,
        chosen.snapshot.voxel_size_m,
        background,
        settings.reconcile,
    );
    let lists: Vec<&[[i32; 3]]> = rules.objects.iter().map(|o| o.voxels.as_slice()).collect();
    let index = VoxelIndex::new(chosen.snapshot.voxel_size_m, &lists, budget).map_err(|source| {
        ReconcileError::Snapshot {
            path: chosen.file.clone(),
            stamp_ns: chosen.snapshot.stamp_ns,
            source,
        }
    })?;
    drop(lists);
    let not_labels = |why: Label| rules.objects.iter().filter(|o| o.label == why).count();
    let objects_summary = json!({
        "floor_voxels_left_out": rules.floor_voxels,
        "objects_merged": rules.merged,
        "label_objects": rules.objects.len(),
        "not_labels_few_voxels": not_labels(Label::FewVoxels),
        "not_labels_few_views": not_labels(Label::FewViews),
    });
    for o in &mut rules.objects {
        o.voxels = Vec::new(); // indexed; not needed any more
    }
    let mut labeller = Labeller {
        session,
        settings,
        objects: rules.objects,
        index,
        projection: Projection::default(),
        depth: Vec::new(),
        runs: Vec::new(),
        mask: Vec::new(),
        used_names: HashSet::new(),
        skipped: 0,
        skipped_named: Vec::new(),
        images: 0,
        annotations: 0,
        dropped_small: 0,
        dropped_few_views: 0,
        dropped_few_voxels: 0,
        detections: 0,
        project_ns: Vec::new(),
        total_ns: Vec::new(),
    };
    let mut assembler = Assembler::default();
    let stopped = read_session(session, settings.record_limit_bytes, |_, m| {
        match assembler.push(&m) {
            Ok(Some(k)) => labeller.keyframe(&k, writer, quality.as_deref_mut())?,
            Ok(None) => {}
            Err(why) => labeller.skip(why),
        }
        Ok(())
    })?;
    if let Some(k) = assembler.take() {
        labeller.keyframe(&k, writer, quality)?;
    }
    let snapshot = &chosen.snapshot;
    let ms = (
        median_ms(&mut labeller.project_ns),
        median_ms(&mut labeller.total_ns),
    );
    let summary = json!({
        "session": session.name,
        "files": session.files,
        "snapshot": {
            "file": chosen.file,
            "stamp_ns": snapshot.stamp_ns,
            "reason": snapshot.reason,
            "why": chosen.why,
            "objects": snapshot.objects.len(),
            "objects_unusable": bad_objects,
            "voxels": labeller.index.voxels(),
            "index_bytes": labeller.index.reserved_bytes(),
            "undecodable_snapshots": chosen.undecodable,
            "filter": objects_summary,
        },
        "images": labeller.images,
        "annotations": labeller.annotations,
        "objects_dropped_small": labeller.dropped_small,
        "objects_dropped_few_views": labeller.dropped_few_views,
        "objects_dropped_few_voxels": labeller.dropped_few_voxels,
        "raw_detections": labeller.detections,
        "keyframes_skipped": labeller.skipped,
        "skipped": labeller.skipped_named,
        "files_read_partly": stopped,
        "ms_per_keyframe": {"projection_p50": ms.0, "total_p50": ms.1},
    });
    Ok(SessionReport {
        name: session.name.clone(),
        files: session.files.clone(),
        summary,
        images: labeller.images,
        annotations: labeller.annotations,
        skipped: labeller.skipped,
        ms_per_keyframe: ms,
    })
}

/// Checks what the projection needs of a frame, naming what is wrong.
fn check_frame(frame: &RgbdFrame, max_pixels: usize) -> Result<(u32, u32), Skip> {
    let fail = |what: String| Skip(format!("frame {}: {what}", frame.sequence));
    let (w, h) = (u32::try_from(frame.width), u32::try_from(frame.height));
    let (Ok(w), Ok(h)) = (w, h) else {
        return Err(fail(format!(
            "size {}x{}: expected positive",
            frame.width, frame.height
        )));
    };
    let pixels = w as usize * h as usize;
    if pixels == 0 || pixels > max_pixels {
        return Err(fail(format!(
            "size {w}x{h}: expected 1 to {max_pixels} pixels ([map] max_image_pixels)"
        )));
    }
    if frame.depth_z16.len() != pixels * 2 {
        return Err(fail(format!(
            "{} depth bytes, expected {} (z16 {w}x{h}): no depth, cannot project",
            frame.depth_z16.len(),
            pixels * 2
        )));
    }
    if frame.color_rgb8.len() != pixels * 3 {
        return Err(fail(format!(
            "{} colour bytes, expected {} (rgb8 {w}x{h})",
            frame.color_rgb8.len(),
            pixels * 3
        )));
    }
    Ok((w, h))
}

impl Labeller<'_> {
    fn skip(&mut self, why: String) {
        self.skipped += 1;
        if self.skipped_named.len() < MAX_NAMED {
            self.skipped_named.push(why);
        }
    }

    fn keyframe(
        &mut self,
        k: &Keyframe,
        writer: &mut DatasetWriter,
        quality: Option<&mut Quality>,
    ) -> Result<(), ReconcileError> {
        let started = Instant::now();
        match self.label(k, writer, quality, started) {
            Ok(()) => {
                self.total_ns.push(started.elapsed().as_nanos() as u64);
                Ok(())
            }
            Err(Ok(Skip(why))) => {
                self.skip(why);
                Ok(())
            }
            Err(Err(e)) => Err(e),
        }
    }

    fn label(
        &mut self,
        k: &Keyframe,
        writer: &mut DatasetWriter,
        quality: Option<&mut Quality>,
        started: Instant,
    ) -> Result<(), Result<Skip, ReconcileError>> {
        let frame = &k.frame;
        let seq = frame.sequence;
        let (w, h) = check_frame(frame, self.settings.map.max_image_pixels).map_err(Ok)?;
        let odometry = k
            .odometry
            .as_ref()
            .ok_or_else(|| Ok(Skip(format!("frame {seq}: no odometry recorded with it"))))?;
        let pose_err = |which: &str, e: lookaround_daemon::pose::PoseError| {
            Ok(Skip(format!("frame {seq}: {which}: {e}")))
        };
        let odom_from_base = isometry_from_pose(&odometry.pose).map_err(|e| pose_err("odometry pose", e))?;
        let base_from_camera =
            isometry_from_pose(&frame.base_from_camera).map_err(|e| pose_err("base_from_camera", e))?;
        self.depth.clear();
        self.depth.extend(
            frame
                .depth_z16
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]])),
        );
        let map_frame = Frame {
            stamp_ns: frame.stamp_ns,
            depth: DepthImage {
                width: w,
                height: h,
                depth: &self.depth,
                metres_per_unit: frame.depth_scale_m,
            },
            intrinsics: PinholeIntrinsics {
                fx: frame.fx_px,
                fy: frame.fy_px,
                cx: frame.cx_px,
                cy: frame.cy_px,
            },
            world_from_camera: odom_from_base * base_from_camera,
            detections: &[],
        };
        self.index
            .project(
                &map_frame,
                self.settings.map,
                self.settings.reconcile.tolerance_m,
                &mut self.projection,
            )
            .map_err(|e| Ok(Skip(format!("frame {seq}: {e}"))))?;
        self.project_ns.push(started.elapsed().as_nanos() as u64);

        // The image.
        let mut name = format!("{seq:06}");
        let mut n = 1;
        while self.used_names.contains(&name) {
            name = format!("{seq:06}_{n}");
            n += 1;
        }
        self.used_names.insert(name.clone());
        let session = &self.session.name;
        let dir = writer.out().join("images").join(session);
        std::fs::create_dir_all(&dir).map_err(|e| Err(ReconcileError::write(&dir)(e)))?;
        coco::write_rgb_png(&dir.join(format!("{name}.png")), w, h, &frame.color_rgb8).map_err(Err)?;
        let image_id = writer.next_image_id();
        writer
            .image(&json!({
                "id": image_id,
                "file_name": format!("{session}/{name}.png"),
                "width": w,
                "height": h,
                "session": session,
                "sequence": seq,
                "stamp_ns": frame.stamp_ns,
            }))
            .map_err(Err)?;
        self.images += 1;

        // The pseudo-labels.
        let min_px = self.settings.reconcile.min_pixels_for(w, h);
        let mut reconciled = Vec::new();
        let want_pixels = quality.is_some();
        for o in &self.projection.objects {
            if o.pixels < min_px {
                self.dropped_small += 1;
                continue;
            }
            let object = &self.objects[o.object as usize];
            match object.label {
                Label::Yes => {}
                Label::FewViews => {
                    self.dropped_few_views += 1;
                    continue;
                }
                Label::FewVoxels => {
                    self.dropped_few_voxels += 1;
                    continue;
                }
            }
            let label = o.object + 1;
            let labels = &self.projection.labels;
            column_major_runs(
                w,
                h,
                o.x_min,
                o.x_max,
                |x, y| labels[(y * w + x) as usize] == label,
                &mut self.runs,
            );
            writer
                .annotation(json!({
                    "image_id": image_id,
                    "category_id": object.class_id,
                    "bbox": [o.x_min, o.y_min, o.x_max - o.x_min + 1, o.y_max - o.y_min + 1],
                    "area": o.pixels,
                    "segmentation": segmentation(w, h, &self.runs),
                    "iscrowd": 0,
                    "object_id": object.id,
                    "mean_class_scores": object.mean_class_scores,
                }))
                .map_err(Err)?;
            self.annotations += 1;
            if want_pixels {
                let pixels = (o.y_min..=o.y_max)
                    .flat_map(|y| (o.x_min..=o.x_max).map(move |x| y * w + x))
                    .filter(|i| labels[*i as usize] == label)
                    .collect();
                reconciled.push(Prediction {
                    class_id: usize::try_from(object.class_id).unwrap_or(usize::MAX),
                    pixels,
                    box_px: [
                        f64::from(o.x_min),
                        f64::from(o.y_min),
                        f64::from(o.x_max) + 1.0,
                        f64::from(o.y_max) + 1.0,
                    ],
                });
            }
        }

        // The raw detections of the same frame.
        let mut raw = Vec::new();
        if let Some(d) = &k.detections {
            raw = self
                .detections(d, image_id, w, h, want_pixels, writer)
                .map_err(Err)?;
        }
        if let (Some(q), Some(truth)) = (quality, self.settings.truth) {
            match truth.image(seq, w, h).map_err(Err)? {
                None => q.frames_without_truth += 1,
                Some(t) => {
                    q.reconciled.add(&t, min_px, &reconciled);
                    let above = |s: f32| -> Vec<Prediction> {
                        raw.iter()
                            .filter(|(score, _)| *score >= s)
                            .map(|(_, p)| p.clone())
                            .collect()
                    };
                    q.raw_explore.add(&t, min_px, &above(q.explore_threshold));
                    q.raw_confident.add(&t, min_px, &above(CONFIDENT_SCORE));
                }
            }
        }
        Ok(())
    }

    /// Writes the frame's detections (COCO results format + class scores); returns them with their pixels
    /// when `want_pixels`. A detection whose mask does not fit the frame or does not decode is skipped and
    /// counted.
    fn detections(
        &mut self,
        d: &Detections,
        image_id: u64,
        w: u32,
        h: u32,
        want_pixels: bool,
        writer: &mut DatasetWriter,
    ) -> Result<Vec<(f32, Prediction)>, ReconcileError> {
        let mut out = Vec::new();
        for (i, det) in d.detections.iter().enumerate() {
            let m = &det.mask;
            let fits = m.x0_px >= 0
                && m.y0_px >= 0
                && m.width >= 0
                && m.height >= 0
                && i64::from(m.x0_px) + i64::from(m.width) <= i64::from(w)
                && i64::from(m.y0_px) + i64::from(m.height) <= i64::from(h);
            let class_ok = usize::try_from(det.class_id)
                .is_ok_and(|c| c < self.settings.map.num_classes && c != self.settings.map.background_class);
            if !fits || !class_ok {
                self.skip(format!(
                    "frame {}: detection {i}: mask window {}x{} at ({}, {}) or class {} does not fit the {w}x{h} frame",
                    d.frame_sequence, m.width, m.height, m.x0_px, m.y0_px, det.class_id
                ));
                continue;
            }
            self.mask.clear();
            self.mask.resize(m.width as usize * m.height as usize, false);
            if let Err(e) = m.decode_into(&mut self.mask) {
                self.skip(format!("frame {}: detection {i}: mask: {e}", d.frame_sequence));
                continue;
            }
            let (x0, y0, mw, mh) = (m.x0_px as u32, m.y0_px as u32, m.width as u32, m.height as u32);
            let mask = &self.mask;
            let inside = |x: u32, y: u32| {
                x >= x0 && y >= y0 && x < x0 + mw && y < y0 + mh && mask[((y - y0) * mw + (x - x0)) as usize]
            };
            if mw == 0 || mh == 0 {
                column_major_runs(w, h, 0, 0, |_, _| false, &mut self.runs);
            } else {
                column_major_runs(w, h, x0, x0 + mw - 1, inside, &mut self.runs);
            }
            let [bx0, by0, bx1, by1] = det.box_xyxy_px;
            writer.detection(&json!({
                "image_id": image_id,
                "category_id": det.class_id,
                "bbox": [bx0, by0, bx1 - bx0, by1 - by0],
                "score": det.score,
                "segmentation": segmentation(w, h, &self.runs),
                "class_scores": det.class_scores,
            }))?;
            self.detections += 1;
            if want_pixels {
                let pixels = (0..mh)
                    .flat_map(|y| (0..mw).map(move |x| (x, y)))
                    .filter(|(x, y)| mask[(y * mw + x) as usize])
                    .map(|(x, y)| (y0 + y) * w + x0 + x)
                    .collect();
                out.push((
                    det.score,
                    Prediction {
                        class_id: det.class_id as usize,
                        pixels,
                        box_px: det.box_xyxy_px.map(f64::from),
                    },
                ));
            }
        }
        Ok(out)
    }
}
