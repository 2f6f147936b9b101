//! The simulated vehicle. `full`: a planar rigid body with four spinning wheels and tyre forces
//! (the default). `reduced`: the paper's Eq. 20 with the plant's true parameters.
//! Both integrate in f64 under the drives' torque response, taken at each stage's time. The
//! full plant: ROS34PW2, a Rosenbrock-W method that takes the tyres' stiff modes implicitly,
//! at the scenario's step unless its embedded error estimate halves it; the reduced plant:
//! RK4 at 100 us.

use controller_core::math::Sign;
use controller_core::model;
use controller_core::VehicleParams;

/// Which plant model runs.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    Full,
    Reduced,
}

impl PlantModel {
    pub fn name(self) -> &'static str {
        match self {
            PlantModel::Full => "full",
            PlantModel::Reduced => "reduced",
        }
    }
}

/// Tyre model of the `full` plant. Every force is a regularised Coulomb force: it reaches its
/// Coulomb value once the sliding speed is well past the regularisation speed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TyreParams {
    /// Adhesion limit (radius of the friction circle) mu_peak: |F_tyre| <= mu_peak N.
    pub mu_peak: f64,
    /// Longitudinal slip speed (r w_wheel - v_contact) at which traction reaches tanh(1) of
    /// mu_peak N, m/s.
    pub v_slip_x_mps: f64,
    /// Lateral sliding speed at which a tyre with the mean load reaches tanh(1) of mu_y N, m/s.
    /// It scales with the load, so that all four tyres have the same lateral stiffness
    /// mu_y m g / (4 v_slip_y) at small sliding speeds (tyre stiffness grows much less than
    /// linearly with load); the ICR then settles near the geometric centre, as the paper's
    /// constraint assumes, and moves off it as the tyres saturate.
    pub v_slip_y_mps: f64,
    /// Wheel surface speed at which rolling resistance reaches tanh(1) of mu_x N, m/s.
    pub v_roll_mps: f64,
}

impl TyreParams {
    pub const DEFAULT: Self = Self {
        mu_peak: 0.9,
        v_slip_x_mps: 0.05,
        v_slip_y_mps: 0.1,
        v_roll_mps: 0.01,
    };
}

/// True parameters of the simulated vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantParams {
    pub vehicle: VehicleParams,
    pub tyre: TyreParams,
    /// Smoothing of the Coulomb sign in the `reduced` plant, m/s (sgn itself would make the
    /// ODE chatter at every zero crossing of a wheel velocity).
    pub reduced_sign_width_mps: f64,
}

impl PlantParams {
    /// The plant is `(1 + p)` times the controller's nominal model in mass, yaw inertia and
    /// every friction coefficient (mu_x, mu_y, and the adhesion limit mu_peak).
    pub fn perturbed(nominal: &VehicleParams, tyre: &TyreParams, p: f64) -> Self {
        let k = (1.0 + p) as f32;
        Self {
            vehicle: VehicleParams {
                m: nominal.m * k,
                i: nominal.i * k,
                mu_x: nominal.mu_x * k,
                mu_y: nominal.mu_y * k,
                ..*nominal
            },
            tyre: TyreParams {
                mu_peak: tyre.mu_peak * (1.0 + p),
                ..*tyre
            },
            reduced_sign_width_mps: 1e-3,
        }
    }
}

/// The true state: COM pose, body velocities, wheel speeds and wheel angles.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PlantState {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub vx: f64,
    /// Lateral velocity of the COM, m/s (the ICR constraint would make it d w).
    pub vy: f64,
    pub w: f64,
    /// Wheel angular speeds [fl, rl, fr, rr], rad/s.
    pub omega: [f64; 4],
    /// Wheel angles, rad.
    pub phi: [f64; 4],
}

impl PlantState {
    /// The COG of a vehicle whose COM is `d` (m) ahead of it: [x, y], m.
    pub fn cog(&self, d: f64) -> [f64; 2] {
        [self.x - d * self.theta.cos(), self.y - d * self.theta.sin()]
    }
}

/// External disturbance in the body frame at the COM: [F_x (N), F_y (N), M_z (N m)].
pub type Disturbance = [f64; 3];

const N: usize = 14;

fn pack(s: &PlantState) -> [f64; N] {
    let o = s.omega;
    let p = s.phi;
    [
        s.x, s.y, s.theta, s.vx, s.vy, s.w, o[0], o[1], o[2], o[3], p[0], p[1], p[2], p[3],
    ]
}

