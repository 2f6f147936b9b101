//! The host node: starts the mission (its acceptance filter passes the controller's status
//! and the answers of its SDO server), and sends an emergency stop when the scenario says so:
//! can-protocol's EmergencyStop on FDCAN1 with native drives; with CiA 402 drives NMT stop-all
//! (000#0200) on both buses, which the drives obey without the controller. With a route, it
//! uploads it first through the node's SDO server as `ssmr-param route` does (the same
//! `firmware::stream::Streamer`), starts it once committed, and streams the rest as the node
//! makes room, until the scenario silences it. In velocity mode it selects the mode, starts
//! it and sends its script's set-points at the script's rate, until the scenario silences it.

use can_protocol::canopen::layout::Bus;
use can_protocol::canopen::NmtCommand;
use can_protocol::spec::id;
use can_protocol::{
    CanFrame, ControllerState, EmergencyStop, Message, MissionCommand, Node, Receiver, RxStats,
    Transmitter, VelocityCommand,
};

use controller_core::route::Segment;
use embedded_can::{Frame, Id, StandardId};
use firmware::stream::{StreamError, Streamer, Write, WriteError};

use super::DriveProfileKind;

/// A route the host uploads and streams.
pub struct RouteStream {
    segments: Vec<Segment>,
    streamer: Streamer,
    /// It stops streaming at this tracking time (the scenario's host that goes silent).
    pub silent_at_s: Option<f64>,
    /// Why the stream ended early, once it did.
    pub failed: Option<StreamError>,
}

/// A go-to-pose mission's goal, written to the node (0x2303) before its start.
pub struct GoalWrite {
    /// The write from its start (again after a lost answer), and as far as it got.
    start: Write,
    write: Write,
    /// When the outstanding request went, s.
    asked_at: Option<f64>,
    done: bool,
    /// Why the node refused it, once it did.
    pub failed: Option<WriteError>,
}

/// Velocity mode's script, as the host sends it.
pub struct SetpointStream {
    script: crate::scenario::Teleop,
    /// It sends nothing from this tracking time on (the scenario's host that goes silent).
    pub silent_at_s: Option<f64>,
    /// Tracking time of its next set-point, s.
    next_at: f64,
    /// Set-points sent.
    pub sent: u64,
}

impl SetpointStream {
    pub fn new(script: crate::scenario::Teleop, silent_at_s: Option<f64>) -> Self {
        Self {
            script,
            silent_at_s,
            next_at: 0.0,
            sent: 0,
        }
    }

    /// This period's set-point at tracking time `t`, if one is due.
    fn due(&mut self, t: f64, period: f64) -> Option<VelocityCommand> {
        if self.silent_at_s.is_some_and(|at| t >= at - period / 2.0)
            || t < self.next_at - period / 2.0
        {
            return None;
        }
        let sp = self.script.at(t)?;
        self.next_at += 1.0 / self.script.rate_hz;
        self.sent += 1;
        Some(VelocityCommand {
            v_mps: sp.v_mps as f32,
            w_radps: sp.w_radps as f32,
        })
    }
}

impl GoalWrite {
    /// The goal COG pose [x, y, theta] (m, rad).
    pub fn new(goal: [f32; 3]) -> Option<Self> {
        let bytes = firmware::mission::encode_goal(goal);
        let write = Write::new(firmware::od::ROUTE_GOAL, 0, &bytes)?;
        Some(Self {
            start: write,
            write,
            asked_at: None,
            done: false,
            failed: None,
        })
    }

    /// Whether the node has it.
    pub fn done(&self) -> bool {
        self.done
    }
}

impl RouteStream {
    /// The upload of `segments`, committed after the first [`firmware::stream::COMMIT_AFTER`],
    /// by a host that goes silent at tracking time `silent_at_s` (s) if given.
    pub fn new(segments: Vec<Segment>, silent_at_s: Option<f64>) -> Self {
        let streamer = Streamer::new(segments.len(), firmware::stream::COMMIT_AFTER);
        Self {
            segments,
            streamer,
            silent_at_s,
            failed: None,
        }
    }

