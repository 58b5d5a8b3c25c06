//! AMB plant: rotor, nonlinear AMB force law, amplifiers, sensors,
//! fixed-step integrator; one deterministic step per exchange period.
//!
//! The plant stands in for "amplifier board + coils + sensors + rotor" (and,
//! later, the moving base). It owns time: [`PlantModel::step`] advances it by
//! exactly one exchange period `T` applying one [`CurrentCommand`]; nothing
//! else changes the state. Everything is plain `f64` arithmetic in a fixed
//! order, with no wall clock, no randomness and no allocation inside `step`,
//! so the same rig and the same command sequence give the same trace, bit
//! for bit.
//!
//! First model: [`RigidPlant`], a rigid rotor (see its docs for the
//! equations, the frames and the integrator).
#![forbid(unsafe_code)]

use amb_signals::{CurrentCommand, Scaling, AXES, COILS};

pub mod energy;
pub mod flex;
pub mod force;
mod plant;
mod rigid;
pub mod spin;
pub mod tdb;

pub use flex::FlexPlant;
pub use plant::Plant;
pub use rigid::{
    tdb_reach_factor, validate_rig, RigidPlant, RigidState, CURRENT_FULL_SCALE_COUNTS,
    SENSOR_FULL_SCALE_COUNTS,
};
pub use tdb::{ContactParams, TouchdownStats};

/// Vacuum permeability used by the force law, H/m (the classical
/// `4 pi 1e-7`; the 2019 SI value differs by 1e-10, irrelevant here).
pub const MU0_H_PER_M: f64 = 4.0e-7 * std::f64::consts::PI;

/// The smallest magnetic gap the force law evaluates, as a fraction of the
/// nominal air gap. A gap below it is clamped to it and counted
/// ([`Observation::gap_clamped`]); the force stays finite.
pub const MIN_GAP_FRACTION: f64 = 0.01;

/// The rotor as a rigid body. Axial positions `z` are in the base frame B
/// (origin at the centre of AMB1, `z` from AMB1 to AMB2).
#[derive(Clone, Debug, PartialEq)]
pub struct RotorParams {
    /// Rotor mass, kg; 0.01..=1e4.
    pub mass_kg: f64,
    /// Overall rotor length, m; 0.01..=20.
    pub length_m: f64,
    /// Axial position of the rotor end nearer AMB1, m (the other end is at
    /// `left_end_z_m + length_m`); -20..=20.
    pub left_end_z_m: f64,
    /// Axial position of the centre of mass, m; within the rotor.
    pub center_of_mass_z_m: f64,
    /// Transverse (diametral) moment of inertia about the centre of mass,
    /// kg m^2; 1e-6..=1e4.
    pub transverse_inertia_kg_m2: f64,
    /// Polar moment of inertia, kg m^2; 0..=1e4 (used by the gyroscopic
    /// terms, i.e. only when a spin speed is set).
    pub polar_inertia_kg_m2: f64,
}

/// One radial AMB (8-pole C-type heteropolar, two perpendicular axes).
#[derive(Clone, Debug, PartialEq)]
pub struct RadialAmbParams {
    /// Axial position of the actuator plane, m; within the rotor.
    pub z_m: f64,
    /// Nominal air gap `C0` between rotor and poles, m; 1e-5..=0.01.
    pub air_gap_m: f64,
    /// Area of one pole `A`, m^2; 1e-7..=0.1.
    pub pole_area_m2: f64,
    /// Turns per coil `N`; 1..=100000.
    pub turns_per_coil: u32,
    /// Pole angle `alpha0` between a pole's axis and the force axis, deg;
    /// 0..=60 (22.5 for 8 poles).
    pub pole_angle_deg: f64,
    /// Rotation of the actuator's "x" axis from the base x axis about z,
    /// deg; -180..=180 (its "y" axis is 90 deg further). 0 = aligned.
    pub axis_angle_deg: f64,
    /// Resistance of one coil, ohm; 1e-3..=1e3.
    pub coil_resistance_ohm: f64,
    /// Inductance of one coil at the nominal gap, H; 1e-6..=10.
    pub coil_inductance_h: f64,
    /// Geometric coupling of the actuator's two axes (seed 001): each pole
    /// pulls along its own axis through its own gap, so a displacement
    /// across a magnet axis changes that magnet's gaps and force (see
    /// [`force::MagnetAxis::force_per_pole_n`]). `false`: the pole pair of
    /// a coil acts along the magnet axis through the mean gap (seed 000's
    /// law). Both agree on the magnet axis.
    pub geometric_coupling: bool,
}

