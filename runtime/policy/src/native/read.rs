//! The weights of [`super::Network`] out of an exported ONNX graph, or why the graph is not that network.
//!
//! The graph is walked backwards from the `goal` output and must be exactly what
//! `models/lookaround_models/export_policy.py` writes for `policy_net.py`:
//!
//! ```text
//! maps → MaxPool → [Conv → Relu → MaxPool] × 3 → [Conv → Relu] × 2 → Reshape ┐
//! orientation_bin → Gather(embedding) ──────────────────────────────────────── Concat → Gemm → Relu → Gemm
//!   → Relu → Gemm → Div(b) → Tanh → Mul(b) → Sigmoid → goal
//! ```
//!
//! with 3 × 3 convolutions of padding 1 and stride 1, 2 × 2 pools of stride 2, `Gemm`s of `transB = 1`,
//! and every weight an initializer. `goal_logit_std`, when present, must be an initializer too. The value
//! head is not read (the daemon does not use it).

use std::collections::HashMap;

use tract_onnx::pb::{GraphProto, NodeProto, TensorProto, attribute_proto::AttributeType};

use super::{Linear, Weights, conv::ConvWeights};
use crate::{INPUT_MAPS, INPUT_ORIENTATION, OUTPUT_GOAL, OUTPUT_LOGIT_STD};

/// The graph's nodes by output and its initializers by name.
struct Graph<'a> {
    producers: HashMap<&'a str, &'a NodeProto>,
    initializers: HashMap<&'a str, &'a TensorProto>,
}

impl<'a> Graph<'a> {
    fn new(graph: &'a GraphProto) -> Self {
        let mut producers = HashMap::new();
        for node in &graph.node {
            for out in &node.output {
                producers.insert(out.as_str(), node);
            }
        }
        let initializers = graph.initializer.iter().map(|t| (t.name.as_str(), t)).collect();
        Self {
            producers,
            initializers,
        }
    }

    /// The node that makes `name`, which must be an `op`.
    fn node(&self, name: &str, op: &str) -> Result<&'a NodeProto, String> {
        match self.producers.get(name) {
            Some(n) if n.op_type == op => Ok(n),
            Some(n) => Err(format!(
                "{name} is made by {} {:?}, expected {op}",
                n.op_type, n.name
            )),
            None => Err(format!("nothing makes {name}, expected {op}")),
        }
    }

    /// Input `i` of `node`.
    fn input<'n>(&self, node: &'n NodeProto, i: usize) -> Result<&'n str, String> {
        node.input
            .get(i)
            .map(String::as_str)
            .filter(|s| !s.is_empty())
            .ok_or_else(|| format!("{} {:?} has no input {i}", node.op_type, node.name))
    }

    /// The f32 initializer `name`, with its shape.
    fn floats(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>), String> {
        let t = self
            .initializers
            .get(name)
            .ok_or_else(|| format!("{name} is not an initializer"))?;
        const FLOAT: i32 = 1;
        if t.data_type != FLOAT {
            return Err(format!(
                "{name} has ONNX data type {}, expected float (1)",
                t.data_type
            ));
        }
        let dims = t
            .dims
            .iter()
            .map(|&d| usize::try_from(d).map_err(|_| format!("{name} has dimension {d}")))
            .collect::<Result<Vec<_>, _>>()?;
        let count: usize = dims.iter().product();
        let values: Vec<f32> = if !t.raw_data.is_empty() {
            t.raw_data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        } else {
            t.float_data.clone()
        };
        if values.len() != count {
            return Err(format!("{name} holds {} values for shape {dims:?}", values.len()));
        }
        Ok((dims, values))
    }

    /// Input 2 of `node`, its bias: zeros of `[len]` when absent (the exporter drops biases that are all
    /// zero, as in the untrained policy).
    fn bias(&self, node: &NodeProto, len: usize) -> Result<(Vec<usize>, Vec<f32>), String> {
        match node.input.get(2).filter(|s| !s.is_empty()) {
            Some(name) => self.floats(name),
            None => Ok((vec![len], vec![0.0; len])),
        }
    }

    /// The weight and bias of a `Gemm` computing `x Wᵀ + b` (torch's `Linear`), and its input.
    fn linear(&self, node: &'a NodeProto) -> Result<(Linear, &'a str), String> {
        let name = format!("Gemm {:?}", node.name);
        int_attr_is(node, "transA", 0, 0)?;
        int_attr_is(node, "transB", 0, 1)?;
        float_attr_is(node, "alpha", 1.0)?;
        float_attr_is(node, "beta", 1.0)?;
        let (wd, weight) = self.floats(self.input(node, 1)?)?;
        let &[rows, cols] = wd.as_slice() else {
            return Err(format!("{name}'s weight has shape {wd:?}"));
        };
        let (bd, bias) = self.bias(node, rows)?;
        if bd.iter().product::<usize>() != rows {
            return Err(format!("{name}'s bias has shape {bd:?} for {rows} rows"));
        }
        Ok((
            Linear {
                rows,
                cols,
                weight,
                bias,
            },
            self.input(node, 0)?,
        ))
    }
}

