//! `lookaround gym`: the simulator, the semantic map and the daemon's goal loop in one process, stepped
//! one policy decision at a time by a learner on the other end of stdin/stdout
//! (`models/lookaround_models/gym_env.py`).
//!
//! A decision is what the daemon does when it replans: the learner's goal (u, v) in [0, 1]² of the policy
//! window is planned to (the same `Navigator` as `lookaround run`), the simulated robot follows the path,
//! every frame is converted to the daemon's messages and fused by the same `Ingest` into the map, and the
//! decision ends when the daemon would ask its policy again (after `[daemon] replan_steps` = 40 steps, on
//! goal reached, on path blocked, or one step after a failed plan) or when the episode's steps are done.
//! The reply is the policy's next input (H and M, K×K, and the orientation bin), the chosen reward over
//! the decision, and every reward signal in a JSON info object.
//!
//! Protocol: every message is a frame, a little-endian `u32` payload length then the payload.
//! - At start the child sends a hello: `LKGYM001`, then `u32` K, `u32` episode steps, `u32` replan steps,
//!   `u16` length and the reward's name (UTF-8).
//! - Requests (at most [`MAX_REQUEST_BYTES`]): `R` + `u64` scene seed (reset); `S` + `f32` u + `f32` v
//!   (step); `Q` (quit).
//! - Replies: `O` + `u32` orientation bin + `f64` reward + `u8` done + `u32` info length + info (JSON) +
//!   `f32` × K² H + `f32` × K² M; or `E` + a UTF-8 message. A request that breaks the framing (a length
//!   over the bound, a stream cut mid-frame) gets an `E` reply and ends the process with an error; a bad
//!   request inside a sound frame gets an `E` reply and the process waits for the next.
//!
//! Nothing but frames goes to stdout; diagnostics go to stderr.

use std::io::{Read, Write};
use std::path::PathBuf;

use anyhow::Context as _;
use lookaround_daemon::ingest::Ingest;
use lookaround_daemon::sync::Synced;
use lookaround_map::{Rewards, ScoreKind, SemanticMap, TopDownMaps};
use lookaround_sim::{Observation, Sim};
use serde_json::json;

use crate::config::Config;
use crate::navigate::{Navigator, goal_message, window_goal};
use crate::sim::{Driver, Walk};

/// The hello's first bytes; the number is the protocol's version.
pub const MAGIC: &[u8; 8] = b"LKGYM001";
/// Largest request payload accepted (the longest request is 9 bytes).
pub const MAX_REQUEST_BYTES: u32 = 64;

/// The reward a decision earns: the map's reward signal of one exploration policy of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RewardKind {
    /// Look Around: increase of the total disagreement, entropy of the mean softmax (the paper's Eq. 1).
    LookaroundEntropy,
    /// Look Around with the mean cosine distance between an object's logit vectors.
    LookaroundCosine,
    /// Look Around with the mean Euclidean distance between an object's score vectors.
    LookaroundEuclidean,
    /// Look Around with the count of distinct classes an object was given (adapted from Semantic Curiosity).
    LookaroundCount,
    /// SEAL: new voxels in objects whose largest mean class score is above the confidence threshold.
    Seal,
    /// Semantic Curiosity: new top-down cells onto which more than one class was projected.
    Curiosity,
    /// Informative Trajectories: KL(detection ‖ the object's mean) plus a bonus for objects torn between
    /// two classes.
    Informative,
    /// Coverage (NeuralSLAM's global policy): newly explored area, m².
    Coverage,
}

