//! A scenario's checks: each key within its range, the node's set as the node checks it, and
//! the simulator's checks across keys (windows inside the run, a drivable path, the bus's
//! schedule, velocity mode's script).

use super::*;

impl Scenario {
    /// For a run on a bus (in-process or SocketCAN; `direct` has none): the drive profile's
    /// frame schedule at `control_rate_hz` must fit `bus.bitrate_bps` in the worst case (every
    /// frame at its longest, bit-stuffed; can-protocol's load tables). Over it, frames wait
    /// every period and the run cannot start or stops: at 500 kbit/s and 1 kHz the native
    /// controller never leaves WaitForNodes and CiA 402's drives stop with a heartbeat EMCY.
    /// The bits a second it needs are the load at 1 bit/s.
    pub fn check_schedule_fits_the_bus(&self) -> Result<(), ScenarioError> {
        use can_protocol::bus_load;
        use can_protocol::canopen::layout::{self, Bus};
        let (rate, bitrate) = (self.control_rate_hz as f32, self.bus.bitrate_bps as f32);
        let (schedule, needed_bps, hint) = match self.drive_profile {
            crate::nodes::DriveProfileKind::Native => (
                "the native schedule".to_string(),
                bus_load::load(rate, 1.0),
                format!(
                    "lower control_rate_hz to at most {:.0}",
                    bus_load::max_control_rate(bitrate, 1.0).floor()
                ),
            ),
            crate::nodes::DriveProfileKind::Cia402 => {
                let (bus, bps) = Bus::ALL
                    .map(|b| (b, layout::load(b, rate, 1.0)))
                    .into_iter()
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap_or((Bus::Fdcan1, 0.0));
                (
                    format!("the CiA 402 schedule on {}", bus.name()),
                    bps,
                    "lower control_rate_hz".to_string(),
                )
            }
        };
        if needed_bps <= bitrate {
            return Ok(());
        }
        // within the key's range (classic CAN)?
        let settable = crate::bounds::range_of("bus.bitrate_bps")
            .is_some_and(|k| k.range.contains(f64::from(needed_bps)));
        let remedy = if settable {
            format!(
                "raise bus.bitrate_bps to at least {:.0}, or {hint}",
                needed_bps.ceil()
            )
        } else {
            format!("more than classic CAN's 1 Mbit/s carries; {hint}")
        };
        err(format!(
            "bus.bitrate_bps = {}: {schedule} at control_rate_hz = {} needs {:.0} bit/s in the worst case ({:.0} % of it): {remedy}",
            self.bus.bitrate_bps,
            self.control_rate_hz,
            needed_bps,
            100.0 * needed_bps / bitrate,
        ))
    }