/// The axial AMB pair (two thrust magnets, one each side of a collar; pole
/// angle 0).
#[derive(Clone, Debug, PartialEq)]
pub struct AxialAmbParams {
    /// Nominal axial air gap of each magnet, m; 1e-5..=0.01.
    pub air_gap_m: f64,
    /// Effective pole area `A` of the law `f = mu0 A N^2 / 4 (i/g)^2`, m^2;
    /// 1e-7..=0.1.
    pub pole_area_m2: f64,
    /// Turns per coil `N`; 1..=100000.
    pub turns_per_coil: u32,
    /// Resistance of one coil, ohm; 1e-3..=1e3.
    pub coil_resistance_ohm: f64,
    /// Inductance of one coil at the nominal gap, H; 1e-6..=10.
    pub coil_inductance_h: f64,
}

/// Displacement sensors: radial pairs at two planes plus one axial sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorParams {
    /// Axial positions of sensor planes 1 (near AMB1) and 2, m; within the
    /// rotor.
    pub plane_z_m: [f64; 2],
    /// Rotation of the sensors' "x" axis from the base x axis, deg;
    /// -180..=180.
    pub axis_angle_deg: f64,
    /// First-order low-pass cut-off of every sensor channel, Hz;
    /// 1..=1e6 (and the integrator must resolve it, see [`RigidPlant`]).
    pub cutoff_hz: f64,
}

/// Power amplifiers (one per coil, identical).
#[derive(Clone, Debug, PartialEq)]
pub struct AmplifierParams {
    /// Current-loop bandwidth: first-order cut-off, Hz; 1..=1e6.
    pub cutoff_hz: f64,
    /// Supply voltage `V_max` limiting the current slew, V; 0.1..=1e4.
    pub supply_voltage_v: f64,
    /// Largest coil current the amplifier delivers, A; 0.01..=1e3.
    pub max_current_a: f64,
    /// Command watchdog: after this many exchange periods without a valid
    /// new command the amplifiers go off (bridges open, the coil currents
    /// decay at `L/R`) until the next valid command with ENABLE; 1..=10000.
    /// Default 3.
    pub command_watchdog_periods: u32,
}

/// Touchdown (auxiliary) bearings: where they are, their clearances and
/// their contact law ([`tdb`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TouchdownParams {
    /// Axial positions of TDB1 (AMB1 side) and TDB2, m; within the rotor,
    /// TDB2 beyond TDB1 along +z.
    pub z_m: [f64; 2],
    /// Radial clearance `C_TDB`, m; 1e-6..=0.01, and a rotor tilted within
    /// it must stay clear of the radial AMBs' poles: below every radial AMB
    /// air gap (divided by the tilt lever `1 + 2 d / L` for an AMB `d`
    /// outboard of the TDB span `L`).
    pub radial_clearance_m: f64,
    /// Axial clearance, m; 1e-6..=0.01, below the axial AMB air gap.
    pub axial_clearance_m: f64,
    /// Contact law.
    pub contact: tdb::ContactParams,
}

/// Everything the plant needs about the rig. Built from a rig file by
/// `amb-config`, or [`seed_rig`]. Units in every name.
#[derive(Clone, Debug, PartialEq)]
pub struct RigParams {
    /// Rig name, for reports.
    pub name: String,
    /// Interface quantisation: sensor m/count, amplifier A/count.
    pub scaling: Scaling,
    /// Sensor/command exchange rate `1/T`, Hz; 10..=1e6.
    pub exchange_rate_hz: f64,
    /// Integrator sub-steps per exchange period; 1..=10000.
    pub substeps: u32,
    /// Rotor.
    pub rotor: RotorParams,
    /// Radial AMBs: AMB1 (sensor plane 1 side), AMB2.
    pub radial_amb: [RadialAmbParams; 2],
    /// Axial AMB pair.
    pub axial_amb: AxialAmbParams,
    /// Displacement sensors.
    pub sensors: SensorParams,
    /// Power amplifiers.
    pub amplifier: AmplifierParams,
    /// Touchdown bearings.
    pub touchdown: TouchdownParams,
    /// Initial gravity in the base frame B, m/s^2, each component
    /// -1000..=1000; `(-9.81, 0, 0)` for a base at rest (x is up). The plant
    /// keeps its own copy, changeable per step ([`RigidPlant::set_gravity_b_m_s2`]).
    pub gravity_b_m_s2: [f64; 3],
    /// The finite-element rotor, when the rig file describes one: then the
    /// plant is a [`FlexPlant`] and `rotor` holds the FE model's rigid-body
    /// properties (mass, centre of mass, inertias), for reports and checks.
    pub flexible: Option<FlexParams>,
    /// Spin speed relative to the base over time: the prescribed profile,
    /// or, when [`RigParams::spin_dynamics`] frees the spin, its initial
    /// speed (`start_rpm`).
    pub spin: SpinProfile,
    /// The spin's drive and drag ([`spin::SpinDynamics`]); the default
    /// ([`spin::SpinDrive::Prescribed`]) keeps the profile.
    pub spin_dynamics: spin::SpinDynamics,
}

