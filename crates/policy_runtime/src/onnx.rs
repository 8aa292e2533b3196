//! Importing an Isaac Lab / rsl_rl policy from ONNX into a plain list of
//! stages (dense layers, element-wise constants, activations).
//!
//! Accepted graphs are chains from the single input `[1, N]` (or `[batch, N]`)
//! to the single output: `Gemm`, or `MatMul` + `Add`; `Elu`, `Relu`, `Tanh`,
//! `LeakyRelu`; `Add`/`Sub`/`Mul`/`Div` by a constant (the folded empirical
//! normaliser); `Identity`, `Flatten`, `Reshape` to the same row (no-ops);
//! `Constant` feeding any of these. Opsets 11–21 (the operators above did not
//! change meaning in that range). Any other operator is rejected by name.

use crate::onnx_proto::{data_type, AttributeProto, ModelProto, NodeProto, TensorProto};
use crate::PolicyError;
use prost::Message;
use std::collections::HashMap;

/// Element-wise activation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Activation {
    /// `x` for x > 0, `alpha (e^x - 1)` otherwise.
    Elu(f32),
    Relu,
    Tanh,
    /// `x` for x ≥ 0, `alpha x` otherwise.
    LeakyRelu(f32),
}

/// Element-wise arithmetic with a constant (vector or scalar).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementOp {
    Add,
    /// `x - c`, or `c - x` when the constant comes first.
    Sub {
        constant_first: bool,
    },
    Mul,
    /// `x / c`, or `c / x` when the constant comes first.
    Div {
        constant_first: bool,
    },
}

/// One stage of the imported chain.
#[derive(Debug, Clone, PartialEq)]
pub enum Stage {
    /// `y = W x + b`, `W` row-major `outputs × inputs`.
    Dense {
        inputs: usize,
        outputs: usize,
        weights: Vec<f32>,
        bias: Vec<f32>,
    },
    /// `y = x op c` (c of length 1 or the current width).
    Element {
        op: ElementOp,
        constant: Vec<f32>,
    },
    Activation(Activation),
}

/// A policy graph as imported from ONNX.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyGraph {
    pub input_name: String,
    pub output_name: String,
    pub input_dim: usize,
    pub output_dim: usize,
    pub opset: i64,
    pub producer: String,
    pub stages: Vec<Stage>,
    /// `metadata_props` in file order.
    pub metadata: Vec<(String, String)>,
}

impl PolicyGraph {
    /// A deterministic random ELU MLP with the given layer sizes (e.g. HITTER's
    /// `[104, 512, 256, 128, 29]`), for benchmarks and tests; weights are
    /// uniform in ±0.1 from a xorshift generator seeded with `seed`.
    pub fn random_mlp(sizes: &[usize], seed: u64) -> Self {
        let mut state = seed | 1;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.2
        };
        let mut stages = vec![];
        for (k, w) in sizes.windows(2).enumerate() {
            let (inputs, outputs) = (w[0], w[1]);
            let weights = (0..inputs * outputs).map(|_| rnd()).collect();
            let bias = (0..outputs).map(|_| rnd()).collect();
            stages.push(Stage::Dense {
                inputs,
                outputs,
                weights,
                bias,
            });
            if k + 2 < sizes.len() {
                stages.push(Stage::Activation(Activation::Elu(1.0)));
            }
        }
        Self {
            input_name: "obs".into(),
            output_name: "actions".into(),
            input_dim: sizes[0],
            output_dim: *sizes.last().unwrap_or(&0),
            opset: 17,
            producer: "random_mlp".into(),
            stages,
            metadata: vec![],
        }
    }
}

fn err(msg: impl Into<String>) -> PolicyError {
    PolicyError::Model(msg.into())
}

/// A float tensor's values; a NaN or infinite value is refused (a NaN
/// weight would come out of Relu/Elu as 0 here where onnxruntime gives NaN:
/// finite but wrong actions, the dangerous kind of wrong for a controller).
fn tensor_f32(t: &TensorProto) -> Result<Vec<f32>, PolicyError> {
    let values = tensor_f32_values(t)?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let name = t.name.as_deref().unwrap_or("?");
        return Err(err(format!(
            "tensor `{name}`: value {i} is {}, weights must be finite",
            values[i]
        )));
    }
    Ok(values)
}

