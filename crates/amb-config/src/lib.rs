//! Every file the project reads: rig, controller, motion and platform
//! files (and, through [`parse_toml`], the CAN link file), validated at
//! load with one error type naming file, key, value and allowed range. One
//! module per file kind ([`rig`], [`controller`], [`motion`], [`platform`]);
//! [`error`] holds [`ConfigError`] and the mapping of TOML errors;
//! [`resolve`] finds a file named on the command line. This is the only
//! crate that depends on `toml`.
//!
//! # Conventions
//!
//! - **Units: SI throughout** (m, kg, s, A, V, ohm, H, Hz, N), angles in
//!   degrees; every physical key carries its unit in its name
//!   (`air_gap_m`, `bias_current_a`, `cutoff_hz`, `pole_angle_deg`). Lengths
//!   are metres, never millimetres: `air_gap_m = 0.3e-3`.
//! - Every table is `deny_unknown_fields`: a misspelt key is an error that
//!   names it, never a silently ignored value.
//! - Each file is read into a raw serde form, then validated into the
//!   checked parameters ([`amb_plant::RigParams`],
//!   [`amb_control::ControllerParams`]); the ranges are the ones the plant
//!   and the controller enforce themselves (documented on their fields), so
//!   the file and the code cannot disagree about what is allowed.
//! - Errors ([`ConfigError`]) name the file, the dotted key
//!   (`amb1.air_gap_m`, `axis.x1.setpoint_m`), the value and the allowed
//!   range, e.g. `configs/rigs/x.toml: amb1.air_gap_m = -0.0003 is out of
//!   range (allowed 1e-5 ..= 0.01)`. Its [`ConfigError::kind`] says what
//!   kind of mistake it is ([`ConfigErrorKind`]: unreadable, syntax,
//!   unknown or missing key, wrong type, out of range, inconsistent, other
//!   invalid value); `value`, `allowed` and `span` (the byte span in the
//!   file) give the facts apart where there are some.
//!
//! # Rig file (`configs/rigs/*.toml`)
//!
//! Tables `[interface]` (exchange rate, sub-steps, resolutions), `[rotor]`,
//! `[amb1]`, `[amb2]`, `[axial_amb]`, `[sensors]`, `[amplifier]`,
//! `[touchdown]`, optional `[environment]`; top-level optional `name`. See
//! `configs/rigs/zhang2023-rigid.toml` for every key with comments.
//!
//! # Controller file (`configs/controllers/*.toml`)
//!
//! `[radial]` (applies to x1, y1, x2, y2) and `[axial]` (z) with the full
//! set of [`amb_control::AxisParams`] keys (`setpoint_m` optional, default
//! 0); optional `[axis.x1]` ... `[axis.z]` tables override single keys for
//! one axis; top-level optional `start = "run" | "idle" | "levitate"`
//! (default `"run"`; the older `start_enabled = true | false` means `"run"` /
//! `"idle"`, and giving both is an error) and `rig_name` (if given, must
//! equal the rig's `name`). Optional `[levitation]`: the lift-off and
//! landing ramp limits `ramp_velocity_m_s`, `ramp_accel_m_s2`,
//! `ramp_jerk_m_s3`, `settle_s` (defaults
//! [`amb_control::LevitationParams::DEFAULT`]) and the landing target for a
//! landing without a recorded resting position, `landing_target_x_m`
//! (x1, x2; default minus the rig's radial TDB clearance: x is up),
//! `landing_target_y_m` (y1, y2; default 0) and `landing_target_z_m`
//! (default 0); top-level optional `plant_timeout_periods` (real time:
//! no sample for this many periods puts the controller into its safe state;
//! default 20); `relevitate_after_amp_off_s`, how long an amplifier-off
//! report of the board is ridden through before the rotor is lifted again
//! (default 0.005 s). The exchange period and the scaling come from the rig. The
//! controller's coil current limit must not exceed the rig amplifier's.
//!
//! Filters (`[[radial.filter]]`, `[[axial.filter]]`, at most 4 per group):
//! `kind = "notch"` (`freq_hz`, `damping`, optional `depth`, default 0),
//! `"lowpass2"` (`freq_hz`, `damping`) or `"lead_lag"` (`zero_hz`,
//! `pole_hz`, each 1 ..< Nyquist; first order `(1 + s/wz)/(1 + s/wp)`);
//! a key the kind does not have is an error.
//!
//! Top-level optional `coordinates = "bearing" | "cog"` (default
//! `"bearing"`). `"cog"` needs `[cog.translation]` and `[cog.tilt]`, each
//! with `kp_a_per_m`, `ki_a_per_m_s`, `kd_a_s_per_m` and optional
//! `d_filter_hz` (default the radial one), ranges as the `[radial]` gains:
//! the translation at the centre of gravity in metres, the tilt as
//! displacement at the lever of half the sensor span (A/m there); the
//! geometry (sensor planes, AMB planes, centre of mass) comes from the rig
//! ([`amb_control::CogParams`]). `[cog]` with `"bearing"` is an error.
//!
//! Optional `[[schedule]]` points (at most
//! [`amb_control::MAX_SCHEDULE_POINTS`]): `speed_rpm` (0..=1e6, strictly
//! increasing) and optional inline tables `radial = { kp_scale, ki_scale,
//! kd_scale }` and `axial = { ... }`, multipliers 0..=10, each default 1
//! ([`amb_control::GainSchedule`]); errors name the point,
//! `schedule[2].radial.kd_scale`.
//!
//! # Consistency checks
//!
//! Beyond each key's range (documented on the fields of
//! [`amb_plant::RigParams`] and [`amb_control::AxisParams`]), values are
//! checked against each other; each error names the key, its value and the
//! limit with the key it comes from, e.g. `touchdown.radial_clearance_m =
//! 0.0006 must be smaller than the smallest radial AMB air gap 0.0005
//! (amb1.air_gap_m)`.
//!
//! Rig ([`amb_plant::validate_rig`]):
//! - the radial TDB clearance is below every radial AMB air gap, and a
//!   rotor tilted within it (touching TDB1 and TDB2 on opposite sides)
//!   stays clear of the poles of an AMB outboard of the TDBs: clearance <
//!   gap / (1 + 2 d / L), `d` the AMB's distance outboard of the TDB span
//!   `L`; the axial TDB clearance is below the axial AMB air gap; TDB2 lies
//!   beyond TDB1 (as AMB2 beyond AMB1);
//! - "sensor beyond the clearance": the sensors must see the rotor wherever
//!   the TDBs let it be, so their full scale (32767 counts x
//!   `sensor_resolution_m_per_count`) covers the axial TDB clearance and the
//!   rotor's radial reach at each sensor plane (the radial clearance between
//!   the TDBs, times the tilt lever `1 + 2 d / L` at a plane `d` outboard of
//!   them); the sensor planes themselves lie on the rotor;
//! - the command range (65535 counts x `current_resolution_a_per_count`)
//!   reaches the amplifier's `max_current_a`;
//! - rate and sub-steps: the sub-step is `1 / (exchange_rate_hz x
//!   substeps)` exactly (the period is a whole number of sub-steps by
//!   construction); a rigid rotor's RK4 sub-step must resolve the fastest
//!   lag (`2 pi f h <= 1`, sensor or amplifier cut-off); the
//!   finite-element plant integrates the lags exactly and adds contact
//!   sub-steps itself, so it has no such rule. A `--rate` override is
//!   checked the same way. A motion file's harmonic periods must span at
//!   least 10 exchange periods, its half-sine pulses 5
//!   (`amb_motion::Motion::check_sampling`): the plant interpolates the
//!   base state linearly over each period. Replays (cubic splines) and
//!   planned moves (piecewise-constant jerk) have no sampling relation;
//!   controller files give no period (it is the rig's).
//!
//! Controller against its rig ([`parse_controller`]): each trip limit above
//! the rotor's reach at that axis' sensor inside the TDBs (else a rotor
//! resting on its TDBs trips the controller, e.g. at a lift-off) and below
//! the sensors' full scale (a saturated reading never exceeds it); the
//! setpoints inside the TDB clearance (the rotor line through the x1/x2 and
//! y1/y2 setpoints, at both TDB planes; z within the axial clearance); the
//! landing targets within the clearances; coil current limits at most the
//! amplifier's.
//!
//! # Motion file (`configs/motion/*.toml`)
//!
//! Read key by key into an [`amb_motion::Motion`] ([`load_motion`]): one
//! of `[zhang2023]` (the seed's cases), `[[component]]` (harmonic, half-sine
//! and trapezoid profiles), `[move]` (jerk-limited moves through
//! `[[move.pose]]`) or `[replay]` (a pose CSV, read too); the format is in
//! amb-motion's README. Errors as above (`component[0].period_s: value -10
//! is outside the allowed range (0, 1000000] s`); an error in a replay's
//! CSV names the CSV as its file.
//!
//! # Platform file (`configs/platform/*.toml`)
//!
//! One flat table, [`amb_motion::platform::PlatformConfig`]'s fields, into
//! a checked [`amb_motion::platform::Platform`] ([`load_platform`]);
//! `amb motion check` loads both files ([`platform::check_files`]).
#![forbid(unsafe_code)]
// `ConfigError` is larger than clippy's default for an error (its
// fields are public by design: file, key, message, value, allowed range,
// span); it is returned once per refused file, never on a hot path.
#![allow(clippy::result_large_err)]

pub mod board;
pub mod can_link;
pub mod controller;
pub mod error;
pub mod motion;
pub mod platform;
pub mod rig;

mod resolve;

pub use controller::{check_tuned, load_controller, parse_controller, to_toml};
pub use error::{
    format_number, format_number_in, key_span, parse_toml, read, ConfigError, ConfigErrorKind,
};
pub use motion::{load_motion, parse_motion};
pub use platform::{load_platform, parse_platform};
pub use resolve::resolve;
pub use rig::{check_rig, load_rig, parse_rig, rig_error};
