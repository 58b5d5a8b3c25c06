//! SocketCAN on a real vcan, inside the emulated guest (this kernel has no
//! CAN): the link's own socket tests, and the closed loop with foreign and
//! corrupted traffic on the bus.
use std::process::Command;

use amb_integration_tests::{bin_dir, guest, hil, root, run_json, serial};
use amb_signals::e2e::frame_crc;

/// Path of amb-link's unit-test binary (release), built on demand.
fn amb_link_test_binary() -> String {
    let out = Command::new(env!("CARGO"))
        .args([
            "test",
            "--release",
            "-p",
            "amb-link",
            "--lib",
            "--no-run",
            "--message-format=json",
        ])
        .current_dir(root())
        .output()
        .expect("cargo");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["target"]["name"] == "amb_link" && v["profile"]["test"] == true)
        .find_map(|v| v["executable"].as_str().map(String::from))
        .expect("amb-link test executable")
}

#[test]
fn link_socket_tests_and_the_link_conformance_suite_pass_on_a_real_vcan_in_the_guest() {
    let _serial = serial();
    let Some(g) = guest() else { return };
    let bin = amb_link_test_binary();
    let out = Command::new(g)
        .args([&bin, "--test-threads=1", "can::", "conformance::"])
        .current_dir(root())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(
        !text.contains("SKIPPED"),
        "vcan tests skipped inside the guest:\n{text}"
    );
    assert!(
        text.contains("vcan_injected_faults_classic ... ok")
            && text.contains("vcan_injected_faults_fd ... ok")
            && text.contains(
                "vcan_a_controller_joining_after_tick_32767_is_read_right_classic ... ok"
            )
            && text.contains("vcan_a_controller_joining_after_tick_32767_is_read_right_fd ... ok")
            && text.contains("conformance::can_classic ... ok")
            && text.contains("conformance::can_fd ... ok")
            && text.contains("conformance::iceoryx2 ... ok"),
        "{text}"
    );
}

/// A classic sensor frame on the plant's own id 0x100 whose CRC is wrong.
fn corrupt_sensor_frame() -> String {
    let mut f = [0u8, 0x03, 0x10, 0x00, 0x20, 0x00, 0x30, 0x00];
    f[0] = frame_crc(0x100, &f) ^ 0x5a;
    let hex: String = f.iter().map(|b| format!("{b:02X}")).collect();
    format!("100#{hex}")
}

#[test]
fn loop_on_vcan_ignores_foreign_frames_and_rejects_corrupt_ones_without_disturbance() {
    let _serial = serial();
    let Some(g) = guest() else { return };
    let amb = bin_dir().join("amb");
    // During the run: 300 frames on a foreign id and 20 corrupted frames on
    // the sensor id. The trace must not change at all.
    let script = format!(
        "(sleep 4; cangen vcan0 -I 300 -L 8 -g 5 -n 300) & \
         (sleep 4; i=0; while [ $i -lt 20 ]; do cansend vcan0 {bad}; sleep 0.05; i=$((i+1)); done) & \
         {amb} hil --link can --iface vcan0 --mode lockstep --duration 1.5 --json; rc=$?; wait; exit $rc",
        bad = corrupt_sensor_frame(),
        amb = amb.display()
    );
    let v = run_json(Command::new(g).args(["sh", "-c", &script]));
    let clean = hil("inproc", "lockstep", "1.5", &[]);
    let foreign = v["foreign_frames_ignored"].as_u64().unwrap();
    let rejected = v["rejected_frames"].as_u64().unwrap();
    assert!(
        foreign > 0,
        "no foreign frame reached the ends during the run: {v}"
    );
    assert!(
        rejected > 0,
        "no corrupted frame reached the controller during the run: {v}"
    );
    assert_eq!(
        v["ctrl"]["link"]["rejected_crc"].as_u64().unwrap(),
        rejected,
        "{v}"
    );
    assert_eq!(v["late_commands"], 0);
    assert_eq!(
        v["trace_digest"], clean["trace_digest"],
        "the injected traffic disturbed the loop: {v}"
    );
}