fn unpack(v: &[f64; N]) -> PlantState {
    PlantState {
        x: v[0],
        y: v[1],
        theta: v[2],
        vx: v[3],
        vy: v[4],
        w: v[5],
        omega: [v[6], v[7], v[8], v[9]],
        phi: [v[10], v[11], v[12], v[13]],
    }
}

/// tanh of every element, each from e^2x = 2^k P(r) / P(-r): y = 2x = k ln 2 + r with
/// |r| <= ln 2 / 2, and P the [6/6] Padé approximant of e^r (its error there is under 2e-19),
/// split into its even and odd parts P = E + O. With a = 2^k put into the exponent bits,
/// tanh x = ((a - 1) E + (a + 1) O) / ((a + 1) E + (a - 1) O): one division and a chain of
/// five products (the derivative waits on the chain's length; a Taylor series of e^r to the
/// same accuracy is 13 dependent steps), without branches, so that the compiler runs the
/// elements two at a time (SSE2). Within a few ulp of libm's tanh, relative near 0 (there
/// a = 1 and it is O / E) and absolute elsewhere; NaN stays NaN; exactly +-1 past
/// |x| = 19.1, clamped there (a - 1 and a + 1 round to a: the rolling resistance's
/// tanh(r omega / 0.01 m/s) is there whenever the wheel turns).
fn tanh_all<const K: usize>(x: [f64; K]) -> [f64; K] {
    // 1.5 * 2^52: adding it rounds to an integer, which then sits in the low mantissa bits
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    // ln 2 in two parts, the first with its low bits zero, so that k ln2_hi is exact
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let mut out = [0.0; K];
    for (o, &x) in out.iter_mut().zip(&x) {
        // clamp passes NaN through
        let y = 2.0 * x.clamp(-TANH_SATURATED, TANH_SATURATED);
        let t = y * std::f64::consts::LOG2_E + SHIFTER;
        let k = t - SHIFTER;
        let r = (y - k * LN2_HI) - k * LN2_LO;
        let s = r * r;
        // P(r) = 1 + r/2 + 5r^2/44 + r^3/66 + r^4/792 + r^5/15840 + r^6/665280
        let even = 1.0 + s * (5.0 / 44.0 + s * (1.0 / 792.0 + s * (1.0 / 665_280.0)));
        let odd = r * (0.5 + s * (1.0 / 66.0 + s * (1.0 / 15_840.0)));
        let ki = t.to_bits().wrapping_sub(SHIFTER.to_bits()) as i64;
        let a = f64::from_bits(((ki + 1023) as u64) << 52);
        *o = ((a - 1.0) * even + (a + 1.0) * odd) / ((a + 1.0) * even + (a - 1.0) * odd);
    }
    out
}

/// Past this |x|, [`tanh_all`] gives exactly +-1.
const TANH_SATURATED: f64 = 19.1;

/// What the `full` plant's derivative needs of its parameters, computed when they change
/// ([`Plant::set_params`]): per wheel its position, load and the reciprocals that turn its
/// divisions into products.
#[derive(Clone, Copy, Debug)]
pub struct FullConstants {
    inv_m: f64,
    inv_iz: f64,
    r: f64,
    inv_iw: f64,
    mu_x: f64,
    mu_y: f64,
    mu_peak: f64,
    inv_v_slip_x: f64,
    inv_v_roll: f64,
    /// Wheel positions (x, y) from the COM, m.
    pos: [(f64, f64); 4],
    loads: [f64; 4],
    /// 1 / (v_slip_y N_i / N_mean): the lateral slip's scale per wheel, s/m.
    inv_v_slip_y: [f64; 4],
    /// The farthest wheel from the COM, m.
    reach: f64,
}

