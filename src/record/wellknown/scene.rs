//! The rig as a 3D scene for Foxglove's 3D panel: the carts as boxes on a rail, the barrier
//! `x_max` as a red plane and the set point `x_d` as a green marker at cart 1, and, on a
//! simulated rig, the table's acceleration as an arrow under the carts (its length 5 mm per
//! m/s², pointing the way the table accelerates) and the estimate as a ghost box beside the
//! true cart. One `foxglove.SceneUpdate` and one `foxglove.FrameTransforms` at the first tick of
//! every 1/[`SCENE_RATE_HZ`] s of session time, built from that tick's record.
//!
//! Frames: `rail` is the fixed frame (x along the rail \[m\], cart 1 at rest at x = 0, cart i
//! at rest [`CART_SPACING_M`] further per cart); `cart1`, `cart2`, … ride on it at the carts'
//! positions (true on a simulator, estimated otherwise), each cart's box frame-locked to its
//! frame. Cart 1's position `x1` is its frame's origin, the point the barrier is on: the cart
//! crosses when that origin passes the plane (spec §4: `h = x_max − x1`).

use foxglove::Encode;
use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, Pose, Quaternion, SceneEntity, SceneUpdate,
    TextPrimitive, Timestamp, Vector3,
};

use super::SCENE_RATE_HZ;
use crate::vocab::{SafetyState, TickRecord};

/// Rest positions of neighbouring carts on the rail \[m\] (the ECP-210's carts are about
/// this far apart; their springs are not drawn).
pub const CART_SPACING_M: f64 = 0.12;
/// A cart's box: along the rail, across, up \[m\].
const CART_SIZE_M: (f64, f64, f64) = (0.04, 0.03, 0.025);
/// The rail drawn this far either side of the carts' rest positions \[m\].
const RAIL_MARGIN_M: f64 = 0.06;
/// The table arrow's length per m/s² of table acceleration \[m\].
const ARROW_M_PER_M_S2: f64 = 0.005;

/// The scene's messages, one pair per slot of session time, encoded (protobuf) into buffers
/// kept from one to the next.
#[derive(Debug, Default)]
pub struct SceneFrames {
    /// The last tick seen and its slot.
    last: Option<(u64, i64)>,
    scene: Vec<u8>,
    transforms: Vec<u8>,
}

impl SceneFrames {
    /// No tick seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The encoded `SceneUpdate` and `FrameTransforms` of `r` at `log_time_ns` when `r` is the
    /// first tick of a slot of 1/[`SCENE_RATE_HZ`] s of session time; `None` for the others.
    /// The recorder sees every tick and the live view only those offered while someone
    /// watches: after a gap in the ticks (or at the first one seen) a tick opens a slot only
    /// when it lies on the slot's start, so both give the same ticks, and the same bytes.
    pub fn on_tick(&mut self, r: &TickRecord, log_time_ns: u64) -> Option<(&[u8], &[u8])> {
        // In whole nanoseconds: `t_s · rate` in floating point puts 0.06 s in slot 2 of 20 ms.
        let period_ns = (1e9 / SCENE_RATE_HZ).round() as i64;
        let t_ns = (r.t_s * 1e9).round() as i64;
        let slot = t_ns.div_euclid(period_ns);
        let opens = match self.last {
            Some((tick, last_slot)) if tick.checked_add(1) == Some(r.tick) => slot != last_slot,
            _ => t_ns.rem_euclid(period_ns) == 0,
        };
        self.last = Some((r.tick, slot));
        if !opens {
            return None;
        }
        let (scene, transforms) = scene_of(r, log_time_ns);
        self.scene.clear();
        self.transforms.clear();
        // Encoding into a Vec cannot run out of room: prost's only error.
        scene.encode(&mut self.scene).ok()?;
        transforms.encode(&mut self.transforms).ok()?;
        Some((&self.scene, &self.transforms))
    }
}

/// The schema record of [`crate::record::wellknown::SCENE_TOPIC`]: name, encoding and the
/// SDK's protobuf descriptor set.
pub fn scene_schema() -> Option<foxglove::Schema> {
    SceneUpdate::get_schema()
}

/// The schema record of [`crate::record::wellknown::TRANSFORMS_TOPIC`].
pub fn transforms_schema() -> Option<foxglove::Schema> {
    FrameTransforms::get_schema()
}

/// The message encoding of both (`protobuf`).
pub fn message_encoding() -> String {
    SceneUpdate::get_message_encoding()
}

/// Where the carts are drawn: the simulator's true positions when the tick has them, else the
/// estimate; with the estimate too when it is not what is drawn.
struct Placement {
    x_m: Vec<f64>,
    estimate_m: Option<f64>,
    table_accel_m_s2: Option<f64>,
}

fn placement(r: &TickRecord) -> Placement {
    match r.truth.filter(|t| t.carts > 0) {
        Some(t) => Placement {
            x_m: t.x_m[..usize::from(t.carts)].to_vec(),
            estimate_m: (r.channels > 0).then_some(r.x_m[0]),
            table_accel_m_s2: Some(t.table_accel_m_s2),
        },
        None => Placement {
            x_m: r.x_m[..usize::from(r.channels).min(r.x_m.len())].to_vec(),
            estimate_m: None,
            table_accel_m_s2: None,
        },
    }
}

