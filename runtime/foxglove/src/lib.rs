//! Our LCM messages in Foxglove's well-known schemas, for the Foxglove app and any MCAP tool.
//!
//! For: people looking at a robot or a recording in Foxglove (`lookaround foxglove`, live over its WebSocket
//! protocol or into an MCAP file; `lookaround queue export --foxglove`). A [`Bridge`] takes received messages
//! — channel, log time, the LCM bytes — and logs each as Foxglove messages on a [`foxglove::Context`]; what the
//! context's sinks are (a WebSocket server, an MCAP writer, both) is the caller's choice. Not for: transport
//! (the caller receives, as for `lookaround spy`) or for the robot's own records (the frame queue keeps the
//! LCM encoding, which is what the nightly job reads).
//!
//! Messages are recognised by their fingerprint, never by channel name. Each LCM channel `C` becomes topics
//! under `/C/`, so two cameras or two robots stay apart:
//!
//! | our type | topics | Foxglove schema |
//! |---|---|---|
//! | `rgbd_frame_t` | `/C/color`, `/C/depth`, `/C/calibration`; `/tf` (base → camera) | `RawImage` rgb8 and 16UC1, `CameraCalibration`, `FrameTransforms` |
//! | `odometry_t` | `/C/odometry`, `/C/pose`, `/C/path` (1 Hz); `/tf` (odom → base) | `Odometry`, `PoseInFrame`, `PosesInFrame` |
//! | `detections_t` | `/C/annotations` (boxes and labels over the colour image) | `ImageAnnotations` |
//! | `goal_t` | `/C/goal`, `/C/path` | `PoseInFrame`, `PosesInFrame` |
//! | `disagreement_map_t`, `map_snapshot_t` | `/C/disagreement`, `/C/explored`, `/C/objects` | `Grid` (float32 H and M), `SceneUpdate` (one box per object) |
//! | `status_t` | `/C` (every field, as `spy --json` shows it), `/C/log` (health changes) | JSON, `Log` |
//!
//! Bounded: at most [`Bridge::MAX_CHANNELS`] LCM channels get topics (the rest are counted), the odometry
//! path keeps at most [`PATH_POSES`] poses, and a message is converted only after it decoded in full with our
//! codec (which never allocates more than the message holds).

use std::collections::BTreeMap;
use std::collections::VecDeque;
use std::sync::Arc;

use foxglove::messages::{
    CameraCalibration, Color, CubePrimitive, FrameTransform, FrameTransforms, Grid, ImageAnnotations, Log,
    Odometry as FoxOdometry, PackedElementField, Point2, PointsAnnotation, Pose, PoseInFrame, PosesInFrame,
    Quaternion, RawImage, SceneEntity, SceneEntityDeletion, SceneUpdate, TextAnnotation, TextPrimitive,
    Timestamp, Vector2, Vector3,
};
use foxglove::{Channel, Context, RawChannel};
use lcm_types::Message;
use lcm_types::lookaround::{
    Detections, DisagreementMap, Goal, MapSnapshot, Odometry, Pose3, RgbdFrame, Status,
};

/// Poses the odometry path keeps (the oldest go first); one every [`PATH_STEP_M`] of travel.
pub const PATH_POSES: usize = 4096;
/// Travel between two poses of the odometry path, metres (or a turn of [`PATH_STEP_RAD`]).
pub const PATH_STEP_M: f64 = 0.05;
/// Turn between two poses of the odometry path, radians.
pub const PATH_STEP_RAD: f64 = 0.1;
/// Log time between two publications of the odometry path, nanoseconds.
pub const PATH_PERIOD_NS: u64 = 1_000_000_000;

/// No rotation: goals, grids and boxes are axis-aligned in their frame.
const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

