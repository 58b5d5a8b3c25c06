//! Rigid rotor on two radial AMBs and an axial AMB pair, static base.
//!
//! # Coordinates (base frame B, physics.md section 1)
//!
//! Origin at the centre of AMB1, `x` up (at rest), `z` along the rotor axis
//! from AMB1 to AMB2. Generalised coordinates of the rigid rotor, at its
//! centre of mass `z_c`: lateral `x, y`, tilts `a` (about x) and `b` (about
//! y) with `b = dx/dz`, `a = -dy/dz`, and axial `z`. A point of the rotor
//! axis at `z_p` is displaced by
//!
//! ```text
//! x(z_p) = x + b (z_p - z_c),     y(z_p) = y - a (z_p - z_c)
//! ```
//!
//! (small tilts; the axial displacement does not move the planes: `z` is
//! micrometres against lever arms of decimetres).
//!
//! # Equations of motion
//!
//! Forces `Fx_j, Fy_j` at the actuator planes `z_j` (lever `l_j = z_j - z_c`),
//! axial force `Fz`, gravity `g_b` (a field: a base-motion module may set it
//! every step), spin speed `W` (0 unless set, or a state with a free spin,
//! [`crate::spin`]; gyroscopic disk terms of
//! physics.md section 3 with `w = 0`):
//!
//! ```text
//! m x''  = sum Fx_j + m g_bx          Id a'' = -sum l_j Fy_j - Ip W b'
//! m y''  = sum Fy_j + m g_by          Id b'' =  sum l_j Fx_j + Ip W a'
//! m z''  = Fz + m g_bz
//! ```
//!
//! Each radial actuator has an "x" axis at angle `theta` from the base x
//! axis and a "y" axis 90 deg further. A magnet axis with unit vector
//! `u = (cos p, sin p)` sees `s = x(z_j) cos p + y(z_j) sin p` and its force
//! `f(s, i+, i-)` ([`crate::force`]) is projected back: `Fx += f cos p`,
//! `Fy += f sin p`.
//!
//! # Amplifiers and sensors
//!
//! Per coil, with reference `r` (zero without ENABLE), current `i`:
//! `di/dt = clamp(wa (r - i), (-V - R i)/L, (V - R i)/L)`, `wa = 2 pi fa`,
//! and `di/dt = 0` where it would leave `[0, i_max]` (the state is also
//! clamped to that range after each sub-step). Per sensor channel:
//! `y' = ws (x_true - y)`, then [`amb_signals::Scaling`] quantises `y` to
//! ADC counts when read.
//!
//! # Integrator
//!
//! Classical fixed-step RK4 on the whole state (rotor, coil currents,
//! sensor filters), `substeps` steps of `h = T / substeps` per exchange
//! period; the coil references are held over the period (zero-order hold,
//! as a DAC does). RK4 because the stiffest parts are the first-order lags,
//! and at the seed's 10 sub-steps (`h` = 10 us) `wa h` = 0.09 and `ws h` =
//! 0.31 are far inside RK4's stability limit (2.78) with a local relative
//! error of `(w h)^5 / 120`: 6e-8 for the amplifier, 2.5e-5 for the 5 kHz
//! sensor lag (the least exact part; more sub-steps tighten it as `h^4`).
//! RK4 is 4th order for the smooth rotor dynamics (its energy error,
//! `(w h)^6 / 72` per step, is ~1e-14 for a 150 Hz mode), and explicit with a fixed cost per step
//! (no iteration, no allocation). [`RigidPlant::new`] rejects a rig where
//! `max(wa, ws) h > 1`. The `min`/`max` of the slew limit make the
//! right-hand side only piecewise smooth; RK4 then loses order locally at
//! the switching instants, which the amplifier test bounds.
//!
//! `step` uses only `+ - * /`, `min` and `max`, in a fixed order: results
//! are bit-identical between runs, and across IEEE-754 machines up to the
//! platform `cos`/`sin` used once in `new` for the axis and pole angles.

use crate::energy::{acc, EnergyBalance, EnergyLedger, StoredEnergy};
use crate::force::Electrics;
use crate::tdb::{Contact, TouchdownStats};
use crate::{Observation, PlantError, PlantModel, RigParams};
use amb_signals::{CurrentCommand, Scaling, AXES, COILS};
use std::f64::consts::PI;

const NQ: usize = 5; // x, y, a, b, z
const I_V: usize = NQ; // start of rates
const I_COIL: usize = 2 * NQ; // start of coil currents
const I_SENS: usize = I_COIL + COILS; // start of sensor filter outputs
const I_RACE: usize = I_SENS + AXES; // TDB inner race speeds
const I_SPIN: usize = I_RACE + 2; // spin speed, when it is a state
const I_PHI: usize = I_SPIN + 1; // spin angle
const I_DRIVE: usize = I_PHI + 1; // the speed drive's integral
const I_TEMP: usize = I_DRIVE + 1; // race temperatures (free spin), deg C
const I_ACC: usize = I_TEMP + 2; // the energy ledger's integrals (free spin), J
const N: usize = I_ACC + acc::N;

type State = [f64; N];

/// The touchdown contacts at one state ([`RigidPlant::contacts`]).
struct Contacts {
    radial: [crate::tdb::RadialContact; 2],
    /// Axial stop: force on the rotor along z, N, and penetration, m.
    axial_force_n: f64,
    axial_penetration_m: f64,
}

impl Contacts {
    /// Normal forces at TDB1, TDB2 and the axial stop, N.
    fn normal_n(&self) -> [f64; 3] {
        [
            self.radial[0].normal_n,
            self.radial[1].normal_n,
            self.axial_force_n.abs(),
        ]
    }

    /// Penetrations past the clearances, m (<= 0 clear).
    fn penetration_m(&self) -> [f64; 3] {
        [
            self.radial[0].penetration_m,
            self.radial[1].penetration_m,
            self.axial_penetration_m,
        ]
    }
}

