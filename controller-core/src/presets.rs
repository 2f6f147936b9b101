//! The four controllers compared in the paper, with its gains (Sec. 4) and our documented
//! choices for what it leaves open (the chattering-reduction blocks, the torque limit).

use crate::controller::{ControllerConfig, InputLimits};
use crate::kinematic::{CommandLimits, FlGains, KinematicLaw, OrientingLaw, VfoGains};
use crate::math::Sign;
use crate::params::VehicleParams;
use crate::robust::{EsoParams, StaChannel, StaParams};
use crate::traction::TractionParams;
use crate::trajectory::Path;
use crate::velocity::{Shaping, SmcParams, VelocityLaw, VelocityParams};

/// The controller combinations of the paper plus the Fierro-Lewis baseline. Serialized by
/// [`ControllerKind::name`] (`vfo-pid-smc`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
#[non_exhaustive]
pub enum ControllerKind {
    /// Fierro-Lewis (Eq. 24) + CTM.
    FlCtm,
    /// VFO with the original orienting law + CTM (the paper's Fig. 7).
    VfoCtm,
    /// VFO with the original orienting law + CTM + SMC (Fig. 8).
    VfoSmc,
    /// VFO with the multi-parameter orienting law (Eq. 30) + CTM + SMC.
    VfoPidSmc,
    /// VFO with the multi-parameter orienting law + CTM + super-twisting with a linear core
    /// (beyond the paper: `robust::sta_step`).
    VfoSta,
    /// VFO with the multi-parameter orienting law + CTM + an extended-state observer's
    /// disturbance cancelled (beyond the paper: `robust::eso_step`).
    VfoEso,
}

impl ControllerKind {
    /// Every kind, in the order of the paper's comparison.
    pub const ALL: [ControllerKind; 6] = [
        Self::FlCtm,
        Self::VfoCtm,
        Self::VfoSmc,
        Self::VfoPidSmc,
        Self::VfoSta,
        Self::VfoEso,
    ];

    /// The name used on the command line and in logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::FlCtm => "fl-ctm",
            Self::VfoCtm => "vfo-ctm",
            Self::VfoSmc => "vfo-smc",
            Self::VfoPidSmc => "vfo-pid-smc",
            Self::VfoSta => "vfo-sta",
            Self::VfoEso => "vfo-eso",
        }
    }

    /// The kind of this [`ControllerKind::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// The drives' top wheel speed, rad/s: their motor's no-load speed (hil-sim's drive model),
/// from which the command limits are derived (`CommandLimits::for_vehicle`).
pub const WHEEL_SPEED_MAX_RADPS: f32 = 30.0;

/// Drive torque limit per wheel, N m. The steady circle at 0.5 m/s needs about 25 N m per wheel
/// nominal and 87 N m at 87.5 % perturbation (reduced model); 150 N m leaves room to correct.
pub const TAU_MAX_NM: f32 = 150.0;

/// The paper's VFO gains with the crab feedforward (`kinematic::crab_feedforward`) adapting at
/// 0.5 1/s: on the 1.5 m circle at 1 m/s its error decays with a time constant of about 6 s
/// (the normalised gradient's rate 0.5 (w^2 + w^6) / (1 + w^2 + w^6)), slow enough that the
/// drift it feeds forward follows the path's curvature rather than the robot's yaw wobble.
/// Measured (figure-eight, p = 0, direct): 0.5 gives 11.4 mm steady RMS, 2 gives 12.3 mm, 8
/// gives 12.9 mm.
pub const VFO_GAINS: VfoGains = VfoGains {
    gamma_crab: 0.5,
    ..VfoGains::PAPER
};

/// Half-width of the boundary layer of the friction signs in Rbar, m/s of wheel contact speed
/// (evaluated at the command): under the 0.04 m/s the front wheels slide sideways on the
/// paper circle, so the compensation there is the full Coulomb force, while a command whose
/// yaw rate crosses zero on a straight line no longer flips the friction moment in one step.
pub const FRICTION_SIGN_WIDTH_MPS: f32 = 0.03;

