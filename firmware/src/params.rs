//! The node's parameters, declared once in [`TABLE`]: each by its scenario key, with its unit,
//! range, default, CANopen object and access. Everything else comes from the table:
//! - [`NodeParams::validate`], the whole set's check (each value in its range, then the checks
//!   across values), which the node runs before it takes a set;
//! - the object dictionary's manufacturer objects and the EDS file;
//! - the stored record ([`Record`]): the values in table order, a layout code and a CRC;
//! - hil-sim's checks of the same keys, and the README's parameter table ([`markdown`]).
//!
//! The defaults are the compiled-in configuration: [`NodeParams::DEFAULT`] is built from
//! controller-core's and this crate's constants, and each row's default is read from it.

use crate::brake::BrakeConfig;
use crate::cia402::Cia402Config;
use can_protocol::canopen::layout::LostController;
use controller_core::math::Sign;
use controller_core::presets::{Tuning, WHEEL_SPEED_MAX_RADPS};
use controller_core::range::{Edge, Range};
use controller_core::traction::TractionParams;
use controller_core::{ControllerKind, VehicleParams};
use core::fmt;
use Edge::{Ex, In};

/// The node's time limits (`AppConfig`'s own fields).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timeouts {
    /// A drive's feedback may be missing for this many control periods.
    pub feedback_periods: u32,
    /// Age of the pose before SafeStop, s.
    pub pose_s: f32,
    /// Age of a node's heartbeat before SafeStop, s.
    pub heartbeat_s: f32,
    /// Enabling may take this long, s.
    pub enable_s: f32,
    /// Stopping brakes for at most this long, s.
    pub stop_s: f32,
    /// Frames of one ID that may go missing between two accepted ones.
    pub max_lost_frames: u8,
    /// Velocity mode's deadman: no valid set-point for this long stops the robot, s.
    pub deadman_s: f32,
}

/// Which drives the node speaks to (fixed by the build or the command line: read-only).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProfileKind {
    /// can-protocol's own drives on FDCAN1.
    Native,
    /// CiA 402 drives, two on each bus.
    Cia402,
}

/// One parameter set: what the node is built from, and what it stores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeParams {
    /// The control law.
    pub controller: ControllerKind,
    /// The controller's model of the vehicle.
    pub vehicle: VehicleParams,
    /// Every law's gains and shaping (the running law uses its own).
    pub tuning: Tuning,
    /// Traction control.
    pub traction: TractionParams,
    /// The drives' top wheel speed, rad/s (the command limits come from it).
    pub wheel_speed_max_radps: f32,
    /// Control period, s (read-only).
    pub dt: f32,
    /// The drives (read-only).
    pub profile: ProfileKind,
    /// Time limits.
    pub timeouts: Timeouts,
    /// Braking to standstill.
    pub brake: BrakeConfig,
    /// CiA 402 drives' settings (taken at boot).
    pub cia402: Cia402Config,
}

impl NodeParams {
    /// The compiled-in set: the paper's controller (vfo-pid-smc) at 1 kHz, native drives.
    pub const DEFAULT: Self = Self {
        controller: ControllerKind::VfoPidSmc,
        vehicle: VehicleParams::PAPER,
        tuning: Tuning::PAPER,
        traction: TractionParams::DEFAULT,
        wheel_speed_max_radps: WHEEL_SPEED_MAX_RADPS,
        dt: 1e-3,
        profile: ProfileKind::Native,
        timeouts: Timeouts {
            feedback_periods: 3,
            pose_s: 0.05,
            heartbeat_s: 0.5,
            enable_s: 1.0,
            stop_s: 3.0,
            max_lost_frames: 3,
            deadman_s: 0.5,
        },
        brake: BrakeConfig::DEFAULT,
        cia402: Cia402Config::DEFAULT,
    };
}

impl Default for NodeParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A parameter's CANopen data type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    /// REAL32 (0x0008).
    Real32,
    /// UNSIGNED8 (0x0005).
    U8,
    /// UNSIGNED32 (0x0007).
    U32,
}

impl Ty {
    /// Its size on the bus, bytes.
    pub const fn size(self) -> u8 {
        match self {
            Ty::U8 => 1,
            Ty::Real32 | Ty::U32 => 4,
        }
    }

    /// Its CiA 301 data type index.
    pub const fn code(self) -> u16 {
        match self {
            Ty::Real32 => 0x0008,
            Ty::U8 => 0x0005,
            Ty::U32 => 0x0007,
        }
    }

    /// The value of its little-endian bytes (`None` for a size that is not its own).
    pub fn decode(self, bytes: &[u8]) -> Option<f32> {
        match (self, bytes) {
            (Ty::U8, &[b]) => Some(f32::from(b)),
            (Ty::U32, &[a, b, c, d]) => Some(u32::from_le_bytes([a, b, c, d]) as f32),
            (Ty::Real32, &[a, b, c, d]) => Some(f32::from_le_bytes([a, b, c, d])),
            _ => None,
        }
    }

    /// Its little-endian bytes (the first [`Ty::size`] of four).
    pub fn encode(self, x: f32) -> [u8; 4] {
        match self {
            Ty::U8 => [x as u8, 0, 0, 0],
            Ty::U32 => (x as u32).to_le_bytes(),
            Ty::Real32 => x.to_le_bytes(),
        }
    }
}

