//! The robot on a real SocketCAN interface (vcan0, or can0 with a USB adapter): the simulated
//! nodes and the plant on one side, the controller node (the board, or `firmware-host`) on
//! the other. The same nodes, codec and log as in-process; the injected link faults act on the
//! frames the simulator sends and receives.
//!
//! Lockstep: each period waits for the controller's torque command before the plant advances,
//! so simulated time follows the controller's clock. Realtime: each period sleeps to its
//! absolute deadline and takes whatever arrived; a late period is counted as an overrun.

use std::io::ErrorKind;
use std::time::{Duration, Instant};

use can_protocol::canopen::{self, NodeId};
use can_protocol::{decode, CanFrame, ControllerState, Decoded, Drive, Message};
use firmware_linux::clock::Clock;
use socketcan::{EmbeddedFrame, Socket};

use crate::nodes::cia402::rpdo_torques;
use crate::nodes::DriveProfileKind;
use crate::record::Keep;
use crate::report::{BusCounts, BusRun, Pacing};
use crate::rig::{ControllerView, Ending, Rig};
use crate::rng::Rng;
use crate::scenario::{Scenario, ScenarioError};
use crate::transport::link::{caught_by_can, flip_bit};
use crate::transport::memory::index;
use can_protocol::canopen::layout::Bus;

/// How long a lockstep period waits for the controller's command.
const LOCKSTEP_TIMEOUT: Duration = Duration::from_millis(100);
/// Lockstep periods in a row without a command after which there is no controller to wait for.
const LOCKSTEP_GIVE_UP: u32 = 10;

fn from_socket(f: &socketcan::CanFrame) -> Option<CanFrame> {
    match f {
        socketcan::CanFrame::Error(_) => None,
        socketcan::CanFrame::Remote(r) => CanFrame::new_remote(r.id(), r.dlc()),
        socketcan::CanFrame::Data(d) => CanFrame::new(d.id(), d.data()),
    }
}

fn to_socket(f: &CanFrame) -> Option<socketcan::CanFrame> {
    socketcan::CanFrame::new(f.id(), f.data())
}

/// What [`serve_drive`] saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DriveServed {
    pub frames_in: u64,
    pub frames_out: u64,
    /// Its NMT state and CiA 402 state at the end, by name.
    pub nmt: &'static str,
    pub state: &'static str,
}

/// One emulated CiA 402 drive (node `node`, as `drive`'s wheel, at rest) on `iface` for
/// `seconds` of wall clock at 1 kHz: whatever master is on the bus configures and drives it.
/// For checking our drive against a CANopen master we did not write.
pub fn serve_drive(iface: &str, node: NodeId, seconds: f64) -> Result<DriveServed, ScenarioError> {
    use crate::nodes::cia402::Cia402DriveNode;
    let socket = firmware_linux::socket::open(iface).map_err(ScenarioError)?;
    let period = 1e-3;
    let mut d = Cia402DriveNode::new(
        Drive::Fl,
        node,
        crate::world::drive::DriveParams::DEFAULT,
        0.0,
    );
    let mut clock = Clock::start(Duration::from_secs_f64(period));
    let start = Instant::now();
    let mut served = DriveServed::default();
    let mut out = vec![];
    while start.elapsed().as_secs_f64() < seconds {
        let t = start.elapsed().as_secs_f64();
        while let Ok(frame) = socket.read_frame() {
            if let Some(f) = from_socket(&frame) {
                served.frames_in += 1;
                d.on_frame(&f, t);
            }
        }
        d.tick(t, period, 0.0, &mut out);
        for f in out.drain(..) {
            if to_socket(&f).is_some_and(|frame| socket.write_frame(&frame).is_ok()) {
                served.frames_out += 1;
            }
        }
        clock.wait();
    }
    served.nmt = match d.nmt {
        Some(can_protocol::canopen::NmtState::Operational) => "Operational",
        Some(can_protocol::canopen::NmtState::Stopped) => "Stopped",
        Some(_) => "PreOperational",
        None => "NotBooted",
    };
    served.state = match d.state {
        can_protocol::canopen::cia402::State::OperationEnabled => "OperationEnabled",
        can_protocol::canopen::cia402::State::Fault => "Fault",
        _ => "NotEnabled",
    };
    Ok(served)
}