/// Side-force saturation, N: 2 * 120 N m / r, so that D F stays 30 N m under the torque limit
/// for the wheel-inertia term of Eq. 33.
pub const FORCE_LIMIT_N: f32 = 1200.0;

/// The paper's SMC gains with our shaping (Sec. 4 names the blocks, not their values).
///
/// With sgn at rho_v = 100 m/s^2 and rho_w = 225 rad/s^2 the switching term asks for side
/// forces of 15 kN: unless sigma itself is saturated, F sits at its saturation and the loop
/// settles into a bang-bang limit cycle (README, "The paper's SMC gains"). So sigma is
/// saturated at about the size of the uncertainty it must reject at 87.5 % perturbation:
/// |n_2| = (1.875^2 - 1) x 221.5 N m / 30.4 kg m^2 = 18 rad/s^2 of unmodelled friction moment
/// (reduced model), so 25 rad/s^2; |n_1| is a fraction of 1 m/s^2, so 2 m/s^2. Its rate is
/// limited to 5 m/s^3 and 15 rad/s^3, which turns the switching into an integral of sgn(e)
/// that settles on the uncertainty and dithers about it; the 20 ms low-pass smooths the steps.
/// The dither is a relay limit cycle whose amplitude grows with that rate: the yaw-rate ripple
/// on the straight line (p = 0, direct) is 0.041 rad/s at 60 rad/s^3, 0.020 at 30 and 0.010 at
/// 15, so 15 keeps it at half the 0.02 rad/s bound; sigma_w then takes 1.7 s to reach its
/// limit, against the 5-10 s the VFO takes to settle.
pub const PAPER_SMC: SmcParams = SmcParams {
    rho_v: 100.0,
    rho_w: 225.0,
    sign: Sign::Hard,
    sigma_v: Shaping {
        tau_s: 0.02,
        max_rate: 5.0,
        limit: 2.0,
    },
    sigma_w: Shaping {
        tau_s: 0.02,
        max_rate: 15.0,
        limit: 25.0,
    },
};

/// Bounds L on the rates of change of the unmodelled accelerations [v, w], m/s^3 and rad/s^3,
/// from which the continuous laws' gains follow.
///
/// The accelerations themselves, as the robust term must supply them in u: at p = 0.875 the
/// reduced model's friction moment is 1.875^2 times the nominal 221.5 N m, so
/// |n_w| = (1.875^2 - 1) x 221.5 / 30.4 = 18.3 rad/s^2, and |n_v| about 2 m/s^2; at p = 1.5,
/// (2.5^2 - 1) x 221.5 / 30.4 = 38.3 rad/s^2 and about 4.2 m/s^2 (the same ratio). On the full
/// plant an observer at 100 rad/s sees at most 27.8 rad/s^2 and 3.4 m/s^2 at p = 1.5.
///
/// Their rates, from that observer's estimate differenced over 10 ms on every preset at
/// p = 1.5: at most 232 rad/s^3 and 63 m/s^3, in the first second (the start from rest, where
/// the tyres go from sticking to sliding and the traction control cuts in); after 3 s at most
/// 11 rad/s^3 and 0.9 m/s^3 on the figure-eight (its changing curvature), 1.4 and 0.05 on the
/// circle, 2.1 and 0.02 on the line. L covers the start: 65 m/s^3 and 250 rad/s^3.
pub const DISTURBANCE_RATE: [f32; 2] = [65.0, 250.0];

/// Natural frequency of the super-twisting law's linear core, rad/s, from the loop's lag
/// budget. Inside the core the law is a PI whose proportional gain 1.43 omega (plus K_eta)
/// sets the velocity loop's crossover, and the loop carries up to 17 ms of lag: the pose
/// sensor's latency (to 10 ms, the range hil-sim's campaigns sample), the 5 ms force low-pass,
/// the 1 ms drive and the 1 ms period. At 20 rad/s the crossover is about 39 rad/s, where the
/// lags take 38 degrees and the PI's integral 15, leaving 37 degrees of margin. At 50 rad/s
/// (crossover 82 rad/s) the margin is gone past about 6 ms of latency: measured on the bus at
/// p = 0, a yaw-rate limit cycle of 0.09-0.17 rad/s and 240-360 N of chattering at 6-10 ms.
pub const STA_CORE_RADPS: f32 = 20.0;