/// Mechanical state of the rigid rotor (at its centre of mass, frame B).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RigidState {
    /// Lateral displacement x of the centre of mass, m.
    pub x_m: f64,
    /// Lateral displacement y of the centre of mass, m.
    pub y_m: f64,
    /// Tilt about x (`a = -dy/dz`), rad.
    pub a_rad: f64,
    /// Tilt about y (`b = dx/dz`), rad.
    pub b_rad: f64,
    /// Axial displacement, m.
    pub z_m: f64,
    /// Rate of x, m/s.
    pub vx_m_s: f64,
    /// Rate of y, m/s.
    pub vy_m_s: f64,
    /// Rate of a, rad/s.
    pub va_rad_s: f64,
    /// Rate of b, rad/s.
    pub vb_rad_s: f64,
    /// Rate of z, m/s.
    pub vz_m_s: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Bearings {
    Magnetic,
    /// Test configuration: linear springs along each actuator axis.
    LinearSprings {
        radial_n_per_m: f64,
        axial_n_per_m: f64,
    },
}

/// Rigid-rotor plant (see the module docs for the model). Build with
/// [`RigidPlant::new`]; drive through [`PlantModel`].
#[derive(Clone, Debug)]
pub struct RigidPlant {
    rig: RigParams,
    period_s: f64,
    h_s: f64,
    substeps: u32,
    tick: u64,
    x: State,
    refs_a: [f64; COILS],
    /// The amplifiers are off ([`PlantModel::set_amplifiers_off`]).
    amps_off: bool,
    gap_clamped: u64,
    gravity_b_m_s2: [f64; 3],
    spin_rad_s: f64,
    /// The spin is a state (`x[I_SPIN]`), driven by `rig.spin_dynamics`.
    free_spin: bool,
    /// The energy stored at construction (the ledger's start).
    energy_start: StoredEnergy,
    bearings: Bearings,
    // Precomputed constants.
    mass_kg: f64,
    id_kg_m2: f64,
    ip_kg_m2: f64,
    amb_lever_m: [f64; 2],
    sensor_lever_m: [f64; 2],
    /// Magnets, actuator and sensor axes, coils, amplifier supply and limit.
    el: Electrics,
    amp_w_rad_s: f64,
    sensor_w_rad_s: f64,
    scaling: Scaling,
    contact: Contact,
    tdb_lever_m: [f64; 2],
    /// RK4 steps per sub-step while a TDB is in reach.
    fine_substeps: u32,
    touchdown: TouchdownStats,
}

struct Check<'a> {
    r: &'a RigParams,
}

impl Check<'_> {
    fn range(&self, field: &str, value: f64, min: f64, max: f64) -> Result<(), PlantError> {
        if value.is_finite() && value >= min && value <= max {
            Ok(())
        } else {
            Err(PlantError::OutOfRange {
                field: field.to_string(),
                value,
                min,
                max,
            })
        }
    }
    fn on_rotor(&self, field: &str, z: f64) -> Result<(), PlantError> {
        let lo = self.r.rotor.left_end_z_m;
        self.range(field, z, lo, lo + self.r.rotor.length_m)
    }
}

