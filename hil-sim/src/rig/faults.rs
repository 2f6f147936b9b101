//! The injected faults on the rig's side: when each is announced, those set from power-up,
//! and the absolute times they take once tracking starts.

use super::Rig;
use crate::nodes::SimDrive;
use crate::report::Injected;
use crate::scenario::FaultSection;
use firmware::AppConfig;

/// The faults of `f` in tracking time, each with the time it is announced at.
pub(super) fn scheduled(f: &FaultSection) -> Vec<(f64, Injected)> {
    use Injected::*;
    [
        f.drive_silent
            .map(|d| (d.at_s, DriveSilent { drive: d.drive })),
        f.drive_fault
            .map(|d| (d.at_s, DriveOverCurrent { drive: d.drive })),
        f.pose_dropout.map(|w| (w.start_s, PoseDropoutStarts)),
        f.pose_dropout.map(|w| (w.end_s, PoseDropoutEnds)),
        f.emergency_stop.map(|e| (e.at_s, EmergencyStop)),
        f.controller_dead.map(|c| (c.at_s, ControllerDies)),
        f.controller_tx_refused
            .map(|w| (w.start_s, ControllerTxRefusedStarts)),
        f.controller_tx_refused
            .map(|w| (w.end_s, ControllerTxRefusedEnds)),
        f.babbler.map(|b| (b.start_s, Babbler { id: b.id })),
        f.drive_reboot
            .map(|d| (d.at_s, DriveReboots { drive: d.drive })),
        f.host_reset.map(|r| (r.at_s, HostReset)),
        f.host_silent.map(|r| (r.at_s, HostSilent)),
        f.drive_heartbeat_lost
            .map(|d| (d.at_s, DriveHeartbeatLost { drive: d.drive })),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The faults of `f` from power-up, set on their drive now: they are announced at once.
pub(super) fn at_power_up(f: &FaultSection, drives: &mut [SimDrive; 4]) -> Vec<Injected> {
    let mut startup = vec![];
    if let Some(b) = f.drive_late_boot {
        if let Some(d) = drives[b.drive as usize].cia402_mut() {
            d.boot_at_s = b.boot_at_s;
        }
        let (drive, boot_at_s) = (b.drive, b.boot_at_s);
        startup.push(Injected::DriveBootsLate { drive, boot_at_s });
    }
    if let Some(r) = f.sdo_refused {
        if let Some(d) = drives[r.drive as usize].cia402_mut() {
            d.refuse = Some((r.index, r.sub));
        }
        let (drive, index, sub) = (r.drive, r.index, r.sub);
        startup.push(Injected::SdoRefused { drive, index, sub });
    }
    startup
}

impl Rig<'_> {
    /// The first fault (or emergency-stop frame) at tracking time `t`: the stop is measured
    /// from the first.
    pub(super) fn fault_at(&mut self, t: f64) {
        if self.first_fault.is_none() {
            self.first_fault = Some(t);
            let decel = f64::from(AppConfig::paper().brake.decel_mps2);
            self.record.arm_stop(&self.sc.vehicle, t, decel);
        }
    }

    /// Sets the injected faults' absolute times once tracking starts at `t0`, s since power-up.
    pub(super) fn arm_faults(&mut self, t0: f64) {
        let f = &self.sc.faults;
        if let Some(d) = f.drive_silent {
            self.drives[d.drive as usize].silence_from(t0 + d.at_s);
        }
        if let Some(d) = f.drive_fault {
            self.drives[d.drive as usize].over_current_at(t0 + d.at_s);
        }
        if let Some(w) = f.pose_dropout {
            self.pose_sensor.dropout = Some((t0 + w.start_s, t0 + w.end_s));
        }
        if let Some(d) = f.drive_reboot {
            if let Some(n) = self.drives[d.drive as usize].cia402_mut() {
                n.reboot_at_s = Some(t0 + d.at_s);
            }
        }
        if let Some(d) = f.drive_heartbeat_lost {
            if let Some(n) = self.drives[d.drive as usize].cia402_mut() {
                n.heartbeat_lost_from_s = Some(t0 + d.at_s);
            }
        }
    }
}