/// The observer's bandwidth, rad/s: tens of rad/s, inside the 5 ms force low-pass and the
/// 1 ms drive lag (14 and 3 degrees of phase at 50 rad/s); its estimate lags a disturbance ramp
/// of rate L by 2 L / omega_o, 0.44 rad/s^2 on the figure-eight after the start. With the
/// estimate cancelled the controller is K_eta + omega_o^2 (s + K_eta) / (s (s + 2 omega_o)), a
/// PI behind a filter (continuous-time view): the loop crosses over at about 33 rad/s, where
/// the 17 ms of lag of [`STA_CORE_RADPS`] leave 32 degrees (measured on the bus at p = 0: 3.1 N
/// of chattering at 0 to 10 ms of pose latency).
pub const ESO_BANDWIDTH_RADPS: f32 = 50.0;

/// Super-twisting with Levant's k1 = 1.5 L^(1/2), k2 = 1.1 L for L = [`DISTURBANCE_RATE`], and
/// the linear core that makes it, for |s| < delta = k2 / omega^2 with omega =
/// [`STA_CORE_RADPS`], the PI s^2 + 28.6 s + 400 (damping 0.72, 0.97 with K_eta):
/// `StaChannel::from_bound(L, 20)`, whose digits a test checks. Outside the core (the start,
/// the first metre off the path) it is the super-twisting law proper, which converges in
/// finite time for a disturbance whose rate stays under L.
pub const STA: StaParams = StaParams {
    v: StaChannel {
        k1: 12.09,
        k2: 71.5,
        delta: 0.178_75,
    },
    w: StaChannel {
        k1: 23.72,
        k2: 275.0,
        delta: 0.687_5,
    },
};

/// K_eta of Eq. 34 on both channels, 1/s: the paper's diag(10, 10).
pub const K_ETA: f32 = 10.0;

/// The integral gain of the observer law, 1/s^2, both channels: k_i = (K_eta / 2)^2 = 25 with
/// [`K_ETA`], so that the error's own dynamics e'' + K_eta e' + k_i e (the integral
/// with the proportional term) are critically damped, a double pole at K_eta / 2 = 5 rad/s:
/// the observer's lag behind a ramp (the figure-eight's loops) goes in a fifth of a second
/// and leaves no steady error, without overshoot. Its zero at k_i / K_eta = 2.5 rad/s sits
/// far under the 33 rad/s crossover of [`ESO_BANDWIDTH_RADPS`]: 1.4 of the 32 degrees of
/// margin behind 17 ms of lag (2 at 30 ms). Measured, direct, figure-eight at p = 0.875:
/// w_c - w averaged over 0.5 s, 0.013 rad/s RMS without it, 0.005 with it.
pub const ESO_INTEGRAL_PER_S2: f32 = (K_ETA / 2.0) * (K_ETA / 2.0);

/// The observer's double pole at [`ESO_BANDWIDTH_RADPS`] on both channels: l1 = 0.093,
/// l2 = 2.27 / s at 1 kHz (`robust::eso_gains`); k_i = [`ESO_INTEGRAL_PER_S2`].
pub const ESO: EsoParams = EsoParams {
    omega_v_radps: ESO_BANDWIDTH_RADPS,
    omega_w_radps: ESO_BANDWIDTH_RADPS,
    k_i_v_per_s2: ESO_INTEGRAL_PER_S2,
    k_i_w_per_s2: ESO_INTEGRAL_PER_S2,
};

