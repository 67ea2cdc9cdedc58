//! The learned exploration policy: an exported ONNX network, run by hand ([`native`]) when the file is
//! the paper's network, else with tract.
//!
//! For: turning the policy's inputs — the disagreement map H (K×K, in units of one object's largest score,
//! ≥ 0: `TopDownMaps::policy_disagreement_into`), the explored map M (K×K, in [0, 1]) and the agent's yaw —
//! into a long-term goal in [0, 1]² of the policy's map window: the network's deterministic goal and, when
//! the model exports it, the spread of the Gaussian it was trained as, so a caller can sample the goal as
//! training did ([`PolicyOutput::sampled`]). The network's interface is fixed by
//! `models/lookaround_models/policy_net.py` and checked when a model is loaded, so a model of the wrong
//! shape is a clear error at start, not a wrong goal at run time. Not for:
//! building the maps (`lookaround_map`), choosing goals without a network (random and frontier live in
//! `lookaround_plan`), or turning the goal into map coordinates and a path (the daemon and planner).
//!
//! How it runs ([`Engine`]): at load the graph is read; when it is exactly the network of `policy_net.py`,
//! [`native`] computes it (Winograd convolutions, ~4× faster than tract here), after checking on probe
//! inputs that it gives tract's goals within [`NATIVE_AGREEMENT`]; otherwise tract runs it and
//! [`OnnxPolicy::engine`] says why.
//!
//! Thread-safety: an [`OnnxPolicy`] is `Send`; one thread runs it at a time (`&mut self`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

mod native;

/// Orientation bins of the network's embedding: 72 bins of 5°.
pub const ORIENTATION_BINS: usize = 72;

/// Input and output names of the exported network.
pub const INPUT_MAPS: &str = "maps";
pub const INPUT_ORIENTATION: &str = "orientation_bin";
pub const OUTPUT_GOAL: &str = "goal";
/// The optional output with the Gaussian's standard deviation in logit space, f32 [1, 2].
pub const OUTPUT_LOGIT_STD: &str = "goal_logit_std";
/// Sampled goals are kept within this many logits of the window's middle, as in training
/// (`LOGIT_BOUND` of `models/lookaround_models/gym_env.py`).
pub const LOGIT_BOUND: f64 = 10.0;

/// Largest difference, per goal coordinate, between the native network and tract on the probe inputs
/// for the native network to be used (the parity test against torch allows 1e-4).
pub const NATIVE_AGREEMENT: f32 = 1e-5;

/// Which code runs the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    /// The native network when the file is the paper's network and it agrees with tract at load, else
    /// tract.
    #[default]
    Auto,
    /// Always tract.
    Tract,
}

/// What is wrong with a policy model, or with an input given to it.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot load policy model {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error(
        "policy model {path} does not fit the daemon: {what}; expected inputs {INPUT_MAPS}: f32 [1, 2, {k}, {k}] \
         and {INPUT_ORIENTATION}: i64 [1], first output {OUTPUT_GOAL}: f32 [1, 2], optional output \
         {OUTPUT_LOGIT_STD}: f32 [1, 2] (found {found})"
    )]
    Interface {
        path: PathBuf,
        what: String,
        k: usize,
        found: String,
    },
    #[error("policy input: {0}")]
    Input(String),
    #[error("policy model {path} failed to run: {message}")]
    Run { path: PathBuf, message: String },
}

/// The policy's view of the world at one decision.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInput<'a> {
    /// K×K disagreement map H divided by the largest score of one object (`lookaround_map`'s
    /// `TopDownMaps::policy_disagreement_into`), row-major, finite and ≥ 0: above 1 where uncertain objects share a
    /// cell, never clipped.
    pub disagreement: &'a [f32],
    /// K×K explored map M with the agent drawn in, row-major, in [0, 1].
    pub explored: &'a [f32],
    /// The agent's yaw in the map frame, radians (any value; wrapped).
    pub yaw_rad: f64,
}