impl FullConstants {
    pub fn of(p: &PlantParams) -> Self {
        let v = &p.vehicle;
        let t = &p.tyre;
        let m = v.m as f64;
        let (n_front, n_rear) = v.normal_loads();
        let loads = [n_front, n_rear, n_front, n_rear].map(|n| n as f64);
        let n_mean = m * v.g as f64 / 4.0;
        let pos = v.wheel_positions().map(|q| (q[0] as f64, q[1] as f64));
        Self {
            inv_m: 1.0 / m,
            inv_iz: 1.0 / v.i as f64,
            r: v.r as f64,
            inv_iw: 1.0 / v.i_w as f64,
            mu_x: v.mu_x as f64,
            mu_y: v.mu_y as f64,
            mu_peak: t.mu_peak,
            inv_v_slip_x: 1.0 / t.v_slip_x_mps,
            inv_v_roll: 1.0 / t.v_roll_mps,
            pos,
            loads,
            inv_v_slip_y: loads.map(|n| n_mean / (t.v_slip_y_mps * n)),
            reach: pos
                .iter()
                .fold(0.0, |m: f64, (x, y)| m.max((x * x + y * y).sqrt())),
        }
    }
}

/// (fx, fy) scaled onto the friction circle of radius `limit`. Out of line and cold, so
/// that the compiler keeps the branch instead of computing the sqrt and the division for
/// every tyre (it did: a fifth of the derivative's time).
#[cold]
#[inline(never)]
fn onto_circle(fx: f64, fy: f64, limit: f64, total_sq: f64) -> (f64, f64) {
    let k = limit / total_sq.sqrt();
    (fx * k, fy * k)
}

/// The `full` plant's tyres at a state: the tanh of each wheel's traction and side-force
/// arguments ([fl, rl, fr, rr] traction, then side force) and of its rolling resistance, what
/// the integrator builds the velocities' Jacobian from at a step's start.
#[derive(Clone, Copy, Debug)]
pub struct Tyres {
    slip: [f64; 8],
    roll: [f64; 4],
}

/// The state derivative of the `full` plant under wheel torques `tau` (N m), with `rot` the
/// (sin, cos) of the state's heading, and its tyres, whose slopes [`Plant::step`] takes
/// implicitly.
pub fn full_derivative(
    c: &FullConstants,
    s: &PlantState,
    rot: (f64, f64),
    tau: &[f64; 4],
    dist: &Disturbance,
) -> (PlantState, Tyres) {
    let r = c.r;
    // per wheel: the tanh arguments of traction and side force, and of rolling resistance
    let mut args = [0.0; 8];
    let mut roll = [0.0; 4];
    for i in 0..4 {
        let (xi, yi) = c.pos[i];
        let v_ix = s.vx - s.w * yi;
        let v_iy = s.vy + s.w * xi;
        args[i] = (r * s.omega[i] - v_ix) * c.inv_v_slip_x;
        args[4 + i] = v_iy * c.inv_v_slip_y[i];
        roll[i] = r * s.omega[i] * c.inv_v_roll;
    }
    let slip = tanh_all(args);
    // the rolling resistance is saturated whenever the wheel turns (past 0.19 m/s at the
    // rim): there tanh_all gives exactly +-1 (NaN is not past, and goes through tanh_all)
    let roll = if roll.iter().all(|x| x.abs() >= TANH_SATURATED) {
        roll.map(f64::signum)
    } else {
        tanh_all(roll)
    };
    let (mut fx_sum, mut fy_sum, mut mz) = (dist[0], dist[1], dist[2]);
    let mut omega_dot = [0.0; 4];
    for i in 0..4 {
        let (xi, yi) = c.pos[i];
        let n = c.loads[i];
        let (tx, ty, tr) = (slip[i], slip[4 + i], roll[i]);
        let limit = c.mu_peak * n;
        let mut fx = limit * tx;
        let mut fy = -c.mu_y * n * ty;
        // the friction circle, compared squared (|fx|, |fy| <= a few kN: the squares neither
        // overflow nor underflow to matter): the sqrt and the division only where it binds
        let total_sq = fx * fx + fy * fy;
        if total_sq > limit * limit {
            (fx, fy) = onto_circle(fx, fy, limit, total_sq);
        }
        let tau_roll = -c.mu_x * n * r * tr;
        omega_dot[i] = (tau[i] + tau_roll - r * fx) * c.inv_iw;
        fx_sum += fx;
        fy_sum += fy;
        mz += xi * fy - yi * fx;
    }
    let (sn, cs) = rot;
    let d = PlantState {
        x: s.vx * cs - s.vy * sn,
        y: s.vx * sn + s.vy * cs,
        theta: s.w,
        vx: fx_sum * c.inv_m + s.vy * s.w,
        vy: fy_sum * c.inv_m - s.vx * s.w,
        w: mz * c.inv_iz,
        omega: omega_dot,
        phi: s.omega,
    };
    (d, Tyres { slip, roll })
}

