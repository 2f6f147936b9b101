//! The in-process CAN bus: arbitration by ID within the bus's bit budget per control period
//! (frames that do not fit wait for the next), the injected link faults (loss, corruption,
//! latency, jitter, a babbling node). The frames it puts on the wire go to the run's bus log.
//! `simulate_bus` runs the rig with the firmware node itself on it (`firmware::node::Node`: the
//! App and its dictionary, which sends the link health),
//! in lockstep: the same scenario and seed give the same bytes.
//!
//! One period starting at t: the simulated nodes send (feedback, pose, heartbeats, host) ->
//! the bus delivers what wins arbitration -> the firmware application takes its frames and
//! ticks -> its frames go on the bus -> the drives take theirs -> the plant integrates.
//!
//! `bus` is the bus itself; this module runs the rig and the firmware node on it.

mod bus;

pub use bus::{MemoryBus, Origin};

use can_protocol::CanFrame;

use crate::nodes::DriveProfileKind;
use crate::record::Keep;
use crate::report::{BusCounts, BusRun, Pacing};
use crate::rig::{ControllerView, Ending, Rig};
use crate::scenario::{Scenario, ScenarioError};
use crate::transport::link::LinkFaults;
use can_protocol::canopen::layout::Bus;
use can_protocol::{decode, Decoded, Message};
use firmware::node::Node;
use firmware::{App, Outbox, Sent, TrySend};

/// The interface names in the bus log: FDCAN1's bus, and FDCAN2's (CiA 402 drives only).
pub const IFACES: [&str; 2] = ["sim0", "sim1"];

/// The interface name of the native profile's one bus.
pub const IFACE: &str = IFACES[0];

/// The index of a bus in [`IFACES`], and of its socket in [`super::socketcan`]: FDCAN1's 0,
/// FDCAN2's 1.
pub(crate) fn index(bus: Bus) -> usize {
    match bus {
        Bus::Fdcan1 => 0,
        Bus::Fdcan2 => 1,
    }
}

/// Runs the scenario through the firmware application on the in-memory bus, every row and
/// frame kept in memory; `on_tick` is called every control period with the number of tracking
/// ticks done.
pub fn simulate_bus(
    sc: &Scenario,
    pacing: Pacing,
    on_tick: impl FnMut(u64),
) -> Result<BusRun, ScenarioError> {
    simulate_bus_with(sc, pacing, &Keep::memory(), on_tick)
}

/// [`simulate_bus`], keeping what `keep` says.
pub fn simulate_bus_with(
    sc: &Scenario,
    pacing: Pacing,
    keep: &Keep,
    mut on_tick: impl FnMut(u64),
) -> Result<BusRun, ScenarioError> {
    if sc.route.as_ref().is_some_and(|r| r.external) {
        return Err(ScenarioError(
            "in-process, --route-client external cannot be carried out: no other client is on the in-memory bus to upload and start the route; run over SocketCAN (--can) with the client on that bus, or drop --route-client".into(),
        ));
    }
    let mut rig = Rig::new(sc, keep)?;
    let mut clock =
        firmware_linux::clock::Clock::start(std::time::Duration::from_secs_f64(rig.period()));
    let mut overruns = 0u64;
    // commissioned over SDO and restarted on its store, as on a bench before the run
    let (set, commissioning) = super::commission::commission(&sc.node_params())?;
    let mut config = firmware::AppConfig::from_params(&set);
    config.controller.path = sc.trajectory;
    // the node with its dictionary, which sends the link health (nothing else talks to it)
    let mut node = Node::new(config, firmware::od::Source::Stored, "hil-sim in-process");
    let mut buses = memory_buses(sc);
    let mut babbling = false;
    let mut sent = vec![];
    // the application's frames of a period, kept from tick to tick (`App::tick` returns a new
    // outbox of 20 frames, copied out every period)
    let mut out = Outbox::default();
    while !rig
        .done()
        .map_err(|e| full_bus_said(e, &buses, sc.bus.bitrate_bps))?
    {
        let t_sim = rig.t_sim();
        rig.send(&mut sent);
        for &(b, fr) in &sent {
            if let Some(bus) = buses.get_mut(index(b)) {
                bus.send(t_sim, Origin::Simulator, fr);
            }
        }
        // The nodes' frames reach the controller.
        for bus in &mut buses {
            bus.start_period(t_sim, rig.period());
        }
        deliver(&mut buses, &mut rig, &mut node, t_sim);
        // The controller decides; its frames reach the drives in the same period (unless it
        // is dead).
        node.tick_into(&mut out);
        let commanded = transmit(sc, &mut node.app, &out, &mut buses, &rig);
        // (Late node frames go out now too: the controller has them for its next tick.)
        let t_cmd = t_sim + rig.period() / 2.0;
        deliver(&mut buses, &mut rig, &mut node, t_cmd);
        rig.observe(&view(&node.app, commanded), &mut on_tick)?;
        if let (false, Some(b), Some(bus)) = (babbling, rig.babbler(), buses.first_mut()) {
            bus.set_babbler(b);
            babbling = true;
        }
        rig.advance();
        if pacing == Pacing::Realtime {
            let late = clock.wait();
            overruns += u64::from(late.missed);
            node.app.record_overruns(late.missed);
        }
    }
    let counts = buses
        .iter()
        .map(|b| b.counts)
        .fold(BusCounts::default(), |a, b| a + b);
    let app = &node.app;
    let mut run = rig.finish(Ending {
        controller: Some(app.rx_stats()),
        state: app.state(),
        cause: app.cause(),
        bus: counts,
        clock: pacing,
        overruns,
        link: Some(crate::report::LinkReport::of(app.link())),
    })?;
    run.report.commissioning = Some(commissioning);
    Ok(run)
}

