//! The CAN bus-load check of real-time runs: a configuration the bus cannot
//! carry is refused before anything starts (exit code 2, with the numbers),
//! so these tests need no CAN interface. What passes the check goes on to
//! open the interface; the tests give one that does not exist, so a passing
//! configuration ends there (exit code 1, "cannot open CAN interface").
use std::process::Output;

use amb_integration_tests::run;

const NO_IFACE: &str = "amb-test-none";

/// Another missing interface, for the test that runs beside the one on
/// [`NO_IFACE`]: each run that passes the check takes its interface (one rig
/// per bus), so two at once on one name would refuse each other.
const NO_IFACE_2: &str = "amb-test-none2";

/// `amb hil` over CAN (`--can-fd` with `fd`) in real time at `rate` Hz for
/// 0.5 s on the missing interface.
fn hil_realtime(fd: bool, rate: &str) -> (Output, String) {
    let mut args = vec![
        "hil", "--link", "can", "--iface", NO_IFACE, "--mode", "realtime",
    ];
    if fd {
        args.insert(3, "--can-fd");
    }
    args.extend(["--rate", rate, "--duration", "0.5", "--json"]);
    run("amb", &args)
}

/// `bin` (`amb-plant` or `amb-ctrl`) over CAN in `mode` at 10 kHz on the
/// missing interface `iface`.
fn process_at_10_khz(bin: &str, mode: &str, iface: &str) -> (Output, String) {
    let args = ["--link", "can", "--iface", iface, "--mode", mode];
    run(bin, &[&args[..], &["--rate", "10000"]].concat())
}

#[test]
fn classic_can_realtime_at_10_khz_is_refused_with_its_load() {
    let (out, err) = hil_realtime(false, "10000");
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(out.stdout.is_empty(), "nothing ran: {:?}", out.stdout);
    for part in [
        "amb: error: CAN bus load 812.7 % is over the limit of 80.0 %",
        "max_bus_load_percent",
        "classic CAN at 1 Mbit/s",
        "6 frames per period",
        "135 bits per frame worst case (111 without stuffing)",
        "a status frame of 135 bits from each side every 100 / 100 periods",
        "812.7 us on the wire per period",
        "period of 100.0 us at 10000 Hz",
        "at most 984 Hz",
        "CAN FD (--can-fd)",
    ] {
        assert!(err.contains(part), "{part:?} missing in: {err}");
    }
    // The refusal came before the link: no word of the interface.
    assert!(!err.contains(NO_IFACE), "{err}");
}

#[test]
fn can_fd_realtime_at_10_khz_is_refused_and_at_5_khz_accepted() {
    let (out, err) = hil_realtime(true, "10000");
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(
        err.contains("CAN bus load 127.8 %") && err.contains("at most 6257 Hz"),
        "{err}"
    );
    // 5 kHz on CAN FD at 1/8 Mbit/s is 63.9 %: the processes start and fail
    // on the missing interface instead.
    let (out, err) = hil_realtime(true, "5000");
    assert_eq!(out.status.code(), Some(5), "a link that fails: {err}");
    assert!(!err.contains("bus load"), "{err}");
    assert!(err.contains(NO_IFACE), "{err}");
}

#[test]
fn plant_and_controller_processes_refuse_on_their_own() {
    for bin in ["amb-plant", "amb-ctrl"] {
        let (out, err) = process_at_10_khz(bin, "realtime", NO_IFACE);
        assert_eq!(out.status.code(), Some(2), "{bin}: {err}");
        assert!(
            err.starts_with(&format!("{bin}: error: CAN bus load 812.7 %")),
            "{bin}: {err}"
        );
    }
}

#[test]
fn lockstep_is_not_limited_by_wire_time() {
    let (out, err) = process_at_10_khz("amb-plant", "lockstep", NO_IFACE_2);
    assert_eq!(out.status.code(), Some(5), "a link that fails: {err}");
    assert!(
        !err.contains("bus load") && err.contains(NO_IFACE_2),
        "{err}"
    );
}
