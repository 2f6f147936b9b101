//! The robot on a CAN bus, in one process and in lockstep: four emulated drives, the pose
//! sensor and the host exchange frames over the in-memory bus with the firmware application
//! itself (`firmware::App`), and the plant advances one control period once the controller's
//! command for it has been delivered. Deterministic: the same scenario and seed give the same
//! bytes.
//!
//! One period starting at t: the simulated nodes send (feedback, pose, heartbeats, host) ->
//! the bus delivers what wins arbitration -> the firmware application takes its frames and
//! ticks -> its frames go on the bus -> the drives take theirs -> the plant integrates.

use can_protocol::{decode, CanFrame, ControllerState, Drive, DriveFault, Message, RxStats};
use controller_core::trajectory::reference;
use firmware::{App, AppConfig};
use serde::Serialize;

use crate::bus::{Babbler, BusCounts, LinkFaults, MemoryBus, Origin};
use crate::drive::DriveParams;
use crate::metrics::{summarize, Summary};
use crate::nodes::{DriveNode, HostNode, PoseSensorNode, PoseSensorParams};
use crate::rng::Rng;
use crate::scenario::{FaultSection, Scenario, ScenarioError};
use crate::sim::{integrate, plant_of, Row};

/// Something that happened on the bus or to a node: `t` is tracking time (t = 0 at the first
/// tracking tick, the time of log.csv), `power_up_s` the time since the nodes powered up.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    pub power_up_s: f64,
    pub t: Option<f64>,
    pub what: String,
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
    /// The controller's state at the end, and why it stopped if it did.
    pub final_state: String,
    pub stop_cause: Option<String>,
    /// First injected fault to the first period with every drive's torque set-point at zero, s.
    pub time_to_zero_torque_s: Option<f64>,
    pub events: Vec<Event>,
    pub frames: Vec<NodeFrames>,
    pub bus: BusCounts,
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
    pub rows: Vec<Row>,
    pub summary: Summary,
    pub report: BusReport,
    /// Every frame on the bus, candump format.
    pub candump: String,
}

fn link_faults(f: &FaultSection) -> (LinkFaults, Option<Babbler>) {
    let link = LinkFaults {
        drop_rate: f.drop_rate,
        corrupt_rate: f.corrupt_rate,
        latency_s: f.latency_s,
        jitter_s: f.jitter_s,
    };
    let babbler = (f.babbler_rate_hz > 0.0).then_some(Babbler {
        id: f.babbler_id,
        rate_hz: f.babbler_rate_hz,
        start_s: f.babbler_start_s,
        end_s: f.babbler_end_s,
    });
    (link, babbler)
}

/// The interface name in the bus log.
pub const IFACE: &str = "sim0";

/// Longest start-up allowed before the run is declared failed, s.
const STARTUP_LIMIT_S: f64 = 5.0;

