//! The host node: starts the mission (its acceptance filter passes the controller's status
//! alone), and sends an emergency stop when the scenario says so:
//! can-protocol's EmergencyStop on FDCAN1 with native drives; with CiA 402 drives NMT stop-all
//! (000#0200) on both buses, which the drives obey without the controller.

use can_protocol::canopen::layout::Bus;
use can_protocol::canopen::NmtCommand;
use can_protocol::spec::id;
use can_protocol::{
    CanFrame, ControllerState, EmergencyStop, Message, MissionCommand, Node, Receiver, RxStats,
    Transmitter,
};

use embedded_can::{Frame, Id};

use super::DriveProfileKind;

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
        }
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx.stats()
    }

    /// Whether it has sent the start command.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Frames for this period, each with its bus, appended to `out`, given the frames it saw
    /// on FDCAN1 (with CiA 402 drives its acceptance filter takes can-protocol's IDs
    /// 0x001-0x07F only, not CANopen's NMT and 0x080 and up).
    pub fn tick(
        &mut self,
        seen: &[CanFrame],
        tracking_t: Option<f64>,
        out: &mut Vec<(Bus, CanFrame)>,
    ) {
        let native = self.profile == DriveProfileKind::Native;
        // its acceptance filter: the controller's status is all it acts on
        for f in seen
            .iter()
            .filter(|f| matches!(f.id(), Id::Standard(s) if s.as_raw() == id::CONTROLLER_STATUS))
        {
            if let Ok(r) = self.rx.receive(f) {
                if let Message::ControllerStatus(s) = r.message {
                    // again at each Ready status (10 Hz) until tracking: a start may be lost
                    if s.state == ControllerState::Ready {
                        self.started = true;
                        out.extend(
                            self.tx
                                .encode::<CanFrame>(&Message::MissionCommand(MissionCommand::Start))
                                .ok()
                                .map(|f| (Bus::Fdcan1, f)),
                        );
                    }
                }
            }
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

impl Default for HostNode {
    fn default() -> Self {
        Self::new(DriveProfileKind::Native)
    }
}
