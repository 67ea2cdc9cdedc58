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

mod bridge;
mod convert;
mod sinks;

pub use bridge::{Bridge, Counts, Fed, PATH_PERIOD_NS, PATH_POSES, PATH_STEP_M, PATH_STEP_RAD};
pub use convert::{class_color, stamp};
pub use foxglove;
pub use sinks::{CLIENT_BACKLOG, mcap_file, serve};