/// The gains of every law, so that one set tunes each [`ControllerKind`]: the kind picks the
/// ones it runs ([`ControllerConfig::tuned`]), so a comparison of kinds shares them.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Tuning {
    /// The VFO kinds' kinematic gains.
    pub vfo: VfoGains,
    /// The Fierro-Lewis kind's kinematic gains.
    pub fl: FlGains,
    /// The computed torque level every kind runs.
    pub velocity: VelocityParams,
    /// The sliding-mode term of the SMC kinds.
    pub smc: SmcParams,
    /// The super-twisting term of vfo-sta.
    pub sta: StaParams,
    /// The observer of vfo-eso.
    pub eso: EsoParams,
}

impl Tuning {
    /// The paper's gains (Sec. 4) with our documented choices.
    pub const PAPER: Self = Self {
        vfo: VFO_GAINS,
        fl: FlGains::DEFAULT,
        velocity: VelocityParams {
            k_eta: [K_ETA, K_ETA],
            force: Shaping {
                tau_s: 0.005,
                max_rate: 50_000.0,
                limit: FORCE_LIMIT_N,
            },
            friction_sign: Sign::Boundary {
                width: FRICTION_SIGN_WIDTH_MPS,
            },
            eta_c_dot_tau_s: 0.01,
            tau_max: TAU_MAX_NM,
        },
        smc: PAPER_SMC,
        sta: STA,
        eso: ESO,
    };
}

impl ControllerConfig {
    /// The paper's vehicle, gains and circle for `kind`, at the 1 kHz control rate.
    pub fn paper(kind: ControllerKind) -> Self {
        Self::tuned(kind, &Tuning::PAPER)
    }

    /// The paper's vehicle and circle at the 1 kHz control rate, running `kind` with the gains
    /// of `tuning` that it uses.
    pub fn tuned(kind: ControllerKind, tuning: &Tuning) -> Self {
        let kinematic = match kind {
            ControllerKind::FlCtm => KinematicLaw::FierroLewis(tuning.fl),
            ControllerKind::VfoCtm | ControllerKind::VfoSmc => KinematicLaw::Vfo {
                gains: tuning.vfo,
                law: OrientingLaw::Original,
            },
            ControllerKind::VfoPidSmc | ControllerKind::VfoSta | ControllerKind::VfoEso => {
                KinematicLaw::Vfo {
                    gains: tuning.vfo,
                    law: OrientingLaw::MultiParameter,
                }
            }
        };
        let velocity_law = match kind {
            ControllerKind::FlCtm | ControllerKind::VfoCtm => VelocityLaw::Ctm,
            ControllerKind::VfoSmc | ControllerKind::VfoPidSmc => VelocityLaw::Smc(tuning.smc),
            ControllerKind::VfoSta => VelocityLaw::Sta(tuning.sta),
            ControllerKind::VfoEso => VelocityLaw::Eso(tuning.eso),
        };
        Self {
            vehicle: VehicleParams::PAPER,
            kinematic,
            velocity: tuning.velocity,
            velocity_law,
            path: Path::PAPER_CIRCLE,
            dt: 1e-3,
            limits: InputLimits::DEFAULT,
            commands: CommandLimits::for_vehicle(&VehicleParams::PAPER, WHEEL_SPEED_MAX_RADPS),
            traction: TractionParams::DEFAULT,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_super_twisting_gains_are_those_of_the_stated_bounds() {
        for (ch, l) in [(STA.v, DISTURBANCE_RATE[0]), (STA.w, DISTURBANCE_RATE[1])] {
            let want = StaChannel::from_bound(l, STA_CORE_RADPS);
            for (got, want) in [(ch.k1, want.k1), (ch.k2, want.k2), (ch.delta, want.delta)] {
                assert!((got - want).abs() <= 1e-3 * want, "{ch:?} against {want}");
            }
        }
    }

    #[test]
    fn every_kind_reads_back_from_its_name() {
        for kind in ControllerKind::ALL {
            assert_eq!(ControllerKind::from_name(kind.name()), Some(kind));
        }
        assert_eq!(
            ControllerKind::from_name("vfo-sta"),
            Some(ControllerKind::VfoSta)
        );
    }
}
