//! Our messages as Foxglove's: pure functions from a decoded LCM message to the Foxglove message(s) shown for it.

use foxglove::messages::{
    CameraCalibration, Color, CubePrimitive, FrameTransform, Grid, ImageAnnotations, Log,
    Odometry as FoxOdometry, PackedElementField, Point2, PointsAnnotation, Pose, PoseInFrame, PosesInFrame,
    Quaternion, RawImage, SceneEntity, SceneEntityDeletion, SceneUpdate, TextAnnotation, TextPrimitive,
    Timestamp, Vector2, Vector3,
};
use lcm_types::lookaround::{
    Detections, DisagreementMap, Goal, MapSnapshot, Odometry, Pose3, RgbdFrame, Status,
};

/// No rotation: goals, grids and boxes are axis-aligned in their frame.
const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

/// A stamp in nanoseconds since the epoch as Foxglove's timestamp (before the epoch: the epoch; after 2106:
/// Foxglove's largest).
pub fn stamp(ns: i64) -> Timestamp {
    let ns = u64::try_from(ns).unwrap_or(0);
    match u32::try_from(ns / 1_000_000_000) {
        Ok(sec) => Timestamp::new(sec, u32::try_from(ns % 1_000_000_000).unwrap_or(0)),
        Err(_) => Timestamp::MAX,
    }
}

pub(crate) fn pose_of(p: &Pose3) -> Pose {
    let [x, y, z] = p.position_m;
    let [qx, qy, qz, qw] = p.orientation_xyzw;
    Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        }),
    }
}

pub(crate) fn yaw_of([x, y, z, w]: [f64; 4]) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

pub(crate) fn transform(stamp_ns: i64, parent: &str, child: &str, p: &Pose3) -> FrameTransform {
    let pose = pose_of(p);
    FrameTransform {
        timestamp: Some(stamp(stamp_ns)),
        parent_frame_id: parent.to_owned(),
        child_frame_id: child.to_owned(),
        translation: pose.position,
        rotation: pose.orientation,
    }
}

/// Colour (rgb8) and depth (16UC1, the camera's units: the Image panel colours it by value) of a frame.
pub(crate) fn images(f: &RgbdFrame) -> (RawImage, RawImage) {
    let width = u32::try_from(f.width).unwrap_or(0);
    let height = u32::try_from(f.height).unwrap_or(0);
    let image = |encoding: &str, step: u32, data: &[u8]| RawImage {
        timestamp: Some(stamp(f.stamp_ns)),
        frame_id: f.frame_id.clone(),
        width,
        height,
        encoding: encoding.to_owned(),
        step,
        data: data.to_vec().into(),
    };
    (
        image("rgb8", width.saturating_mul(3), &f.color_rgb8),
        image("16UC1", width.saturating_mul(2), &f.depth_z16),
    )
}

/// The frame's pinhole intrinsics in Foxglove's (ROS's) form. Distortion models Foxglove knows keep their
/// coefficients (`brown_conrady` is OpenCV's `plumb_bob`, k1 k2 p1 p2 k3; `kannala_brandt4` is
/// `kannala_brandt`); `none` is `plumb_bob` with no coefficients; `inverse_brown_conrady` (a RealSense
/// model with no Foxglove peer) keeps its name and coefficients, which the 3D panel then ignores.
pub(crate) fn camera_calibration(f: &RgbdFrame) -> CameraCalibration {
    let (model, d) = match f.distortion_model.as_str() {
        "none" | "" => ("plumb_bob".to_owned(), Vec::new()),
        "brown_conrady" | "plumb_bob" => ("plumb_bob".to_owned(), f.distortion.clone()),
        "kannala_brandt4" => ("kannala_brandt".to_owned(), f.distortion.clone()),
        other => (other.to_owned(), f.distortion.clone()),
    };
    let (fx, fy, cx, cy) = (f.fx_px, f.fy_px, f.cx_px, f.cy_px);
    CameraCalibration {
        timestamp: Some(stamp(f.stamp_ns)),
        frame_id: f.frame_id.clone(),
        width: u32::try_from(f.width).unwrap_or(0),
        height: u32::try_from(f.height).unwrap_or(0),
        distortion_model: model,
        d,
        k: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }
}