/// What happened to one message handed to [`Bridge::feed`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fed {
    /// Converted and logged on this many Foxglove topics.
    Logged(usize),
    /// Not one of our types (unknown fingerprint, or shorter than one).
    UnknownType,
    /// One of our types whose body did not decode.
    DecodeError,
    /// A channel beyond [`Bridge::MAX_CHANNELS`].
    Untracked,
    /// A channel that first carried another of our types.
    TypeChanged,
}

/// Counts of what [`Bridge::feed`] did, for the caller's summary.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counts {
    /// Messages converted, per LCM channel.
    pub converted: BTreeMap<String, u64>,
    /// Foxglove messages logged, per topic.
    pub logged: BTreeMap<String, u64>,
    pub unknown_type: u64,
    pub decode_errors: u64,
    pub untracked: u64,
    pub type_changed: u64,
}

impl Counts {
    /// Every message fed.
    pub fn fed(&self) -> u64 {
        self.converted.values().sum::<u64>()
            + self.unknown_type
            + self.decode_errors
            + self.untracked
            + self.type_changed
    }
}

/// Turns our LCM messages into Foxglove messages on one context. See the module's table.
pub struct Bridge {
    ctx: Arc<Context>,
    /// Per LCM channel: the type it carries and its topics.
    channels: BTreeMap<String, Outputs>,
    /// `/tf`, shared by every channel.
    tf: Channel<FrameTransforms>,
    /// Class names, from the last message that carried them (detections or a map snapshot).
    class_names: Vec<String>,
    counts: Counts,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge")
            .field("channels", &self.channels.keys().collect::<Vec<_>>())
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl Bridge {
    /// LCM channels that get topics; messages on further channels are counted in [`Counts::untracked`].
    pub const MAX_CHANNELS: usize = 64;
    /// Class names kept from detections or snapshots (a longer list keeps its first ones).
    pub const MAX_CLASSES: usize = 1024;

    /// A bridge logging on `ctx`.
    pub fn new(ctx: &Arc<Context>) -> Self {
        Bridge {
            ctx: ctx.clone(),
            channels: BTreeMap::new(),
            tf: ctx.channel_builder("/tf").build(),
            class_names: Vec::new(),
            counts: Counts::default(),
        }
    }

    /// What has been fed so far.
    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    /// Converts one message received on `channel` at `log_time_ns` (nanoseconds since the Unix epoch: the
    /// receive time live, the recording time from a log) and logs it with that log time.
    pub fn feed(&mut self, channel: &str, log_time_ns: u64, payload: &[u8]) -> Fed {
        let Some(info) = payload
            .first_chunk::<8>()
            .and_then(|fp| lcm_types::type_of_fingerprint(u64::from_be_bytes(*fp)))
        else {
            self.counts.unknown_type += 1;
            return Fed::UnknownType;
        };
        let decoded = match Decoded::of(info.fingerprint, payload) {
            Some(Ok(m)) => m,
            Some(Err(_)) | None => {
                self.counts.decode_errors += 1;
                return Fed::DecodeError;
            }
        };
        if !self.channels.contains_key(channel) {
            if self.channels.len() >= Self::MAX_CHANNELS {
                self.counts.untracked += 1;
                return Fed::Untracked;
            }
            let outputs = Outputs::new(&self.ctx, channel, &decoded);
            self.channels.insert(channel.to_owned(), outputs);
        }
        let outputs = self.channels.get_mut(channel).expect("inserted above");
        if outputs.fingerprint != info.fingerprint {
            self.counts.type_changed += 1;
            return Fed::TypeChanged;
        }
        if let Some(names) = decoded.class_names() {
            self.class_names = names.iter().take(Self::MAX_CLASSES).cloned().collect();
        }
        let mut log = Logger {
            log_time_ns,
            logged: &mut self.counts.logged,
            n: 0,
        };
        outputs.log(&decoded, &self.tf, &self.class_names, payload, &mut log);
        let n = log.n;
        *self.counts.converted.entry(channel.to_owned()).or_default() += 1;
        Fed::Logged(n)
    }
}

/// One decoded message of ours.
enum Decoded {
    Rgbd(Box<RgbdFrame>),
    Odometry(Box<Odometry>),
    Detections(Box<Detections>),
    Goal(Box<Goal>),
    Disagreement(Box<DisagreementMap>),
    Snapshot(Box<MapSnapshot>),
    Status(Box<Status>),
}

impl Decoded {
    /// `None` for a type of ours this bridge does not show on its own (the nested structs).
    fn of(fingerprint: u64, payload: &[u8]) -> Option<Result<Self, lcm_types::DecodeError>> {
        fn boxed<T: Message>(
            payload: &[u8],
            wrap: fn(Box<T>) -> Decoded,
        ) -> Result<Decoded, lcm_types::DecodeError> {
            T::decode(payload).map(|m| wrap(Box::new(m)))
        }
        Some(match fingerprint {
            RgbdFrame::FINGERPRINT => boxed(payload, Decoded::Rgbd),
            Odometry::FINGERPRINT => boxed(payload, Decoded::Odometry),
            Detections::FINGERPRINT => boxed(payload, Decoded::Detections),
            Goal::FINGERPRINT => boxed(payload, Decoded::Goal),
            DisagreementMap::FINGERPRINT => boxed(payload, Decoded::Disagreement),
            MapSnapshot::FINGERPRINT => boxed(payload, Decoded::Snapshot),
            Status::FINGERPRINT => boxed(payload, Decoded::Status),
            _ => return None,
        })
    }