fn tensor_f32_values(t: &TensorProto) -> Result<Vec<f32>, PolicyError> {
    let name = t.name.as_deref().unwrap_or("?");
    if t.data_location == Some(1) {
        return Err(err(format!("tensor `{name}` uses external data, which is not supported: save the model with all tensors inside")));
    }
    match t.data_type.unwrap_or(0) {
        data_type::FLOAT if !t.float_data.is_empty() => Ok(t.float_data.clone()),
        data_type::FLOAT => {
            let raw = t.raw_data.as_deref().unwrap_or(&[]);
            if !raw.len().is_multiple_of(4) {
                return Err(err(format!(
                    "tensor `{name}`: raw data of {} bytes is not a whole number of f32",
                    raw.len()
                )));
            }
            Ok(raw
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect())
        }
        data_type::DOUBLE if !t.double_data.is_empty() => {
            Ok(t.double_data.iter().map(|&x| x as f32).collect())
        }
        data_type::DOUBLE => {
            let raw = t.raw_data.as_deref().unwrap_or(&[]);
            Ok(raw
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32)
                .collect())
        }
        other => Err(err(format!(
            "tensor `{name}` has data type {other}; only float tensors are supported as weights"
        ))),
    }
}

fn tensor_i64(t: &TensorProto) -> Result<Vec<i64>, PolicyError> {
    match t.data_type.unwrap_or(0) {
        data_type::INT64 if !t.int64_data.is_empty() => Ok(t.int64_data.clone()),
        data_type::INT64 => Ok(t
            .raw_data
            .as_deref()
            .unwrap_or(&[])
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")))
            .collect()),
        data_type::INT32 => Ok(t.int32_data.iter().map(|&x| x as i64).collect()),
        other => Err(err(format!(
            "shape tensor has data type {other}, expected int64"
        ))),
    }
}

fn attr<'a>(node: &'a NodeProto, name: &str) -> Option<&'a AttributeProto> {
    node.attribute
        .iter()
        .find(|a| a.name.as_deref() == Some(name))
}

fn attr_f(node: &NodeProto, name: &str, default: f32) -> f32 {
    attr(node, name).and_then(|a| a.f).unwrap_or(default)
}

fn attr_i(node: &NodeProto, name: &str, default: i64) -> i64 {
    attr(node, name).and_then(|a| a.i).unwrap_or(default)
}

