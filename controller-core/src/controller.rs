//! The `step` entry point: measurement in, four wheel torques out.

use crate::kinematic::{
    fierro_lewis, limit_command, vfo, CommandLimits, KinematicLaw, KinematicOutput, KinematicState,
    RobotState,
};
use crate::math::Sign;
use crate::params::VehicleParams;
use crate::range::{ConfigError, Range};
use crate::traction::{traction, TractionParams};
use crate::trajectory::{reference, Path, Reference};
use crate::velocity::{velocity_step, VelocityLaw, VelocityOutput, VelocityParams, VelocityState};
use core::fmt;

/// Everything the controller is built from. [`ControllerConfig::validate`] checks it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerConfig {
    /// The controller's (nominal) model of the vehicle.
    pub vehicle: VehicleParams,
    /// The kinematic law and its gains.
    pub kinematic: KinematicLaw,
    /// The velocity level's computed torque part: gains, shaping and limits.
    pub velocity: VelocityParams,
    /// The velocity law on top of it: CTM alone, or CTM + SMC.
    pub velocity_law: VelocityLaw,
    /// The reference path.
    pub path: Path,
    /// Control period, s.
    pub dt: f32,
    /// The bounds a measurement must be within (else the step gives zero torque).
    pub limits: InputLimits,
    /// Bounds on the kinematic command and its rates.
    pub commands: CommandLimits,
    /// The traction control on the wheel torques.
    pub traction: TractionParams,
}

/// Measurements outside these bounds are rejected (and give zero torque).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputLimits {
    /// |X|, |Y| bound, m.
    pub position_m: f32,
    /// |theta| bound, rad (the heading may be unwrapped over many turns).
    pub theta_rad: f32,
    /// |v_x| and |v_y| bound, m/s.
    pub v_x_mps: f32,
    /// |w| bound, rad/s.
    pub w_radps: f32,
    /// |omega| bound of each wheel speed, rad/s.
    pub wheel_radps: f32,
}

impl InputLimits {
    /// A 150 kg robot on a 1 km site: 5 m/s and 10 rad/s are well beyond what it can do.
    pub const DEFAULT: Self = Self {
        position_m: 1000.0,
        theta_rad: 1.0e4,
        v_x_mps: 5.0,
        w_radps: 10.0,
        wheel_radps: 100.0,
    };
}

/// One measurement: pose and body velocities of the COM at time `t`, and the wheel speeds.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Measurement {
    /// Time since the start of the trajectory, s, or of its current period for a path that
    /// repeats (`trajectory::PathClock`: a run of any length keeps sub-tick steps). Any
    /// finite t >= 0 is taken; no run is too long.
    pub t: f32,
    /// Pose and body velocities of the COM.
    pub state: RobotState,
    /// Wheel speeds [fl, rl, fr, rr], rad/s (the traction control compares them with the
    /// body's speed at each wheel).
    pub omega: [f32; 4],
}

/// The measurement fields, named in errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Field {
    /// Time `t`, s.
    T,
    /// COM position `x`, m.
    X,
    /// COM position `y`, m.
    Y,
    /// Heading `theta`, rad.
    Theta,
    /// Forward speed `v_x`, m/s.
    Vx,
    /// Yaw rate `w`, rad/s.
    W,
    /// Lateral speed `v_y`, m/s.
    Vy,
    /// Front-left wheel speed, rad/s.
    OmegaFl,
    /// Rear-left wheel speed, rad/s.
    OmegaRl,
    /// Front-right wheel speed, rad/s.
    OmegaFr,
    /// Rear-right wheel speed, rad/s.
    OmegaRr,
}

impl Field {
    /// Its name in messages (`v_x`, `omega_fl`).
    pub fn name(self) -> &'static str {
        match self {
            Field::T => "t",
            Field::X => "x",
            Field::Y => "y",
            Field::Theta => "theta",
            Field::Vx => "v_x",
            Field::W => "w",
            Field::Vy => "v_y",
            Field::OmegaFl => "omega_fl",
            Field::OmegaRl => "omega_rl",
            Field::OmegaFr => "omega_fr",
            Field::OmegaRr => "omega_rr",
        }
    }
}