    fn class_names(&self) -> Option<&[String]> {
        match self {
            Decoded::Detections(d) if !d.class_names.is_empty() => Some(&d.class_names),
            Decoded::Snapshot(s) if !s.class_names.is_empty() => Some(&s.class_names),
            _ => None,
        }
    }
}

/// Logs on channels with one log time and counts what it logged.
struct Logger<'a> {
    log_time_ns: u64,
    logged: &'a mut BTreeMap<String, u64>,
    n: usize,
}

impl Logger<'_> {
    fn log<T: foxglove::Encode>(&mut self, channel: &Channel<T>, msg: &T) {
        channel.log_with_time(msg, self.log_time_ns);
        self.count(channel.topic());
    }

    fn log_raw(&mut self, channel: &RawChannel, bytes: &[u8]) {
        channel.log_with_meta(
            bytes,
            foxglove::PartialMetadata {
                log_time: Some(self.log_time_ns),
            },
        );
        self.count(channel.topic());
    }

    fn count(&mut self, topic: &str) {
        if let Some(n) = self.logged.get_mut(topic) {
            *n += 1;
        } else {
            self.logged.insert(topic.to_owned(), 1);
        }
        self.n += 1;
    }
}

/// The topics of one LCM channel, by the type it carries.
struct Outputs {
    fingerprint: u64,
    kind: Kind,
}

enum Kind {
    Rgbd {
        color: Channel<RawImage>,
        depth: Channel<RawImage>,
        calibration: Channel<CameraCalibration>,
    },
    Odometry {
        odometry: Channel<FoxOdometry>,
        pose: Channel<PoseInFrame>,
        path: Channel<PosesInFrame>,
        trail: Trail,
    },
    Detections {
        annotations: Channel<ImageAnnotations>,
    },
    Goal {
        goal: Channel<PoseInFrame>,
        path: Channel<PosesInFrame>,
    },
    Map {
        disagreement: Channel<Grid>,
        explored: Channel<Grid>,
        objects: Channel<SceneUpdate>,
    },
    Status {
        fields: Arc<RawChannel>,
        log: Channel<Log>,
        last_health: Option<(i8, String)>,
    },
}