/// (sin, cos) of theta_0 + delta from those of theta_0: for |delta| under 0.02 rad (a
/// stage's turn within a plant step, under 20 rad/s x 1 ms) by the angle sum with the
/// Taylor series of delta to degree 8 (the remainder delta^9 / 9! is under 2e-21), else
/// from `sin_cos`.
fn turned(theta_0: f64, (sn, cs): (f64, f64), delta: f64) -> (f64, f64) {
    if delta.abs() >= 0.02 {
        return (theta_0 + delta).sin_cos();
    }
    let d2 = delta * delta;
    let sin_d =
        delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))));
    let cos_d = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)));
    (sn * cos_d + cs * sin_d, cs * cos_d - sn * sin_d)
}

/// The state derivative of the `reduced` plant: Eq. 20 with the true parameters, the ICR
/// constraint imposed (v_y = d w) and the wheels rolling without slip.
pub fn reduced_derivative(
    p: &PlantParams,
    s: &PlantState,
    tau: &[f64; 4],
    dist: &Disturbance,
) -> PlantState {
    let v = &p.vehicle;
    let eta = nalgebra::Vector2::new(s.vx as f32, s.w as f32);
    // side forces from the wheel torques (Eq. 10); the wheel inertia is in model::eta_dot
    let r = v.r as f64;
    let f = nalgebra::Vector2::new(
        ((tau[0] + tau[1]) / r) as f32,
        ((tau[2] + tau[3]) / r) as f32,
    );
    let dist32 = dist.map(|x| x as f32);
    let sign = Sign::Boundary {
        width: p.reduced_sign_width_mps as f32,
    };
    let acc = model::eta_dot(v, &eta, &f, &dist32, sign);
    let d = v.d as f64;
    let (sn, cs) = s.theta.sin_cos();
    let (a_v, a_w) = (acc.x as f64, acc.y as f64);
    let omega = model::wheel_rates(v, &eta).map(|w| w as f64);
    let omega_dot = model::wheel_rates(v, &acc).map(|w| w as f64);
    PlantState {
        // Eq. 5
        x: s.vx * cs - d * s.w * sn,
        y: s.vx * sn + d * s.w * cs,
        theta: s.w,
        vx: a_v,
        vy: d * a_w,
        w: a_w,
        omega: omega_dot,
        phi: omega,
    }
}

/// A plant: its model, true parameters and state.
#[derive(Clone, Debug)]
pub struct Plant {
    pub model: PlantModel,
    params: PlantParams,
    /// What the `full` plant's derivative needs of `params`, computed when they change (its
    /// divisions and square roots, every step, were a sixth of the steps' own work).
    constants: FullConstants,
    pub state: PlantState,
}

impl Plant {
    /// A plant at rest at pose (x, y, theta).
    pub fn new(model: PlantModel, params: PlantParams, x: f64, y: f64, theta: f64) -> Self {
        Self {
            model,
            params,
            constants: FullConstants::of(&params),
            state: PlantState {
                x,
                y,
                theta,
                ..Default::default()
            },
        }
    }

    /// The true parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// New true parameters (the friction patch's, from one period to the next).
    pub fn set_params(&mut self, params: PlantParams) {
        if params != self.params {
            self.params = params;
            self.constants = FullConstants::of(&params);
        }
    }

    /// One step of `h` seconds under the disturbance `dist` and the wheel torques
    /// `tau(t, omega)` (N m) at `t` seconds into the step and wheel speeds `omega` (the drives'
    /// response to their held set points). The `full` plant: one ROS34PW2 step, halved where
    /// its error estimate asks; the `reduced` plant: RK4 in substeps of at most
    /// [`REDUCED_MAX_STEP_S`].
    pub fn step(&mut self, tau: impl Fn(f64, &[f64; 4]) -> [f64; 4], dist: &Disturbance, h: f64) {
        match self.model {
            PlantModel::Full => self.full_step(&tau, dist, h),
            PlantModel::Reduced => {
                let params = self.params;
                let n = (h / REDUCED_MAX_STEP_S).ceil().max(1.0);
                let hs = h / n;
                for i in 0..n as u32 {
                    let t0 = i as f64 * hs;
                    let f = |t: f64, s: &PlantState| {
                        pack(&reduced_derivative(
                            &params,
                            s,
                            &tau(t0 + t, &s.omega),
                            dist,
                        ))
                    };
                    self.rk4(f, hs);
                    // the constraint holds exactly, and the wheels roll without slip
                    let next = &mut self.state;
                    next.vy = params.vehicle.d as f64 * next.w;
                    let eta = nalgebra::Vector2::new(next.vx as f32, next.w as f32);
                    next.omega = model::wheel_rates(&params.vehicle, &eta).map(|w| w as f64);
                }
            }
        }
    }