pub(crate) fn fox_odometry(o: &Odometry) -> FoxOdometry {
    let [vx, vy, vz] = o.twist.linear_m_s;
    let [wx, wy, wz] = o.twist.angular_rad_s;
    FoxOdometry {
        timestamp: Some(stamp(o.stamp_ns)),
        frame_id: o.frame_id.clone(),
        body_frame_id: o.child_frame_id.clone(),
        pose: Some(pose_of(&o.pose)),
        linear_velocity: Some(Vector3 { x: vx, y: vy, z: vz }),
        angular_velocity: Some(Vector3 { x: wx, y: wy, z: wz }),
        pose_covariance: o.pose_covariance.iter().flatten().copied().collect(),
        velocity_covariance: o.twist_covariance.iter().flatten().copied().collect(),
        metadata: Vec::new(),
    }
}

/// A colour per class id, the same in boxes, labels and 3D objects (a fixed palette of 12, cycled).
pub fn class_color(class_id: i16, alpha: f64) -> Color {
    const PALETTE: [(f64, f64, f64); 12] = [
        (0.90, 0.10, 0.29),
        (0.24, 0.71, 0.29),
        (1.00, 0.88, 0.10),
        (0.00, 0.51, 0.78),
        (0.96, 0.51, 0.19),
        (0.57, 0.12, 0.71),
        (0.27, 0.94, 0.94),
        (0.94, 0.20, 0.90),
        (0.82, 0.96, 0.24),
        (0.98, 0.75, 0.83),
        (0.00, 0.50, 0.50),
        (0.67, 0.43, 0.16),
    ];
    let (r, g, b) = PALETTE[usize::from(class_id.unsigned_abs()) % PALETTE.len()];
    Color { r, g, b, a: alpha }
}

fn class_name(names: &[String], class_id: i16) -> String {
    usize::try_from(class_id)
        .ok()
        .and_then(|i| names.get(i))
        .cloned()
        .unwrap_or_else(|| format!("class {class_id}"))
}

/// Each detection's box as a closed outline and its class and score as a label above it.
pub(crate) fn image_annotations(d: &Detections) -> ImageAnnotations {
    let mut points = Vec::with_capacity(d.detections.len());
    let mut texts = Vec::with_capacity(d.detections.len());
    for det in &d.detections {
        let [x0, y0, x1, y1] = det.box_xyxy_px.map(f64::from);
        let color = class_color(det.class_id, 1.0);
        points.push(PointsAnnotation {
            timestamp: Some(stamp(d.stamp_ns)),
            r#type: foxglove::messages::points_annotation::Type::LineLoop as i32,
            points: vec![
                Point2 { x: x0, y: y0 },
                Point2 { x: x1, y: y0 },
                Point2 { x: x1, y: y1 },
                Point2 { x: x0, y: y1 },
            ],
            outline_color: Some(color),
            outline_colors: Vec::new(),
            fill_color: None,
            thickness: 2.0,
            metadata: Vec::new(),
        });
        texts.push(TextAnnotation {
            timestamp: Some(stamp(d.stamp_ns)),
            position: Some(Point2 {
                x: x0,
                y: (y0 - 4.0).max(12.0),
            }),
            text: format!("{} {:.2}", class_name(&d.class_names, det.class_id), det.score),
            font_size: 14.0,
            text_color: Some(Color {
                r: 0.0,
                g: 0.0,
                b: 0.0,
                a: 1.0,
            }),
            background_color: Some(color),
            metadata: Vec::new(),
        });
    }
    ImageAnnotations {
        timestamp: Some(stamp(d.stamp_ns)),
        circles: Vec::new(),
        points,
        texts,
        metadata: vec![foxglove::messages::KeyValuePair {
            key: "detector".to_owned(),
            value: d.detector_name.clone(),
        }],
    }
}

pub(crate) fn goal_poses(g: &Goal) -> (PoseInFrame, PosesInFrame) {
    let flat = |x: f64, y: f64| Pose {
        position: Some(Vector3 { x, y, z: 0.0 }),
        orientation: Some(IDENTITY),
    };
    (
        PoseInFrame {
            timestamp: Some(stamp(g.stamp_ns)),
            frame_id: g.frame_id.clone(),
            pose: Some(flat(g.x_m, g.y_m)),
        },
        PosesInFrame {
            timestamp: Some(stamp(g.stamp_ns)),
            frame_id: g.frame_id.clone(),
            poses: g.path_xy_m.iter().map(|&[x, y]| flat(x, y)).collect(),
        },
    )
}