/// Check every rig parameter (ranges as documented on the fields, plus
/// consistency: positions on the rotor, AMB1 before AMB2 and TDB1 before
/// TDB2; the rotor inside its TDB clearances clear of the AMB poles
/// (radial, with the tilt lever of an AMB outboard of the TDBs, and axial)
/// and within the sensors' full scale; the command range reaching the
/// amplifier's limit; the rigid plant's integrator resolving the lags).
pub fn validate_rig(r: &RigParams) -> Result<(), PlantError> {
    let c = Check { r };
    c.range(
        "scaling.sensor_m_per_count",
        r.scaling.sensor_m_per_count,
        1e-12,
        1e-2,
    )?;
    c.range(
        "scaling.current_a_per_count",
        r.scaling.current_a_per_count,
        1e-7,
        1.0,
    )?;
    c.range("exchange_rate_hz", r.exchange_rate_hz, 10.0, 1e6)?;
    c.range("substeps", r.substeps as f64, 1.0, 10_000.0)?;
    let ro = &r.rotor;
    c.range("rotor.mass_kg", ro.mass_kg, 0.01, 1e4)?;
    c.range("rotor.length_m", ro.length_m, 0.01, 20.0)?;
    c.range("rotor.left_end_z_m", ro.left_end_z_m, -20.0, 20.0)?;
    c.on_rotor("rotor.center_of_mass_z_m", ro.center_of_mass_z_m)?;
    c.range(
        "rotor.transverse_inertia_kg_m2",
        ro.transverse_inertia_kg_m2,
        1e-6,
        1e4,
    )?;
    c.range(
        "rotor.polar_inertia_kg_m2",
        ro.polar_inertia_kg_m2,
        0.0,
        1e4,
    )?;
    for (j, a) in r.radial_amb.iter().enumerate() {
        let f = |k: &str| format!("radial_amb[{j}].{k}");
        c.on_rotor(&f("z_m"), a.z_m)?;
        c.range(&f("air_gap_m"), a.air_gap_m, 1e-5, 0.01)?;
        c.range(&f("pole_area_m2"), a.pole_area_m2, 1e-7, 0.1)?;
        c.range(&f("turns_per_coil"), a.turns_per_coil as f64, 1.0, 1e5)?;
        c.range(&f("pole_angle_deg"), a.pole_angle_deg, 0.0, 60.0)?;
        c.range(&f("axis_angle_deg"), a.axis_angle_deg, -180.0, 180.0)?;
        c.range(&f("coil_resistance_ohm"), a.coil_resistance_ohm, 1e-3, 1e3)?;
        c.range(&f("coil_inductance_h"), a.coil_inductance_h, 1e-6, 10.0)?;
    }
    // Both positions are finite here (checked above).
    if r.radial_amb[1].z_m <= r.radial_amb[0].z_m {
        return Err(PlantError::Inconsistent {
            field: "radial_amb[1].z_m".into(),
            reason: format!(
                "AMB2 must lie beyond AMB1 along +z (AMB1 at {} m, AMB2 at {} m)",
                r.radial_amb[0].z_m, r.radial_amb[1].z_m
            ),
        });
    }
    let ax = &r.axial_amb;
    c.range("axial_amb.air_gap_m", ax.air_gap_m, 1e-5, 0.01)?;
    c.range("axial_amb.pole_area_m2", ax.pole_area_m2, 1e-7, 0.1)?;
    c.range(
        "axial_amb.turns_per_coil",
        ax.turns_per_coil as f64,
        1.0,
        1e5,
    )?;
    c.range(
        "axial_amb.coil_resistance_ohm",
        ax.coil_resistance_ohm,
        1e-3,
        1e3,
    )?;
    c.range(
        "axial_amb.coil_inductance_h",
        ax.coil_inductance_h,
        1e-6,
        10.0,
    )?;
    c.on_rotor("sensors.plane_z_m[0]", r.sensors.plane_z_m[0])?;
    c.on_rotor("sensors.plane_z_m[1]", r.sensors.plane_z_m[1])?;
    c.range(
        "sensors.axis_angle_deg",
        r.sensors.axis_angle_deg,
        -180.0,
        180.0,
    )?;
    c.range("sensors.cutoff_hz", r.sensors.cutoff_hz, 1.0, 1e6)?;
    c.range("amplifier.cutoff_hz", r.amplifier.cutoff_hz, 1.0, 1e6)?;
    c.range(
        "amplifier.supply_voltage_v",
        r.amplifier.supply_voltage_v,
        0.1,
        1e4,
    )?;
    c.range(
        "amplifier.max_current_a",
        r.amplifier.max_current_a,
        0.01,
        1e3,
    )?;
    c.range(
        "amplifier.command_watchdog_periods",
        r.amplifier.command_watchdog_periods as f64,
        1.0,
        1e4,
    )?;
    c.on_rotor("touchdown.z_m[0]", r.touchdown.z_m[0])?;
    c.on_rotor("touchdown.z_m[1]", r.touchdown.z_m[1])?;
    if r.touchdown.z_m[1] <= r.touchdown.z_m[0] {
        return Err(PlantError::Inconsistent {
            field: "touchdown.z_m[1]".into(),
            reason: format!(
                "TDB2 must lie beyond TDB1 along +z (TDB1 at {} m, TDB2 at {} m)",
                r.touchdown.z_m[0], r.touchdown.z_m[1]
            ),
        });
    }
    c.range(
        "touchdown.radial_clearance_m",
        r.touchdown.radial_clearance_m,
        1e-6,
        0.01,
    )?;
    c.range(
        "touchdown.axial_clearance_m",
        r.touchdown.axial_clearance_m,
        1e-6,
        0.01,
    )?;
    check_clearances(r)?;
    r.touchdown.contact.validate("touchdown.contact")?;
    for (k, g) in r.gravity_b_m_s2.iter().enumerate() {
        c.range(&format!("gravity_b_m_s2[{k}]"), *g, -1000.0, 1000.0)?;
    }
    if let Some(fx) = &r.flexible {
        c.range(
            "flexible.reduction_max_freq_hz",
            fx.reduction_max_freq_hz,
            10.0,
            1e5,
        )?;
        for (k, u) in fx.unbalance.iter().enumerate() {
            c.on_rotor(&format!("flexible.unbalance[{k}].z_m"), u.z_m)?;
            c.range(
                &format!("flexible.unbalance[{k}].mass_eccentricity_kg_m"),
                u.mass_eccentricity_kg_m,
                0.0,
                1.0,
            )?;
            c.range(
                &format!("flexible.unbalance[{k}].phase_deg"),
                u.phase_deg,
                -360.0,
                360.0,
            )?;
        }
    }
    c.range("spin.start_rpm", r.spin.start_rpm, -1e6, 1e6)?;
    c.range("spin.end_rpm", r.spin.end_rpm, -1e6, 1e6)?;
    c.range("spin.ramp_s", r.spin.ramp_s, 0.0, 1e6)?;
    let sd = &r.spin_dynamics;
    c.range(
        "spin_dynamics.viscous_drag_n_m_s_per_rad",
        sd.viscous_drag_n_m_s_per_rad,
        0.0,
        100.0,
    )?;
    c.range(
        "spin_dynamics.windage_n_m_s2_per_rad2",
        sd.windage_n_m_s2_per_rad2,
        0.0,
        1.0,
    )?;
    match sd.drive {
        crate::spin::SpinDrive::Torque { torque_n_m } => {
            c.range("spin_dynamics.drive.torque_n_m", torque_n_m, -1e4, 1e4)?
        }
        crate::spin::SpinDrive::Speed {
            speed_rpm,
            kp_n_m_s_per_rad,
            ki_n_m_per_rad,
            torque_limit_n_m,
        } => {
            c.range("spin_dynamics.drive.speed_rpm", speed_rpm, -1e6, 1e6)?;
            c.range(
                "spin_dynamics.drive.kp_n_m_s_per_rad",
                kp_n_m_s_per_rad,
                0.0,
                1e6,
            )?;
            c.range(
                "spin_dynamics.drive.ki_n_m_per_rad",
                ki_n_m_per_rad,
                0.0,
                1e8,
            )?;
            c.range(
                "spin_dynamics.drive.torque_limit_n_m",
                torque_limit_n_m,
                1e-9,
                1e4,
            )?;
        }
        _ => {}
    }
    // The RK4 of the rigid plant must resolve the lags; the FE plant
    // integrates them exactly.
    let h = 1.0 / (r.exchange_rate_hz * r.substeps as f64);
    let (f_lag, lag_field) = if r.amplifier.cutoff_hz >= r.sensors.cutoff_hz {
        (r.amplifier.cutoff_hz, "amplifier.cutoff_hz")
    } else {
        (r.sensors.cutoff_hz, "sensors.cutoff_hz")
    };
    let w = 2.0 * PI * f_lag;
    if r.flexible.is_none() && w * h > 1.0 {
        return Err(PlantError::Bound {
            field: "substeps".into(),
            value: r.substeps as f64,
            relation: "must be at least".into(),
            limit: (w / r.exchange_rate_hz).ceil(),
            note: format!(
                ": the rigid plant's RK4 sub-step h = 1 / ({{exchange_rate_hz}} x {{substeps}}) = {} s must resolve the fastest lag, {} Hz ({{{lag_field}}}), with 2 pi f h <= 1 (it is {:.2})",
                crate::format_number(h),
                crate::format_number(f_lag),
                w * h
            ),
        });
    }
    Ok(())
}

