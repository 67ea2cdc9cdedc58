//! The learned exploration policy: an exported ONNX network run with tract.
//!
//! For: turning the policy's inputs — the disagreement map H and the explored map M (K×K each, in
//! [0, 1]) and the agent's yaw — into a long-term goal in [0, 1]² of the policy's map window. The
//! network's interface is fixed by `models/lookaround_models/policy_net.py` and checked when a model is
//! loaded, so a model of the wrong shape is a clear error at start, not a wrong goal at run time. Not for:
//! building the maps (`lookaround_map`), choosing goals without a network (random and frontier live in
//! `lookaround_plan`), or turning the goal into map coordinates and a path (the daemon and planner).
//!
//! Thread-safety: an [`OnnxPolicy`] is `Send`; one thread runs it at a time (`&mut self`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

/// Orientation bins of the network's embedding: 72 bins of 5°.
pub const ORIENTATION_BINS: usize = 72;

/// Input and output names of the exported network.
pub const INPUT_MAPS: &str = "maps";
pub const INPUT_ORIENTATION: &str = "orientation_bin";
pub const OUTPUT_GOAL: &str = "goal";

/// What is wrong with a policy model, or with an input given to it.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot load policy model {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error(
        "policy model {path} does not fit the daemon: {what}; expected inputs {INPUT_MAPS}: f32 [1, 2, {k}, {k}] \
         and {INPUT_ORIENTATION}: i64 [1], output {OUTPUT_GOAL}: f32 [1, 2] (found {found})"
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
    /// K×K disagreement map H, row-major, in [0, 1].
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
    /// H then M, K×K each: the `maps` input's data, reused between decisions.
    maps: Vec<f32>,
}

impl OnnxPolicy {
    /// Loads `path`, checks that its interface is the one above with maps of side `k`, and optimises it.
    pub fn load(path: &Path, k: usize) -> Result<Self, PolicyError> {
        let load_err = |e: TractError| PolicyError::Load {
            path: path.to_owned(),
            message: format!("{e:#}"),
        };
        let model = onnx().model_for_path(path).map_err(load_err)?;
        let typed = model.into_typed().map_err(load_err)?;
        check_interface(&typed, path, k)?;
        let model = typed
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(load_err)?;
        Ok(Self {
            path: path.to_owned(),
            k,
            model,
            maps: vec![0.0; 2 * k * k],
        })
    }

    /// K, the side of the map inputs.
    pub fn map_size(&self) -> usize {
        self.k
    }

    /// Runs the network once. Inputs outside [0, 1] or non-finite are an error, not clamped.
    pub fn goal(&mut self, input: &PolicyInput<'_>) -> Result<WindowGoal, PolicyError> {
        let cells = self.k * self.k;
        for (name, plane) in [("disagreement", input.disagreement), ("explored", input.explored)] {
            if plane.len() != cells {
                return Err(PolicyError::Input(format!(
                    "{name} map has {} cells, expected K×K = {cells}",
                    plane.len()
                )));
            }
            if let Some(bad) = plane.iter().find(|v| !(0.0..=1.0).contains(*v)) {
                return Err(PolicyError::Input(format!(
                    "{name} map has value {bad}, expected [0, 1]"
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
        let maps = Tensor::from_shape(&[1, 2, self.k, self.k], &self.maps).map_err(run_err)?;
        let orientation = tensor1(&[orientation_bin(input.yaw_rad)]);
        let outputs = self
            .model
            .run(tvec!(maps.into(), orientation.into()))
            .map_err(run_err)?;
        let goal = outputs.first().ok_or_else(|| run_err(anyhow_msg("no outputs")))?;
        let goal = goal.to_plain_array_view::<f32>().map_err(run_err)?;
        match goal.as_slice().unwrap_or(&[]) {
            [u, v] if u.is_finite() && v.is_finite() => Ok(WindowGoal {
                u: u.clamp(0.0, 1.0),
                v: v.clamp(0.0, 1.0),
            }),
            other => Err(run_err(anyhow_msg(&format!(
                "goal output {other:?} is not two finite numbers"
            )))),
        }
    }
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

fn check_interface(model: &TypedModel, path: &Path, k: usize) -> Result<(), PolicyError> {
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
    let goal = outputs.first().map(|o| {
        (
            model.outlet_label(*o).unwrap_or(&model.node(o.node).name),
            model.output_fact(0),
        )
    });
    match goal {
        Some((_, Ok(f))) if f.datum_type == f32::datum_type() && shape_is(f, &[1, 2]) => Ok(()),
        _ => fail(format!("first output is not {OUTPUT_GOAL}: f32 [1, 2]")),
    }
}

#[cfg(test)]
mod tests {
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
}