/// A finite-element rotor and how the real-time plant reduces it.
#[derive(Clone, Debug, PartialEq)]
pub struct FlexParams {
    /// Shaft sections, disks, sleeves, damping (see `amb_rotor`). The
    /// plant adds the AMB, sensor, TDB and unbalance planes as stations.
    pub rotor: amb_rotor::RotorModel,
    /// Keep the free-free modes up to this frequency, Hz; 10..=1e5
    /// (static correction at the AMB, TDB and unbalance planes is added).
    pub reduction_max_freq_hz: f64,
    /// Point unbalances.
    pub unbalance: Vec<Unbalance>,
}

/// A point unbalance `m_u e` at one axial plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unbalance {
    /// Axial plane, m; on the rotor.
    pub z_m: f64,
    /// Unbalance `m_u e`, kg m; 0..=1 (ISO G2.5 for the seed rotor at
    /// 9000 r/min is about 1.4e-5 kg m).
    pub mass_eccentricity_kg_m: f64,
    /// Angular position at spin angle 0, deg; -360..=360.
    pub phase_deg: f64,
}

/// Spin speed relative to the base: constant `start_rpm` when `ramp_s` is
/// 0, else a linear ramp from `start_rpm` to `end_rpm` over `ramp_s`
/// seconds, then held.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpinProfile {
    /// Speed at t = 0, r/min; -1e6..=1e6.
    pub start_rpm: f64,
    /// Speed after the ramp, r/min; -1e6..=1e6.
    pub end_rpm: f64,
    /// Ramp duration, s; 0..=1e6.
    pub ramp_s: f64,
}

impl SpinProfile {
    /// Spin speed `W`, its rate `W'` and the spin angle `phi` at `t_s`:
    /// rad/s, rad/s^2, rad (phi = 0 at t = 0).
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        let k = std::f64::consts::PI / 30.0;
        let (w0, w1) = (self.start_rpm * k, self.end_rpm * k);
        if self.ramp_s <= 0.0 {
            return (w0, 0.0, w0 * t_s);
        }
        let acc = (w1 - w0) / self.ramp_s;
        if t_s < self.ramp_s {
            (w0 + acc * t_s, acc, w0 * t_s + 0.5 * acc * t_s * t_s)
        } else {
            let phi_r = w0 * self.ramp_s + 0.5 * acc * self.ramp_s * self.ramp_s;
            (w1, 0.0, phi_r + w1 * (t_s - self.ramp_s))
        }
    }

    /// Whether the rotor never spins.
    pub fn is_still(&self) -> bool {
        self.start_rpm == 0.0 && (self.ramp_s <= 0.0 || self.end_rpm == 0.0)
    }
}

impl RigParams {
    /// Exchange period `T = 1 / exchange_rate_hz`, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.exchange_rate_hz
    }

    /// The axial planes a finite-element model of this rig needs nodes at,
    /// m: AMB1, AMB2, sensor plane 1, sensor plane 2, TDB1, TDB2.
    pub fn planes_z_m(&self) -> [f64; 6] {
        [
            self.radial_amb[0].z_m,
            self.radial_amb[1].z_m,
            self.sensors.plane_z_m[0],
            self.sensors.plane_z_m[1],
            self.touchdown.z_m[0],
            self.touchdown.z_m[1],
        ]
    }
}

