//! What a bus run reports beside the tracking summary (summary.json's `bus`): the events, the
//! frames each node took and refused, the bus's counts, the stop.

use can_protocol::{ControllerState, Drive, DriveFault, DriveState};
use firmware::StopCause;
use serde::Serialize;
use std::collections::BTreeMap;

use crate::log::Row;
use crate::metrics::Summary;
use crate::record::PlotRows;
use crate::stopping::StopReport;

/// Something that happened on the bus or to a node: `t` is tracking time (t = 0 at the first
/// tracking tick, the time of log.csv), `power_up_s` the time since the nodes powered up. In
/// summary.json `what` is flattened: `{"power_up_s": .., "t": .., "event": "controller", ..}`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    pub power_up_s: f64,
    pub t: Option<f64>,
    #[serde(flatten)]
    pub what: What,
}

/// The kinds of event, by the stable names summary.json gives them under `event`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum What {
    /// The controller's state changed (`cause`: why it stopped, in-process).
    Controller {
        from: ControllerState,
        to: ControllerState,
        cause: Option<StopCause>,
    },
    /// A drive's state or fault changed.
    Drive {
        drive: Drive,
        from: DriveState,
        to: DriveState,
        fault: DriveFault,
    },
    /// A fault the scenario injects, when its time comes.
    Injected { fault: Injected },
    /// An emergency-stop frame on the bus, from any node (the host, or `cansend`).
    EmergencyStopFrame,
    /// Every drive's torque set-point is zero, `after_fault_s` after the first fault.
    TorqueZero { after_fault_s: f64 },
    /// The route's upload is committed, `segments` on the node.
    RouteCommitted { segments: u32 },
    /// The host has streamed the whole route.
    RouteStreamed { segments: u32 },
    /// The route's stream ended early: the node refused `object` (segment `segment`, with
    /// `abort_code`), or did not answer.
    RouteStreamFailed {
        object: u16,
        segment: Option<u32>,
        abort_code: Option<u32>,
    },
    /// The node's route ran dry: it slows along what it holds (in-process: the node's cursor).
    RouteUnderrun,
}

/// The faults a scenario injects, as events name them (`"pose_dropout_starts"`,
/// `{"drive_silent": {"drive": "FR"}}`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Injected {
    DriveSilent {
        drive: Drive,
    },
    DriveOverCurrent {
        drive: Drive,
    },
    PoseDropoutStarts,
    PoseDropoutEnds,
    EmergencyStop,
    ControllerDies,
    /// The controller's transmitters start refusing every frame, and stop.
    ControllerTxRefusedStarts,
    ControllerTxRefusedEnds,
    Babbler {
        id: u16,
    },
    /// The host's reset (a recovery, not a fault).
    HostReset,
    /// The route's host stops streaming.
    HostSilent,
    DriveReboots {
        drive: Drive,
    },
    DriveHeartbeatLost {
        drive: Drive,
    },
    /// From power-up: the drive boots late.
    DriveBootsLate {
        drive: Drive,
        boot_at_s: f64,
    },
    /// From power-up: the drive refuses writes to this object.
    SdoRefused {
        drive: Drive,
        index: u16,
        sub: u8,
    },
}

/// The run left Tracking although nothing asked for it: the state, and the cause when known.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct UnaskedStop {
    pub state: ControllerState,
    pub cause: Option<StopCause>,
}

/// Frames each node received and dropped.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeFrames {
    pub node: String,
    pub accepted: u32,
    pub rejected: u32,
    pub lost: u32,
}

/// What the bus run adds to the tracking summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BusReport {
    /// Power-up to the first tracking tick, s.
    pub startup_s: f64,
    /// The controller's state at the end, and why it stopped if it did (in-process: over
    /// SocketCAN the cause is the node's own to report).
    pub final_state: ControllerState,
    pub stop_cause: Option<StopCause>,
    /// Set when the run ended otherwise than it expected (`expected`): out of Tracking although
    /// nothing asked for a stop (no injected fault had come, no emergency-stop frame was on the
    /// bus), not Arrived at its goal, not stopped by its underrun. The command line exits with
    /// 2 then.
    pub unasked_stop: Option<UnaskedStop>,
    /// First injected fault to the first period with every drive's torque set-point at zero, s.
    pub time_to_zero_torque_s: Option<f64>,
    /// The stop from the first fault (or emergency-stop frame) on, from the true motion.
    pub stop: Option<StopReport>,
    pub events: Vec<Event>,
    pub frames: Vec<NodeFrames>,
    /// Drive feedback frames whose speed was past its range, sent at the range end, flagged.
    pub speed_clamped_frames: u64,
    pub bus: BusCounts,
    pub clock: Pacing,
    /// Realtime only: periods that ended after their deadline.
    pub overruns: u64,
    /// In-process: what the controller node could not send or receive, and its buses.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_link: Option<LinkReport>,
    /// In-process: the scenario's set written to the node over SDO, saved and booted with,
    /// before the run (not part of `startup_s`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub commissioning: Option<crate::transport::commission::Commissioning>,
    /// The controller node's SDO channel on FDCAN1 (a route's upload and stream), from the
    /// frames on the wire (bus.log's 0x605 and 0x585 lines); null when none went.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub node_sdo: Option<SdoTraffic>,
    /// The outcome the run expected (`unasked_stop` is set when another came).
    pub expected: crate::scenario::Expect,
    /// The arrival at the goal and the hold after it, once the node declared Arrived.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arrival: Option<crate::arrival::ArrivalReport>,
    /// Velocity mode: each set-point's response, and the stop after the host fell silent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub teleop: Option<crate::teleop::TeleopReport>,
}