/// A long-term goal in the policy window: `u` along columns, `v` along rows, both in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowGoal {
    pub u: f32,
    pub v: f32,
}

/// One run of the network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyOutput {
    /// The deterministic goal, `sigmoid(mean)`.
    pub goal: WindowGoal,
    /// The Gaussian's standard deviation over the pre-sigmoid goal, if the model exports it.
    pub logit_std: Option<[f32; 2]>,
}

impl PolicyOutput {
    /// The goal drawn from the policy's Gaussian, `sigmoid(logit(goal) + std · normal)` per axis, given two
    /// standard normal draws; `None` for a model without [`OUTPUT_LOGIT_STD`].
    pub fn sampled(&self, normal: [f64; 2]) -> Option<WindowGoal> {
        let std = self.logit_std?;
        let draw = |g: f32, s: f32, n: f64| {
            let g = f64::from(g).clamp(1e-6, 1.0 - 1e-6);
            let logit = ((g / (1.0 - g)).ln() + f64::from(s) * n).clamp(-LOGIT_BOUND, LOGIT_BOUND);
            (1.0 / (1.0 + (-logit).exp())) as f32
        };
        Some(WindowGoal {
            u: draw(self.goal.u, std[0], normal[0]),
            v: draw(self.goal.v, std[1], normal[1]),
        })
    }
}

/// The embedding bin of a yaw: `floor((yaw mod 2π) / 5°)`.
pub fn orientation_bin(yaw_rad: f64) -> i64 {
    let turn = yaw_rad.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
    let bin = (turn * ORIENTATION_BINS as f64).floor();
    if bin.is_finite() {
        (bin as i64).clamp(0, ORIENTATION_BINS as i64 - 1)
    } else {
        0
    }
}

/// An exported policy network, checked and optimised at load.
#[derive(Debug)]
pub struct OnnxPolicy {
    path: PathBuf,
    k: usize,
    model: Arc<TypedRunnableModel>,
    /// Index of the [`OUTPUT_LOGIT_STD`] output, if the model has it.
    logit_std_output: Option<usize>,
    /// H then M, K×K each: the `maps` input's data, reused between decisions.
    maps: Vec<f32>,
    /// The network by hand, when it runs this model.
    native: Option<native::Network>,
    /// Which engine runs, and why, for people.
    engine: String,
}

impl OnnxPolicy {
    /// Loads `path`, checks that its interface is the one above with maps of side `k`, and optimises it;
    /// [`Engine::Auto`].
    pub fn load(path: &Path, k: usize) -> Result<Self, PolicyError> {
        Self::load_with(path, k, Engine::Auto)
    }

    /// [`OnnxPolicy::load`] with the engine chosen.
    pub fn load_with(path: &Path, k: usize, engine: Engine) -> Result<Self, PolicyError> {
        let load_err = |e: TractError| PolicyError::Load {
            path: path.to_owned(),
            message: format!("{e:#}"),
        };
        if !path.is_file() {
            let message = match (path.is_relative(), std::env::current_dir()) {
                (true, Ok(cwd)) => format!(
                    "no such file (a relative path is taken from the working directory, {}; give an absolute \
                     [daemon] model_path, or run from the directory it is relative to)",
                    cwd.display()
                ),
                _ => "no such file".to_owned(),
            };
            return Err(PolicyError::Load {
                path: path.to_owned(),
                message,
            });
        }
        let model = onnx().model_for_path(path).map_err(load_err)?;
        let typed = model.into_typed().map_err(load_err)?;
        let logit_std_output = check_interface(&typed, path, k)?;
        let model = typed
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(load_err)?;
        let mut policy = Self {
            path: path.to_owned(),
            k,
            model,
            logit_std_output,
            maps: vec![0.0; 2 * k * k],
            native: None,
            engine: "tract ([daemon.onnx] engine = \"tract\")".to_owned(),
        };
        if engine == Engine::Auto {
            let network = onnx()
                .proto_model_for_path(path)
                .map_err(|e| format!("{e:#}"))
                .and_then(|proto| proto.graph.ok_or_else(|| "the file has no graph".to_owned()))
                .and_then(|graph| native::read::weights(&graph))
                .and_then(|w| native::Network::new(w, k, native::Isa::detect()));
            policy.engine = match network {
                Ok(network) => policy.adopt(network)?,
                Err(why) => format!("tract (not the paper's network: {why})"),
            };
        }
        Ok(policy)
    }