/// Runs the scenario through the firmware application on the in-memory bus; `on_tick` is
/// called every control period with the number of tracking ticks done.
pub fn simulate_bus(sc: &Scenario, mut on_tick: impl FnMut(u64)) -> Result<BusRun, ScenarioError> {
    sc.validate()?;
    let f = &sc.faults;
    let period = 1.0 / sc.control_rate_hz;
    let h = period / sc.plant_steps_per_tick as f64;
    let mut app_config = AppConfig::paper();
    app_config.controller = sc.controller_config()?;
    let mut app = App::new(app_config);
    let mut plant = plant_of(sc);
    let mut rng = Rng::new(sc.seed);
    let (link, babbler) = link_faults(f);
    // The babbler is armed with the other faults when tracking starts.
    let mut bus = MemoryBus::new(sc.bus.bitrate_bps, link, sc.seed);
    let mut drives = [Drive::Fl, Drive::Rl, Drive::Fr, Drive::Rr]
        .map(|d| DriveNode::new(d, sc.bus.drive_watchdog_s));
    let silent = FaultSection::drive("drive_silent", &f.drive_silent)?;
    let faulty = FaultSection::drive("drive_fault", &f.drive_fault)?;
    let mut pose_sensor = PoseSensorNode::new(PoseSensorParams {
        rate_hz: sc.bus.pose_rate_hz,
        latency_s: sc.bus.pose_latency_s,
    });
    let mut host = HostNode::new();
    if f.emergency_stop {
        host.emergency_stop_at_s = Some(f.emergency_stop_at_s);
    }
    let ticks = (sc.duration_s * sc.control_rate_hz).round() as u64;
    let mut rows = Vec::with_capacity(ticks as usize);
    let mut events = vec![];
    // Injected faults in tracking time, announced as events when their time comes.
    let mut scheduled: Vec<(f64, String)> = vec![];
    if let Some(dr) = silent {
        scheduled.push((
            f.drive_silent_at_s,
            format!("injected: drive {} goes silent", dr.name()),
        ));
    }
    if let Some(dr) = faulty {
        scheduled.push((
            f.drive_fault_at_s,
            format!("injected: drive {} over-current fault", dr.name()),
        ));
    }
    if f.pose_dropout_end_s > f.pose_dropout_start_s {
        scheduled.push((
            f.pose_dropout_start_s,
            "injected: pose dropout starts".into(),
        ));
        scheduled.push((f.pose_dropout_end_s, "injected: pose dropout ends".into()));
    }
    if f.emergency_stop {
        scheduled.push((
            f.emergency_stop_at_s,
            "injected: the host sends an emergency stop".into(),
        ));
    }
    if let Some(b) = babbler {
        scheduled.push((
            b.start_s,
            format!("injected: a node babbles on ID {:#05x}", b.id),
        ));
    }
    let mut tracking_start: Option<u64> = None;
    let mut first_fault: Option<f64> = None;
    let mut zero_at: Option<f64> = None;
    let mut last_state = app.state();
    let mut drive_states = drives.each_ref().map(|d| (d.state, d.fault));
    let mut to_host = vec![];
    let d = sc.vehicle.d;
    let status_every = ((0.1 / period).round() as u64).max(1);
    let mut k: u64 = 0;
    loop {
        let t_sim = k as f64 * period;
        let tracking_ticks = tracking_start.map(|s| k - s);
        let t = tracking_ticks.map(|n| n as f64 * period);
        if tracking_ticks.is_some_and(|n| n >= ticks) {
            break;
        }
        if tracking_start.is_none() && t_sim > STARTUP_LIMIT_S {
            return Err(ScenarioError(format!(
                "the controller did not start tracking within {STARTUP_LIMIT_S} s (state {}, {:?})",
                app.state().name(),
                app.cause()
            )));
        }
        if let Some(tt) = t {
            for (at, what) in scheduled
                .iter()
                .filter(|(at, _)| (tt - at).abs() < period / 2.0)
            {
                events.push(Event {
                    power_up_s: t_sim,
                    t: Some(*at),
                    what: what.clone(),
                });
                first_fault.get_or_insert(*at);
            }
        }
        let log_us = (t_sim * 1e6).round() as u64;
        // The simulated nodes send.
        // Heartbeats at 10 Hz, each node at its own phase (as independent nodes would be):
        // drives at 10, 30, 50, 70 ms, the pose sensor at 90 ms of every 100 ms.
        let status =
            |slot: u64| (k + status_every - slot * status_every / 10).is_multiple_of(status_every);
        let s = plant.state;
        for ((node, phi), slot) in drives.iter_mut().zip(s.phi).zip([1, 3, 5, 7]) {
            for fr in node.tick(t_sim, period, phi, status(slot), &sc.drive) {
                bus.send(t_sim, Origin::Simulator, fr);
            }
        }
        for fr in pose_sensor.tick(t_sim, &s, &sc.noise, &mut rng, status(9)) {
            bus.send(t_sim, Origin::Simulator, fr);
        }
        for fr in host.tick(&to_host, t) {
            bus.send(t_sim, Origin::Simulator, fr);
        }
        to_host.clear();
        // The nodes' frames reach the controller.
        bus.start_period(t_sim, period);
        for (origin, fr) in bus.transmit(t_sim, log_us, IFACE) {
            deliver(
                origin,
                &fr,
                &mut app,
                &mut drives,
                &mut to_host,
                t_sim,
                &sc.drive,
            );
        }
        // The controller decides.
        let out = app.tick();
        let mut commanded = [0.0f32; 4];
        for fr in out.frames() {
            if let Ok(dm) = decode(fr) {
                if let Message::TorqueCommand(c) = dm.message {
                    commanded = c.torque_nm;
                }
            }
            bus.send(t_sim, Origin::Controller, *fr);
        }
        // Its frames reach the drives, in the same period.
        let t_cmd = t_sim + period / 2.0;
        for (origin, fr) in bus.transmit(t_cmd, (t_cmd * 1e6).round() as u64, IFACE) {
            deliver(
                origin,
                &fr,
                &mut app,
                &mut drives,
                &mut to_host,
                t_sim,
                &sc.drive,
            );
        }
        // Events: state changes of the controller and the drives.
        if app.state() != last_state {
            if app.state() == ControllerState::Tracking && tracking_start.is_none() {
                tracking_start = Some(k);
                arm_faults(
                    sc,
                    t_sim,
                    silent,
                    faulty,
                    &mut drives,
                    &mut pose_sensor,
                    &mut bus,
                );
            }
            let cause = app.cause().map_or(String::new(), |c| format!(" ({c:?})"));
            let what = format!(
                "controller: {} -> {}{cause}",
                last_state.name(),
                app.state().name()
            );
            let t = tracking_start.map(|s| (k - s) as f64 * period);
            events.push(Event {
                power_up_s: t_sim,
                t,
                what,
            });
            last_state = app.state();
        }
        for (node, before) in drives.iter().zip(drive_states.iter_mut()) {
            if (node.state, node.fault) != *before {
                let what = format!(
                    "drive {}: {} -> {} ({})",
                    node.drive.name(),
                    before.0.name(),
                    node.state.name(),
                    node.fault.name()
                );
                events.push(Event {
                    power_up_s: t_sim,
                    t,
                    what,
                });
                *before = (node.state, node.fault);
            }
        }
        if let (Some(f0), Some(tt)) = (first_fault, t) {
            if zero_at.is_none() && drives.iter().all(|n| n.torque.setpoint_nm == 0.0) {
                zero_at = Some(tt);
                let what = format!(
                    "every drive's torque set-point is zero, {:.4} s after the first fault",
                    tt - f0
                );
                events.push(Event {
                    power_up_s: t_sim,
                    t,
                    what,
                });
            }
        }
        // Log the tracking ticks.
        if let Some(n) =
            tracking_ticks.or_else(|| (app.state() == ControllerState::Tracking).then_some(0))
        {
            let tt = n as f64 * period;
            let r = reference(&sc.trajectory, d, tt as f32);
            let mut row = Row {
                t: tt,
                x: s.x,
                y: s.y,
                theta: s.theta,
                vx: s.vx,
                vy: s.vy,
                w: s.w,
                x_d: r.q_d[0],
                y_d: r.q_d[1],
                theta_d: r.q_d[2],
                v_d: r.v_d,
                w_d: r.w_d,
                v_d_dot: r.v_d_dot,
                w_d_dot: r.w_d_dot,
                tau: commanded,
                omega_m: drives.each_ref().map(|n| n.last_speed_radps),
                ..Default::default()
            };
            match app.last_step() {
                Some((m, diag)) => {
                    let (kin, vel) = (diag.kinematic, diag.velocity);
                    (row.x_m, row.y_m, row.theta_m) = (m.state.x, m.state.y, m.state.theta);
                    (row.vx_m, row.w_m) = (m.state.v_x, m.state.w);
                    (row.v_c, row.w_c, row.e_a, row.theta_a) =
                        (kin.v_c, kin.w_c, kin.e_a, kin.theta_a);
                    (row.sigma_v, row.sigma_w) = (vel.sigma[0], vel.sigma[1]);
                    (row.f_l, row.f_r) = (vel.force[0], vel.force[1]);
                    row.e_a_int = app
                        .controller_state()
                        .map_or(f32::NAN, |c| c.kinematic.e_a_int);
                    row.step_ok = true;
                }
                None => {
                    let nan = f32::NAN;
                    (row.x_m, row.y_m, row.theta_m, row.vx_m, row.w_m) = (nan, nan, nan, nan, nan);
                    (row.v_c, row.w_c, row.e_a, row.theta_a) = (nan, nan, nan, nan);
                    (row.sigma_v, row.sigma_w, row.f_l, row.f_r) = (nan, nan, nan, nan);
                    row.e_a_int = nan;
                }
            }
            rows.push(row);
            on_tick(n);
        }
        // The plant advances over the period with what the drives apply.
        let mut torque = drives.each_ref().map(|n| n.torque);
        integrate(sc, &mut plant, &mut torque, t_sim, h);
        for (node, tq) in drives.iter_mut().zip(torque) {
            node.torque = tq;
        }
        k += 1;
    }
    let summary = summarize(sc, &rows);
    let frames = node_frames(&app.rx_stats(), &drives, &host);
    let report = BusReport {
        startup_s: tracking_start.map_or(f64::NAN, |s| s as f64 * period),
        final_state: app.state().name().to_string(),
        stop_cause: app.cause().map(|c| format!("{c:?}")),
        time_to_zero_torque_s: first_fault.zip(zero_at).map(|(a, b)| b - a),
        events,
        frames,
        bus: bus.counts,
    };
    Ok(BusRun {
        rows,
        summary,
        report,
        candump: bus.log().to_string(),
    })
}