/// Where a top-down map lies: cell (row, col) covers x in origin.x + [col, col + 1) · resolution and y in
/// origin.y + [row, row + 1) · resolution (row = y index, as Foxglove's grids are laid out).
pub(crate) struct GridGeometry<'a> {
    stamp_ns: i64,
    frame_id: &'a str,
    size: u32,
    resolution_m: f64,
    origin: [f64; 2],
}

impl<'a> GridGeometry<'a> {
    pub(crate) fn of(
        stamp_ns: i64,
        frame_id: &'a str,
        size_cells: i32,
        resolution_m: f64,
        origin: [f64; 2],
    ) -> Self {
        GridGeometry {
            stamp_ns,
            frame_id,
            size: u32::try_from(size_cells).unwrap_or(0),
            resolution_m,
            origin,
        }
    }

    /// One float32 field named `name`; a map whose cell count is not size² is sent with no cells (the
    /// message says what it is, the panel draws nothing rather than a wrong picture).
    pub(crate) fn float_grid(&self, name: &str, cells: &[f32]) -> Grid {
        let whole = usize::try_from(self.size).is_ok_and(|s| s.checked_mul(s) == Some(cells.len()));
        let data: Vec<u8> = if whole {
            cells.iter().flat_map(|v| v.to_le_bytes()).collect()
        } else {
            Vec::new()
        };
        Grid {
            timestamp: Some(stamp(self.stamp_ns)),
            frame_id: self.frame_id.to_owned(),
            pose: Some(Pose {
                position: Some(Vector3 {
                    x: self.origin[0],
                    y: self.origin[1],
                    z: 0.0,
                }),
                orientation: Some(IDENTITY),
            }),
            column_count: if whole { self.size } else { 0 },
            cell_size: Some(Vector2 {
                x: self.resolution_m,
                y: self.resolution_m,
            }),
            row_stride: if whole { self.size * 4 } else { 0 },
            cell_stride: 4,
            fields: vec![PackedElementField {
                name: name.to_owned(),
                offset: 0,
                r#type: foxglove::messages::packed_element_field::NumericType::Float32 as i32,
            }],
            data: data.into(),
        }
    }
}

/// One object as a box: its entity replaces the last message's (every message deletes all first).
struct ObjectBox<'a> {
    id: i64,
    class_id: i16,
    min: [f64; 3],
    max: [f64; 3],
    label: String,
    metadata: Vec<(&'a str, String)>,
}

fn scene(stamp_ns: i64, frame_id: &str, boxes: Vec<ObjectBox<'_>>) -> SceneUpdate {
    let entities = boxes
        .into_iter()
        .map(|b| {
            let centre = |i: usize| 0.5 * (b.min[i] + b.max[i]);
            let size = |i: usize| (b.max[i] - b.min[i]).max(0.0);
            SceneEntity {
                timestamp: Some(stamp(stamp_ns)),
                frame_id: frame_id.to_owned(),
                id: format!("object-{}", b.id),
                lifetime: None,
                frame_locked: false,
                metadata: b
                    .metadata
                    .into_iter()
                    .map(|(key, value)| foxglove::messages::KeyValuePair {
                        key: key.to_owned(),
                        value,
                    })
                    .collect(),
                cubes: vec![CubePrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 {
                            x: centre(0),
                            y: centre(1),
                            z: centre(2),
                        }),
                        orientation: Some(IDENTITY),
                    }),
                    size: Some(Vector3 {
                        x: size(0),
                        y: size(1),
                        z: size(2),
                    }),
                    color: Some(class_color(b.class_id, 0.45)),
                }],
                texts: vec![TextPrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 {
                            x: centre(0),
                            y: centre(1),
                            z: b.max[2] + 0.1,
                        }),
                        orientation: Some(IDENTITY),
                    }),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: Some(class_color(b.class_id, 1.0)),
                    text: b.label,
                }],
                ..SceneEntity::default()
            }
        })
        .collect();
    SceneUpdate {
        deletions: vec![SceneEntityDeletion {
            timestamp: Some(stamp(stamp_ns)),
            r#type: foxglove::messages::scene_entity_deletion::Type::All as i32,
            id: String::new(),
        }],
        entities,
    }
}

