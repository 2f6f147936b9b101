use super::*;
use fast_math::{tanh_all, turned, TANH_SATURATED};

fn params(p: f64) -> PlantParams {
    PlantParams::perturbed(&VehicleParams::PAPER, &TyreParams::DEFAULT, p)
}

#[test]
fn the_pade_tanh_is_within_a_few_ulp_of_libm() {
    let tanh = |x: f64| tanh_all([x])[0];
    let mut worst: f64 = 0.0;
    for k in -40_000..=40_000 {
        let x = k as f64 * 1e-3;
        worst = worst.max((tanh(x) - x.tanh()).abs());
    }
    assert!(worst < 5e-16, "worst absolute error {worst}");
    assert_eq!([tanh(1e3), tanh(-1e3), tanh(0.0)], [1.0, -1.0, 0.0]);
    // from TANH_SATURATED on exactly what the formula gives there: +-1 (what
    // full_derivative takes for a turning wheel's rolling resistance without tanh_all)
    for x in [TANH_SATURATED, 19.1000001, 19.5, 25.0, 400.0, f64::INFINITY] {
        assert_eq!((tanh(x), tanh(-x)), (1.0, -1.0), "{x}");
    }
    assert!(tanh(f64::NAN).is_nan());
    // relative near 0, where a slip of a few um/s is a force of a few mN: in ulp of libm's
    let mut worst_ulp: f64 = 0.0;
    for k in 1..=17_000 {
        let x = k as f64 * 1e-5 + 1e-9;
        for x in [x, -x, x * 1e-6] {
            let (mine, libm) = (tanh(x), x.tanh());
            worst_ulp = worst_ulp.max((mine - libm).abs() / (libm.abs() * f64::EPSILON));
        }
    }
    assert!(worst_ulp <= 4.0, "{worst_ulp} ulp");
}

#[test]
fn a_turned_heading_is_sin_cos_of_the_sum() {
    for theta_0 in [0.0, 0.7, -2.9, 63.0, 1e4] {
        for delta in [0.0, 1e-9, -3e-4, 0.0125, -0.0199, 0.02, 0.5] {
            let (s, c) = turned(theta_0, f64::sin_cos(theta_0), delta);
            let (s_ref, c_ref) = (theta_0 + delta).sin_cos();
            // a few ulp, and what rounding theta_0 + delta itself loses at 1e4 rad
            let tol = 4.0 * f64::EPSILON * (1.0 + theta_0.abs() / 8.0);
            assert!(
                (s - s_ref).abs() < tol && (c - c_ref).abs() < tol,
                "{theta_0} {delta}: {s} {c} against {s_ref} {c_ref}"
            );
        }
    }
}

/// The torques of `hard_start` at `t` s: full torque (a hard turn) for 0.1 s, then a
/// little, through the drives' 1 ms lag from rest.
fn hard_torque(t: f64) -> [f64; 4] {
    let lag = |t: f64| 1.0 - (-t / 1e-3).exp();
    let a = [150.0, 150.0, 60.0, 60.0];
    if t < 0.1 {
        a.map(|x| x * lag(t))
    } else {
        a.map(|x| 20.0 + (x * lag(0.1) - 20.0) * (1.0 - lag(t - 0.1)))
    }
}

/// How [`hard_start`] integrates: RK4, or ROS34PW2 with up to this many halvings.
#[derive(Clone, Copy)]
enum Method {
    Rk4,
    Ros34pw2 { halvings: u32 },
}
const ROS: Method = Method::Ros34pw2 {
    halvings: MAX_HALVINGS,
};

/// `steps` steps over 0.2 s from rest under [`hard_torque`].
fn hard_start(p: PlantParams, method: Method, steps: u32) -> PlantState {
    let c = FullConstants::of(&p);
    let mut plant = Plant::new(PlantModel::Full, p, 0.0, 0.0, 0.0);
    let h = 0.2 / steps as f64;
    for k in 0..steps {
        let t0 = k as f64 * h;
        let tau = |t: f64, _: &[f64; 4]| hard_torque(t0 + t);
        let s = plant.state;
        match method {
            Method::Ros34pw2 { halvings } => {
                let forcing = Forcing {
                    c: &c,
                    tau: &tau,
                    dist: &[0.0; 3],
                };
                plant.state = ros34pw2_halving(&forcing, &s, h, halvings);
            }
            Method::Rk4 => {
                let f = |t: f64, s: &PlantState| {
                    let rot = s.theta.sin_cos();
                    pack(&full_derivative(&c, s, rot, &tau(t, &s.omega), &[0.0; 3]).0)
                };
                plant.rk4(f, h);
            }
        }
    }
    plant.state
}

