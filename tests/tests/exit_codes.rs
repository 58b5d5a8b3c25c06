//! One meaning per exit code: each code of the table (`amb --help`,
//! `amb_launch::ExitKind`) produced by the situation it names. Code 1 (a
//! check's criteria failed) needs a board on a CAN bus: tests/tests/boards.rs
//! asserts it in the guest (`amb board check` against a mismatched board).
use std::process::{Command, Output};

use amb_integration_tests::{bin_dir, root, serial};

fn run(bin: &str, args: &[&str]) -> (Output, String) {
    let out = Command::new(bin_dir().join(bin))
        .args(args)
        .current_dir(root())
        .output()
        .expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, err)
}

#[test]
fn the_help_lists_every_code_once() {
    for bin in ["amb", "amb-plant", "amb-ctrl"] {
        let (out, _) = run(bin, &["--help"]);
        assert!(out.status.success());
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(help.contains("Exit codes:"), "{bin}: {help}");
        for code in 0..=6 {
            assert_eq!(
                help.matches(&format!("\n  {code}  ")).count(),
                1,
                "{bin}: code {code} in {help}"
            );
        }
    }
}

#[test]
fn code_0_a_run_that_finished() {
    let _s = serial();
    let (out, err) = run(
        "amb",
        &["hil", "--link", "inproc", "--duration", "0.2", "--json"],
    );
    assert_eq!(out.status.code(), Some(0), "{err}");
}

#[test]
fn code_2_bad_arguments_and_files() {
    let (out, err) = run("amb", &["hil", "--duration", "-1"]);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--duration -1 is out of range"), "{err}");
    let (out, err) = run("amb", &["sim", "--rig", "no/such/rig.toml"]);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no/such/rig.toml"), "{err}");
    let (out, err) = run("amb", &["hil", "--no-such-flag"]);
    assert_eq!(out.status.code(), Some(2), "{err}");
}

#[test]
fn code_3_the_plant_blew_up() {
    let _s = serial();
    let (out, err) = run(
        "amb",
        &[
            "hil",
            "--link",
            "inproc",
            "--duration",
            "0.4",
            "--fault",
            "nan@0.2",
            "--json",
        ],
    );
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("numerical blow-up"), "{err}");
}

#[test]
fn code_4_an_infeasible_request() {
    let (out, err) = run(
        "amb",
        &[
            "motion",
            "check",
            "configs/motion/zhang2023-case2-45deg-5s.toml",
            "--platform",
            "configs/platform/zhang2023-6ups.toml",
        ],
    );
    assert_eq!(out.status.code(), Some(4), "{err}");
}

#[test]
fn code_5_a_link_that_fails_or_a_peer_that_never_answers() {
    let _s = serial();
    // No such CAN interface (and no CAN at all on a host without it).
    let (out, err) = run("amb-plant", &["--link", "can", "--iface", "nosuchcan0"]);
    assert_eq!(out.status.code(), Some(5), "{err}");
    // A plant with no controller on its instance.
    let (out, err) = run(
        "amb-plant",
        &[
            "--link",
            "iceoryx2",
            "--instance",
            &format!("lonely-{}", std::process::id()),
            "--handshake-timeout",
            "0.3",
        ],
    );
    assert_eq!(out.status.code(), Some(5), "{err}");
    assert!(err.contains("no controller answered"), "{err}");
}

#[test]
fn code_6_the_machine_refused_to_write_the_results() {
    let _s = serial();
    let (out, err) = run(
        "amb",
        &[
            "sim",
            "--duration",
            "0.1",
            "--out",
            "/proc/no-such-dir/trace.csv",
        ],
    );
    assert_eq!(out.status.code(), Some(6), "{err}");
    assert!(err.contains("trace"), "{err}");
}