/// The scene and the frames of one tick (public for tests and tools that draw it).
pub fn scene_of(r: &TickRecord, log_time_ns: u64) -> (SceneUpdate, FrameTransforms) {
    let stamp = Timestamp::new(
        u32::try_from(log_time_ns / 1_000_000_000).unwrap_or(u32::MAX),
        (log_time_ns % 1_000_000_000) as u32,
    );
    let at = placement(r);
    let carts = at.x_m.len().max(1);
    let transforms = at
        .x_m
        .iter()
        .enumerate()
        .map(|(i, x)| FrameTransform {
            timestamp: Some(stamp),
            parent_frame_id: "rail".into(),
            child_frame_id: format!("cart{}", i + 1),
            translation: Some(v3(rest_m(i) + x, 0.0, 0.0)),
            rotation: Some(identity()),
        })
        .collect();
    let mut entities = vec![rail(stamp, carts), barrier(stamp, r.x_max_m), set_point(stamp, r.x_d_m)];
    let armed = r.safety == SafetyState::Armed;
    entities.extend((0..at.x_m.len()).map(|i| cart(stamp, i, armed, at.x_m[i])));
    if let Some(x) = at.estimate_m {
        entities.push(estimate(stamp, x));
    }
    if let Some(a) = at.table_accel_m_s2 {
        entities.push(table_arrow(stamp, carts, a));
    }
    (SceneUpdate { deletions: Vec::new(), entities }, FrameTransforms { transforms })
}

fn rest_m(cart: usize) -> f64 {
    cart as f64 * CART_SPACING_M
}

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn identity() -> Quaternion {
    Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
}

fn pose(x: f64, y: f64, z: f64) -> Option<Pose> {
    Some(Pose { position: Some(v3(x, y, z)), orientation: Some(identity()) })
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// An entity of `frame` named `id`, kept until the next update replaces it (lifetime 0).
fn entity(stamp: Timestamp, frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp),
        frame_id: frame.into(),
        id: id.into(),
        frame_locked: frame != "rail",
        ..SceneEntity::default()
    }
}

fn cube(x: f64, y: f64, z: f64, size: (f64, f64, f64), color: Option<Color>) -> CubePrimitive {
    CubePrimitive { pose: pose(x, y, z), size: Some(v3(size.0, size.1, size.2)), color }
}

fn label(x: f64, y: f64, z: f64, text: String) -> TextPrimitive {
    TextPrimitive {
        pose: pose(x, y, z),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: rgba(1.0, 1.0, 1.0, 1.0),
        text,
    }
}

fn rail(stamp: Timestamp, carts: usize) -> SceneEntity {
    let from = -RAIL_MARGIN_M;
    let to = rest_m(carts - 1) + RAIL_MARGIN_M;
    let mut e = entity(stamp, "rail", "rail");
    e.cubes.push(cube(
        (from + to) / 2.0,
        0.0,
        -CART_SIZE_M.2 / 2.0 - 0.002,
        (to - from, 0.01, 0.004),
        rgba(0.5, 0.5, 0.5, 1.0),
    ));
    e
}

fn barrier(stamp: Timestamp, x_max_m: f64) -> SceneEntity {
    let mut e = entity(stamp, "rail", "x_max");
    e.cubes.push(cube(x_max_m, 0.0, 0.0, (0.001, 0.06, 0.05), rgba(0.9, 0.1, 0.1, 0.45)));
    e.texts.push(label(x_max_m, 0.0, 0.035, format!("x_max {:.1} mm", x_max_m * 1e3)));
    e
}

fn set_point(stamp: Timestamp, x_d_m: f64) -> SceneEntity {
    let mut e = entity(stamp, "rail", "x_d");
    e.cubes.push(cube(x_d_m, -0.025, 0.0, (0.002, 0.004, 0.03), rgba(0.1, 0.8, 0.2, 0.9)));
    e
}

fn cart(stamp: Timestamp, i: usize, armed: bool, x_m: f64) -> SceneEntity {
    let frame = format!("cart{}", i + 1);
    let mut e = entity(stamp, &frame, &frame);
    let color = if i > 0 {
        rgba(0.6, 0.6, 0.7, 1.0)
    } else if armed {
        rgba(0.2, 0.45, 0.95, 1.0)
    } else {
        rgba(0.45, 0.5, 0.6, 1.0)
    };
    e.cubes.push(cube(0.0, 0.0, 0.0, CART_SIZE_M, color));
    if i == 0 {
        e.texts.push(label(0.0, 0.0, 0.03, format!("x1 {:.2} mm", x_m * 1e3)));
    }
    e
}

fn estimate(stamp: Timestamp, x_m: f64) -> SceneEntity {
    let mut e = entity(stamp, "rail", "cart1_estimate");
    e.cubes.push(cube(x_m, 0.0, CART_SIZE_M.2, (CART_SIZE_M.0, CART_SIZE_M.1, 0.004), rgba(1.0, 1.0, 1.0, 0.35)));
    e
}

fn table_arrow(stamp: Timestamp, carts: usize, accel_m_s2: f64) -> SceneEntity {
    let mut e = entity(stamp, "rail", "table");
    let length = (accel_m_s2.abs() * ARROW_M_PER_M_S2).max(1e-4);
    let x0 = rest_m(carts - 1) / 2.0;
    // The arrow points along +x; turned half a revolution about z it points along −x.
    let orientation = if accel_m_s2 < 0.0 { Quaternion { x: 0.0, y: 0.0, z: 1.0, w: 0.0 } } else { identity() };
    e.arrows.push(ArrowPrimitive {
        pose: Some(Pose { position: Some(v3(x0, 0.0, -0.02)), orientation: Some(orientation) }),
        shaft_length: length * 0.8,
        shaft_diameter: 0.002,
        head_length: length * 0.2,
        head_diameter: 0.005,
        color: rgba(0.95, 0.7, 0.1, 1.0),
    });
    e.texts.push(label(x0, 0.0, -0.035, format!("table {accel_m_s2:+.2} m/s²")));
    e
}
