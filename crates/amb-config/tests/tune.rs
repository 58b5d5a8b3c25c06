//! Online tuning on the shipped controllers: the table of tunable
//! parameters against each file's own values, the controller file writer
//! (`to_toml`, read back bit for bit) and the tune check (`check_tuned`,
//! the file's errors for a tuned set).
use amb_config::controller::toml_float;
use amb_config::{check_tuned, load_controller, load_rig, parse_controller, to_toml, ConfigError};
use amb_control::tunable::{for_each, CogCoord, Param};
use amb_control::{validate, ControllerParams, Coordinates, Filter};
use amb_plant::RigParams;
use amb_signals::AXIS_NAMES;
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// A shipped controller file with its rig.
struct Shipped {
    file: String,
    text: String,
    toml: toml::Table,
    rig_name: String,
    rig: RigParams,
    params: ControllerParams,
}

/// Every `configs/controllers/*.toml`, loaded for the rig its `rig_name`
/// names.
fn shipped() -> Vec<Shipped> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(configs().join("controllers")).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let toml: toml::Table = text.parse().unwrap();
        let rig_name = toml["rig_name"]
            .as_str()
            .unwrap_or_else(|| panic!("{}: no rig_name", path.display()))
            .to_string();
        let rig = load_rig(&configs().join("rigs").join(format!("{rig_name}.toml")))
            .unwrap_or_else(|e| panic!("{e}"));
        let params = load_controller(&path, &rig).unwrap_or_else(|e| panic!("{e}"));
        out.push(Shipped {
            file: path.file_name().unwrap().to_string_lossy().to_string(),
            text,
            toml,
            rig_name,
            rig,
            params,
        });
    }
    assert!(out.len() >= 4, "{} controller files", out.len());
    assert!(
        out.iter()
            .any(|s| matches!(s.params.coordinates, Coordinates::Cog(_))),
        "a COG controller among them"
    );
    out
}

/// Every float of `p`, by its `{:?}` form (NaN shows as `NaN`).
fn no_nan(p: &ControllerParams) -> bool {
    !format!("{p:?}").contains("NaN")
}

/// `a` and `b` equal bit for bit: no NaN in either, `==`, and the same
/// shortest round-trip form of every float (which tells -0.0 from 0.0).
fn assert_bits_eq(a: &ControllerParams, b: &ControllerParams, what: &str) {
    assert!(no_nan(a) && no_nan(b), "{what}: NaN");
    assert_eq!(a, b, "{what}");
    assert_eq!(format!("{a:?}"), format!("{b:?}"), "{what}");
}

/// The value the controller file gives for a tunable key, read from its
/// TOML by the file's rules (an `[axis.<name>]` key overrides the group's,
/// `setpoint_m` and a notch's `depth` default to 0, a COG `d_filter_hz` to
/// the radial one), independently of the table.
fn file_value(t: &toml::Table, key: &str) -> f64 {
    let f = |v: &toml::Value| v.as_float().unwrap_or_else(|| panic!("{key}: {v:?}"));
    let parts: Vec<&str> = key.split('.').collect();
    match parts[0] {
        "axis" => {
            let (name, field) = (parts[1], parts[2]);
            if let Some(v) = t
                .get("axis")
                .and_then(|a| a.get(name))
                .and_then(|a| a.get(field))
            {
                return f(v);
            }
            let group = if name == "z" { "axial" } else { "radial" };
            match t[group].get(field) {
                Some(v) => f(v),
                None if field == "setpoint_m" => 0.0,
                None => panic!("{key}: not in the file"),
            }
        }
        "cog" => match t["cog"][parts[1]].get(parts[2]) {
            Some(v) => f(v),
            None if parts[2] == "d_filter_hz" => f(&t["radial"]["d_filter_hz"]),
            None => panic!("{key}"),
        },
        group => {
            let (index, field) = parts[1]
                .strip_prefix("filter[")
                .and_then(|r| r.split_once(']'))
                .map(|(i, _)| (i.parse::<usize>().unwrap(), parts[2]))
                .unwrap_or_else(|| panic!("{key}"));
            let flt = &t[group]["filter"][index];
            match flt.get(field) {
                Some(v) => f(v),
                None if field == "depth" => 0.0,
                None => panic!("{key}"),
            }
        }
    }
}

