//! The physical-consistency checks of rig and controller files, one table:
//! each row sets keys of a shipped file and expects the exact error
//! (`file: key = value ... allowed ...`). The command-line side (exit code
//! 2, one stderr line) is `tests/tests/bad_configs.rs`.
use amb_config::{parse_controller, parse_rig};

use amb_testkit::shipped_config as shipped;

/// Replace the first `key = ...` line after the line starting with `after`
/// (`""`: the top) with `key = value`.
fn set(text: &str, after: &str, key: &str, value: &str) -> String {
    let start = text.find(after).expect("section") + after.len();
    let rel = text[start..]
        .find(&format!("\n{key} ="))
        .unwrap_or_else(|| panic!("no {key} after {after}"))
        + 1;
    let at = start + rel;
    let end = at + text[at..].find('\n').unwrap();
    format!("{}{key} = {value}{}", &text[..at], &text[end..])
}

/// (table, key, value) edits, the expected message.
type Row = (
    &'static [(&'static str, &'static str, &'static str)],
    &'static str,
);

const RIG_ROWS: &[Row] = &[
    (
        &[("[rotor]", "mass_kg", "-5.25")],
        "x.toml: rotor.mass_kg = -5.25 is out of range (allowed 0.01 ..= 10000)",
    ),
    (
        &[("[rotor]", "length_m", "0.0")],
        "x.toml: rotor.length_m = 0 is out of range (allowed 0.01 ..= 20)",
    ),
    (
        &[("[rotor]", "polar_inertia_kg_m2", "-1e-4")],
        "x.toml: rotor.polar_inertia_kg_m2 = -0.0001 is out of range (allowed 0 ..= 10000)",
    ),
    (
        &[("[amb1]", "air_gap_m", "nan")],
        "x.toml: amb1.air_gap_m = NaN is out of range (allowed 1e-5 ..= 0.01)",
    ),
    (
        &[("[amb2]", "pole_area_m2", "-inf")],
        "x.toml: amb2.pole_area_m2 = -inf is out of range (allowed 1e-7 ..= 0.1)",
    ),
    (
        &[("[touchdown]", "radial_clearance_m", "0.3e-3")],
        "x.toml: touchdown.radial_clearance_m = 0.0003 must be smaller than the smallest radial AMB air gap 0.0003 (amb1.air_gap_m)",
    ),
    (
        &[("[amb2]", "air_gap_m", "0.1e-3")],
        "x.toml: touchdown.radial_clearance_m = 0.000125 must be smaller than the smallest radial AMB air gap 0.0001 (amb2.air_gap_m)",
    ),
    (
        &[
            ("[touchdown]", "tdb1_z_m", "0.04"),
            ("[touchdown]", "tdb2_z_m", "0.47"),
            ("[touchdown]", "radial_clearance_m", "0.25e-3"),
        ],
        "x.toml: touchdown.radial_clearance_m = 0.00025 must be smaller than 0.0002433: AMB2 (amb2.z_m) lies 0.05 m outboard of the touchdown bearings, where a rotor tilted within their clearance moves 1.233 times as far, and its air gap is 0.0003 (amb2.air_gap_m)",
    ),
    (
        &[("[touchdown]", "tdb2_z_m", "-0.1")],
        "x.toml: touchdown.tdb2_z_m: TDB2 must lie beyond TDB1 along +z (TDB1 at -0.07 m, TDB2 at -0.1 m)",
    ),
    (
        &[("[touchdown]", "axial_clearance_m", "0.4e-3")],
        "x.toml: touchdown.axial_clearance_m = 0.0004 must be smaller than the axial AMB air gap 0.0004 (axial_amb.air_gap_m)",
    ),
    (
        &[("[interface]", "sensor_resolution_m_per_count", "5e-9")],
        "x.toml: interface.sensor_resolution_m_per_count = 5e-9 must be at least 6.11e-9: the sensors' full scale, 32767 counts x the resolution = 0.000163835 m, must cover the axial touchdown clearance, 0.0002 m (touchdown.axial_clearance_m), or the controller cannot see the rotor on its touchdown bearings",
    ),
    (
        &[
            ("[interface]", "sensor_resolution_m_per_count", "4e-9"),
            ("[touchdown]", "axial_clearance_m", "0.1e-3"),
            ("[sensors]", "plane2_z_m", "0.62"),
        ],
        "x.toml: interface.sensor_resolution_m_per_count = 4e-9 must be at least 4.17e-9: the sensors' full scale, 32767 counts x the resolution = 0.000131068 m, must cover the rotor's reach at sensor plane 2 (sensors.plane2_z_m), outboard of the touchdown bearings: 1.091 times the radial touchdown clearance, 0.0001364 m (touchdown.radial_clearance_m), or the controller cannot see the rotor on its touchdown bearings",
    ),
    (
        &[("[interface]", "current_resolution_a_per_count", "1e-5")],
        "x.toml: interface.current_resolution_a_per_count = 1e-5 must be at least 4.58e-5: the current command's full scale, 65535 counts x the resolution = 0.65535 A, must reach the amplifier's largest current, 3 A (amplifier.max_current_a)",
    ),
    (
        &[("[amplifier]", "cutoff_hz", "20000.0")],
        "x.toml: interface.substeps = 10 must be at least 13: the rigid plant's RK4 sub-step h = 1 / (interface.exchange_rate_hz x interface.substeps) = 1e-5 s must resolve the fastest lag, 20000 Hz (amplifier.cutoff_hz), with 2 pi f h <= 1 (it is 1.26)",
    ),
];