/// Why a step gave zero torque.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum StepError {
    /// A measured value is NaN or infinite.
    NonFinite {
        /// Which.
        field: Field,
        /// Its value.
        value: f32,
    },
    /// A measured value is outside its bound (`InputLimits`).
    OutOfRange {
        /// Which.
        field: Field,
        /// Its value.
        value: f32,
        /// The bound on its magnitude.
        limit: f32,
    },
    /// The time is before the path's start.
    NegativeTime {
        /// Its value, s.
        value: f32,
    },
    /// The computation produced a non-finite torque (never seen; guarded all the same).
    NonFiniteOutput,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::NonFinite { field, value } => {
                write!(f, "measurement {} is {value}", field.name())
            }
            StepError::OutOfRange {
                field,
                value,
                limit,
            } => {
                write!(
                    f,
                    "measurement {} = {value} is outside +-{limit}",
                    field.name()
                )
            }
            StepError::NegativeTime { value } => {
                write!(f, "measurement t = {value} s is before the path's start")
            }
            StepError::NonFiniteOutput => write!(f, "the control law produced a non-finite torque"),
        }
    }
}

impl core::error::Error for StepError {}

/// What one step computed besides the torques.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Diagnostics {
    /// The reference at the step's time.
    pub reference: Reference,
    /// What the kinematic level computed.
    pub kinematic: KinematicOutput,
    /// What the velocity level computed.
    pub velocity: VelocityOutput,
    /// Wheel torques [fl, rl, fr, rr] after the traction control (what the step returns), N m.
    pub tau: [f32; 4],
}

/// The result of one step: the torques to apply (zero on any error) and whether the step
/// computed them; with the `diagnostics` feature, what it computed is
/// [`Controller::diagnostics`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Wheel torque commands [fl, rl, fr, rr], N m.
    pub torques: [f32; 4],
    /// The reference COM pose q_d = [X_d, Y_d, theta_d] the step tracked (m, rad); zero on an
    /// error. For status reports of the tracking error.
    pub q_d: [f32; 3],
    /// `Err` when the step refused its measurement or its result (the torques are then zero).
    pub outcome: Result<(), StepError>,
}

/// Fixed-size state of the whole controller.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ControllerState {
    /// The kinematic level's state.
    pub kinematic: KinematicState,
    /// The velocity level's state.
    pub velocity: VelocityState,
}

/// The VFO (or Fierro-Lewis) + CTM/SMC controller.
#[derive(Clone, Debug)]
pub struct Controller {
    config: ControllerConfig,
    state: ControllerState,
    /// What the last successful step computed, kept for a simulator's log. Off on the board:
    /// keeping it costs about 100 instructions a period on the Cortex-M4F.
    #[cfg(feature = "diagnostics")]
    diag: Diagnostics,
}