#[test]
fn every_tunable_of_every_shipped_controller_parses_back_reads_the_file_and_has_validates_range() {
    for s in shipped() {
        let p = &s.params;
        let mut n = 0;
        let mut filters = 0;
        for_each(p, |q| {
            n += 1;
            let key = q.to_string();
            let what = format!("{}: {key}", s.file);
            assert_eq!(Param::parse(&key), Ok(q), "{what}");
            if matches!(q, Param::Filter { .. }) {
                filters += 1;
            }
            // The file's value.
            assert_eq!(q.get(p), Some(file_value(&s.toml, &key)), "{what}");
            // The range is validate's, at both ends.
            let (lo, hi) = q.static_range(p).unwrap();
            let with = |v: f64| {
                let mut r = *p;
                q.set(&mut r, v).unwrap();
                validate(&r)
            };
            let span = (hi - lo).max(1.0);
            for v in [
                lo - 0.5 * span,
                hi + 0.5 * span,
                lo.next_down(),
                hi.next_up(),
            ] {
                assert!(with(v).is_err(), "{what} = {v} (allowed {lo} ..= {hi})");
            }
            for v in [lo, hi, lo + (hi - lo) * 0.37] {
                assert!(with(v).is_ok(), "{what} = {v} (allowed {lo} ..= {hi})");
            }
        });
        let cog = if matches!(p.coordinates, Coordinates::Cog(_)) {
            8
        } else {
            0
        };
        let file_filters: usize = ["radial", "axial"]
            .iter()
            .filter_map(|g| s.toml[*g].get("filter").and_then(|f| f.as_array()))
            .flatten()
            .map(|f| match f["kind"].as_str().unwrap() {
                "notch" => 3,
                _ => 2,
            })
            .sum();
        assert_eq!(filters, file_filters, "{}", s.file);
        assert_eq!(n, 30 + file_filters + cog, "{}", s.file);
    }
}

#[test]
fn to_toml_reads_back_bit_for_bit_for_every_shipped_controller() {
    for s in shipped() {
        let text = to_toml(&s.params, &s.rig_name).unwrap();
        assert!(text.starts_with("# Controller parameters written by `amb tune --save`"));
        assert!(text.contains(&format!("for the rig \"{}\"", s.rig_name)));
        assert!(text.contains("complete parameter set"));
        for name in AXIS_NAMES {
            assert!(text.contains(&format!("\n[axis.{name}]\n")), "{}", s.file);
        }
        let back = parse_controller(&text, "saved.toml", &s.rig)
            .unwrap_or_else(|e| panic!("{}: {e}\n{text}", s.file));
        assert_bits_eq(&back, &s.params, &s.file);
        // Written again: the same text.
        assert_eq!(to_toml(&back, &s.rig_name).unwrap(), text);
        // And the original file's own text parses to the same (sanity).
        assert_bits_eq(
            &parse_controller(&s.text, &s.file, &s.rig).unwrap(),
            &back,
            &s.file,
        );
    }
}

