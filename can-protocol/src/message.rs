//! The messages in physical units, and the codec between them and CAN frames.
//!
//! Each message lists its fields once, in `put` (to signals) and `get` (from signals); the bit
//! positions live in [`crate::spec`].

use embedded_can::{Frame, Id, StandardId};

use crate::e2e::crc8;
use crate::enums::{
    BusState, ControllerState, Drive, DriveCommand, DriveFault, DriveState, MissionAction, Node,
    ResetCause, SensorState, Trajectory,
};
use crate::error::{DecodeError, EncodeError};
use crate::signal::Signal;
use crate::spec::{self, id, Location, MessageSpec, COUNTER, CRC};

/// Receives the signal values of a message being encoded.
pub trait Sink {
    /// A physical value, quantized by the signal.
    fn phys(&mut self, signal: &Signal, value: f32) -> Result<(), EncodeError>;
    /// A raw count (enumerations, counts).
    fn raw(&mut self, signal: &Signal, raw: i32) -> Result<(), EncodeError>;
}

/// The signal values of a frame being decoded, each checked against its range when read.
#[derive(Clone, Copy, Debug)]
pub struct Fields {
    word: u64,
}

impl Fields {
    /// A raw count, checked against the signal's range.
    pub fn raw(&self, signal: &Signal) -> Result<i32, DecodeError> {
        signal.check_raw(signal.read(self.word))
    }

    /// A physical value.
    pub fn phys(&self, signal: &Signal) -> Result<f32, DecodeError> {
        Ok(self.raw(signal)? as f32 * signal.lsb)
    }

    fn named<E>(&self, signal: &Signal, from_raw: fn(i32) -> Option<E>) -> Result<E, DecodeError> {
        let raw = signal.read(self.word);
        from_raw(raw).ok_or(DecodeError::OutOfRange {
            signal: signal.name,
            raw,
        })
    }
}

/// A message type of the plan.
pub trait Payload: Sized {
    /// Its layout.
    const SPEC: &'static MessageSpec;
    /// Which instance (drive) it is, 0 for single-instance messages.
    fn instance(&self) -> u16 {
        0
    }
    /// Hands every signal value to the sink.
    fn put<S: Sink>(&self, sink: &mut S) -> Result<(), EncodeError>;
    /// Reads the message back from checked fields.
    fn get(fields: &Fields, instance: u16) -> Result<Self, DecodeError>;
}

fn drive_of(instance: u16) -> Result<Drive, DecodeError> {
    Drive::from_raw(i32::from(instance)).ok_or(DecodeError::OutOfRange {
        signal: "drive instance",
        raw: i32::from(instance),
    })
}

/// Zero torque now. Not E2E-protected on purpose: stopping is the safe side, so a receiver
/// stops on any frame with this ID even when its payload does not decode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmergencyStop {
    /// The node that sent the stop.
    pub source: Node,
}

impl Payload for EmergencyStop {
    const SPEC: &'static MessageSpec = &spec::EMERGENCY_STOP;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.raw(&spec::ESTOP_SOURCE, i32::from(self.source.raw()))
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            source: f.named(&spec::ESTOP_SOURCE, Node::from_raw)?,
        })
    }
}

/// Torque set-points of the four drives, sent every control cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueCommand {
    /// Wheel torques FL, RL, FR, RR, N m, 0.1 N m resolution, [-204.8, 204.7].
    pub torque_nm: [f32; 4],
}

impl Payload for TorqueCommand {
    const SPEC: &'static MessageSpec = &spec::TORQUE_COMMAND;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        for (signal, &tau) in spec::TORQUE.iter().zip(&self.torque_nm) {
            s.phys(signal, tau)?;
        }
        Ok(())
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        let [fl, rl, fr, rr] = &spec::TORQUE;
        Ok(Self {
            torque_nm: [f.phys(fl)?, f.phys(rl)?, f.phys(fr)?, f.phys(rr)?],
        })
    }
}

/// One drive's state, speed and torque, sent every control cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveFeedback {
    /// The drive that sends it.
    pub drive: Drive,
    /// Its state.
    pub state: DriveState,
    /// Wheel speed, rad/s, 0.01 rad/s resolution, [-40.96, 40.95].
    pub speed_radps: f32,
    /// The speed was beyond its range and `speed_radps` is the range's end: a drive sends
    /// its feedback anyway, and the controller does not trust the speed.
    pub speed_clamped: bool,
    /// Applied torque, N m, 0.1 N m resolution, [-204.8, 204.7].
    pub torque_nm: f32,
}

