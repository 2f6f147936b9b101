//! Writes test vectors for an independent DBC decoder: random valid frames of every ID, as a
//! candump log from the Rust encoder, and beside it a JSON line per frame with the signal values
//! the encoder was given. `tests/dbc-cross-check.sh` decodes the log with cantools and compares.
//!
//! `cargo run -p can-protocol --example dbc-vectors -- OUT_DIR [FRAMES_PER_ID]`

use std::fmt::Write as _;

use can_protocol::message::{decode, pack_raw, Sink};
use can_protocol::signal::Signal;
use can_protocol::spec::MESSAGES;
use can_protocol::{candump, CanFrame, EncodeError, MissionAction};
use proptest::prelude::Rng as _;
use proptest::test_runner::{RngAlgorithm, TestRng};

/// Random raw values from proptest's seeded generator: the same vectors on every machine.
struct Rng(TestRng);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// A raw value in the signal's range, its ends one time in four.
    fn raw(&mut self, s: &Signal) -> i32 {
        let span = (i64::from(s.max_raw) - i64::from(s.min_raw) + 1) as u64;
        match self.next() % 8 {
            0 => s.min_raw,
            1 => s.max_raw,
            _ => (i64::from(s.min_raw) + (self.next() % span) as i64) as i32,
        }
    }
}

/// Collects `"signal": {"value": v}` (physical) or `{"raw": n}` (counts, enumerations).
struct JsonSink(Vec<String>);

impl Sink for JsonSink {
    fn phys(&mut self, signal: &Signal, value: f32) -> Result<(), EncodeError> {
        let lsb = signal.lsb;
        self.0.push(format!(
            r#""{}": {{"value": {value}, "lsb": {lsb}}}"#,
            signal.name
        ));
        Ok(())
    }
    fn raw(&mut self, signal: &Signal, raw: i32) -> Result<(), EncodeError> {
        self.0
            .push(format!(r#""{}": {{"raw": {raw}}}"#, signal.name));
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().ok_or("usage: dbc-vectors OUT_DIR [N]")?);
    let per_id: u32 = args.next().map_or(Ok(200), |n| n.parse())?;
    std::fs::create_dir_all(&dir)?;
    let mut rng = Rng(TestRng::deterministic_rng(RngAlgorithm::ChaCha));
    let (mut log, mut json) = (String::new(), String::new());
    let mut time_us = 0u64;
    for round in 0..per_id {
        for spec in MESSAGES {
            for instance in 0..spec.instances() {
                let counter = (round % 16) as u8;
                // Random raw values; a mission command's trajectory is 0 unless it selects one.
                let mut action = 0;
                let packed: CanFrame = pack_raw(spec, instance, counter, |s| {
                    let raw = rng.raw(s);
                    match s.name {
                        "Action" => action = raw,
                        "Trajectory" if action != i32::from(MissionAction::Select.raw()) => {
                            return 0
                        }
                        _ => {}
                    }
                    raw
                })
                .ok_or("frame does not fit")?;
                // Decode, then encode again: the log holds what the encoder makes of it.
                let message = decode(&packed).map_err(|e| e.to_string())?.message;
                let frame: CanFrame = message.encode(counter).map_err(|e| e.to_string())?;
                let mut sink = JsonSink(Vec::new());
                message.put(&mut sink).map_err(|e| e.to_string())?;
                candump::write_line(&mut log, time_us, "vcan0", &frame)?;
                let counter = if spec.e2e {
                    counter.to_string()
                } else {
                    "null".into()
                };
                writeln!(
                    json,
                    r#"{{"id": {}, "counter": {counter}, "signals": {{{}}}}}"#,
                    message.id(),
                    sink.0.join(", ")
                )?;
                time_us += 250;
            }
        }
    }
    std::fs::write(dir.join("frames.log"), log)?;
    std::fs::write(dir.join("expected.jsonl"), json)?;
    Ok(())
}
