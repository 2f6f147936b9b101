//! The run's log: one [`Row`] per control tick, and its line in log.csv.

use crate::world::plant::{PlantState, StateField, STATE_FIELDS};
use controller_core::kinematic::{KinematicOutput, RobotState};
use controller_core::trajectory::Reference;
use controller_core::velocity::VelocityOutput;
use controller_core::Diagnostics;

/// One log.csv cell.
enum Cell {
    F64(f64),
    F32(f32),
    Flag(bool),
}

impl Cell {
    /// Appends the cell: a float in its shortest round-trip form (zmij: `1.0`, `1e-7`,
    /// `NaN`), a flag as 0 or 1.
    fn write(&self, floats: &mut zmij::Buffer, out: &mut String) {
        match self {
            Cell::F64(x) => out.push_str(floats.format(*x)),
            Cell::F32(x) => out.push_str(floats.format(*x)),
            Cell::Flag(b) => out.push(if *b { '1' } else { '0' }),
        }
    }
}

/// One control tick: the true state at the measurement instant, what the controller received,
/// the reference, and what the controller commanded. What the controller computed is NaN in
/// log.csv on a tick without a step to show (its step returned an error, or the controller
/// runs in another process); the torques are then what the drives last received.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// Tracking time, s.
    pub t: f64,
    /// The plant's true state.
    pub truth: PlantState,
    /// What the controller received (NaN when not known).
    pub measured: RobotState,
    /// The reference at `t`.
    pub reference: Reference,
    /// What the step computed, when it computed and the run can see it.
    pub step: Option<Diagnostics>,
    /// The e_a integral after the step (NaN when not known).
    pub e_a_int: f32,
    /// Wheel torque commands [fl, rl, fr, rr], N m.
    pub tau: [f32; 4],
    /// Wheel speeds from the drives' encoders, rad/s.
    pub omega_m: [f64; 4],
    /// The controller tracked this tick without a step error.
    pub step_ok: bool,
}

impl Row {
    /// The row of tracking time `t`: the true state, the reference, the commanded torques and
    /// the encoder speeds; what the controller received and computed is not known yet.
    pub fn of(t: f64, truth: &PlantState, r: &Reference, tau: [f32; 4], omega_m: [f64; 4]) -> Self {
        let nan = f32::NAN;
        Row {
            t,
            truth: *truth,
            measured: RobotState {
                x: nan,
                y: nan,
                theta: nan,
                v_x: nan,
                w: nan,
                v_y: nan,
            },
            reference: *r,
            step: None,
            e_a_int: nan,
            tau,
            omega_m,
            step_ok: false,
        }
    }

    /// COG position error |q_cd - q_c| of the true state, m (`d`, the COM offset, m).
    pub fn pos_err(&self, d: f64) -> f64 {
        let s = &self.truth;
        let [xc, yc] = s.cog(d);
        let [x_d, y_d, theta_d] = self.reference.q_d.map(f64::from);
        let (xcd, ycd) = (x_d - d * theta_d.cos(), y_d - d * theta_d.sin());
        // (errors of metres or less: their squares neither overflow nor underflow to matter,
        // and libm's hypot, which guards against both, was 2 % of an in-process run's time)
        let (ex, ey) = (xcd - xc, ycd - yc);
        (ex * ex + ey * ey).sqrt()
    }

    /// Heading error theta_d - theta of the true state, rad, wrapped into [-pi, pi): in f64,
    /// since the plant's heading is continuous and an f32 of 5,760 rad (8 h of the circle)
    /// keeps only 0.5 mrad.
    pub fn heading_err(&self) -> f64 {
        crate::world::wrap_angle(f64::from(self.reference.q_d[2]) - self.truth.theta)
    }