/// The seed 000 rig (Zhang et al.) as a rigid rotor: the same values as
/// `configs/rigs/zhang2023-rigid.toml` (see that file for which are from the
/// paper and which are assumptions, with their rationale).
pub fn seed_rig() -> RigParams {
    let amb = |z_m: f64| RadialAmbParams {
        z_m,
        air_gap_m: 0.3e-3,
        pole_area_m2: 200e-6,
        turns_per_coil: 120,
        pole_angle_deg: 22.5,
        axis_angle_deg: 0.0,
        coil_resistance_ohm: 1.0,
        coil_inductance_h: 6.0e-3,
        geometric_coupling: false,
    };
    RigParams {
        name: "zhang2023-rigid".to_string(),
        scaling: Scaling {
            sensor_m_per_count: 1e-7,
            current_a_per_count: 1e-3,
        },
        exchange_rate_hz: 10_000.0,
        substeps: 10,
        rotor: RotorParams {
            mass_kg: 5.25,
            length_m: 0.84,
            left_end_z_m: -0.16,
            center_of_mass_z_m: 0.26,
            transverse_inertia_kg_m2: 0.309,
            polar_inertia_kg_m2: 6.7e-4,
        },
        radial_amb: [amb(0.0), amb(0.52)],
        axial_amb: AxialAmbParams {
            air_gap_m: 0.4e-3,
            pole_area_m2: 400e-6,
            turns_per_coil: 100,
            coil_resistance_ohm: 1.0,
            coil_inductance_h: 6.3e-3,
        },
        sensors: SensorParams {
            plane_z_m: [-0.04, 0.56],
            axis_angle_deg: 0.0,
            cutoff_hz: 5000.0,
        },
        amplifier: AmplifierParams {
            cutoff_hz: 1500.0,
            supply_voltage_v: 48.0,
            max_current_a: 3.0,
            command_watchdog_periods: 3,
        },
        touchdown: TouchdownParams {
            z_m: [-0.07, 0.59],
            radial_clearance_m: 0.125e-3,
            axial_clearance_m: 0.2e-3,
            contact: tdb::ContactParams::typical(0.0104),
        },
        gravity_b_m_s2: [-9.81, 0.0, 0.0],
        flexible: None,
        spin: SpinProfile::default(),
        spin_dynamics: spin::SpinDynamics::default(),
    }
}

/// What a plant is, to the loop that drives it.
///
/// Contract: `step` is the only state change; `read_sensors` and `observe`
/// are pure reads at the current time `time_s() = tick * period_s()`. The
/// loop reads sample k, then calls `step` with the command answering k-1
/// (one period of computation delay).
pub trait PlantModel {
    /// Exchange period T, s.
    fn period_s(&self) -> f64;
    /// Plant time, s (= tick * T).
    fn time_s(&self) -> f64;
    /// Sensor ADC counts at the current time, order `x1, y1, x2, y2, z`.
    fn read_sensors(&self) -> [i16; AXES];
    /// Advance one period T applying `cmd` (coil references, ENABLE flag).
    /// Without ENABLE every coil reference is zero.
    fn step(&mut self, cmd: &CurrentCommand);
    /// Physical state for the trace.
    fn observe(&self) -> Observation;
    /// The amplifiers' fault state, as a board's command watchdog enters
    /// it: `true` opens every bridge, so the coil currents no longer follow
    /// the references but decay freely at the coils' own time constant
    /// (`di/dt = -R i / L`, from the current where they are); `false` (the
    /// initial state) puts the amplifiers back under command.
    fn set_amplifiers_off(&mut self, off: bool);
    /// Fault injection for the blow-up guard: makes the rotor state
    /// non-finite (one coordinate becomes NaN), as a numerical blow-up
    /// would. Only for testing that a run stops on it.
    fn inject_non_finite(&mut self);
}

/// Physical quantities at the current time, for the trace.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Observation {
    /// True rotor displacement at the sensor planes along the sensor axes
    /// (x1, y1, x2, y2, z), m.
    pub sensor_displacement_m: [f64; AXES],
    /// Actual coil currents, A, order `[+, -]` per axis.
    pub coil_current_a: [f64; COILS],
    /// Net magnetic force per actuator axis (x at AMB1, y at AMB1, x at
    /// AMB2, y at AMB2, z), along the actuator's own axes, N.
    pub amb_force_n: [f64; AXES],
    /// How often a gap hit its floor so far (counted once per gap per
    /// integrator sub-step, at the sub-step's start state).
    pub gap_clamped: u64,
    /// Normal contact force at TDB1, TDB2 and the axial stop, N (0 when
    /// clear).
    pub tdb_normal_force_n: [f64; 3],
}