impl Controller {
    /// A controller at rest, or the first value of `config` that cannot work.
    pub fn new(config: ControllerConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            config,
            state: ControllerState::default(),
            #[cfg(feature = "diagnostics")]
            diag: Diagnostics::default(),
        })
    }

    /// At rest again on `path`, as [`Controller::new`] left it: the state (and the
    /// diagnostics) cleared, the rest of the configuration kept as validated there (a path is
    /// not a value the step divides by or relies on: `validate` has nothing to check in it).
    pub fn restart(&mut self, path: Path) {
        self.config.path = path;
        self.state = ControllerState::default();
        #[cfg(feature = "diagnostics")]
        {
            self.diag = Diagnostics::default();
        }
    }

    /// `config` in place of its configuration, checked first: the first value that cannot
    /// work, with the controller left as it was; or the controller at rest on `config`.
    pub fn reconfigure(&mut self, config: ControllerConfig) -> Result<(), ConfigError> {
        config.validate()?;
        self.config = config;
        self.restart(config.path);
        Ok(())
    }

    /// Its state after the last step.
    pub fn state(&self) -> &ControllerState {
        &self.state
    }

    /// What the last successful step computed (all zero before the first).
    #[cfg(feature = "diagnostics")]
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diag
    }

    /// One control period: validate, reference, kinematic level, velocity level. On any error
    /// the torques are zero and the state is left as it was.
    pub fn step(&mut self, m: &Measurement) -> Step {
        let r = reference(&self.config.path, self.config.vehicle.d, m.t);
        self.step_to(m, &r)
    }

    /// [`Controller::step`] against the reference `r` instead of the configured path's at
    /// `m.t`: a route's ([`crate::route::Cursor::reference`]).
    pub fn step_to(&mut self, m: &Measurement, r: &Reference) -> Step {
        let result = self.compute(m, r);
        self.finish(result)
    }

    /// One control period that follows the command `eta_c` = [v_c, w_c] (m/s, rad/s) in
    /// place of the kinematic level's (a posture law's, `crate::posture`): the same limits,
    /// velocity level and traction control; with the velocity law's robust term when
    /// `robust`, else its computed-torque part alone (Eq. 34 without sigma: on a robot all but
    /// at rest, a switching term acts on the encoders' quantization and dithers). `r`: the
    /// reference to report it against (the goal at rest).
    pub fn step_command(
        &mut self,
        m: &Measurement,
        eta_c: [f32; 2],
        r: &Reference,
        robust: bool,
    ) -> Step {
        let kin = KinematicOutput {
            v_c: eta_c[0],
            w_c: eta_c[1],
            ..Default::default()
        };
        let law = if robust {
            self.config.velocity_law
        } else {
            VelocityLaw::Ctm
        };
        let result = validate(m, &self.config.limits)
            .and_then(|()| self.follow(m, r, kin, self.state.kinematic, &law));
        self.finish(result)
    }

    fn finish(&mut self, result: Result<(Diagnostics, ControllerState), StepError>) -> Step {
        match result {
            Ok((diag, next)) => {
                self.state = next;
                #[cfg(feature = "diagnostics")]
                {
                    self.diag = diag;
                }
                Step {
                    torques: diag.tau,
                    q_d: diag.reference.q_d,
                    outcome: Ok(()),
                }
            }
            Err(e) => Step {
                torques: [0.0; 4],
                q_d: [0.0; 3],
                outcome: Err(e),
            },
        }
    }

    fn compute(
        &self,
        m: &Measurement,
        r: &Reference,
    ) -> Result<(Diagnostics, ControllerState), StepError> {
        let c = &self.config;
        validate(m, &c.limits)?;
        let q = &m.state;
        let before = &self.state.kinematic;
        let (kin, kin_state) = match c.kinematic {
            KinematicLaw::Vfo { gains, law } => vfo(&gains, law, c.vehicle.d, q, r, before, c.dt),
            KinematicLaw::FierroLewis(g) => (fierro_lewis(&g, c.vehicle.d, q, r), *before),
        };
        self.follow(m, r, kin, kin_state, &c.velocity_law)
    }

    /// The kinematic command `kin` limited, then the velocity level (by `law`) and the traction
    /// control. (Inlined into both callers: called, it cost the preset's period 170
    /// instructions on the Cortex-M4F.)
    #[inline(always)]
    fn follow(
        &self,
        m: &Measurement,
        r: &Reference,
        mut kin: KinematicOutput,
        mut kin_state: KinematicState,
        law: &VelocityLaw,
    ) -> Result<(Diagnostics, ControllerState), StepError> {
        let c = &self.config;
        let q = &m.state;
        let before = &self.state.kinematic;
        let last = before.eta_c.unwrap_or([q.v_x, q.w]);
        (kin.eta_c, kin.limited) = limit_command(&c.commands, [kin.v_c, kin.w_c], last, c.dt);
        kin_state.eta_c = Some(kin.eta_c);
        if kin.limited {
            // No wind-up: the integral of e_a (Eq. 30) holds while the command is limited.
            kin_state.e_a_int = before.e_a_int;
        }
        let (vel, vel_state) = velocity_step(
            &c.velocity,
            law,
            &c.vehicle,
            kin.eta_c,
            [q.v_x, q.w],
            &self.state.velocity,
            c.dt,
        );
        let tau = traction(&c.traction, &c.vehicle, vel.tau, m.omega, q.v_x, q.w);
        if !tau.iter().all(|t| t.is_finite()) {
            return Err(StepError::NonFiniteOutput);
        }
        let diag = Diagnostics {
            reference: *r,
            kinematic: kin,
            velocity: vel,
            tau,
        };
        Ok((
            diag,
            ControllerState {
                kinematic: kin_state,
                velocity: vel_state,
            },
        ))
    }
}