fn worst_difference(a: &PlantState, b: &PlantState) -> f64 {
    pack(a)
        .iter()
        .zip(pack(b))
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn ros34pw2_converges_to_rk4s_fine_solution_at_third_order() {
    // p = 1.5 on a stiff tyre: the slip mode is 33,000 1/s
    let mut p = params(1.5);
    p.tyre.v_slip_x_mps = 0.03;
    let truth = hard_start(p, Method::Rk4, 200_000);
    let e = [200, 2_000, 20_000].map(|n| worst_difference(&hard_start(p, ROS, n), &truth));
    // worst state error (rad/s of a wheel): 5.3e-5 at 1 ms, 1.7e-7 at 100 us, 2.4e-10 at
    // 10 us (third order: 1,000 per decade, the coarse step short of it)
    assert!(e[0] < 1e-3 && e[2] < 1e-5, "{e:?}");
    assert!(e[1] / e[2] > 300.0, "{e:?}");
}

#[test]
fn at_p_10_ros34pw2_at_1_ms_stays_near_the_fine_solution() {
    // the slip mode is 260,000 1/s: RK4 at 1 ms is far outside its stability region; the
    // linearly implicit step, whose J holds the body's sliding as well as the wheels' spin,
    // is not (a J of the spin alone set the wheels spinning at +-30 rad/s here, unless the
    // step was halved)
    let p = params(10.0);
    let truth = hard_start(p, Method::Rk4, 400_000);
    let worst = |m| worst_difference(&hard_start(p, m, 200), &truth);
    let (ros, rk4) = (worst(ROS), worst(Method::Rk4));
    // rad/s of a wheel: 2e-6 against 48
    assert!(ros < 1e-4 && rk4 > 10.0, "{ros} {rk4}");
}

#[test]
fn where_the_wheels_spin_past_the_tyres_peak_the_halvings_catch_the_steps_j_misses() {
    // p = 0: 150 N m at the wheel against some 33 N m of grip: the tyres leave their
    // linear range within a step, which the J from the step's start does not see; the
    // embedded estimate flags those steps
    let p = params(0.0);
    let truth = hard_start(p, Method::Rk4, 400_000);
    let worst = |m| worst_difference(&hard_start(p, m, 200), &truth);
    let (ros, single) = (worst(ROS), worst(Method::Ros34pw2 { halvings: 0 }));
    // rad/s of a wheel: 0.0048 (0.5 mm/s at its rim) against 0.033
    assert!(ros < 0.01 && single > 4.0 * ros, "{ros} {single}");
}

#[test]
fn perturbation_scales_mass_inertia_and_friction_only() {
    let q = params(0.875);
    assert!((q.vehicle.m - 281.25).abs() < 1e-3 && (q.vehicle.i - 56.25).abs() < 1e-3);
    assert!((q.vehicle.mu_y - 1.125).abs() < 1e-5 && (q.tyre.mu_peak - 1.6875).abs() < 1e-9);
    assert_eq!(q.vehicle.r, 0.2);
    assert_eq!(q.vehicle.c, 0.45);
}

#[test]
fn at_rest_without_torque_the_full_plant_stays_at_rest() {
    let plant = Plant::new(PlantModel::Full, params(0.0), 1.0, 2.0, 0.3);
    let (d, _) = full_derivative(
        &FullConstants::of(plant.params()),
        &plant.state,
        plant.state.theta.sin_cos(),
        &[0.0; 4],
        &[0.0; 3],
    );
    let d = pack(&d);
    assert!(d.iter().all(|x| x.abs() < 1e-12), "{d:?}");
}

#[test]
fn equal_torques_drive_the_full_plant_straight_ahead() {
    let mut plant = Plant::new(PlantModel::Full, params(0.0), 0.0, 0.0, 0.0);
    for _ in 0..20_000 {
        plant.step(|_, _| [2.0; 4], &[0.0; 3], 1e-4);
    }
    let s = plant.state;
    // 8 N m over r = 0.2 m is 40 N; rolling resistance mu_x m g = 4.4 N: it speeds up
    assert!(s.vx > 0.3, "{s:?}");
    assert!(s.y.abs() < 1e-9 && s.theta.abs() < 1e-9 && s.vy.abs() < 1e-9);
    // the wheels roll: surface speed close to the ground speed
    assert!((0.2 * s.omega[0] - s.vx).abs() < 0.02, "{s:?}");
}

#[test]
fn opposite_torques_turn_the_full_plant_on_the_spot_with_skidding() {
    let mut plant = Plant::new(PlantModel::Full, params(0.0), 0.0, 0.0, 0.0);
    for _ in 0..5_000 {
        plant.step(|_, _| [-40.0, -40.0, 40.0, 40.0], &[0.0; 3], 1e-4);
    }
    let s = plant.state;
    assert!(s.w > 0.5 && s.theta > 0.2, "turns left: {s:?}");
    // the COM wanders a little (it is off the geometric centre) but the robot turns in place
    assert!(s.x.hypot(s.y) < 0.1 * s.theta, "on the spot: {s:?}");
    assert!(
        s.vy.abs() > 1e-3,
        "the ICR is not imposed: the COM slides sideways"
    );
}
