//! run.mcap (`hil-sim run --mcap`): the run for Foxglove, JSON messages with their JSON
//! schemas, zstd chunks (the `zstd` feature, on by default), on one clock (time since
//! power-up; a direct run powers up when it starts tracking):
//!
//! - `/tf` (`foxglove.FrameTransforms`): world -> robot (the true COM pose) and world ->
//!   reference (the reference pose), every tick: Foxglove's 3D panel draws the frame tree;
//! - `/robot/pose` and `/reference/pose` (`foxglove.PoseInFrame`), every tick;
//! - `/signals` (`ssmr.Tick`): every log.csv column of the tick, as numbers (NaN: null), for
//!   the Plot panel;
//! - `/can/NAME` (`ssmr.CanFrame`), one channel per message of the ID plan (`/can/sim0/0x701`
//!   for a frame outside it): interface, ID, data and, for can-protocol's messages, every
//!   signal in physical units as the DBC decodes it;
//! - `/events` (`ssmr.Event`): the bus report's events (state changes, faults).

use crate::error::ScenarioError;
use crate::log::Row;
use can_protocol::CanFrame;
use embedded_can::Frame;
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// zstd chunks, or none in a build without the `zstd` feature (the VM's static musl build).
#[cfg(feature = "zstd")]
const COMPRESSION: Option<mcap::Compression> = Some(mcap::Compression::Zstd);
#[cfg(not(feature = "zstd"))]
const COMPRESSION: Option<mcap::Compression> = None;

/// A JSON schema that names the fields Foxglove reads (it knows its own schemas by name).
fn schema(properties: Value) -> Vec<u8> {
    json!({ "type": "object", "properties": properties })
        .to_string()
        .into_bytes()
}

fn time() -> Value {
    json!({ "type": "object", "properties": { "sec": { "type": "integer" }, "nsec": { "type": "integer" } } })
}

