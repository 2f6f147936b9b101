//! The node's test bench: four drives and a pose sensor scripted frame by frame through
//! can-protocol, one control period per tick ([`Rig`]).
#![allow(dead_code)] // each test file uses its own share of it

use can_protocol::{
    decode, CanFrame, ControllerState as State, Drive, DriveCommand, DriveFault, DriveFeedback,
    DriveState, DriveStatus, Message, MissionCommand, Pose, SensorState, SensorStatus, Trajectory,
    Transmitter, YawRate,
};
use firmware::node::Node;
use firmware::od::Source;
use firmware::{AppConfig, Outbox};

/// Four drives and a pose sensor that do what a healthy bus does, unless told otherwise.
pub struct Nodes {
    pub tx: Transmitter,
    pub drives: [DriveState; 4],
    pub silent: [bool; 4],
    /// Feedback still comes, the 10 Hz status (the heartbeat) does not.
    pub no_heartbeat: [bool; 4],
    /// The speed comes at its range end, flagged.
    pub clamped: [bool; 4],
    pub never_enable: [bool; 4],
    pub pose: bool,
    /// Wheel speeds of the enabled drives, rad/s.
    pub speeds: [f32; 4],
    /// The wheels turn with the commanded torque (else they keep their speed).
    pub physical: bool,
}

/// What one wheel carries when the wheels turn with their torque: I_w + m r^2 / 4 of the
/// paper's vehicle, kg m^2.
pub const WHEEL_INERTIA: f32 = 0.1 + 150.0 * 0.2 * 0.2 / 4.0;
pub const DT: f32 = 1e-3;

impl Nodes {
    pub fn new() -> Self {
        Self {
            tx: Transmitter::default(),
            drives: [DriveState::Disabled; 4],
            silent: [false; 4],
            no_heartbeat: [false; 4],
            clamped: [false; 4],
            never_enable: [false; 4],
            pose: true,
            speeds: [2.0; 4],
            physical: false,
        }
    }

    pub fn frame(&mut self, m: Message) -> CanFrame {
        self.tx.encode(&m).unwrap()
    }

    /// What arrives during the period before `tick`: feedback every period, pose and yaw
    /// rate at 100 Hz, heartbeats at 10 Hz.
    pub fn frames(&mut self, tick: u32) -> Vec<CanFrame> {
        let mut out = vec![];
        for (k, &drive) in Drive::ALL.iter().enumerate() {
            if self.silent[k] {
                continue;
            }
            let state = self.drives[k];
            // A disabled drive's wheel stands; a faulted one still turns and says so.
            let speed_radps = if state == DriveState::Disabled {
                0.0
            } else {
                self.speeds[k]
            };
            out.push(self.frame(Message::DriveFeedback(DriveFeedback {
                drive,
                state,
                speed_radps: if self.clamped[k] { 40.95 } else { speed_radps },
                speed_clamped: self.clamped[k],
                torque_nm: 0.0,
            })));
            if tick.is_multiple_of(100) && !self.no_heartbeat[k] {
                let status = DriveStatus {
                    drive,
                    state,
                    fault: DriveFault::None,
                    angle_rad: 0.0,
                };
                out.push(self.frame(Message::DriveStatus(status)));
            }
        }
        if self.pose && tick.is_multiple_of(10) {
            // The robot 0.4 m inside the paper circle, heading along it.
            out.push(self.frame(Message::Pose(Pose {
                x_m: 2.1,
                y_m: 0.0,
                theta_rad: 1.5,
            })));
            out.push(self.frame(Message::YawRate(YawRate { w_radps: 0.0 })));
        }
        if tick.is_multiple_of(100) {
            out.push(self.frame(Message::SensorStatus(SensorStatus {
                state: SensorState::Valid,
            })));
        }
        out
    }