/// An integer attribute of `node` equals `want` (`default` when absent).
fn int_attr_is(node: &NodeProto, name: &str, default: i64, want: i64) -> Result<(), String> {
    let got = node
        .attribute
        .iter()
        .find(|a| a.name == name)
        .map_or(default, |a| a.i);
    if got == want {
        Ok(())
    } else {
        Err(format!(
            "{} {:?} has {name} = {got}, expected {want}",
            node.op_type, node.name
        ))
    }
}

fn float_attr_is(node: &NodeProto, name: &str, want: f32) -> Result<(), String> {
    let got = node
        .attribute
        .iter()
        .find(|a| a.name == name)
        .map_or(1.0, |a| a.f);
    if got == want {
        Ok(())
    } else {
        Err(format!(
            "{} {:?} has {name} = {got}, expected {want}",
            node.op_type, node.name
        ))
    }
}

/// An integer-list attribute of `node` is `want` (or absent, if `absent_ok`), or a string attribute
/// `auto_pad` is NOTSET.
fn ints_attr_is(node: &NodeProto, name: &str, want: &[i64], absent_ok: bool) -> Result<(), String> {
    match node.attribute.iter().find(|a| a.name == name) {
        None if absent_ok => Ok(()),
        Some(a) if a.ints == want => Ok(()),
        got => Err(format!(
            "{} {:?} has {name} = {:?}, expected {want:?}",
            node.op_type,
            node.name,
            got.map(|a| &a.ints)
        )),
    }
}

/// No attribute of `node` outside `known`, and `auto_pad`, if present, is NOTSET.
fn only_attrs(node: &NodeProto, known: &[&str]) -> Result<(), String> {
    for a in &node.attribute {
        if !known.contains(&a.name.as_str()) {
            return Err(format!(
                "{} {:?} has attribute {}",
                node.op_type, node.name, a.name
            ));
        }
        if a.name == "auto_pad" && (a.r#type != AttributeType::String as i32 || a.s != b"NOTSET") {
            return Err(format!("{} {:?} has auto_pad {:?}", node.op_type, node.name, a.s));
        }
    }
    Ok(())
}

/// Checks a 2 × 2 pool of stride 2 without padding; its input.
fn pool_input<'a>(g: &Graph<'a>, node: &'a NodeProto) -> Result<&'a str, String> {
    only_attrs(
        node,
        &[
            "kernel_shape",
            "strides",
            "pads",
            "dilations",
            "ceil_mode",
            "auto_pad",
            "storage_order",
        ],
    )?;
    ints_attr_is(node, "kernel_shape", &[2, 2], false)?;
    ints_attr_is(node, "strides", &[2, 2], false)?;
    ints_attr_is(node, "pads", &[0, 0, 0, 0], true)?;
    ints_attr_is(node, "dilations", &[1, 1], true)?;
    int_attr_is(node, "ceil_mode", 0, 0)?;
    if node.output.len() != 1 {
        return Err(format!(
            "MaxPool {:?} has {} outputs",
            node.name,
            node.output.len()
        ));
    }
    g.input(node, 0)
}

/// Checks a 3 × 3 convolution of padding 1, stride 1, one group; its weights and input.
fn conv<'a>(g: &Graph<'a>, node: &'a NodeProto) -> Result<(ConvWeights, &'a str), String> {
    only_attrs(
        node,
        &[
            "kernel_shape",
            "strides",
            "pads",
            "dilations",
            "group",
            "auto_pad",
        ],
    )?;
    ints_attr_is(node, "kernel_shape", &[3, 3], true)?;
    ints_attr_is(node, "strides", &[1, 1], true)?;
    ints_attr_is(node, "pads", &[1, 1, 1, 1], false)?;
    ints_attr_is(node, "dilations", &[1, 1], true)?;
    int_attr_is(node, "group", 1, 1)?;
    let (wd, weight) = g.floats(g.input(node, 1)?)?;
    let &[cout, cin, 3, 3] = wd.as_slice() else {
        return Err(format!("Conv {:?}'s weight has shape {wd:?}", node.name));
    };
    let (bd, bias) = g.bias(node, cout)?;
    if bd != [cout] {
        return Err(format!("Conv {:?}'s bias has shape {bd:?}", node.name));
    }
    Ok((
        ConvWeights {
            cin,
            cout,
            weight,
            bias,
        },
        g.input(node, 0)?,
    ))
}