/// The largest sensor reading in magnitude, counts (an ADC saturates at
/// the i16 range): the sensors' full scale is this times
/// `scaling.sensor_m_per_count`.
pub const SENSOR_FULL_SCALE_COUNTS: f64 = i16::MAX as f64;
/// The largest coil-current command, counts (u16).
pub const CURRENT_FULL_SCALE_COUNTS: f64 = u16::MAX as f64;

/// How far a rigid rotor held within the radial clearance `c` of both TDBs
/// (at `z_m`) can move at axial position `z`, as a multiple of `c`: 1
/// between the TDBs, `1 + 2 d / L` at a distance `d` outboard of the TDB
/// span `L` (tilted, touching one TDB on each side).
pub fn tdb_reach_factor(tdb_z_m: [f64; 2], z: f64) -> f64 {
    let span = tdb_z_m[1] - tdb_z_m[0];
    let d = (tdb_z_m[0] - z).max(z - tdb_z_m[1]).max(0.0);
    1.0 + 2.0 * d / span
}

/// A resolution `res` (`field`, per count) whose full scale,
/// `full_scale_counts` x `res`, must reach `need`: at least `need /
/// full_scale_counts` rounded up to 3 significant digits. `full_scale`
/// names that full scale and its unit; `must` says what it must reach.
fn resolution_covers(
    field: &str,
    res: f64,
    full_scale_counts: f64,
    need: f64,
    (full_scale, unit): (&str, &str),
    must: impl FnOnce() -> String,
) -> Result<(), PlantError> {
    let min_res = crate::round_significant(need / full_scale_counts, 3, true);
    if res < min_res {
        return Err(PlantError::Bound {
            field: field.into(),
            value: res,
            relation: "must be at least".into(),
            limit: min_res,
            note: format!(
                ": {full_scale}, {} counts x the resolution = {} {unit}, must {}",
                full_scale_counts,
                crate::format_number(res * full_scale_counts),
                must()
            ),
        });
    }
    Ok(())
}

/// Clearances and ranges against each other: the rotor inside its TDB
/// clearances must stay clear of the AMB poles and within the sensors'
/// range, and the command range must reach the amplifier's limit.
fn check_clearances(r: &RigParams) -> Result<(), PlantError> {
    let td = &r.touchdown;
    let c = td.radial_clearance_m;
    // Radial: a rotor tilted within the TDB clearance must not reach an
    // AMB's poles.
    let mut worst: Option<(usize, f64, f64)> = None;
    for (j, a) in r.radial_amb.iter().enumerate() {
        let f = tdb_reach_factor(td.z_m, a.z_m);
        let allowed = a.air_gap_m / f;
        if worst.is_none_or(|(_, w, _)| allowed < w) {
            worst = Some((j, allowed, f));
        }
    }
    if let Some((j, allowed, f)) = worst {
        if c >= allowed {
            let (relation, note) = if f == 1.0 {
                (
                    "must be smaller than the smallest radial AMB air gap".to_string(),
                    format!(" ({{radial_amb[{j}].air_gap_m}})"),
                )
            } else {
                (
                    "must be smaller than".to_string(),
                    format!(
                        ": AMB{} ({{radial_amb[{j}].z_m}}) lies {} m outboard of the touchdown bearings, where a rotor tilted within their clearance moves {} times as far, and its air gap is {} ({{radial_amb[{j}].air_gap_m}})",
                        j + 1,
                        crate::format_number((td.z_m[0] - r.radial_amb[j].z_m).max(r.radial_amb[j].z_m - td.z_m[1])),
                        crate::format_number(crate::round_significant(f, 4, true)),
                        crate::format_number(r.radial_amb[j].air_gap_m)
                    ),
                )
            };
            return Err(PlantError::Bound {
                field: "touchdown.radial_clearance_m".into(),
                value: c,
                relation,
                // Shown rounded down: the message stays true.
                limit: if f == 1.0 {
                    allowed
                } else {
                    crate::round_significant(allowed, 4, false)
                },
                note,
            });
        }
    }
    if td.axial_clearance_m >= r.axial_amb.air_gap_m {
        return Err(PlantError::Bound {
            field: "touchdown.axial_clearance_m".into(),
            value: td.axial_clearance_m,
            relation: "must be smaller than the axial AMB air gap".into(),
            limit: r.axial_amb.air_gap_m,
            note: " ({axial_amb.air_gap_m})".into(),
        });
    }
    // Sensors: the controller must see the rotor wherever the TDBs let it
    // be, at both radial sensor planes and axially.
    let mut reach = (
        td.axial_clearance_m,
        "the axial touchdown clearance".to_string(),
        "touchdown.axial_clearance_m".to_string(),
    );
    for (j, &z) in r.sensors.plane_z_m.iter().enumerate() {
        let f = tdb_reach_factor(td.z_m, z);
        if c * f > reach.0 {
            let what = if f == 1.0 {
                "the radial touchdown clearance".to_string()
            } else {
                format!(
                    "the rotor's reach at sensor plane {} ({{sensors.plane_z_m[{j}]}}), outboard of the touchdown bearings: {} times the radial touchdown clearance",
                    j + 1,
                    crate::format_number(crate::round_significant(f, 4, true))
                )
            };
            reach = (c * f, what, "touchdown.radial_clearance_m".to_string());
        }
    }
    resolution_covers(
        "scaling.sensor_m_per_count",
        r.scaling.sensor_m_per_count,
        SENSOR_FULL_SCALE_COUNTS,
        reach.0,
        ("the sensors' full scale", "m"),
        || {
            format!(
                "cover {}, {} m ({{{}}}), or the controller cannot see the rotor on its touchdown bearings",
                reach.1,
                crate::format_number(crate::round_significant(reach.0, 4, true)),
                reach.2
            )
        },
    )?;
    resolution_covers(
        "scaling.current_a_per_count",
        r.scaling.current_a_per_count,
        CURRENT_FULL_SCALE_COUNTS,
        r.amplifier.max_current_a,
        ("the current command's full scale", "A"),
        || {
            format!(
                "reach the amplifier's largest current, {} A ({{amplifier.max_current_a}})",
                crate::format_number(r.amplifier.max_current_a)
            )
        },
    )?;
    Ok(())
}

