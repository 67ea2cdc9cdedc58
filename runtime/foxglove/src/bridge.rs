//! The bridge: which of our messages a payload is, the Foxglove topics of each LCM channel, and what is logged
//! on them (the conversions themselves are in `convert`).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use foxglove::messages::{
    CameraCalibration, FrameTransforms, Grid, ImageAnnotations, Log, Odometry as FoxOdometry, Pose,
    PoseInFrame, PosesInFrame, RawImage, SceneUpdate,
};
use foxglove::{Channel, Context, RawChannel};
use lcm_types::Message;
use lcm_types::lookaround::{
    Detections, DisagreementMap, Goal, MapSnapshot, Odometry, Pose3, RgbdFrame, Status,
};

use crate::convert::{
    GridGeometry, camera_calibration, fox_odometry, goal_poses, health_log, image_annotations, images,
    pose_of, snapshot_boxes, stamp, summary_boxes, transform, yaw_of,
};

/// Poses the odometry path keeps (the oldest go first); one every [`PATH_STEP_M`] of travel.
pub const PATH_POSES: usize = 4096;
/// Travel between two poses of the odometry path, metres (or a turn of [`PATH_STEP_RAD`]).
pub const PATH_STEP_M: f64 = 0.05;
/// Turn between two poses of the odometry path, radians.
pub const PATH_STEP_RAD: f64 = 0.1;
/// Log time between two publications of the odometry path, nanoseconds.
pub const PATH_PERIOD_NS: u64 = 1_000_000_000;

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
    /// The first [`Counts::NAMED`] channels where something was skipped (any reason), to name in a summary.
    pub skipped_on: Vec<String>,
    pub decode_errors: u64,
    pub untracked: u64,
    pub type_changed: u64,
}

impl Counts {
    /// Channels named in [`Counts::skipped_on`].
    pub const NAMED: usize = 8;

    fn skipped(&mut self, channel: &str) {
        if self.skipped_on.len() < Self::NAMED && !self.skipped_on.iter().any(|c| c == channel) {
            self.skipped_on.push(channel.chars().take(64).collect());
        }
    }

    /// Every message fed.
    pub fn fed(&self) -> u64 {
        self.converted.values().sum::<u64>()
            + self.unknown_type
            + self.decode_errors
            + self.untracked
            + self.type_changed
    }
}

/// Turns our LCM messages into Foxglove messages on one context. See the crate's table.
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
            self.counts.skipped(channel);
            return Fed::UnknownType;
        };
        let decoded = match Decoded::of(info.fingerprint, payload) {
            Some(Ok(m)) => m,
            Some(Err(_)) | None => {
                self.counts.decode_errors += 1;
                self.counts.skipped(channel);
                return Fed::DecodeError;
            }
        };
        if !self.channels.contains_key(channel) {
            if self.channels.len() >= Self::MAX_CHANNELS {
                self.counts.untracked += 1;
                self.counts.skipped(channel);
                return Fed::Untracked;
            }
            let outputs = Outputs::new(&self.ctx, channel, &decoded);
            self.channels.insert(channel.to_owned(), outputs);
        }
        let outputs = self.channels.get_mut(channel).expect("inserted above");
        if outputs.fingerprint != info.fingerprint {
            self.counts.type_changed += 1;
            self.counts.skipped(channel);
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

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use foxglove::Decode as _;
    use lcm_types::lookaround::{Goal, Odometry, Pose3, RgbdFrame};

    use super::*;
    use crate::{Bridge, PATH_POSES};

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
        assert_eq!(counts.skipped_on, ["ONE_MORE", "ODOM0"]);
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
}