/// The buses a drive profile uses, in [`Bus::ALL`]'s order: the native drives' one, the CiA
/// 402 drives' FDCAN1 and FDCAN2.
pub fn buses_of(profile: DriveProfileKind) -> &'static [Bus] {
    match profile {
        DriveProfileKind::Native => &Bus::ALL[..1],
        DriveProfileKind::Cia402 => &Bus::ALL,
    }
}

/// That `ifaces` are one interface per bus of `profile`; the error names the flag to add or
/// drop.
pub fn check_ifaces(profile: DriveProfileKind, ifaces: &[&str]) -> Result<(), String> {
    let buses = buses_of(profile);
    if ifaces.len() == buses.len() {
        return Ok(());
    }
    let (name, fix) = match profile {
        DriveProfileKind::Native => ("native", "drop --can2"),
        DriveProfileKind::Cia402 => (
            "cia402",
            "give FDCAN2's bus (FR and RR) with --can2, for example vcan1",
        ),
    };
    Err(format!(
        "drive_profile = {name} has {} bus(es) but {} interface(s) were given ({}): {fix}",
        buses.len(),
        ifaces.len(),
        ifaces.join(", "),
    ))
}

/// The controller's frames of one period, as the simulator reads them.
#[derive(Default)]
struct Period {
    /// The native torque command, or the four drives' RPDO1 torques.
    commanded: Option<[f32; 4]>,
    /// The CiA 402 master's RPDOs of the period.
    rpdos: Vec<CanFrame>,
    /// A SYNC seen on each bus (the CiA 402 master sends it last, after the RPDOs).
    synced: [bool; 2],
}

impl Period {
    /// Whether the controller's period is complete: the native torque command, or a SYNC on
    /// every bus.
    fn done(&self, buses: &[Bus]) -> bool {
        match buses.len() {
            1 => self.commanded.is_some(),
            _ => buses.iter().all(|b| self.synced[index(*b)]),
        }
    }
}

/// What of `sc` a run over SocketCAN cannot carry out, each as its key and why: what only the
/// in-process bus models (its bit rate, the link's latency, the controller's own transmitters
/// and death), what the controller node's master configures itself, and an outcome this side
/// of the bus cannot see. Checked before a socket is opened.
pub fn cannot_carry_out(sc: &Scenario) -> Vec<String> {
    let f = &sc.faults;
    let default_bus = crate::scenario::BusSection::DEFAULT;
    [
        (
            sc.bus.bitrate_bps != default_bus.bitrate_bps,
            "bus.bitrate_bps: the interface has its own (ip link set IFACE type can bitrate N; a vcan has none)",
        ),
        (
            f.latency_s != 0.0 || f.jitter_s != 0.0,
            "faults.latency_s and faults.jitter_s: frames here cross the kernel's bus as they are sent; delay them with a qdisc (tc qdisc add dev IFACE root netem delay 2ms 1ms) or run in-process",
        ),
        (
            sc.on_lost_controller != Default::default(),
            "on_lost_controller: the controller node's master writes it to the drives; on a real bus give it there (firmware-host --on-lost-controller torque-off)",
        ),
        (
            f.controller_tx_refused.is_some(),
            "faults.controller_tx_refused: only in-process; on a real bus, shrink the node's transmit queue (ip link set IFACE txqueuelen 1) or take the other nodes off it",
        ),
        (
            f.controller_dead.is_some(),
            "faults.controller_dead: only in-process; on a real bus, stop the controller node",
        ),
        (
            sc.expected() == crate::scenario::Expect::UnderrunStop,
            "expect = \"underrun-stop\" (a route whose host falls silent expects it): the stop cause is the node's own (0x2200:2), which this run does not see, so it could not tell that stop from another; run it in-process",
        ),
    ]
    .into_iter()
    .filter(|(set, _)| *set)
    .map(|(_, why)| why.to_string())
    .collect()
}