impl Payload for DriveFeedback {
    const SPEC: &'static MessageSpec = &spec::DRIVE_FEEDBACK;
    fn instance(&self) -> u16 {
        u16::from(self.drive.raw())
    }
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.raw(&spec::FEEDBACK_STATE, i32::from(self.state.raw()))?;
        s.raw(&spec::FEEDBACK_SPEED_CLAMPED, i32::from(self.speed_clamped))?;
        s.phys(&spec::FEEDBACK_SPEED, self.speed_radps)?;
        s.phys(&spec::FEEDBACK_TORQUE, self.torque_nm)
    }
    fn get(f: &Fields, instance: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            drive: drive_of(instance)?,
            state: f.named(&spec::FEEDBACK_STATE, DriveState::from_raw)?,
            speed_clamped: f.named(&spec::FEEDBACK_SPEED_CLAMPED, |r| Some(r == 1))?,
            speed_radps: f.phys(&spec::FEEDBACK_SPEED)?,
            torque_nm: f.phys(&spec::FEEDBACK_TORQUE)?,
        })
    }
}

/// One drive's heartbeat, 10 Hz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveStatus {
    /// The drive that sends it.
    pub drive: Drive,
    /// Its state.
    pub state: DriveState,
    /// Its latched fault (`None` when there is none).
    pub fault: DriveFault,
    /// Wheel angle within one revolution, rad, 1e-4 rad resolution, [0, 2 pi].
    pub angle_rad: f32,
}

impl Payload for DriveStatus {
    const SPEC: &'static MessageSpec = &spec::DRIVE_STATUS;
    fn instance(&self) -> u16 {
        u16::from(self.drive.raw())
    }
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.raw(&spec::STATUS_STATE, i32::from(self.state.raw()))?;
        s.raw(&spec::STATUS_FAULT, i32::from(self.fault.raw()))?;
        s.phys(&spec::STATUS_ANGLE, self.angle_rad)
    }
    fn get(f: &Fields, instance: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            drive: drive_of(instance)?,
            state: f.named(&spec::STATUS_STATE, DriveState::from_raw)?,
            fault: f.named(&spec::STATUS_FAULT, DriveFault::from_raw)?,
            angle_rad: f.phys(&spec::STATUS_ANGLE)?,
        })
    }
}

/// Enable, disable or clear the fault of one drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveControl {
    /// The drive it addresses.
    pub drive: Drive,
    /// What the drive is to do.
    pub command: DriveCommand,
}

impl Payload for DriveControl {
    const SPEC: &'static MessageSpec = &spec::DRIVE_CONTROL;
    fn instance(&self) -> u16 {
        u16::from(self.drive.raw())
    }
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.raw(&spec::DRIVE_COMMAND, i32::from(self.command.raw()))
    }
    fn get(f: &Fields, instance: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            drive: drive_of(instance)?,
            command: f.named(&spec::DRIVE_COMMAND, DriveCommand::from_raw)?,
        })
    }
}

/// Measured pose of the COM in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// X, m, 0.25 mm resolution, [-32.768, 32.76775].
    pub x_m: f32,
    /// Y, m, as X.
    pub y_m: f32,
    /// Heading, rad, 1e-4 rad resolution, [-pi, pi].
    pub theta_rad: f32,
}

impl Payload for Pose {
    const SPEC: &'static MessageSpec = &spec::POSE;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.phys(&spec::POSE_THETA, self.theta_rad)?;
        s.phys(&spec::POSE_X, self.x_m)?;
        s.phys(&spec::POSE_Y, self.y_m)
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            theta_rad: f.phys(&spec::POSE_THETA)?,
            x_m: f.phys(&spec::POSE_X)?,
            y_m: f.phys(&spec::POSE_Y)?,
        })
    }
}

/// Measured yaw rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawRate {
    /// w, rad/s, 0.001 rad/s resolution, [-32.768, 32.767].
    pub w_radps: f32,
}