/// A scalar f32 initializer.
fn scalar(g: &Graph<'_>, name: &str) -> Result<f32, String> {
    match g.floats(name)? {
        (dims, v) if v.len() == 1 && dims.iter().all(|&d| d == 1) => Ok(v[0]),
        (dims, _) => Err(format!("{name} has shape {dims:?}, expected a scalar")),
    }
}

/// The network's weights, or the first thing about the graph that is not the network.
pub fn weights(graph: &GraphProto) -> Result<Weights, String> {
    let g = Graph::new(graph);
    // The head: Sigmoid(Mul(Tanh(Div(raw, b)), b)).
    let sigmoid = g.node(OUTPUT_GOAL, "Sigmoid")?;
    let mul = g.node(g.input(sigmoid, 0)?, "Mul")?;
    let (tanh, bound) = match (g.producers.get(g.input(mul, 0)?), g.input(mul, 1)) {
        (Some(t), Ok(b)) if t.op_type == "Tanh" => (*t, b),
        _ => return Err("the goal's Mul is not Tanh(·) · bound".to_owned()),
    };
    let div = g.node(g.input(tanh, 0)?, "Div")?;
    let mean_bound = scalar(&g, bound)?;
    if scalar(&g, g.input(div, 1)?)? != mean_bound {
        return Err("the goal's Div and Mul use different bounds".to_owned());
    }
    let mean_gemm = g.node(g.input(div, 0)?, "Gemm")?;
    let (mean, h2) = g.linear(mean_gemm)?;
    let relu2 = g.node(h2, "Relu")?;
    let (trunk1, h1) = g.linear(g.node(g.input(relu2, 0)?, "Gemm")?)?;
    let relu1 = g.node(h1, "Relu")?;
    let (trunk0, cat) = g.linear(g.node(g.input(relu1, 0)?, "Gemm")?)?;
    let concat = g.node(cat, "Concat")?;
    int_attr_is(concat, "axis", 0, 1)?;
    if concat.input.len() != 2 {
        return Err(format!(
            "the trunk's Concat has {} inputs, expected 2",
            concat.input.len()
        ));
    }
    // The embedding: Gather(table, orientation_bin) on axis 0.
    let gather = g.node(g.input(concat, 1)?, "Gather")?;
    int_attr_is(gather, "axis", 0, 0)?;
    if g.input(gather, 1)? != INPUT_ORIENTATION {
        return Err(format!("the embedding is not indexed by {INPUT_ORIENTATION}"));
    }
    let (ed, embedding) = g.floats(g.input(gather, 0)?)?;
    let &[bins, embedding_width] = ed.as_slice() else {
        return Err(format!("the embedding has shape {ed:?}"));
    };
    if bins != crate::ORIENTATION_BINS {
        return Err(format!(
            "the embedding has {bins} bins, expected {}",
            crate::ORIENTATION_BINS
        ));
    }
    // The encoder, backwards from the Reshape (a flatten: checked by the trunk's width in Network::new).
    let reshape = g.node(g.input(concat, 0)?, "Reshape")?;
    let mut at = g.input(reshape, 0)?;
    let mut convs = Vec::new();
    for pooled in [false, false, true, true, true] {
        if pooled {
            at = pool_input(&g, g.node(at, "MaxPool")?)?;
        }
        let relu = g.node(at, "Relu")?;
        let (w, input) = conv(&g, g.node(g.input(relu, 0)?, "Conv")?)?;
        convs.push(w);
        at = input;
    }
    if pool_input(&g, g.node(at, "MaxPool")?)? != INPUT_MAPS {
        return Err(format!("the first pool does not read {INPUT_MAPS}"));
    }
    convs.reverse();
    let convs: [ConvWeights; 5] = convs.try_into().map_err(|_| "five convolutions".to_owned())?;
    let logit_std = if graph.output.iter().any(|o| o.name == OUTPUT_LOGIT_STD) {
        match g.floats(OUTPUT_LOGIT_STD)? {
            (_, v) if v.len() == 2 => Some([v[0], v[1]]),
            (dims, _) => return Err(format!("{OUTPUT_LOGIT_STD} has shape {dims:?}")),
        }
    } else {
        None
    };
    Ok(Weights {
        convs,
        embedding,
        embedding_width,
        trunk: [trunk0, trunk1],
        mean,
        mean_bound,
        logit_std,
    })
}
