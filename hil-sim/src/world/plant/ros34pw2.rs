//! The `full` plant's integrator: ROS34PW2, a 4-stage Rosenbrock-W method, with its W-solve
//! by the Schur complement of the wheel block and step halving on its embedded estimate.

use super::dynamics::{full_derivative, FullConstants, Tyres};
use super::fast_math::turned;
use super::{pack, unpack, Disturbance, PlantState, N};

/// What drives the `full` plant through a step: its constants, the wheel torques
/// `tau(t, omega)` at `t` seconds into the step, and the disturbance.
pub(super) struct Forcing<'a> {
    pub(super) c: &'a FullConstants,
    pub(super) tau: &'a dyn Fn(f64, &[f64; 4]) -> [f64; 4],
    pub(super) dist: &'a Disturbance,
}

/// One ROS34PW2 step of `h` from `s`; where its embedded second-order solution says the
/// step was too long ([`HALVING_TOLERANCE_MPS`]), two half steps instead, down to `depth`
/// halvings.
pub(super) fn ros34pw2_halving(f: &Forcing, s: &PlantState, h: f64, depth: u32) -> PlantState {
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
pub(super) const VEL: std::ops::Range<usize> = 3..10;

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
pub(super) struct WSolve {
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

pub(super) fn dot<const K: usize>(a: &[f64; K], b: &[f64; K]) -> f64 {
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
pub(super) fn ros34pw2(forcing: &Forcing, s: &PlantState, h: f64) -> (PlantState, f64) {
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
pub(super) fn stage_input<const I: usize>(y0: &[f64; N], k: &[[f64; N]; 4]) -> ([f64; N], f64) {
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
pub(super) fn stage_k<const I: usize>(k: &mut [[f64; N]; 4], fi: &[f64; N], h: f64, w: &WSolve) {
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
pub(super) const MAX_HALVINGS: u32 = 6;

/// ROS34PW2's coefficients (Rang and Angermann 2005, Table 4.1 in the a / g form of Hairer
/// and Wanner): gamma, the stage coupling a_ij and g_ij (strictly lower), the stage times
/// c_i = sum_j a_ij and the weights b_i.
pub(super) const ROS34PW2_GAMMA: f64 = 4.358_665_215_084_59e-1;
pub(super) const ROS34PW2_A: [[f64; 4]; 4] = [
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
pub(super) const ROS34PW2_G: [[f64; 4]; 4] = [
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
pub(super) const ROS34PW2_C: [f64; 4] =
    [0.0, 8.717_330_430_169_18e-1, 7.315_799_577_888_524e-1, 1.0];
pub(super) const ROS34PW2_B_EMBEDDED: [f64; 4] = [
    3.781_090_314_581_937e-1,
    -9.604_229_221_242_318e-2,
    0.5,
    2.179_332_607_542_295e-1,
];
pub(super) const ROS34PW2_B: [f64; 4] = [
    2.421_238_070_609_534_6e-1,
    -1.223_250_583_904_514_7,
    1.545_260_255_335_102,
    ROS34PW2_GAMMA,
];
