//! The JSON Schemas of the exported channels: Foxglove's well-known
//! message types (`foxglove.Log`, `foxglove.CompressedImage`,
//! `foxglove.RawImage`, `foxglove.PoseInFrame`, `foxglove.FrameTransform`),
//! the ROS `sensor_msgs/msg/JointState` message, and the host's own
//! gripper reading. Field names and types follow the public message
//! definitions; binary fields are base64 strings, as JSON-encoded MCAP
//! channels carry them.

use serde_json::{Value, json};

/// A schema: its name in the MCAP file and its JSON Schema.
#[derive(Debug, Clone, Copy)]
pub struct Schema {
    pub name: &'static str,
    build: fn() -> Value,
}

impl Schema {
    /// The schema document, as the file stores it.
    pub fn document(self) -> Vec<u8> {
        (self.build)().to_string().into_bytes()
    }
}

pub const LOG: Schema = Schema {
    name: "foxglove.Log",
    build: log,
};
pub const COMPRESSED_IMAGE: Schema = Schema {
    name: "foxglove.CompressedImage",
    build: compressed_image,
};
pub const RAW_IMAGE: Schema = Schema {
    name: "foxglove.RawImage",
    build: raw_image,
};
pub const POSE_IN_FRAME: Schema = Schema {
    name: "foxglove.PoseInFrame",
    build: pose_in_frame,
};
pub const FRAME_TRANSFORM: Schema = Schema {
    name: "foxglove.FrameTransform",
    build: frame_transform,
};
pub const JOINT_STATE: Schema = Schema {
    name: "sensor_msgs/msg/JointState",
    build: joint_state,
};
pub const GRIPPER: Schema = Schema {
    name: "momastage.GripperState",
    build: gripper,
};

fn object(title: &str, description: &str, properties: Value) -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
    })
}

fn time() -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
        },
    })
}

fn vector3() -> Value {
    let n = json!({ "type": "number" });
    json!({
        "type": "object",
        "title": "foxglove.Vector3",
        "properties": { "x": n, "y": n, "z": n },
    })
}

fn quaternion() -> Value {
    let n = json!({ "type": "number" });
    json!({
        "type": "object",
        "title": "foxglove.Quaternion",
        "properties": { "x": n, "y": n, "z": n, "w": n },
    })
}

fn bytes() -> Value {
    json!({ "type": "string", "contentEncoding": "base64" })
}

fn numbers() -> Value {
    json!({ "type": "array", "items": { "type": "number" } })
}

fn log() -> Value {
    object(
        "foxglove.Log",
        "A log message",
        json!({
            "timestamp": time(),
            "level": {
                "title": "foxglove.LogLevel",
                "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
                "oneOf": [
                    { "title": "UNKNOWN", "const": 0 },
                    { "title": "DEBUG", "const": 1 },
                    { "title": "INFO", "const": 2 },
                    { "title": "WARNING", "const": 3 },
                    { "title": "ERROR", "const": 4 },
                    { "title": "FATAL", "const": 5 },
                ],
            },
            "message": { "type": "string" },
            "name": { "type": "string" },
            "file": { "type": "string" },
            "line": { "type": "integer", "minimum": 0 },
        }),
    )
}

fn compressed_image() -> Value {
    object(
        "foxglove.CompressedImage",
        "A compressed image",
        json!({
            "timestamp": time(),
            "frame_id": { "type": "string" },
            "data": bytes(),
            "format": { "type": "string", "description": "png, jpeg or webp" },
        }),
    )
}

fn raw_image() -> Value {
    object(
        "foxglove.RawImage",
        "A raw image",
        json!({
            "timestamp": time(),
            "frame_id": { "type": "string" },
            "width": { "type": "integer", "minimum": 0 },
            "height": { "type": "integer", "minimum": 0 },
            "encoding": { "type": "string" },
            "step": { "type": "integer", "minimum": 0 },
            "data": bytes(),
        }),
    )
}

fn pose() -> Value {
    json!({
        "type": "object",
        "title": "foxglove.Pose",
        "properties": { "position": vector3(), "orientation": quaternion() },
    })
}

fn pose_in_frame() -> Value {
    object(
        "foxglove.PoseInFrame",
        "A timestamped pose for an object or reference frame in 3D space",
        json!({
            "timestamp": time(),
            "frame_id": { "type": "string" },
            "pose": pose(),
        }),
    )
}

fn frame_transform() -> Value {
    object(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        json!({
            "timestamp": time(),
            "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" },
            "translation": vector3(),
            "rotation": quaternion(),
        }),
    )
}

fn joint_state() -> Value {
    object(
        "sensor_msgs/msg/JointState",
        "The state of a set of joints: radians, rad/s, N·m",
        json!({
            "header": {
                "type": "object",
                "properties": {
                    "stamp": time(),
                    "frame_id": { "type": "string" },
                },
            },
            "name": { "type": "array", "items": { "type": "string" } },
            "position": numbers(),
            "velocity": numbers(),
            "effort": numbers(),
        }),
    )
}

fn gripper() -> Value {
    object(
        "momastage.GripperState",
        "A gripper's opening (m) and gripping force (N), and how old the reading was (ms)",
        json!({
            "timestamp": time(),
            "gripper": { "type": "string" },
            "width": { "type": "number" },
            "effort": { "type": "number" },
            "age_ms": { "type": ["number", "null"] },
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_an_object_schema_titled_by_its_name() {
        for s in [
            LOG,
            COMPRESSED_IMAGE,
            RAW_IMAGE,
            POSE_IN_FRAME,
            FRAME_TRANSFORM,
            JOINT_STATE,
            GRIPPER,
        ] {
            let doc: Value = serde_json::from_slice(&s.document()).expect("JSON");
            assert_eq!(doc["title"], s.name, "{}", s.name);
            assert_eq!(doc["type"], "object", "{}", s.name);
        }
        let image: Value = serde_json::from_slice(&COMPRESSED_IMAGE.document()).expect("JSON");
        assert_eq!(image["properties"]["data"]["contentEncoding"], "base64");
    }
}