    /// One step of the `full` plant: ROS34PW2 ([`ros34pw2`]), halved where it asks.
    fn full_step(&mut self, tau: &impl Fn(f64, &[f64; 4]) -> [f64; 4], dist: &Disturbance, h: f64) {
        let forcing = Forcing {
            c: &self.constants,
            tau,
            dist,
        };
        self.state = ros34pw2_halving(&forcing, &self.state, h, MAX_HALVINGS);
    }

    /// One RK4 step of `f(t, y)`, `t` in seconds into the step.
    fn rk4(&mut self, f: impl Fn(f64, &PlantState) -> [f64; N], h: f64) {
        let y0 = pack(&self.state);
        let at = |k: &[f64; N], c: f64| -> PlantState {
            let mut y = y0;
            for (yi, ki) in y.iter_mut().zip(k) {
                *yi += c * ki;
            }
            unpack(&y)
        };
        let k1 = f(0.0, &self.state);
        let k2 = f(h / 2.0, &at(&k1, h / 2.0));
        let k3 = f(h / 2.0, &at(&k2, h / 2.0));
        let k4 = f(h, &at(&k3, h));
        let mut y = y0;
        for i in 0..N {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.state = unpack(&y);
    }
}

/// What drives the `full` plant through a step: its constants, the wheel torques
/// `tau(t, omega)` at `t` seconds into the step, and the disturbance.
struct Forcing<'a> {
    c: &'a FullConstants,
    tau: &'a dyn Fn(f64, &[f64; 4]) -> [f64; 4],
    dist: &'a Disturbance,
}

/// One ROS34PW2 step of `h` from `s`; where its embedded second-order solution says the
/// step was too long ([`HALVING_TOLERANCE_MPS`]), two half steps instead, down to `depth`
/// halvings.
fn ros34pw2_halving(f: &Forcing, s: &PlantState, h: f64, depth: u32) -> PlantState {
    let (next, err) = ros34pw2(f, s, h);
    if err <= HALVING_TOLERANCE_MPS || depth == 0 {
        return next;
    }
    let half = h / 2.0;
    let mid = ros34pw2_halving(f, s, half, depth - 1);
    let later = Forcing {
        tau: &|t, w| (f.tau)(half + t, w),
        ..*f
    };
    ros34pw2_halving(&later, &mid, half, depth - 1)
}

/// The times into a plant step of `h` at which its `full` integrator asks the torques, s
/// (the `reduced` plant's RK4 asks at other times).
pub fn stage_times(h: f64) -> [f64; 4] {
    ROS34PW2_C.map(|c| c * h)
}

/// The `full` plant's velocities, as they sit in [`pack`]'s vector: v_x, v_y, w and the four
/// wheel speeds.
const VEL: std::ops::Range<usize> = 3..10;

/// W = I - gamma h J, with J the Jacobian of the `full` plant's velocity derivatives by its
/// velocities ([`VEL`]; zero elsewhere, where W is the identity) at the step's start, the
/// friction circle and the drives' response to the wheel speeds left out. In blocks, body
/// [v_x, v_y, w] and wheels [omega_i]: J = [[A, B], [C, D]]. Traction F_x,i has slope k_x,i in
/// the rim's slip r omega_i - v_x + w y_i, side force F_y,i slope -k_y,i in v_y + w x_i; so A
/// is the body's sliding (and its Coriolis terms), B and C couple each wheel to the body
/// through its rim's slip only (r k_x,i: B's rows v_x and w, C's columns v_x and w), and D,
/// the wheels' spin stiffness, is diagonal. W is solved by the Schur complement of its wheel
/// block: with E = (I - gamma h D)^-1, the body's S = I - gamma h A - (gamma h)^2 B E C, a
/// 3 x 3 inverted once a step.
struct WSolve {
    /// h A.
    ha: [[f64; 3]; 3],
    /// h r k_x,i / m and h r k_x,i y_i / I_z: B's rows v_x and -w, times h.
    hb_v: [f64; 4],
    hb_w: [f64; 4],
    /// h r k_x,i / i_w: C's column v_x times h (its column w is -y_i times it).
    hc: [f64; 4],
    /// The wheels' y_i, m.
    y: [f64; 4],
    /// h D.
    hd: [f64; 4],
    e: [f64; 4],
    s_inv: nalgebra::Matrix3<f64>,
}