    /// The drives act on the node's drive-control frames and, when `physical`, apply the
    /// torque command to their wheels (a silent drive still listens; a faulted one does not).
    pub fn obey(&mut self, out: &Outbox) {
        if self.physical {
            let tau = torques(out);
            for ((speed, state), tau) in self.speeds.iter_mut().zip(self.drives).zip(tau) {
                if state == DriveState::Enabled {
                    *speed += tau / WHEEL_INERTIA * DT;
                }
            }
            // A faulted drive's wheel rolls free with the body: at its side partner's speed
            // (FL-RL, FR-RR are 0-1 and 2-3).
            for k in 0..4 {
                if self.drives[k] == DriveState::Fault {
                    self.speeds[k] = self.speeds[k ^ 1];
                }
            }
        }
        for m in messages(out) {
            if let Message::DriveControl(c) = m {
                let k = c.drive as usize;
                match c.command {
                    DriveCommand::Enable if !self.never_enable[k] => {
                        self.drives[k] = DriveState::Enabled
                    }
                    DriveCommand::Disable => self.drives[k] = DriveState::Disabled,
                    _ => {}
                }
            }
        }
    }
}

/// The node's SDO answers (CANopen, not can-protocol's own messages).
pub const SDO_ANSWER: u16 = 0x585;

/// The can-protocol messages of a period (every frame but the SDO answers decodes).
pub fn messages(out: &Outbox) -> Vec<Message> {
    let sdo = embedded_can::Id::Standard(embedded_can::StandardId::new(SDO_ANSWER).unwrap());
    out.frames()
        .filter(|f| embedded_can::Frame::id(*f) != sdo)
        .map(|f| decode(f).unwrap().message)
        .collect()
}

pub fn torques(out: &Outbox) -> [f32; 4] {
    messages(out)
        .into_iter()
        .find_map(|m| match m {
            Message::TorqueCommand(t) => Some(t.torque_nm),
            _ => None,
        })
        .expect("a torque command every tick")
}

/// The node (App and dictionary, as a host runs them) and its drives and sensor.
pub struct Rig {
    pub node: Node,
    pub nodes: Nodes,
    pub tick: u32,
}

impl Rig {
    pub fn new() -> Self {
        Self {
            node: Node::new(AppConfig::paper(), Source::Defaults, "test rig"),
            nodes: Nodes::new(),
            tick: 0,
        }
    }

    /// One period: the nodes' frames, then the node's tick, then the drives obey.
    pub fn step(&mut self) -> Outbox {
        for f in self.nodes.frames(self.tick) {
            self.node.on_frame(&f);
        }
        let out = self.node.tick();
        self.nodes.obey(&out);
        self.tick += 1;
        out
    }

    pub fn run_until(&mut self, state: State, max_ticks: u32) -> Outbox {
        for _ in 0..max_ticks {
            let out = self.step();
            if self.node.app.state() == state {
                return out;
            }
        }
        panic!(
            "not in {state:?} after {max_ticks} ticks, in {:?} ({:?})",
            self.node.app.state(),
            self.node.app.cause()
        );
    }

    pub fn mission(&mut self, m: MissionCommand) {
        let f = self.nodes.frame(Message::MissionCommand(m));
        self.node.on_frame(&f);
    }

    /// Through start-up into tracking the paper circle, past the first second.
    pub fn tracking() -> Self {
        Self::tracking_with(AppConfig::paper())
    }

    pub fn tracking_with(config: AppConfig) -> Self {
        let mut rig = Self {
            node: Node::new(config, Source::Defaults, "test rig"),
            nodes: Nodes::new(),
            tick: 0,
        };
        rig.run_until(State::Ready, 400);
        rig.mission(MissionCommand::Select(Trajectory::PaperCircle));
        rig.mission(MissionCommand::Start);
        rig.run_until(State::Tracking, 2);
        for _ in 0..1000 {
            assert_ne!(torques(&rig.step()), [0.0; 4]);
        }
        assert_eq!(
            rig.node.app.state(),
            State::Tracking,
            "{:?}",
            rig.node.app.cause()
        );
        rig
    }
}
