//! Board profiles over a real vcan in the guest: one controller binary
//! levitates the emulated board of each profile (classic CAN on vcan0, CAN
//! FD with 29-bit ids and Motorola signals on vcan1) without a rebuild; a
//! controller on one profile against a board on another does not, and the
//! counters say why; the `amb board` bring-up tools against the emulator.
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::SystemTime;

use amb_integration_tests::{bin_dir, guest, hil, root, run_json, serial};
use serde_json::Value;

const C1K: &str = "configs/boards/controllers/zhang2023-rigid-1khz.toml";
const C3K: &str = "configs/boards/controllers/zhang2023-rigid-3khz.toml";

/// Path, modification time and content hash of a binary.
fn identity(p: &Path) -> (PathBuf, SystemTime, u64) {
    let bytes = std::fs::read(p).unwrap();
    let mut h = std::collections::hash_map::DefaultHasher::new();
    bytes.hash(&mut h);
    (
        p.canonicalize().unwrap(),
        std::fs::metadata(p).unwrap().modified().unwrap(),
        h.finish(),
    )
}

fn guest_hil(iface: &str, board: &str, ctrl: &str, vcans: &str) -> Option<Value> {
    let g = guest()?;
    Some(run_json(
        Command::new(g)
            .env("AMB_GUEST_VCAN", vcans)
            .arg(bin_dir().join("amb"))
            .args([
                "hil",
                "--link",
                "can",
                "--board",
                board,
                "--iface",
                iface,
                "--ctrl",
                ctrl,
                "--duration",
                "1.0",
                "--json",
            ]),
    ))
}

fn assert_board_levitated(v: &Value, steps: u64, link: &str) {
    assert_eq!(v["link"], link, "{v}");
    assert_eq!(v["levitated"], true, "{v}");
    assert_eq!(v["steps"], steps, "{v}");
    for axis in ["x1", "y1", "x2", "y2", "z"] {
        let d = v["max_abs_displacement_um"][axis].as_f64().unwrap();
        assert!(
            d.is_finite() && d < 30.0,
            "axis {axis}: {d} um after settling"
        );
    }
    // Lifted from the touchdown bearings, not started centred.
    assert_eq!(v["touchdown"], true, "{v}");
    let b = &v["board"];
    assert!(b["samples_sent"].as_u64().unwrap() >= steps, "{b}");
    assert!(b["commands_received"].as_u64().unwrap() >= steps, "{b}");
    for k in [
        "rejected_frames",
        "rejected_over_limit_or_range",
        "foreign_ignored",
        "watchdog_trips",
    ] {
        assert_eq!(b[k], 0, "board {k}: {b}");
    }
    assert_eq!(v["ctrl"]["link"]["rejected"], 0, "{v}");
    assert_eq!(v["ctrl_board"]["commands_clamped"], 0, "{v}");
    assert!(v["ctrl"]["board_status"]["received"].as_u64().unwrap() > 0);
    assert!(v["plant"]["ctrl_heartbeat"]["received"].as_u64().unwrap() > 0);
}

#[test]
fn one_controller_binary_levitates_both_board_profiles_on_vcan0_and_vcan1() {
    let _serial = serial();
    let bins: Vec<PathBuf> = ["amb", "amb-plant", "amb-ctrl"]
        .iter()
        .map(|b| bin_dir().join(b))
        .collect();
    let before: Vec<_> = bins.iter().map(|b| identity(b)).collect();
    // The host's in-process run of each board: the guest's CAN runs must
    // give the same trace bit for bit.
    let ref_c = hil(
        "inproc",
        "lockstep",
        "1.0",
        &["--board", "amb-ref-classic", "--ctrl", C1K],
    );
    let ref_f = hil(
        "inproc",
        "lockstep",
        "1.0",
        &["--board", "amb-ref-fd", "--ctrl", C3K],
    );
    assert_ne!(ref_c["trace_digest"], ref_f["trace_digest"]);
    let Some(c) = guest_hil("vcan0", "amb-ref-classic", C1K, "vcan0") else {
        return;
    };
    let between: Vec<_> = bins.iter().map(|b| identity(b)).collect();
    assert_eq!(before, between, "the binaries changed between the runs");
    let f = guest_hil("vcan1", "amb-ref-fd", C3K, "vcan0 vcan1").unwrap();
    let after: Vec<_> = bins.iter().map(|b| identity(b)).collect();
    assert_eq!(before, after, "the binaries changed between the runs");

    assert_board_levitated(&c, 1000, "can");
    assert_eq!(c["board"]["bus"], "classic");
    assert_eq!(c["trace_digest"], ref_c["trace_digest"], "{c}");
    assert_board_levitated(&f, 3000, "canfd");
    assert_eq!(f["board"]["bus"], "fd");
    assert_eq!(f["trace_digest"], ref_f["trace_digest"], "{f}");
    eprintln!(
        "classic: digest {} peak after 0.2 s {}; fd: digest {} peak {}",
        c["trace_digest"],
        c["max_abs_displacement_um"],
        f["trace_digest"],
        f["max_abs_displacement_um"]
    );
}