/// Decodes and imports an ONNX policy file's bytes.
pub fn import(bytes: &[u8]) -> Result<PolicyGraph, PolicyError> {
    let model = ModelProto::decode(bytes)
        .map_err(|e| err(format!("not an ONNX model (protobuf decode failed: {e})")))?;
    let opset = model
        .opset_import
        .iter()
        .filter(|o| {
            o.domain.as_deref().unwrap_or("").is_empty() || o.domain.as_deref() == Some("ai.onnx")
        })
        .filter_map(|o| o.version)
        .max()
        .ok_or_else(|| err("the model imports no ai.onnx opset"))?;
    if !(11..=21).contains(&opset) {
        return Err(err(format!("opset {opset} is not supported (11 to 21)")));
    }
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| err("the model has no graph"))?;
    let mut consts: HashMap<&str, &TensorProto> = graph
        .initializer
        .iter()
        .filter_map(|t| Some((t.name.as_deref()?, t)))
        .collect();
    let inputs: Vec<_> = graph
        .input
        .iter()
        .filter(|i| !consts.contains_key(i.name.as_deref().unwrap_or("")))
        .collect();
    if inputs.len() != 1 || graph.output.len() != 1 {
        return Err(err(format!(
            "expected one input and one output, found {} and {}",
            inputs.len(),
            graph.output.len()
        )));
    }
    let input_name = inputs[0].name.clone().unwrap_or_default();
    let output_name = graph.output[0].name.clone().unwrap_or_default();
    let dims: Vec<Option<i64>> = inputs[0]
        .r#type
        .as_ref()
        .and_then(|t| t.tensor_type.as_ref())
        .and_then(|t| t.shape.as_ref())
        .map(|s| s.dim.iter().map(|d| d.dim_value).collect())
        .unwrap_or_default();
    let input_dim = match dims.as_slice() {
        [_, Some(n)] | [Some(n)] if *n > 0 => *n as usize,
        _ => {
            return Err(err(format!(
                "input `{input_name}` must have shape [1, N] with N known, found {dims:?}"
            )))
        }
    };

    let mut current = input_name.clone();
    let mut width = input_dim;
    let mut stages: Vec<Stage> = Vec::new();
    for node in &graph.node {
        let op = node.op_type.as_deref().unwrap_or("");
        let domain = node.domain.as_deref().unwrap_or("");
        if !(domain.is_empty() || domain == "ai.onnx") {
            return Err(err(format!(
                "operator `{domain}.{op}` is not supported (custom domain)"
            )));
        }
        let label = node
            .name
            .clone()
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| op.to_string());
        if op == "Constant" {
            let t = attr(node, "value")
                .and_then(|a| a.t.as_ref())
                .ok_or_else(|| err(format!("Constant `{label}` has no tensor value")))?;
            let out = node
                .output
                .first()
                .ok_or_else(|| err("Constant without output"))?;
            consts.insert(out.as_str(), t);
            continue;
        }
        let ins: Vec<&str> = node.input.iter().map(String::as_str).collect();
        let data = ins.iter().position(|i| *i == current).ok_or_else(|| {
            err(format!("node `{label}` ({op}) does not consume the running tensor `{current}`: only chain graphs are supported"))
        })?;
        let constant = |k: usize| -> Result<&TensorProto, PolicyError> {
            let name = ins
                .get(k)
                .ok_or_else(|| err(format!("node `{label}` ({op}) lacks input {k}")))?;
            consts.get(name).copied().ok_or_else(|| {
                err(format!(
                    "node `{label}` ({op}): input `{name}` is not a constant"
                ))
            })
        };
        match op {
            "Gemm" => {
                if data != 0 || attr_i(node, "transA", 0) != 0 {
                    return Err(err(format!("Gemm `{label}`: only A = activations with transA = 0 is supported")));
                }
                let w = constant(1)?;
                let (alpha, beta) = (attr_f(node, "alpha", 1.0), attr_f(node, "beta", 1.0));
                let trans_b = attr_i(node, "transB", 0) != 0;
                let (inputs_n, outputs_n, mut weights) = dense_weights(w, trans_b, width, &label)?;
                if alpha != 1.0 {
                    weights.iter_mut().for_each(|x| *x *= alpha);
                }
                let mut bias = match ins.get(2) {
                    Some(_) => broadcast(tensor_f32(constant(2)?)?, outputs_n, &label)?,
                    None => vec![0.0; outputs_n],
                };
                if beta != 1.0 {
                    bias.iter_mut().for_each(|x| *x *= beta);
                }
                stages.push(Stage::Dense { inputs: inputs_n, outputs: outputs_n, weights, bias });
                width = outputs_n;
            }
            "MatMul" => {
                if data != 0 {
                    return Err(err(format!("MatMul `{label}`: the activations must be the first input")));
                }
                let (inputs_n, outputs_n, weights) = dense_weights(constant(1)?, false, width, &label)?;
                stages.push(Stage::Dense { inputs: inputs_n, outputs: outputs_n, weights, bias: vec![0.0; outputs_n] });
                width = outputs_n;
            }
            "Add" | "Sub" | "Mul" | "Div" => {
                let c = broadcast(tensor_f32(constant(1 - data)?)?, width, &label)?;
                let first = data == 1;
                let element = match op {
                    "Add" => ElementOp::Add,
                    "Sub" => ElementOp::Sub { constant_first: first },
                    "Mul" => ElementOp::Mul,
                    _ => ElementOp::Div { constant_first: first },
                };
                // MatMul + Add is a dense layer with a bias.
                if let (ElementOp::Add, Some(Stage::Dense { bias, .. })) = (element, stages.last_mut()) {
                    if bias.iter().all(|b| *b == 0.0) && c.len() == bias.len() {
                        *bias = c;
                        current = node.output.first().cloned().unwrap_or_default();
                        continue;
                    }
                }
                stages.push(Stage::Element { op: element, constant: c });
            }
            "Elu" => stages.push(Stage::Activation(Activation::Elu(attr_f(node, "alpha", 1.0)))),
            "Relu" => stages.push(Stage::Activation(Activation::Relu)),
            "Tanh" => stages.push(Stage::Activation(Activation::Tanh)),
            "LeakyRelu" => stages.push(Stage::Activation(Activation::LeakyRelu(attr_f(node, "alpha", 0.01)))),
            "Identity" | "Flatten" => {}
            "Reshape" => {
                let shape = tensor_i64(constant(1)?)?;
                let known: i64 = shape.iter().filter(|&&d| d > 0).product();
                let keeps_row = shape.iter().all(|&d| d == -1 || d == 1 || d == width as i64) && (known == width as i64 || shape.contains(&-1));
                if !keeps_row {
                    return Err(err(format!("Reshape `{label}` to {shape:?} changes the row of width {width}")));
                }
            }
            other => return Err(err(format!("operator `{other}` (node `{label}`) is not supported; supported: Gemm, MatMul, Add, Sub, Mul, Div, Elu, Relu, Tanh, LeakyRelu, Identity, Flatten, Reshape, Constant"))),
        }
        current = node.output.first().cloned().unwrap_or_default();
    }
    if current != output_name {
        return Err(err(format!(
            "the chain ends at `{current}`, not at the graph output `{output_name}`"
        )));
    }
    if !stages.iter().any(|s| matches!(s, Stage::Dense { .. })) {
        return Err(err("the graph has no dense layer"));
    }
    let metadata = model
        .metadata_props
        .iter()
        .map(|p| {
            (
                p.key.clone().unwrap_or_default(),
                p.value.clone().unwrap_or_default(),
            )
        })
        .collect();
    Ok(PolicyGraph {
        input_name,
        output_name,
        input_dim,
        output_dim: width,
        opset,
        producer: format!(
            "{} {}",
            model.producer_name.as_deref().unwrap_or("?"),
            model.producer_version.as_deref().unwrap_or("")
        )
        .trim()
        .to_string(),
        stages,
        metadata,
    })
}