/// When a parameter may be written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Also while the robot moves; the set takes effect at the next start of tracking.
    Moving,
    /// Only while the robot does not move (not in Tracking or Stopping): the vehicle model,
    /// the law, the limits and time-outs. Takes effect at the next start of tracking.
    Still,
    /// Only while still, and taken at the next boot (the drives are set up from it): save
    /// with 0x1010, then reset the node.
    Boot,
    /// Never: fixed by the build or the command line.
    ReadOnly,
}

impl Access {
    /// Its EDS AccessType.
    pub const fn eds(self) -> &'static str {
        match self {
            Access::ReadOnly => "ro",
            _ => "rw",
        }
    }
}

/// One parameter.
#[derive(Clone, Copy)]
pub struct Param {
    /// The scenario's key (`vehicle.m`, `tuning.smc.rho_v`); `node.`, `brake.` and `cia402.`
    /// keys are the node's own.
    pub key: &'static str,
    /// Unit, `-` for a dimensionless number.
    pub unit: &'static str,
    /// Allowed values (of the value as written; an f32 is checked against the bounds rounded
    /// to f32, [`Param::range32`], so that a bound written as 0.02 is itself allowed).
    pub range: Range<f64>,
    /// `range` rounded to f32, at compile time: the node's check compares in f32 (an f64
    /// compare is a libcall on the Cortex-M4F).
    pub range32: Range<f32>,
    /// Its data type on the bus.
    pub ty: Ty,
    /// Its object: index and sub-index.
    pub index: u16,
    pub sub: u8,
    /// When it may be written.
    pub access: Access,
    /// What it is, and where its bounds come from (empty on the board, where no message prints it).
    pub why: &'static str,
    /// For an enumerated value, the name of each value from 0.
    pub choices: &'static [&'static str],
    /// Its value in a set.
    pub get: fn(&NodeParams) -> f32,
    /// Sets it in a set.
    pub set: fn(&mut NodeParams, f32),
}

impl fmt::Debug for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({:#06x}:{})", self.key, self.index, self.sub)
    }
}

impl Param {
    /// A key of the node alone (`node.`, `brake.`, `cia402.`), not of a scenario.
    pub fn node_only(&self) -> bool {
        ["node.", "brake.", "cia402."]
            .iter()
            .any(|prefix| self.key.starts_with(prefix))
    }

    /// Its value in the compiled-in set.
    pub fn default(&self) -> f32 {
        (self.get)(&NodeParams::DEFAULT)
    }

    /// `Err` unless `x` is allowed, on its own.
    pub fn check(&self, x: f32) -> Result<(), ParamError> {
        // in f32 throughout (`Range::contains` widens to f64 for its finiteness test: a
        // libcall on the Cortex-M4F, and an SDO write checks in a control period)
        let r = self.range32;
        let integral = self.ty == Ty::Real32 || x == libm::truncf(x);
        let low = match r.min {
            Some(In(m)) => x < m,
            Some(Ex(m)) => x <= m,
            None => false,
        };
        let high = match r.max {
            Some(In(m)) => x > m,
            Some(Ex(m)) => x >= m,
            None => false,
        };
        if x.is_finite() && integral && !low && !high {
            return Ok(());
        }
        let why = if !x.is_finite() || !integral {
            Why::Invalid
        } else if low {
            Why::TooLow
        } else if high {
            Why::TooHigh
        } else {
            Why::Invalid
        };
        Err(ParamError {
            key: self.key,
            value: x,
            why,
            must: Must::Range(self.range),
        })
    }
}

/// How a value is wrong, as the SDO abort codes tell it apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Why {
    /// NaN, infinite, not a whole number where one is needed, or against another value.
    Invalid,
    /// Under its range.
    TooLow,
    /// Over its range.
    TooHigh,
}

/// Where a value must be.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Must {
    /// In its own range.
    Range(Range<f64>),
    /// Under (or at most, with `inclusive`) another value of the set, named.
    Under {
        /// What it is compared with, as written in the message.
        what: &'static str,
        /// Its value.
        bound: f32,
        /// At most, rather than under.
        inclusive: bool,
        /// Why.
        reason: &'static str,
    },
    /// At least another value of the set, named.
    AtLeast {
        /// What it is compared with.
        what: &'static str,
        /// Its value.
        bound: f32,
        /// Why.
        reason: &'static str,
    },
}

/// A parameter set refused: the first wrong value, named.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamError {
    /// Its key.
    pub key: &'static str,
    /// The value refused.
    pub value: f32,
    /// How it is wrong.
    pub why: Why,
    /// Where it must be.
    pub must: Must,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: must be ", self.key, self.value)?;
        match self.must {
            Must::Range(r) => {
                let row = param(self.key);
                write!(f, "{r}")?;
                match row.map_or("-", |p| p.unit) {
                    "-" => Ok(()),
                    unit => write!(f, " {unit}"),
                }?;
                match row {
                    Some(p) => write!(f, " ({})", p.why),
                    None => Ok(()),
                }
            }
            Must::Under {
                what,
                bound,
                inclusive,
                reason,
            } => {
                let rel = if inclusive { "<=" } else { "under" };
                write!(f, "{rel} {what} = {bound} ({reason})")
            }
            Must::AtLeast {
                what,
                bound,
                reason,
            } => write!(f, ">= {what} = {bound} ({reason})"),
        }
    }
}