/// The number that follows the first `word` in `e` (0 if none).
fn count_after(e: &str, word: &str) -> u64 {
    e.split(word)
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

#[test]
fn a_controller_on_another_profile_does_not_levitate_the_board_and_the_counters_say_why() {
    let _serial = serial();
    let Some(g) = guest() else { return };
    let b = bin_dir();
    let be = std::env::temp_dir().join(format!("amb-board-be-{}", std::process::id()));
    std::fs::create_dir_all(&be).unwrap();
    // The classic profile with Motorola byte order: same ids and data ids.
    let text = std::fs::read_to_string(root().join("configs/boards/amb-ref-classic.toml"))
        .unwrap()
        .replace("byte_order = \"little\"", "byte_order = \"big\"");
    // In the target directory: the guest sees it (its /tmp is a snapshot).
    let dir = bin_dir().join("board-test");
    std::fs::create_dir_all(&dir).unwrap();
    let be_file = dir.join("classic-big-endian.toml");
    std::fs::write(&be_file, text).unwrap();
    let script = format!(
        r#"
B={b}
# 1: controller on amb-ref-classic, board on amb-ref-fd: other ids.
$B/amb-ctrl --link can --board amb-ref-classic --iface vcan0 --ctrl {C1K} >/dev/null 2>&1 & c=$!
$B/amb-plant --link can --board amb-ref-fd --iface vcan0 --ctrl {C3K} --duration 0.3 --handshake-timeout 2 >/dev/null 2>/run/p1.err
echo "P1RC $?"; kill -9 $c; wait $c 2>/dev/null
echo "P1ERR $(cat /run/p1.err)"
# 2: controller big-endian, board little-endian: same ids.
$B/amb-ctrl --link can --board {be} --iface vcan0 --ctrl {C1K} >/dev/null 2>/run/c2.err & c=$!
$B/amb-plant --link can --board amb-ref-classic --iface vcan0 --ctrl {C1K} --duration 0.3 >/run/p2.json 2>/dev/null
echo "P2RC $?"; wait $c; echo "C2RC $?"
echo "P2 $(tail -n 1 /run/p2.json)"
echo "C2ERR $(cat /run/c2.err)"
"#,
        b = b.display(),
        be = be_file.display()
    );
    let out = Command::new(g)
        .args(["sh", "-c", &script])
        .current_dir(root())
        .output()
        .unwrap();
    let so = String::from_utf8_lossy(&out.stdout);
    let line = |tag: &str| {
        so.lines()
            .find_map(|l| l.strip_prefix(tag))
            .unwrap_or_else(|| panic!("no {tag} in {so}"))
            .trim()
            .to_string()
    };
    // Other ids: the board never hears a command it owns; exit code 5,
    // the other process did not answer.
    assert_eq!(line("P1RC "), "5", "{so}");
    let e = line("P1ERR ");
    assert!(e.contains("no controller answered"), "{e}");
    let foreign = count_after(&e, "received ");
    assert!(
        foreign > 0 && e.contains("(foreign)") && e.contains("rejected 0"),
        "{e}"
    );
    // Wrong byte order: the CRC cannot tell (same data ids, the CRC is over
    // the bytes as sent), the tick nibble can: a later frame carries the low
    // nibble of the tick as sent, the first frame's tick field read in the
    // other byte order has another one, so the frames of a message do not
    // join (only where the two nibbles happen to agree). Nothing levitates,
    // and the controller says why it heard no messages.
    assert_eq!(line("P2RC "), "0", "{so}");
    let p: Value = serde_json::from_str(&line("P2 ")).unwrap();
    assert_eq!(p["levitated"], false, "{p}");
    assert!(p["max_abs_displacement_um"]["x1"].as_f64().unwrap() > 100.0);
    assert_eq!(p["board"]["rejected_frames"], 0, "{p}");
    assert_eq!(line("C2RC "), "5", "{so}");
    let e = line("C2ERR ");
    assert!(
        e.contains("rejected 0")
            && e.contains("do not join into messages")
            && e.contains("byte order"),
        "{e}"
    );
    let discarded = count_after(&e, "discarded ");
    assert!(discarded > 200, "the plant's 300 samples came apart: {e}");
    let _ = std::fs::remove_dir_all(&be);
}

#[test]
fn board_bring_up_tools_against_the_emulated_board() {
    let _serial = serial();
    let Some(g) = guest() else { return };
    let b = bin_dir();
    let script = format!(
        r#"
B={b}
C={C1K}
emu() {{ $B/amb-plant --link can --board amb-ref-classic --iface vcan0 --ctrl $C --duration 30 "$@" >/dev/null 2>&1 & E=$!; }}
stop() {{ kill -9 $E 2>/dev/null; wait $E 2>/dev/null; }}
run() {{ tag=$1; shift; o=$("$@"); r=$?; echo "$tag $o RC $r"; }}
run CHECK0 $B/amb board check --board amb-ref-classic --iface vcan0 --json
run CHECK1 $B/amb board check --board amb-ref-fd --iface vcan1 --json
run CHECKX $B/amb board check --board amb-ref-fd --iface can7 --json
emu; run SENS $B/amb board sensors --board amb-ref-classic --iface vcan0 --seconds 0.2 --json; stop
emu; run LEV $B/amb board levitate --board amb-ref-classic --iface vcan0 --ctrl $C --gain-scale 0.9 --ramp-scale 0.5 --hold-s 0.3 --json; stop
emu; run CPULSE $B/amb board pulse --board amb-ref-classic --iface vcan0 --ctrl $C --duration-ms 4 --gain-scale 0.9 --json; stop
F=configs/boards/controllers/zhang2023-rigid-3khz.toml
emufd() {{ $B/amb-plant --link can --board amb-ref-fd --iface vcan1 --ctrl $F --duration 30 "$@" >/dev/null 2>&1 & E=$!; }}
emufd; run PULSE $B/amb board pulse --board amb-ref-fd --iface vcan1 --ctrl $F --duration-ms 3 --json; stop
emufd --miswire x1; run PULSEM $B/amb board pulse --board amb-ref-fd --iface vcan1 --ctrl $F --duration-ms 3 --json; stop
$B/amb hil --link can --board amb-ref-classic --iface vcan0 --ctrl $C --duration 3 --json >/dev/null 2>&1 & H=$!
sleep 1; run LOAD $B/amb board load --board amb-ref-classic --iface vcan0 --seconds 1.5 --json; wait $H
"#,
        b = b.display()
    );
    let t0 = std::time::Instant::now();
    let out = Command::new(g)
        .env("AMB_GUEST_VCAN", "vcan0 vcan1")
        .args(["sh", "-c", &script])
        .current_dir(root())
        .output()
        .unwrap();
    eprintln!("guest: {:.1} s", t0.elapsed().as_secs_f64());
    let so = String::from_utf8_lossy(&out.stdout).to_string();
    for l in so.lines() {
        if let Some(p) = l.strip_prefix("PULSE").and_then(|p| p.split_once(' ')) {
            let p = p.1;
            eprintln!("pulse: {p}");
        }
    }
    let get = |tag: &str| -> (Value, String) {
        let l = so
            .lines()
            .find_map(|l| l.strip_prefix(tag))
            .unwrap_or_else(|| panic!("no {tag} in {so}"));
        let (j, rc) = l.rsplit_once(" RC ").unwrap();
        (
            serde_json::from_str(j.trim()).unwrap_or_else(|e| panic!("{tag}: {e}: {j}")),
            rc.trim().to_string(),
        )
    };
    let (c0, rc) = get("CHECK0 ");
    assert_eq!(
        (c0["pass"].clone(), rc.as_str()),
        (Value::Bool(true), "0"),
        "{c0}"
    );
    assert_eq!(c0["virtual"], true);
    let (c1, rc) = get("CHECK1 ");
    assert_eq!(
        (c1["pass"].clone(), rc.as_str()),
        (Value::Bool(true), "0"),
        "{c1}"
    );
    let (cx, rc) = get("CHECKX ");
    assert_eq!(
        (cx["pass"].clone(), rc.as_str()),
        (Value::Bool(false), "1"),
        "{cx}"
    );
    assert!(cx["checks"][0]["detail"]
        .as_str()
        .unwrap()
        .contains("does not exist"));

    let (s, rc) = get("SENS ");
    assert_eq!(rc, "0", "{s}");
    assert_eq!(s["samples"], 200);
    for (axis, want) in [("x1", -125.0), ("x2", -125.0), ("y1", 0.0), ("z", 0.0)] {
        let m = s["axes"][axis]["mean_um"].as_f64().unwrap();
        assert!(
            (m - want).abs() < 2.0,
            "{axis}: {m} um resting, want {want}"
        );
    }
    assert_eq!(s["link"]["rejected"], 0);

    let (l, rc) = get("LEV ");
    assert_eq!(rc, "0", "{l}");
    assert_eq!(l["levitated"], true);
    assert_eq!(l["landed"], true);
    for axis in ["x1", "x2"] {
        let a = &l["axes"][axis];
        assert!(a["hold"]["max_um"].as_f64().unwrap().abs() < 10.0, "{a}");
        assert!(a["landed_um"].as_f64().unwrap() < -100.0, "landed: {a}");
    }

    // Sign and scale of every axis of the FD board (3 kHz loop), the pulse
    // on top of the running controller: the check passes within 0.5x ..=
    // 2x of the linearised closed loop's prediction; measured 0.98-1.02,
    // so the prediction itself is held to 10 %.
    let (p, rc) = get("PULSE ");
    assert_eq!(rc, "0", "{p}");
    for axis in ["x1", "y1", "x2", "y2", "z"] {
        let a = &p["axes"][axis];
        assert_eq!(a["pass"], true, "{axis}: {a}");
        let r = a["ratio"].as_f64().unwrap();
        assert!((0.9..=1.1).contains(&r), "{axis}: ratio {r}");
    }
    // The same on the classic board (1 kHz loop, conservative gains):
    // measured 0.98-1.01 with its lead-lag tuning (the PID before it,
    // zone D by the model, failed x2 and y2 here).
    let (p, rc) = get("CPULSE ");
    assert_eq!(rc, "0", "{p}");
    for axis in ["x1", "y1", "x2", "y2", "z"] {
        let r = p["axes"][axis]["ratio"].as_f64().unwrap();
        assert!((0.9..=1.1).contains(&r), "classic {axis}: ratio {r}");
    }
    // A mirrored x1 axis (sensor and coil pair reversed: the controller
    // still levitates): the check fails x1 only, on its resting position.
    let (p, rc) = get("PULSEM ");
    assert_eq!(rc, "1", "{p}");
    assert_eq!(p["axes"]["x1"]["pass"], false, "{p}");
    assert_eq!(p["axes"]["x1"]["rest_ok"], false, "{p}");
    for axis in ["y1", "x2", "y2", "z"] {
        assert_eq!(p["axes"][axis]["pass"], true, "{axis}: {p}");
    }

    let (ld, rc) = get("LOAD ");
    assert_eq!(rc, "0", "{ld}");
    let at = ld["load_at_loop_rate_percent"].as_f64().unwrap();
    let computed = ld["profile_load_percent"].as_f64().unwrap();
    // 6 frames of 135 bits per 1 ms period, and a 135-bit status frame from
    // each side every 10 ms: 837 us per 1000 us.
    assert!((computed - 83.7).abs() < 1e-6, "{ld}");
    // The measured frame mix (6 frames per sample plus the status frames)
    // at the board's rate: the computed figure, to the status frames that
    // fell inside or outside the listening window.
    assert!((at - computed).abs() < 2.0, "{ld}");
    assert!(ld["ids"].as_array().unwrap().len() >= 8, "{ld}");
}
