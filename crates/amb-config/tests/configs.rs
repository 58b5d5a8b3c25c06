//! Loading the shipped configs and the error messages of bad ones.
use amb_config::{load_controller, load_rig, parse_controller, parse_rig, ConfigError};
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn seed_rig_text() -> String {
    std::fs::read_to_string(configs().join("rigs/zhang2023-rigid.toml")).unwrap()
}

fn seed_ctrl_text() -> String {
    std::fs::read_to_string(configs().join("controllers/zhang2023-rigid.toml")).unwrap()
}

/// Replace the first `key = ...` line (after `after`) with `key = value`.
fn set(text: &str, after: &str, key: &str, value: &str) -> String {
    let start = text.find(after).expect("section") + after.len();
    let rel = text[start..].find(&format!("\n{key} =")).expect("key") + 1;
    let at = start + rel;
    let end = at + text[at..].find('\n').unwrap();
    format!("{}{key} = {value}{}", &text[..at], &text[end..])
}

fn rig_err(text: &str) -> ConfigError {
    parse_rig(text, "configs/rigs/x.toml").unwrap_err()
}

/// The error of the seed rig with `key = value` after `after`, asserted to
/// name `expected_key`.
fn seed_rig_err(after: &str, key: &str, value: &str, expected_key: &str) -> ConfigError {
    let e = rig_err(&set(&seed_rig_text(), after, key, value));
    assert_eq!(e.key, expected_key);
    e
}

#[test]
fn every_shipped_config_loads() {
    let mut rigs = 0;
    for e in std::fs::read_dir(configs().join("rigs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let rig = load_rig(&p).unwrap_or_else(|e| panic!("{e}"));
            amb_plant::RigidPlant::new(&rig).unwrap();
            rigs += 1;
        }
    }
    assert!(rigs >= 1);
    // A controller file pairs with the rig file of the same name, or else
    // with the one its `rig_name` names (zhang2023-rigid-cog.toml).
    let mut ctrls = 0;
    for e in std::fs::read_dir(configs().join("controllers")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let mut rig_path = configs().join("rigs").join(p.file_name().unwrap());
            if !rig_path.exists() {
                let text = std::fs::read_to_string(&p).unwrap();
                let name = text
                    .lines()
                    .find_map(|l| l.strip_prefix("rig_name = \""))
                    .and_then(|l| l.split('"').next())
                    .unwrap_or_else(|| panic!("{}: no rig file and no rig_name", p.display()));
                rig_path = configs().join("rigs").join(format!("{name}.toml"));
            }
            let rig = load_rig(&rig_path).unwrap();
            let c = load_controller(&p, &rig).unwrap_or_else(|e| panic!("{e}"));
            amb_control::Controller::new(&c).unwrap();
            ctrls += 1;
        }
    }
    assert!(ctrls >= 1);
}

#[test]
fn shipped_seed_files_equal_the_code_presets() {
    let rig = load_rig(&configs().join("rigs/zhang2023-rigid.toml")).unwrap();
    assert_eq!(rig, amb_plant::seed_rig());
    let c = load_controller(&configs().join("controllers/zhang2023-rigid.toml"), &rig).unwrap();
    assert_eq!(c, amb_control::seed_controller(rig.period_s(), rig.scaling));
    assert_eq!(c.period_s, 1e-4);
}

#[test]
fn bad_value_names_file_key_value_and_range() {
    let e = seed_rig_err("[amb1]", "air_gap_m", "-0.0003", "amb1.air_gap_m");
    assert_eq!(e.file, "configs/rigs/x.toml");
    assert_eq!(
        e.to_string(),
        "configs/rigs/x.toml: amb1.air_gap_m = -0.0003 is out of range (allowed 1e-5 ..= 0.01)"
    );

    let e = seed_rig_err(
        "[interface]",
        "sensor_resolution_m_per_count",
        "0.0",
        "interface.sensor_resolution_m_per_count",
    );
    assert!(
        e.message
            .contains("= 0 is out of range (allowed 1e-12 ..= 0.01)"),
        "{e}"
    );

    // A position off the rotor: the range is the rotor's span.
    let e = seed_rig_err("[sensors]", "plane2_z_m", "0.9", "sensors.plane2_z_m");
    assert!(
        e.message
            .contains("0.9 is out of range (allowed -0.16 ..= 0.68)"),
        "{e}"
    );

    // TDB clearance must stay below the AMB gap.
    let e = seed_rig_err(
        "[touchdown]",
        "radial_clearance_m",
        "0.4e-3",
        "touchdown.radial_clearance_m",
    );
    assert_eq!(
        e.message,
        "touchdown.radial_clearance_m = 0.0004 must be smaller than the smallest radial AMB air gap 0.0003 (amb1.air_gap_m)"
    );

    seed_rig_err(
        "[environment]",
        "gravity_b_m_s2",
        "[-9.81, 0.0, 1e9]",
        "environment.gravity_b_m_s2[2]",
    );
}

