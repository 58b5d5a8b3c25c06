//! `ConfigError`'s parts for programs: the kind, the value, the allowed
//! range and the span of the key's line, for each file kind (the messages
//! themselves are `bad_values.rs` and `tests/tests/bad_configs.rs`).
use amb_config::{
    load_motion, parse_controller, parse_motion, parse_platform, parse_rig, ConfigError,
    ConfigErrorKind,
};
use std::path::Path;

use amb_testkit::shipped_config as shipped;

/// `text` with the first `from` replaced by `to`.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from}");
    text.replacen(from, to, 1)
}

/// The text the error's span covers.
fn spanned<'a>(text: &'a str, e: &ConfigError) -> &'a str {
    let span = e.span.as_deref().unwrap_or_else(|| panic!("no span: {e}"));
    &text[span.clone()]
}

/// A value out of range in each file kind: the error's kind, key, value
/// and range, and its span on the edited line.
#[test]
fn out_of_range_values_name_key_value_range_and_line() {
    type Parse = fn(&str) -> Option<ConfigError>;
    let cases: [(&str, &str, &str, Parse, [&str; 3]); 3] = [
        (
            "rigs/zhang2023-rigid.toml",
            "mass_kg = 5.25",
            "mass_kg = -5.25",
            |t| parse_rig(t, "x.toml").err(),
            ["rotor.mass_kg", "-5.25", "0.01 ..= 10000"],
        ),
        (
            "motion/ship-roll-22.5deg-10s.toml",
            "period_s = 10.0",
            "period_s = -10.0",
            |t| parse_motion(t, "m.toml").err(),
            ["component[0].period_s", "-10", "(0, 1000000] s"],
        ),
        (
            "platform/zhang2023-6ups.toml",
            "leg_min_m = 0.535",
            "leg_min_m = -0.5",
            |t| parse_platform(t, "p.toml").err(),
            ["leg_min_m", "-0.5", "(0, 100)"],
        ),
    ];
    for (file, from, to, parse, [key, value, allowed]) in cases {
        let t = edit(&shipped(file), from, to);
        let e = parse(&t).unwrap_or_else(|| panic!("{file}: {to:?} accepted"));
        assert!(spanned(&t, &e).starts_with(to), "{e}");
        assert_eq!(e.kind(), ConfigErrorKind::OutOfRange, "{e}");
        assert_eq!(e.key, key, "{e}");
        assert_eq!(e.value.as_deref(), Some(value), "{e}");
        assert_eq!(e.allowed.as_deref(), Some(allowed), "{e}");
    }
}

#[test]
fn rig_and_controller_errors() {
    let rig_text = shipped("rigs/zhang2023-rigid.toml");
    let t = edit(&rig_text, "mass_kg = 5.25", "mass_kg = \"heavy\"");
    let e = parse_rig(&t, "x.toml").unwrap_err();
    assert_eq!(e.kind(), ConfigErrorKind::WrongType);
    assert_eq!(e.value.as_deref(), Some("\"heavy\""));

    let t = edit(&rig_text, "[rotor]", "[rotors]");
    assert_eq!(
        parse_rig(&t, "x.toml").unwrap_err().kind(),
        ConfigErrorKind::UnknownKey
    );
    let t = edit(&rig_text, "mass_kg = 5.25", "");
    assert_eq!(
        parse_rig(&t, "x.toml").unwrap_err().kind(),
        ConfigErrorKind::MissingKey
    );
    let t = edit(&rig_text, "mass_kg = 5.25", "mass_kg = = 5.25");
    assert_eq!(
        parse_rig(&t, "x.toml").unwrap_err().kind(),
        ConfigErrorKind::Syntax
    );

    let rig = parse_rig(&rig_text, "zhang2023-rigid.toml").unwrap();
    let ctrl = shipped("controllers/zhang2023-rigid.toml");
    let t = edit(
        &ctrl,
        "rig_name = \"zhang2023-rigid\"",
        "rig_name = \"other\"",
    );
    let e = parse_controller(&t, "c.toml", &rig).unwrap_err();
    assert_eq!(e.kind(), ConfigErrorKind::Inconsistent);
    assert_eq!(spanned(&t, &e), "rig_name = \"other\"");
}

#[test]
fn motion_errors() {
    let text = shipped("motion/ship-roll-22.5deg-10s.toml");
    let t = edit(&text, "period_s = 10.0", "period_s = 10.0\nperiod_ms = 1");
    let e = parse_motion(&t, "m.toml").unwrap_err();
    assert_eq!(e.kind(), ConfigErrorKind::UnknownKey);
    assert_eq!(spanned(&t, &e), "period_ms = 1");

    let t = edit(&text, "period_s = 10.0", "period_s = \"ten\"");
    let e = parse_motion(&t, "m.toml").unwrap_err();
    assert_eq!(e.kind(), ConfigErrorKind::WrongType);

    let e = load_motion(Path::new("/nonexistent/m.toml")).unwrap_err();
    assert_eq!(e.kind(), ConfigErrorKind::Unreadable);
}

#[test]
fn platform_errors() {
    let text = shipped("platform/zhang2023-6ups.toml");
    let t = edit(&text, "leg_min_m = 0.535", "leg_min_m = -0.5");
    let e = parse_platform(&t, "p.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "p.toml: leg_min_m: value -0.5 is outside the allowed range (0, 100)"
    );

    let t = format!("{text}\n[extra]\nx = 1\n");
    let e = parse_platform(&t, "p.toml").unwrap_err();
    assert_eq!(e.kind(), ConfigErrorKind::UnknownKey);
    assert_eq!(e.key, "extra");
}
