//! The finished run: the report from what the rig saw and how the controller ended.

use super::{Ending, Rig};
use crate::arrival::ArrivalTally;
use crate::error::ScenarioError;
use crate::nodes::SimDrive;
use crate::report::{BusReport, BusRun, NodeFrames, UnaskedStop};
use crate::scenario::Expect;
use can_protocol::{ControllerState, RxStats};
use firmware::StopCause;

impl Rig<'_> {
    /// The finished run: the report from what the rig saw and how the controller ended.
    pub fn finish(self, end: Ending) -> Result<BusRun, ScenarioError> {
        let frames = self.node_frames(end.controller);
        let expected = self.sc.expected();
        let as_expected = self.as_expected(&end, expected);
        let events: Vec<(f64, serde_json::Value)> = self
            .events
            .iter()
            .map(|e| {
                let json = serde_json::to_value(e).map_err(|e| ScenarioError(e.to_string()))?;
                Ok((e.power_up_s, json))
            })
            .collect::<Result<_, ScenarioError>>()?;
        let mut recording = self.record.finish(&events)?;
        recording.summary.diverged = self.diverged;
        let unasked_stop = (!as_expected).then_some(UnaskedStop {
            state: end.state,
            cause: end.cause,
        });
        let report = BusReport {
            startup_s: self
                .tracking_start
                .map_or(f64::NAN, |s| s as f64 * self.period),
            final_state: end.state,
            unasked_stop,
            stop_cause: end.cause,
            time_to_zero_torque_s: self.first_fault.zip(self.zero_at).map(|(a, b)| b - a),
            stop: recording.stop,
            speed_clamped_frames: self.drives.iter().map(SimDrive::clamped_speeds).sum(),
            events: self.events,
            frames,
            bus: end.bus,
            clock: end.clock,
            overruns: end.overruns,
            controller_link: end.link,
            commissioning: None,
            node_sdo: (self.sdo.requests > 0).then_some(self.sdo),
            expected,
            arrival: self.arrival.as_ref().and_then(ArrivalTally::finish),
            teleop: self
                .teleop
                .as_ref()
                .map(|t| t.finish(self.host.teleop.as_ref().map_or(0, |s| s.sent))),
        };
        Ok(BusRun {
            rows: recording.rows,
            summary: recording.summary,
            report,
            candump: recording.candump,
            plots: recording.plots,
        })
    }
    /// Each node's frame counts: the controller's (when known), the drives', the host's.
    fn node_frames(&self, controller: Option<RxStats>) -> Vec<NodeFrames> {
        let mut frames = vec![];
        let row = |node: String, s: RxStats| NodeFrames {
            node,
            accepted: s.accepted,
            rejected: s.rejected(),
            lost: s.lost,
        };
        if let Some(c) = controller {
            frames.push(row("controller".into(), c));
        }
        frames.extend(
            self.drives
                .iter()
                .map(|n| row(format!("drive {}", n.drive().name()), n.rx_stats())),
        );
        frames.push(row("host".into(), self.host.rx_stats()));
        frames
    }

    /// Whether the run ended as the scenario `expected`: a stop it did not ask for is not.
    fn as_expected(&self, end: &Ending, expected: Expect) -> bool {
        match expected {
            Expect::Auto | Expect::Track => {
                end.state == ControllerState::Tracking
                    || self.first_fault.is_some()
                    || self.startup_fault
            }
            Expect::Arrive => end.state == ControllerState::Arrived,
            Expect::UnderrunStop => end.cause == Some(StopCause::RouteUnderrun),
            // over SocketCAN the cause is the node's: a braked stop after the silence
            Expect::DeadmanStop => match end.cause {
                Some(cause) => cause == StopCause::Deadman,
                None => self
                    .teleop
                    .as_ref()
                    .is_some_and(crate::teleop::TeleopTally::stopped_after_silence),
            },
        }
    }
}