#[test]
fn inconsistent_values_name_the_key_and_the_fix() {
    let e = seed_rig_err("[interface]", "substeps", "1", "interface.substeps");
    assert!(
        e.message
            .starts_with("interface.substeps = 1 must be at least 4: "),
        "{e}"
    );
    let e = seed_rig_err("[amb2]", "z_m", "-0.1", "amb2.z_m");
    assert!(e.message.contains("AMB2 must lie beyond AMB1"), "{e}");
}

#[test]
fn unknown_key_is_rejected_naming_it() {
    let t = seed_rig_text().replace("[amb2]\n", "[amb2]\nair_gap_mm = 0.3\n");
    let e = rig_err(&t);
    assert_eq!(e.key, "amb2.air_gap_mm");
    assert!(
        e.to_string().starts_with("configs/rigs/x.toml: line "),
        "{e}"
    );
    assert!(e.message.contains("unknown key `amb2.air_gap_mm`"), "{e}");

    let t = format!("colour = \"red\"\n{}", seed_rig_text());
    let e = rig_err(&t);
    assert_eq!(e.key, "colour");

    let t = format!("{}\n[axis.x3]\nkp_a_per_m = 1.0\n", seed_ctrl_text());
    let e = parse_controller(&t, "c.toml", &amb_plant::seed_rig()).unwrap_err();
    assert_eq!(e.key, "axis.x3");
    assert!(e.to_string().starts_with("c.toml: "), "{e}");

    let t = seed_ctrl_text().replace("[radial]", "[radial]\nkp = 3.0");
    let e = parse_controller(&t, "c.toml", &amb_plant::seed_rig()).unwrap_err();
    assert_eq!(e.key, "radial.kp");
}

#[test]
fn missing_key_and_wrong_type_are_named() {
    let t = seed_rig_text().replace("mass_kg = 5.25", "");
    let e = rig_err(&t);
    assert_eq!(e.key, "rotor.mass_kg", "{e}");
    assert!(e.message.contains("missing key `rotor.mass_kg`"), "{e}");

    let t = set(&seed_rig_text(), "[amb1]", "turns_per_coil", "\"many\"");
    let e = rig_err(&t);
    assert_eq!(e.key, "amb1.turns_per_coil", "{e}");

    let t = set(&seed_rig_text(), "[amb1]", "turns_per_coil", "-5");
    let e = rig_err(&t);
    assert_eq!(e.key, "amb1.turns_per_coil", "{e}");

    let t = seed_rig_text().replace("[touchdown]", "[touchdown_bearings]");
    let e = rig_err(&t);
    assert!(e.key == "touchdown_bearings" || e.key == "touchdown", "{e}");
}

#[test]
fn syntax_error_names_file_and_line() {
    let t = seed_rig_text().replace("mass_kg = 5.25", "mass_kg = = 5.25");
    let e = rig_err(&t);
    assert_eq!(e.file, "configs/rigs/x.toml");
    let line = seed_rig_text()
        .lines()
        .position(|l| l.starts_with("mass_kg"))
        .unwrap()
        + 1;
    assert!(e.message.contains(&format!("line {line}")), "{e}");
}

#[test]
fn missing_file_is_a_clear_error() {
    let e = load_rig(Path::new("configs/rigs/does-not-exist.toml")).unwrap_err();
    assert_eq!(e.file, "configs/rigs/does-not-exist.toml");
    assert!(
        e.to_string()
            .starts_with("configs/rigs/does-not-exist.toml: cannot read the file: "),
        "{e}"
    );
    let e = load_controller(Path::new("nope.toml"), &amb_plant::seed_rig()).unwrap_err();
    assert!(
        e.to_string().contains("nope.toml: cannot read the file"),
        "{e}"
    );
}