impl WSolve {
    /// At state `s` with its `tyres`, for a step of `h`.
    fn new(c: &FullConstants, s: &PlantState, tyres: &Tyres, h: f64) -> Self {
        let Tyres { slip, roll } = *tyres;
        // tanh' = 1 - tanh^2: per wheel the traction's slope d(F_x) / d(r omega - v_x), the
        // side force's -d(F_y) / d(v_y) (N s/m), and the spin stiffness d(omega_dot) /
        // d(omega) (1/s: of -r F_x and of the rolling resistance, over i_w)
        let kx: [f64; 4] = std::array::from_fn(|i| {
            c.mu_peak * c.loads[i] * (1.0 - slip[i] * slip[i]) * c.inv_v_slip_x
        });
        let ky: [f64; 4] = std::array::from_fn(|i| {
            c.mu_y * c.loads[i] * (1.0 - slip[4 + i] * slip[4 + i]) * c.inv_v_slip_y[i]
        });
        let spin: [f64; 4] = std::array::from_fn(|i| {
            let (r, n, tr) = (c.r, c.loads[i], roll[i]);
            -r * c.inv_iw * (r * kx[i] + c.mu_x * n * r * (1.0 - tr * tr) * c.inv_v_roll)
        });
        let y = c.pos.map(|(_, y)| y);
        let (mut sum_kx, mut sum_ky, mut sum_kx_y, mut sum_ky_x, mut sum_k_rr) =
            (0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, &(xi, yi)) in c.pos.iter().enumerate() {
            sum_kx += kx[i];
            sum_ky += ky[i];
            sum_kx_y += kx[i] * yi;
            sum_ky_x += ky[i] * xi;
            sum_k_rr += kx[i] * yi * yi + ky[i] * xi * xi;
        }
        let (m, iz) = (h * c.inv_m, h * c.inv_iz);
        let ha = [
            [-sum_kx * m, h * s.w, sum_kx_y * m + h * s.vy],
            [-h * s.w, -sum_ky * m, -sum_ky_x * m - h * s.vx],
            [sum_kx_y * iz, -sum_ky_x * iz, -sum_k_rr * iz],
        ];
        let rkx = kx.map(|k| c.r * k);
        let hb_v = rkx.map(|k| k * m);
        let hb_w: [f64; 4] = std::array::from_fn(|i| rkx[i] * y[i] * iz);
        let hc = rkx.map(|k| h * k * c.inv_iw);
        let hd = spin.map(|d| h * d);
        let g = ROS34PW2_GAMMA;
        let e = hd.map(|hd| 1.0 / (1.0 - g * hd));
        // (h B) E (h C): nonzero in the rows and columns v_x and w only
        let (mut m00, mut m02, mut m20, mut m22) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..4 {
            let ec = e[i] * hc[i];
            m00 += hb_v[i] * ec;
            m02 -= hb_v[i] * ec * y[i];
            m20 -= hb_w[i] * ec;
            m22 += hb_w[i] * ec * y[i];
        }
        let bec = [[m00, 0.0, m02], [0.0; 3], [m20, 0.0, m22]];
        let eye = nalgebra::Matrix3::<f64>::identity();
        let s_mat = nalgebra::Matrix3::from_fn(|r, col| {
            eye[(r, col)] - g * ha[r][col] - g * g * bec[r][col]
        });
        // S is I plus terms of order gamma h |J| whose eigenvalues have negative real parts
        // (the tyres dissipate): singular only for a state already NaN, which then goes on
        // as NaN to the divergence check
        let s_inv = s_mat
            .try_inverse()
            .unwrap_or_else(|| nalgebra::Matrix3::from_element(f64::NAN));
        Self {
            ha,
            hb_v,
            hb_w,
            hc,
            y,
            hd,
            e,
            s_inv,
        }
    }

