//! A [`Frame`] as a `foxglove.SceneUpdate` (JSON encoding): one entity per
//! robot (a cylinder for its body, an arrow for its heading, its id), the
//! links as one line list, the leader, the obstacles and the β-agents.

use crate::scene::{Frame, Status};
use flock::Scenario;
use serde_json::{json, Value};

/// Height of the drawn bodies \[m\] (the world is planar).
const HEIGHT: f64 = 0.1;

/// The colours of the view and of the scene, by status (r, g, b).
pub fn status_rgb(s: Status) -> [f64; 3] {
    match s {
        Status::Active => [0.16, 0.47, 0.71],
        Status::Lost => [0.89, 0.10, 0.11],
        Status::Rejoined => [0.20, 0.63, 0.17],
        Status::Removed => [0.6, 0.6, 0.6],
    }
}

/// A Foxglove time from seconds.
pub fn time(t: f64) -> Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn color(rgb: [f64; 3], a: f64) -> Value {
    json!({"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a})
}

fn pose(x: f64, y: f64, z: f64, theta: f64) -> Value {
    let h = theta / 2.0;
    json!({
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": h.sin(), "w": h.cos()}
    })
}

fn point(x: f64, y: f64) -> Value {
    json!({"x": x, "y": y, "z": HEIGHT})
}

/// An entity with the fields every one has.
fn entity(t: &Value, id: String, parts: Value) -> Value {
    let mut e = json!({
        "timestamp": t, "frame_id": "world", "id": id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
        "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
        "lines": [], "triangles": [], "texts": [], "models": []
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), parts.as_object()) {
        for (k, v) in p {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

fn robot(t: &Value, r: &crate::scene::RobotView, radius: f64) -> Value {
    let rgb = status_rgb(r.status);
    let status = serde_json::to_value(r.status).unwrap_or(Value::Null);
    entity(
        t,
        format!("robot/{}", r.id),
        json!({
            "metadata": [{"key": "status", "value": status}],
            "cylinders": [{
                "pose": pose(r.x, r.y, HEIGHT / 2.0, r.theta),
                "size": {"x": 2.0 * radius, "y": 2.0 * radius, "z": HEIGHT},
                "bottom_scale": 1.0, "top_scale": 1.0, "color": color(rgb, 0.9)
            }],
            "arrows": [{
                "pose": pose(r.x, r.y, HEIGHT, r.theta),
                "shaft_length": 1.2 * radius, "shaft_diameter": 0.2 * radius,
                "head_length": 0.6 * radius, "head_diameter": 0.5 * radius,
                "color": color([0.1, 0.1, 0.1], 1.0)
            }],
            "texts": [{
                "pose": pose(r.x, r.y, 2.0 * HEIGHT, 0.0), "billboard": true,
                "font_size": 12.0, "scale_invariant": true,
                "color": color([0.0, 0.0, 0.0], 1.0), "text": r.id.to_string()
            }]
        }),
    )
}

fn links(t: &Value, f: &Frame) -> Value {
    let at: std::collections::HashMap<u32, (f64, f64)> =
        f.robots.iter().map(|r| (r.id, (r.x, r.y))).collect();
    let points: Vec<Value> = f
        .links
        .iter()
        .filter_map(|[a, b]| Some((at.get(a)?, at.get(b)?)))
        .flat_map(|(a, b)| [point(a.0, a.1), point(b.0, b.1)])
        .collect();
    entity(
        t,
        "links".into(),
        json!({"lines": [{
            "type": 2, "pose": pose(0.0, 0.0, 0.0, 0.0), "thickness": 2.0,
            "scale_invariant": true, "points": points,
            "color": color([0.4, 0.4, 0.4], 0.8), "colors": [], "indices": []
        }]}),
    )
}

fn leader(t: &Value, l: [f64; 3], radius: f64) -> Value {
    entity(
        t,
        "leader".into(),
        json!({
            "spheres": [{
                "pose": pose(l[0], l[1], HEIGHT, l[2]),
                "size": {"x": 1.5 * radius, "y": 1.5 * radius, "z": 1.5 * radius},
                "color": color([1.0, 0.5, 0.0], 1.0)
            }],
            "arrows": [{
                "pose": pose(l[0], l[1], HEIGHT, l[2]),
                "shaft_length": 1.5 * radius, "shaft_diameter": 0.2 * radius,
                "head_length": 0.6 * radius, "head_diameter": 0.5 * radius,
                "color": color([1.0, 0.5, 0.0], 1.0)
            }]
        }),
    )
}

fn obstacles(t: &Value, sc: &Scenario, f: &Frame) -> Value {
    // where each obstacle is at this frame's step (moving ones move)
    let cylinders: Vec<Value> = f
        .obstacles
        .iter()
        .map(|&[x, y, r]| {
            json!({
                "pose": pose(x, y, HEIGHT / 2.0, 0.0),
                "size": {"x": 2.0 * r, "y": 2.0 * r, "z": HEIGHT},
                "bottom_scale": 1.0, "top_scale": 1.0,
                "color": color([0.3, 0.3, 0.3], 1.0)
            })
        })
        .collect();
    let r = 0.3 * sc.params.body_radius();
    let spheres: Vec<Value> = f
        .betas
        .iter()
        .map(|b| {
            json!({
                "pose": pose(b[0], b[1], HEIGHT, 0.0),
                "size": {"x": r, "y": r, "z": r},
                "color": color([0.58, 0.40, 0.74], 1.0)
            })
        })
        .collect();
    entity(
        t,
        "obstacles".into(),
        json!({"cylinders": cylinders, "spheres": spheres}),
    )
}

/// The scene of one frame.
pub fn scene_update(sc: &Scenario, f: &Frame) -> Value {
    let t = time(f.t);
    let radius = sc.params.body_radius();
    let mut entities: Vec<Value> = f.robots.iter().map(|r| robot(&t, r, radius)).collect();
    entities.push(links(&t, f));
    if let Some(l) = f.leader {
        entities.push(leader(&t, l, radius));
    }
    entities.push(obstacles(&t, sc, f));
    // a removed robot's entity goes away
    let deletions: Vec<Value> = sc
        .ids
        .iter()
        .filter(|id| !f.robots.iter().any(|r| r.id == **id))
        .map(|id| json!({"timestamp": t, "type": 0, "id": format!("robot/{id}")}))
        .collect();
    json!({"deletions": deletions, "entities": entities})
}
