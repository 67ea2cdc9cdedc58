//! The simulator and the daemon's libraries in one process, without ports: the training gym, the demo's
//! lockstep run, and the truth check of a map against the scene.
//!
//! For: `lookaround gym` (an [`episode::Gym`] served over stdin/stdout by [`serve`] to
//! `models/lookaround_models/gym_env.py`, with its [`protocol`] and [`reward`]s; trajectory pictures,
//! [`draw`]), `lookaround demo` ([`demo`]: simulator and daemon in lockstep over a real carrier, summary and
//! picture), and every question "which scene object is this map object on" ([`truth`]; the ground-truth
//! files of `lookaround sim --truth-dir`, [`truth_files`]). Not for: the
//! robot — nothing here runs on it; the daemon's own loop is `lookaround_daemon`.
//!
//! A crate of its own rather than a module of `lookaround_daemon` so that the daemon the robot runs does
//! not carry the learner's protocol, the rewards or the scene truth, and so that the arrow stays one way:
//! this crate uses the daemon's goal loop and conversions; the daemon knows nothing of it.

pub mod demo;
pub mod draw;
pub mod episode;
pub mod error;
pub mod protocol;
pub mod reward;
pub mod truth;
pub mod truth_files;

use std::io::{Read, Write};

pub use episode::{Gym, Sections};
pub use error::GymError;
pub use reward::RewardKind;

use protocol::{
    MAX_REQUEST_BYTES, Request, parse_request, read_request, write_error, write_frame, write_reply,
};

/// Serves `gym` to a learner: the hello, then one reply per request from `input` until `Q` or the end of
/// input. A request that breaks the framing gets an `E` reply and ends serving with
/// [`GymError::Framing`]; a bad request inside a sound frame gets an `E` reply and serving goes on.
pub fn serve(gym: &mut Gym, mut input: impl Read, mut out: impl Write) -> Result<(), GymError> {
    write_frame(&mut out, &[&gym.hello()]).map_err(GymError::io("cannot write the hello"))?;
    let mut buf = [0u8; MAX_REQUEST_BYTES as usize];
    loop {
        let len = match read_request(&mut input, &mut buf) {
            Ok(Some(len)) => len,
            Ok(None) => return Ok(()),
            Err(message) => {
                // The framing is lost: say why, then stop.
                let _ = write_error(&mut out, &message);
                return Err(GymError::Framing(message));
            }
        };
        let reply = match parse_request(&buf[..len]) {
            Ok(Request::Quit) => return Ok(()),
            Ok(Request::Reset {
                scene_seed,
                episode_seed,
            }) => gym
                .reset(scene_seed, episode_seed)
                .map_err(|e| format!("reset: {e}")),
            Ok(Request::Step { u, v }) => gym.step(Some((u, v))),
            Ok(Request::StepOwn) => gym.step(None),
            Err(message) => Err(message),
        };
        let written = match (reply, gym.maps()) {
            (Ok(reply), Some(maps)) => write_reply(&mut out, &reply, maps),
            (Ok(_), None) => write_error(&mut out, "no episode"),
            (Err(message), _) => write_error(&mut out, &message),
        };
        written.map_err(GymError::io("cannot write a reply"))?;
    }
}
