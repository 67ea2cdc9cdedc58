//! The gym's wire protocol with the learner (`models/lookaround_models/gym_env.py`).
//!
//! Every message is a frame, a little-endian `u32` payload length then the payload.
//! - At start the child sends a hello: `LKGYM002`, then `u32` K, `u32` episode steps, `u32` replan steps,
//!   `u16` length and the reward's name (UTF-8), then `u32` length and a JSON object of the names and
//!   bounds the learner shares with Rust ([`Shared`]: every reward's name, the scene-seed ranges of the
//!   splits, the logit bound of the goal's action space, the number of orientation bins), so that Python
//!   copies none of them.
//! - Requests (at most [`MAX_REQUEST_BYTES`]): `R` + `u64` scene seed [+ `u64` episode seed] (reset; the
//!   episode seed, when given, seeds the synthetic detector, the random goal source and the network's goal
//!   draws instead of the configured seeds); `S` + `f32` u + `f32` v (step to the learner's goal); `A`
//!   (step to the goal of the child's own `--policy`); `Q` (quit).
//! - Replies: `O` + `u32` orientation bin + `f64` reward + `u8` done + `u32` info length + info (JSON) +
//!   `f32` × K² H + `f32` × K² M; or `E` + a UTF-8 message. A request that breaks the framing (a length
//!   over the bound, a stream cut mid-frame) gets an `E` reply and ends the serving with an error; a bad
//!   request inside a sound frame gets an `E` reply and the child waits for the next.

use std::io::{Read, Write};

use lookaround_map::TopDownMaps;
use lookaround_sim::SceneSplit;
use serde::Serialize;

use crate::reward::RewardKind;

/// The hello's first bytes; the number is the protocol's version.
pub const MAGIC: &[u8; 8] = b"LKGYM002";
/// Largest request payload accepted (the longest request is 17 bytes).
pub const MAX_REQUEST_BYTES: u32 = 64;

/// What the hello tells the learner beyond the episode's shape: the names and bounds both sides use.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Shared {
    /// Every `--reward` name ([`RewardKind::name`]).
    pub rewards: Vec<&'static str>,
    /// Scene-seed ranges `[first, end)` of `lookaround_sim::SceneSplit`: `[name, [first, end]]` each, in
    /// the order train, val, test.
    pub splits: Vec<(&'static str, [u64; 2])>,
    /// Bound of the goal logits a sampled goal is clamped to (`lookaround_policy::LOGIT_BOUND`).
    pub logit_bound: f64,
    /// Orientation bins of the policy's input (`lookaround_policy::ORIENTATION_BINS`).
    pub orientation_bins: usize,
}

impl Shared {
    /// The values of this build.
    pub fn now() -> Self {
        let split = |s: SceneSplit| {
            let r = s.range();
            [r.start, r.end]
        };
        Self {
            rewards: RewardKind::ALL.iter().map(|r| r.name()).collect(),
            splits: vec![
                ("train", split(SceneSplit::Train)),
                ("val", split(SceneSplit::Val)),
                ("test", split(SceneSplit::Test)),
            ],
            logit_bound: lookaround_policy::LOGIT_BOUND,
            orientation_bins: lookaround_policy::ORIENTATION_BINS,
        }
    }
}

/// A decision's outcome, as [`write_reply`] sends it.
#[derive(Debug)]
pub struct Reply {
    /// The chosen reward over the decision.
    pub reward: f64,
    /// Whether the episode is over.
    pub done: bool,
    /// Every reward signal and the loop's counters (and, at the episode's end, the `report`).
    pub info: serde_json::Value,
}

/// The hello's payload for an episode of `k`×`k` maps, `episode_steps` steps, `replan_steps` per
/// decision and `reward`.
pub fn hello(k: usize, episode_steps: u64, replan_steps: u32, reward: RewardKind) -> Vec<u8> {
    let name = reward.name().as_bytes();
    let shared = serde_json::to_vec(&Shared::now()).unwrap_or_default();
    let mut hello = MAGIC.to_vec();
    hello.extend_from_slice(&(k as u32).to_le_bytes());
    hello.extend_from_slice(&(episode_steps as u32).to_le_bytes());
    hello.extend_from_slice(&replan_steps.to_le_bytes());
    hello.extend_from_slice(&(name.len() as u16).to_le_bytes());
    hello.extend_from_slice(name);
    hello.extend_from_slice(&(shared.len() as u32).to_le_bytes());
    hello.extend_from_slice(&shared);
    hello
}

