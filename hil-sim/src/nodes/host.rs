//! The host node: starts the mission, and sends an emergency stop when the scenario says so.

use can_protocol::{
    CanFrame, ControllerState, EmergencyStop, Message, MissionCommand, Node, Receiver, RxStats,
    Transmitter,
};

/// The host: starts tracking once the controller reports Ready; sends an emergency stop when
/// the scenario says so.
pub struct HostNode {
    tx: Transmitter,
    rx: Receiver,
    started: bool,
    pub emergency_stop_at_s: Option<f64>,
    stopped: bool,
}

impl HostNode {
    pub fn new() -> Self {
        Self {
            tx: Transmitter::default(),
            rx: Receiver::new(2),
            started: false,
            emergency_stop_at_s: None,
            stopped: false,
        }
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx.stats()
    }

    /// Whether it has sent the start command.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Frames for this period, given the frames it saw.
    pub fn tick(&mut self, seen: &[CanFrame], tracking_t: Option<f64>) -> Vec<CanFrame> {
        let mut out = vec![];
        for f in seen {
            if let Ok(r) = self.rx.receive(f) {
                if let Message::ControllerStatus(s) = r.message {
                    if s.state == ControllerState::Ready && !self.started {
                        self.started = true;
                        out.extend(
                            self.tx
                                .encode::<CanFrame>(&Message::MissionCommand(MissionCommand::Start))
                                .ok(),
                        );
                    }
                }
            }
        }
        if let (Some(at), Some(t)) = (self.emergency_stop_at_s, tracking_t) {
            if t >= at && !self.stopped {
                self.stopped = true;
                let stop = EmergencyStop { source: Node::Host };
                out.extend(
                    self.tx
                        .encode::<CanFrame>(&Message::EmergencyStop(stop))
                        .ok(),
                );
            }
        }
        out
    }
}

impl Default for HostNode {
    fn default() -> Self {
        Self::new()
    }
}