const CTRL_ROWS: &[Row] = &[
    (
        &[("[radial]", "max_coil_current_a", "3.5")],
        "c.toml: radial.max_coil_current_a = 3.5 is out of range (allowed 1e-6 ..= 3: the rig's amplifier.max_current_a)",
    ),
    (
        &[("[radial]", "trip_displacement_m", "0.125e-3")],
        "c.toml: radial.trip_displacement_m = 0.000125 must be larger than 0.000125, the rotor's reach at the sensor inside its touchdown bearings (touchdown.radial_clearance_m of the rig \"zhang2023-rigid\"): the rotor resting on them would trip the controller",
    ),
    (
        &[("[axial]", "trip_displacement_m", "0.15e-3")],
        "c.toml: axial.trip_displacement_m = 0.00015 must be larger than 0.0002, the rotor's reach at the sensor inside its touchdown bearings (touchdown.axial_clearance_m of the rig \"zhang2023-rigid\"): the rotor resting on them would trip the controller",
    ),
    (
        &[("[radial]", "trip_displacement_m", "0.004")],
        "c.toml: radial.trip_displacement_m = 0.004 must be smaller than the sensors' full scale 0.0032767 (32767 counts x interface.sensor_resolution_m_per_count of the rig \"zhang2023-rigid\"): a reading saturates there, so the trip could never fire",
    ),
    (
        &[("[radial]", "trip_displacement_m", "nan")],
        "c.toml: radial.trip_displacement_m = NaN is out of range (allowed 1e-9 ..= 1)",
    ),
    (
        &[("[radial]", "setpoint_m", "-0.13e-3")],
        "c.toml: radial.setpoint_m = -0.00013 puts the rotor outside its touchdown clearance: through the setpoints at both sensor planes it would sit at -0.00013 m at TDB1; allowed strictly within +-0.000125 m there (touchdown.radial_clearance_m of the rig \"zhang2023-rigid\")",
    ),
    (
        &[("[axial]", "setpoint_m", "0.2e-3")],
        "c.toml: axial.setpoint_m = 0.0002 puts the rotor outside its axial touchdown clearance; allowed strictly within +-0.0002 m (touchdown.axial_clearance_m of the rig \"zhang2023-rigid\")",
    ),
    (
        &[("[levitation]", "landing_target_z_m", "0.25e-3")],
        "c.toml: levitation.landing_target_z_m = 0.00025 is out of range (allowed -0.0002 ..= 0.0002: within touchdown.axial_clearance_m of the rig \"zhang2023-rigid\")",
    ),
];