    /// Segments the node took, as the host counted its answers.
    pub fn taken(&self) -> usize {
        self.streamer.taken() as usize
    }

    /// Whether its upload is committed.
    pub fn committed(&self) -> bool {
        self.streamer.committed()
    }

    /// Whether the whole route is streamed.
    pub fn done(&self) -> bool {
        self.streamer.done()
    }
}

/// The host: starts tracking once the controller reports Ready; sends an emergency stop when
/// the scenario says so.
pub struct HostNode {
    tx: Transmitter,
    rx: Receiver,
    started: bool,
    /// It sends an emergency stop at this tracking time (once: `None` after).
    pub emergency_stop_at_s: Option<f64>,
    /// It sends a reset at this tracking time.
    pub reset_at_s: Option<f64>,
    profile: DriveProfileKind,
    /// The route it uploads, if any: tracking starts only once it is committed.
    pub route: Option<RouteStream>,
    /// The goal pose it writes for a go-to-pose mission, if any: tracking starts once written.
    pub goal: Option<GoalWrite>,
    /// Velocity mode's set-points, if it drives the robot so.
    pub teleop: Option<SetpointStream>,
    /// Whether it starts the mission (not when another client does: `--route-client external`).
    pub starts: bool,
}

impl HostNode {
    pub fn new(profile: DriveProfileKind) -> Self {
        Self {
            profile,
            tx: Transmitter::default(),
            rx: Receiver::new(2),
            started: false,
            emergency_stop_at_s: None,
            reset_at_s: None,
            route: None,
            goal: None,
            teleop: None,
            starts: true,
        }
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx.stats()
    }

    /// Whether it has sent the start command.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Frames for this period (at `t_sim` s since power-up), each with its bus, appended to
    /// `out`, given the frames it saw on FDCAN1 (with CiA 402 drives its acceptance filter
    /// takes can-protocol's IDs 0x001-0x07F and the node's SDO answers only, not CANopen's NMT
    /// and the drives').
    pub fn tick(
        &mut self,
        seen: &[CanFrame],
        t_sim: f64,
        (tracking_t, period): (Option<f64>, f64),
        out: &mut Vec<(Bus, CanFrame)>,
    ) {
        let native = self.profile == DriveProfileKind::Native;
        let answers = firmware::od::SDO_ANSWER_ID;
        for f in seen {
            match f.id() {
                Id::Standard(s) if s.as_raw() == id::CONTROLLER_STATUS => {
                    if let Ok(r) = self.rx.receive(f) {
                        if let Message::ControllerStatus(s) = r.message {
                            self.on_status(s.state, out);
                        }
                    }
                }
                Id::Standard(s) if s == answers => self.on_answer(t_sim, f.data()),
                _ => {}
            }
        }
        self.write_goal(t_sim, out);
        self.stream(t_sim, tracking_t, out);
        if let Some(v) = self
            .teleop
            .as_mut()
            .zip(tracking_t)
            .and_then(|(s, t)| s.due(t, period))
        {
            let f = self.tx.encode::<CanFrame>(&Message::VelocityCommand(v));
            out.extend(f.ok().map(|f| (Bus::Fdcan1, f)));
        }
        if let (Some(at), Some(t)) = (self.reset_at_s, tracking_t) {
            if t >= at {
                self.reset_at_s = None;
                let f = self
                    .tx
                    .encode::<CanFrame>(&Message::MissionCommand(MissionCommand::Reset));
                out.extend(f.ok().map(|f| (Bus::Fdcan1, f)));
            }
        }
        if let (Some(at), Some(t)) = (self.emergency_stop_at_s, tracking_t) {
            if t >= at {
                self.emergency_stop_at_s = None;
                if native {
                    let stop = EmergencyStop { source: Node::Host };
                    let f = self.tx.encode::<CanFrame>(&Message::EmergencyStop(stop));
                    out.extend(f.ok().map(|f| (Bus::Fdcan1, f)));
                } else {
                    let stop_all = can_protocol::canopen::Message::Nmt {
                        command: NmtCommand::Stop,
                        node: None,
                    };
                    for bus in Bus::ALL {
                        let f = can_protocol::canopen::encode::<CanFrame>(&stop_all);
                        out.extend(f.ok().map(|f| (bus, f)));
                    }
                }
            }
        }
    }
}

