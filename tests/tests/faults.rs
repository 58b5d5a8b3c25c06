//! Faults and bad input, end to end: a killed and restarted controller,
//! lost and corrupted frames on iceoryx2 and on CAN (in the vcan guest), a
//! silent plant, a numerical blow-up, signals, stale iceoryx2 resources.
use std::process::{Command, Stdio};
use std::time::Duration;

use amb_integration_tests::{amb_json, bin_dir, guest_can_lockstep, hil, root, serial};
use serde_json::Value;

fn fault<'a>(v: &'a Value, kind: &str) -> &'a Value {
    v["faults"]
        .as_array()
        .and_then(|a| a.iter().find(|f| f["kind"] == kind))
        .unwrap_or_else(|| panic!("no {kind} in faults: {v}"))
}

/// Every line of a trace CSV is complete (as many fields as the header),
/// numeric, finite; returns the number of data rows.
fn check_trace(path: &std::path::Path) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "the trace ends with a partial line");
    let mut lines = text.lines();
    let cols = lines.next().unwrap().split(',').count();
    let mut rows = 0;
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), cols, "row {i} has {} fields: {l}", f.len());
        for x in f {
            let v: f64 = x.parse().unwrap_or_else(|_| panic!("row {i}: {x:?}"));
            assert!(v.is_finite(), "row {i}: {x}");
        }
        rows += 1;
    }
    rows
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("amb-faults-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A 4 s run over iceoryx2 in `mode` whose controller is killed at 1 s and
/// restarted at 2 s, checked for what either mode guarantees (the rotor on
/// the TDBs, a complete trace of 40,000 whole, finite rows): its summary.
fn kill_and_restart(mode: &str) -> Value {
    let trace = tmp(&format!("kill-restart-{mode}.csv"));
    let t = trace.to_str().unwrap();
    let faults = ["--fault", "kill-ctrl@1", "--fault", "restart-ctrl@2"];
    let v = hil(
        "iceoryx2",
        mode,
        "4",
        &[&faults[..], &["--trace", t]].concat(),
    );
    assert_eq!(v["touchdown"], true, "the rotor never landed: {v}");
    let contacts = &v["plant"]["touchdown_stats"]["contacts"];
    assert!(contacts.as_u64().unwrap() > 0, "{v}");
    assert_eq!(check_trace(&trace), 40_000);
    assert_eq!(v["plant"]["trace_rows"], 40_000);
    v
}

/// Real time: the plant's command watchdog counts its on-time ticks, so the
/// kill is detected within 3 of them; when (and whether) the restarted
/// controller lifts the rotor depends on how fast the machine starts a
/// process, so only the restart time's lower bound is asserted. The
/// restart and the drop's physics are checked where they are
/// deterministic, in lockstep (the next test).
#[test]
fn a_killed_controller_in_real_time_is_detected_within_3_on_time_ticks_and_the_rotor_lands() {
    let _serial = serial();
    let v = kill_and_restart("realtime");
    let kill = fault(&v, "kill-ctrl");
    assert_eq!(kill["at_s"], 1.0, "{v}");
    assert_eq!(kill["detected"], true, "{v}");
    // The watchdog counts the plant's on-time ticks: a tick the plant
    // itself was late for (an overrun on a loaded machine) is not counted,
    // so only a run without overruns must detect within 3 ticks.
    let after = kill["detected_after_periods"].as_u64().unwrap();
    let overruns = v["plant"]["overruns"].as_u64().unwrap();
    assert!(
        after <= 3 || overruns > 0,
        "kill detected after {after} periods: {v}"
    );
    assert_eq!(v["non_finite"], false, "{v}");
    assert_eq!(v["ctrl_processes"], 2, "{v}");
    // Whether the restarted controller lifts the rotor again depends on how
    // fast a loaded machine starts it and gives it the CPU (a CI run saw it
    // miss 11,654 samples and stay in its safe state): not asserted here;
    // the lockstep test below asserts it.
    // The amplifiers were off from the kill (+ at most 3 ticks) to the
    // restart's first command, which cannot come before 2 s.
    let off = v["plant"]["watchdog"]["longest_off_ticks"]
        .as_u64()
        .unwrap();
    assert!(off >= 9_997, "longest spell off {off} ticks: {v}");
}

/// Lockstep: the plant ticks only on the controller's answers, so a killed
/// controller is seen at the very next tick, and the drop that follows is
/// the same physics every run: within the free-fall penetration bound
/// (`amb_hil::summary::touchdown`), the amplifiers off until the restart.
#[test]
fn a_killed_controller_in_lockstep_drops_the_rotor_within_the_penetration_bound() {
    let _serial = serial();
    let v = kill_and_restart("lockstep");
    assert_eq!(fault(&v, "kill-ctrl")["detected_after_periods"], 1, "{v}");
    assert_eq!(fault(&v, "restart-ctrl")["detected"], true, "{v}");
    assert_eq!(v["relevitated"], true, "not levitated again: {v}");
    let td = &v["plant"]["touchdown_stats"];
    let pen = td["max_penetration_um"].as_f64().unwrap();
    let bound = td["penetration_bound_um"].as_f64().unwrap();
    assert!(pen > 0.0 && pen < bound, "{pen} um against {bound} um: {v}");
    let off = v["plant"]["watchdog"]["longest_off_ticks"]
        .as_u64()
        .unwrap();
    assert!((9_999..20_000).contains(&off), "{off}: {v}");
}

#[test]
fn lost_and_corrupted_frames_over_iceoryx2_are_rejected_and_change_nothing() {
    let _serial = serial();
    let clean = hil("inproc", "lockstep", "1", &[]);
    let v = hil(
        "iceoryx2",
        "lockstep",
        "1",
        &[
            "--fault",
            "corrupt-frames=0.01",
            "--fault",
            "drop-frames=0.01",
            "--fault",
            "corrupt-samples=0.01",
        ],
    );
    for kind in ["corrupt-frames", "corrupt-samples"] {
        let f = fault(&v, kind);
        let injected = f["injected"].as_u64().unwrap();
        assert!(injected > 30, "{kind}: {f}");
        assert_eq!(
            f["rejected_crc"], injected,
            "{kind}: every one rejected: {v}"
        );
        assert_eq!(f["detected"], true, "{v}");
    }
    assert!(fault(&v, "drop-frames")["injected"].as_u64().unwrap() > 30);
    // Lockstep resends a sample whose answer did not come, and the
    // controller answers it with the command it had: the run is the same,
    // bit for bit, as without a single lost frame. A corrupted command
    // applied would have changed it.
    assert!(v["plant"]["resent_samples"].as_u64().unwrap() > 60, "{v}");
    assert_eq!(v["trace_digest"], clean["trace_digest"], "{v}");
    assert_eq!(v["levitated"], true);
    assert_eq!(v["watchdog_trips"], 0, "{v}");
}

#[test]
fn corrupted_can_frames_in_the_guest_are_all_rejected_and_none_is_applied() {
    let _serial = serial();
    let clean = hil("inproc", "lockstep", "1", &[]);
    let Some(v) = guest_can_lockstep(false, "1", &["--fault", "corrupt-frames=0.01"]) else {
        return;
    };
    let f = fault(&v, "corrupt-frames");
    let injected = f["injected"].as_u64().unwrap();
    // 4 frames per classic command, 1 %: about 400 in 10000 periods.
    assert!(injected > 200, "{f}");
    assert_eq!(
        v["plant"]["link"]["rejected_crc"], injected,
        "every corrupted frame rejected by its CRC: {v}"
    );
    assert_eq!(f["detected"], true);
    assert_eq!(
        v["trace_digest"], clean["trace_digest"],
        "a corrupted frame was applied: {v}"
    );
    assert_eq!(v["levitated"], true, "{v}");
    // Status frames both ways, every 100 periods: the controller's
    // heartbeat says Run (2), the board's status says amplifiers on (0) and
    // counts the frames the board rejected.
    let hb = &v["plant"]["ctrl_heartbeat"];
    assert_eq!(hb["received"], 100, "{v}");
    assert_eq!(hb["last_state"], 2, "{v}");
    let st = &v["ctrl"]["board_status"];
    assert_eq!(st["received"], 100, "{v}");
    assert_eq!(st["last_state"], 0, "{v}");
    assert!(st["last_rejected"].as_u64().unwrap() > 0, "{v}");
}

#[test]
fn a_silent_plant_puts_the_controller_in_its_safe_state_and_the_rotor_is_lifted_again() {
    let _serial = serial();
    let v = hil(
        "iceoryx2",
        "realtime",
        "3",
        &["--fault", "mute-plant@1:0.3"],
    );
    let f = fault(&v, "mute-plant");
    assert_eq!(f["detected"], true, "{v}");
    let after = f["detected_after_periods"].as_f64().unwrap();
    // The controller's timeout is 20 periods of its own clock: it cannot
    // see the silence sooner, and it must see it while the plant is still
    // silent (0.3 s = 3,000 periods). How much later than 20 it wakes is
    // the machine's scheduling (35.5 seen under load), not asserted.
    assert!(
        (20.0..3000.0).contains(&after),
        "safe state after {after} periods: {v}"
    );
    assert!(
        v["ctrl"]["plant_silent"]["longest_s"].as_f64().unwrap() >= 0.29,
        "{v}"
    );
    // No command either way: the board's watchdog dropped the rotor, and
    // the controller lifted it again once the plant was back.
    assert!(v["watchdog_trips"].as_u64().unwrap() >= 1, "{v}");
    assert_eq!(v["touchdown"], true, "{v}");
    assert_eq!(v["relevitated"], true, "{v}");
    assert!(v["ctrl"]["recoveries"].as_u64().unwrap() >= 1, "{v}");
}

#[test]
fn a_numerical_blow_up_stops_the_run_with_a_state_dump_and_no_nan_in_the_trace() {
    let _serial = serial();
    let trace = tmp("nan.csv");
    let out = Command::new(bin_dir().join("amb"))
        .args([
            "hil",
            "--link",
            "inproc",
            "--duration",
            "1",
            "--fault",
            "nan@0.5",
            "--json",
            "--trace",
            trace.to_str().unwrap(),
        ])
        .current_dir(root())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("numerical blow-up"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let b = &v["plant"]["blow_up"];
    assert_eq!(b["tick"], 5000, "{v}");
    assert_eq!(b["non_finite"], true);
    assert_eq!(b["state_at"]["sensor_displacement_m"][0], "NaN", "{b}");
    assert!(
        b["state_before"]["sensor_displacement_m"][0].is_number(),
        "{b}"
    );
    assert_eq!(v["non_finite"], true);
    let nan = fault(&v, "nan");
    assert_eq!(nan["detected_after_periods"], 0, "{v}");
    // The trace stops before the bad tick and holds no NaN.
    assert_eq!(check_trace(&trace), 5000);
}

#[test]
fn bad_fault_specs_are_refused_with_exit_code_2_before_anything_starts() {
    let cases: [(&[&str], &str); 4] = [
        (
            &["--fault", "corrupt-frames=2"],
            "probability P = 2 is out of range (allowed 0 ..= 1)",
        ),
        (
            &["--fault", "restart-ctrl@1"],
            "the controller is alive then",
        ),
        (&["--fault", "kill-ctrl@9"], "is not within the run"),
        (&["--fault", "unplug@1"], "unknown fault \"unplug\""),
    ];
    for (args, want) in cases {
        let out = Command::new(bin_dir().join("amb"))
            .args(["hil", "--link", "iceoryx2", "--duration", "2"])
            .args(args)
            .current_dir(root())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

// SIGTERM and SIGINT to the launcher: `rig_under_attack.rs`
// (`sigterm_and_sigint_to_the_launcher_land_the_rotor_and_leave_nothing_behind`).

/// A killed pair leaves its iceoryx2 resources behind; the next start on
/// the same instance removes them (three SIGKILLed pairs would otherwise
/// exhaust the services' two publisher slots), and a run on another
/// instance at the same time is not disturbed.
#[test]
fn stale_iceoryx2_resources_are_cleaned_and_instances_do_not_interfere() {
    let _serial = serial();
    let instance = format!("stale-{}", std::process::id());
    let bin = bin_dir();
    for _ in 0..3 {
        let mut ctrl = Command::new(bin.join("amb-ctrl"))
            .args(["--link", "iceoryx2", "--instance", &instance])
            .current_dir(root())
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        let mut plant = Command::new(bin.join("amb-plant"))
            .args([
                "--link",
                "iceoryx2",
                "--instance",
                &instance,
                "--duration",
                "60",
            ])
            .current_dir(root())
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(700));
        plant.kill().unwrap();
        ctrl.kill().unwrap();
        plant.wait().unwrap();
        ctrl.wait().unwrap();
    }
    // The same instance, and another one beside it, both as in lockstep
    // alone.
    let clean = hil("inproc", "lockstep", "0.5", &[]);
    let other = format!("other-{}", std::process::id());
    fn ipc(instance: &str) -> Vec<&str> {
        let mut args = vec!["hil", "--link", "iceoryx2", "--duration", "0.5"];
        args.extend(["--json", "--instance", instance]);
        args
    }
    let beside = Command::new(bin.join("amb"))
        .args(ipc(&other))
        .current_dir(root())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let v = amb_json(&ipc(&instance));
    let out = beside.wait_with_output().unwrap();
    assert!(out.status.success());
    let w: Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(v["trace_digest"], clean["trace_digest"], "{v}");
    assert_eq!(w["trace_digest"], clean["trace_digest"], "{w}");
    assert_eq!(v["rejected_frames"], 0);
    assert_eq!(w["rejected_frames"], 0);
}

/// PIL: QEMU killed mid-run, by the run's own fault (`kill-ctrl@T` kills
/// the emulator) and from outside as a user would: the plant's command
/// watchdog trips, the amplifiers go off and the rotor lands on the
/// touchdown bearings within the drop's penetration bound, as with the
/// other controller processes.
#[test]
fn killing_qemu_mid_run_trips_the_plant_watchdog_and_lands_the_rotor() {
    let _serial = serial();
    let Some(image) = amb_integration_tests::firmware_image() else {
        return;
    };
    let image = image.display().to_string();
    let landed = |v: &Value| {
        assert_eq!(v["watchdog_trips"], 1, "{v}");
        assert_eq!(v["plant"]["watchdog"]["off_at_end"], true, "{v}");
        assert_eq!(v["touchdown"], true, "{v}");
        assert_eq!(v["levitated"], false, "{v}");
        assert_eq!(v["ctrl"]["qemu_running_at_end"], false, "{v}");
        assert_eq!(v["ctrl"]["uart_closed"], true, "{v}");
        let td = &v["plant"]["touchdown_stats"];
        let pen = td["max_penetration_um"].as_f64().unwrap();
        let bound = td["penetration_bound_um"].as_f64().unwrap();
        assert!(pen > 0.0 && pen < bound, "{pen} um against {bound} um: {v}");
    };
    let v = hil(
        "pil",
        "lockstep",
        "1",
        &["--firmware", &image, "--fault", "kill-ctrl@0.5"],
    );
    let kill = fault(&v, "kill-ctrl");
    assert_eq!(kill["detected"], true, "{v}");
    assert!(kill["detected_after_periods"].as_u64().unwrap() <= 1, "{v}");
    landed(&v);
    // Off from the kill on: 0.5 s of the 1 s run, give or take the tick.
    let off = v["plant"]["watchdog"]["off_ticks"].as_u64().unwrap();
    assert!((4_990..=5_001).contains(&off), "{off}: {v}");

    // From outside: SIGKILL to qemu-system-arm while the rotor floats.
    let child = Command::new(bin_dir().join("amb"))
        .args([
            "hil",
            "--link",
            "pil",
            "--duration",
            "2",
            "--json",
            "--firmware",
            &image,
        ])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let socket = format!("amb-pil-{}.sock", child.id());
    std::thread::sleep(Duration::from_secs(6));
    let k = Command::new("pkill")
        .args(["-KILL", "-f", &socket])
        .status()
        .unwrap();
    assert!(k.success(), "no qemu-system-arm with {socket} to kill");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Exit 1: the rotor touched down with no fault asked for.
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("touched down"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().rev().find(|l| l.starts_with('{')).unwrap();
    let v: Value = serde_json::from_str(line).unwrap();
    landed(&v);
    assert_eq!(v["steps"], 20000, "{v}");
}
