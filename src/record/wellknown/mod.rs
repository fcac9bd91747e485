//! The session in Foxglove's well-known message types, so that a viewer's stock panels show it
//! without knowing cartlab's own schemas: every event again as `foxglove.Log` on
//! [`LOG_TOPIC`] (module [`log`]: JSON, for the Log panel), and a 3D scene of the rig at
//! [`SCENE_RATE_HZ`] (module [`scene`]: `foxglove.SceneUpdate` on [`SCENE_TOPIC`] and
//! `foxglove.FrameTransforms` on [`TRANSFORMS_TOPIC`], protobuf from the Foxglove SDK's own
//! types and descriptors, for the 3D panel). The recorder writes them beside the seven topics
//! (`record::writer`) and the live view serves the same bytes (`live::channels`); neither is
//! read back by cartlab: review, `info` and export use the seven.

pub mod log;
pub mod scene;

/// Every event again, as `foxglove.Log`.
pub const LOG_TOPIC: &str = "/events/log";
/// The rig's 3D scene (`foxglove.SceneUpdate`).
pub const SCENE_TOPIC: &str = "/scene";
/// The carts' frames on the rail (`foxglove.FrameTransforms`).
pub const TRANSFORMS_TOPIC: &str = "/tf";
/// Scene messages a second of session time: smooth to the eye at a few hundred bytes each,
/// against 1000 ticks a second at 1 kHz.
pub const SCENE_RATE_HZ: f64 = 50.0;