impl Payload for YawRate {
    const SPEC: &'static MessageSpec = &spec::YAW_RATE_MSG;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.phys(&spec::YAW_RATE, self.w_radps)
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            w_radps: f.phys(&spec::YAW_RATE)?,
        })
    }
}

/// The pose sensor's heartbeat, 10 Hz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorStatus {
    /// Whether its measurements are valid.
    pub state: SensorState,
}

impl Payload for SensorStatus {
    const SPEC: &'static MessageSpec = &spec::SENSOR_STATUS;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.raw(&spec::SENSOR_STATE, i32::from(self.state.raw()))
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            state: f.named(&spec::SENSOR_STATE, SensorState::from_raw)?,
        })
    }
}

/// What the host asks of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MissionCommand {
    /// Stop tracking and brake to standstill.
    Stop,
    /// Start tracking the selected trajectory.
    Start,
    /// Select the trajectory to track next.
    Select(Trajectory),
    /// From SafeStop only: clear the stop and start over (the drives' faults reset, CiA 402
    /// drives reconfigured); ignored in every other state.
    Reset,
}

impl Payload for MissionCommand {
    const SPEC: &'static MessageSpec = &spec::MISSION_COMMAND;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        let (action, trajectory) = match *self {
            Self::Stop => (MissionAction::Stop, 0),
            Self::Start => (MissionAction::Start, 0),
            Self::Select(t) => (MissionAction::Select, t.raw()),
            Self::Reset => (MissionAction::Reset, 0),
        };
        s.raw(&spec::MISSION_ACTION, i32::from(action.raw()))?;
        s.raw(&spec::MISSION_TRAJECTORY, i32::from(trajectory))
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        let trajectory = f.named(&spec::MISSION_TRAJECTORY, Trajectory::from_raw)?;
        let command = match f.named(&spec::MISSION_ACTION, MissionAction::from_raw)? {
            MissionAction::Select => return Ok(Self::Select(trajectory)),
            MissionAction::Stop => Self::Stop,
            MissionAction::Start => Self::Start,
            MissionAction::Reset => Self::Reset,
        };
        // Stop, Start and Reset carry no trajectory: anything but 0 is not a frame we sent.
        match f.raw(&spec::MISSION_TRAJECTORY)? {
            0 => Ok(command),
            raw => Err(DecodeError::OutOfRange {
                signal: spec::MISSION_TRAJECTORY.name,
                raw,
            }),
        }
    }
}

/// The host's velocity set-point in velocity mode (teleop), 10-50 Hz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityCommand {
    /// Longitudinal speed v, m/s, 1 mm/s resolution, [-32.768, 32.767].
    pub v_mps: f32,
    /// Yaw rate w, rad/s, 1 mrad/s resolution, [-32.768, 32.767].
    pub w_radps: f32,
}

impl Payload for VelocityCommand {
    const SPEC: &'static MessageSpec = &spec::VELOCITY_COMMAND;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.phys(&spec::SETPOINT_V, self.v_mps)?;
        s.phys(&spec::SETPOINT_W, self.w_radps)
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            v_mps: f.phys(&spec::SETPOINT_V)?,
            w_radps: f.phys(&spec::SETPOINT_W)?,
        })
    }
}

/// The controller's report to the host, 10 Hz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerStatus {
    /// The node's state.
    pub state: ControllerState,
    /// Position error |e_p|, m, 1 mm resolution, [0, 65.535].
    pub pos_err_m: f32,
    /// Heading error |e_theta|, rad, 1e-4 rad resolution, [0, pi].
    pub heading_err_rad: f32,
    /// Deadlines missed since boot; the firmware's counter saturates at 65535.
    pub deadline_overruns: u16,
}

impl Payload for ControllerStatus {
    const SPEC: &'static MessageSpec = &spec::CONTROLLER_STATUS;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        s.raw(&spec::CONTROLLER_STATE, i32::from(self.state.raw()))?;
        s.phys(&spec::POS_ERROR, self.pos_err_m)?;
        s.phys(&spec::HEADING_ERROR, self.heading_err_rad)?;
        s.raw(&spec::OVERRUNS, i32::from(self.deadline_overruns))
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            state: f.named(&spec::CONTROLLER_STATE, ControllerState::from_raw)?,
            pos_err_m: f.phys(&spec::POS_ERROR)?,
            heading_err_rad: f.phys(&spec::HEADING_ERROR)?,
            deadline_overruns: f.raw(&spec::OVERRUNS)? as u16,
        })
    }
}