impl RewardKind {
    /// The name on the command line and in the hello.
    pub fn name(self) -> &'static str {
        match self {
            Self::LookaroundEntropy => "lookaround-entropy",
            Self::LookaroundCosine => "lookaround-cosine",
            Self::LookaroundEuclidean => "lookaround-euclidean",
            Self::LookaroundCount => "lookaround-count",
            Self::Seal => "seal",
            Self::Curiosity => "curiosity",
            Self::Informative => "informative",
            Self::Coverage => "coverage",
        }
    }

    /// The disagreement score the map must compute (it sets H as well as the Look Around reward); the
    /// configured one for the other rewards.
    fn score_kind(self) -> Option<ScoreKind> {
        match self {
            Self::LookaroundEntropy => Some(ScoreKind::Entropy),
            Self::LookaroundCosine => Some(ScoreKind::Cosine),
            Self::LookaroundEuclidean => Some(ScoreKind::Euclidean),
            Self::LookaroundCount => Some(ScoreKind::Count),
            _ => None,
        }
    }

    fn of(self, r: &Rewards) -> f64 {
        match self {
            Self::LookaroundEntropy
            | Self::LookaroundCosine
            | Self::LookaroundEuclidean
            | Self::LookaroundCount => r.look_around,
            Self::Seal => r.seal,
            Self::Curiosity => r.semantic_curiosity,
            Self::Informative => r.informative_trajectories,
            Self::Coverage => r.coverage_m2,
        }
    }
}

/// Arguments of `lookaround gym`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (`[map]`, `[daemon]` and `[sim]` are used); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The reward of a decision.
    #[arg(long, default_value = "lookaround-entropy")]
    pub reward: RewardKind,
    /// Simulator steps (actions) per episode (paper: 300).
    #[arg(long, default_value_t = 300)]
    pub episode_steps: u64,
}

/// One episode's world: the simulator, the map fed as the daemon feeds it, the goal loop, the robot's driver.
#[derive(Debug)]
struct Episode {
    sim: Sim,
    map: SemanticMap,
    ingest: Ingest,
    nav: Navigator,
    driver: Driver,
    obs: Observation,
    /// The policy input of the pending decision (its window turns the next goal into map coordinates).
    maps: TopDownMaps,
    steps: u64,
    frames_rejected: u64,
    last_rejection: Option<String>,
    done: bool,
}

/// The environment between requests.
#[derive(Debug)]
struct Gym {
    config: Config,
    reward: RewardKind,
    episode_steps: u64,
    /// The simulator is kept across episodes (a reset regenerates its scene).
    sim: Option<Sim>,
    episode: Option<Episode>,
}

/// What a request asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Request {
    Reset { scene_seed: u64 },
    Step { u: f32, v: f32 },
    Quit,
}

fn parse_request(payload: &[u8]) -> Result<Request, String> {
    let (&op, rest) = payload.split_first().ok_or("empty request")?;
    let want = |n: usize, what: &str| {
        if rest.len() == n {
            Ok(())
        } else {
            Err(format!(
                "request {what} ({:?}) carries {} bytes after its opcode, expected {n}",
                op as char,
                rest.len()
            ))
        }
    };
    match op {
        b'R' => {
            want(8, "reset")?;
            let mut b = [0u8; 8];
            b.copy_from_slice(rest);
            Ok(Request::Reset {
                scene_seed: u64::from_le_bytes(b),
            })
        }
        b'S' => {
            want(8, "step")?;
            let f = |i: usize| f32::from_le_bytes([rest[i], rest[i + 1], rest[i + 2], rest[i + 3]]);
            Ok(Request::Step { u: f(0), v: f(4) })
        }
        b'Q' => {
            want(0, "quit")?;
            Ok(Request::Quit)
        }
        other => Err(format!(
            "unknown request opcode 0x{other:02x}: expected R (reset), S (step) or Q (quit)"
        )),
    }
}

/// A decision's outcome.
#[derive(Debug)]
struct Reply {
    reward: f64,
    done: bool,
    info: serde_json::Value,
}

impl Gym {
    fn new(args: &Args) -> anyhow::Result<Self> {
        let mut config = Config::load_or_default(args.config.as_deref())?;
        if let Some(kind) = args.reward.score_kind() {
            config.map.score_kind = kind;
        }
        config.daemon.validate()?;
        anyhow::ensure!(
            (1..=100_000).contains(&args.episode_steps),
            "--episode-steps {}: expected 1 to 100000",
            args.episode_steps
        );
        Ok(Self {
            config,
            reward: args.reward,
            episode_steps: args.episode_steps,
            sim: None,
            episode: None,
        })
    }