/// What a request asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// `R`: a new episode on `scene_seed`.
    Reset {
        scene_seed: u64,
        episode_seed: Option<u64>,
    },
    /// `S`: one decision to the learner's goal.
    Step { u: f32, v: f32 },
    /// `A`: one decision to the goal of the child's own policy.
    StepOwn,
    /// `Q`: stop serving.
    Quit,
}

/// The request in one frame's payload, or why it is not one.
pub fn parse_request(payload: &[u8]) -> Result<Request, String> {
    let (&op, rest) = payload.split_first().ok_or("empty request")?;
    let want = |n: &[usize], what: &str| {
        if n.contains(&rest.len()) {
            Ok(())
        } else {
            let n: Vec<String> = n.iter().map(ToString::to_string).collect();
            Err(format!(
                "request {what} ({:?}) carries {} bytes after its opcode, expected {}",
                op as char,
                rest.len(),
                n.join(" or ")
            ))
        }
    };
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&rest[i..i + 8]);
        u64::from_le_bytes(b)
    };
    match op {
        b'R' => {
            want(&[8, 16], "reset")?;
            Ok(Request::Reset {
                scene_seed: u64_at(0),
                episode_seed: (rest.len() == 16).then(|| u64_at(8)),
            })
        }
        b'S' => {
            want(&[8], "step")?;
            let f = |i: usize| f32::from_le_bytes([rest[i], rest[i + 1], rest[i + 2], rest[i + 3]]);
            Ok(Request::Step { u: f(0), v: f(4) })
        }
        b'A' => {
            want(&[0], "step with the child's own policy")?;
            Ok(Request::StepOwn)
        }
        b'Q' => {
            want(&[0], "quit")?;
            Ok(Request::Quit)
        }
        other => Err(format!(
            "unknown request opcode 0x{other:02x}: expected R (reset), S (step), A (step with the child's own policy) or Q (quit)"
        )),
    }
}

/// Writes one frame: the payload length, then `parts` one after the other.
pub fn write_frame(out: &mut impl Write, parts: &[&[u8]]) -> std::io::Result<()> {
    let len: usize = parts.iter().map(|p| p.len()).sum();
    let len = u32::try_from(len).map_err(|_| std::io::Error::other("reply over 4 GiB"))?;
    out.write_all(&len.to_le_bytes())?;
    for p in parts {
        out.write_all(p)?;
    }
    out.flush()
}

/// Writes an `E` reply.
pub fn write_error(out: &mut impl Write, message: &str) -> std::io::Result<()> {
    write_frame(out, &[b"E", message.as_bytes()])
}

/// Writes an `O` reply: the reply's head and info, then H and M of `maps`.
pub fn write_reply(out: &mut impl Write, reply: &Reply, maps: &TopDownMaps) -> std::io::Result<()> {
    let info = serde_json::to_vec(&reply.info).map_err(std::io::Error::other)?;
    let bin = lookaround_policy::orientation_bin(maps.agent_yaw_rad) as u32;
    let mut head = Vec::with_capacity(18);
    head.push(b'O');
    head.extend_from_slice(&bin.to_le_bytes());
    head.extend_from_slice(&reply.reward.to_le_bytes());
    head.push(u8::from(reply.done));
    head.extend_from_slice(&(info.len() as u32).to_le_bytes());
    // H as the policy reads it: in units of one object's largest score, unclipped.
    let planes: Vec<u8> = maps
        .policy_disagreement()
        .iter()
        .chain(&maps.explored)
        .flat_map(|x| x.to_le_bytes())
        .collect();
    write_frame(out, &[&head, &info, &planes])?;
    Ok(())
}