/// Runs the scenario against the controller node on `ifaces`, one SocketCAN interface per bus
/// of the drive profile ([`buses_of`]): the native drives' one, or FDCAN1's and FDCAN2's.
pub fn simulate_socket(
    sc: &Scenario,
    ifaces: &[&str],
    pacing: Pacing,
    keep: &Keep,
    mut on_tick: impl FnMut(u64),
) -> Result<BusRun, ScenarioError> {
    check_ifaces(sc.drive_profile, ifaces).map_err(ScenarioError)?;
    let refused = cannot_carry_out(sc);
    if !refused.is_empty() {
        return Err(ScenarioError(format!(
            "over SocketCAN ({}) this run cannot carry out {}",
            ifaces.join(", "),
            refused.join("; ")
        )));
    }
    let mut wire = Wire::open(sc, ifaces)?;
    let mut rig = Rig::new(sc, keep)?;
    let mut clock = Clock::start(Duration::from_secs_f64(rig.period()));
    let mut babble_due = None;
    let mut overruns = 0u64;
    let mut silent_periods = 0u32;
    let mut outgoing = vec![];
    while !rig.done()? {
        let t_sim = rig.t_sim();
        rig.send(&mut outgoing);
        if let Some(b) = rig.babbler() {
            let due = babble_due.get_or_insert(b.start_s);
            let frames = b.frames(due, t_sim + rig.period(), &mut wire.rng);
            wire.counts.babbled += frames.len() as u64;
            outgoing.extend(frames.into_iter().map(|(_, f)| (Bus::Fdcan1, f)));
        }
        wire.write(&mut rig, &mut outgoing);
        if pacing == Pacing::Realtime {
            overruns += u64::from(clock.wait().missed);
        }
        let period = wire.read_period(&mut rig, pacing)?;
        silent_periods = if period.done(wire.buses) {
            0
        } else {
            silent_periods + 1
        };
        if pacing == Pacing::Lockstep && silent_periods >= LOCKSTEP_GIVE_UP {
            return Err(no_controller(sc.drive_profile, ifaces));
        }
        let commanded = period.commanded;
        // Tracking starts with the first torque command after the host's start: the status
        // would tell only up to 100 ms later.
        let first_command = commanded.is_some_and(|tau| tau.iter().any(|t| *t != 0.0));
        if rig.host.started() && rig.tracking_t().is_none() && first_command {
            wire.state = ControllerState::Tracking;
        }
        let view = ControllerView {
            state: wire.state,
            cause: None,
            commanded,
            step: None,
            steps_visible: false,
            route: None,
        };
        rig.observe(&view, &mut on_tick)?;
        rig.advance();
    }
    rig.finish(Ending {
        controller: None,
        state: wire.state,
        cause: None,
        bus: wire.counts,
        clock: pacing,
        overruns,
        link: None,
    })
}

/// A lockstep run's end when no controller answers on `ifaces`.
fn no_controller(profile: DriveProfileKind, ifaces: &[&str]) -> ScenarioError {
    let (awaited, flag) = match profile {
        DriveProfileKind::Native => ("torque command", ""),
        DriveProfileKind::Cia402 => ("SYNC", " --drive-profile cia402"),
    };
    ScenarioError(format!(
        "no {awaited} on {} for {LOCKSTEP_GIVE_UP} periods of {} ms: is the controller node \
         (the board or firmware-host{flag}) running?",
        ifaces.join(" and "),
        LOCKSTEP_TIMEOUT.as_millis(),
    ))
}

/// The simulator's side of the SocketCAN wire: a socket per bus, the link faults injected on
/// the frames it writes and reads, what it has counted, and the controller's state as its
/// frames tell it.
struct Wire<'a> {
    sc: &'a Scenario,
    ifaces: &'a [&'a str],
    buses: &'static [Bus],
    sockets: Vec<socketcan::CanSocket>,
    rng: Rng,
    counts: BusCounts,
    start: Instant,
    state: ControllerState,
}

