//! A rig whose spin is prescribed keeps its bits when the spin becomes a
//! state of the plant (issue "drop tests"): these trace digests were taken
//! on 2026-12-25 from main at 136f4fe, before that change, with `amb sim`.
//! They cover the rigid and the finite-element seed rigs, base motion,
//! spin with gyroscopics and unbalance, drops onto the touchdown bearings
//! with friction and race spin-up, and the seed 001 rig in contact.
use amb_integration_tests::{amb_json, serial};

const CASES: [(&str, &str); 5] = [
    ("--duration 0.5", "f6ba65e214134dfc"),
    (
        "--rig configs/rigs/zhang2023.toml --ctrl configs/controllers/zhang2023.toml \
         --motion configs/motion/zhang2023-case2-15deg-5s.toml --duration 0.5",
        "853ac234d48a67d5",
    ),
    (
        "--rig configs/rigs/zhang2023.toml --ctrl configs/controllers/zhang2023.toml \
         --speed-rpm 6000 --duration 1 --drop-at 0.5",
        "97590a318e899b08",
    ),
    (
        "--rig configs/rigs/seed001.toml --ctrl configs/controllers/seed001.toml \
         --speed-rpm 3000 --duration 0.5",
        "5f1bac2e9f43dbc0",
    ),
    ("--duration 1 --drop-at 0.3", "a80c811adc62f123"),
];

#[test]
fn prescribed_spin_rigs_keep_the_digests_they_had_before_the_spin_was_a_state() {
    let _serial = serial();
    for (args, digest) in CASES {
        let mut a = vec!["sim"];
        a.extend(args.split_whitespace());
        a.push("--json");
        let v = amb_json(&a);
        assert_eq!(v["trace_digest"], digest, "amb sim {args}: {v}");
    }
}