/// The frames of the controller node's SDO channel during a run, against its allowance of
/// `can_protocol::canopen::layout::NODE_SDO_ANSWERS_PER_S` (30) pairs a second: the node paces
/// its answers, and a client sends its next request once answered (one may wait unanswered).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SdoTraffic {
    pub requests: u64,
    pub answers: u64,
    /// Answers that are aborts.
    pub aborts: u64,
    /// The most answers in one whole second since power-up.
    pub busiest_second_answers: u64,
    /// The second being counted, and its answers so far.
    #[serde(skip)]
    second: (u64, u64),
}

impl SdoTraffic {
    /// A frame on the wire at `t_s` since power-up: counted if it is the node's SDO channel's.
    pub fn see(&mut self, t_s: f64, raw_id: u16, data: &[u8]) {
        if raw_id == firmware::od::SDO_REQUEST_ID {
            self.requests += 1;
        } else if raw_id == firmware::od::SDO_ANSWER_ID.as_raw() {
            self.answers += 1;
            self.aborts += u64::from(data.first() == Some(&0x80));
            let second = t_s.floor() as u64;
            if second != self.second.0 {
                self.second = (second, 0);
            }
            self.second.1 += 1;
            self.busiest_second_answers = self.busiest_second_answers.max(self.second.1);
        }
    }
}

/// The controller node's [`firmware::LinkCounts`], by name.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinkReport {
    /// Frames refused by a transmitter, and pushed out of a mailbox, per message.
    pub tx_refused: BTreeMap<&'static str, u32>,
    pub tx_pushed_out: BTreeMap<&'static str, u32>,
    pub outbox_overflows: u32,
    pub rx_overflows: u32,
    /// FDCAN1's and FDCAN2's error states and their history.
    pub buses: [firmware::link::BusHealth; 2],
    pub reset_cause: can_protocol::ResetCause,
}

impl LinkReport {
    pub fn of(l: &firmware::LinkCounts) -> Self {
        let by_name = |counts: &firmware::link::PerMessage| {
            firmware::Outgoing::ALL
                .iter()
                .zip(counts)
                .map(|(m, n)| (m.name(), *n))
                .collect()
        };
        Self {
            tx_refused: by_name(&l.tx.refused),
            tx_pushed_out: by_name(&l.tx.pushed_out),
            outbox_overflows: l.outbox_overflows,
            rx_overflows: l.rx_overflows,
            buses: l.buses,
            reset_cause: l.reset_cause,
        }
    }

    /// Every count added up: zero when the node lost nothing.
    pub fn total(&self) -> u64 {
        let sum = |m: &BTreeMap<&str, u32>| m.values().map(|n| u64::from(*n)).sum::<u64>();
        let bus_off: u64 = self.buses.iter().map(|b| u64::from(b.bus_off_events)).sum();
        sum(&self.tx_refused)
            + sum(&self.tx_pushed_out)
            + u64::from(self.outbox_overflows)
            + u64::from(self.rx_overflows)
            + bus_off
    }
}

impl BusReport {
    /// The first fault (or emergency-stop frame) to the controller leaving Tracking, s: how
    /// long the stop took to be decided. `None` without a stop or if it never left Tracking.
    pub fn stop_decided_after_s(&self) -> Option<f64> {
        let left = self
            .events
            .iter()
            .find(|e| {
                matches!(
                    e.what,
                    What::Controller {
                        from: ControllerState::Tracking,
                        ..
                    }
                )
            })
            .and_then(|e| e.t)?;
        Some(left - self.stop.as_ref()?.from_t_s)
    }
}

/// summary.json of a bus run: the tracking summary and, under `bus`, the report.
#[derive(Serialize)]
pub struct BusSummary<'a> {
    #[serde(flatten)]
    pub tracking: &'a Summary,
    pub bus: &'a BusReport,
}

/// A finished bus run.
pub struct BusRun {
    /// Every row, when asked for ([`crate::record::Keep::all_in_memory`]).
    pub rows: Vec<Row>,
    pub summary: Summary,
    pub report: BusReport,
    /// Every frame on the bus, candump format, when asked for (else it is in bus.log).
    pub candump: String,
    pub plots: PlotRows,
}

/// How simulated time advances (`--clock`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// A period ends when the controller's command for it has been delivered: deterministic.
    Lockstep,
    /// A period ends at its wall-clock deadline; a late one is an overrun.
    Realtime,
}

/// Counts of what the bus did to frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct BusCounts {
    pub sent: u64,
    pub dropped: u64,
    /// Frames delivered with a bit flipped (can-protocol's frames, for their CRC to catch).
    pub corrupted: u64,
    /// CANopen frames hit by a bit error, which CAN caught and sent again (an error frame and
    /// the frame's bits once more).
    pub retransmitted: u64,
    pub babbled: u64,
    /// Times a frame had to wait for the next period, the bus being full.
    pub delayed: u64,
    /// Frames replaced in their mailbox by a newer one before they could go out.
    pub overwritten: u64,
}

impl std::ops::Add for BusCounts {
    type Output = Self;

    /// Two buses' counts together.
    fn add(self, o: Self) -> Self {
        Self {
            sent: self.sent + o.sent,
            dropped: self.dropped + o.dropped,
            corrupted: self.corrupted + o.corrupted,
            retransmitted: self.retransmitted + o.retransmitted,
            babbled: self.babbled + o.babbled,
            delayed: self.delayed + o.delayed,
            overwritten: self.overwritten + o.overwritten,
        }
    }
}
