//! One controller for a second against a toy plant: `cargo run -p controller-core --example
//! step`. The plant is the paper's reduced model (Eq. 20, `model::eta_dot`) integrated by Euler
//! at the control rate, the robot starting 0.3 m inside the paper's circle. Every 0.25 s it
//! prints the position error and the four wheel torques the step commanded; it exits 1 if a
//! step is refused or the error has not shrunk after the second.

use controller_core::math::Sign;
use controller_core::{
    model, Controller, ControllerConfig, ControllerKind, Measurement, RobotState,
};
use nalgebra::{Vector2, Vector3};

fn main() -> std::process::ExitCode {
    let config = ControllerConfig::paper(ControllerKind::VfoPidSmc);
    let (p, dt) = (config.vehicle, config.dt);
    let mut controller = match Controller::new(config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("the paper's configuration is refused: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    // COM pose [X, Y, theta] and body velocities [v_x, w], at rest
    let mut q = Vector3::new(2.2 + p.d, 0.0, core::f32::consts::FRAC_PI_2);
    let mut eta = Vector2::zeros();
    let mut errors = vec![];
    for k in 0..=1000u16 {
        let t = f32::from(k) * dt;
        // measure: the true state (the reduced model slides sideways at exactly d w)
        let state = RobotState {
            x: q.x,
            y: q.y,
            theta: q.z,
            v_x: eta.x,
            w: eta.y,
            v_y: p.d * eta.y,
        };
        let m = Measurement {
            t,
            state,
            omega: model::wheel_rates(&p, &eta),
        };
        // decide
        let step = controller.step(&m);
        if let Err(e) = step.outcome {
            eprintln!("t = {t:.3} s: the step refused its input: {e}");
            return std::process::ExitCode::FAILURE;
        }
        if k % 250 == 0 {
            let e = ((step.q_d[0] - q.x).powi(2) + (step.q_d[1] - q.y).powi(2)).sqrt();
            errors.push(e);
            println!(
                "t = {t:.2} s: |q_d - q| = {e:.3} m, torques [fl, rl, fr, rr] = {:.1?} N m",
                step.torques
            );
        }
        // act: the side forces of the torques move the plant one period
        let tau = step.torques;
        let f = Vector2::new((tau[0] + tau[1]) / p.r, (tau[2] + tau[3]) / p.r);
        eta += model::eta_dot(&p, &eta, &f, &[0.0; 3], Sign::from_width(0.03)) * dt;
        q += model::s_matrix(&p, q.z) * eta * dt;
    }
    match (errors.first(), errors.last()) {
        (Some(start), Some(end)) if end < start => std::process::ExitCode::SUCCESS,
        _ => {
            eprintln!("the error did not shrink: {errors:?}");
            std::process::ExitCode::FAILURE
        }
    }
}