/// Why a plant could not be built. Shown as `rig parameter {message}`, the
/// range in `{:e}` notation, the rest as in [`PlantError::message_with`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("rig parameter {}", self.message(&str::to_string, &|v| format!("{v:e}")))]
pub enum PlantError {
    /// A parameter is not finite or outside its allowed range.
    OutOfRange {
        /// Field path in [`RigParams`], e.g. `radial_amb[1].air_gap_m`.
        field: String,
        /// The rejected value.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// Parameters are individually fine but inconsistent.
    Inconsistent {
        /// Field path of the offending parameter.
        field: String,
        /// What is wrong and what to change.
        reason: String,
    },
    /// A parameter outside the bound other parameters set (a clearance
    /// not below a gap, a sensor range that does not cover a clearance):
    /// `{field} = {value} {relation} {limit}{note}`.
    Bound {
        /// Field path of the offending parameter.
        field: String,
        /// The rejected value.
        value: f64,
        /// How the value must relate to the limit, e.g. `must be smaller
        /// than the smallest radial AMB air gap`.
        relation: String,
        /// The limit the other parameters give.
        limit: f64,
        /// Where the limit comes from, e.g. ` ({radial_amb[0].air_gap_m})`.
        /// Field paths in braces are [`PlantError::message_with`]'s to
        /// rename.
        note: String,
    },
}

/// The project's number formatter, from amb-rotor (the lowest crate whose
/// messages print numbers): see [`amb_rotor::format_number`].
pub use amb_rotor::{format_number, format_number_in};

/// `v` (> 0) rounded to `digits` significant digits, up or down: a limit
/// derived from other values, shown in a message rounded to the side that
/// keeps the message true for every rejected value.
pub fn round_significant(v: f64, digits: i32, up: bool) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return v;
    }
    let e = 10f64.powi(v.log10().floor() as i32 - (digits - 1));
    // The division's rounding must not move an exact value a step.
    let m = if up {
        (v / e * (1.0 - 1e-12)).ceil()
    } else {
        (v / e * (1.0 + 1e-12)).floor()
    };
    format!("{:.*e}", (digits - 1).max(0) as usize, m * e)
        .parse()
        .unwrap_or(v)
}

/// `text` with every `{field path}` replaced by `key(field path)`.
fn fill_fields(text: &str, key: &dyn Fn(&str) -> String) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(a) = rest.find('{') {
        let Some(b) = rest[a..].find('}') else { break };
        out.push_str(&rest[..a]);
        out.push_str(&key(&rest[a + 1..a + b]));
        rest = &rest[a + b + 1..];
    }
    out.push_str(rest);
    out
}

impl PlantError {
    /// The field path of the offending parameter.
    pub fn field(&self) -> &str {
        match self {
            PlantError::OutOfRange { field, .. }
            | PlantError::Inconsistent { field, .. }
            | PlantError::Bound { field, .. } => field,
        }
    }

    /// The message with every field path renamed by `key` (a rig file's
    /// loader gives its own keys): `key = value is out of range (allowed
    /// min ..= max)`, `key: reason`, or `key = value relation limit note`.
    pub fn message_with(&self, key: &dyn Fn(&str) -> String) -> String {
        self.message(key, &format_number)
    }

    /// [`PlantError::message_with`], the range of an `OutOfRange` written
    /// by `range_number` (the value, min and max).
    fn message(
        &self,
        key: &dyn Fn(&str) -> String,
        range_number: &dyn Fn(f64) -> String,
    ) -> String {
        match self {
            PlantError::OutOfRange {
                field,
                value,
                min,
                max,
            } => format!(
                "{} = {} is out of range (allowed {} ..= {})",
                key(field),
                range_number(*value),
                range_number(*min),
                range_number(*max)
            ),
            PlantError::Inconsistent { field, reason } => {
                format!("{}: {}", key(field), fill_fields(reason, key))
            }
            PlantError::Bound {
                field,
                value,
                relation,
                limit,
                note,
            } => format!(
                "{} = {} {} {}{}",
                key(field),
                format_number(*value),
                fill_fields(relation, key),
                format_number(*limit),
                fill_fields(note, key)
            ),
        }
    }
}