impl RigidPlant {
    /// Validate the rig and build the plant at rest: rotor centred, zero
    /// velocity, zero coil currents, sensor filters at zero, tick 0.
    pub fn new(rig: &RigParams) -> Result<Self, PlantError> {
        validate_rig(rig)?;
        let ro = &rig.rotor;
        let zc = ro.center_of_mass_z_m;
        let period_s = rig.period_s();
        let contact = Contact::new(rig);
        let mut p = Self {
            rig: rig.clone(),
            period_s,
            h_s: period_s / rig.substeps as f64,
            substeps: rig.substeps,
            tick: 0,
            x: {
                let mut x = [0.0; N];
                if rig.spin_dynamics.is_free() {
                    x[I_SPIN] = rig.spin.start_rpm * PI / 30.0;
                    x[I_TEMP] = rig.touchdown.contact.housing_temperature_c;
                    x[I_TEMP + 1] = rig.touchdown.contact.housing_temperature_c;
                }
                x
            },
            refs_a: [0.0; COILS],
            amps_off: false,
            gap_clamped: 0,
            gravity_b_m_s2: rig.gravity_b_m_s2,
            spin_rad_s: 0.0,
            free_spin: rig.spin_dynamics.is_free(),
            energy_start: StoredEnergy::default(),
            bearings: Bearings::Magnetic,
            mass_kg: ro.mass_kg,
            id_kg_m2: ro.transverse_inertia_kg_m2,
            ip_kg_m2: ro.polar_inertia_kg_m2,
            amb_lever_m: [rig.radial_amb[0].z_m - zc, rig.radial_amb[1].z_m - zc],
            sensor_lever_m: [rig.sensors.plane_z_m[0] - zc, rig.sensors.plane_z_m[1] - zc],
            el: Electrics::new(rig),
            amp_w_rad_s: 2.0 * PI * rig.amplifier.cutoff_hz,
            sensor_w_rad_s: 2.0 * PI * rig.sensors.cutoff_hz,
            scaling: rig.scaling,
            contact,
            tdb_lever_m: [rig.touchdown.z_m[0] - zc, rig.touchdown.z_m[1] - zc],
            fine_substeps: contact.fine_substeps(
                period_s / rig.substeps as f64,
                contact.effective_mass_kg[0].min(contact.effective_mass_kg[1]),
            ),
            touchdown: TouchdownStats::new(),
        };
        p.energy_start = p.stored(&p.x);
        Ok(p)
    }

    /// TEST CONFIGURATION: the same rotor, amplifiers and sensors, but every
    /// actuator axis is a linear spring `f = -k s` (radial springs of
    /// `radial_n_per_m` along the actuator axes at the AMB planes, an axial
    /// spring of `axial_n_per_m`); coil currents have no effect. For energy
    /// and modal checks, not for simulation of the rig.
    pub fn new_with_linear_springs(
        rig: &RigParams,
        radial_n_per_m: f64,
        axial_n_per_m: f64,
    ) -> Result<Self, PlantError> {
        let mut p = Self::new(rig)?;
        p.bearings = Bearings::LinearSprings {
            radial_n_per_m,
            axial_n_per_m,
        };
        Ok(p)
    }

    /// The rig this plant was built from.
    pub fn rig(&self) -> &RigParams {
        &self.rig
    }

    /// Exchange periods done so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Gravity in the base frame B, m/s^2.
    pub fn gravity_b_m_s2(&self) -> [f64; 3] {
        self.gravity_b_m_s2
    }

    /// Set gravity in B for the following steps (base motion turns it).
    pub fn set_gravity_b_m_s2(&mut self, g: [f64; 3]) {
        self.gravity_b_m_s2 = g;
    }

    /// Rotor spin speed relative to B, rad/s (gyroscopic coupling): the
    /// state when the spin is free, else the speed set.
    pub fn spin_speed_rad_s(&self) -> f64 {
        if self.free_spin {
            self.x[I_SPIN]
        } else {
            self.spin_rad_s
        }
    }

    /// Set the spin speed for the following steps (0 at construction); a
    /// free spin ([`RigParams::spin_dynamics`]) is set to it as its state.
    pub fn set_spin_speed_rad_s(&mut self, w: f64) {
        self.spin_rad_s = w;
        if self.free_spin {
            self.x[I_SPIN] = w;
        }
    }

    /// The spin angle of a free spin, rad (0 while the spin is prescribed).
    pub fn spin_angle_rad(&self) -> f64 {
        self.x[I_PHI]
    }

    /// The spin speed at state `x`, rad/s.
    #[inline]
    fn spin_at(&self, x: &State) -> f64 {
        if self.free_spin {
            x[I_SPIN]
        } else {
            self.spin_rad_s
        }
    }

