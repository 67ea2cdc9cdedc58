//! Reading one session back for reconciliation: which map snapshot labels it, and its keyframes one at a
//! time (odometry, RGB-D frame, detections: the records the daemon's recorder writes per keyframe, in
//! that order, under one log time).

use std::path::{Path, PathBuf};

use lcm_types::Message;
use lcm_types::lookaround::{Detections, MapSnapshot, Odometry, RgbdFrame};
use lookaround_daemon::recorder::{DETECTIONS_TOPIC, MAP_TOPIC, ODOMETRY_TOPIC, RGBD_TOPIC};
use lookaround_queue::{End, MessageView, Session};

use crate::error::ReconcileError;

/// The snapshot a session is labelled from.
#[derive(Debug)]
pub struct ChosenSnapshot {
    /// The snapshot.
    pub snapshot: MapSnapshot,
    /// The file it was read from.
    pub file: PathBuf,
    /// Why this one, for the report: the session-end snapshot, or the last periodic one when there is none.
    pub why: String,
    /// Snapshots in the session that could not be decoded.
    pub undecodable: u64,
}

/// Reads every file of `session` in order, handing each message to `each`; returns, per file that could
/// not be read to its end, `file: reason` (what came before the damage was handed out).
pub fn read_session(
    session: &Session,
    record_limit_bytes: usize,
    mut each: impl FnMut(&Path, MessageView<'_>) -> Result<(), ReconcileError>,
) -> Result<Vec<String>, ReconcileError> {
    let mut stopped = Vec::new();
    for path in &session.files {
        let end = lookaround_queue::read_messages(path, record_limit_bytes, |m| each(path, m)).map_err(
            |source| ReconcileError::Read {
                path: path.clone(),
                source,
            },
        )??;
        if let End::Stopped { reason } = end {
            stopped.push(format!("{}: {reason}", path.display()));
        }
    }
    Ok(stopped)
}

/// The session's last `session_end` snapshot, or its last periodic one if it has none (a daemon that was
/// killed, or a session still being written).
pub fn choose_snapshot(
    session: &Session,
    record_limit_bytes: usize,
) -> Result<ChosenSnapshot, ReconcileError> {
    let mut best: Option<(MapSnapshot, PathBuf)> = None;
    let mut undecodable = 0u64;
    let stopped = read_session(session, record_limit_bytes, |path, m| {
        if m.topic != MAP_TOPIC {
            return Ok(());
        }
        let Ok(snapshot) = MapSnapshot::decode(m.data) else {
            undecodable += 1;
            return Ok(());
        };
        // A session-end snapshot beats any periodic one; among equals the later wins.
        let is_end = snapshot.reason == "session_end";
        let keep = best
            .as_ref()
            .is_none_or(|(b, _)| is_end || b.reason != "session_end");
        if keep {
            best = Some((snapshot, path.to_path_buf()));
        }
        Ok(())
    })?;
    let Some((snapshot, file)) = best else {
        let mut why = String::new();
        if undecodable > 0 {
            why.push_str(&format!("; {undecodable} snapshot(s) did not decode"));
        }
        if !stopped.is_empty() {
            why.push_str(&format!("; reading stopped early: {}", stopped.join("; ")));
        }
        return Err(ReconcileError::NoSnapshot {
            session: session.name.clone(),
            files: session.files.clone(),
            why,
        });
    };
    let why = if snapshot.reason == "session_end" {
        "session_end".to_string()
    } else {
        format!(
            "{}: the last snapshot; the session has no session_end snapshot (the daemon did not stop \
             cleanly, or the session is still being written)",
            snapshot.reason
        )
    };
    Ok(ChosenSnapshot {
        snapshot,
        file,
        why,
        undecodable,
    })
}

/// One keyframe as the recorder wrote it.
#[derive(Debug)]
pub struct Keyframe {
    /// The RGB-D frame.
    pub frame: RgbdFrame,
    /// The base pose at the frame's capture time (`odom_from_base`), if recorded.
    pub odometry: Option<Odometry>,
    /// The detector's output for the frame, if any.
    pub detections: Option<Detections>,
}

/// Groups a session's messages into keyframes: an odometry record or a frame after a frame starts the next.
#[derive(Debug, Default)]
pub struct Assembler {
    odometry: Option<Odometry>,
    frame: Option<RgbdFrame>,
    detections: Option<Detections>,
}

impl Assembler {
    /// Takes one message; returns the keyframe it completed, if any. A record that does not decode is an
    /// `Err` naming it (the keyframe in hand is kept).
    pub fn push(&mut self, m: &MessageView<'_>) -> Result<Option<Keyframe>, String> {
        let what = |kind: &str, e: lcm_types::DecodeError| {
            format!("{kind} at {} ns does not decode: {e}", m.log_time_ns)
        };
        match m.topic {
            ODOMETRY_TOPIC => {
                let odometry = Odometry::decode(m.data).map_err(|e| what("odometry", e))?;
                let done = self.take();
                self.odometry = Some(odometry);
                Ok(done)
            }
            RGBD_TOPIC => {
                let frame = RgbdFrame::decode(m.data).map_err(|e| what("RGB-D frame", e))?;
                let done = if self.frame.is_some() { self.take() } else { None };
                self.frame = Some(frame);
                Ok(done)
            }
            DETECTIONS_TOPIC => {
                self.detections = Some(Detections::decode(m.data).map_err(|e| what("detections", e))?);
                Ok(None)
            }
            _ => Ok(None),
        }
    }

    /// The keyframe in hand, if it has a frame (at the end of the session).
    pub fn take(&mut self) -> Option<Keyframe> {
        let odometry = self.odometry.take();
        let detections = self.detections.take();
        self.frame.take().map(|frame| Keyframe {
            frame,
            odometry,
            detections,
        })
    }
}