    fn reset(&mut self, scene_seed: u64) -> anyhow::Result<Reply> {
        let sim = match self.sim.take() {
            Some(mut sim) => {
                sim.reset(scene_seed).context("cannot reset the simulator")?;
                sim
            }
            None => Sim::new(lookaround_sim::SimConfig {
                scene_seed,
                ..self.config.sim.clone()
            })
            .context("cannot start the simulator")?,
        };
        let map = SemanticMap::new(self.config.map.clone()).map_err(|e| anyhow::anyhow!("in [map]: {e}"))?;
        let mut episode = Episode {
            ingest: Ingest::for_map(&map),
            nav: Navigator::new(&self.config.daemon, &map),
            maps: map.topdown(),
            map,
            sim,
            driver: Driver::new(Walk::Goals, 0),
            obs: Observation::default(),
            steps: 0,
            frames_rejected: 0,
            last_rejection: None,
            done: false,
        };
        // The daemon's first decision comes with its first frame.
        episode.sim.observe_into(&mut episode.obs);
        episode.fuse();
        episode.maps = episode.map.topdown();
        let info = episode.info(None, 0, &Rewards::default());
        self.episode = Some(episode);
        Ok(Reply {
            reward: 0.0,
            done: false,
            info,
        })
    }

    fn step(&mut self, u: f32, v: f32) -> Result<Reply, String> {
        let episode_steps = self.episode_steps;
        let (reward_kind, policy) = (self.reward, self.reward.name());
        let e = self
            .episode
            .as_mut()
            .ok_or("step before the first reset: send R with a scene seed first")?;
        if e.done {
            return Err("the episode is over: send R to start the next".into());
        }
        if !(u.is_finite() && v.is_finite() && (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v)) {
            return Err(format!("goal ({u}, {v}) is not in [0, 1]²"));
        }
        let goal = window_goal(&e.maps, u, v);
        let planned = e.nav.replan(&e.map, |_, _, _, _| Ok(goal));
        let plan_error = match planned {
            Some(Ok(chosen)) => {
                let message = goal_message(&chosen, policy, e.nav.counters.replans, 0);
                e.driver.set_goal(&message);
                None
            }
            Some(Err(err)) => Some(format!("{err:#}")),
            None => Some("no pose yet: the first frame was not fused".to_owned()),
        };
        let mark = e.map.reward_mark();
        let steps_before = e.steps;
        while e.steps < episode_steps {
            let action = e.driver.next_action(&e.sim);
            e.sim.step(action);
            e.sim.observe_into(&mut e.obs);
            e.steps += 1;
            if e.fuse() && e.nav.wants_replan(&e.map) {
                break;
            }
        }
        e.done = e.steps >= episode_steps;
        let rewards = e.map.rewards_since(&mark);
        e.maps = e.map.topdown();
        Ok(Reply {
            reward: reward_kind.of(&rewards),
            done: e.done,
            info: e.info(plan_error, e.steps - steps_before, &rewards),
        })
    }
}

impl Episode {
    /// The current observation through the daemon's conversion into the map, and the goal loop's step
    /// count; whether the frame was fused.
    fn fuse(&mut self) -> bool {
        let obs = &self.obs;
        let sequence = obs.frame_index as i64;
        let stamp_ns = obs.stamp_ns as i64;
        let synced = Synced {
            frame: crate::sim::rgbd_frame(obs, sequence, stamp_ns),
            detections: Some(crate::sim::detections(obs, sequence, stamp_ns)),
            odom_from_base: obs.odom_from_base,
        };
        match self.ingest.fuse(&mut self.map, &synced) {
            Ok(_) => {
                self.nav.count_steps(&self.map, &synced.odom_from_base);
                true
            }
            Err(e) => {
                self.frames_rejected += 1;
                self.last_rejection = Some(e.to_string());
                false
            }
        }
    }