    /// Runs `network` and tract on the probe inputs; keeps `network` if every goal agrees within
    /// [`NATIVE_AGREEMENT`] and the spread is the same. The engine's description.
    fn adopt(&mut self, mut network: native::Network) -> Result<String, PolicyError> {
        let cells = self.k * self.k;
        let mut worst = 0.0f32;
        for (probe, yaw_rad) in [0.0, 1.3, 2.9, 4.4, 6.0].into_iter().enumerate() {
            let (h, m) = probe_maps(self.k, probe as u32);
            let input = PolicyInput {
                disagreement: &h,
                explored: &m,
                yaw_rad,
            };
            let by_tract = self.run(&input)?;
            self.maps[..cells].copy_from_slice(&h);
            self.maps[cells..].copy_from_slice(&m);
            let goal = network.goal(&self.maps, orientation_bin(yaw_rad) as usize);
            let diff = (goal[0] - by_tract.goal.u)
                .abs()
                .max((goal[1] - by_tract.goal.v).abs());
            if diff.is_nan() || diff > NATIVE_AGREEMENT {
                return Ok(format!(
                    "tract (the native network's goal {goal:?} differs from tract's {:?} by {diff:e} on probe \
                     {probe}, more than {NATIVE_AGREEMENT:e})",
                    [by_tract.goal.u, by_tract.goal.v]
                ));
            }
            if by_tract.logit_std != network.logit_std() {
                return Ok(format!(
                    "tract (the file's goal_logit_std {:?} is not what tract computes, {:?})",
                    network.logit_std(),
                    by_tract.logit_std
                ));
            }
            worst = worst.max(diff);
        }
        let isa = network.isa().name();
        self.native = Some(network);
        Ok(format!(
            "native (Winograd convolutions, {isa}; within {worst:.1e} of tract on 5 probes)"
        ))
    }

    /// Which engine runs the network and, for tract, why: for the start-up log.
    pub fn engine(&self) -> &str {
        &self.engine
    }

    /// K, the side of the map inputs.
    pub fn map_size(&self) -> usize {
        self.k
    }

    /// Whether the model exports [`OUTPUT_LOGIT_STD`], so its goals can be sampled.
    pub fn has_logit_std(&self) -> bool {
        self.logit_std_output.is_some()
    }

    /// The deterministic goal of one run (see [`OnnxPolicy::run`]).
    pub fn goal(&mut self, input: &PolicyInput<'_>) -> Result<WindowGoal, PolicyError> {
        Ok(self.run(input)?.goal)
    }