impl Outputs {
    fn new(ctx: &Arc<Context>, channel: &str, first: &Decoded) -> Self {
        let topic = |leaf: &str| format!("/{channel}/{leaf}");
        let fingerprint = match first {
            Decoded::Rgbd(_) => RgbdFrame::FINGERPRINT,
            Decoded::Odometry(_) => Odometry::FINGERPRINT,
            Decoded::Detections(_) => Detections::FINGERPRINT,
            Decoded::Goal(_) => Goal::FINGERPRINT,
            Decoded::Disagreement(_) => DisagreementMap::FINGERPRINT,
            Decoded::Snapshot(_) => MapSnapshot::FINGERPRINT,
            Decoded::Status(_) => Status::FINGERPRINT,
        };
        let kind = match first {
            Decoded::Rgbd(_) => Kind::Rgbd {
                color: ctx.channel_builder(topic("color")).build(),
                depth: ctx.channel_builder(topic("depth")).build(),
                calibration: ctx.channel_builder(topic("calibration")).build(),
            },
            Decoded::Odometry(_) => Kind::Odometry {
                odometry: ctx.channel_builder(topic("odometry")).build(),
                pose: ctx.channel_builder(topic("pose")).build(),
                path: ctx.channel_builder(topic("path")).build(),
                trail: Trail::default(),
            },
            Decoded::Detections(_) => Kind::Detections {
                annotations: ctx.channel_builder(topic("annotations")).build(),
            },
            Decoded::Goal(_) => Kind::Goal {
                goal: ctx.channel_builder(topic("goal")).build(),
                path: ctx.channel_builder(topic("path")).build(),
            },
            Decoded::Disagreement(_) | Decoded::Snapshot(_) => Kind::Map {
                disagreement: ctx.channel_builder(topic("disagreement")).build(),
                explored: ctx.channel_builder(topic("explored")).build(),
                objects: ctx.channel_builder(topic("objects")).build(),
            },
            Decoded::Status(_) => Kind::Status {
                // Schemaless JSON (MCAP schema id 0): every field of status_t as `spy --json` prints it.
                fields: ctx
                    .channel_builder(format!("/{channel}"))
                    .message_encoding("json")
                    .build_raw()
                    .expect("a message encoding is given"),
                log: ctx.channel_builder(topic("log")).build(),
                last_health: None,
            },
        };
        Outputs { fingerprint, kind }
    }