impl core::error::Error for ParamError {}

/// A row's `why`: its text on the host (the README, the EDS, hil-sim's messages); on the
/// board, which prints none of it, empty, so that the texts take no flash there.
macro_rules! why {
    ($text:literal) => {
        if cfg!(target_os = "none") {
            ""
        } else {
            $text
        }
    };
}

/// A row: its f32 range made from its range, its text from `why!`.
macro_rules! row {
    ($ty:ident, $index:expr, $sub:expr, $key:literal, $unit:literal, $range:expr, $access:ident, $why:literal, $choices:expr, $get:expr, $set:expr) => {
        Param {
            key: $key,
            unit: $unit,
            range: $range,
            range32: narrow($range),
            ty: Ty::$ty,
            index: $index,
            sub: $sub,
            access: Access::$access,
            why: why!($why),
            choices: $choices,
            get: $get,
            set: $set,
        }
    };
}

/// A REAL32 parameter at `$place` of a set.
macro_rules! real {
    ($index:expr, $sub:expr, $key:literal, $unit:literal, $range:expr, $access:ident, $why:literal, $($place:tt)+) => {
        row!(Real32, $index, $sub, $key, $unit, $range, $access, $why, &[], |p| p.$($place)+, |p, x| p.$($place)+ = x)
    };
}

/// An integer parameter (UNSIGNED8 or UNSIGNED32) at `$place` of a set.
macro_rules! int {
    ($ty:ident, $index:expr, $sub:expr, $key:literal, $unit:literal, $range:expr, $access:ident, $why:literal, $($place:tt)+) => {
        row!($ty, $index, $sub, $key, $unit, $range, $access, $why, &[], |p| p.$($place)+ as f32, |p, x| p.$($place)+ = x as _)
    };
}

/// A sign's boundary width (0 the hard sign) at `$place` of a set, as a REAL32 parameter.
macro_rules! width {
    ($index:expr, $sub:expr, $key:literal, $unit:literal, $range:expr, $access:ident, $why:literal, $($place:tt)+) => {
        row!(Real32, $index, $sub, $key, $unit, $range, $access, $why, &[], |p| width(p.$($place)+), |p, x| p.$($place)+ = sign(x))
    };
}

/// A sign's boundary width: 0 is the hard sign.
const fn width(s: Sign) -> f32 {
    match s {
        Sign::Hard => 0.0,
        Sign::Boundary { width } => width,
    }
}

fn sign(width: f32) -> Sign {
    if width == 0.0 {
        Sign::Hard
    } else {
        Sign::Boundary { width }
    }
}

const fn r(min: Edge<f64>, max: Edge<f64>) -> Range<f64> {
    Range::new(min, max)
}

/// A range rounded to f32.
const fn narrow(r: Range<f64>) -> Range<f32> {
    const fn edge(e: Option<Edge<f64>>) -> Option<Edge<f32>> {
        match e {
            Some(In(b)) => Some(In(b as f32)),
            Some(Ex(b)) => Some(Ex(b as f32)),
            None => None,
        }
    }
    Range {
        min: edge(r.min),
        max: edge(r.max),
    }
}

/// The node's identity and the layout of its parameter objects (CiA 301 manufacturer
/// segment), by section.
pub mod index {
    /// The law, the period, the drives and the time-outs.
    pub const NODE: u16 = 0x2000;
    /// `vehicle.`
    pub const VEHICLE: u16 = 0x2001;
    /// `tuning.vfo.`
    pub const VFO: u16 = 0x2002;
    /// `tuning.fl.`
    pub const FL: u16 = 0x2003;
    /// `tuning.velocity.`
    pub const VELOCITY: u16 = 0x2004;
    /// `tuning.smc.`
    pub const SMC: u16 = 0x2005;
    /// `tuning.sta.`
    pub const STA: u16 = 0x2006;
    /// `tuning.eso.`
    pub const ESO: u16 = 0x2007;
    /// `traction.` and `drive.`
    pub const TRACTION: u16 = 0x2008;
    /// `brake.`
    pub const BRAKE: u16 = 0x2009;
    /// `cia402.`
    pub const CIA402: u16 = 0x200A;
}

use index::*;

/// The controller kinds by their number on the bus, in [`ControllerKind::ALL`]'s order.
const KINDS: [&str; 6] = [
    "fl-ctm",
    "vfo-ctm",
    "vfo-smc",
    "vfo-pid-smc",
    "vfo-sta",
    "vfo-eso",
];

