//! The controller file's start mode (`start`, the older `start_enabled`)
//! and its `[levitation]` table.
use amb_config::{parse_controller, parse_rig, ConfigError};
use amb_control::{ControllerParams, LevitationParams, StartMode};
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn rig() -> amb_plant::RigParams {
    let t = std::fs::read_to_string(configs().join("rigs/zhang2023-rigid.toml")).unwrap();
    parse_rig(&t, "rig.toml").unwrap()
}

fn ctrl_text() -> String {
    std::fs::read_to_string(configs().join("controllers/zhang2023-rigid.toml")).unwrap()
}

/// The seed controller file with its `start` line replaced by `start_lines`
/// and its `[levitation]` table by `levitation` (a whole table or "").
fn with(start_lines: &str, levitation: &str) -> String {
    let t = ctrl_text();
    assert!(t.contains("start = \"run\"\n"));
    let t = t.replace("start = \"run\"\n", &format!("{start_lines}\n"));
    let at = t
        .find("\n[levitation]")
        .expect("the file has a [levitation] table");
    format!("{}\n{levitation}\n", &t[..at])
}

fn ok(text: &str) -> ControllerParams {
    parse_controller(text, "c.toml", &rig()).unwrap_or_else(|e| panic!("{e}"))
}

fn err(text: &str) -> ConfigError {
    parse_controller(text, "c.toml", &rig()).unwrap_err()
}

/// The error of `with(start_lines, levitation)`, asserted to name `key`.
fn err_at(start_lines: &str, levitation: &str, key: &str) -> ConfigError {
    let e = err(&with(start_lines, levitation));
    assert_eq!(e.key, key);
    e
}

#[test]
fn start_takes_the_new_key_and_the_old_one() {
    for (line, mode) in [
        ("start = \"run\"", StartMode::Run),
        ("start = \"idle\"", StartMode::Idle),
        ("start = \"levitate\"", StartMode::Levitate),
        ("start_enabled = true", StartMode::Run),
        ("start_enabled = false", StartMode::Idle),
        ("", StartMode::Run),
    ] {
        assert_eq!(ok(&with(line, "")).start, mode, "{line}");
    }
}

#[test]
fn start_and_start_enabled_together_is_an_error_naming_both() {
    let e = err_at("start = \"idle\"\nstart_enabled = false", "", "start");
    assert_eq!(e.file, "c.toml");
    assert!(
        e.message.contains("`start`") && e.message.contains("`start_enabled`"),
        "{}",
        e.message
    );
}

#[test]
fn unknown_start_mode_names_the_allowed_ones() {
    let e = err_at("start = \"float\"", "", "start");
    assert_eq!(
        e.to_string(),
        "c.toml: start: \"float\" is not a start mode (allowed: \"run\", \"idle\", \"levitate\")"
    );
}

#[test]
fn absent_levitation_table_takes_the_defaults_and_the_rig_clearance() {
    let c = ok(&with("start = \"run\"", ""));
    let clearance = rig().touchdown.radial_clearance_m;
    assert_eq!(
        c.levitation,
        LevitationParams {
            landing_target_m: [-clearance, 0.0, -clearance, 0.0, 0.0],
            ..LevitationParams::DEFAULT
        }
    );
    // Which is what the shipped file writes out.
    assert_eq!(ok(&ctrl_text()).levitation, c.levitation);
    // Single keys: the others keep their defaults.
    let c = ok(&with(
        "",
        "[levitation]\nsettle_s = 0.5\nlanding_target_y_m = 1e-6",
    ));
    assert_eq!(c.levitation.settle_s, 0.5);
    assert_eq!(
        c.levitation.ramp_jerk_m_s3,
        LevitationParams::DEFAULT.ramp_jerk_m_s3
    );
    assert_eq!(
        c.levitation.landing_target_m,
        [-clearance, 1e-6, -clearance, 1e-6, 0.0]
    );
}

#[test]
fn levitation_keys_map_to_the_parameters() {
    let c = ok(&with(
        "start = \"levitate\"",
        "[levitation]\nramp_velocity_m_s = 1e-3\nramp_accel_m_s2 = 0.02\nramp_jerk_m_s3 = 1.5\n\
         settle_s = 0.25\nlanding_target_x_m = -0.1e-3\nlanding_target_y_m = 2e-6\nlanding_target_z_m = -3e-6\n\
         relevitate_after_amp_off_s = 0.02",
    ));
    assert_eq!(
        c.levitation,
        LevitationParams {
            ramp_velocity_m_s: 1e-3,
            ramp_accel_m_s2: 0.02,
            ramp_jerk_m_s3: 1.5,
            settle_s: 0.25,
            landing_target_m: [-0.1e-3, 2e-6, -0.1e-3, 2e-6, -3e-6],
            relevitate_after_amp_off_s: 0.02,
        }
    );
    amb_control::Controller::new(&c).unwrap();
}

#[test]
fn bad_levitation_values_name_file_key_value_and_range() {
    let e = err_at(
        "",
        "[levitation]\nramp_jerk_m_s3 = 0.0",
        "levitation.ramp_jerk_m_s3",
    );
    assert_eq!(
        e.to_string(),
        "c.toml: levitation.ramp_jerk_m_s3 = 0 is out of range (allowed 1e-6 ..= 1000000)"
    );
    let e = err(&with("", "[levitation]\nsettle_s = -1.0"));
    assert_eq!(
        e.to_string(),
        "c.toml: levitation.settle_s = -1 is out of range (allowed 0 ..= 60)"
    );
    // The landing targets are bounded by the touchdown clearances of their
    // axes (radial 0.125 mm, axial 0.2 mm): the rotor cannot go further.
    let e = err(&with("", "[levitation]\nlanding_target_x_m = -0.25e-3"));
    assert_eq!(
        e.to_string(),
        "c.toml: levitation.landing_target_x_m = -0.00025 is out of range (allowed -0.000125 ..= 0.000125: within touchdown.radial_clearance_m of the rig \"zhang2023-rigid\")"
    );
    err_at(
        "",
        "[levitation]\nlanding_target_y_m = 0.3e-3",
        "levitation.landing_target_y_m",
    );
    let e = err_at(
        "",
        "[levitation]\nlanding_target_z_m = 0.21e-3",
        "levitation.landing_target_z_m",
    );
    assert!(
        e.message.contains("allowed -0.0002 ..= 0.0002"),
        "{}",
        e.message
    );
    // A trip limit inside the clearance (where the defaulted landing
    // target, on the TDBs, would not fit either) is refused first.
    let t = with("", "").replace(
        "trip_displacement_m = 0.2e-3",
        "trip_displacement_m = 0.1e-3",
    );
    let e = err(&t);
    assert_eq!(e.key, "radial.trip_displacement_m");
    assert!(e.message.contains("radial_clearance_m"), "{}", e.message);
}

#[test]
fn unknown_levitation_key_is_rejected_naming_it() {
    let e = err_at(
        "",
        "[levitation]\nramp_velocity_mm_s = 2.0",
        "levitation.ramp_velocity_mm_s",
    );
    assert!(e.message.contains("unknown key"), "{}", e.message);
}