    /// Every column of log.csv: its name and this row's value (`d`, the COM offset, m, for
    /// the derived columns). The one list the header and the lines come from.
    fn cells(&self, d: f64) -> [(&'static str, Cell); 47] {
        use Cell::{Flag, F32, F64};
        let (s, m, r) = (&self.truth, &self.measured, &self.reference);
        let nan = f32::NAN;
        let kin = self.step.map(|st| st.kinematic);
        let vel = self.step.map(|st| st.velocity);
        let k = |f: fn(&KinematicOutput) -> f32| F32(kin.as_ref().map_or(nan, f));
        let v = |f: fn(&VelocityOutput) -> f32| F32(vel.as_ref().map_or(nan, f));
        let [tau_fl, tau_rl, tau_fr, tau_rr] = self.tau;
        let [om_fl, om_rl, om_fr, om_rr] = self.omega_m;
        let [x, y, theta, vx, vy, w, o_fl, o_rl, o_fr, o_rr] = STATE_FIELDS;
        let truth = |f: &StateField| (f.column, F64((f.get)(s)));
        [
            ("t", F64(self.t)),
            truth(&x),
            truth(&y),
            truth(&theta),
            truth(&vx),
            truth(&vy),
            truth(&w),
            (x.measured, F32(m.x)),
            (y.measured, F32(m.y)),
            (theta.measured, F32(m.theta)),
            (vx.measured, F32(m.v_x)),
            (w.measured, F32(m.w)),
            ("x_d", F32(r.q_d[0])),
            ("y_d", F32(r.q_d[1])),
            ("theta_d", F32(r.q_d[2])),
            ("v_d", F32(r.v_d)),
            ("w_d", F32(r.w_d)),
            ("v_d_dot", F32(r.v_d_dot)),
            ("w_d_dot", F32(r.w_d_dot)),
            ("v_c", k(|o| o.v_c)),
            ("w_c", k(|o| o.w_c)),
            // the command after the limits (what the velocity level follows), and whether the
            // limits changed it (the e_a integral then held)
            ("v_cl", k(|o| o.eta_c[0])),
            ("w_cl", k(|o| o.eta_c[1])),
            ("cmd_limited", Flag(kin.is_some_and(|o| o.limited))),
            ("e_a", k(|o| o.e_a)),
            ("theta_a", k(|o| o.theta_a)),
            ("e_a_int", F32(self.e_a_int)),
            // the crab feedforward: the COG drift the VFO expects at w_d, m/s
            ("u_crab", k(|o| o.u_crab)),
            ("sigma_v", v(|o| o.sigma[0])),
            ("sigma_w", v(|o| o.sigma[1])),
            ("f_l", v(|o| o.force[0])),
            ("f_r", v(|o| o.force[1])),
            ("tau_fl", F32(tau_fl)),
            ("tau_rl", F32(tau_rl)),
            ("tau_fr", F32(tau_fr)),
            ("tau_rr", F32(tau_rr)),
            // the drives' encoders, then the true wheel speeds
            (o_fl.measured, F64(om_fl)),
            (o_rl.measured, F64(om_rl)),
            (o_fr.measured, F64(om_fr)),
            (o_rr.measured, F64(om_rr)),
            truth(&o_fl),
            truth(&o_rl),
            truth(&o_fr),
            truth(&o_rr),
            ("step_ok", Flag(self.step_ok)),
            ("plant_vy_minus_dw", F64(s.vy - d * s.w)),
            ("e_pos", F64(self.pos_err(d))),
        ]
    }

    /// Every log.csv column's name and value (flags as 0 or 1), for run.mcap's signals.
    pub fn values(&self, d: f64) -> Vec<(&'static str, f64)> {
        self.cells(d)
            .into_iter()
            .map(|(name, cell)| {
                let x = match cell {
                    Cell::F64(x) => x,
                    Cell::F32(x) => f64::from(x),
                    Cell::Flag(b) => f64::from(u8::from(b)),
                };
                (name, x)
            })
            .collect()
    }

    /// log.csv's header line.
    pub fn header() -> String {
        Row::of(
            0.0,
            &PlantState::default(),
            &Reference::default(),
            [0.0; 4],
            [0.0; 4],
        )
        .cells(0.0)
        .map(|(name, _)| name)
        .join(",")
    }

    /// The CSV line of this row (floats in shortest round-trip form, flags as 0 or 1).
    pub fn csv(&self, d: f64) -> String {
        let mut line = String::new();
        self.write_csv(d, &mut line);
        line
    }

    /// Appends the CSV line of this row to `out`, without a newline.
    pub fn write_csv(&self, d: f64, out: &mut String) {
        let mut floats = zmij::Buffer::new();
        for (k, (_, cell)) in self.cells(d).iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            cell.write(&mut floats, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// log.csv's header spells every state field as the one list does, with its unit, for
    /// the true state and for what the controller received of it; each column holds its
    /// field's value; and the divergence check names a state past its bound by the same
    /// column.
    #[test]
    fn the_state_columns_and_the_divergence_check_spell_each_field_by_the_one_list() {
        let header = Row::header();
        let columns: Vec<&str> = header.trim_end().split(',').collect();
        let mut s = PlantState::default();
        for (k, f) in STATE_FIELDS.iter().enumerate() {
            assert_eq!(
                columns.iter().filter(|c| **c == f.column).count(),
                1,
                "{}",
                f.column
            );
            assert!(f.column.contains('_') && f.measured == format!("meas_{}", f.column));
            // a distinct value in each field, read back through the list
            match k {
                0 => s.x = 1.0,
                1 => s.y = 2.0,
                2 => s.theta = 3.0,
                3 => s.vx = 4.0,
                4 => s.vy = 5.0,
                5 => s.w = 6.0,
                _ => s.omega[k - 6] = k as f64 + 1.0,
            }
            assert_eq!((f.get)(&s), k as f64 + 1.0, "{}", f.column);
        }
        for f in ["x_m", "theta_rad", "vx_mps", "w_radps", "omega_fl_radps"] {
            let measured = format!("meas_{f}");
            assert!(
                columns.contains(&f) && columns.contains(&measured.as_str()),
                "{f}"
            );
        }
        let row = Row::of(0.0, &s, &Reference::default(), [0.0; 4], [0.0; 4]);
        let line = row.csv(0.0);
        let cells: Vec<&str> = line.split(',').collect();
        for f in &STATE_FIELDS {
            let i = columns.iter().position(|c| *c == f.column).unwrap();
            assert_eq!(
                cells[i].parse::<f64>().unwrap(),
                (f.get)(&s),
                "{}",
                f.column
            );
        }
        let physics = crate::scenario::Scenario::preset("line").unwrap().physics();
        s.vy = 1e3;
        let d = crate::world::divergence(&physics, &s, None).unwrap();
        assert!(
            d.what.starts_with("the plant's vy_mps = 1000"),
            "{}",
            d.what
        );
    }
}
