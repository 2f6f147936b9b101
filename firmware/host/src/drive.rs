//! `ssmr-param drive`: velocity mode's set-points from the robot's computer. What it checks
//! and sends, without the socket: a set-point within the node's command limits (the same
//! bound the node refuses by), a line of stdin read as one, and the frames a run sends.

use can_protocol::{CanFrame, Message, MissionCommand, Trajectory, Transmitter, VelocityCommand};
use controller_core::kinematic::CommandLimits;

/// The set-point rates the bus-load table budgets, Hz.
pub const RATE_HZ: std::ops::RangeInclusive<f64> = 10.0..=50.0;

/// A set-point [v, w] (m/s, rad/s) the node takes: finite and within `l`'s speeds; the error
/// names the value and the bound.
pub fn check(v_mps: f32, w_radps: f32, l: &CommandLimits) -> Result<[f32; 2], String> {
    for (name, x, limit, unit) in [
        ("v", v_mps, l.v_mps, "m/s"),
        ("w", w_radps, l.w_radps, "rad/s"),
    ] {
        if !x.is_finite() || x.abs() > limit {
            return Err(format!(
                "{name} = {x} {unit}: must be within +-{limit} {unit} (the node's command limit; it refuses beyond)"
            ));
        }
    }
    Ok([v_mps, w_radps])
}

/// A line of stdin as a set-point: "V W" (spaces or a comma between them); `Ok(None)` for a
/// blank line or a `#` comment.
pub fn parse_line(line: &str, l: &CommandLimits) -> Result<Option<[f32; 2]>, String> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() {
        return Ok(None);
    }
    let fields: Vec<&str> = line
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|f| !f.is_empty())
        .collect();
    let [v, w] = fields.as_slice() else {
        return Err(format!(
            "`{line}`: a set-point is two numbers, v (m/s) and w (rad/s)"
        ));
    };
    let num = |s: &str, name: &str| {
        s.parse::<f32>()
            .map_err(|_| format!("`{line}`: {name} = `{s}` is not a number"))
    };
    check(num(v, "v")?, num(w, "w")?, l).map(Some)
}

/// A mission command's frame (its rolling counter from `tx`).
pub fn mission_frame(tx: &mut Transmitter, c: MissionCommand) -> Result<CanFrame, String> {
    tx.encode(&Message::MissionCommand(c))
        .map_err(|e| e.to_string())
}

/// The frames that select velocity mode and start it (the node in Ready).
pub fn start_frames(tx: &mut Transmitter) -> Result<Vec<CanFrame>, String> {
    [
        MissionCommand::Select(Trajectory::Velocity),
        MissionCommand::Start,
    ]
    .into_iter()
    .map(|c| mission_frame(tx, c))
    .collect()
}

/// One set-point's frame (its rolling counter from `tx`).
pub fn setpoint_frame(tx: &mut Transmitter, eta: [f32; 2]) -> Result<CanFrame, String> {
    let m = Message::VelocityCommand(VelocityCommand {
        v_mps: eta[0],
        w_radps: eta[1],
    });
    tx.encode(&m).map_err(|e| e.to_string())
}

/// A frame as `cansend` takes it: `051#0A1B...`.
pub fn cansend_arg(f: &CanFrame) -> String {
    use embedded_can::Frame;
    let id = match f.id() {
        embedded_can::Id::Standard(s) => u32::from(s.as_raw()),
        embedded_can::Id::Extended(e) => e.as_raw(),
    };
    let data: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
    format!("{id:03X}#{data}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> CommandLimits {
        firmware::params::NodeParams::DEFAULT.command_limits()
    }

    #[test]
    fn set_points_beyond_the_limits_or_malformed_are_refused_with_the_value() {
        let l = limits();
        assert_eq!(parse_line("0.5 0.3", &l), Ok(Some([0.5, 0.3])));
        assert_eq!(parse_line(" -0.2, 0.1 # back", &l), Ok(Some([-0.2, 0.1])));
        assert_eq!(parse_line("# nothing", &l), Ok(None));
        let e = parse_line("3.5 0", &l).unwrap_err();
        assert!(e.contains("v = 3.5 m/s") && e.contains("+-3"), "{e}");
        let e = parse_line("0 -7", &l).unwrap_err();
        assert!(e.contains("w = -7 rad/s"), "{e}");
        assert!(parse_line("0.5", &l).unwrap_err().contains("two numbers"));
        assert!(parse_line("0.5 fast", &l).unwrap_err().contains("`fast`"));
        assert!(parse_line("NaN 0", &l).unwrap_err().contains("v = NaN"));
    }

    #[test]
    fn a_run_s_frames_decode_to_its_set_points_with_a_rolling_counter() {
        let mut tx = Transmitter::default();
        let frames: Vec<CanFrame> = (0..20)
            .map(|_| setpoint_frame(&mut tx, [0.3, -0.1]).unwrap())
            .collect();
        let mut rx = can_protocol::Receiver::new(1);
        for f in &frames {
            let m = rx.receive(f).unwrap().message;
            assert_eq!(
                m,
                Message::VelocityCommand(VelocityCommand {
                    v_mps: 0.3,
                    w_radps: -0.1
                })
            );
        }
        assert!(cansend_arg(&frames[0]).starts_with("051#"));
        assert_eq!(cansend_arg(&frames[0]).len(), 4 + 12);
    }
}