/// Every parameter of the node.
#[rustfmt::skip]
pub static TABLE: &[Param] = &[
    row!(U8, NODE, 1, "controller", "-", r(In(0.0), In(5.0)), Still, "the control law", &KINDS,
        |p| kind_number(p.controller),
        |p, x| p.controller = ControllerKind::ALL.get(x as usize).copied().unwrap_or(p.controller)),
    real!(NODE, 2, "node.control_period_s", "s", r(In(5e-5), In(0.02)), ReadOnly, "the control period: fixed by the build (the drives' heartbeat consumers and watchdogs depend on it)", dt),
    row!(U8, NODE, 3, "node.drive_profile", "-", r(In(0.0), In(1.0)), ReadOnly, "the drives: fixed by the build (feature cia402) or firmware-host's --drive-profile", &["native", "cia402"],
        |p| match p.profile { ProfileKind::Native => 0.0, ProfileKind::Cia402 => 1.0 },
        |p, x| p.profile = if x == 1.0 { ProfileKind::Cia402 } else { ProfileKind::Native }),
    int!(U32, NODE, 4, "node.feedback_timeout_periods", "periods", r(In(1.0), In(1000.0)), Still, "a drive's feedback may be missing this many periods; one more is SafeStop", timeouts.feedback_periods),
    real!(NODE, 5, "node.pose_timeout_s", "s", r(Ex(0.0), In(1.0)), Still, "age of the pose before SafeStop (the sensor sends at 100 Hz)", timeouts.pose_s),
    real!(NODE, 6, "node.heartbeat_timeout_s", "s", r(Ex(0.0), In(10.0)), Still, "age of a node's 10 Hz heartbeat before SafeStop", timeouts.heartbeat_s),
    real!(NODE, 7, "node.enable_timeout_s", "s", r(Ex(0.0), In(60.0)), Still, "enabling the drives may take this long", timeouts.enable_s),
    real!(NODE, 8, "node.stop_timeout_s", "s", r(Ex(0.0), In(60.0)), Still, "braking to standstill may take this long before the drives are disabled", timeouts.stop_s),
    int!(U8, NODE, 9, "node.max_lost_frames", "frames", r(In(1.0), In(14.0)), Still, "frames of one ID that may go missing between two taken; at least node.feedback_timeout_periods; at most 14, what a 4-bit counter tells from a stale frame", timeouts.max_lost_frames),
    real!(NODE, 10, "node.deadman_s", "s", r(In(0.1), In(5.0)), Still, "velocity mode: no valid set-point for this long brakes the robot to a stop (ROS's cmd_vel time-out: 0.5 s); at least twice the host's set-point interval", timeouts.deadman_s),

    real!(VEHICLE, 1, "vehicle.m", "kg", r(In(10.0), In(2000.0)), Still, "a mobile robot: 10 kg to 2 t (the paper: 150)", vehicle.m),
    real!(VEHICLE, 2, "vehicle.i", "kg m^2", r(In(0.1), In(2000.0)), Still, "yaw inertia (the paper: 30); also at most m ((max(a, b) + r)^2 + c^2): the mass inside the tyres' footprint", vehicle.i),
    real!(VEHICLE, 3, "vehicle.mu_x", "-", r(In(0.0), In(3.0)), Still, "friction coefficient (the paper's rolling: 0.003)", vehicle.mu_x),
    real!(VEHICLE, 4, "vehicle.mu_y", "-", r(Ex(0.0), In(3.0)), Still, "friction coefficient (the paper's lateral: 0.6); over 0: the acceleration limits are half of its grip", vehicle.mu_y),
    real!(VEHICLE, 5, "vehicle.r", "m", r(In(0.02), In(1.0)), Still, "wheel radius", vehicle.r),
    real!(VEHICLE, 6, "vehicle.a", "m", r(In(0.02), In(2.0)), Still, "COM to front axle", vehicle.a),
    real!(VEHICLE, 7, "vehicle.b", "m", r(In(0.02), In(2.0)), Still, "COM to rear axle", vehicle.b),
    real!(VEHICLE, 8, "vehicle.c", "m", r(In(0.05), In(2.0)), Still, "half track", vehicle.c),
    real!(VEHICLE, 9, "vehicle.d", "m", r(In(0.0), Ex(2.0)), Still, "COM ahead of the COG; also under (a + b) / 2: inside the wheelbase", vehicle.d),
    real!(VEHICLE, 10, "vehicle.i_w", "kg m^2", r(Ex(0.0), In(10.0)), Still, "one wheel with its gearbox reflected; the full plant divides by it", vehicle.i_w),
    real!(VEHICLE, 11, "vehicle.g", "m/s^2", r(In(9.76), In(9.84)), Still, "gravity on the Earth's surface, 9.78 to 9.83", vehicle.g),

    real!(VFO, 1, "tuning.vfo.k_c", "1/s", r(In(0.0), In(100.0)), Moving, "Eq. 26 (the paper: 1)", tuning.vfo.k_c),
    real!(VFO, 2, "tuning.vfo.k_1", "1/s", r(In(0.0), In(100.0)), Moving, "Eq. 30 (the paper: 5)", tuning.vfo.k_1),
    real!(VFO, 3, "tuning.vfo.k_2", "-", r(In(0.0), In(100.0)), Moving, "Eq. 30 (the paper: 1)", tuning.vfo.k_2),
    real!(VFO, 4, "tuning.vfo.k_3", "1/s^2", r(In(0.0), In(100.0)), Moving, "Eq. 30 (the paper: 1)", tuning.vfo.k_3),
    real!(VFO, 5, "tuning.vfo.gamma_crab", "-", r(In(0.0), In(10.0)), Moving, "the crab feedforward's learning rate (0: the paper)", tuning.vfo.gamma_crab),

    real!(FL, 1, "tuning.fl.k_1", "1/s", r(In(0.0), In(1000.0)), Moving, "Fierro-Lewis", tuning.fl.k_1),
    real!(FL, 2, "tuning.fl.k_2", "1/m^2", r(In(0.0), In(1000.0)), Moving, "Fierro-Lewis", tuning.fl.k_2),
    real!(FL, 3, "tuning.fl.k_3", "1/s", r(In(0.0), In(1000.0)), Moving, "Fierro-Lewis", tuning.fl.k_3),

    real!(VELOCITY, 1, "tuning.velocity.k_eta[0]", "1/s", r(In(0.0), In(1000.0)), Moving, "K_eta = diag(k_v, k_w) (Eq. 34): k_v", tuning.velocity.k_eta[0]),
    real!(VELOCITY, 2, "tuning.velocity.k_eta[1]", "1/s", r(In(0.0), In(1000.0)), Moving, "K_eta = diag(k_v, k_w) (Eq. 34): k_w", tuning.velocity.k_eta[1]),
    real!(VELOCITY, 3, "tuning.velocity.eta_c_dot_tau_s", "s", r(In(0.0), In(1.0)), Moving, "filtered differentiation of eta_c", tuning.velocity.eta_c_dot_tau_s),
    width!(VELOCITY, 4, "tuning.velocity.friction_sign.width", "m/s", r(In(0.0), In(1.0)), Moving, "friction signs in Rbar; 0 is sgn", tuning.velocity.friction_sign),
    real!(VELOCITY, 5, "tuning.velocity.tau_max", "N m", r(Ex(0.0), In(1000.0)), Still, "the controller's torque limit, at most drive.tau_max_nm", tuning.velocity.tau_max),
    real!(VELOCITY, 6, "tuning.velocity.force.tau_s", "s", r(In(0.0), In(1.0)), Moving, "low-pass of the side forces", tuning.velocity.force.tau_s),
    real!(VELOCITY, 7, "tuning.velocity.force.max_rate", "N/s", r(Ex(0.0), In(1e12)), Moving, "rate limit of the side forces; 1e9: none", tuning.velocity.force.max_rate),
    real!(VELOCITY, 8, "tuning.velocity.force.limit", "N", r(Ex(0.0), In(1e5)), Moving, "saturation of the side forces", tuning.velocity.force.limit),

    real!(SMC, 1, "tuning.smc.rho_v", "m/s^2", r(In(0.0), In(10_000.0)), Moving, "sliding-mode gain (Eq. 39)", tuning.smc.rho_v),
    real!(SMC, 2, "tuning.smc.rho_w", "rad/s^2", r(In(0.0), In(10_000.0)), Moving, "sliding-mode gain (Eq. 39)", tuning.smc.rho_w),
    width!(SMC, 3, "tuning.smc.sign.width", "m/s, rad/s", r(In(0.0), In(10.0)), Moving, "boundary layer of sgn(e_eta); 0 is the paper's sgn", tuning.smc.sign),
    real!(SMC, 4, "tuning.smc.sigma_v.tau_s", "s", r(In(0.0), In(1.0)), Moving, "low-pass of the sgn term", tuning.smc.sigma_v.tau_s),
    real!(SMC, 5, "tuning.smc.sigma_v.max_rate", "m/s^3", r(Ex(0.0), In(1e12)), Moving, "rate limit of the sgn term; 1e9: none", tuning.smc.sigma_v.max_rate),
    real!(SMC, 6, "tuning.smc.sigma_v.limit", "m/s^2", r(Ex(0.0), In(1e4)), Moving, "saturation of the sgn term", tuning.smc.sigma_v.limit),
    real!(SMC, 7, "tuning.smc.sigma_w.tau_s", "s", r(In(0.0), In(1.0)), Moving, "low-pass of the sgn term", tuning.smc.sigma_w.tau_s),
    real!(SMC, 8, "tuning.smc.sigma_w.max_rate", "rad/s^3", r(Ex(0.0), In(1e12)), Moving, "rate limit of the sgn term; 1e9: none", tuning.smc.sigma_w.max_rate),
    real!(SMC, 9, "tuning.smc.sigma_w.limit", "rad/s^2", r(Ex(0.0), In(1e4)), Moving, "saturation of the sgn term", tuning.smc.sigma_w.limit),

    real!(STA, 1, "tuning.sta.v.k1", "(m/s)^(1/2)/s", r(In(0.0), In(1e4)), Moving, "super-twisting gain of |s|^(1/2) sgn(s)", tuning.sta.v.k1),
    real!(STA, 2, "tuning.sta.v.k2", "m/s^3", r(In(0.0), In(1e6)), Moving, "super-twisting integral gain", tuning.sta.v.k2),
    real!(STA, 3, "tuning.sta.v.delta", "m/s", r(Ex(0.0), In(10.0)), Moving, "half-width of the super-twisting linear core", tuning.sta.v.delta),
    real!(STA, 4, "tuning.sta.w.k1", "(rad/s)^(1/2)/s", r(In(0.0), In(1e4)), Moving, "super-twisting gain of |s|^(1/2) sgn(s)", tuning.sta.w.k1),
    real!(STA, 5, "tuning.sta.w.k2", "rad/s^3", r(In(0.0), In(1e6)), Moving, "super-twisting integral gain", tuning.sta.w.k2),
    real!(STA, 6, "tuning.sta.w.delta", "rad/s", r(Ex(0.0), In(10.0)), Moving, "half-width of the super-twisting linear core", tuning.sta.w.delta),

    real!(ESO, 1, "tuning.eso.omega_v_radps", "rad/s", r(Ex(0.0), In(1000.0)), Moving, "observer bandwidth; past 1000 its pole at 1/(1 + omega dt) leaves little of a 1 kHz period", tuning.eso.omega_v_radps),
    real!(ESO, 2, "tuning.eso.omega_w_radps", "rad/s", r(Ex(0.0), In(1000.0)), Moving, "observer bandwidth; past 1000 its pole at 1/(1 + omega dt) leaves little of a 1 kHz period", tuning.eso.omega_w_radps),
    real!(ESO, 3, "tuning.eso.k_i_v_per_s2", "1/s^2", r(In(0.0), In(1e6)), Moving, "integral gain; past 1e6 its pair's natural frequency sqrt(k_i) passes 1000 rad/s, beyond a 1 kHz loop", tuning.eso.k_i_v_per_s2),
    real!(ESO, 4, "tuning.eso.k_i_w_per_s2", "1/s^2", r(In(0.0), In(1e6)), Moving, "integral gain; past 1e6 its pair's natural frequency sqrt(k_i) passes 1000 rad/s, beyond a 1 kHz loop", tuning.eso.k_i_w_per_s2),

    real!(TRACTION, 1, "traction.slip_mps", "m/s", r(In(0.0), In(1000.0)), Moving, "slip past which the torque backs off; 1e3: off", traction.slip_mps),
    real!(TRACTION, 2, "traction.band_mps", "m/s", r(Ex(0.0), In(5.0)), Moving, "band over which it falls to zero", traction.band_mps),
    real!(TRACTION, 3, "drive.no_load_speed_radps", "rad/s", r(Ex(0.0), In(500.0)), Still, "the drives' top wheel speed; the command limits come from it", wheel_speed_max_radps),
    real!(TRACTION, 4, "drive.tau_max_nm", "N m", r(Ex(0.0), In(1000.0)), Boot, "torque at the wheel: CiA 402 drives are set to it (0x6072)", cia402.tau_max_nm),

    real!(BRAKE, 1, "brake.decel_mps2", "m/s^2", r(Ex(0.0), In(20.0)), Still, "the braking ramp at the wheel surface", brake.decel_mps2),
    real!(BRAKE, 2, "brake.gain_nm_per_radps", "N m s/rad", r(Ex(0.0), In(1000.0)), Still, "each wheel's speed loop while braking", brake.gain_nm_per_radps),
    real!(BRAKE, 3, "brake.torque_nm", "N m", r(Ex(0.0), In(1000.0)), Still, "largest braking torque per wheel", brake.torque_nm),
    real!(BRAKE, 4, "brake.standstill_radps", "rad/s", r(Ex(0.0), In(10.0)), Still, "a wheel slower than this is still", brake.standstill_radps),
    real!(BRAKE, 5, "brake.standstill_s", "s", r(Ex(0.0), In(10.0)), Still, "every wheel still this long is standstill", brake.standstill_s),

    real!(CIA402, 1, "cia402.gear_ratio", "-", r(Ex(0.0), In(1000.0)), Boot, "motor turns per wheel turn", cia402.gear_ratio),
    real!(CIA402, 2, "cia402.velocity_units_per_radps", "1/(rad/s)", r(Ex(0.0), In(1e6)), Boot, "0x606C units per rad/s at the motor: 1000 for milli-rad/s", cia402.velocity_units_per_radps),
    int!(U32, CIA402, 3, "cia402.sdo_timeout_periods", "periods", r(In(1.0), In(10_000.0)), Boot, "an SDO request to a drive may wait this long for its answer", cia402.sdo_timeout_periods),
    int!(U8, CIA402, 4, "cia402.sdo_retries", "-", r(In(0.0), In(10.0)), Boot, "a timed-out SDO request is sent again this many times", cia402.sdo_retries),
    int!(U32, CIA402, 5, "cia402.boot_timeout_periods", "periods", r(In(1.0), In(1e6)), Boot, "a drive not booted this long after its NMT reset is reset again", cia402.boot_timeout_periods),
    real!(CIA402, 6, "cia402.max_wheel_speed_radps", "rad/s", r(Ex(0.0), In(1000.0)), Boot, "a TPDO's wheel speed past this is not plausible and is dropped", cia402.max_wheel_speed_radps),
    real!(CIA402, 7, "cia402.max_wheel_accel_radps2", "rad/s^2", r(Ex(0.0), In(1e6)), Boot, "nor is one that changed faster than this", cia402.max_wheel_accel_radps2),
    row!(U8, CIA402, 8, "cia402.on_lost_controller", "-", r(In(0.0), In(1.0)), Boot, "what each drive does by itself when it loses the controller (0x6007)", &["quick-stop", "torque-off"],
        |p| match p.cia402.lost_controller { LostController::QuickStop => 0.0, LostController::TorqueOff => 1.0 },
        |p, x| p.cia402.lost_controller = if x == 1.0 { LostController::TorqueOff } else { LostController::QuickStop }),
];