    fn info(&self, plan_error: Option<String>, decision_steps: u64, r: &Rewards) -> serde_json::Value {
        let c = &self.nav.counters;
        let pose = self.sim.robot().pose();
        json!({
            "scene_seed": self.sim.scene().seed,
            "sim_steps": self.steps,
            "decision_steps": decision_steps,
            "nav_steps": c.steps,
            "replans": c.replans,
            "replans_failed": c.replans_failed,
            "goals_reached": c.goals_reached,
            "paths_blocked": c.paths_blocked,
            "plan_error": plan_error,
            "goal_xy_m": self.nav.goals.last().map(|g| [g.goal.x_m, g.goal.y_m]),
            "pose": [pose.x_m, pose.y_m, pose.yaw_rad],
            "explored_m2": self.map.explored_m2(),
            "total_disagreement": self.map.total_disagreement(),
            "objects": self.map.stats().objects,
            "frames_rejected": self.frames_rejected,
            "last_rejection": self.last_rejection,
            "rewards": r,
        })
    }
}

fn write_frame(out: &mut impl Write, parts: &[&[u8]]) -> std::io::Result<()> {
    let len: usize = parts.iter().map(|p| p.len()).sum();
    let len = u32::try_from(len).map_err(|_| std::io::Error::other("reply over 4 GiB"))?;
    out.write_all(&len.to_le_bytes())?;
    for p in parts {
        out.write_all(p)?;
    }
    out.flush()
}

fn write_error(out: &mut impl Write, message: &str) -> std::io::Result<()> {
    write_frame(out, &[b"E", message.as_bytes()])
}

fn write_reply(out: &mut impl Write, reply: &Reply, maps: &TopDownMaps) -> anyhow::Result<()> {
    let info = serde_json::to_vec(&reply.info)?;
    let bin = lookaround_policy::orientation_bin(maps.agent_yaw_rad) as u32;
    let mut head = Vec::with_capacity(18);
    head.push(b'O');
    head.extend_from_slice(&bin.to_le_bytes());
    head.extend_from_slice(&reply.reward.to_le_bytes());
    head.push(u8::from(reply.done));
    head.extend_from_slice(&(info.len() as u32).to_le_bytes());
    let planes: Vec<u8> = maps
        .disagreement
        .iter()
        .chain(&maps.explored)
        .flat_map(|x| x.to_le_bytes())
        .collect();
    write_frame(out, &[&head, &info, &planes])?;
    Ok(())
}

/// Reads one request frame: `Ok(None)` at a clean end of input, an error for a broken frame.
fn read_request(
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

/// `lookaround gym`: serves requests on stdin until `Q` or the end of input.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut gym = Gym::new(args)?;
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let name = gym.reward.name().as_bytes();
    let mut hello = MAGIC.to_vec();
    hello.extend_from_slice(&(gym.config.map.topdown.k as u32).to_le_bytes());
    hello.extend_from_slice(&(gym.episode_steps as u32).to_le_bytes());
    hello.extend_from_slice(&gym.config.daemon.replan_steps.to_le_bytes());
    hello.extend_from_slice(&(name.len() as u16).to_le_bytes());
    hello.extend_from_slice(name);
    write_frame(&mut out, &[&hello]).context("cannot write the hello")?;
    let mut buf = [0u8; MAX_REQUEST_BYTES as usize];
    loop {
        let len = match read_request(&mut input, &mut buf) {
            Ok(Some(len)) => len,
            Ok(None) => return Ok(()),
            Err(message) => {
                // The framing is lost: say why, then stop.
                let _ = write_error(&mut out, &message);
                anyhow::bail!("gym: {message}");
            }
        };
        let reply = match parse_request(&buf[..len]) {
            Ok(Request::Quit) => return Ok(()),
            Ok(Request::Reset { scene_seed }) => gym.reset(scene_seed).map_err(|e| format!("reset: {e:#}")),
            Ok(Request::Step { u, v }) => gym.step(u, v),
            Err(message) => Err(message),
        };
        match (reply, &gym.episode) {
            (Ok(reply), Some(episode)) => write_reply(&mut out, &reply, &episode.maps)?,
            (Ok(_), None) => write_error(&mut out, "no episode")?,
            (Err(message), _) => write_error(&mut out, &message)?,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;

    #[test]
    fn requests_parse_and_bad_ones_say_why() {
        let mut reset = vec![b'R'];
        reset.extend_from_slice(&1_100_000u64.to_le_bytes());
        assert_eq!(
            parse_request(&reset),
            Ok(Request::Reset {
                scene_seed: 1_100_000
            })
        );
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