/// The controller's link health to the host, 1 Hz: why it started, its buses' error states,
/// and every frame it lost since (each count saturates at its field's top).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerHealth {
    /// Why the node last started.
    pub reset_cause: ResetCause,
    /// FDCAN1's and FDCAN2's error states.
    pub buses: [BusState; 2],
    /// Times a bus went off, both buses, [0, 63].
    pub bus_off_events: u8,
    /// Frames refused by the transmitters, [0, 2047].
    pub tx_refused: u16,
    /// Frames pushed out of a mailbox, [0, 1023].
    pub tx_pushed_out: u16,
    /// Frames an outbox had no room for, [0, 255].
    pub outbox_overflows: u8,
    /// Frames the receive queue had no room for, [0, 1023].
    pub rx_overflows: u16,
}

impl Payload for ControllerHealth {
    const SPEC: &'static MessageSpec = &spec::CONTROLLER_HEALTH;
    fn put<S: Sink>(&self, s: &mut S) -> Result<(), EncodeError> {
        let [b1, b2] = self.buses;
        s.raw(&spec::HEALTH_RESET, i32::from(self.reset_cause.raw()))?;
        s.raw(&spec::HEALTH_BUS1, i32::from(b1.raw()))?;
        s.raw(&spec::HEALTH_BUS2, i32::from(b2.raw()))?;
        s.raw(&spec::HEALTH_BUS_OFF, i32::from(self.bus_off_events))?;
        s.raw(&spec::HEALTH_TX_REFUSED, i32::from(self.tx_refused))?;
        s.raw(&spec::HEALTH_TX_PUSHED_OUT, i32::from(self.tx_pushed_out))?;
        s.raw(&spec::HEALTH_OUTBOX, i32::from(self.outbox_overflows))?;
        s.raw(&spec::HEALTH_RX_OVERFLOWS, i32::from(self.rx_overflows))
    }
    fn get(f: &Fields, _: u16) -> Result<Self, DecodeError> {
        Ok(Self {
            reset_cause: f.named(&spec::HEALTH_RESET, ResetCause::from_raw)?,
            buses: [
                f.named(&spec::HEALTH_BUS1, BusState::from_raw)?,
                f.named(&spec::HEALTH_BUS2, BusState::from_raw)?,
            ],
            bus_off_events: f.raw(&spec::HEALTH_BUS_OFF)? as u8,
            tx_refused: f.raw(&spec::HEALTH_TX_REFUSED)? as u16,
            tx_pushed_out: f.raw(&spec::HEALTH_TX_PUSHED_OUT)? as u16,
            outbox_overflows: f.raw(&spec::HEALTH_OUTBOX)? as u8,
            rx_overflows: f.raw(&spec::HEALTH_RX_OVERFLOWS)? as u16,
        })
    }
}

/// Any message of the plan.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Message {
    /// ID 0x000, any node: stop now.
    EmergencyStop(EmergencyStop),
    /// ID 0x010, the controller: the four wheel torques.
    TorqueCommand(TorqueCommand),
    /// IDs 0x020-0x023, each drive: speed, torque and state every period.
    DriveFeedback(DriveFeedback),
    /// ID 0x030, the pose sensor: the COM pose.
    Pose(Pose),
    /// ID 0x031, the pose sensor: the yaw rate.
    YawRate(YawRate),
    /// IDs 0x040-0x043, the controller: enable or disable a drive, or clear its fault.
    DriveControl(DriveControl),
    /// ID 0x050, the host: select a trajectory, start, stop.
    MissionCommand(MissionCommand),
    /// ID 0x051, the host: a velocity set-point (velocity mode).
    VelocityCommand(VelocityCommand),
    /// ID 0x060, the controller: its state and tracking errors at 10 Hz.
    ControllerStatus(ControllerStatus),
    /// ID 0x061, the controller: its link health at 1 Hz.
    ControllerHealth(ControllerHealth),
    /// IDs 0x070-0x073, each drive: its heartbeat at 10 Hz.
    DriveStatus(DriveStatus),
    /// ID 0x074, the pose sensor: its heartbeat at 10 Hz.
    SensorStatus(SensorStatus),
}