/// Reads one request frame: `Ok(None)` at a clean end of input, an error for a broken frame.
pub fn read_request(
    input: &mut impl Read,
    buf: &mut [u8; MAX_REQUEST_BYTES as usize],
) -> Result<Option<usize>, String> {
    let mut len = [0u8; 4];
    let mut got = 0;
    while got < 4 {
        match input.read(&mut len[got..]) {
            Ok(0) if got == 0 => return Ok(None),
            Ok(0) => return Err(format!("input ended inside a frame's length ({got} of 4 bytes)")),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(format!("cannot read a request: {e}")),
        }
    }
    let len = u32::from_le_bytes(len);
    if len == 0 || len > MAX_REQUEST_BYTES {
        return Err(format!(
            "request frame of {len} bytes: expected 1 to {MAX_REQUEST_BYTES} (is the other end speaking {}?)",
            String::from_utf8_lossy(MAGIC)
        ));
    }
    let body = &mut buf[..len as usize];
    input
        .read_exact(body)
        .map_err(|e| format!("input ended inside a {len}-byte request: {e}"))?;
    Ok(Some(len as usize))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;

    #[test]
    fn the_hello_carries_the_shared_names_after_the_reward() {
        let h = hello(128, 300, 40, RewardKind::Seal);
        assert_eq!(&h[..8], MAGIC);
        let name_len = u16::from_le_bytes([h[20], h[21]]) as usize;
        assert_eq!(&h[22..22 + name_len], b"seal");
        let at = 22 + name_len;
        let len = u32::from_le_bytes(h[at..at + 4].try_into().unwrap()) as usize;
        let shared: serde_json::Value = serde_json::from_slice(&h[at + 4..at + 4 + len]).unwrap();
        assert_eq!(h.len(), at + 4 + len);
        assert_eq!(shared["rewards"].as_array().unwrap().len(), RewardKind::ALL.len());
        assert_eq!(shared["rewards"][0], "lookaround-entropy");
        assert_eq!(
            shared["splits"][2],
            serde_json::json!(["test", [1_100_000, 1_200_000]])
        );
        assert_eq!(shared["orientation_bins"], 72);
        assert_eq!(shared["logit_bound"], 10.0);
    }

    #[test]
    fn requests_parse_and_bad_ones_say_why() {
        let mut reset = vec![b'R'];
        reset.extend_from_slice(&1_100_000u64.to_le_bytes());
        assert_eq!(
            parse_request(&reset),
            Ok(Request::Reset {
                scene_seed: 1_100_000,
                episode_seed: None
            })
        );
        reset.extend_from_slice(&7u64.to_le_bytes());
        assert_eq!(
            parse_request(&reset),
            Ok(Request::Reset {
                scene_seed: 1_100_000,
                episode_seed: Some(7)
            })
        );
        assert_eq!(parse_request(b"A"), Ok(Request::StepOwn));
        assert!(parse_request(b"A\x00").unwrap_err().contains("expected 0"));
        assert!(parse_request(b"R\x00").unwrap_err().contains("expected 8 or 16"));
        let mut step = vec![b'S'];
        step.extend_from_slice(&0.25f32.to_le_bytes());
        step.extend_from_slice(&0.75f32.to_le_bytes());
        assert_eq!(parse_request(&step), Ok(Request::Step { u: 0.25, v: 0.75 }));
        assert_eq!(parse_request(b"Q"), Ok(Request::Quit));
        assert!(parse_request(b"S\x00").unwrap_err().contains("expected 8"));
        assert!(
            parse_request(b"X")
                .unwrap_err()
                .contains("unknown request opcode 0x58")
        );
        assert!(parse_request(b"").unwrap_err().contains("empty"));
    }

    #[test]
    fn a_frame_over_the_bound_is_refused_before_anything_is_read() {
        let mut buf = [0u8; MAX_REQUEST_BYTES as usize];
        let mut input: &[u8] = &[0xff, 0xff, 0xff, 0x7f, b'R'];
        let err = read_request(&mut input, &mut buf).unwrap_err();
        assert!(err.contains("2147483647 bytes"), "{err}");
        let mut cut: &[u8] = &[9, 0, 0, 0, b'R', 1, 2];
        assert!(
            read_request(&mut cut, &mut buf)
                .unwrap_err()
                .contains("inside a 9-byte request")
        );
        let mut empty: &[u8] = &[];
        assert_eq!(read_request(&mut empty, &mut buf), Ok(None));
    }
}