fn validate(m: &Measurement, l: &InputLimits) -> Result<(), StepError> {
    let q = &m.state;
    let checks = [
        (Field::X, q.x, l.position_m),
        (Field::Y, q.y, l.position_m),
        (Field::Theta, q.theta, l.theta_rad),
        (Field::Vx, q.v_x, l.v_x_mps),
        (Field::W, q.w, l.w_radps),
        (Field::Vy, q.v_y, l.v_x_mps),
        (Field::OmegaFl, m.omega[0], l.wheel_radps),
        (Field::OmegaRl, m.omega[1], l.wheel_radps),
        (Field::OmegaFr, m.omega[2], l.wheel_radps),
        (Field::OmegaRr, m.omega[3], l.wheel_radps),
    ];
    for (field, value, limit) in checks {
        // One comparison on the path taken every period: NaN and infinities fail it too.
        let within = value.abs() <= limit;
        if !within {
            return Err(if value.is_finite() {
                StepError::OutOfRange {
                    field,
                    value,
                    limit,
                }
            } else {
                StepError::NonFinite { field, value }
            });
        }
    }
    // no upper bound: a run may last for years (the time is reduced by the path's period)
    if !m.t.is_finite() {
        return Err(StepError::NonFinite {
            field: Field::T,
            value: m.t,
        });
    }
    if m.t < 0.0 {
        return Err(StepError::NegativeTime { value: m.t });
    }
    Ok(())
}

fn sign_width(field: &'static str, s: Sign) -> Result<(), ConfigError> {
    match s {
        Sign::Hard => Ok(()),
        Sign::Boundary { width } => Range::POSITIVE.check(field, width),
    }
}