/// Parameters a set carries (every row that is not read-only), at most.
pub const MAX_PARAMS: usize = 96;

fn kind_number(k: ControllerKind) -> f32 {
    ControllerKind::ALL
        .iter()
        .position(|&x| x == k)
        .unwrap_or(0) as f32
}

/// The row of `key`.
pub fn param(key: &str) -> Option<&'static Param> {
    TABLE.iter().find(|p| p.key == key)
}

/// Parameter sections: 0x2000 to 0x2000 + SECTIONS - 1.
const SECTIONS: usize = 11;

/// Where each section's sub 1 is in [`TABLE`] (rows are in object order: a test).
const STARTS: [u16; SECTIONS] = starts();

// const evaluation: an index out of range is a build error, not a panic
#[allow(clippy::indexing_slicing)]
const fn starts() -> [u16; SECTIONS] {
    let mut out = [u16::MAX; SECTIONS];
    let mut k = 0;
    while k < TABLE.len() {
        let p = &TABLE[k];
        if p.sub == 1 {
            out[(p.index - index::NODE) as usize] = k as u16;
        }
        k += 1;
    }
    out
}

/// The row at an object, in constant time (the node looks one up for each SDO request).
pub fn at(index: u16, sub: u8) -> Option<&'static Param> {
    let start = *STARTS.get(usize::from(index.checked_sub(index::NODE)?))?;
    let p = TABLE.get(usize::from(start) + usize::from(sub.checked_sub(1)?))?;
    (p.index == index && p.sub == sub).then_some(p)
}

