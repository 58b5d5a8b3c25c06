//! Plant and controller as two OS processes: over iceoryx2 on this machine,
//! over SocketCAN (classic and FD) inside the vcan guest. Lockstep traces
//! must be bit-identical across every link.
use std::sync::OnceLock;

use amb_integration_tests::{bin_dir, guest_can_lockstep, hil, run_json, serial};
use serde_json::Value;

const DURATION: &str = "0.5";

fn inproc_lockstep() -> &'static Value {
    static V: OnceLock<Value> = OnceLock::new();
    V.get_or_init(|| hil("inproc", "lockstep", DURATION, &[]))
}

fn assert_levitated(v: &Value) {
    assert_eq!(v["levitated"], true, "{v}");
    for axis in ["x1", "y1", "x2", "y2", "z"] {
        let d = v["max_abs_displacement_um"][axis].as_f64().unwrap();
        assert!(d.is_finite() && d < 30.0, "axis {axis}: {d} um");
    }
}

#[test]
fn iceoryx2_two_processes_match_inproc_bit_for_bit() {
    let _serial = serial();
    let ipc = hil("iceoryx2", "lockstep", DURATION, &[]);
    let inp = inproc_lockstep();
    assert_ne!(ipc["plant_pid"], ipc["ctrl_pid"], "{ipc}");
    assert_eq!(ipc["steps"], 5000);
    assert_eq!(ipc["late_commands"], 0);
    assert_eq!(ipc["rejected_frames"], 0);
    assert_levitated(&ipc);
    assert_levitated(inp);
    assert_eq!(
        ipc["trace_digest"], inp["trace_digest"],
        "iceoryx2 {ipc}\ninproc {inp}"
    );
    assert!(ipc["trace_digest"].as_str().unwrap().len() == 16);
}

#[test]
fn iceoryx2_realtime_counts_late_commands_and_reports_latencies() {
    let _serial = serial();
    // Exit 0, or 1 when the machine's load dropped the rotor (then the
    // summary says so): both are real-time outcomes; the counts are not.
    let out = std::process::Command::new(amb_integration_tests::bin_dir().join("amb"))
        .args([
            "hil",
            "--link",
            "iceoryx2",
            "--mode",
            "realtime",
            "--duration",
            "1",
        ])
        .args(["--rate", "10000", "--json"])
        .current_dir(amb_integration_tests::root())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let rt: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or("null")).unwrap();
    let dropped = rt["plant"]["judged_contact_rows"].as_u64().unwrap_or(0) > 0;
    assert_eq!(
        out.status.code(),
        Some(if dropped { 1 } else { 0 }),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(rt["steps"], 10_000, "the full duration runs: {rt}");
    let late = rt["late_commands"].as_u64().expect("late_commands counted");
    for h in ["wakeup_latency_us", "loop_latency_us"] {
        for p in ["p50", "p99", "max"] {
            let x = rt[h][p].as_f64().unwrap_or(-1.0);
            assert!(x > 0.0, "{h}.{p} = {x}: {rt}");
        }
        assert!(
            rt[h]["p50"].as_f64() <= rt[h]["p99"].as_f64()
                && rt[h]["p99"].as_f64() <= rt[h]["max"].as_f64()
        );
    }
    let lock = hil("iceoryx2", "lockstep", "1", &[]);
    if late == 0 {
        assert_eq!(
            rt["trace_digest"], lock["trace_digest"],
            "0 late commands must give the lockstep trace"
        );
    } else {
        assert_ne!(rt["trace_digest"], lock["trace_digest"]);
        eprintln!("{late} late commands on this machine: digest equality not applicable");
    }
}

#[test]
fn standalone_processes_with_an_explicit_instance_close_the_loop() {
    let _serial = serial();
    // The two binaries started by hand, as a user (or systemd) would.
    let dir = bin_dir();
    let inst = format!("itest-{}", std::process::id());
    let ctrl = std::process::Command::new(dir.join("amb-ctrl"))
        .args(["--link", "iceoryx2", "--instance", &inst])
        .current_dir(amb_integration_tests::root())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let p = run_json(std::process::Command::new(dir.join("amb-plant")).args([
        "--link",
        "iceoryx2",
        "--instance",
        &inst,
        "--duration",
        DURATION,
    ]));
    let out = ctrl.wait_with_output().unwrap();
    assert!(out.status.success());
    let c: Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(c["samples"], 5000);
    assert_eq!(c["ended_cleanly"], true);
    assert_eq!(p["trace_digest"], inproc_lockstep()["trace_digest"]);
}

/// `amb hil` over CAN (or CAN FD) in lockstep inside the vcan guest, with
/// `extra` arguments; `None` when the guest is skipped.
fn guest_hil_with(fd: bool, extra: &[&str]) -> Option<Value> {
    guest_can_lockstep(fd, DURATION, extra)
}

fn guest_hil(fd: bool) -> Option<Value> {
    guest_hil_with(fd, &[])
}

#[test]
fn classic_can_in_the_guest_matches_inproc_bit_for_bit() {
    let _serial = serial();
    let Some(v) = guest_hil(false) else { return };
    assert_eq!(v["link"], "can");
    assert_ne!(v["plant_pid"], v["ctrl_pid"]);
    assert_eq!(v["rejected_frames"], 0, "{v}");
    assert_levitated(&v);
    assert_eq!(v["trace_digest"], inproc_lockstep()["trace_digest"], "{v}");
}

