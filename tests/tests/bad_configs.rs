//! Bad configurations and command-line values, one table: each row edits a
//! shipped file (replace a line, add or delete one), writes it to a temp
//! directory, runs a subcommand on it and expects exit code 2 with exactly
//! one line on stderr naming the file, the key, the value and what is
//! allowed; never a panic or a backtrace. Nothing starts: every refusal
//! comes before a link is opened, so the rows need no iceoryx2 or CAN.
//!
//! In the expected lines `{FILE}` is the edited file, `{DIR}` its
//! directory and `{LINE}` the 1-based line of the (first) edit.
//! `AMB_BAD_CONFIGS_TABLE=1 cargo test --release -p amb-integration-tests
//! --test bad_configs -- --nocapture` prints the table as Markdown.
use std::path::{Path, PathBuf};
use std::process::Command;

use amb_integration_tests::{bin_dir, root};

/// A textual edit of a file. `after` (a line's start, `""`: the top)
/// narrows the search to the lines after it; `key` matches a line starting
/// with `key =` (after `after`).
#[derive(Clone, Copy, Debug)]
enum Edit {
    /// Replace the `key = ...` line after `after` with `line`.
    Set {
        after: &'static str,
        key: &'static str,
        line: &'static str,
    },
    /// Insert `line` after the first line starting with `after`.
    Add {
        after: &'static str,
        line: &'static str,
    },
    /// Delete the `key = ...` line after `after`.
    Delete {
        after: &'static str,
        key: &'static str,
    },
    /// Replace the line that is exactly `from` (trimmed) with `to`.
    Rename {
        from: &'static str,
        to: &'static str,
    },
}

struct Row {
    /// What the row checks.
    what: &'static str,
    /// The shipped file edited (relative to the repository), or `None`
    /// when the row edits nothing (a command-line value, a missing file).
    file: Option<&'static str>,
    edits: &'static [Edit],
    /// The binary (`amb`, `amb-plant`, `amb-ctrl`).
    bin: &'static str,
    /// Its arguments (`{FILE}`, `{DIR}` replaced).
    args: &'static [&'static str],
    /// The exact stderr line (without the newline).
    expected: &'static str,
}

const RIG: &str = "configs/rigs/zhang2023-rigid.toml";
const BOARD: &str = "configs/boards/amb-ref-classic.toml";
const FE_RIG: &str = "configs/rigs/zhang2023.toml";
const CTRL: &str = "configs/controllers/zhang2023-rigid.toml";
const CAN: &str = "configs/links/can.toml";
const MOTION: &str = "configs/motion/ship-roll-22.5deg-10s.toml";
const PLATFORM: &str = "configs/platform/zhang2023-6ups.toml";