/// The rows a stored set carries: every one that can be written.
pub fn stored() -> impl Iterator<Item = &'static Param> {
    TABLE.iter().filter(|p| p.access != Access::ReadOnly)
}

impl NodeParams {
    /// Each value in its range, then the checks across values; the first wrong one, named.
    pub fn validate(&self) -> Result<(), ParamError> {
        for p in TABLE {
            p.check((p.get)(self))?;
        }
        self.check_across()
    }

    /// The checks across values alone: a set whose rows are each in range, changed in one,
    /// needs only its row's check and these.
    pub fn check_across(&self) -> Result<(), ParamError> {
        // compared first, the error built only for a refusal (an SDO write runs this in a
        // control period)
        let (v, t) = (&self.vehicle, &self.timeouts);
        let fail = |key, value, must| {
            Err(ParamError {
                key,
                value,
                why: Why::Invalid,
                must,
            })
        };
        let tau = self.tuning.velocity.tau_max;
        if tau > self.cia402.tau_max_nm {
            return fail(
                "tuning.velocity.tau_max",
                tau,
                Must::Under {
                    what: "drive.tau_max_nm",
                    bound: self.cia402.tau_max_nm,
                    inclusive: true,
                    reason: "the controller would command torque the drives cut without telling it",
                },
            );
        }
        let half_base = (v.a + v.b) / 2.0;
        if v.d >= half_base {
            return fail(
                "vehicle.d",
                v.d,
                Must::Under {
                    what: "(vehicle.a + vehicle.b) / 2",
                    bound: half_base,
                    inclusive: false,
                    reason: "the COM inside the wheelbase",
                },
            );
        }
        // the most yaw inertia a mass can have inside the tyres' footprint: all of it at the
        // corner farthest from the COM
        let (reach, c) = (v.a.max(v.b) + v.r, v.c);
        let i_max = v.m * (reach * reach + c * c);
        if v.i > i_max {
            return fail(
                "vehicle.i",
                v.i,
                Must::Under {
                    what: "vehicle.m x ((max(vehicle.a, vehicle.b) + vehicle.r)^2 + vehicle.c^2)",
                    bound: i_max,
                    inclusive: true,
                    reason: "no robot of that mass within its tyres' footprint has more: that is all of it at the farthest corner",
                },
            );
        }
        if u32::from(t.max_lost_frames) < t.feedback_periods {
            return fail(
                "node.max_lost_frames",
                f32::from(t.max_lost_frames),
                Must::AtLeast {
                    what: "node.feedback_timeout_periods",
                    bound: t.feedback_periods as f32,
                    reason: "a gap the feedback time-out rides through must not then be refused as stale",
                },
            );
        }
        if t.pose_s < self.dt {
            return fail(
                "node.pose_timeout_s",
                t.pose_s,
                Must::AtLeast {
                    what: "node.control_period_s",
                    bound: self.dt,
                    reason: "one pose a period at most",
                },
            );
        }
        Ok(())
    }

