//! The injected faults on the rig's side: when each is announced, those set from power-up,
//! and the absolute times they take once tracking starts.

use super::Rig;
use crate::nodes::SimDrive;
use crate::report::Injected;
use crate::scenario::FaultSection;
use firmware::AppConfig;

/// The faults of `f` in tracking time, each with the time it is announced at.
pub(super) fn scheduled(f: &FaultSection) -> Vec<(f64, Injected)> {
    let mut scheduled = vec![];
    if let Some(d) = f.drive_silent {
        scheduled.push((d.at_s, Injected::DriveSilent { drive: d.drive }));
    }
    if let Some(d) = f.drive_fault {
        scheduled.push((d.at_s, Injected::DriveOverCurrent { drive: d.drive }));
    }
    if let Some(w) = f.pose_dropout {
        scheduled.push((w.start_s, Injected::PoseDropoutStarts));
        scheduled.push((w.end_s, Injected::PoseDropoutEnds));
    }
    if let Some(e) = f.emergency_stop {
        scheduled.push((e.at_s, Injected::EmergencyStop));
    }
    if let Some(c) = f.controller_dead {
        scheduled.push((c.at_s, Injected::ControllerDies));
    }
    if let Some(w) = f.controller_tx_refused {
        scheduled.push((w.start_s, Injected::ControllerTxRefusedStarts));
        scheduled.push((w.end_s, Injected::ControllerTxRefusedEnds));
    }
    if let Some(b) = f.babbler {
        scheduled.push((b.start_s, Injected::Babbler { id: b.id }));
    }
    if let Some(d) = f.drive_reboot {
        scheduled.push((d.at_s, Injected::DriveReboots { drive: d.drive }));
    }
    if let Some(r) = f.host_reset {
        scheduled.push((r.at_s, Injected::HostReset));
    }
    if let Some(r) = f.host_silent {
        scheduled.push((r.at_s, Injected::HostSilent));
    }
    if let Some(d) = f.drive_heartbeat_lost {
        scheduled.push((d.at_s, Injected::DriveHeartbeatLost { drive: d.drive }));
    }
    scheduled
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