/// Weights of a dense layer as row-major `outputs × inputs`.
fn dense_weights(
    t: &TensorProto,
    trans_b: bool,
    width: usize,
    label: &str,
) -> Result<(usize, usize, Vec<f32>), PolicyError> {
    let data = tensor_f32(t)?;
    let [a, b] = t.dims.as_slice() else {
        return Err(err(format!(
            "`{label}`: weight tensor must be 2-D, found dims {:?}",
            t.dims
        )));
    };
    // Declared dims are untrusted: negative, or a product past usize, is refused
    // before it sizes anything.
    let dim = |d: i64| usize::try_from(d).ok().filter(|&d| d > 0);
    let (Some(a), Some(b)) = (dim(*a), dim(*b)) else {
        return Err(err(format!(
            "`{label}`: weight tensor dims {:?} must be positive",
            t.dims
        )));
    };
    if a.checked_mul(b) != Some(data.len()) {
        return Err(err(format!(
            "`{label}`: weight tensor has {} values for dims [{a}, {b}]",
            data.len()
        )));
    }
    // transB = 1: B is [outputs, inputs] (PyTorch's Linear layout); else [inputs, outputs].
    let (inputs, outputs) = if trans_b { (b, a) } else { (a, b) };
    if inputs != width {
        return Err(err(format!(
            "`{label}`: layer expects {inputs} inputs but receives {width}"
        )));
    }
    let weights = if trans_b {
        data
    } else {
        let mut w = vec![0.0f32; inputs * outputs];
        for i in 0..inputs {
            for o in 0..outputs {
                w[o * inputs + i] = data[i * outputs + o];
            }
        }
        w
    };
    Ok((inputs, outputs, weights))
}

fn broadcast(c: Vec<f32>, width: usize, label: &str) -> Result<Vec<f32>, PolicyError> {
    match c.len() {
        1 => Ok(c),
        n if n == width => Ok(c),
        n => Err(err(format!(
            "`{label}`: constant of {n} values does not match the width {width}"
        ))),
    }
}