pub(crate) fn summary_boxes(m: &DisagreementMap, names: &[String]) -> SceneUpdate {
    let boxes = m
        .objects
        .iter()
        .map(|o| ObjectBox {
            id: i64::from(o.id),
            class_id: o.class_id,
            min: o.bbox_min_m,
            max: o.bbox_max_m,
            label: format!(
                "{} #{} s={:.2}",
                class_name(names, o.class_id),
                o.id,
                o.disagreement
            ),
            metadata: vec![
                ("voxels", o.voxel_count.to_string()),
                ("views", o.num_views.to_string()),
                ("disagreement", o.disagreement.to_string()),
            ],
        })
        .collect();
    scene(m.stamp_ns, &m.frame_id, boxes)
}

/// A snapshot's objects as the boxes of their voxels (voxel (i, j, k) covers [i, i + 1) · voxel size, ...);
/// an object with no voxels is left out.
pub(crate) fn snapshot_boxes(s: &MapSnapshot, names: &[String]) -> SceneUpdate {
    let v = s.voxel_size_m;
    let boxes = s
        .objects
        .iter()
        .filter_map(|o| {
            let first = o.voxels.first()?;
            let (mut lo, mut hi) = (*first, *first);
            for voxel in &o.voxels {
                for i in 0..3 {
                    lo[i] = lo[i].min(voxel[i]);
                    hi[i] = hi[i].max(voxel[i]);
                }
            }
            let score = match s.score_kind.as_str() {
                "cosine" => o.cosine,
                "euclidean" => o.euclidean,
                "count" => o.count,
                _ => o.entropy,
            };
            Some(ObjectBox {
                id: o.id,
                class_id: o.class_id,
                min: lo.map(|i| f64::from(i) * v),
                max: hi.map(|i| f64::from(i + 1) * v),
                label: format!("{} #{} s={score:.2}", class_name(names, o.class_id), o.id),
                metadata: vec![
                    ("voxels", o.voxels.len().to_string()),
                    ("observations", o.num_observations.to_string()),
                    ("entropy", o.entropy.to_string()),
                    ("cosine", o.cosine.to_string()),
                    ("euclidean", o.euclidean.to_string()),
                    ("count", o.count.to_string()),
                ],
            })
        })
        .collect();
    scene(s.stamp_ns, &s.frame_id, boxes)
}

pub(crate) fn health_log(s: &Status) -> Log {
    use foxglove::messages::log::Level;
    let (level, word) = match s.health {
        Status::HEALTH_OK => (Level::Info, "ok"),
        Status::HEALTH_DEGRADED => (Level::Warning, "degraded"),
        Status::HEALTH_FAILED => (Level::Error, "failed"),
        _ => (Level::Unknown, "unknown"),
    };
    let message = if s.health_detail.is_empty() || s.health_detail == word {
        format!("health {word}")
    } else {
        format!("health {word}: {}", s.health_detail)
    };
    Log {
        timestamp: Some(stamp(s.stamp_ns)),
        level: level as i32,
        message,
        name: "lookaround".to_owned(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_map_whose_cells_are_not_size_squared_is_sent_empty() {
        let geometry = GridGeometry::of(0, "map", 3, 0.1, [1.0, 2.0]);
        let whole = geometry.float_grid("h", &[0.5; 9]);
        assert_eq!(
            (whole.column_count, whole.row_stride, whole.data.len()),
            (3, 12, 36)
        );
        let short = geometry.float_grid("h", &[0.5; 8]);
        assert_eq!((short.column_count, short.data.len()), (0, 0));
        let negative = GridGeometry::of(0, "map", -3, 0.1, [0.0, 0.0]).float_grid("h", &[]);
        assert_eq!(negative.column_count, 0);
    }

    #[test]
    fn stamps_outside_foxglove_s_range_are_clamped() {
        assert_eq!(stamp(-5).total_nanos(), 0);
        assert_eq!(stamp(1_500_000_000_123).total_nanos(), 1_500_000_000_123);
        assert_eq!(stamp(i64::MAX), Timestamp::MAX);
    }
}