    fn log(
        &mut self,
        decoded: &Decoded,
        tf: &Channel<FrameTransforms>,
        class_names: &[String],
        payload: &[u8],
        out: &mut Logger<'_>,
    ) {
        match (&mut self.kind, decoded) {
            (
                Kind::Rgbd {
                    color,
                    depth,
                    calibration,
                },
                Decoded::Rgbd(f),
            ) => {
                let (c, d) = images(f);
                out.log(color, &c);
                out.log(depth, &d);
                out.log(calibration, &camera_calibration(f));
                out.log(
                    tf,
                    &FrameTransforms {
                        transforms: vec![transform(
                            f.stamp_ns,
                            &f.base_frame_id,
                            &f.frame_id,
                            &f.base_from_camera,
                        )],
                    },
                );
            }
            (
                Kind::Odometry {
                    odometry,
                    pose,
                    path,
                    trail,
                },
                Decoded::Odometry(o),
            ) => {
                out.log(odometry, &fox_odometry(o));
                out.log(
                    pose,
                    &PoseInFrame {
                        timestamp: Some(stamp(o.stamp_ns)),
                        frame_id: o.frame_id.clone(),
                        pose: Some(pose_of(&o.pose)),
                    },
                );
                out.log(
                    tf,
                    &FrameTransforms {
                        transforms: vec![transform(o.stamp_ns, &o.frame_id, &o.child_frame_id, &o.pose)],
                    },
                );
                trail.add(&o.pose);
                if trail.due(out.log_time_ns) {
                    out.log(
                        path,
                        &PosesInFrame {
                            timestamp: Some(stamp(o.stamp_ns)),
                            frame_id: o.frame_id.clone(),
                            poses: trail.poses.iter().cloned().collect(),
                        },
                    );
                }
            }
            (Kind::Detections { annotations }, Decoded::Detections(d)) => {
                out.log(annotations, &image_annotations(d));
            }
            (Kind::Goal { goal, path }, Decoded::Goal(g)) => {
                let (target, waypoints) = goal_poses(g);
                out.log(goal, &target);
                out.log(path, &waypoints);
            }
            (
                Kind::Map {
                    disagreement,
                    explored,
                    objects,
                },
                Decoded::Disagreement(_) | Decoded::Snapshot(_),
            ) => {
                let (grid, h, m, scene) = match decoded {
                    Decoded::Disagreement(d) => (
                        GridGeometry::of(
                            d.stamp_ns,
                            &d.frame_id,
                            d.size_cells,
                            d.resolution_m,
                            d.origin_xy_m,
                        ),
                        &d.disagreement,
                        &d.explored,
                        summary_boxes(d, class_names),
                    ),
                    Decoded::Snapshot(s) => (
                        GridGeometry::of(
                            s.stamp_ns,
                            &s.frame_id,
                            s.size_cells,
                            s.resolution_m,
                            s.origin_xy_m,
                        ),
                        &s.disagreement,
                        &s.explored,
                        snapshot_boxes(s, class_names),
                    ),
                    _ => return,
                };
                out.log(disagreement, &grid.float_grid("disagreement", h));
                out.log(explored, &grid.float_grid("explored", m));
                out.log(objects, &scene);
            }
            (
                Kind::Status {
                    fields,
                    log,
                    last_health,
                },
                Decoded::Status(s),
            ) => {
                if let Some(Ok(json)) =
                    lcm_types::type_of_fingerprint(Status::FINGERPRINT).map(|t| (t.decode_json)(payload))
                {
                    out.log_raw(fields, json.to_string().as_bytes());
                }
                let now = (s.health, s.health_detail.clone());
                if last_health.as_ref() != Some(&now) {
                    out.log(log, &health_log(s));
                    *last_health = Some(now);
                }
            }
            // `Bridge::feed` checks the fingerprint first, so the kind always matches the message.
            _ => {}
        }
    }
}

/// The odometry path: poses a step apart, bounded, published once per period.
#[derive(Default)]
struct Trail {
    poses: VecDeque<Pose>,
    last: Option<([f64; 3], f64)>,
    published_ns: Option<u64>,
}

impl Trail {
    fn add(&mut self, pose: &Pose3) {
        let p = pose.position_m;
        let yaw = yaw_of(pose.orientation_xyzw);
        let moved = self.last.is_none_or(|(q, y)| {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            let turn =
                (yaw - y + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            d >= PATH_STEP_M || turn.abs() >= PATH_STEP_RAD
        });
        if moved {
            if self.poses.len() == PATH_POSES {
                self.poses.pop_front();
            }
            self.poses.push_back(pose_of(pose));
            self.last = Some((p, yaw));
        }
    }

    /// Whether the path is due at `now_ns` (the first time, then once per [`PATH_PERIOD_NS`]); marks it sent.
    fn due(&mut self, now_ns: u64) -> bool {
        let due = self
            .published_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= PATH_PERIOD_NS || now_ns < t);
        if due {
            self.published_ns = Some(now_ns);
        }
        due
    }
}

/// A stamp in nanoseconds since the epoch as Foxglove's timestamp (before the epoch: the epoch; after 2106:
/// Foxglove's largest).
pub fn stamp(ns: i64) -> Timestamp {
    let ns = u64::try_from(ns).unwrap_or(0);
    match u32::try_from(ns / 1_000_000_000) {
        Ok(sec) => Timestamp::new(sec, u32::try_from(ns % 1_000_000_000).unwrap_or(0)),
        Err(_) => Timestamp::MAX,
    }
}