impl<'a> Wire<'a> {
    fn open(sc: &'a Scenario, ifaces: &'a [&'a str]) -> Result<Self, ScenarioError> {
        let sockets = ifaces
            .iter()
            .map(|iface| {
                firmware_linux::socket::open(iface)
                    .map_err(|e| ScenarioError(format!("{e}; or run in-process without --can")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            sc,
            ifaces,
            buses: buses_of(sc.drive_profile),
            sockets,
            rng: Rng::new(sc.seed ^ 0x50C),
            counts: BusCounts::default(),
            start: Instant::now(),
            state: ControllerState::Boot,
        })
    }

    /// Microseconds since the run started, for the bus log.
    fn stamp(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// The simulated nodes' frames of this period (drained from `outgoing`) onto their buses,
    /// less those the drop rate loses.
    fn write(&mut self, rig: &mut Rig, outgoing: &mut Vec<(Bus, CanFrame)>) {
        for (bus, f) in outgoing.drain(..) {
            if self.rng.uniform() < self.sc.faults.drop_rate {
                self.counts.dropped += 1;
                continue;
            }
            let k = index(bus);
            let (Some(socket), Some(frame)) = (self.sockets.get(k), to_socket(&f)) else {
                continue;
            };
            if socket.write_frame(&frame).is_ok() {
                self.counts.sent += 1;
                rig.log_frame(self.stamp(), self.ifaces[k], &f);
                rig.sent(bus, &f);
            }
        }
    }

    /// What the controller sends this period: every frame waiting, and in lockstep until its
    /// period is complete or [`LOCKSTEP_TIMEOUT`] has passed.
    fn read_period(&mut self, rig: &mut Rig, pacing: Pacing) -> Result<Period, ScenarioError> {
        let mut period = Period::default();
        let deadline = Instant::now() + LOCKSTEP_TIMEOUT;
        loop {
            let mut read_any = false;
            for k in 0..self.sockets.len() {
                let Some(socket) = self.sockets.get(k) else {
                    continue;
                };
                let frame = match socket.read_frame() {
                    Ok(frame) => frame,
                    Err(e) if e.kind() == ErrorKind::WouldBlock => continue,
                    Err(e) => {
                        let iface = self.ifaces[k];
                        return Err(ScenarioError(format!("reading {iface}: {e}")));
                    }
                };
                read_any = true;
                if let Some(f) = from_socket(&frame) {
                    self.take(rig, k, f, &mut period);
                }
            }
            if !read_any {
                let lockstep_wait = pacing == Pacing::Lockstep && !period.done(self.buses);
                if !lockstep_wait || Instant::now() > deadline {
                    break;
                }
                std::thread::sleep(Duration::from_micros(50));
            }
        }
        if self.sc.drive_profile == DriveProfileKind::Cia402 {
            period.commanded = rpdo_torques(period.rpdos.iter());
        }
        Ok(period)
    }

    /// A frame read on the `k`-th bus: logged, corrupted at the scenario's rate, given to the
    /// rig, and noted in `period` when it is the controller's command, SYNC or status.
    fn take(&mut self, rig: &mut Rig, k: usize, mut f: CanFrame, period: &mut Period) {
        let (bus, cia402) = (
            self.buses[k],
            self.sc.drive_profile == DriveProfileKind::Cia402,
        );
        rig.log_frame(self.stamp(), self.ifaces[k], &f);
        if self.rng.uniform() < self.sc.faults.corrupt_rate {
            // (the frame CAN sends again is the one read here: no time on a real bus to model)
            if caught_by_can(cia402, &f) {
                self.counts.retransmitted += 1;
            } else {
                f = flip_bit(&f, &mut self.rng);
                self.counts.corrupted += 1;
            }
        }
        rig.receive(bus, &f);
        if cia402 {
            match canopen::decode(&f) {
                Ok(canopen::Message::Sync) => period.synced[k] = true,
                Ok(canopen::Message::Rpdo(..)) => period.rpdos.push(f),
                _ => {}
            }
        }
        match decode(&f) {
            Ok(Decoded {
                message: Message::TorqueCommand(c),
                ..
            }) if bus == Bus::Fdcan1 => period.commanded = Some(c.torque_nm),
            // The 10 Hz status lags; once tracking is seen, Ready is stale.
            Ok(Decoded {
                message: Message::ControllerStatus(s),
                ..
            }) if !(self.state == ControllerState::Tracking
                && s.state == ControllerState::Ready) =>
            {
                self.state = s.state;
            }
            _ => {}
        }
    }
}