#[test]
fn can_fd_in_the_guest_matches_inproc_bit_for_bit() {
    let _serial = serial();
    let Some(v) = guest_hil(true) else { return };
    assert_eq!(v["link"], "canfd");
    assert_eq!(v["rejected_frames"], 0, "{v}");
    assert_levitated(&v);
    assert_eq!(v["trace_digest"], inproc_lockstep()["trace_digest"], "{v}");
}

/// The seed rig as a finite-element rotor, in seed case 3 (roll plus
/// vertical translation): the FE plant over every link, unchanged.
const FE: [&str; 6] = [
    "--rig",
    "configs/rigs/zhang2023.toml",
    "--ctrl",
    "configs/controllers/zhang2023.toml",
    "--motion",
    "configs/motion/zhang2023-case3-10deg-5s-50mm-1hz.toml",
];

fn fe_inproc() -> &'static Value {
    static V: OnceLock<Value> = OnceLock::new();
    V.get_or_init(|| hil("inproc", "lockstep", DURATION, &FE))
}

#[test]
fn fe_rig_in_base_motion_matches_across_iceoryx2_inproc_and_sim() {
    let _serial = serial();
    let ipc = hil("iceoryx2", "lockstep", DURATION, &FE);
    let inp = fe_inproc();
    let mut sim_args = vec!["sim", "--duration", DURATION, "--json"];
    sim_args.extend_from_slice(&FE);
    let sim = amb_integration_tests::amb_json(&sim_args);
    assert_ne!(ipc["plant_pid"], ipc["ctrl_pid"], "{ipc}");
    assert_eq!(ipc["steps"], 5000);
    assert_eq!(ipc["levitated"], true, "{ipc}");
    assert_eq!(
        ipc["trace_digest"], inp["trace_digest"],
        "iceoryx2 {ipc}\ninproc {inp}"
    );
    assert_eq!(
        sim["trace_digest"], inp["trace_digest"],
        "sim {sim}\ninproc {inp}"
    );
    // The FE trace is not the rigid one: the plant really changed.
    assert_ne!(inp["trace_digest"], inproc_lockstep()["trace_digest"]);
}

fn guest_fe(fd: bool) -> Option<Value> {
    guest_hil_with(fd, &FE)
}

#[test]
fn fe_rig_in_base_motion_over_can_and_can_fd_in_the_guest_matches_inproc() {
    let _serial = serial();
    let Some(c) = guest_fe(false) else { return };
    let Some(f) = guest_fe(true) else { return };
    for v in [&c, &f] {
        assert_eq!(v["rejected_frames"], 0, "{v}");
        assert_eq!(v["levitated"], true, "{v}");
        assert_eq!(v["trace_digest"], fe_inproc()["trace_digest"], "{v}");
    }
}

/// Processor in the loop: the controller as Cortex-M4F firmware in QEMU
/// (`crates/amb-firmware`), over the emulated UART. Its trace is the f32
/// controller's bit for bit (the same plant, `amb sim --ctrl-float f32`),
/// which is not the f64 controller's; the firmware ends in the same
/// supervisor state with the same counters as the host controller.
#[test]
fn pil_firmware_in_qemu_matches_the_f32_controller_bit_for_bit() {
    let _serial = serial();
    let Some(image) = amb_integration_tests::firmware_image() else {
        return;
    };
    let image = image.display().to_string();
    let pil = hil("pil", "lockstep", "2", &["--firmware", &image]);
    let f32 = amb_integration_tests::amb_json(&[
        "sim",
        "--duration",
        "2",
        "--ctrl-float",
        "f32",
        "--json",
    ]);
    let host = hil("inproc", "lockstep", "2", &[]);
    assert_eq!(pil["link"], "pil");
    assert_eq!(pil["steps"], 20000, "{pil}");
    assert_levitated(&pil);
    assert_eq!(pil["watchdog_trips"], 0, "{pil}");
    assert_eq!(pil["rejected_frames"], 0, "{pil}");
    assert_eq!(
        pil["trace_digest"], f32["trace_digest"],
        "pil {pil}\nsim f32 {f32}"
    );
    assert_ne!(
        f32["trace_digest"], host["trace_digest"],
        "the f32 core is not the f64 one: a digest check that could not fail"
    );
    let (c, h) = (&pil["ctrl"], &host["ctrl"]);
    assert_eq!(f32["controller_state"], "Run");
    assert_eq!(c["state"], 2, "Run: {c}");
    for k in ["samples", "ended_cleanly"] {
        assert_eq!(c[k], h[k], "{k}: firmware {c}\nhost {h}");
    }
    // A sample the plant sent again (an answer slower than the retry) is
    // answered with the command already computed, once each.
    assert_eq!(
        c["resent_commands"], pil["plant"]["resent_samples"],
        "{pil}"
    );
    let step = &c["step"];
    assert_eq!(step["malformed_packets"], 0, "{c}");
    assert_eq!(step["rejected_frames"], 0, "{c}");
    // The boot calibration: 10^6 instructions in 25,000 counts of the
    // 25 MHz SysTick under -icount shift=0 (one instruction per ns).
    assert_eq!(step["calib_ticks"], 25000, "{c}");
    let mean = step["step_instructions"]["mean"].as_f64().unwrap();
    assert!((500.0..50_000.0).contains(&mean), "{c}");
    assert!(
        c["qemu_running_at_end"] == true && c["uart_closed"] == false,
        "{c}"
    );
}