    /// What the simulator relies on across a scenario's keys, each key's range having been
    /// checked once on the merged file ([`crate::bounds::check`], in [`Scenario::from_table`]):
    /// the node's set as the node checks it (`NodeParams::validate`, with the checks across
    /// its values), then the simulator's checks across keys. controller-core's own check
    /// follows; a set the node takes always passes it (firmware's tests), so a refusal there
    /// names controller-core's field. A run that changes a scenario after its file (a route
    /// sets the duration) runs it again.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        crate::bounds::check_value("duration_s", self.duration_s)?;
        self.node_params()
            .validate()
            .map_err(|e| ScenarioError(e.to_string()))?;
        self.cross_check()?;
        self.controller_config()?.validate().map_err(|e| {
            ScenarioError(format!(
                "controller-core refuses {e} (a bug: the node's table allows it)"
            ))
        })
    }

    /// The checks that involve more than one key.
    fn cross_check(&self) -> Result<(), ScenarioError> {
        let f = &self.faults;
        let torque_off =
            self.on_lost_controller == can_protocol::canopen::layout::LostController::TorqueOff;
        let cia402_only = [
            ("on_lost_controller = \"torque-off\"", torque_off),
            ("faults.drive_reboot", f.drive_reboot.is_some()),
            (
                "faults.drive_heartbeat_lost",
                f.drive_heartbeat_lost.is_some(),
            ),
            ("faults.drive_late_boot", f.drive_late_boot.is_some()),
            ("faults.sdo_refused", f.sdo_refused.is_some()),
        ];
        let native = self.drive_profile == crate::nodes::DriveProfileKind::Native;
        if let Some((key, _)) = cia402_only.iter().find(|(_, set)| *set && native) {
            return err(format!(
                "{key}: for CiA 402 drives only; set drive_profile = \"cia402\" (or --drive-profile cia402)"
            ));
        }
        if let Some(b) = f.drive_late_boot.filter(|b| b.boot_at_s >= STARTUP_LIMIT_S) {
            return err(format!(
                "faults.drive_late_boot.boot_at_s = {}: must be under the {STARTUP_LIMIT_S} s the controller has to start tracking",
                b.boot_at_s
            ));
        }
        let period_s = 1.0 / self.control_rate_hz;
        let frame_bits = can_protocol::bus_load::worst_case_bits(8, false) as f64;
        if self.bus.bitrate_bps * period_s < frame_bits {
            return err(format!(
                "bus.bitrate_bps = {} at control_rate_hz = {}: a control period carries {:.1} bits, under one {frame_bits}-bit frame",
                self.bus.bitrate_bps,
                self.control_rate_hz,
                self.bus.bitrate_bps * period_s
            ));
        }
        if self.bus.drive_watchdog_s <= period_s {
            return err(format!(
                "bus.drive_watchdog_s = {}: must be longer than the control period ({period_s} s at control_rate_hz = {}), or every drive times out between two commands",
                self.bus.drive_watchdog_s, self.control_rate_hz
            ));
        }
        if self.bus.pose_rate_hz > self.control_rate_hz {
            return err(format!(
                "bus.pose_rate_hz = {}: must be <= control_rate_hz = {} (one pose a period at most)",
                self.bus.pose_rate_hz, self.control_rate_hz
            ));
        }
        let f = &self.faults;
        // The shortest frame (no data) bounds what the bus can carry; a babbler may exceed it
        // on purpose, but not without bound: what it generates is queued each period.
        let capacity_hz =
            self.bus.bitrate_bps / can_protocol::bus_load::worst_case_bits(0, false) as f64;
        if let Some(b) = f.babbler.filter(|b| b.rate_hz > 10.0 * capacity_hz) {
            return err(format!(
                "faults.babbler.rate_hz = {}: must be at most 10 x the {capacity_hz:.0} frames/s that bus.bitrate_bps = {} carries",
                b.rate_hz, self.bus.bitrate_bps
            ));
        }
        // the plant scales both by (1 + p): the ratio is the file's; compared in the node's
        // f32, as mu_x is held
        let (mu_x, mu_peak) = (self.vehicle.mu_x, self.plant.tyre.mu_peak as f32);
        if mu_x >= mu_peak {
            return err(format!(
                "vehicle.mu_x = {mu_x}: must be under plant.tyre.mu_peak = {mu_peak}; a rolling resistance at or above the tyres' grip holds the robot harder than the ground can push it, and it barely moves"
            ));
        }
        self.check_windows()?;
        self.check_teleop()?;
        self.check_path_is_drivable()
    }

    /// Velocity mode's script: its times strictly increasing inside the run, and the mode
    /// alone (not with a goal or a route: one mission a run).
    fn check_teleop(&self) -> Result<(), ScenarioError> {
        let Some(t) = &self.teleop else {
            return Ok(());
        };
        if self.goal.is_some() || self.route.is_some() {
            return err("teleop: velocity mode is a mission of its own; a run with it has no [goal] and no --route");
        }
        // with no set-point the run can only end in the deadman's stop: an empty script is an
        // error unless that stop is what the run expects (another client on the bus sends
        // the set-points: the VM's cansend case)
        if t.steps.is_empty() && self.expected() != Expect::DeadmanStop {
            return err("teleop.steps is empty: velocity mode needs a set-point to send, unless the run is for the deadman's stop (expect = \"deadman-stop\", or [faults.host_silent])");
        }
        let mut last: Option<f64> = None;
        for (k, s) in t.steps.iter().enumerate() {
            if last.is_some_and(|l| s.at_s <= l) || s.at_s >= self.duration_s {
                return err(format!(
                    "teleop.steps[{k}].at_s = {}: the steps' times must increase strictly, inside the run (duration_s = {})",
                    s.at_s, self.duration_s
                ));
            }
            last = Some(s.at_s);
        }
        Ok(())
    }

    /// Every fault and disturbance window that is set: start before end, inside the run; every
    /// fault time inside the run; a patch with an area.
    fn check_windows(&self) -> Result<(), ScenarioError> {
        let (f, di, end) = (&self.faults, &self.disturbance, self.duration_s);
        let pushing = di.force_x_n != 0.0 || di.force_y_n != 0.0 || di.moment_nm != 0.0;
        let windows = [
            (
                "disturbance.start_s",
                "disturbance.end_s",
                pushing.then_some((di.start_s, di.end_s)),
            ),
            (
                "faults.pose_dropout.start_s",
                "faults.pose_dropout.end_s",
                f.pose_dropout.map(|w| (w.start_s, w.end_s)),
            ),
            (
                "faults.controller_tx_refused.start_s",
                "faults.controller_tx_refused.end_s",
                f.controller_tx_refused.map(|w| (w.start_s, w.end_s)),
            ),
            (
                "faults.babbler.start_s",
                "faults.babbler.end_s",
                f.babbler.map(|b| (b.start_s, b.end_s)),
            ),
        ];
        for (start_key, end_key, window) in windows {
            if let Some((start, stop)) = window.filter(|(a, b)| !(a < b && *b <= end)) {
                return err(format!(
                    "{start_key} = {start}, {end_key} = {stop}: the window must start before it ends, inside the run (duration_s = {end})"
                ));
            }
        }
        let times = [
            ("faults.drive_silent.at_s", f.drive_silent.map(|d| d.at_s)),
            ("faults.drive_fault.at_s", f.drive_fault.map(|d| d.at_s)),
            (
                "faults.emergency_stop.at_s",
                f.emergency_stop.map(|a| a.at_s),
            ),
            (
                "faults.controller_dead.at_s",
                f.controller_dead.map(|a| a.at_s),
            ),
            ("faults.host_reset.at_s", f.host_reset.map(|a| a.at_s)),
            ("faults.host_silent.at_s", f.host_silent.map(|a| a.at_s)),
            ("faults.drive_reboot.at_s", f.drive_reboot.map(|d| d.at_s)),
            (
                "faults.drive_heartbeat_lost.at_s",
                f.drive_heartbeat_lost.map(|d| d.at_s),
            ),
        ];
        for (key, at) in times {
            if let Some(at) = at.filter(|at| *at >= end) {
                return err(format!(
                    "{key} = {at}: must be inside the run, before duration_s = {end}"
                ));
            }
        }
        if let Some(p) = f.patch {
            if !(p.x_min_m < p.x_max_m && p.y_min_m < p.y_max_m) {
                return err(format!(
                    "faults.patch: x_min_m = {}, x_max_m = {}, y_min_m = {}, y_max_m = {}: the patch must have x_min_m < x_max_m and y_min_m < y_max_m",
                    p.x_min_m, p.x_max_m, p.y_min_m, p.y_max_m
                ));
            }
        }
        Ok(())
    }

    /// The trajectory within what the drives and tyres can do, sampled over one loop: the
    /// faster wheel under its no-load speed, the speeds and accelerations within the
    /// controller's command limits (half the no-load speed at the wheel, mu_y g) and the
    /// friction circle (the lower of mu_peak and mu_y, times g).
    fn check_path_is_drivable(&self) -> Result<(), ScenarioError> {
        let veh = &self.vehicle;
        let limits = self.app_config().controller.commands;
        let loop_s = match self.trajectory {
            Path::FigureEight { period, .. } => period.min(self.duration_s as f32),
            _ => 1.0,
        };
        const SAMPLES: u16 = 2000;
        // the largest |.| over the loop of: wheel speed, acceleration, v_d, w_d, their rates
        let mut most = [0.0f32; 6];
        for n in 0..=SAMPLES {
            let t = loop_s * f32::from(n) / f32::from(SAMPLES);
            let r = controller_core::trajectory::reference(&self.trajectory, veh.d, t);
            let now = [
                (r.v_d.abs() + veh.c * r.w_d.abs()) / veh.r,
                r.v_d_dot.hypot(r.v_d * r.w_d),
                r.v_d,
                r.w_d,
                r.v_d_dot,
                r.w_d_dot,
            ];
            for (m, x) in most.iter_mut().zip(now) {
                *m = m.max(x.abs());
            }
        }
        // the lower of the tyres' peak and the model's lateral friction carries the turn
        let friction = (self.plant.tyre.mu_peak as f32).min(veh.mu_y) * veh.g;
        let limits = [
            (
                "the faster wheel's speed",
                self.drive.no_load_speed_radps as f32,
                "rad/s, drive.no_load_speed_radps",
            ),
            (
                "the acceleration",
                friction,
                "m/s^2, min(plant.tyre.mu_peak, vehicle.mu_y) x vehicle.g",
            ),
            (
                "v_d",
                limits.v_mps,
                "m/s, drive.no_load_speed_radps x vehicle.r / 2",
            ),
            (
                "w_d",
                limits.w_radps,
                "rad/s, drive.no_load_speed_radps x vehicle.r / (2 c)",
            ),
            (
                "dv_d/dt",
                limits.a_mps2,
                "m/s^2, vehicle.mu_y x vehicle.g / 2",
            ),
            (
                "dw_d/dt",
                limits.alpha_radps2,
                "rad/s^2, vehicle.mu_y x vehicle.g / (2 c)",
            ),
        ];
        for (needed, (what, limit, source)) in most.into_iter().zip(limits) {
            if needed > limit {
                return err(format!(
                    "trajectory ({}): {what} reaches {needed:.3}, over the {limit:.3} {source} allow",
                    self.trajectory_summary()
                ));
            }
        }
        Ok(())
    }

    /// The trajectory's keys in one line, for messages.
    fn trajectory_summary(&self) -> String {
        toml::to_string(&self.trajectory)
            .map(|s| s.lines().collect::<Vec<_>>().join(", "))
            .unwrap_or_default()
    }
}