    /// This set with the rows of `access` taken from `other`: for a start of tracking, the
    /// running set's rows taken at boot ([`Access::Boot`]); for a set that replaces the
    /// running one (a restore, a node built for commissioning), its read-only rows.
    pub fn with_rows_of(&self, other: &NodeParams, access: Access) -> NodeParams {
        let mut p = *self;
        for row in TABLE.iter().filter(|r| r.access == access) {
            (row.set)(&mut p, (row.get)(other));
        }
        p
    }
}

/// The layout of a stored set, as a code: FNV-1a of every stored key and type in order. A set
/// stored by a build with another table has another code, and is not loaded.
pub const LAYOUT: u32 = layout();

const fn layout() -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    let mut rows = TABLE;
    while let Some((p, rest)) = rows.split_first() {
        rows = rest;
        if matches!(p.access, Access::ReadOnly) {
            continue;
        }
        let mut key = p.key.as_bytes();
        while let Some((&b, rest)) = key.split_first() {
            key = rest;
            h = (h ^ b as u32).wrapping_mul(0x0100_0193);
        }
        h = (h ^ p.ty.code() as u32).wrapping_mul(0x0100_0193);
    }
    h
}

/// A parameter set as stored and as the DOMAIN object carries it: postcard, then a CRC-32.
#[derive(
    Clone,
    Debug,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
    postcard::experimental::max_size::MaxSize,
)]
pub struct Record {
    /// [`LAYOUT`] of the build that wrote it.
    pub layout: u32,
    /// The stored rows' values in table order.
    pub values: heapless::Vec<f32, MAX_PARAMS>,
}