#[test]
fn to_toml_reads_back_bit_for_bit_after_every_tunable_is_changed() {
    for s in shipped() {
        let p0 = s.params;
        let mut p1 = p0;
        let mut i = 0.0;
        for_each(&p0, |q| {
            i += 1.0;
            let (lo, hi) = q.static_range(&p0).unwrap();
            let v = q.get(&p0).unwrap();
            // A changed value in range with all 17 digits.
            let up = v * (1.0 + 0.1 * std::f64::consts::SQRT_2 / i);
            let w = if v != 0.0 && (lo..=hi).contains(&up) {
                up
            } else {
                lo + (hi - lo) * (0.5 + 0.01 * std::f64::consts::PI / i)
            };
            assert_ne!(w, v);
            q.set(&mut p1, w).unwrap();
            assert_eq!(q.get(&p1), Some(w));
        });
        let text = to_toml(&p1, &s.rig_name).unwrap();
        let back = parse_controller(&text, "saved.toml", &s.rig)
            .unwrap_or_else(|e| panic!("{}: {e}\n{text}", s.file));
        assert_bits_eq(&back, &p1, &s.file);
        assert_ne!(back, p0);
        // check_tuned agrees: the same set.
        let checked = check_tuned(&p1, &s.rig, &s.rig_name, "tuned").unwrap();
        assert_bits_eq(&checked, &p1, &s.file);
    }
}

#[test]
fn floats_are_written_so_toml_reads_the_same_bits() {
    for v in [
        0.0,
        -0.0,
        1.0,
        -1.0,
        16000.0,
        0.1,
        1e-7,
        -0.125e-3,
        2.6,
        1e7,
        1e10,
        1e16,
        1.2345678901234567e16,
        123456789012345680000.0,
        1.5e300,
        f64::MAX,
        f64::MIN_POSITIVE,
        5e-324,
        std::f64::consts::PI,
        1.0 / 3.0,
        4999.999995,
    ] {
        let s = toml_float(v);
        let t: toml::Table = format!("v = {s}")
            .parse()
            .unwrap_or_else(|e| panic!("{s}: {e}"));
        let back = t["v"]
            .as_float()
            .unwrap_or_else(|| panic!("{s} read as {:?}, not a float", t["v"]));
        assert_eq!(back.to_bits(), v.to_bits(), "{v:?} written as {s}");
    }
    assert_eq!(toml_float(1.0), "1.0");
    assert_eq!(toml_float(f64::NAN), "nan");
    assert_eq!(toml_float(f64::NEG_INFINITY), "-inf");
}

/// The shipped file `name` with its rig.
fn one(name: &str) -> Shipped {
    shipped().into_iter().find(|s| s.file == name).unwrap()
}

fn tuned_err(s: &Shipped, key: &str, v: f64) -> ConfigError {
    let mut p = s.params;
    Param::parse(key).unwrap().set(&mut p, v).unwrap();
    check_tuned(&p, &s.rig, &s.rig_name, "tuned").unwrap_err()
}