    /// Mechanical state.
    pub fn state(&self) -> RigidState {
        let x = &self.x;
        RigidState {
            x_m: x[0],
            y_m: x[1],
            a_rad: x[2],
            b_rad: x[3],
            z_m: x[4],
            vx_m_s: x[I_V],
            vy_m_s: x[I_V + 1],
            va_rad_s: x[I_V + 2],
            vb_rad_s: x[I_V + 3],
            vz_m_s: x[I_V + 4],
        }
    }

    /// Set the mechanical state (initial conditions). Coil currents, sensor
    /// filters, time and counters are left as they are.
    pub fn set_rotor_state(&mut self, s: &RigidState) {
        let v = [
            s.x_m, s.y_m, s.a_rad, s.b_rad, s.z_m, s.vx_m_s, s.vy_m_s, s.va_rad_s, s.vb_rad_s,
            s.vz_m_s,
        ];
        self.x[..2 * NQ].copy_from_slice(&v);
    }

    /// Puts the rotor at rest on its touchdown bearings, as a board finds
    /// it at power-up: the centre of mass at minus the radial clearance
    /// along the gravity direction's x axis (x is up at a level base), no
    /// tilt, no velocity, and the sensor filters settled at that position
    /// (the first sample reads it). Coil currents, time and counters are
    /// left as they are.
    pub fn rest_on_touchdown_bearings(&mut self) {
        let c_m = self.rig.touchdown.radial_clearance_m;
        self.set_rotor_state(&RigidState {
            x_m: -c_m,
            ..RigidState::default()
        });
        let truth = self.sensor_truth(&self.x[..NQ]);
        self.x[I_SENS..I_RACE].copy_from_slice(&truth);
    }

    /// Sensor filter outputs before quantisation, m (x1, y1, x2, y2, z).
    pub fn sensor_filtered_m(&self) -> [f64; AXES] {
        let mut y = [0.0; AXES];
        y.copy_from_slice(&self.x[I_SENS..I_RACE]);
        y
    }

    /// Rotor displacement at the touchdown-bearing planes in base axes,
    /// m: `[x at TDB1, y at TDB1, x at TDB2, y at TDB2, z]`.
    pub fn tdb_displacement_m(&self) -> [f64; AXES] {
        let zc = self.rig.rotor.center_of_mass_z_m;
        let l = [
            self.rig.touchdown.z_m[0] - zc,
            self.rig.touchdown.z_m[1] - zc,
        ];
        let q = &self.x;
        [
            q[0] + q[3] * l[0],
            q[1] - q[2] * l[0],
            q[0] + q[3] * l[1],
            q[1] - q[2] * l[1],
            q[4],
        ]
    }

    /// True displacement at the sensor planes along the sensor axes.
    #[inline]
    fn sensor_truth(&self, q: &[f64]) -> [f64; AXES] {
        let mut out = [0.0; AXES];
        let (c0, c1) = (self.el.sensor_dir[0], self.el.sensor_dir[1]);
        for j in 0..2 {
            let l = self.sensor_lever_m[j];
            let xs = q[0] + q[3] * l;
            let ys = q[1] - q[2] * l;
            out[2 * j] = xs * c0.0 + ys * c0.1;
            out[2 * j + 1] = xs * c1.0 + ys * c1.1;
        }
        out[4] = q[4];
        out
    }

    /// Forces along the actuator axes, across them (geometric coupling,
    /// x1 y1 x2 y2) and the number of clamped gaps.
    #[inline]
    fn actuator_forces(&self, q: &[f64], currents: &[f64]) -> ([f64; AXES], [f64; 4], u32) {
        let mut f = [0.0; AXES];
        let mut fc = [0.0; 4];
        let mut clamped = 0;
        for j in 0..2 {
            let l = self.amb_lever_m[j];
            let xa = q[0] + q[3] * l;
            let ya = q[1] - q[2] * l;
            for k in 0..2 {
                let m = 2 * j + k;
                f[m] = match self.bearings {
                    Bearings::Magnetic => {
                        let geometric = self.rig.radial_amb[j].geometric_coupling;
                        let (fm, fx, n) = self.el.radial_force(m, xa, ya, geometric, currents);
                        clamped += n;
                        fc[m] = fx;
                        fm
                    }
                    Bearings::LinearSprings { radial_n_per_m, .. } => {
                        -radial_n_per_m * self.el.along(m, xa, ya)
                    }
                };
            }
        }
        f[4] = match self.bearings {
            Bearings::Magnetic => {
                let (fm, n) = self.el.magnets[4].force_n(q[4], currents[8], currents[9]);
                clamped += n;
                fm
            }
            Bearings::LinearSprings { axial_n_per_m, .. } => -axial_n_per_m * q[4],
        };
        (f, fc, clamped)
    }

    /// Touchdown contact at a state: both radial contacts (forces in base
    /// axes, normal forces, penetrations, race accelerations, friction
    /// torques and powers) and the axial stop.
    #[inline]
    fn contacts(&self, x: &State) -> Contacts {
        let (axial_force_n, axial_penetration_m) = self.contact.axial(x[4], x[I_V + 4]);
        Contacts {
            radial: [self.radial_contact(x, 0), self.radial_contact(x, 1)],
            axial_force_n,
            axial_penetration_m,
        }
    }

    /// The radial contact at TDB `j` in state `x`.
    #[inline]
    fn radial_contact(&self, x: &State, j: usize) -> crate::tdb::RadialContact {
        let l = self.tdb_lever_m[j];
        let pos = [x[0] + x[3] * l, x[1] - x[2] * l];
        let vel = [x[I_V] + x[I_V + 3] * l, x[I_V + 1] - x[I_V + 2] * l];
        self.contact
            .radial(j, pos, vel, self.spin_at(x), x[I_RACE + j])
    }