    /// Runs the network once. A disagreement value that is negative or not finite, or an explored value outside
    /// [0, 1], is an error, not clamped.
    pub fn run(&mut self, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        let cells = self.k * self.k;
        let planes = [
            ("disagreement", input.disagreement, f32::MAX, "finite and >= 0"),
            ("explored", input.explored, 1.0, "[0, 1]"),
        ];
        for (name, plane, max, expected) in planes {
            if plane.len() != cells {
                return Err(PolicyError::Input(format!(
                    "{name} map has {} cells, expected K×K = {cells}",
                    plane.len()
                )));
            }
            if let Some(bad) = plane.iter().find(|v| !(0.0..=max).contains(*v)) {
                return Err(PolicyError::Input(format!(
                    "{name} map has value {bad}, expected {expected}"
                )));
            }
        }
        if !input.yaw_rad.is_finite() {
            return Err(PolicyError::Input(format!("yaw {} is not finite", input.yaw_rad)));
        }
        let run_err = |e: TractError| PolicyError::Run {
            path: self.path.clone(),
            message: format!("{e:#}"),
        };
        self.maps[..cells].copy_from_slice(input.disagreement);
        self.maps[cells..].copy_from_slice(input.explored);
        if let Some(network) = &mut self.native {
            let [u, v] = network.goal(&self.maps, orientation_bin(input.yaw_rad) as usize);
            if !(u.is_finite() && v.is_finite()) {
                return Err(run_err(anyhow_msg(&format!("goal [{u}, {v}] is not finite"))));
            }
            return Ok(PolicyOutput {
                goal: WindowGoal {
                    u: u.clamp(0.0, 1.0),
                    v: v.clamp(0.0, 1.0),
                },
                logit_std: network.logit_std(),
            });
        }
        let maps = Tensor::from_shape(&[1, 2, self.k, self.k], &self.maps).map_err(run_err)?;
        let orientation = tensor1(&[orientation_bin(input.yaw_rad)]);
        let outputs = self
            .model
            .run(tvec!(maps.into(), orientation.into()))
            .map_err(run_err)?;
        // Output `i` as two finite numbers (non-negative if `non_negative`), or a run error naming it.
        let pair = |i: usize, name: &str, non_negative: bool| -> Result<[f32; 2], PolicyError> {
            let t = outputs
                .get(i)
                .ok_or_else(|| run_err(anyhow_msg(&format!("no {name} output"))))?;
            let t = t.to_plain_array_view::<f32>().map_err(run_err)?;
            let ok = |x: f32| x.is_finite() && (!non_negative || x >= 0.0);
            match t.as_slice().unwrap_or(&[]) {
                &[a, b] if ok(a) && ok(b) => Ok([a, b]),
                other => Err(run_err(anyhow_msg(&format!(
                    "{name} output {other:?} is not two finite numbers{}",
                    if non_negative { " >= 0" } else { "" }
                )))),
            }
        };
        let [u, v] = pair(0, OUTPUT_GOAL, false)?;
        let goal = WindowGoal {
            u: u.clamp(0.0, 1.0),
            v: v.clamp(0.0, 1.0),
        };
        let logit_std = self
            .logit_std_output
            .map(|i| pair(i, OUTPUT_LOGIT_STD, true))
            .transpose()?;
        Ok(PolicyOutput { goal, logit_std })
    }
}

/// Probe maps for the agreement check: H spread over [0, 3] (above 1 where objects share a cell, as the
/// daemon gives), M in blocks of 0, 0.5 and 1.
fn probe_maps(k: usize, probe: u32) -> (Vec<f32>, Vec<f32>) {
    let hash = |i: usize| {
        (i as u32)
            .wrapping_mul(2_654_435_761)
            .wrapping_add(probe.wrapping_mul(40_503))
    };
    let h = (0..k * k).map(|i| (hash(i) % 3001) as f32 / 1000.0).collect();
    let m = (0..k * k)
        .map(|i| [0.0, 0.5, 1.0][((i / k / 9 + i % k / 7) as u32 + probe) as usize % 3])
        .collect();
    (h, m)
}

fn anyhow_msg(message: &str) -> TractError {
    TractError::msg(message.to_owned())
}

