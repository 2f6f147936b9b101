//! The run's log: one [`Row`] per control tick, and its line in log.csv.

use crate::world::plant::PlantState;
use controller_core::trajectory::Reference;
use controller_core::Diagnostics;
use std::fmt;

/// One log.csv cell.
enum Cell {
    F64(f64),
    F32(f32),
    Flag(bool),
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cell::F64(x) => write!(f, "{x}"),
            Cell::F32(x) => write!(f, "{x}"),
            Cell::Flag(b) => write!(f, "{}", u8::from(*b)),
        }
    }
}

/// One control tick: the true state at the measurement instant, what the controller received,
/// the reference, and what the controller commanded. Controller outputs are NaN on a tick whose
/// step returned an error (the torques are then zero).
#[derive(Clone, Copy, Debug, Default)]
pub struct Row {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub vx: f64,
    pub vy: f64,
    pub w: f64,
    pub x_m: f32,
    pub y_m: f32,
    pub theta_m: f32,
    pub vx_m: f32,
    pub w_m: f32,
    pub x_d: f32,
    pub y_d: f32,
    pub theta_d: f32,
    pub v_d: f32,
    pub w_d: f32,
    pub v_d_dot: f32,
    pub w_d_dot: f32,
    pub v_c: f32,
    pub w_c: f32,
    /// The command after the limits (what the velocity level follows), and whether the limits
    /// changed it (the e_a integral then held).
    pub v_cl: f32,
    pub w_cl: f32,
    pub cmd_limited: bool,
    pub e_a: f32,
    pub theta_a: f32,
    pub e_a_int: f32,
    /// The crab feedforward: the COG drift the VFO expects at w_d, m/s.
    pub u_crab: f32,
    pub sigma_v: f32,
    pub sigma_w: f32,
    pub f_l: f32,
    pub f_r: f32,
    /// Wheel torque commands [fl, rl, fr, rr], N m.
    pub tau: [f32; 4],
    /// Wheel speeds from the drives' encoders, rad/s.
    pub omega_m: [f64; 4],
    /// True wheel speeds, rad/s.
    pub omega: [f64; 4],
    pub step_ok: bool,
}

impl Row {
    /// The row of tracking time `t`: the true state, the reference, the commanded torques and
    /// the encoder speeds; everything the controller computed is left at its default.
    pub fn of(t: f64, s: &PlantState, r: &Reference, tau: [f32; 4], omega_m: [f64; 4]) -> Self {
        Row {
            t,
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
            tau,
            omega_m,
            omega: s.omega,
            ..Default::default()
        }
    }

    /// COG position error |q_cd - q_c| of the true state, m.
    /// The controller's side of the row from what its step computed.
    pub fn set_step(&mut self, diag: &Diagnostics) {
        let (kin, vel) = (diag.kinematic, diag.velocity);
        (self.v_c, self.w_c, self.e_a, self.theta_a) = (kin.v_c, kin.w_c, kin.e_a, kin.theta_a);
        [self.v_cl, self.w_cl] = kin.eta_c;
        self.cmd_limited = kin.limited;
        self.u_crab = kin.u_crab;
        (self.sigma_v, self.sigma_w) = (vel.sigma[0], vel.sigma[1]);
        (self.f_l, self.f_r) = (vel.force[0], vel.force[1]);
        self.step_ok = true;
    }

    /// No step this tick: the controller's side of the row is NaN.
    pub fn clear_step(&mut self) {
        let nan = f32::NAN;
        (self.v_c, self.w_c, self.e_a, self.theta_a, self.u_crab) = (nan, nan, nan, nan, nan);
        (self.v_cl, self.w_cl) = (nan, nan);
        (self.sigma_v, self.sigma_w, self.f_l, self.f_r) = (nan, nan, nan, nan);
    }