/// The drive profile's buses: the native drives' one, or FDCAN1's and FDCAN2's. The first
/// keeps the seed of the native runs; the second has its own.
fn memory_buses(sc: &Scenario) -> Vec<MemoryBus> {
    let used = match sc.drive_profile {
        DriveProfileKind::Native => 1,
        DriveProfileKind::Cia402 => 2,
    };
    let link = LinkFaults::of(&sc.faults);
    (0..used)
        .map(|k| {
            let mut bus = MemoryBus::new(sc.bus.bitrate_bps, link, sc.seed ^ (k as u64) << 32);
            bus.canopen = sc.drive_profile == DriveProfileKind::Cia402;
            bus
        })
        .collect()
}

/// The application's frames of this period (`out`) onto its buses, as the scenario's faults
/// allow at the rig's tracking time: none once the controller is dead, each
/// refused while its transmitters refuse. Returns the torque command that got through.
fn transmit(
    sc: &Scenario,
    app: &mut App,
    out: &Outbox,
    buses: &mut [MemoryBus],
    rig: &Rig,
) -> Option<[f32; 4]> {
    let (tt, t_sim) = (rig.tracking_t(), rig.t_sim());
    let f = &sc.faults;
    let dead = f.controller_dead.zip(tt).is_some_and(|(c, t)| t >= c.at_s);
    let refused = f
        .controller_tx_refused
        .zip(tt)
        .is_some_and(|(w, t)| t >= w.start_s && t < w.end_s);
    // a dead node sends nothing and counts nothing
    if dead {
        return None;
    }
    for (b, bus) in Bus::ALL.into_iter().zip(buses.iter_mut()) {
        let mut tx = ControllerTx {
            bus,
            t: t_sim,
            refuse: refused,
        };
        app.transmit(out, b, &mut tx);
    }
    if refused {
        return None;
    }
    match sc.drive_profile {
        DriveProfileKind::Cia402 => crate::nodes::cia402::rpdo_torques(out.frames()),
        DriveProfileKind::Native => out.frames().find_map(|fr| match decode(fr) {
            Ok(Decoded {
                message: Message::TorqueCommand(c),
                ..
            }) => Some(c.torque_nm),
            _ => None,
        }),
    }
}

/// What the simulator sees of the application after its tick: its state, its step, its
/// cursor on a route, and the torque command `commanded` that reached the bus.
fn view(app: &App, commanded: Option<[f32; 4]>) -> ControllerView<'_> {
    let step = app.last_step().map(|(m, d)| {
        let e_a_int = app
            .controller_state()
            .map_or(f32::NAN, |c| c.kinematic.e_a_int);
        (m, d, e_a_int)
    });
    ControllerView {
        state: app.state(),
        cause: app.cause(),
        commanded,
        step,
        steps_visible: true,
        route: app.route_progress(),
    }
}

/// The controller's transmit side on the in-memory bus: every frame queued, or every frame
/// refused while the scenario's `controller_tx_refused` window is open.
struct ControllerTx<'a> {
    bus: &'a mut MemoryBus,
    t: f64,
    refuse: bool,
}

impl TrySend for ControllerTx<'_> {
    fn try_send(&mut self, frame: &CanFrame) -> Sent {
        if self.refuse {
            return Sent::Refused;
        }
        self.bus.send(self.t, Origin::Controller, *frame);
        Sent::Queued
    }
}

/// A run that ends in an error (tracking never started) on a bus that was full at times says
/// so: frames that waited a period are the likely cause (a bit rate the schedule fits on
/// average but not in the periods where the 10 and 100 Hz frames join the cyclic ones).
fn full_bus_said(e: ScenarioError, buses: &[MemoryBus], bitrate_bps: f64) -> ScenarioError {
    let delayed: u64 = buses.iter().map(|b| b.counts.delayed).sum();
    if delayed == 0 {
        return e;
    }
    ScenarioError(format!(
        "{}; the bus was full at bus.bitrate_bps = {bitrate_bps}: {delayed} frames waited a control period",
        e.0
    ))
}

/// The frames on the wire of every bus up to `until`: to the bus log, to the application (not
/// its own), to the rig.
fn deliver(buses: &mut [MemoryBus], rig: &mut Rig, node: &mut Node, until: f64) {
    // (libm's round, twice a tick, was a percent of a run that logs no frames)
    let us = rig.logs_frames().then(|| (until * 1e6).round() as u64);
    for (bus, (b, iface)) in buses.iter_mut().zip(Bus::ALL.into_iter().zip(IFACES)) {
        for (origin, fr) in bus.transmit(until) {
            if let Some(us) = us {
                rig.log_frame(us, iface, fr);
            }
            if origin != Origin::Controller {
                node.on_frame(fr);
            }
            rig.receive(b, fr);
        }
    }
}
