//! One meaning per exit code: each code of the table (`amb --help`,
//! `amb_launch::ExitKind`) produced by the situation it names. Code 1 (a
//! check's criteria failed) needs a board on a CAN bus: tests/tests/boards.rs
//! asserts it in the guest (`amb board check` against a mismatched board).
use amb_integration_tests::{run, serial};

/// Runs `command` (a binary and its arguments, split at white space),
/// asserts that it exited with `code`; its stderr.
fn exits_with(code: i32, command: &str) -> String {
    let words: Vec<&str> = command.split_whitespace().collect();
    let (out, err) = run(words[0], &words[1..]);
    assert_eq!(out.status.code(), Some(code), "{err}");
    err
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
    exits_with(0, "amb hil --link inproc --duration 0.2 --json");
}

#[test]
fn code_2_bad_arguments_and_files() {
    let err = exits_with(2, "amb hil --duration=-1");
    assert!(err.contains("--duration -1 is out of range"), "{err}");
    let err = exits_with(2, "amb sim --rig no/such/rig.toml");
    assert!(err.contains("no/such/rig.toml"), "{err}");
    exits_with(2, "amb hil --no-such-flag");
}

/// What processor in the loop cannot do is refused before QEMU starts.
#[test]
fn code_2_a_pil_run_it_cannot_do() {
    let f = "--firmware crates/amb-firmware/Cargo.toml";
    for (cmd, words) in [
        (
            "amb hil --link pil".to_string(),
            "--link pil needs --firmware IMAGE",
        ),
        (
            "amb hil --link pil --firmware no/such/image".into(),
            "--firmware no/such/image: no such file",
        ),
        (
            format!("amb hil --link pil {f} --mode realtime"),
            "lockstep only: the emulator's time is not real time",
        ),
        (
            format!("amb hil --link pil {f} --fault restart-ctrl@0.5"),
            "is not available over PIL",
        ),
        (
            format!("amb hil --link pil {f} --ctrl configs/controllers/zhang2023-rigid-cog.toml"),
            "has a gain schedule",
        ),
        (
            "amb plant --link pil".into(),
            "use `amb hil --link pil --firmware IMAGE`",
        ),
    ] {
        exits_saying(2, &cmd, words);
    }
}

/// `cmd` exits with `code` and its stderr says `words`.
fn exits_saying(code: i32, cmd: &str, words: &str) {
    let err = exits_with(code, cmd);
    assert!(err.contains(words), "{cmd}: {err}");
}

#[test]
fn code_3_the_plant_blew_up() {
    let _s = serial();
    exits_saying(
        3,
        "amb hil --link inproc --duration 0.4 --fault nan@0.2 --json",
        "numerical blow-up",
    );
}

#[test]
fn code_4_an_infeasible_request() {
    exits_with(4, "amb motion check configs/motion/zhang2023-case2-45deg-5s.toml --platform configs/platform/zhang2023-6ups.toml");
}

#[test]
fn code_5_a_link_that_fails_or_a_peer_that_never_answers() {
    let _s = serial();
    // No such CAN interface (and no CAN at all on a host without it).
    exits_with(5, "amb-plant --link can --iface nosuchcan0");
    // A plant with no controller on its instance.
    let err = exits_with(
        5,
        &format!(
            "amb-plant --link iceoryx2 --instance lonely-{} --handshake-timeout 0.3",
            std::process::id()
        ),
    );
    assert!(err.contains("no controller answered"), "{err}");
}

#[test]
fn code_6_the_machine_refused_to_write_the_results() {
    let _s = serial();
    exits_saying(
        6,
        "amb sim --duration 0.1 --out /proc/no-such-dir/trace.csv",
        "trace",
    );
}

/// `amb drop`'s codes: 0 a drop whose balance closed, 1 a balance that did
/// not close to the tolerance asked for, 2 a flag out of range, 3 a rotor
/// pulled past the air gap (seed 001's soft supports when the amplifiers
/// trip), each with its report or message.
#[test]
fn amb_drop_gives_one_code_per_outcome() {
    let _s = serial();
    exits_with(0, "amb drop --speed 3000 --max-time 0.2 --json");
    exits_saying(
        1,
        "amb drop --speed 3000 --max-time 0.2 --balance-tolerance 1e-15 --json",
        "the energy balance does not close",
    );
    exits_saying(
        2,
        "amb drop --speed 3000 --friction 2",
        "--friction 2 is out of range (allowed 0 ..= 1)",
    );
    exits_saying(
        2,
        "amb drop --speeds 1000:2000:x --frictions 0.1:0.2:2 --campaign-out /tmp/x.json",
        "--speeds \"1000:2000:x\": expected FROM:TO:N",
    );
    exits_saying(
        3,
        "amb drop --rig configs/rigs/seed001.toml --ctrl configs/controllers/seed001.toml --speed 3000 --max-time 0.3 --json",
        "the plant blew up",
    );
}