    pub fn pos_err(&self, d: f64) -> f64 {
        let (xc, yc) = (self.x - d * self.theta.cos(), self.y - d * self.theta.sin());
        let td = self.theta_d as f64;
        let (xcd, ycd) = (
            self.x_d as f64 - d * td.cos(),
            self.y_d as f64 - d * td.sin(),
        );
        (xcd - xc).hypot(ycd - yc)
    }

    /// Every column of log.csv: its name and this row's value (`d`, the COM offset, m, for
    /// the derived columns). The one list the header and the lines come from.
    fn cells(&self, d: f64) -> [(&'static str, Cell); 47] {
        use Cell::{Flag, F32, F64};
        let [tau_fl, tau_rl, tau_fr, tau_rr] = self.tau;
        let [om_fl, om_rl, om_fr, om_rr] = self.omega_m;
        let [o_fl, o_rl, o_fr, o_rr] = self.omega;
        [
            ("t", F64(self.t)),
            ("x", F64(self.x)),
            ("y", F64(self.y)),
            ("theta", F64(self.theta)),
            ("vx", F64(self.vx)),
            ("vy", F64(self.vy)),
            ("w", F64(self.w)),
            ("x_m", F32(self.x_m)),
            ("y_m", F32(self.y_m)),
            ("theta_m", F32(self.theta_m)),
            ("vx_m", F32(self.vx_m)),
            ("w_m", F32(self.w_m)),
            ("x_d", F32(self.x_d)),
            ("y_d", F32(self.y_d)),
            ("theta_d", F32(self.theta_d)),
            ("v_d", F32(self.v_d)),
            ("w_d", F32(self.w_d)),
            ("v_d_dot", F32(self.v_d_dot)),
            ("w_d_dot", F32(self.w_d_dot)),
            ("v_c", F32(self.v_c)),
            ("w_c", F32(self.w_c)),
            ("v_cl", F32(self.v_cl)),
            ("w_cl", F32(self.w_cl)),
            ("cmd_limited", Flag(self.cmd_limited)),
            ("e_a", F32(self.e_a)),
            ("theta_a", F32(self.theta_a)),
            ("e_a_int", F32(self.e_a_int)),
            ("u_crab", F32(self.u_crab)),
            ("sigma_v", F32(self.sigma_v)),
            ("sigma_w", F32(self.sigma_w)),
            ("f_l", F32(self.f_l)),
            ("f_r", F32(self.f_r)),
            ("tau_fl", F32(tau_fl)),
            ("tau_rl", F32(tau_rl)),
            ("tau_fr", F32(tau_fr)),
            ("tau_rr", F32(tau_rr)),
            ("omega_fl_m", F64(om_fl)),
            ("omega_rl_m", F64(om_rl)),
            ("omega_fr_m", F64(om_fr)),
            ("omega_rr_m", F64(om_rr)),
            ("omega_fl", F64(o_fl)),
            ("omega_rl", F64(o_rl)),
            ("omega_fr", F64(o_fr)),
            ("omega_rr", F64(o_rr)),
            ("step_ok", Flag(self.step_ok)),
            ("plant_vy_minus_dw", F64(self.vy - d * self.w)),
            ("e_pos", F64(self.pos_err(d))),
        ]
    }

    /// log.csv's header line.
    pub fn header() -> String {
        Row::default().cells(0.0).map(|(name, _)| name).join(",")
    }

    /// The CSV line of this row (floats in shortest round-trip form, flags as 0 or 1).
    pub fn csv(&self, d: f64) -> String {
        let mut line = String::new();
        self.write_csv(d, &mut line);
        line
    }

    /// Appends the CSV line of this row to `out`, without a newline.
    pub fn write_csv(&self, d: f64, out: &mut String) {
        use std::fmt::Write as _;
        for (k, (_, cell)) in self.cells(d).iter().enumerate() {
            let comma = if k == 0 { "" } else { "," };
            let _ = write!(out, "{comma}{cell}");
        }
    }
}
