//! Vehicle parameters (Sec. 4 of the paper) and the wheel geometry derived from them.

/// Physical parameters of the 4WD SSMR, SI units. Names follow the paper.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct VehicleParams {
    /// Mass m, kg.
    pub m: f32,
    /// Yaw inertia I about the COM, kg m^2.
    pub i: f32,
    /// Rolling friction coefficient mu_x (Eq. 14), dimensionless.
    pub mu_x: f32,
    /// Lateral sliding friction coefficient mu_y (Eq. 14), dimensionless.
    pub mu_y: f32,
    /// Wheel radius r, m.
    pub r: f32,
    /// COM to front axle a, m.
    pub a: f32,
    /// COM to rear axle b, m.
    pub b: f32,
    /// Half track c, m.
    pub c: f32,
    /// COM ahead of the geometric centre (COG) d, m; the paper's geometry gives d = (b - a)/2.
    pub d: f32,
    /// Inertia of one wheel about its axle I_w, kg m^2. The paper does not give it; 0.1 is a
    /// 0.2 m wheel of about 5 kg with its gearbox reflected.
    pub i_w: f32,
    /// Gravity g, m/s^2.
    pub g: f32,
}

impl VehicleParams {
    /// The paper's vehicle (Sec. 4) with I_w = 0.1 kg m^2.
    pub const PAPER: Self = Self {
        m: 150.0,
        i: 30.0,
        mu_x: 0.003,
        mu_y: 0.6,
        r: 0.2,
        a: 0.2,
        b: 0.3,
        c: 0.45,
        d: 0.05,
        i_w: 0.1,
        g: 9.81,
    };

    /// Normal load on each front and each rear wheel, N (Eq. 15).
    pub fn normal_loads(&self) -> (f32, f32) {
        let half_weight = self.m * self.g / 2.0;
        let l = self.a + self.b;
        (self.b / l * half_weight, self.a / l * half_weight)
    }

    /// Contact points of the wheels relative to the COM in the body frame (x forward, y left),
    /// m, in the paper's wheel order fl, rl, fr, rr.
    pub fn wheel_positions(&self) -> [[f32; 2]; 4] {
        [
            [self.a, self.c],
            [-self.b, self.c],
            [self.a, -self.c],
            [-self.b, -self.c],
        ]
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self::PAPER
    }
}