    /// The energy stored in state `x` (the ledger's `E`).
    fn stored(&self, x: &State) -> StoredEnergy {
        let v = &x[I_V..I_COIL];
        let mut spring = [0.0; 3];
        for (j, s) in spring.iter_mut().take(2).enumerate() {
            *s = self
                .contact
                .radial_potential_j(self.radial_contact(x, j).penetration_m);
        }
        spring[2] = self.contact.axial_energy(x[4], v[4]).0;
        let j_race = self.contact.p.race_inertia_kg_m2;
        let spin = self.spin_at(x);
        StoredEnergy {
            rotor_kinetic_j: 0.5 * self.mass_kg * (v[0] * v[0] + v[1] * v[1] + v[4] * v[4])
                + 0.5 * self.id_kg_m2 * (v[2] * v[2] + v[3] * v[3]),
            spin_kinetic_j: 0.5 * self.ip_kg_m2 * spin * spin,
            strain_j: 0.0,
            race_kinetic_j: [x[I_RACE], x[I_RACE + 1]].map(|w| 0.5 * j_race * w * w),
            contact_spring_j: spring,
        }
    }

    /// The energy balance so far ([`crate::energy`]); `None` while the spin
    /// is prescribed (the ledger runs with the free spin).
    pub fn energy_balance(&self) -> Option<EnergyBalance> {
        if !self.free_spin {
            return None;
        }
        let mut a = [0.0; acc::N];
        a.copy_from_slice(&self.x[I_ACC..I_ACC + acc::N]);
        Some(EnergyBalance {
            start: self.energy_start,
            now: self.stored(&self.x),
            ledger: EnergyLedger::from_acc(&a),
        })
    }

    /// Race temperatures of TDB1, TDB2, deg C (the housing's while the
    /// spin is prescribed: the thermal model runs with the free spin).
    pub fn race_temperature_c(&self) -> [f64; 2] {
        if self.free_spin {
            [self.x[I_TEMP], self.x[I_TEMP + 1]]
        } else {
            [self.rig.touchdown.contact.housing_temperature_c; 2]
        }
    }

    /// Change the drive of a free spin from the next step on (see
    /// [`crate::FlexPlant::set_spin_drive`]).
    pub fn set_spin_drive(&mut self, drive: crate::spin::SpinDrive) -> Result<(), PlantError> {
        if !self.free_spin || drive == crate::spin::SpinDrive::Prescribed {
            return Err(crate::spin::drive_change_refused());
        }
        self.rig.spin_dynamics.drive = drive;
        Ok(())
    }

    /// Start the touchdown statistics afresh (a drop test's trip), the race
    /// speeds kept.
    pub fn clear_touchdown_stats(&mut self) {
        self.touchdown = TouchdownStats::restarted([self.x[I_RACE], self.x[I_RACE + 1]]);
    }

    /// Whether any TDB may be touched within `h` from this state.
    fn contact_near(&self, h: f64) -> bool {
        let x = &self.x;
        let mut near = self.contact.axial_near(x[4], x[I_V + 4], h);
        for l in self.tdb_lever_m {
            near |= self.contact.radial_near(
                [x[0] + x[3] * l, x[1] - x[2] * l],
                [x[I_V] + x[I_V + 3] * l, x[I_V + 1] - x[I_V + 2] * l],
                h,
            );
        }
        near
    }

    /// Right-hand side; returns the number of clamped gaps at `x`.
    #[inline]
    fn deriv(&self, x: &State, dx: &mut State) -> u32 {
        let q = &x[..NQ];
        let v = &x[I_V..I_COIL];
        let cur = &x[I_COIL..I_SENS];
        let (f, fc, clamped) = self.actuator_forces(q, cur);
        let (fx, fy) = self.el.plane_forces(&f, &fc);
        let contacts = self.contacts(x);
        let [c1, c2] = &contacts.radial;
        let (ft, fzt) = ([c1.force_n, c2.force_n], contacts.axial_force_n);
        let race = [c1.race_accel_rad_s2, c2.race_accel_rad_s2];
        let mut spin_torque = 0.0;
        for c in &contacts.radial {
            spin_torque += c.spin_torque_n_m;
        }
        let g = &self.gravity_b_m_s2;
        let (l1, l2) = (self.amb_lever_m[0], self.amb_lever_m[1]);
        let (t1, t2) = (self.tdb_lever_m[0], self.tdb_lever_m[1]);
        let spin = self.spin_at(x);
        let ipw = self.ip_kg_m2 * spin;
        dx[..NQ].copy_from_slice(v);
        dx[I_V] = (fx[0] + fx[1] + ft[0][0] + ft[1][0]) / self.mass_kg + g[0];
        dx[I_V + 1] = (fy[0] + fy[1] + ft[0][1] + ft[1][1]) / self.mass_kg + g[1];
        dx[I_V + 2] = (-(l1 * fy[0] + l2 * fy[1] + t1 * ft[0][1] + t2 * ft[1][1]) - ipw * v[3])
            / self.id_kg_m2;
        dx[I_V + 3] = ((l1 * fx[0] + l2 * fx[1] + t1 * ft[0][0] + t2 * ft[1][0]) + ipw * v[2])
            / self.id_kg_m2;
        dx[I_V + 4] = (f[4] + fzt) / self.mass_kg + g[2];
        dx[I_RACE] = race[0];
        dx[I_RACE + 1] = race[1];
        if self.free_spin {
            let r = self
                .rig
                .spin_dynamics
                .rates(spin, x[I_DRIVE], spin_torque, self.ip_kg_m2);
            dx[I_SPIN] = r.accel_rad_s2;
            dx[I_PHI] = spin;
            dx[I_DRIVE] = r.integral_rate_rad_s;
            // The energy ledger's powers and the races' temperatures.
            let mut amb = f[4] * v[4];
            for (j, l) in [l1, l2].into_iter().enumerate() {
                amb += fx[j] * (v[0] + v[3] * l) + fy[j] * (v[1] - v[2] * l);
            }
            let mut temp_rate = [0.0; 2];
            let p = &mut dx[I_ACC..I_ACC + acc::N];
            p[acc::DRIVE] = r.drive_torque_n_m * spin;
            p[acc::SPIN_DRAG] = -r.drag_torque_n_m * spin;
            p[acc::AMB] = amb;
            p[acc::LOADS] = self.mass_kg * (g[0] * v[0] + g[1] * v[1] + g[2] * v[4]);
            for (j, c) in contacts.radial.iter().enumerate() {
                p[acc::DAMPING + j] = c.damping_power_w;
                p[acc::FRICTION + j] = c.friction_power_w;
                p[acc::RACE_DRAG + j] = c.race_drag_power_w;
                temp_rate[j] = crate::energy::race_temperature_rate_k_s(
                    &self.contact.p,
                    x[I_TEMP + j],
                    c.friction_power_w,
                );
            }
            p[acc::DAMPING + 2] = self.contact.axial_energy(x[4], v[4]).1;
            dx[I_TEMP] = temp_rate[0];
            dx[I_TEMP + 1] = temp_rate[1];
        }
        for k in 0..COILS {
            let i = cur[k];
            let r = self.el.coil_r_ohm[k] * i;
            let lo = (-self.el.supply_v - r) * self.el.coil_inv_l_per_h[k];
            let hi = (self.el.supply_v - r) * self.el.coil_inv_l_per_h[k];
            let mut di = if self.amps_off {
                // Bridge open: the coil current decays on L/R alone.
                -r * self.el.coil_inv_l_per_h[k]
            } else {
                (self.amp_w_rad_s * (self.refs_a[k] - i)).max(lo).min(hi)
            };
            if (i <= 0.0 && di < 0.0) || (i >= self.el.max_current_a && di > 0.0) {
                di = 0.0;
            }
            dx[I_COIL + k] = di;
        }
        let truth = self.sensor_truth(q);
        for k in 0..AXES {
            dx[I_SENS + k] = self.sensor_w_rad_s * (truth[k] - x[I_SENS + k]);
        }
        clamped
    }