/// Bytes of a record at most (postcard's bound plus the CRC-32).
pub const RECORD_MAX: usize =
    <Record as postcard::experimental::max_size::MaxSize>::POSTCARD_MAX_SIZE + 4;

/// Why a record is not taken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RecordError {
    /// Its bytes do not decode or its CRC is wrong.
    Corrupt,
    /// Written by a build with another parameter table.
    OtherLayout {
        /// Its layout code.
        layout: u32,
    },
    /// It decodes, but a value is refused.
    Refused(ParamError),
}

impl fmt::Display for RecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordError::Corrupt => write!(f, "the record is corrupt (it does not decode, or its CRC is wrong)"),
            RecordError::OtherLayout { layout } => write!(
                f,
                "the record has layout {layout:#010x}, this build {LAYOUT:#010x} (another parameter table)"
            ),
            RecordError::Refused(e) => write!(f, "{e}"),
        }
    }
}

/// The CRC-32C of the node's records (the parameter set's, a route segment's): one table,
/// a static, not a copy at each use.
pub(crate) static CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

impl NodeParams {
    /// The bounds on the kinematic command of a node running this set: from its vehicle and
    /// its drives' top wheel speed.
    pub fn command_limits(&self) -> controller_core::kinematic::CommandLimits {
        controller_core::kinematic::CommandLimits::for_vehicle(
            &self.vehicle,
            self.wheel_speed_max_radps,
        )
    }

    /// Its record in `buf`; the bytes written.
    pub fn to_record<'b>(&self, buf: &'b mut [u8; RECORD_MAX]) -> &'b [u8] {
        let mut values = heapless::Vec::new();
        for p in stored() {
            // MAX_PARAMS bounds the table (a test), so no value is left out
            let _ = values.push((p.get)(self));
        }
        let record = Record {
            layout: LAYOUT,
            values,
        };
        match postcard::to_slice_crc32(&record, buf, CRC.digest()) {
            Ok(bytes) => bytes,
            Err(_) => &[],
        }
    }

    /// The set of a record, over `base` (for the read-only rows), checked whole.
    pub fn from_record(bytes: &[u8], base: &NodeParams) -> Result<NodeParams, RecordError> {
        let record: Record =
            postcard::from_bytes_crc32(bytes, CRC.digest()).map_err(|_| RecordError::Corrupt)?;
        if record.layout != LAYOUT {
            return Err(RecordError::OtherLayout {
                layout: record.layout,
            });
        }
        if record.values.len() != stored().count() {
            return Err(RecordError::Corrupt);
        }
        let mut p = *base;
        for (row, &x) in stored().zip(&record.values) {
            row.check(x).map_err(RecordError::Refused)?;
            (row.set)(&mut p, x);
        }
        p.validate().map_err(RecordError::Refused)?;
        Ok(p)
    }
}

/// The README's parameter table, in Markdown.
pub fn markdown(out: &mut impl fmt::Write) -> fmt::Result {
    writeln!(
        out,
        "| key | object | type | range | unit | default | written | what |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|---|")?;
    for p in TABLE {
        let ty = match p.ty {
            Ty::Real32 => "REAL32",
            Ty::U8 => "UNSIGNED8",
            Ty::U32 => "UNSIGNED32",
        };
        let access = match p.access {
            Access::Moving => "any time",
            Access::Still => "still",
            Access::Boot => "still, at boot",
            Access::ReadOnly => "never",
        };
        write!(
            out,
            "| `{}` | {:#06x}:{} | {ty} | {} | {} | {} | {access} | {}",
            p.key,
            p.index,
            p.sub,
            p.range,
            p.unit,
            p.default(),
            p.why
        )?;
        for (k, c) in p.choices.iter().enumerate() {
            write!(out, "{} {k} = {c}", if k == 0 { ":" } else { "," })?;
        }
        writeln!(out, " |")?;
    }
    Ok(())
}