    /// h J v.
    fn hj_times(&self, v: &[f64; 7]) -> [f64; 7] {
        let [vx, vy, w, wheels @ ..] = *v;
        let body = [vx, vy, w];
        let [a0, a1, a2] = self.ha.map(|row| dot(&row, &body));
        let mut out = [
            a0 + dot(&self.hb_v, &wheels),
            a1,
            a2 - dot(&self.hb_w, &wheels),
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        for i in 0..4 {
            out[3 + i] = self.hc[i] * (vx - self.y[i] * w) + self.hd[i] * wheels[i];
        }
        out
    }

    /// W^-1 r.
    fn solve(&self, r: &[f64; 7]) -> [f64; 7] {
        let g = ROS34PW2_GAMMA;
        let [r0, r1, r2, r_w @ ..] = *r;
        // E r_w, then the body's S x_b = r_b + gamma h B E r_w
        let q: [f64; 4] = std::array::from_fn(|i| self.e[i] * r_w[i]);
        let rhs = nalgebra::Vector3::new(
            r0 + g * dot(&self.hb_v, &q),
            r1,
            r2 - g * dot(&self.hb_w, &q),
        );
        let x_b = self.s_inv * rhs;
        let (vx, vy, w) = (x_b.x, x_b.y, x_b.z);
        let mut x = [vx, vy, w, 0.0, 0.0, 0.0, 0.0];
        for i in 0..4 {
            // x_w = E (r_w + gamma h C x_b)
            x[3 + i] = q[i] + self.e[i] * g * self.hc[i] * (vx - self.y[i] * w);
        }
        x
    }
}

fn dot<const K: usize>(a: &[f64; K], b: &[f64; K]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// One ROS34PW2 step of the `full` plant from `s` (Rang and Angermann, BIT 45, 2005): a
/// 4-stage Rosenbrock-W method, third order whatever its Jacobian J, L-stable and stiffly
/// accurate. J is the velocities' Jacobian at the step's start ([`WSolve`]), so that
/// W = I - gamma h J is the linearised step of the tyres' stiff modes, the wheels' spin and
/// the body's sliding alike:
///   W k_i = h f(t + c_i h, y + sum_j a_ij k_j) + h J sum_j g_ij k_j,  y+ = y + sum_i b_i k_i.
/// The torques depend on time (the drives' lag), taken at each stage's c_i with no df/dt
/// term: a W-method keeps its order with any J, here one without the time column, the
/// friction circle and the drives' speed response. A J from the step's start misses a tyre
/// that leaves or enters its linear range within the step: the embedded estimate flags that
/// step, and [`ros34pw2_halving`] takes it in halves.
/// Returns the next state and the largest difference between it and the embedded
/// second-order solution, as a speed (m/s): of a wheel's rim, of the COM, or of the body at
/// a wheel's distance.
fn ros34pw2(forcing: &Forcing, s: &PlantState, h: f64) -> (PlantState, f64) {
    let Forcing { c, tau, dist } = *forcing;
    // the heading's sin and cos once a step; each stage turns them by its own increment
    let rot_0 = s.theta.sin_cos();
    let f = |t: f64, s: &PlantState, rot| full_derivative(c, s, rot, &tau(t, &s.omega), dist);
    let y0 = pack(s);
    let (f0, tyres) = f(0.0, s, rot_0);
    let w = WSolve::new(c, s, &tyres, h);
    let times = stage_times(h);
    let mut k = [[0.0; N]; 4];
    stage_k::<0>(&mut k, &pack(&f0), h, &w);
    // f at stage i's time, state and heading
    let f_at = |i: usize, (y, turn): ([f64; N], f64)| {
        pack(&f(times[i], &unpack(&y), turned(s.theta, rot_0, turn)).0)
    };
    let f1 = f_at(1, stage_input::<1>(&y0, &k));
    stage_k::<1>(&mut k, &f1, h, &w);
    let f2 = f_at(2, stage_input::<2>(&y0, &k));
    stage_k::<2>(&mut k, &f2, h, &w);
    let f3 = f_at(3, stage_input::<3>(&y0, &k));
    stage_k::<3>(&mut k, &f3, h, &w);
    let mut y = y0;
    let mut e = [0.0; N];
    for i in 0..4 {
        for n in 0..N {
            y[n] += ROS34PW2_B[i] * k[i][n];
            e[n] += (ROS34PW2_B[i] - ROS34PW2_B_EMBEDDED[i]) * k[i][n];
        }
    }
    let err = e[6..10]
        .iter()
        .map(|w| c.r * w.abs())
        .chain([e[3].abs(), e[4].abs(), c.reach * e[5].abs()])
        .fold(0.0, f64::max);
    (unpack(&y), err)
}

/// Stage `I`'s state y0 + sum_j a_Ij k_j and its heading increment (the same sums, of theta).
/// The stage index is a constant, so that the sums unroll.
fn stage_input<const I: usize>(y0: &[f64; N], k: &[[f64; N]; 4]) -> ([f64; N], f64) {
    let mut y = *y0;
    for (j, kj) in k.iter().enumerate().take(I) {
        for (yn, kn) in y.iter_mut().zip(kj) {
            *yn += ROS34PW2_A[I][j] * kn;
        }
    }
    let turn: f64 = (0..I).map(|j| ROS34PW2_A[I][j] * k[j][2]).sum();
    (y, turn)
}

/// Stage `I`'s k_I = h f_I, then W^-1 (k_I + h J sum_j g_Ij k_j) on the velocities.
fn stage_k<const I: usize>(k: &mut [[f64; N]; 4], fi: &[f64; N], h: f64, w: &WSolve) {
    for n in 0..N {
        k[I][n] = h * fi[n];
    }
    let mut r: [f64; 7] = std::array::from_fn(|v| k[I][VEL.start + v]);
    if I > 0 {
        let g: [f64; 7] =
            std::array::from_fn(|v| (0..I).map(|j| ROS34PW2_G[I][j] * k[j][VEL.start + v]).sum());
        for (r, hjg) in r.iter_mut().zip(w.hj_times(&g)) {
            *r += hjg;
        }
    }
    k[I][VEL].copy_from_slice(&w.solve(&r));
}

/// Largest difference between a ROS34PW2 step and its embedded second-order solution, as a
/// speed, before the step is taken as two halves, m/s.
pub const HALVING_TOLERANCE_MPS: f64 = 1e-3;
/// Most halvings of a plant step (to 1/64 of it: 16 us of the default 1 ms).
const MAX_HALVINGS: u32 = 6;

/// Longest RK4 substep of the `reduced` plant, s: its Coulomb sign, smoothed over 1 mm/s,
/// is a slope of about 6,000 1/s (mu g / width), which RK4 (stable to h |z| = 2.785) takes
/// with margin at 100 us.
pub const REDUCED_MAX_STEP_S: f64 = 1e-4;

/// ROS34PW2's coefficients (Rang and Angermann 2005, Table 4.1 in the a / g form of Hairer
/// and Wanner): gamma, the stage coupling a_ij and g_ij (strictly lower), the stage times
/// c_i = sum_j a_ij and the weights b_i.
const ROS34PW2_GAMMA: f64 = 4.358_665_215_084_59e-1;
const ROS34PW2_A: [[f64; 4]; 4] = [
    [0.0; 4],
    [8.717_330_430_169_18e-1, 0.0, 0.0, 0.0],
    [
        8.445_706_001_536_942e-1,
        -1.129_906_423_648_418_5e-1,
        0.0,
        0.0,
    ],
    [0.0, 0.0, 1.0, 0.0],
];
const ROS34PW2_G: [[f64; 4]; 4] = [
    [0.0; 4],
    [-8.717_330_430_169_18e-1, 0.0, 0.0, 0.0],
    [
        -9.033_805_701_304_408e-1,
        5.418_067_238_809_532_6e-2,
        0.0,
        0.0,
    ],
    [
        2.421_238_070_609_534_6e-1,
        -1.223_250_583_904_514_7,
        5.452_602_553_351_021e-1,
        0.0,
    ],
];
const ROS34PW2_C: [f64; 4] = [0.0, 8.717_330_430_169_18e-1, 7.315_799_577_888_524e-1, 1.0];
const ROS34PW2_B_EMBEDDED: [f64; 4] = [
    3.781_090_314_581_937e-1,
    -9.604_229_221_242_318e-2,
    0.5,
    2.179_332_607_542_295e-1,
];
const ROS34PW2_B: [f64; 4] = [
    2.421_238_070_609_534_6e-1,
    -1.223_250_583_904_514_7,
    1.545_260_255_335_102,
    ROS34PW2_GAMMA,
];

#[cfg(test)]
mod tests {
    use super::*;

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
}
