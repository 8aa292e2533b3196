//! Foxglove's well-known 3-D message types as JSON, so Foxglove and Lichtblick
//! draw the table, net, ball, predicted path and racket target in 3-D.
//!
//! Channels: `/scene` (`foxglove.SceneUpdate`) and `/tf`
//! (`foxglove.FrameTransforms`), JSON-encoded with a JSON Schema of the fields
//! written (a subset of Foxglove's published schemas, same names and shapes).

use serde_json::{json, Value};

/// Scene topic.
pub const SCENE_TOPIC: &str = "/scene";
/// Transform topic.
pub const TF_TOPIC: &str = "/tf";
/// Racket target topic (`foxglove.PoseInFrame`).
pub const RACKET_TOPIC: &str = "/racket_target";
/// The fixed frame everything is drawn in: the table frame.
pub const FRAME: &str = "table";

fn time(t: f64) -> Value {
    let t = t.max(0.0);
    let sec = t.floor();
    json!({"sec": sec as u64, "nsec": ((t - sec) * 1e9).round().min(999_999_999.0) as u32})
}

fn vec3(v: [f64; 3]) -> Value {
    json!({"x": v[0], "y": v[1], "z": v[2]})
}

fn pose(p: [f64; 3], q_wxyz: [f64; 4]) -> Value {
    json!({"position": vec3(p), "orientation": {"x": q_wxyz[1], "y": q_wxyz[2], "z": q_wxyz[3], "w": q_wxyz[0]}})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn entity(t: f64, id: &str, lifetime: f64) -> Value {
    json!({
        "timestamp": time(t), "frame_id": FRAME, "id": id, "lifetime": time(lifetime),
        "frame_locked": false, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": []
    })
}

/// The static scene: table top, net, floor (lifetime 0: kept until replaced).
pub fn static_scene(t: f64, length: f64, width: f64, height: f64, net_height: f64) -> Value {
    let mut table = entity(t, "table", 0.0);
    table["cubes"] = json!([
        {"pose": pose([0.0, 0.0, -0.015], [1.0, 0.0, 0.0, 0.0]), "size": vec3([length, width, 0.03]), "color": color(0.05, 0.25, 0.55, 1.0)},
        {"pose": pose([0.0, 0.0, 0.5 * net_height], [1.0, 0.0, 0.0, 0.0]), "size": vec3([0.004, width + 0.305, net_height]), "color": color(0.9, 0.9, 0.9, 0.6)},
        {"pose": pose([0.0, 0.0, -height - 0.005], [1.0, 0.0, 0.0, 0.0]), "size": vec3([8.0, 6.0, 0.01]), "color": color(0.3, 0.3, 0.3, 1.0)}
    ]);
    json!({"deletions": [], "entities": [table]})
}

/// The ball at `p` and, when planned, the predicted path and the racket target.
pub fn dynamic_scene(
    t: f64,
    ball: Option<[f64; 3]>,
    path: &[[f64; 3]],
    racket: Option<([f64; 3], [f64; 4])>,
) -> Value {
    let mut entities = vec![];
    if let Some(p) = ball {
        let mut e = entity(t, "ball", 0.1);
        e["spheres"] = json!([{"pose": pose(p, [1.0, 0.0, 0.0, 0.0]), "size": vec3([0.04, 0.04, 0.04]), "color": color(1.0, 0.55, 0.0, 1.0)}]);
        entities.push(e);
    }
    let mut plan = entity(t, "plan", 0.5);
    if path.len() >= 2 {
        let points: Vec<Value> = path.iter().map(|p| vec3(*p)).collect();
        plan["lines"] = json!([{
            "type": 0, "pose": pose([0.0; 3], [1.0, 0.0, 0.0, 0.0]), "thickness": 0.006,
            "scale_invariant": false, "points": points, "color": color(1.0, 0.9, 0.2, 0.9),
            "colors": [], "indices": []
        }]);
    }
    if let Some((p, q)) = racket {
        // A 15 cm disc: foxglove cylinders run along their local z, which is the face normal.
        plan["cylinders"] = json!([{"pose": pose(p, q), "size": vec3([0.15, 0.15, 0.01]), "bottom_scale": 1.0, "top_scale": 1.0, "color": color(0.85, 0.1, 0.1, 0.8)}]);
    }
    entities.push(plan);
    json!({"deletions": [], "entities": entities})
}

/// One shape of the robot drawing, posed in the table frame (quaternion w x y z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// A box of full size `size`.
    Cube {
        p: [f64; 3],
        q: [f64; 4],
        size: [f64; 3],
    },
    /// A cylinder along its local z.
    Cylinder {
        p: [f64; 3],
        q: [f64; 4],
        radius: f64,
        length: f64,
    },
    /// A sphere.
    Sphere { p: [f64; 3], radius: f64 },
}