/// Calls `$body` with `$m` bound to the payload of any [`Message`] variant.
macro_rules! with_payload {
    ($msg:expr, $m:ident => $body:expr) => {
        match $msg {
            Message::EmergencyStop($m) => $body,
            Message::TorqueCommand($m) => $body,
            Message::DriveFeedback($m) => $body,
            Message::Pose($m) => $body,
            Message::YawRate($m) => $body,
            Message::DriveControl($m) => $body,
            Message::MissionCommand($m) => $body,
            Message::VelocityCommand($m) => $body,
            Message::ControllerStatus($m) => $body,
            Message::ControllerHealth($m) => $body,
            Message::DriveStatus($m) => $body,
            Message::SensorStatus($m) => $body,
        }
    };
}

impl Message {
    /// The message's layout.
    pub fn spec(&self) -> &'static MessageSpec {
        fn of<P: Payload>(_: &P) -> &'static MessageSpec {
            P::SPEC
        }
        with_payload!(self, m => of(m))
    }

    /// Its 11-bit CAN ID.
    pub fn id(&self) -> u16 {
        self.spec().id + with_payload!(self, m => m.instance())
    }

    /// Hands every signal value to the sink (see [`Payload::put`]).
    pub fn put<S: Sink>(&self, sink: &mut S) -> Result<(), EncodeError> {
        with_payload!(self, m => m.put(sink))
    }

    /// Encodes it with the given rolling counter (ignored by unprotected messages).
    pub fn encode<F: Frame>(&self, counter: u8) -> Result<F, EncodeError> {
        with_payload!(self, m => encode(m, counter))
    }
}

struct WordSink<'a>(&'a mut u64);

impl Sink for WordSink<'_> {
    fn phys(&mut self, signal: &Signal, value: f32) -> Result<(), EncodeError> {
        let raw = signal.quantize(value)?;
        signal.write(self.0, raw);
        Ok(())
    }
    fn raw(&mut self, signal: &Signal, raw: i32) -> Result<(), EncodeError> {
        signal.check_raw(raw).map_err(|_| EncodeError::OutOfRange {
            signal: signal.name,
            value: raw as f32,
            min: signal.min(),
            max: signal.max(),
        })?;
        signal.write(self.0, raw);
        Ok(())
    }
}

/// Builds a frame from raw payload bits: fills in the counter and the CRC of an E2E message.
fn seal<F: Frame>(spec: &MessageSpec, id: u16, mut word: u64, counter: u8) -> Option<F> {
    if spec.e2e {
        COUNTER.write(&mut word, i32::from(counter % crate::e2e::COUNTER_MODULUS));
    }
    let mut bytes = word.to_le_bytes();
    let data = bytes.get_mut(..spec.len)?;
    if spec.e2e {
        let crc = crc8(id, data.get(1..)?);
        if let Some(b) = data.first_mut() {
            *b = crc;
        }
    }
    F::new(StandardId::new(id)?, data)
}

/// Encodes a message into a frame of any `embedded_can::Frame` type.
pub fn encode<P: Payload, F: Frame>(msg: &P, counter: u8) -> Result<F, EncodeError> {
    let id = P::SPEC.id + msg.instance();
    let mut word = 0;
    msg.put(&mut WordSink(&mut word))?;
    seal(P::SPEC, id, word, counter).ok_or(EncodeError::FrameRejected { id })
}

/// A frame from raw signal counts, with the counter and a correct CRC: how tests and fault
/// injection build frames that pass the E2E check yet carry chosen (even invalid) values.
/// `raw` is called once per payload signal; bits not in any signal stay zero.
pub fn pack_raw<F: Frame>(
    spec: &MessageSpec,
    instance: u16,
    counter: u8,
    mut raw: impl FnMut(&Signal) -> i32,
) -> Option<F> {
    let mut word = 0;
    for signal in spec.signals {
        signal.write(&mut word, raw(signal));
    }
    seal(spec, spec.id.checked_add(instance)?, word, counter)
}

/// A frame that passed decoding, with its rolling counter when it has one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded {
    /// The message.
    pub message: Message,
    /// Its rolling counter, for messages with E2E protection.
    pub counter: Option<u8>,
}