#[test]
fn controller_values_are_checked_against_their_key_and_the_rig() {
    let rig = amb_plant::seed_rig();
    let t = set(&seed_ctrl_text(), "[radial]", "kd_a_s_per_m", "-1.0");
    let e = parse_controller(&t, "c.toml", &rig).unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.toml: radial.kd_a_s_per_m = -1 is out of range (allowed 0 ..= 10000)"
    );

    // The D filter must stay below fs / pi for the rig's 10 kHz.
    let t = set(&seed_ctrl_text(), "[axial]", "d_filter_hz", "5000.0");
    let e = parse_controller(&t, "c.toml", &rig).unwrap_err();
    assert_eq!(e.key, "axial.d_filter_hz");
    assert!(
        e.message
            .contains("5000 is out of range (allowed 0.001 ..= 3183.09"),
        "{e}"
    );

    // An override is blamed on its own key.
    let t = format!("{}\n[axis.y2]\nsetpoint_m = 1.0\n", seed_ctrl_text());
    let e = parse_controller(&t, "c.toml", &rig).unwrap_err();
    assert_eq!(e.key, "axis.y2.setpoint_m");
    let t = format!("{}\n[axis.y2]\nsetpoint_m = 2e-6\n", seed_ctrl_text());
    let c = parse_controller(&t, "c.toml", &rig).unwrap();
    assert_eq!(c.axes[3].setpoint_m, 2e-6);
    assert_eq!(c.axes[2].setpoint_m, 0.0);

    // Coil limit above the amplifier's.
    let t = set(&seed_ctrl_text(), "[radial]", "max_coil_current_a", "5.0");
    let e = parse_controller(&t, "c.toml", &rig).unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.toml: radial.max_coil_current_a = 5 is out of range (allowed 1e-6 ..= 3: the rig's amplifier.max_current_a)"
    );

    // The controller file names a different rig.
    let mut other = rig.clone();
    other.name = "other".into();
    let e = parse_controller(&seed_ctrl_text(), "c.toml", &other).unwrap_err();
    assert_eq!(e.key, "rig_name");
}

#[test]
fn optional_keys_take_their_defaults() {
    let t = seed_rig_text()
        .replace("name = \"zhang2023-rigid\"", "")
        .replace(
            "[environment]\ngravity_b_m_s2 = [-9.81, 0.0, 0.0]       # base at rest, x up",
            "",
        );
    let rig = parse_rig(&t, "configs/rigs/my-rig.toml").unwrap();
    assert_eq!(rig.name, "my-rig");
    assert_eq!(rig.gravity_b_m_s2, [-9.81, 0.0, 0.0]);
    let t = seed_ctrl_text()
        .replace("rig_name = \"zhang2023-rigid\"", "")
        .replace("start = \"run\"", "");
    let c = parse_controller(&t, "c.toml", &rig).unwrap();
    assert_eq!(c.start, amb_control::StartMode::Run);
}

#[test]
fn cog_example_maps_to_the_parameters() {
    use amb_control::{Coordinates, Filter};
    let rig = load_rig(&configs().join("rigs/zhang2023-rigid.toml")).unwrap();
    let c = load_controller(
        &configs().join("controllers/zhang2023-rigid-cog.toml"),
        &rig,
    )
    .unwrap();
    let Coordinates::Cog(g) = c.coordinates else {
        panic!("not cog: {:?}", c.coordinates)
    };
    // Geometry from the rig file.
    assert_eq!(g.sensor_z_m, rig.sensors.plane_z_m);
    assert_eq!(
        g.bearing_z_m,
        [rig.radial_amb[0].z_m, rig.radial_amb[1].z_m]
    );
    assert_eq!(g.cog_z_m, rig.rotor.center_of_mass_z_m);
    assert_eq!(g.translation.kp_a_per_m, 16000.0);
    assert_eq!(g.tilt.kd_a_s_per_m, 35.0);
    // d_filter_hz of the tilt defaults to the radial one.
    assert_eq!(g.tilt.d_filter_hz, c.axes[0].d_filter_hz);
    for k in 0..4 {
        assert_eq!(
            c.axes[k].filters[0],
            Filter::LeadLag {
                zero_hz: 400.0,
                pole_hz: 800.0
            }
        );
    }
    assert_eq!(c.axes[4].filters[0], Filter::None);
    assert_eq!(c.schedule.len, 3);
    assert_eq!(c.schedule.points[2].speed_rpm, 12000.0);
    assert_eq!(c.schedule.points[2].radial.kd, 1.2);
    assert_eq!(c.schedule.points[2].axial.kd, 1.0);
    assert_eq!(c.schedule.points[0].radial.kp, 1.0);
}

/// A gravity vector of 4 values was taken as its first 3: now refused,
/// naming the key and how many values it needs.
#[test]
fn a_gravity_vector_of_four_values_is_refused() {
    let t = seed_rig_text().replace(
        "gravity_b_m_s2 = [-9.81, 0.0, 0.0]",
        "gravity_b_m_s2 = [-9.81, 0.0, 0.0, 1.0]",
    );
    assert!(t.contains("1.0]"), "the seed rig's gravity line changed");
    let e = parse_rig(&t, "r.toml").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("gravity_b_m_s2"), "{msg}");
    assert!(
        msg.contains("invalid length 4") && msg.contains("3 values"),
        "{msg}"
    );
}