/// The COG, lead-lag and schedule keys, on the shipped COG example.
const COG_ROWS: &[Row] = &[
    (
        &[("", "coordinates", "\"tilt\"")],
        "c.toml: coordinates: \"tilt\" is not a coordinate choice (allowed: \"bearing\", \"cog\")",
    ),
    (
        &[("", "coordinates", "\"bearing\"")],
        "c.toml: cog: [cog] gains are given but coordinates is \"bearing\" (the default); set coordinates = \"cog\" or drop [cog]",
    ),
    (
        &[("[cog.translation]", "kp_a_per_m", "-1.0")],
        "c.toml: cog.translation.kp_a_per_m = -1 is out of range (allowed 0 ..= 1e7)",
    ),
    (
        &[("[cog.tilt]", "ki_a_per_m_s", "2e10")],
        "c.toml: cog.tilt.ki_a_per_m_s = 2e10 is out of range (allowed 0 ..= 1e10)",
    ),
    (
        &[("[cog.translation]", "d_filter_hz", "4000.0")],
        "c.toml: cog.translation.d_filter_hz = 4000 is out of range (allowed 0.001 ..= 3183.09885865)",
    ),
    (
        &[("kind = \"lead_lag\"", "zero_hz", "0.5")],
        "c.toml: radial.filter.zero_hz = 0.5 is out of range (allowed 1 ..= 4999.999995)",
    ),
    (
        &[("kind = \"lead_lag\"", "pole_hz", "6000.0")],
        "c.toml: radial.filter.pole_hz = 6000 is out of range (allowed 1 ..= 4999.999995)",
    ),
    (
        &[("[[radial.filter]]", "kind", "\"notch\"")],
        "c.toml: radial.filter[0].zero_hz: a notch has no zero_hz (its keys: kind, freq_hz, damping, depth)",
    ),
    (
        &[("kind = \"lead_lag\"", "pole_hz", "800.0\ndamping = 0.7")],
        "c.toml: radial.filter[0].damping: a lead_lag has no damping (its keys: kind, zero_hz, pole_hz)",
    ),
    (
        &[("kind = \"lead_lag\"", "pole_hz", "800.0\nfreq_hz = 100.0")],
        "c.toml: radial.filter[0].freq_hz: a lead_lag has no freq_hz (its keys: kind, zero_hz, pole_hz)",
    ),
    (
        &[("[[schedule]]", "speed_rpm", "-1.0")],
        "c.toml: schedule[0].speed_rpm = -1 is out of range (allowed 0 ..= 1000000)",
    ),
    (
        &[("speed_rpm = 3000.0", "speed_rpm", "2000.0")],
        "c.toml: schedule[2].speed_rpm: 2000 must be larger than schedule[1].speed_rpm = 3000 (points by strictly increasing speed)",
    ),
    (
        &[("speed_rpm = 3000.0", "radial", "{ kd_scale = 11.0 }")],
        "c.toml: schedule[1].radial.kd_scale = 11 is out of range (allowed 0 ..= 10)",
    ),
    (
        &[("speed_rpm = 3000.0", "radial", "{ kp_scale = -0.5 }")],
        "c.toml: schedule[1].radial.kp_scale = -0.5 is out of range (allowed 0 ..= 10)",
    ),
];

#[test]
fn each_bad_cog_lead_lag_or_schedule_value_gets_its_exact_message() {
    let rig = parse_rig(&shipped("rigs/zhang2023-rigid.toml"), "x.toml").unwrap();
    let base = shipped("controllers/zhang2023-rigid-cog.toml");
    parse_controller(&base, "c.toml", &rig).unwrap();
    let mut bad = Vec::new();
    for (edits, expected) in COG_ROWS {
        let e = parse_controller(&edited(&base, edits), "c.toml", &rig).unwrap_err();
        if e.to_string() != *expected || !expected.contains(&e.key) {
            bad.push(format!("{edits:?}\n  got  {}\n  want {expected}", e));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // Structural errors: too many points, coordinates = "cog" without [cog].
    let mut many = base.clone();
    for i in 0..7 {
        many += &format!("\n[[schedule]]\nspeed_rpm = {}\n", 20000 + i);
    }
    let e = parse_controller(&many, "c.toml", &rig).unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.toml: schedule: 10 schedule points given; at most 8"
    );
    let plain = set(
        &shipped("controllers/zhang2023-rigid.toml"),
        "",
        "start",
        "\"run\"\ncoordinates = \"cog\"",
    );
    let e = parse_controller(&plain, "c.toml", &rig).unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.toml: cog: coordinates = \"cog\" needs [cog.translation] and [cog.tilt] gain tables"
    );
}

fn edited(text: &str, edits: &[(&str, &str, &str)]) -> String {
    edits
        .iter()
        .fold(text.to_string(), |t, (after, key, value)| {
            set(&t, after, key, value)
        })
}

#[test]
fn each_bad_rig_value_gets_its_exact_message() {
    let base = shipped("rigs/zhang2023-rigid.toml");
    for (edits, expected) in RIG_ROWS {
        let e = parse_rig(&edited(&base, edits), "x.toml").unwrap_err();
        assert_eq!(e.to_string(), *expected, "{edits:?}");
        assert!(expected.contains(&e.key), "{e:?}");
    }
}

#[test]
fn each_bad_controller_value_gets_its_exact_message() {
    let rig = parse_rig(&shipped("rigs/zhang2023-rigid.toml"), "x.toml").unwrap();
    let base = shipped("controllers/zhang2023-rigid.toml");
    for (edits, expected) in CTRL_ROWS {
        let e = parse_controller(&edited(&base, edits), "c.toml", &rig).unwrap_err();
        assert_eq!(e.to_string(), *expected, "{edits:?}");
        assert!(expected.contains(&e.key), "{e:?}");
    }
}

#[test]
fn the_finite_element_rig_is_exempt_from_the_rk4_substep_rule() {
    // The FE plant integrates the lags exactly: 1 sub-step per period loads.
    let t = set(
        &shipped("rigs/zhang2023.toml"),
        "[interface]",
        "substeps",
        "1",
    );
    parse_rig(&t, "x.toml").unwrap();
}