/// Decodes any `embedded_can::Frame`: checks ID, length, CRC, reserved bits and every signal's
/// range, in that order, and never panics. The counter is checked by [`crate::Receiver`].
pub fn decode(frame: &impl Frame) -> Result<Decoded, DecodeError> {
    decode_located(frame).map(|(decoded, _)| decoded)
}

/// A classic CAN payload (0-8 bytes) zero-padded to 8 bytes; `None` past 8. One pattern per
/// length instead of `copy_from_slice`, whose call to memcpy for these few bytes cost about 50
/// instructions a frame on the Cortex-M4F (tests/timing-budget).
fn padded(data: &[u8]) -> Option<[u8; 8]> {
    Some(match *data {
        [] => [0; 8],
        [a] => [a, 0, 0, 0, 0, 0, 0, 0],
        [a, b] => [a, b, 0, 0, 0, 0, 0, 0],
        [a, b, c] => [a, b, c, 0, 0, 0, 0, 0],
        [a, b, c, d] => [a, b, c, d, 0, 0, 0, 0],
        [a, b, c, d, e] => [a, b, c, d, e, 0, 0, 0],
        [a, b, c, d, e, f] => [a, b, c, d, e, f, 0, 0],
        [a, b, c, d, e, f, g] => [a, b, c, d, e, f, g, 0],
        [a, b, c, d, e, f, g, h] => [a, b, c, d, e, f, g, h],
        _ => return None,
    })
}

/// [`decode`], also telling where the ID sits in the plan.
pub(crate) fn decode_located(frame: &impl Frame) -> Result<(Decoded, Location), DecodeError> {
    let id = match frame.id() {
        Id::Standard(id) => id.as_raw(),
        Id::Extended(id) => {
            return Err(DecodeError::UnknownId {
                id: id.as_raw(),
                extended: true,
            })
        }
    };
    if frame.is_remote_frame() {
        return Err(DecodeError::RemoteFrame { id: u32::from(id) });
    }
    let location = MessageSpec::locate(id).ok_or(DecodeError::UnknownId {
        id: u32::from(id),
        extended: false,
    })?;
    let (spec, instance) = (location.spec, location.instance);
    let data = frame.data();
    let bad_length = DecodeError::BadLength {
        id,
        expected: spec.len,
        got: data.len(),
    };
    if data.len() != spec.len {
        return Err(bad_length);
    }
    let word = u64::from_le_bytes(padded(data).ok_or(bad_length)?);
    if spec.e2e {
        let expected = crc8(id, data.get(1..).unwrap_or(&[]));
        let got = CRC.read(word) as u8;
        if got != expected {
            return Err(DecodeError::BadCrc { id, expected, got });
        }
    }
    let reserved = word & !location.used_bits;
    if reserved != 0 {
        return Err(DecodeError::ReservedBits { id, bits: reserved });
    }
    let f = Fields { word };
    let message = match spec.id {
        id::EMERGENCY_STOP => Message::EmergencyStop(EmergencyStop::get(&f, instance)?),
        id::TORQUE_COMMAND => Message::TorqueCommand(TorqueCommand::get(&f, instance)?),
        id::DRIVE_FEEDBACK => Message::DriveFeedback(DriveFeedback::get(&f, instance)?),
        id::POSE => Message::Pose(Pose::get(&f, instance)?),
        id::YAW_RATE => Message::YawRate(YawRate::get(&f, instance)?),
        id::DRIVE_CONTROL => Message::DriveControl(DriveControl::get(&f, instance)?),
        id::MISSION_COMMAND => Message::MissionCommand(MissionCommand::get(&f, instance)?),
        id::VELOCITY_COMMAND => Message::VelocityCommand(VelocityCommand::get(&f, instance)?),
        id::CONTROLLER_STATUS => Message::ControllerStatus(ControllerStatus::get(&f, instance)?),
        id::CONTROLLER_HEALTH => Message::ControllerHealth(ControllerHealth::get(&f, instance)?),
        id::DRIVE_STATUS => Message::DriveStatus(DriveStatus::get(&f, instance)?),
        id::SENSOR_STATUS => Message::SensorStatus(SensorStatus::get(&f, instance)?),
        _ => {
            return Err(DecodeError::UnknownId {
                id: u32::from(id),
                extended: false,
            })
        }
    };
    let decoded = Decoded {
        message,
        counter: spec.e2e.then(|| COUNTER.read(word) as u8),
    };
    Ok((decoded, location))
}
