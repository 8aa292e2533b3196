//! Policy files built in Rust with the prost messages, for tests.
#![allow(dead_code)]

use policy_runtime::onnx_proto::*;
use prost::Message;

pub fn tensor(name: &str, dims: &[i64], data: Vec<f32>) -> TensorProto {
    TensorProto {
        dims: dims.to_vec(),
        data_type: Some(data_type::FLOAT),
        float_data: data,
        name: Some(name.into()),
        ..Default::default()
    }
}

pub fn node(op: &str, inputs: &[&str], output: &str) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        op_type: Some(op.into()),
        ..Default::default()
    }
}

pub fn value(name: &str, n: i64) -> ValueInfoProto {
    ValueInfoProto {
        name: Some(name.into()),
        r#type: Some(TypeProto {
            tensor_type: Some(TypeProtoTensor {
                elem_type: Some(1),
                shape: Some(TensorShapeProto {
                    dim: vec![
                        Dimension {
                            dim_value: Some(1),
                            dim_param: None,
                        },
                        Dimension {
                            dim_value: Some(n),
                            dim_param: None,
                        },
                    ],
                }),
            }),
        }),
    }
}

/// The G1 metadata in Isaac Lab order (BeyondMimic values).
pub fn g1_metadata(observation_names: Option<&str>) -> Vec<StringStringEntryProto> {
    let order = g1_model::ISAAC_TO_SDK;
    let j = |f: &dyn Fn(&g1_model::JointSpec) -> String| {
        order
            .iter()
            .map(|&k| f(&g1_model::JOINTS[k]))
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut props = vec![
        ("joint_names", j(&|s| s.name.to_string())),
        ("joint_stiffness", j(&|s| s.kp.to_string())),
        ("joint_damping", j(&|s| s.kd.to_string())),
        ("default_joint_pos", j(&|s| s.default_q.to_string())),
        ("action_scale", j(&|s| s.action_scale.to_string())),
    ];
    if let Some(o) = observation_names {
        props.push(("observation_names", o.to_string()));
    }
    props
        .into_iter()
        .map(|(k, v)| StringStringEntryProto {
            key: Some(k.into()),
            value: Some(v),
        })
        .collect()
}

/// A 104 → 16 → 29 ELU MLP with deterministic weights; `tweak` edits the model.
pub fn small_policy(tweak: impl FnOnce(&mut ModelProto)) -> Vec<u8> {
    let w = |n: usize, s: f32| {
        (0..n)
            .map(|i| (((i * 37) % 17) as f32 - 8.0) * s)
            .collect::<Vec<f32>>()
    };
    let graph = GraphProto {
        node: vec![
            {
                let mut g = node("Gemm", &["obs", "w0", "b0"], "h0");
                g.attribute.push(AttributeProto {
                    name: Some("transB".into()),
                    r#type: Some(2),
                    i: Some(1),
                    ..Default::default()
                });
                g
            },
            node("Elu", &["h0"], "a0"),
            {
                let mut g = node("Gemm", &["a0", "w1", "b1"], "actions");
                g.attribute.push(AttributeProto {
                    name: Some("transB".into()),
                    r#type: Some(2),
                    i: Some(1),
                    ..Default::default()
                });
                g
            },
        ],
        name: Some("policy".into()),
        initializer: vec![
            tensor("w0", &[16, 104], w(16 * 104, 0.01)),
            tensor("b0", &[16], w(16, 0.02)),
            tensor("w1", &[29, 16], w(29 * 16, 0.03)),
            tensor("b1", &[29], w(29, 0.01)),
        ],
        input: vec![value("obs", 104)],
        output: vec![value("actions", 29)],
    };
    let mut model = ModelProto {
        ir_version: Some(8),
        opset_import: vec![OperatorSetIdProto { domain: Some(String::new()), version: Some(17) }],
        producer_name: Some("test".into()),
        producer_version: None,
        graph: Some(graph),
        metadata_props: g1_metadata(Some(
            "base_ang_vel,projected_gravity,base_forward_xy,base_target_delta_xy,racket_target_pos,racket_target_vel,time_to_strike,joint_pos,joint_vel,actions",
        )),
    };
    tweak(&mut model);
    model.encode_to_vec()
}