impl HostNode {
    /// Again at each Ready status (10 Hz) until tracking, a start may be lost: Start, after
    /// Select(Route) with a route, once its upload is committed.
    fn on_status(&mut self, state: ControllerState, out: &mut Vec<(Bus, CanFrame)>) {
        if state != ControllerState::Ready || !self.starts {
            return;
        }
        use can_protocol::Trajectory;
        let select = match (&self.route, &self.goal) {
            (Some(r), _) if !r.streamer.committed() => return,
            (Some(_), _) => Some(MissionCommand::Select(Trajectory::Route)),
            (None, Some(g)) if !g.done => return,
            (None, Some(_)) => Some(MissionCommand::Select(Trajectory::GoToPose)),
            (None, None) if self.teleop.is_some() => {
                Some(MissionCommand::Select(Trajectory::Velocity))
            }
            (None, None) => None,
        };
        self.started = true;
        for c in select.into_iter().chain([MissionCommand::Start]) {
            let f = self.tx.encode::<CanFrame>(&Message::MissionCommand(c));
            out.extend(f.ok().map(|f| (Bus::Fdcan1, f)));
        }
    }

    /// An answer of the node's SDO server, to the goal's write or the route's streamer.
    fn on_answer(&mut self, t_sim: f64, data: &[u8]) {
        let Ok(a) = <[u8; 8]>::try_from(data) else {
            return;
        };
        if let Some(g) = self.goal.as_mut().filter(|g| g.asked_at.is_some()) {
            g.asked_at = None;
            match g.write.answer(&a) {
                Ok(done) => g.done = done,
                Err(e) => g.failed = Some(e),
            }
            return;
        }
        let Some(r) = self.route.as_mut().filter(|r| r.failed.is_none()) else {
            return;
        };
        if let Err(e) = r.streamer.answer(t_sim, &a) {
            r.failed = Some(e);
        }
    }

    /// The goal's next request (again after a lost answer, from its start), until written.
    fn write_goal(&mut self, t_sim: f64, out: &mut Vec<(Bus, CanFrame)>) {
        let Some(g) = self.goal.as_mut().filter(|g| !g.done && g.failed.is_none()) else {
            return;
        };
        if g.asked_at
            .is_some_and(|at| t_sim - at < firmware::stream::ANSWER_TIMEOUT_S)
        {
            return;
        }
        if g.asked_at.is_some() {
            // unanswered: the abort (the server drops the transfer), and from the start
            let abort = can_protocol::canopen::sdo_segments::abort(
                g.write.index(),
                0,
                can_protocol::canopen::SdoAbort::Timeout,
            );
            out.extend(sdo_frame(abort).map(|f| (Bus::Fdcan1, f)));
            (g.write, g.asked_at) = (g.start, None);
            return;
        }
        g.asked_at = Some(t_sim);
        out.extend(sdo_frame(g.write.request()).map(|f| (Bus::Fdcan1, f)));
    }

    /// The route's next request, while it streams.
    fn stream(&mut self, t_sim: f64, tracking_t: Option<f64>, out: &mut Vec<(Bus, CanFrame)>) {
        let Some(r) = self.route.as_mut().filter(|r| r.failed.is_none()) else {
            return;
        };
        if r.silent_at_s.zip(tracking_t).is_some_and(|(at, t)| t >= at) {
            return;
        }
        match r.streamer.request(t_sim, &r.segments) {
            Ok(Some(data)) => out.extend(sdo_frame(data).map(|f| (Bus::Fdcan1, f))),
            Ok(None) => {}
            Err(e) => r.failed = Some(e),
        }
    }
}

/// A request frame on the node's SDO channel.
fn sdo_frame(data: [u8; 8]) -> Option<CanFrame> {
    let id = StandardId::new(firmware::od::SDO_REQUEST_ID)?;
    CanFrame::new(id, &data)
}

impl Default for HostNode {
    fn default() -> Self {
        Self::new(DriveProfileKind::Native)
    }
}