fn vector3() -> Value {
    json!({ "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } })
}

fn quaternion() -> Value {
    json!({ "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }, "w": { "type": "number" } } })
}

fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// The rotation about z by `theta` (rad) as a quaternion.
fn yaw(theta: f64) -> Value {
    let h = 0.5 * theta;
    json!({ "x": 0.0, "y": 0.0, "z": h.sin(), "w": h.cos() })
}

/// A float for JSON: NaN and infinities are null.
fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// The MCAP file being written.
pub struct McapLog {
    w: mcap::Writer<BufWriter<File>>,
    path: String,
    tf: u16,
    robot: u16,
    reference: u16,
    signals: u16,
    events: u16,
    can_schema: u16,
    can: HashMap<String, u16>,
    /// Power-up time of tracking's t = 0, ns.
    tracking_start_ns: u64,
    error: Option<String>,
}

impl McapLog {
    /// Creates run.mcap in `dir` with its schemas and per-tick channels.
    pub fn create(dir: &Path) -> Result<Self, ScenarioError> {
        let path = dir.join("run.mcap");
        let shown = path.display().to_string();
        let fail = |e: &dyn std::fmt::Display| ScenarioError(format!("cannot write {shown}: {e}"));
        let file = File::create(&path).map_err(|e| fail(&e))?;
        let mut w = mcap::WriteOptions::new()
            .compression(COMPRESSION)
            .profile("")
            .create(BufWriter::new(file))
            .map_err(|e| fail(&e))?;
        let none = BTreeMap::new();
        let transform = json!({
            "timestamp": time(), "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" }, "translation": vector3(), "rotation": quaternion()
        });
        let tf_schema = schema(
            json!({ "transforms": { "type": "array", "items": { "type": "object", "properties": transform } } }),
        );
        let pose_schema = schema(json!({
            "timestamp": time(), "frame_id": { "type": "string" },
            "pose": { "type": "object", "properties": { "position": vector3(), "orientation": quaternion() } }
        }));
        let mut add = |name: &str, data: &[u8]| w.add_schema(name, "jsonschema", data);
        let tf_id = add("foxglove.FrameTransforms", &tf_schema).map_err(|e| fail(&e))?;
        let pose_id = add("foxglove.PoseInFrame", &pose_schema).map_err(|e| fail(&e))?;
        let tick_id = add("ssmr.Tick", &schema(json!({}))).map_err(|e| fail(&e))?;
        let can_schema = add(
            "ssmr.CanFrame",
            &schema(json!({
                "iface": { "type": "string" }, "id": { "type": "integer" },
                "data": { "type": "string" }, "signals": { "type": "object" }
            })),
        )
        .map_err(|e| fail(&e))?;
        let event_id = add("ssmr.Event", &schema(json!({}))).map_err(|e| fail(&e))?;
        let mut channel = |schema: u16, topic: &str| w.add_channel(schema, topic, "json", &none);
        let tf = channel(tf_id, "/tf").map_err(|e| fail(&e))?;
        let robot = channel(pose_id, "/robot/pose").map_err(|e| fail(&e))?;
        let reference = channel(pose_id, "/reference/pose").map_err(|e| fail(&e))?;
        let signals = channel(tick_id, "/signals").map_err(|e| fail(&e))?;
        let events = channel(event_id, "/events").map_err(|e| fail(&e))?;
        Ok(Self {
            w,
            path: shown,
            tf,
            robot,
            reference,
            signals,
            events,
            can_schema,
            can: HashMap::new(),
            tracking_start_ns: 0,
            error: None,
        })
    }

    /// Tracking's t = 0 is `power_up_s` after power-up.
    pub fn tracking_starts(&mut self, power_up_s: f64) {
        self.tracking_start_ns = (power_up_s * 1e9).round() as u64;
    }

    fn put(&mut self, channel: u16, ns: u64, message: &Value) {
        if self.error.is_some() {
            return;
        }
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 0,
            log_time: ns,
            publish_time: ns,
        };
        let data = message.to_string();
        if let Err(e) = self.w.write_to_known_channel(&header, data.as_bytes()) {
            self.error = Some(format!("cannot write {}: {e}", self.path));
        }
    }

    /// One tick: the poses, the frame tree and the signals (`d`, the COM offset, m).
    pub fn row(&mut self, r: &Row, d: f64) {
        let ns = self.tracking_start_ns + (r.t * 1e9).round() as u64;
        let s = &r.truth;
        let [x_d, y_d, theta_d] = r.reference.q_d.map(f64::from);
        let pose = |x: f64, y: f64, theta: f64| {
            json!({
                "timestamp": stamp(ns), "frame_id": "world",
                "pose": { "position": { "x": x, "y": y, "z": 0.0 }, "orientation": yaw(theta) }
            })
        };
        let transform = |child: &str, x: f64, y: f64, theta: f64| {
            json!({
                "timestamp": stamp(ns), "parent_frame_id": "world", "child_frame_id": child,
                "translation": { "x": x, "y": y, "z": 0.0 }, "rotation": yaw(theta)
            })
        };
        let tf = json!({ "transforms": [transform("robot", s.x, s.y, s.theta), transform("reference", x_d, y_d, theta_d)] });
        self.put(self.tf, ns, &tf);
        self.put(self.robot, ns, &pose(s.x, s.y, s.theta));
        self.put(self.reference, ns, &pose(x_d, y_d, theta_d));
        let signals: serde_json::Map<String, Value> = r
            .values(d)
            .into_iter()
            .map(|(name, x)| (name.to_string(), num(x)))
            .collect();
        self.put(self.signals, ns, &Value::Object(signals));
    }

    /// A frame on the bus at `us` since power-up, on its message's channel.
    pub fn frame(&mut self, us: u64, iface: &str, frame: &CanFrame) {
        let raw = can_protocol::frame::raw_id(frame.id());
        let located = u16::try_from(raw)
            .ok()
            .filter(|_| !frame.is_extended())
            .and_then(can_protocol::spec::MessageSpec::locate);
        let (topic, signals) = match located {
            Some(l) => {
                let mut word = [0u8; 8];
                let n = frame.data().len().min(8);
                word[..n].copy_from_slice(&frame.data()[..n]);
                let word = u64::from_le_bytes(word);
                let signals: serde_json::Map<String, Value> = l
                    .spec
                    .signals
                    .iter()
                    .map(|s| {
                        (
                            s.name.to_string(),
                            num(f64::from(s.read(word)) * f64::from(s.lsb)),
                        )
                    })
                    .collect();
                let name = if l.spec.per_drive {
                    let drive = can_protocol::Drive::ALL
                        .get(usize::from(l.instance))
                        .map_or("?", |d| d.name());
                    format!("/can/{}_{drive}", l.spec.name)
                } else {
                    format!("/can/{}", l.spec.name)
                };
                (name, Value::Object(signals))
            }
            None => (format!("/can/{iface}/0x{raw:03X}"), Value::Null),
        };
        let channel = match self.can.get(&topic) {
            Some(&c) => c,
            None => match self
                .w
                .add_channel(self.can_schema, &topic, "json", &BTreeMap::new())
            {
                Ok(c) => {
                    self.can.insert(topic, c);
                    c
                }
                Err(e) => {
                    self.error
                        .get_or_insert(format!("cannot write {}: {e}", self.path));
                    return;
                }
            },
        };
        let data: String = frame.data().iter().map(|b| format!("{b:02X}")).collect();
        let message = json!({ "iface": iface, "id": raw, "data": data, "signals": signals });
        self.put(channel, us * 1000, &message);
    }

    /// The run's events (each at its time since power-up, s), then the summary and index;
    /// the first write error, naming the file.
    pub fn finish(mut self, events: &[(f64, Value)]) -> Result<(), ScenarioError> {
        for (power_up_s, e) in events {
            self.put(self.events, (power_up_s * 1e9).round() as u64, e);
        }
        if let Some(e) = self.error {
            return Err(ScenarioError(e));
        }
        self.w
            .finish()
            .map(|_| ())
            .map_err(|e| ScenarioError(format!("cannot write {}: {e}", self.path)))
    }

    /// The first write error, naming the file.
    pub fn error(&self) -> Option<String> {
        self.error.clone()
    }
}