/// The robot drawn as its collision primitives (entity `robot`, replaced each frame).
pub fn robot_scene(t: f64, shapes: &[Primitive]) -> Value {
    let grey = color(0.75, 0.75, 0.78, 0.9);
    let mut cubes = vec![];
    let mut cylinders = vec![];
    let mut spheres = vec![];
    for s in shapes {
        match *s {
            Primitive::Cube { p, q, size } => {
                cubes.push(json!({"pose": pose(p, q), "size": vec3(size), "color": grey}))
            }
            Primitive::Cylinder {
                p,
                q,
                radius,
                length,
            } => cylinders.push(json!({
                "pose": pose(p, q), "size": vec3([2.0 * radius, 2.0 * radius, length]),
                "bottom_scale": 1.0, "top_scale": 1.0, "color": grey
            })),
            Primitive::Sphere { p, radius } => spheres.push(json!({
                "pose": pose(p, [1.0, 0.0, 0.0, 0.0]), "size": vec3([2.0 * radius; 3]), "color": grey
            })),
        }
    }
    let mut robot = entity(t, "robot", 0.5);
    robot["cubes"] = json!(cubes);
    robot["cylinders"] = json!(cylinders);
    robot["spheres"] = json!(spheres);
    json!({"deletions": [], "entities": [robot]})
}

/// The robot base frame `base` in the table frame.
pub fn base_transform(t: f64, p: [f64; 3], q_wxyz: [f64; 4]) -> Value {
    json!({"transforms": [{
        "timestamp": time(t), "parent_frame_id": FRAME, "child_frame_id": "base",
        "translation": vec3(p),
        "rotation": {"x": q_wxyz[1], "y": q_wxyz[2], "z": q_wxyz[3], "w": q_wxyz[0]}
    }]})
}

/// The planned racket pose at the strike (`foxglove.PoseInFrame`).
pub fn racket_pose(t: f64, p: [f64; 3], q_wxyz: [f64; 4]) -> Value {
    json!({"timestamp": time(t), "frame_id": FRAME, "pose": pose(p, q_wxyz)})
}

const VEC3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]}"#;
const QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}"#;
const TIME: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]}"#;
const COLOR: &str = r#"{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}},"required":["r","g","b","a"]}"#;

/// JSON Schema of `foxglove.SceneUpdate` (the fields written here).
pub fn scene_update_schema() -> String {
    let pose = format!(
        r#"{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}},"required":["position","orientation"]}}"#
    );
    let primitive = format!(
        r#"{{"type":"object","properties":{{"pose":{pose},"size":{VEC3},"color":{COLOR}}},"required":["pose","size","color"]}}"#
    );
    let line = format!(
        r#"{{"type":"object","properties":{{"type":{{"type":"integer","minimum":0,"maximum":2}},"pose":{pose},"thickness":{{"type":"number"}},"scale_invariant":{{"type":"boolean"}},"points":{{"type":"array","items":{VEC3}}},"color":{COLOR},"colors":{{"type":"array","items":{COLOR}}},"indices":{{"type":"array","items":{{"type":"integer"}}}}}},"required":["type","pose","thickness","points","color"]}}"#
    );
    let list = |items: &str| format!(r#"{{"type":"array","items":{items}}}"#);
    let any = r#"{"type":"array"}"#;
    let entity = format!(
        r#"{{"type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"id":{{"type":"string"}},"lifetime":{TIME},"frame_locked":{{"type":"boolean"}},"metadata":{any},"arrows":{any},"cubes":{cubes},"spheres":{spheres},"cylinders":{cyl},"lines":{lines},"triangles":{any},"texts":{any},"models":{any}}},"required":["timestamp","frame_id","id","lifetime"]}}"#,
        cubes = list(&primitive),
        spheres = list(&primitive),
        cyl = list(&primitive),
        lines = list(&line)
    );
    format!(
        r#"{{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.SceneUpdate","type":"object","properties":{{"deletions":{{"type":"array"}},"entities":{{"type":"array","items":{entity}}}}},"required":["deletions","entities"]}}"#
    )
}

/// JSON Schema of `foxglove.PoseInFrame`.
pub fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}},"required":["position","orientation"]}}}},"required":["timestamp","frame_id","pose"]}}"#
    )
}

/// JSON Schema of `foxglove.FrameTransforms` (the fields written here).
pub fn frame_transforms_schema() -> String {
    format!(
        r#"{{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.FrameTransforms","type":"object","properties":{{"transforms":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VEC3},"rotation":{QUAT}}},"required":["timestamp","parent_frame_id","child_frame_id","translation","rotation"]}}}}}},"required":["transforms"]}}"#
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json_and_times_split() {
        let _: Value = serde_json::from_str(&scene_update_schema()).unwrap();
        let _: Value = serde_json::from_str(&frame_transforms_schema()).unwrap();
        let _: Value = serde_json::from_str(&pose_in_frame_schema()).unwrap();
        assert_eq!(time(1.25), json!({"sec": 1, "nsec": 250_000_000}));
        let s = dynamic_scene(
            1.0,
            Some([0.0, 0.0, 0.3]),
            &[[0.0; 3], [1.0, 0.0, 0.0]],
            Some(([0.0; 3], [1.0, 0.0, 0.0, 0.0])),
        );
        assert_eq!(s["entities"].as_array().unwrap().len(), 2);
    }
}