    fn rk4_substep(&mut self, h: f64) {
        // A prescribed spin leaves the states from `I_SPIN` on (spin, angle,
        // drive, temperatures, ledger) with zero rates: they are not
        // stepped (the same bits for the rest, fewer operations).
        let na = if self.free_spin { N } else { I_SPIN };
        let x0 = self.x;
        let mut k1 = [0.0; N];
        let mut k2 = [0.0; N];
        let mut k3 = [0.0; N];
        let mut k4 = [0.0; N];
        let mut xt = [0.0; N];
        let clamped = self.deriv(&x0, &mut k1);
        self.gap_clamped += clamped as u64;
        for i in 0..na {
            xt[i] = x0[i] + 0.5 * h * k1[i];
        }
        self.deriv(&xt, &mut k2);
        for i in 0..na {
            xt[i] = x0[i] + 0.5 * h * k2[i];
        }
        self.deriv(&xt, &mut k3);
        for i in 0..na {
            xt[i] = x0[i] + h * k3[i];
        }
        self.deriv(&xt, &mut k4);
        for i in 0..na {
            self.x[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        for i in I_COIL..I_SENS {
            self.x[i] = self.x[i].max(0.0).min(self.el.max_current_a);
        }
    }

    /// One sub-step of `h_s`, in `fine_substeps` RK4 steps while a TDB is
    /// in reach; `t0` is the plant time at its start.
    fn substep(&mut self, t0: f64) {
        let h = self.h_s;
        let parts = if self.contact_near(h) {
            // The contact period's need, and the regularised friction's
            // damping at the present normal force (at most 1000 parts).
            let normal = self.contacts(&self.x).normal_n();
            let m = self.contact.effective_mass_kg[0].min(self.contact.effective_mass_kg[1]);
            self.contact
                .steps_needed(h, m, normal[0].max(normal[1]), self.free_spin)
                .min(1000)
        } else {
            1
        };
        let hf = h / parts as f64;
        for q in 0..parts {
            self.rk4_substep(hf);
            let c = self.contacts(&self.x);
            self.touchdown.record(
                t0 + (q + 1) as f64 * hf,
                hf,
                c.normal_n(),
                c.penetration_m(),
            );
            if parts > 1 {
                self.touchdown.fine_steps += 1;
            }
        }
        self.touchdown.race_speed_rad_s = [self.x[I_RACE], self.x[I_RACE + 1]];
    }

    /// Touchdown statistics so far.
    pub fn touchdown(&self) -> TouchdownStats {
        self.touchdown
    }

    /// RK4 steps per sub-step while a TDB is in reach.
    pub fn contact_substeps(&self) -> u32 {
        self.fine_substeps
    }
}

impl PlantModel for RigidPlant {
    crate::plant::plant_model_common!();

    fn read_sensors(&self) -> [i16; AXES] {
        let mut c = [0i16; AXES];
        for (k, ck) in c.iter_mut().enumerate() {
            *ck = self.scaling.displacement_to_counts(self.x[I_SENS + k]);
        }
        c
    }

    fn step(&mut self, cmd: &CurrentCommand) {
        self.el.coil_refs_a(cmd, &self.scaling, &mut self.refs_a);
        let t0 = self.time_s();
        for j in 0..self.substeps {
            self.substep(t0 + j as f64 * self.h_s);
        }
        self.tick += 1;
    }

    fn inject_non_finite(&mut self) {
        self.x[0] = f64::NAN;
    }

    fn observe(&self) -> Observation {
        let q = &self.x[..NQ];
        let cur = &self.x[I_COIL..I_SENS];
        let mut coil_current_a = [0.0; COILS];
        coil_current_a.copy_from_slice(cur);
        let (amb_force_n, _, _) = self.actuator_forces(q, cur);
        let tdb_normal_force_n = self.contacts(&self.x).normal_n();
        Observation {
            sensor_displacement_m: self.sensor_truth(q),
            coil_current_a,
            amb_force_n,
            gap_clamped: self.gap_clamped,
            tdb_normal_force_n,
        }
    }
}