const ROWS: &[Row] = &[
    // ------------------------------------------------ keys, types, syntax
    Row {
        what: "unknown key in a rig file",
        file: Some(RIG),
        edits: &[Edit::Add { after: "[amb2]", line: "air_gap_mm = 0.3" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: line {LINE}: unknown key `amb2.air_gap_mm` (unknown field `air_gap_mm`, expected one of `z_m`, `air_gap_m`, `pole_area_m2`, `turns_per_coil`, `pole_angle_deg`, `axis_angle_deg`, `coil_resistance_ohm`, `coil_inductance_h`, `geometric_coupling`)",
    },
    Row {
        what: "unknown key in a controller file",
        file: Some(CTRL),
        edits: &[Edit::Add { after: "[radial]", line: "kp = 3.0" }],
        bin: "amb",
        args: &["sim", "--ctrl", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: line {LINE}: unknown key `radial.kp` (unknown field `kp`, expected one of `kp_a_per_m`, `ki_a_per_m_s`, `kd_a_s_per_m`, `d_filter_hz`, `bias_current_a`, `max_control_current_a`, `max_coil_current_a`, `setpoint_m`, `trip_displacement_m`, `filter`)",
    },
    Row {
        what: "unknown key in the CAN link file",
        file: Some(CAN),
        edits: &[Edit::Add { after: "extended_ids =", line: "ids_extended = true" }],
        bin: "amb",
        args: &["can-load", "--can-config", "{FILE}"],
        expected: "amb: error: {FILE}: line {LINE}: unknown key `ids_extended` (unknown field `ids_extended`, expected one of `max_delta_counter`, `extended_ids`, `classic`, `fd`, `nominal_bitrate_bps`, `data_bitrate_bps`, `max_bus_load_percent`, `xcp`)",
    },
    Row {
        what: "unknown key in a motion file",
        file: Some(MOTION),
        edits: &[Edit::Add { after: "period_s =", line: "period_ms = 10000" }],
        bin: "amb",
        args: &["motion", "check", "{FILE}", "--platform", PLATFORM],
        expected: "amb: error: {FILE}: component[0].period_ms: unknown key (allowed here: kind, axis, centre_i_m (rotation), profile, and the profile's keys: harmonic: amplitude_deg|amplitude_m, period_s|frequency_hz, phase_deg, offset_deg|offset_m; half_sine: start_s, duration_s, peak_deg_s2|peak_m_s2; trapezoid: start_s, rise_s, hold_s, fall_s, peak_deg_s2|peak_m_s2)",
    },
    Row {
        what: "unknown key in a platform file",
        file: Some(PLATFORM),
        edits: &[Edit::Add { after: "leg_min_m =", line: "leg_mid_m = 0.6" }],
        bin: "amb",
        args: &["motion", "check", MOTION, "--platform", "{FILE}"],
        expected: "amb: error: {FILE}: line {LINE}: unknown key `leg_mid_m` (unknown field `leg_mid_m`, expected one of `name`, `base_radius_m`, `base_half_angle_deg`, `platform_radius_m`, `platform_half_angle_deg`, `home_height_m`, `leg_min_m`, `leg_max_m`, `leg_speed_max_m_s`, `base_joint_max_deg`, `platform_joint_max_deg`, `min_rotation_period_s`, `check_step_s`)",
    },
    Row {
        what: "misspelt table",
        file: Some(RIG),
        edits: &[Edit::Rename { from: "[touchdown]", to: "[touchdowns]" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: line {LINE}: unknown key `touchdowns` (unknown field `touchdowns`, expected one of `name`, `interface`, `rotor`, `shaft`, `unbalance`, `spin`, `drive`, `amb1`, `amb2`, `axial_amb`, `sensors`, `amplifier`, `touchdown`, `environment`)",
    },
    Row {
        what: "string for a number (amb-plant)",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[rotor]", key: "mass_kg", line: "mass_kg = \"heavy\"" }],
        bin: "amb-plant",
        args: &["--rig", "{FILE}"],
        expected: "amb-plant: error: {FILE}: line {LINE}: rotor.mass_kg: invalid type: string \"heavy\", expected f64",
    },
    Row {
        what: "array for a number (amb-ctrl)",
        file: Some(CTRL),
        edits: &[Edit::Set { after: "[radial]", key: "bias_current_a", line: "bias_current_a = [1.3]" }],
        bin: "amb-ctrl",
        args: &["--ctrl", "{FILE}"],
        expected: "amb-ctrl: error: {FILE}: line {LINE}: radial.bias_current_a: invalid type: sequence, expected f64",
    },
    Row {
        what: "wrong type in the CAN link file (amb-plant over CAN)",
        file: Some(CAN),
        edits: &[Edit::Set { after: "", key: "max_delta_counter", line: "max_delta_counter = \"one\"" }],
        bin: "amb-plant",
        args: &["--link", "can", "--iface", "amb-test-none", "--can-config", "{FILE}"],
        expected: "amb-plant: error: {FILE}: line {LINE}: max_delta_counter: invalid type: string \"one\", expected u8",
    },
    Row {
        what: "XCP id on a loop frame's id in the CAN link file",
        file: Some(CAN),
        edits: &[Edit::Set { after: "[xcp]", key: "can_id_master", line: "can_id_master = 0x200" }],
        bin: "amb",
        args: &["a2l", "--xcp", "can:vcan0", "--can-config", "{FILE}"],
        expected: "amb: error: {FILE}: xcp.can_id_master = 0x200 is not above the loop's highest id 0x204 and is a frame of the loop: XCP frames must lose arbitration to every loop frame (allowed 0x205 ..= 0x7ff)",
    },
    Row {
        what: "missing key",
        file: Some(RIG),
        edits: &[Edit::Delete { after: "[amb1]", key: "pole_area_m2" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: missing key `amb1.pole_area_m2`",
    },
    Row {
        what: "TOML syntax error",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[rotor]", key: "mass_kg", line: "mass_kg = = 5.25" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: TOML syntax error at line {LINE}, column 11 (rotor.mass_kg): invalid string; expected `\"`, `'`",
    },
    Row {
        what: "TOML syntax error in a motion file",
        file: Some(MOTION),
        edits: &[Edit::Set { after: "", key: "period_s", line: "period_s = = 10.0" }],
        bin: "amb",
        args: &["motion", "check", "{FILE}", "--platform", PLATFORM],
        expected: "amb: error: {FILE}: TOML syntax error at line {LINE}, column 12: invalid string; expected `\"`, `'`",
    },
    Row {
        what: "nonexistent rig file",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["sim", "--rig", "{DIR}/nope.toml", "--duration", "0.01"],
        expected: "amb: error: {DIR}/nope.toml: cannot read the file: No such file or directory (os error 2)",
    },
    Row {
        what: "nonexistent platform file",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["motion", "check", MOTION, "--platform", "{DIR}/nope.toml"],
        expected: "amb: error: {DIR}/nope.toml: cannot read the file: No such file or directory (os error 2)",
    },
    // ---------------------------------------------------- impossible values
    Row {
        what: "negative mass (amb plant)",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[rotor]", key: "mass_kg", line: "mass_kg = -5.25" }],
        bin: "amb",
        args: &["plant", "--rig", "{FILE}"],
        expected: "amb plant: error: {FILE}: rotor.mass_kg = -5.25 is out of range (allowed 0.01 ..= 10000)",
    },
    Row {
        what: "zero inertia",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[rotor]", key: "transverse_inertia_kg_m2", line: "transverse_inertia_kg_m2 = 0.0" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: rotor.transverse_inertia_kg_m2 = 0 is out of range (allowed 1e-6 ..= 10000)",
    },
    Row {
        what: "negative length of a shaft section",
        file: Some(FE_RIG),
        edits: &[Edit::Set { after: "[[shaft.section]]", key: "length_m", line: "length_m = -0.07" }],
        bin: "amb",
        args: &["modal", "--rig", "{FILE}"],
        expected: "amb: error: {FILE}: shaft.section[0].length_m: is -0.07 m; allowed range 1e-4..=20 m",
    },
    Row {
        what: "negative density of a shaft material",
        file: Some(FE_RIG),
        edits: &[Edit::Set { after: "[shaft.materials.steel]", key: "density_kg_m3", line: "density_kg_m3 = -7850.0" }],
        bin: "amb",
        args: &["modal", "--rig", "{FILE}"],
        expected: "amb: error: {FILE}: shaft.materials.steel.density_kg_m3: is -7850 kg/m^3; allowed range 100..=30000 kg/m^3",
    },
    Row {
        what: "NaN",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[amb1]", key: "coil_inductance_h", line: "coil_inductance_h = nan" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: amb1.coil_inductance_h = NaN is out of range (allowed 1e-6 ..= 10)",
    },
    Row {
        what: "infinity",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[amplifier]", key: "max_current_a", line: "max_current_a = inf" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: amplifier.max_current_a = inf is out of range (allowed 0.01 ..= 1000)",
    },
    Row {
        what: "radial TDB clearance not smaller than the AMB gap (amb hil: the parent refuses)",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[touchdown]", key: "radial_clearance_m", line: "radial_clearance_m = 0.3e-3" }],
        bin: "amb",
        args: &["hil", "--link", "iceoryx2", "--rig", "{FILE}", "--duration", "0.1"],
        expected: "amb: error: {FILE}: touchdown.radial_clearance_m = 0.0003 must be smaller than the smallest radial AMB air gap 0.0003 (amb1.air_gap_m)",
    },
    Row {
        what: "radial TDB clearance vs the gap of an AMB outboard of the TDBs",
        file: Some(RIG),
        edits: &[
            Edit::Set { after: "[touchdown]", key: "tdb1_z_m", line: "tdb1_z_m = 0.04" },
            Edit::Set { after: "[touchdown]", key: "tdb2_z_m", line: "tdb2_z_m = 0.47" },
            Edit::Set { after: "[touchdown]", key: "radial_clearance_m", line: "radial_clearance_m = 0.25e-3" },
        ],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: touchdown.radial_clearance_m = 0.00025 must be smaller than 0.0002433: AMB2 (amb2.z_m) lies 0.05 m outboard of the touchdown bearings, where a rotor tilted within their clearance moves 1.233 times as far, and its air gap is 0.0003 (amb2.air_gap_m)",
    },
    Row {
        what: "axial TDB clearance not smaller than the axial gap (amb jitter)",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[touchdown]", key: "axial_clearance_m", line: "axial_clearance_m = 0.5e-3" }],
        bin: "amb",
        args: &["jitter", "--rig", "{FILE}"],
        expected: "amb: error: {FILE}: touchdown.axial_clearance_m = 0.0005 must be smaller than the axial AMB air gap 0.0004 (axial_amb.air_gap_m)",
    },
    Row {
        what: "sensor range does not cover the TDB clearance",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[interface]", key: "sensor_resolution_m_per_count", line: "sensor_resolution_m_per_count = 1e-9" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: interface.sensor_resolution_m_per_count = 1e-9 must be at least 6.11e-9: the sensors' full scale, 32767 counts x the resolution = 3.2767e-5 m, must cover the axial touchdown clearance, 0.0002 m (touchdown.axial_clearance_m), or the controller cannot see the rotor on its touchdown bearings",
    },
    Row {
        what: "current command range below the amplifier's limit (amb modal, FE rig)",
        file: Some(FE_RIG),
        edits: &[Edit::Set { after: "[interface]", key: "current_resolution_a_per_count", line: "current_resolution_a_per_count = 1e-5" }],
        bin: "amb",
        args: &["modal", "--rig", "{FILE}"],
        expected: "amb: error: {FILE}: interface.current_resolution_a_per_count = 1e-5 must be at least 4.58e-5: the current command's full scale, 65535 counts x the resolution = 0.65535 A, must reach the amplifier's largest current, 3 A (amplifier.max_current_a)",
    },
    Row {
        what: "AMB2 before AMB1",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[amb2]", key: "z_m", line: "z_m = -0.1" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: amb2.z_m: AMB2 must lie beyond AMB1 along +z (AMB1 at 0 m, AMB2 at -0.1 m)",
    },
    // ------------------------------------------------ rate and sub-steps
    Row {
        what: "too few sub-steps for the fastest lag",
        file: Some(RIG),
        edits: &[Edit::Set { after: "[interface]", key: "substeps", line: "substeps = 2" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: interface.substeps = 2 must be at least 4: the rigid plant's RK4 sub-step h = 1 / (interface.exchange_rate_hz x interface.substeps) = 5e-5 s must resolve the fastest lag, 5000 Hz (sensors.cutoff_hz), with 2 pi f h <= 1 (it is 1.57)",
    },
    Row {
        what: "--rate too low for the rig's sub-steps",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["sim", "--rate", "100", "--duration", "0.01"],
        expected: "amb: error: configs/rigs/zhang2023-rigid.toml: interface.substeps = 10 must be at least 315: the rigid plant's RK4 sub-step h = 1 / (interface.exchange_rate_hz x interface.substeps) = 0.001 s must resolve the fastest lag, 5000 Hz (sensors.cutoff_hz), with 2 pi f h <= 1 (it is 31.42) (with --rate 100)",
    },
    Row {
        what: "motion period shorter than 10 exchange periods",
        file: Some(MOTION),
        edits: &[Edit::Set { after: "", key: "period_s", line: "period_s = 0.0005" }],
        bin: "amb",
        args: &["sim", "--rig", FE_RIG, "--ctrl", "configs/controllers/zhang2023.toml", "--motion", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: component[0] period = 0.0005 s must be at least 0.001 s, 10 exchange periods at 10000 Hz (the rig's interface.exchange_rate_hz or --rate): the plant takes the base state once per period and interpolates it linearly",
    },
    Row {
        what: "motion value out of range",
        file: Some(MOTION),
        edits: &[Edit::Set { after: "", key: "period_s", line: "period_s = -10.0" }],
        bin: "amb",
        args: &["motion", "check", "{FILE}", "--platform", PLATFORM],
        expected: "amb: error: {FILE}: component[0].period_s: value -10 is outside the allowed range (0, 1000000] s",
    },
    Row {
        what: "base motion on a rigid rig",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["sim", "--motion", MOTION, "--duration", "0.01"],
        expected: "amb: error: --motion configs/motion/ship-roll-22.5deg-10s.toml: base motion needs a finite-element rotor ([shaft] in the rig file); configs/rigs/zhang2023-rigid.toml has a rigid [rotor]",
    },
    // ------------------------------------------------ command-line values
    Row {
        what: "--duration out of range (amb hil)",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["hil", "--link", "iceoryx2", "--duration", "0"],
        expected: "amb: error: --duration 0 is out of range (allowed > 0 ..= 86400 s)",
    },
    Row {
        what: "--duration out of range (amb sim)",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["sim", "--duration=-1"],
        expected: "amb: error: --duration -1 is out of range (allowed > 0 ..= 86400 s)",
    },
    Row {
        what: "--rate out of range (amb-plant)",
        file: None,
        edits: &[],
        bin: "amb-plant",
        args: &["--rate", "5"],
        expected: "amb-plant: error: --rate 5 is out of range (allowed 10 ..= 1000000 Hz)",
    },
    Row {
        what: "--rate out of range (amb can-load)",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["can-load", "--rate", "2e6"],
        expected: "amb: error: --rate 2000000 is out of range (allowed 10 ..= 1000000 Hz)",
    },
    // ------------------------------------------------ controller vs rig
    Row {
        what: "controller coil current above the amplifier's (amb ctrl)",
        file: Some(CTRL),
        edits: &[Edit::Set { after: "[radial]", key: "max_coil_current_a", line: "max_coil_current_a = 4.0" }],
        bin: "amb",
        args: &["ctrl", "--ctrl", "{FILE}"],
        expected: "amb ctrl: error: {FILE}: radial.max_coil_current_a = 4 is out of range (allowed 1e-6 ..= 3: the rig's amplifier.max_current_a)",
    },
    Row {
        what: "trip limit inside the TDB clearance",
        file: Some(CTRL),
        edits: &[Edit::Set { after: "[radial]", key: "trip_displacement_m", line: "trip_displacement_m = 0.1e-3" }],
        bin: "amb",
        args: &["sim", "--ctrl", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: radial.trip_displacement_m = 0.0001 must be larger than 0.000125, the rotor's reach at the sensor inside its touchdown bearings (touchdown.radial_clearance_m of the rig \"zhang2023-rigid\"): the rotor resting on them would trip the controller",
    },
    Row {
        what: "trip limit beyond the sensors' full scale (amb hil)",
        file: Some(CTRL),
        edits: &[Edit::Set { after: "[axial]", key: "trip_displacement_m", line: "trip_displacement_m = 0.01" }],
        bin: "amb",
        args: &["hil", "--link", "iceoryx2", "--ctrl", "{FILE}", "--duration", "0.1"],
        expected: "amb: error: {FILE}: axial.trip_displacement_m = 0.01 must be smaller than the sensors' full scale 0.0032767 (32767 counts x interface.sensor_resolution_m_per_count of the rig \"zhang2023-rigid\"): a reading saturates there, so the trip could never fire",
    },
    Row {
        what: "setpoint outside the TDB clearance",
        file: Some(CTRL),
        edits: &[Edit::Add { after: "# [axis.x1]", line: "[axis.x1]\nsetpoint_m = 0.15e-3" }],
        bin: "amb",
        args: &["sim", "--ctrl", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: axis.x1.setpoint_m = 0.00015 puts the rotor outside its touchdown clearance: through the setpoints at both sensor planes it would sit at 0.0001575 m at TDB1; allowed strictly within +-0.000125 m there (touchdown.radial_clearance_m of the rig \"zhang2023-rigid\")",
    },
    Row {
        what: "landing target beyond the TDB clearance",
        file: Some(CTRL),
        edits: &[Edit::Set { after: "[levitation]", key: "landing_target_x_m", line: "landing_target_x_m = -0.2e-3" }],
        bin: "amb",
        args: &["sim", "--ctrl", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: levitation.landing_target_x_m = -0.0002 is out of range (allowed -0.000125 ..= 0.000125: within touchdown.radial_clearance_m of the rig \"zhang2023-rigid\")",
    },
    Row {
        what: "start mode not one of the allowed values",
        file: Some(CTRL),
        edits: &[Edit::Set { after: "", key: "start", line: "start = \"fly\"" }],
        bin: "amb",
        args: &["sim", "--ctrl", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: start: \"fly\" is not a start mode (allowed: \"run\", \"idle\", \"levitate\")",
    },
    // ------------------------------------------------ board profiles
    Row {
        what: "board profile: loop rate over the bus-load limit",
        file: Some(BOARD),
        edits: &[Edit::Set { after: "[timing]", key: "loop_rate_hz", line: "loop_rate_hz = 10000.0" }],
        bin: "amb-plant",
        args: &["--link", "can", "--board", "{FILE}", "--ctrl", "configs/boards/controllers/zhang2023-rigid-1khz.toml", "--duration", "0.1"],
        expected: "amb-plant: error: {FILE}: timing.loop_rate_hz = 10000 is out of range (allowed 10 ..= 1015 Hz: the worst-case bus load there is 812.7 %, over bus.max_bus_load_percent = 85: 6 frames per period and the status frames, 812.7 us on the wire per period)",
    },
    Row {
        what: "board profile: byte order not little or big",
        file: Some(BOARD),
        edits: &[Edit::Set { after: "[encoding]", key: "byte_order", line: "byte_order = \"middle\"" }],
        bin: "amb",
        args: &["board", "check", "--board", "{FILE}", "--iface", "vcan0"],
        expected: "amb board: error: {FILE}: encoding.byte_order = \"middle\" is not a byte order (allowed: \"little\", \"big\")",
    },
    Row {
        what: "board profile: sensor and command ids overlap",
        file: Some(BOARD),
        edits: &[Edit::Set { after: "[ids]", key: "command_base_id", line: "command_base_id = 0x101" }],
        bin: "amb-ctrl",
        args: &["--link", "can", "--board", "{FILE}"],
        expected: "amb-ctrl: error: {FILE}: [ids]: CAN layout: sensor ids 0x100+2 and command ids 0x101+4 (each with a status frame after them) overlap; move sensor_base_id or command_base_id apart",
    },
    Row {
        what: "board profile: heartbeat id not after the command frames",
        file: Some(BOARD),
        edits: &[Edit::Set { after: "[ids]", key: "controller_heartbeat_id", line: "controller_heartbeat_id = 0x205" }],
        bin: "amb",
        args: &["board", "sensors", "--board", "{FILE}", "--iface", "vcan0"],
        expected: "amb board: error: {FILE}: ids.controller_heartbeat_id = 0x205 must be 0x204 (allowed: the id after the command frames, command_base_id + 4)",
    },
    Row {
        what: "board profile: current limit past the u16 counts",
        file: Some(BOARD),
        edits: &[Edit::Set { after: "[limits]", key: "max_coil_current_a", line: "max_coil_current_a = 70.0" }],
        bin: "amb",
        args: &["hil", "--link", "can", "--board", "{FILE}", "--ctrl", "configs/boards/controllers/zhang2023-rigid-1khz.toml"],
        expected: "amb: error: {FILE}: limits.max_coil_current_a = 70 is out of range (allowed 0.01 ..= 65.535 A: at most 65535 counts of encoding.current_a_per_count)",
    },
    Row {
        what: "--board with --rate",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["hil", "--link", "can", "--board", "amb-ref-classic", "--rate", "500"],
        expected: "amb: error: --board amb-ref-classic sets the loop rate and the bus kind: drop --rate / --can-fd (or edit the profile's timing.loop_rate_hz / bus.kind)",
    },
    // ------------------------------------------------ other files, commands
    Row {
        what: "CAN id out of range (amb hil over CAN: the parent refuses)",
        file: Some(CAN),
        edits: &[Edit::Set { after: "[classic]", key: "sensor_base_id", line: "sensor_base_id = 0x900" }],
        bin: "amb",
        args: &["hil", "--link", "can", "--iface", "amb-test-none", "--can-config", "{FILE}", "--duration", "0.1"],
        expected: "amb: error: {FILE}: classic.sensor_base_id = 0x900 is out of range (allowed 0x0 ..= 0x7ff with extended_ids = false)",
    },
    Row {
        what: "platform value out of range",
        file: Some(PLATFORM),
        edits: &[Edit::Set { after: "", key: "leg_min_m", line: "leg_min_m = -0.5" }],
        bin: "amb",
        args: &["motion", "check", MOTION, "--platform", "{FILE}"],
        expected: "amb: error: {FILE}: leg_min_m: value -0.5 is outside the allowed range (0, 100)",
    },
    Row {
        what: "a rig the analysis cannot use (amb modal on a rigid rig)",
        file: None,
        edits: &[],
        bin: "amb",
        args: &["modal", "--rig", RIG],
        expected: "amb: error: configs/rigs/zhang2023-rigid.toml: this rig has a rigid rotor ([rotor]); modal analysis needs a finite-element rotor ([shaft])",
    },
    Row {
        what: "TDB clearance not smaller than the AMB gap (amb lyapunov --system rig)",
        file: Some("configs/rigs/seed001.toml"),
        edits: &[Edit::Set { after: "[touchdown]", key: "radial_clearance_m", line: "radial_clearance_m = 0.6e-3" }],
        bin: "amb",
        args: &["lyapunov", "--system", "rig", "--rig", "{FILE}", "--ctrl", "configs/controllers/seed001.toml"],
        expected: "amb lyapunov: error: {FILE}: touchdown.radial_clearance_m = 0.0006 must be smaller than the smallest radial AMB air gap 0.0005 (amb1.air_gap_m)",
    },
    // ------------------------------------------------ the spin's drive
    Row {
        what: "a drive kind that does not exist",
        file: Some(RIG),
        edits: &[Edit::Add { after: "name = ", line: "[drive]\nkind = \"foo\"" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: drive.kind: \"foo\" is not a drive (allowed: \"prescribed\", \"off\", \"torque\", \"speed\")",
    },
    Row {
        what: "a speed drive with a negative gain",
        file: Some(RIG),
        edits: &[Edit::Add {
            after: "name = ",
            line: "[drive]\nkind = \"speed\"\nspeed_rpm = 3000\nkp_n_m_s_per_rad = -1\nki_n_m_per_rad = 1\ntorque_limit_n_m = 1",
        }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--duration", "0.01"],
        expected: "amb: error: {FILE}: drive.kp_n_m_s_per_rad = -1 is out of range (allowed 0 ..= 1000000)",
    },
    Row {
        what: "a race that holds no heat",
        file: Some(FE_RIG),
        edits: &[Edit::Add { after: "[touchdown]", line: "race_heat_capacity_j_per_k = 0" }],
        bin: "amb",
        args: &["sim", "--rig", "{FILE}", "--ctrl", "configs/controllers/zhang2023.toml", "--duration", "0.01"],
        expected: "amb: error: {FILE}: touchdown.race_heat_capacity_j_per_k = 0 is out of range (allowed 0.1 ..= 1000000)",
    },
];

/// The text with the edits applied and the 1-based line of the first.
fn apply(text: &str, edits: &[Edit], what: &str) -> (String, usize) {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut first = None;
    let start_of = |lines: &[String], after: &str| -> usize {
        if after.is_empty() {
            0
        } else {
            lines
                .iter()
                .position(|l| l.trim_start().starts_with(after))
                .unwrap_or_else(|| panic!("{what}: no line starting with {after:?}"))
        }
    };
    let key_line = |lines: &[String], after: &str, key: &str| -> usize {
        let s = start_of(lines, after);
        (s..lines.len())
            .find(|&i| {
                let t = lines[i].trim_start();
                t.strip_prefix(key)
                    .is_some_and(|r| r.trim_start().starts_with('='))
            })
            .unwrap_or_else(|| panic!("{what}: no `{key} =` line after {after:?}"))
    };
    for e in edits {
        let at = match *e {
            Edit::Set { after, key, line } => {
                let i = key_line(&lines, after, key);
                lines[i] = line.to_string();
                i
            }
            Edit::Add { after, line } => {
                let i = start_of(&lines, after) + 1;
                for (k, l) in line.lines().enumerate() {
                    lines.insert(i + k, l.to_string());
                }
                i
            }
            Edit::Delete { after, key } => {
                let i = key_line(&lines, after, key);
                lines.remove(i);
                i
            }
            Edit::Rename { from, to } => {
                let i = lines
                    .iter()
                    .position(|l| l.trim() == from)
                    .unwrap_or_else(|| panic!("{what}: no line {from:?}"));
                lines[i] = to.to_string();
                i
            }
        };
        first.get_or_insert(at + 1);
    }
    (lines.join("\n") + "\n", first.unwrap_or(0))
}

fn describe(e: &Edit) -> String {
    match *e {
        Edit::Set {
            after: "",
            key,
            line,
        } => format!("`{key} = ...` → `{line}`"),
        Edit::Set { after, key, line } => format!("`{after}` `{key} = ...` → `{line}`"),
        Edit::Add { after, line } => {
            format!("add `{}` after `{after}`", line.replace('\n', "` / `"))
        }
        Edit::Delete { after, key } => format!("delete `{after}` `{key} = ...`"),
        Edit::Rename { from, to } => format!("`{from}` → `{to}`"),
    }
}

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-bad-configs-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn every_bad_config_is_refused_with_exit_code_2_and_its_exact_message() {
    assert!(ROWS.len() >= 20);
    let dir = scratch();
    let mut failures = Vec::new();
    let mut table =
        String::from("| file | edit | command | exact message (stderr) |\n|---|---|---|---|\n");
    for (n, row) in ROWS.iter().enumerate() {
        let rdir = dir.join(format!("row{n:02}"));
        std::fs::create_dir_all(&rdir).unwrap();
        let (file, line) = match row.file {
            Some(shipped) => {
                let text = std::fs::read_to_string(root().join(shipped)).unwrap();
                let (edited, line) = apply(&text, row.edits, row.what);
                let f = rdir.join(Path::new(shipped).file_name().unwrap());
                std::fs::write(&f, edited).unwrap();
                (f, line)
            }
            None => (rdir.join("unused.toml"), 0),
        };
        let sub = |s: &str| {
            s.replace("{FILE}", &file.display().to_string())
                .replace("{DIR}", &rdir.display().to_string())
                .replace("{LINE}", &line.to_string())
        };
        let args: Vec<String> = row.args.iter().map(|a| sub(a)).collect();
        let out = Command::new(bin_dir().join(row.bin))
            .args(&args)
            .current_dir(root())
            .env_remove("RUST_BACKTRACE")
            .output()
            .expect("spawn");
        let err = String::from_utf8_lossy(&out.stderr);
        let expected = format!("{}\n", sub(row.expected));
        let clean = !["panicked", "backtrace", "RUST_BACKTRACE"]
            .iter()
            .any(|w| err.contains(w));
        if out.status.code() != Some(2) || err != expected || !clean || !out.stdout.is_empty() {
            failures.push(format!(
                "row {n} ({}): {} {}\n  exit {:?}\n  expected: {expected}  got:      {err}  stdout: {}",
                row.what,
                row.bin,
                args.join(" "),
                out.status.code(),
                String::from_utf8_lossy(&out.stdout)
            ));
        }
        let shown = |s: &str| {
            s.replace(&rdir.display().to_string(), "/tmp/x")
                .replace('|', "\\|")
        };
        table += &format!(
            "| {} | {} | `` {} {} `` | `` {} `` |\n",
            row.file.unwrap_or("—"),
            if row.edits.is_empty() {
                "—".to_string()
            } else {
                row.edits
                    .iter()
                    .map(describe)
                    .collect::<Vec<_>>()
                    .join("; ")
                    .replace('|', "\\|")
            },
            row.bin,
            shown(&args.join(" ")),
            shown(&sub(row.expected))
        );
    }
    if std::env::var_os("AMB_BAD_CONFIGS_TABLE").is_some() {
        println!("{table}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        failures.is_empty(),
        "{} of {} rows failed:\n{}",
        failures.len(),
        ROWS.len(),
        failures.join("\n")
    );
}