/// Sets the injected faults' absolute times once tracking starts at `t0`, s since power-up.
fn arm_faults(
    sc: &Scenario,
    t0: f64,
    silent: Option<Drive>,
    faulty: Option<Drive>,
    drives: &mut [DriveNode; 4],
    pose_sensor: &mut PoseSensorNode,
    bus: &mut MemoryBus,
) {
    let f = &sc.faults;
    if let Some(dr) = silent {
        drives[dr as usize].silent_from_s = Some(t0 + f.drive_silent_at_s);
    }
    if let Some(dr) = faulty {
        drives[dr as usize].fault_at = Some((t0 + f.drive_fault_at_s, DriveFault::OverCurrent));
    }
    if f.pose_dropout_end_s > f.pose_dropout_start_s {
        pose_sensor.dropout = Some((t0 + f.pose_dropout_start_s, t0 + f.pose_dropout_end_s));
    }
    if let (_, Some(b)) = link_faults(f) {
        bus.set_babbler(Babbler {
            start_s: t0 + b.start_s,
            end_s: t0 + b.end_s,
            ..b
        });
    }
}

/// Gives a frame to every node but its sender.
fn deliver(
    origin: Origin,
    frame: &CanFrame,
    app: &mut App,
    drives: &mut [DriveNode; 4],
    to_host: &mut Vec<CanFrame>,
    t: f64,
    p: &DriveParams,
) {
    if origin != Origin::Controller {
        app.on_frame(frame);
    }
    for node in drives.iter_mut() {
        node.on_frame(frame, t, p);
    }
    to_host.push(*frame);
}

fn node_frames(controller: &RxStats, drives: &[DriveNode; 4], host: &HostNode) -> Vec<NodeFrames> {
    let row = |node: String, s: RxStats| NodeFrames {
        node,
        accepted: s.accepted,
        rejected: s.rejected(),
        lost: s.lost,
    };
    let mut v = vec![row("controller".into(), *controller)];
    v.extend(
        drives
            .iter()
            .map(|n| row(format!("drive {}", n.drive.name()), n.rx_stats())),
    );
    v.push(row("host".into(), host.rx_stats()));
    v
}