fn pose_of(p: &Pose3) -> Pose {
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

fn yaw_of([x, y, z, w]: [f64; 4]) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

fn transform(stamp_ns: i64, parent: &str, child: &str, p: &Pose3) -> FrameTransform {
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
fn images(f: &RgbdFrame) -> (RawImage, RawImage) {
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
fn camera_calibration(f: &RgbdFrame) -> CameraCalibration {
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

fn fox_odometry(o: &Odometry) -> FoxOdometry {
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
fn image_annotations(d: &Detections) -> ImageAnnotations {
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

fn goal_poses(g: &Goal) -> (PoseInFrame, PosesInFrame) {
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
struct GridGeometry<'a> {
    stamp_ns: i64,
    frame_id: &'a str,
    size: u32,
    resolution_m: f64,
    origin: [f64; 2],
}

impl<'a> GridGeometry<'a> {
    fn of(stamp_ns: i64, frame_id: &'a str, size_cells: i32, resolution_m: f64, origin: [f64; 2]) -> Self {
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
    fn float_grid(&self, name: &str, cells: &[f32]) -> Grid {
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

fn summary_boxes(m: &DisagreementMap, names: &[String]) -> SceneUpdate {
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
fn snapshot_boxes(s: &MapSnapshot, names: &[String]) -> SceneUpdate {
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

fn health_log(s: &Status) -> Log {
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

/// An MCAP file for everything logged on `ctx`: zstd chunks of 4 MiB (what the frame queue uses), a summary
/// with message indexes, so Foxglove and the mcap tools seek in it. Refuses to replace an existing file.
pub fn mcap_file(
    ctx: &Arc<Context>,
    path: &std::path::Path,
) -> Result<foxglove::McapWriterHandle<std::io::BufWriter<std::fs::File>>, foxglove::FoxgloveError> {
    let options = foxglove::McapWriteOptions::default()
        .chunk_size(Some(4 << 20))
        .compression(Some(foxglove::McapCompression::Zstd))
        .library(format!("lookaround {}", env!("CARGO_PKG_VERSION")));
    ctx.mcap_writer_with_options(options)
        .create_new_buffered_file(path)
}

/// Messages a slow WebSocket client may fall behind by before the oldest are dropped for it (so a stalled
/// viewer holds at most this many frames, ~1 MB each at 640×480, not the SDK's default 1024).
pub const CLIENT_BACKLOG: usize = 64;

/// A Foxglove WebSocket server for everything logged on `ctx`, listening on `host:port` (port 0: any free
/// port; [`foxglove::WebSocketServerHandle::port`] says which).
pub fn serve(
    ctx: &Arc<Context>,
    host: &str,
    port: u16,
) -> Result<foxglove::WebSocketServerHandle, foxglove::FoxgloveError> {
    ctx.websocket_server()
        .name("lookaround")
        .bind(host, port)
        .message_backlog_size(CLIENT_BACKLOG)
        .start_blocking()
}

pub use foxglove;

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use foxglove::Decode as _;
    use lcm_types::lookaround::{Goal, Odometry, Pose3, RgbdFrame};

    use super::*;

    /// Everything `feed` logs while `f` runs, read back from an in-memory MCAP: (topic, log time, bytes).
    fn logged(f: impl FnOnce(&mut Bridge)) -> (Counts, Vec<(String, u64, Vec<u8>)>) {
        let ctx = Context::new();
        let writer = ctx
            .mcap_writer()
            .create(Cursor::new(Vec::new()))
            .expect("in-memory MCAP");
        let mut bridge = Bridge::new(&ctx);
        f(&mut bridge);
        let bytes = writer.close().expect("closes").into_inner();
        let out = mcap::MessageStream::new(&bytes)
            .expect("reads")
            .map(|m| {
                let m = m.expect("every message reads");
                (m.channel.topic.clone(), m.log_time, m.data.into_owned())
            })
            .collect();
        (bridge.counts().clone(), out)
    }

    fn odometry_at(x: f64, stamp_ns: i64) -> Vec<u8> {
        Odometry {
            stamp_ns,
            frame_id: "odom".into(),
            child_frame_id: "base_link".into(),
            pose: Pose3 {
                position_m: [x, 0.0, 0.0],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            ..Odometry::default()
        }
        .encode_to_vec()
    }

    #[test]
    fn what_is_not_a_whole_message_of_ours_is_counted_and_logs_nothing() {
        let frame = RgbdFrame {
            width: 2,
            height: 1,
            color_size: 6,
            color_rgb8: vec![1, 2, 3, 4, 5, 6],
            depth_size: 4,
            depth_z16: vec![0, 1, 2, 3],
            ..RgbdFrame::default()
        }
        .encode_to_vec();
        let (counts, out) = logged(|b| {
            assert_eq!(
                b.feed("X", 1, &[0xde, 0xad, 0xbe, 0xef, 0, 0, 0, 0, 1]),
                Fed::UnknownType
            );
            assert_eq!(b.feed("X", 1, &[1, 2]), Fed::UnknownType);
            assert_eq!(b.feed("X", 1, &frame[..frame.len() - 1]), Fed::DecodeError);
            assert_eq!(b.feed("X", 1, &frame), Fed::Logged(4));
        });
        assert_eq!(
            (counts.unknown_type, counts.decode_errors, counts.fed()),
            (2, 1, 4)
        );
        let topics: Vec<&str> = out.iter().map(|(t, _, _)| t.as_str()).collect();
        assert_eq!(topics, ["/X/color", "/X/depth", "/X/calibration", "/tf"]);
        let image = RawImage::decode(&out[0].2[..]).expect("a RawImage");
        assert_eq!((image.width, image.height, image.step), (2, 1, 6));
        assert_eq!(&image.data[..], [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn channels_past_the_limit_and_a_second_type_are_refused() {
        let goal = Goal::default().encode_to_vec();
        let (counts, _) = logged(|b| {
            for i in 0..Bridge::MAX_CHANNELS {
                assert_eq!(
                    b.feed(&format!("ODOM{i}"), 1, &odometry_at(0.0, 1)),
                    Fed::Logged(4)
                );
            }
            assert_eq!(b.feed("ONE_MORE", 1, &odometry_at(0.0, 1)), Fed::Untracked);
            assert_eq!(b.feed("ODOM0", 2, &goal), Fed::TypeChanged);
            assert_eq!(b.feed("ODOM0", 3, &odometry_at(0.1, 3)), Fed::Logged(3));
        });
        assert_eq!((counts.untracked, counts.type_changed), (1, 1));
        assert_eq!(counts.converted.len(), Bridge::MAX_CHANNELS);
    }

    #[test]
    fn the_odometry_path_is_bounded_and_sent_once_a_second_of_log_time() {
        // 5,000 poses 0.1 m apart, 10 ms apart in log time: 50 s.
        let n = 5_000u64;
        let (_, out) = logged(|b| {
            for i in 0..n {
                let t = i * 10_000_000;
                b.feed("ODOM", t, &odometry_at(i as f64 * 0.1, t as i64));
            }
        });
        let paths: Vec<_> = out.iter().filter(|(t, _, _)| t == "/ODOM/path").collect();
        assert_eq!(paths.len(), 50);
        let last = PosesInFrame::decode(&paths[49].2[..]).expect("a PosesInFrame");
        assert_eq!(last.poses.len(), PATH_POSES);
        let end = last.poses.last().and_then(|p| p.position).expect("a position");
        assert_eq!(end.x, 4_900.0 * 0.1);
        // Poses closer than a step are not kept: the same pose again adds nothing.
        let (_, still) = logged(|b| {
            for i in 0..300u64 {
                b.feed("ODOM", i * 10_000_000, &odometry_at(1.0, 0));
            }
        });
        let last = still.iter().rfind(|(t, _, _)| t == "/ODOM/path").expect("a path");
        assert_eq!(PosesInFrame::decode(&last.2[..]).expect("decodes").poses.len(), 1);
    }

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