fn describe(
    model: &TypedModel,
    outlets: &[OutletId],
    facts: impl Fn(usize) -> TractResult<TypedFact>,
) -> String {
    outlets
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let name = model.node(o.node).name.as_str();
            match facts(i) {
                Ok(f) => format!("{name}: {:?} {:?}", f.datum_type, f.shape),
                Err(_) => format!("{name}: ?"),
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Checks the interface; the index of the optional [`OUTPUT_LOGIT_STD`] output.
fn check_interface(model: &TypedModel, path: &Path, k: usize) -> Result<Option<usize>, PolicyError> {
    let inputs = model
        .input_outlets()
        .map(<[OutletId]>::to_vec)
        .unwrap_or_default();
    let outputs = model
        .output_outlets()
        .map(<[OutletId]>::to_vec)
        .unwrap_or_default();
    let found = format!(
        "inputs {}; outputs {}",
        describe(model, &inputs, |i| model.input_fact(i).cloned()),
        describe(model, &outputs, |i| model.output_fact(i).cloned())
    );
    let fail = |what: String| {
        Err(PolicyError::Interface {
            path: path.to_owned(),
            what,
            k,
            found: found.clone(),
        })
    };
    let input_named = |name: &str| {
        inputs
            .iter()
            .position(|o| model.node(o.node).name == name)
            .and_then(|i| model.input_fact(i).ok())
    };
    let shape_is = |fact: &TypedFact, want: &[usize]| fact.shape.as_concrete() == Some(want);
    match input_named(INPUT_MAPS) {
        Some(f) if f.datum_type == f32::datum_type() && shape_is(f, &[1, 2, k, k]) => {}
        Some(_) => return fail(format!("input {INPUT_MAPS} has the wrong type or shape")),
        None => return fail(format!("no input named {INPUT_MAPS}")),
    }
    match input_named(INPUT_ORIENTATION) {
        Some(f) if f.datum_type == i64::datum_type() && shape_is(f, &[1]) => {}
        Some(_) => return fail(format!("input {INPUT_ORIENTATION} has the wrong type or shape")),
        None => return fail(format!("no input named {INPUT_ORIENTATION}")),
    }
    if inputs.len() != 2 {
        return fail(format!("{} inputs, expected 2", inputs.len()));
    }
    let output_name = |o: &OutletId| {
        model
            .outlet_label(*o)
            .unwrap_or(&model.node(o.node).name)
            .to_owned()
    };
    match outputs.first().map(|_| model.output_fact(0)) {
        Some(Ok(f)) if f.datum_type == f32::datum_type() && shape_is(f, &[1, 2]) => {}
        _ => return fail(format!("first output is not {OUTPUT_GOAL}: f32 [1, 2]")),
    }
    let Some(i) = outputs.iter().position(|o| output_name(o) == OUTPUT_LOGIT_STD) else {
        return Ok(None);
    };
    match model.output_fact(i) {
        Ok(f) if f.datum_type == f32::datum_type() && shape_is(f, &[1, 2]) => Ok(Some(i)),
        _ => fail(format!("output {OUTPUT_LOGIT_STD} is not f32 [1, 2]")),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose
    use super::*;

    #[test]
    fn orientation_bins_wrap_and_split_at_5_degrees() {
        assert_eq!(orientation_bin(0.0), 0);
        assert_eq!(orientation_bin(4.9_f64.to_radians()), 0);
        assert_eq!(orientation_bin(5.1_f64.to_radians()), 1);
        assert_eq!(orientation_bin(-0.1_f64.to_radians()), 71);
        assert_eq!(orientation_bin(726.0_f64.to_radians()), 1);
        assert_eq!(orientation_bin(f64::NAN), 0);
    }

    #[test]
    fn sampled_goals_move_in_logit_space_and_stay_in_the_window() {
        let out = |std| PolicyOutput {
            goal: WindowGoal { u: 0.5, v: 0.25 },
            logit_std: std,
        };
        assert_eq!(out(None).sampled([1.0, 1.0]), None);
        assert_eq!(
            out(Some([1.0, 1.0])).sampled([0.0, 0.0]),
            Some(WindowGoal { u: 0.5, v: 0.25 })
        );
        let g = out(Some([1.0, 2.0])).sampled([1.0, -1.0]).unwrap();
        let sigmoid = |x: f64| (1.0 / (1.0 + (-x).exp())) as f32;
        assert!((g.u - sigmoid(1.0)).abs() < 1e-6, "{g:?}");
        assert!((g.v - sigmoid((1.0_f64 / 3.0).ln() - 2.0)).abs() < 1e-6, "{g:?}");
        let far = out(Some([1.0, 1.0])).sampled([1e9, -1e9]).unwrap();
        assert!(
            far.u < 1.0 && far.u > 0.99 && far.v > 0.0 && far.v < 0.01,
            "{far:?}"
        );
    }
}