#[test]
fn check_tuned_names_key_value_and_range_as_the_file_does() {
    let s = one("zhang2023-rigid.toml");
    let e = tuned_err(&s, "axis.y2.kp_a_per_m", 2e7);
    assert_eq!(
        e.to_string(),
        "tuned: axis.y2.kp_a_per_m = 2e7 is out of range (allowed 0 ..= 1e7)"
    );
    assert_eq!(e.key, "axis.y2.kp_a_per_m");
    assert_eq!(e.value.as_deref(), Some("2e7"));
    assert_eq!(e.allowed.as_deref(), Some("0 ..= 1e7"));
    assert_eq!(e.span, None);
    let e = tuned_err(&s, "axis.x2.bias_current_a", 2.7);
    assert_eq!(
        e.to_string(),
        "tuned: axis.x2.bias_current_a = 2.7 is out of range (allowed 0 ..= 2.6)"
    );
    // The file's own checks against the rig, stricter than validate's
    // trip range: the setpoint inside the touchdown clearance.
    let e = tuned_err(&s, "axis.x1.setpoint_m", 0.15e-3);
    assert_eq!(e.key, "axis.x1.setpoint_m");
    assert!(
        e.message.starts_with(
            "axis.x1.setpoint_m = 0.00015 puts the rotor outside its touchdown clearance"
        ),
        "{e}"
    );
    // The same mistake in a file says the same.
    let text = to_toml(&s.params, &s.rig_name).unwrap().replacen(
        "[axis.y2]\nkp_a_per_m = 16000.0",
        "[axis.y2]\nkp_a_per_m = 2e7",
        1,
    );
    let file = parse_controller(&text, "tuned", &s.rig).unwrap_err();
    let tuned = tuned_err(&s, "axis.y2.kp_a_per_m", 2e7);
    assert_eq!(file.to_string(), tuned.to_string());

    // Filters: named with their slot.
    let s = one("zhang2023.toml");
    let nyquist = "4999.999995";
    let e = tuned_err(&s, "radial.filter[0].freq_hz", 6000.0);
    assert_eq!(
        e.to_string(),
        format!("tuned: radial.filter[0].freq_hz = 6000 is out of range (allowed 1 ..= {nyquist})")
    );
    assert_eq!(e.key, "radial.filter[0].freq_hz");
    let e = tuned_err(&s, "radial.filter[2].damping", 3.0);
    assert_eq!(
        e.to_string(),
        "tuned: radial.filter[2].damping = 3 is out of range (allowed 0.01 ..= 2)"
    );
    let s = one("zhang2023-rigid-cog.toml");
    let e = tuned_err(&s, "radial.filter[0].pole_hz", 0.5);
    assert_eq!(
        e.to_string(),
        format!("tuned: radial.filter[0].pole_hz = 0.5 is out of range (allowed 1 ..= {nyquist})")
    );
    let e = tuned_err(&s, "cog.tilt.d_filter_hz", 4000.0);
    assert_eq!(
        e.to_string(),
        "tuned: cog.tilt.d_filter_hz = 4000 is out of range (allowed 0.001 ..= 3183.09885865)"
    );
    // In range: Ok, the set itself.
    let mut p = s.params;
    Param::Cog {
        coord: CogCoord::Tilt,
        field: amb_control::tunable::GainField::Kp,
    }
    .set(&mut p, 15_000.0)
    .unwrap();
    assert_bits_eq(
        &check_tuned(&p, &s.rig, &s.rig_name, "tuned").unwrap(),
        &p,
        "cog",
    );
}

#[test]
fn check_tuned_refuses_what_the_rig_or_the_file_cannot_hold() {
    let s = one("zhang2023-rigid.toml");
    // Another rig's name.
    let e = check_tuned(&s.params, &s.rig, "zhang2023", "tuned").unwrap_err();
    assert_eq!(e.key, "rig_name");
    // Another period than the rig's.
    let mut p = s.params;
    p.period_s = 2e-4;
    let e = check_tuned(&p, &s.rig, &s.rig_name, "tuned").unwrap_err();
    assert_eq!(e.key, "period_s");
    assert!(e.message.contains("not tunable"), "{e}");
    // Radial axes with different filters: a file cannot say so.
    let mut p = s.params;
    p.axes[1].filters[0] = Filter::Notch {
        freq_hz: 500.0,
        damping: 0.1,
        depth: 0.0,
    };
    let e = to_toml(&p, &s.rig_name).unwrap_err();
    assert_eq!(e.key, "radial.filter");
    assert!(
        e.message.contains("axis y1 differ from those of axis x1"),
        "{e}"
    );
    let e = check_tuned(&p, &s.rig, &s.rig_name, "tuned").unwrap_err();
    assert_eq!(
        (e.file.as_str(), e.key.as_str()),
        ("tuned", "radial.filter")
    );
    // A gap before a filter.
    let mut p = s.params;
    p.axes[4].filters[1] = Filter::LowPass2 {
        freq_hz: 2000.0,
        damping: 0.7,
    };
    assert_eq!(to_toml(&p, &s.rig_name).unwrap_err().key, "axial.filter[0]");
    // x1 and x2 landing at different heights.
    let mut p = s.params;
    p.levitation.landing_target_m[2] = -0.1e-3;
    assert_eq!(
        to_toml(&p, &s.rig_name).unwrap_err().key,
        "levitation.landing_target_x_m"
    );
}