impl ControllerConfig {
    /// Checks every value the step divides by or relies on, and names the first bad one by its
    /// path in this struct (`vehicle.m`, `velocity_law.rho_v`, `dt`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let v = &self.vehicle;
        let vel = &self.velocity;
        for (field, value) in [
            ("vehicle.m", v.m),
            ("vehicle.i", v.i),
            ("vehicle.r", v.r),
            ("vehicle.a", v.a),
            ("vehicle.b", v.b),
            ("vehicle.c", v.c),
            ("vehicle.g", v.g),
            ("dt", self.dt),
            ("velocity.tau_max", vel.tau_max),
            ("velocity.force.limit", vel.force.limit),
            ("velocity.force.max_rate", vel.force.max_rate),
            ("commands.v_mps", self.commands.v_mps),
            ("commands.w_radps", self.commands.w_radps),
            ("commands.a_mps2", self.commands.a_mps2),
            ("commands.alpha_radps2", self.commands.alpha_radps2),
            ("traction.band_mps", self.traction.band_mps),
        ] {
            Range::POSITIVE.check(field, value)?;
        }
        for (field, value) in [
            ("vehicle.mu_x", v.mu_x),
            ("vehicle.mu_y", v.mu_y),
            ("vehicle.i_w", v.i_w),
            ("vehicle.d", v.d),
            ("velocity.force.tau_s", vel.force.tau_s),
            ("velocity.eta_c_dot_tau_s", vel.eta_c_dot_tau_s),
            ("velocity.k_eta[0]", vel.k_eta[0]),
            ("velocity.k_eta[1]", vel.k_eta[1]),
        ] {
            Range::NON_NEGATIVE.check(field, value)?;
        }
        Range::NON_NEGATIVE.check("traction.slip_mps", self.traction.slip_mps)?;
        if let KinematicLaw::Vfo { gains: g, .. } = self.kinematic {
            for (field, value) in [
                ("kinematic.gains.k_c", g.k_c),
                ("kinematic.gains.k_1", g.k_1),
                ("kinematic.gains.k_2", g.k_2),
                ("kinematic.gains.k_3", g.k_3),
                ("kinematic.gains.gamma_crab", g.gamma_crab),
            ] {
                Range::NON_NEGATIVE.check(field, value)?;
            }
        }
        sign_width("velocity.friction_sign.width", vel.friction_sign)?;
        if let VelocityLaw::Smc(s) = self.velocity_law {
            Range::NON_NEGATIVE.check("velocity_law.rho_v", s.rho_v)?;
            Range::NON_NEGATIVE.check("velocity_law.rho_w", s.rho_w)?;
            sign_width("velocity_law.sign.width", s.sign)?;
            let sigma_keys = [
                (
                    [
                        "velocity_law.sigma_v.tau_s",
                        "velocity_law.sigma_v.max_rate",
                        "velocity_law.sigma_v.limit",
                    ],
                    s.sigma_v,
                ),
                (
                    [
                        "velocity_law.sigma_w.tau_s",
                        "velocity_law.sigma_w.max_rate",
                        "velocity_law.sigma_w.limit",
                    ],
                    s.sigma_w,
                ),
            ];
            for ([tau, rate, limit], sh) in sigma_keys {
                Range::NON_NEGATIVE.check(tau, sh.tau_s)?;
                Range::POSITIVE.check(rate, sh.max_rate)?;
                Range::POSITIVE.check(limit, sh.limit)?;
            }
        }
        if let VelocityLaw::Sta(s) = self.velocity_law {
            for (field, value) in [
                ("velocity_law.v.k1", s.v.k1),
                ("velocity_law.v.k2", s.v.k2),
                ("velocity_law.w.k1", s.w.k1),
                ("velocity_law.w.k2", s.w.k2),
            ] {
                Range::NON_NEGATIVE.check(field, value)?;
            }
            Range::POSITIVE.check("velocity_law.v.delta", s.v.delta)?;
            Range::POSITIVE.check("velocity_law.w.delta", s.w.delta)?;
        }
        if let VelocityLaw::Eso(e) = self.velocity_law {
            Range::POSITIVE.check("velocity_law.omega_v_radps", e.omega_v_radps)?;
            Range::POSITIVE.check("velocity_law.omega_w_radps", e.omega_w_radps)?;
            Range::NON_NEGATIVE.check("velocity_law.k_i_v_per_s2", e.k_i_v_per_s2)?;
            Range::NON_NEGATIVE.check("velocity_law.k_i_w_per_s2", e.k_i_w_per_s2)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::ControllerKind;

    fn start() -> Measurement {
        Measurement {
            t: 0.5,
            state: RobotState {
                x: 2.0,
                y: 0.1,
                theta: 0.8,
                v_x: 0.3,
                w: 0.1,
                v_y: 0.0,
            },
            // rolling without slip at v_x 0.3, w 0.1: (v -+ c w) / r
            omega: [1.275, 1.275, 1.725, 1.725],
        }
    }

    #[test]
    #[cfg(feature = "diagnostics")]
    fn the_e_a_integral_holds_while_the_command_is_limited() {
        // At rest, facing away from the path: the VFO asks for a fast turn that the rate
        // limit spreads over many periods.
        let mut c = Controller::new(ControllerConfig::paper(ControllerKind::VfoPidSmc)).unwrap();
        let m = |t: f32| Measurement {
            t,
            state: RobotState {
                x: 2.0,
                y: 0.0,
                theta: -1.5,
                v_x: 0.0,
                w: 0.0,
                v_y: 0.0,
            },
            ..Default::default()
        };
        let mut limited = 0;
        for k in 0..200 {
            c.step(&m(k as f32 * 1e-3)).outcome.unwrap();
            let kin = c.diagnostics().kinematic;
            let [v, w] = kin.eta_c;
            let l = ControllerConfig::paper(ControllerKind::VfoPidSmc).commands;
            assert!(v.abs() <= l.v_mps && w.abs() <= l.w_radps, "{kin:?}");
            assert!(
                w.abs() <= l.alpha_radps2 * 1e-3 * (k + 1) as f32 + 1e-5,
                "{kin:?}"
            );
            if kin.limited {
                limited += 1;
                assert_eq!(c.state().kinematic.e_a_int, 0.0, "wound up at {k}");
            }
        }
        assert!(limited > 100, "the limits acted in {limited} periods");
    }

    #[test]
    fn non_finite_or_out_of_range_input_gives_zero_torque_a_typed_error_and_no_state_change() {
        for kind in ControllerKind::ALL {
            let mut c = Controller::new(ControllerConfig::paper(kind)).unwrap();
            let good = c.step(&start());
            assert!(good.outcome.is_ok() && good.torques.iter().any(|t| *t != 0.0));
            let before = *c.state();
            let cases: [(Measurement, Field); 10] = [
                (
                    Measurement {
                        t: f32::NAN,
                        ..start()
                    },
                    Field::T,
                ),
                (
                    Measurement {
                        state: RobotState {
                            x: f32::INFINITY,
                            ..start().state
                        },
                        ..start()
                    },
                    Field::X,
                ),
                (
                    Measurement {
                        state: RobotState {
                            y: f32::NEG_INFINITY,
                            ..start().state
                        },
                        ..start()
                    },
                    Field::Y,
                ),
                (
                    Measurement {
                        state: RobotState {
                            theta: f32::NAN,
                            ..start().state
                        },
                        ..start()
                    },
                    Field::Theta,
                ),
                (
                    Measurement {
                        state: RobotState {
                            v_x: 99.0,
                            ..start().state
                        },
                        ..start()
                    },
                    Field::Vx,
                ),
                (
                    Measurement {
                        state: RobotState {
                            w: -11.0,
                            ..start().state
                        },
                        ..start()
                    },
                    Field::W,
                ),
                (Measurement { t: -1.0, ..start() }, Field::T),
                (
                    Measurement {
                        state: RobotState {
                            v_y: f32::INFINITY,
                            ..start().state
                        },
                        ..start()
                    },
                    Field::Vy,
                ),
                (
                    Measurement {
                        omega: [1.275, f32::NAN, 1.725, 1.725],
                        ..start()
                    },
                    Field::OmegaRl,
                ),
                (
                    Measurement {
                        omega: [1.275, 1.275, 1.725, -101.0],
                        ..start()
                    },
                    Field::OmegaRr,
                ),
            ];
            for (m, field) in cases {
                let s = c.step(&m);
                assert_eq!(s.torques, [0.0; 4], "{m:?}");
                let e = s.outcome.unwrap_err();
                match e {
                    StepError::NonFinite { field: f, .. }
                    | StepError::OutOfRange { field: f, .. } => {
                        assert_eq!(f, field, "{e}")
                    }
                    StepError::NegativeTime { .. } => assert_eq!(field, Field::T, "{e}"),
                    StepError::NonFiniteOutput => panic!("{e}"),
                }
                assert_eq!(
                    *c.state(),
                    before,
                    "a rejected measurement changed the state"
                );
            }
            // and the next good measurement gives the same torques as if nothing had happened
            let mut fresh = Controller::new(ControllerConfig::paper(kind)).unwrap();
            fresh.step(&start());
            let next = Measurement {
                t: 0.501,
                ..start()
            };
            assert_eq!(c.step(&next).torques, fresh.step(&next).torques);
        }
    }

    #[test]
    fn a_restart_is_a_new_controller_on_its_path() {
        // driven off its state at rest first, on the circle; restarted on the figure-eight, it
        // steps as a controller built there (a restart that kept any state fails this: the
        // integrals, the shaping filters and the SMC's sgn filters all moved in 200 steps)
        for kind in ControllerKind::ALL {
            let mut used = Controller::new(ControllerConfig::paper(kind)).unwrap();
            let mut m = start();
            for k in 0..200 {
                m.t = k as f32 * 1e-3;
                assert!(used.step(&m).outcome.is_ok());
            }
            assert_ne!(*used.state(), ControllerState::default(), "{kind:?}");
            used.restart(Path::FIGURE_EIGHT);
            let mut fresh = Controller::new(ControllerConfig {
                path: Path::FIGURE_EIGHT,
                ..ControllerConfig::paper(kind)
            })
            .unwrap();
            for k in 0..50 {
                m.t = k as f32 * 1e-3;
                assert_eq!(used.step(&m).torques, fresh.step(&m).torques, "{kind:?}");
            }
        }
    }

    #[test]
    fn a_configuration_refused_leaves_the_controller_as_it_was() {
        let mut c = Controller::new(ControllerConfig::paper(ControllerKind::VfoPidSmc)).unwrap();
        let mut m = start();
        for k in 0..100 {
            m.t = k as f32 * 1e-3;
            c.step(&m);
        }
        let before = c.clone();
        let mut bad = ControllerConfig::paper(ControllerKind::VfoEso);
        bad.vehicle.m = -1.0;
        let e = c.reconfigure(bad).unwrap_err();
        assert_eq!((e.field, e.value), ("vehicle.m", -1.0));
        assert_eq!(c.state(), before.state());
        let mut before = before;
        m.t = 0.1;
        assert_eq!(c.step(&m).torques, before.step(&m).torques);
        // a good one: at rest on it
        let good = ControllerConfig::paper(ControllerKind::VfoEso);
        c.reconfigure(good).unwrap();
        let mut fresh = Controller::new(good).unwrap();
        assert_eq!(c.step(&m).torques, fresh.step(&m).torques);
    }

    #[test]
    fn step_and_config_errors_are_errors_an_application_can_box() {
        fn step_in_an_application(
            c: &mut Controller,
            m: &Measurement,
        ) -> Result<(), std::boxed::Box<dyn core::error::Error>> {
            Ok(c.step(m).outcome?)
        }
        let mut c = Controller::new(ControllerConfig::paper(ControllerKind::VfoPidSmc)).unwrap();
        let bad = Measurement {
            t: f32::NAN,
            ..start()
        };
        let e = step_in_an_application(&mut c, &bad).unwrap_err();
        assert_eq!(e.to_string(), "measurement t is NaN");
        let mut cfg = ControllerConfig::paper(ControllerKind::VfoPidSmc);
        cfg.dt = -1.0;
        let e: std::boxed::Box<dyn core::error::Error> = Controller::new(cfg).unwrap_err().into();
        assert!(e.to_string().contains("-1"), "{e}");
    }

    #[test]
    fn errors_say_what_was_wrong_with_the_value() {
        let e = StepError::OutOfRange {
            field: Field::Vx,
            value: 99.0,
            limit: 5.0,
        };
        assert_eq!(e.to_string(), "measurement v_x = 99 is outside +-5");
        let mut cfg = ControllerConfig::paper(ControllerKind::VfoSmc);
        cfg.vehicle.m = -1.0;
        let e = Controller::new(cfg).unwrap_err();
        assert_eq!(e.field, "vehicle.m");
        assert!(e.to_string().contains("-1"), "{e}");
        let mut cfg = ControllerConfig::paper(ControllerKind::VfoSmc);
        if let VelocityLaw::Smc(s) = &mut cfg.velocity_law {
            s.sigma_w.max_rate = f32::NAN;
        }
        assert_eq!(
            Controller::new(cfg).unwrap_err().field,
            "velocity_law.sigma_w.max_rate"
        );
    }

    #[test]
    fn bad_gains_of_the_continuous_laws_are_named() {
        let mut cfg = ControllerConfig::paper(ControllerKind::VfoSta);
        if let VelocityLaw::Sta(s) = &mut cfg.velocity_law {
            s.w.delta = 0.0;
        }
        let e = Controller::new(cfg).unwrap_err();
        assert_eq!(e.field, "velocity_law.w.delta", "{e}");
        let mut cfg = ControllerConfig::paper(ControllerKind::VfoEso);
        if let VelocityLaw::Eso(o) = &mut cfg.velocity_law {
            o.omega_v_radps = f32::NAN;
        }
        assert_eq!(
            Controller::new(cfg).unwrap_err().field,
            "velocity_law.omega_v_radps"
        );
        let mut cfg = ControllerConfig::paper(ControllerKind::VfoEso);
        if let VelocityLaw::Eso(o) = &mut cfg.velocity_law {
            o.k_i_w_per_s2 = -1.0;
        }
        assert_eq!(
            Controller::new(cfg).unwrap_err().field,
            "velocity_law.k_i_w_per_s2"
        );
    }

    #[test]
    fn torques_stay_finite_and_bounded_over_a_sweep_of_extreme_states() {
        // large errors, the near-singular convergence field and saturation, for every law
        for kind in ControllerKind::ALL {
            let mut c = Controller::new(ControllerConfig::paper(kind)).unwrap();
            for k in 0..2000 {
                let f = k as f32;
                let m = Measurement {
                    t: f * 0.01,
                    state: RobotState {
                        x: 900.0 * libm::sinf(f * 0.37),
                        y: 2.5 * libm::cosf(f * 0.011),
                        theta: 50.0 * libm::sinf(f * 0.13),
                        v_x: 4.9 * libm::sinf(f * 0.7),
                        w: 9.9 * libm::cosf(f * 0.3),
                        v_y: 0.0,
                    },
                    omega: [0.0, 1.0, 2.0, 3.0].map(|k| 99.0 * libm::sinf(f * 0.21 + k)),
                };
                let s = c.step(&m);
                assert!(s.outcome.is_ok(), "{m:?}: {:?}", s.outcome);
                assert!(
                    s.torques.iter().all(|t| t.is_finite() && t.abs() <= 150.0),
                    "{:?}",
                    s.torques
                );
            }
        }
    }
}
