//! The rig attacked from outside, as a hostile user and a failing machine
//! would: a second rig on a taken instance (and on a taken vcan in the
//! guest), the launcher killed with SIGKILL, each process of a real-time
//! pair killed by PID, SIGTERM and SIGINT to the launcher, three pairs at
//! once. Each checks what is guaranteed whatever the machine's load:
//! exit codes, messages, complete records, no files left behind, the same
//! digest as a lone run; never a wall-clock figure.
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use amb_integration_tests::{bin_dir, guest, hil, root, serial};
use serde_json::Value;

/// A claim directory of this test alone, empty.
fn claims(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-attack-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn files_in(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .map(|r| {
            r.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// iceoryx2's files on this machine: node folders and shared memory.
fn iox_files() -> usize {
    let count = |d: &str| std::fs::read_dir(d).map(|r| r.count()).unwrap_or(0);
    let shm = std::fs::read_dir("/dev/shm")
        .map(|r| {
            r.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with("iox2_"))
                .count()
        })
        .unwrap_or(0);
    count("/tmp/iceoryx2/nodes") + count("/tmp/iceoryx2/services") + shm
}

/// `amb hil ARGS --json` started in the background with its own claim dir.
fn start(args: &[&str], claim_dir: &Path) -> Child {
    Command::new(bin_dir().join("amb"))
        .arg("hil")
        .args(args)
        .arg("--json")
        .env("AMB_CLAIM_DIR", claim_dir)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// `amb hil --link iceoryx2 --mode MODE --duration S --instance NAME
/// EXTRA... --json` in the background ([`start`]).
fn iox(mode: &str, duration_s: &str, instance: &str, extra: &[&str], claim_dir: &Path) -> Child {
    let mut a = vec![
        "--link",
        "iceoryx2",
        "--mode",
        mode,
        "--duration",
        duration_s,
    ];
    a.extend(["--instance", instance]);
    a.extend_from_slice(extra);
    start(&a, claim_dir)
}

/// Waits for `child` and returns (exit code, last JSON line, stderr).
fn finish(child: Child) -> (Option<i32>, Value, String) {
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().rev().find(|l| l.starts_with('{'));
    let v = line.map_or(Value::Null, |l| serde_json::from_str(l).unwrap());
    (
        out.status.code(),
        v,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The PIDs of `parent`'s children running `amb-<role>`.
fn child_pid(parent: u32, role: &str) -> Option<i32> {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(30) {
        let out = Command::new("pgrep")
            .args(["-P", &parent.to_string(), "-f", &format!("amb-{role}")])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        if let Some(p) = text.lines().next().and_then(|l| l.trim().parse().ok()) {
            return Some(p);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

fn alive(pid: i32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .unwrap_or_default()
            .contains(") Z ")
}

fn signal(pid: i32, sig: &str) {
    assert!(Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap()
        .success());
}

/// Every line of a trace is whole and numeric; returns (data rows, rows
/// with the amplifiers off at the end, the largest TDB force in them, N).
fn trace_tail(path: &Path) -> (usize, usize, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "the trace ends mid-row");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let off = header
        .iter()
        .position(|h| *h == "amplifiers_off_flag")
        .unwrap();
    let forces: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].ends_with("_normal_force_n"))
        .collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(f.len(), header.len(), "{l}");
            assert!(f.iter().all(|x| x.is_finite()), "{l}");
            f
        })
        .collect();
    let off_at_end = rows.iter().rev().take_while(|r| r[off] == 1.0).count();
    let force = rows
        .iter()
        .rev()
        .take(off_at_end)
        .flat_map(|r| forces.iter().map(move |&i| r[i]))
        .fold(0.0, f64::max);
    (rows.len(), off_at_end, force)
}

/// A lone lockstep run's digest over inproc (the same bits as any link).
fn lone_digest(duration: &str) -> Value {
    hil("inproc", "lockstep", duration, &[])["trace_digest"].clone()
}

#[test]
fn a_second_rig_on_a_taken_instance_is_refused_at_once_and_the_first_is_undisturbed() {
    let _serial = serial();
    let dir = claims("taken");
    let first = iox("lockstep", "30", "taken", &[], &dir);
    let plant = child_pid(first.id(), "plant").expect("the first plant started");
    // The launcher, a plant and a controller started by hand: each refused.
    let t0 = Instant::now();
    let second = iox("lockstep", "1", "taken", &[], &dir);
    let (code, _, err) = finish(second);
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("instance \"taken\" is taken") && err.contains(&format!("PID {}", first.id())),
        "{err}"
    );
    for (bin, role, pid) in [
        ("amb-plant", "plant", Some(plant)),
        ("amb-ctrl", "controller", None),
    ] {
        let out = Command::new(bin_dir().join(bin))
            .args(["--link", "iceoryx2", "--instance", "taken"])
            .env("AMB_CLAIM_DIR", &dir)
            .current_dir(root())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bin}: {err}");
        assert!(err.contains(&format!("its {role} is held by PID")), "{err}");
        if let Some(p) = pid {
            assert!(err.contains(&format!("PID {p}")), "{err}");
        }
    }
    let (code, v, err) = finish(first);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        v["trace_digest"],
        lone_digest("30"),
        "the first run was disturbed: {v}"
    );
    assert_eq!(files_in(&dir), Vec::<String>::new());
}

#[test]
fn bad_instance_names_and_out_of_range_launcher_flags_are_refused_before_any_child_starts() {
    let _serial = serial();
    let dir = claims("flags");
    for (args, want) in [
        (vec!["--instance="], "--instance \"\" is not allowed"),
        (
            vec!["--instance=../../etc"],
            "--instance \"../../etc\" is not allowed",
        ),
        (vec!["--grace=-1"], "--grace -1 is out of range"),
        (vec!["--grace=NaN"], "--grace NaN is out of range"),
        (vec!["--grace=inf"], "--grace inf is out of range"),
        (vec!["--grace=1e300"], "is out of range"),
        (
            vec!["--handshake-timeout=0"],
            "--handshake-timeout 0 is out of range",
        ),
        (vec!["--miswire=x1"], "--miswire"),
        (vec!["--cpu=4096"], "--cpu 4096 is out of range"),
        (
            vec!["--busy-tail-us=100000000"],
            "--busy-tail-us 100000000 is out of range",
        ),
    ] {
        let mut a = vec!["--link", "iceoryx2", "--duration", "1"];
        a.extend(args.iter().copied());
        let (code, _, err) = finish(start(&a, &dir));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        // Refused in the launcher: no child ever ran (a child prints its
        // own name).
        assert!(
            !err.contains("amb-plant:") && !err.contains("amb-ctrl:"),
            "{err}"
        );
    }
    // A 100 kB name is not echoed whole.
    let big = "n".repeat(100_000);
    let (code, _, err) = finish(start(&["--link", "iceoryx2", "--instance", &big], &dir));
    assert_eq!(code, Some(2));
    assert!(err.len() < 1000, "{} bytes of error", err.len());
}

#[test]
fn a_launcher_killed_with_sigkill_takes_its_children_with_it_and_they_land_the_rotor() {
    let _serial = serial();
    let dir = claims("sigkill");
    let trace = dir
        .join("..")
        .join(format!("amb-attack-{}-sigkill.csv", std::process::id()));
    let t = trace.to_str().unwrap();
    let launcher = iox("realtime", "30", "orphan", &["--trace", t], &dir);
    let plant = child_pid(launcher.id(), "plant").unwrap();
    let ctrl = child_pid(launcher.id(), "ctrl").unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    signal(launcher.id() as i32, "KILL");
    let t0 = Instant::now();
    // The children hold the launcher's stderr: it ends when both are gone.
    let (code, _, err) = finish(launcher);
    assert_eq!(code, None, "killed by a signal");
    while (alive(plant) || alive(ctrl)) && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!alive(plant) && !alive(ctrl), "children still running");
    eprintln!(
        "children gone {:?} after the launcher's SIGKILL",
        t0.elapsed()
    );
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
    // The plant landed the rotor before it stopped: the record ends with
    // the amplifiers off and the rotor on its touchdown bearings.
    let (rows, off, force) = trace_tail(&trace);
    assert!(rows > 10_000, "{rows}");
    assert!(off >= 500, "{off} rows with the amplifiers off at the end");
    assert!(force > 10.0, "no TDB contact at the end: {force} N");
    assert_eq!(files_in(&dir), Vec::<String>::new(), "claims left behind");
    let _ = std::fs::remove_file(&trace);
}

/// Kills process `role` of a real-time pair by PID, `n` times, and checks
/// what the launcher reports and leaves.
fn kill_from_outside(role: &str, n: usize) {
    let dir = claims(role);
    let trace = std::env::temp_dir().join(format!("amb-attack-{}-{role}.csv", std::process::id()));
    let instance = format!("victim-{role}");
    for round in 0..n {
        let iox_before = iox_files();
        let launcher = iox(
            "realtime",
            "30",
            &instance,
            &["--trace", trace.to_str().unwrap()],
            &dir,
        );
        let pid = child_pid(launcher.id(), role).unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        signal(pid, "KILL");
        let (code, v, err) = finish(launcher);
        let what = if role == "plant" {
            "plant"
        } else {
            "controller"
        };
        assert_eq!(code, Some(5), "round {round}: {err}");
        assert!(
            err.contains(&format!(
                "the {what} (PID {pid}) was killed by signal 9 (SIGKILL)"
            )),
            "round {round}: {err}"
        );
        assert_eq!(v["died"]["process"], what, "{v}");
        assert_eq!(v["died"]["signal"], 9, "{v}");
        let (rows, _, _) = trace_tail(&trace);
        assert_eq!(v["plant"]["trace_rows"], rows as u64, "{v}");
        if role == "ctrl" {
            // The plant's watchdog switched the amplifiers off, the rotor
            // landed, the plant was stopped with SIGTERM and summed up.
            assert!(v["watchdog_trips"].as_u64().unwrap() >= 1, "{v}");
            assert_eq!(v["touchdown"], true, "{v}");
            assert_eq!(v["plant"]["interrupted"], true, "{v}");
            assert!(v["plant"]["watchdog"]["off_at_end"] == true, "{v}");
            assert_eq!(v["ctrl"], Value::Null, "{v}");
        } else {
            // The controller saw the plant fall silent (its timeout is 20
            // periods), went to its safe state, and was stopped with
            // SIGTERM: its summary is there.
            let silent = &v["ctrl"]["plant_silent"];
            assert!(silent["events"].as_u64().unwrap() >= 1, "{v}");
            assert!(
                silent["first_detected_after_periods"].as_f64().unwrap() >= 20.0,
                "{v}"
            );
            assert!(rows > 1000, "{rows}");
        }
        assert_eq!(
            files_in(&dir),
            Vec::<String>::new(),
            "claims left: round {round}"
        );
        assert!(
            iox_files() <= iox_before,
            "iceoryx2 files left: {} before, {} after",
            iox_before,
            iox_files()
        );
        // The same instance starts again at once.
        let again = iox("lockstep", "0.5", &instance, &[], &dir);
        let (code, v, err) = finish(again);
        assert_eq!(code, Some(0), "{err}");
        assert_eq!(v["levitated"], true, "{v}");
    }
    let _ = std::fs::remove_file(&trace);
}

#[test]
fn a_controller_killed_by_pid_is_reported_with_exit_5_and_the_plant_lands_and_sums_up() {
    let _serial = serial();
    kill_from_outside("ctrl", 3);
}

#[test]
fn a_plant_killed_by_pid_is_reported_with_exit_5_and_the_controller_is_stopped_gently() {
    let _serial = serial();
    kill_from_outside("plant", 3);
}

#[test]
fn sigterm_and_sigint_to_the_launcher_land_the_rotor_and_leave_nothing_behind() {
    let _serial = serial();
    let dir = claims("term");
    let trace = std::env::temp_dir().join(format!("amb-attack-{}-term.csv", std::process::id()));
    for sig in ["TERM", "INT"] {
        let t = trace.to_str().unwrap();
        let launcher = iox("realtime", "30", "polite", &["--trace", t], &dir);
        child_pid(launcher.id(), "plant").unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        signal(launcher.id() as i32, sig);
        let (code, v, err) = finish(launcher);
        // 0, or 1 if the machine's load dropped the rotor before the
        // signal (the summary then counts its ticks on a TDB); the landing
        // after the signal is never judged.
        let dropped = v["plant"]["judged_contact_rows"].as_u64().unwrap() > 0;
        assert_eq!(code, Some(dropped as i32), "SIG{sig}: {err}");
        assert_eq!(v["plant"]["interrupted"], true, "{v}");
        assert_eq!(v["plant"]["landing_ticks"], 500, "{v}");
        let (rows, off, force) = trace_tail(&trace);
        assert_eq!(v["plant"]["trace_rows"], rows as u64);
        assert!(
            off >= 500 && force > 10.0,
            "SIG{sig}: {off} rows off, {force} N"
        );
        assert_eq!(v["ctrl"]["ended_cleanly"], true, "{v}");
        assert_eq!(files_in(&dir), Vec::<String>::new());
    }
    let _ = std::fs::remove_file(&trace);
}

/// Over inproc the plant and the controller are threads of one process: a
/// signal is the plant's to act on (it lands the rotor and sends END), and
/// the controller answers to the end (it once left at the signal, and the
/// run ended with exit 5, "in-process peer has gone", and no summary).
#[test]
fn sigterm_to_an_inproc_run_lands_the_rotor_and_prints_the_summary() {
    let _serial = serial();
    let dir = claims("term-inproc");
    let trace = std::env::temp_dir().join(format!("amb-attack-{}-inproc.csv", std::process::id()));
    for mode in ["realtime", "lockstep"] {
        let t = trace.to_str().unwrap();
        let c = start(
            &[
                "--link",
                "inproc",
                "--mode",
                mode,
                "--duration",
                "600",
                "--trace",
                t,
            ],
            &dir,
        );
        std::thread::sleep(Duration::from_millis(1500));
        signal(c.id() as i32, "TERM");
        let (code, v, err) = finish(c);
        let dropped = v["plant"]["judged_contact_rows"].as_u64().unwrap_or(0) > 0;
        assert_eq!(code, Some(dropped as i32), "{mode}: {err}");
        assert_eq!(v["plant"]["interrupted"], true, "{v}");
        assert_eq!(v["plant"]["landing_ticks"], 500, "{v}");
        assert_eq!(v["ctrl"]["ended_cleanly"], true, "{v}");
        let (rows, off, force) = trace_tail(&trace);
        assert_eq!(v["plant"]["trace_rows"], rows as u64);
        assert!(
            off >= 500 && force > 10.0,
            "{mode}: {off} rows off, {force} N"
        );
    }
    let _ = std::fs::remove_file(&trace);
}

#[test]
fn two_pairs_on_their_own_instances_match_lone_runs_and_a_third_on_a_taken_one_is_refused() {
    let _serial = serial();
    let dir = claims("three");
    let lone = lone_digest("20");
    let a = iox("lockstep", "20", "pair-a", &[], &dir);
    let b = iox("lockstep", "20", "pair-b", &[], &dir);
    child_pid(a.id(), "plant").unwrap();
    child_pid(b.id(), "plant").unwrap();
    let (code, _, err) = finish(iox("lockstep", "1", "pair-a", &[], &dir));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("instance \"pair-a\" is taken"), "{err}");
    for (name, c) in [("pair-a", a), ("pair-b", b)] {
        let (code, v, err) = finish(c);
        assert_eq!(code, Some(0), "{name}: {err}");
        assert_eq!(v["trace_digest"], lone, "{name}: {v}");
        assert_eq!(v["steps"], 200_000);
    }
}

/// `sh -c SCRIPT` in the vcan guest, `script` made from the path of `amb`:
/// its stdout and stderr as text; `None` when the guest is skipped.
fn in_guest(script: impl FnOnce(&str) -> String) -> Option<String> {
    let g = guest()?;
    let amb = bin_dir().join("amb").display().to_string();
    let out = Command::new(g)
        .args(["sh", "-c", &script(&amb)])
        .current_dir(root())
        .output()
        .unwrap();
    Some(format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    ))
}

/// One rig per bus: in the guest, a second pair on the taken vcan0 exits 2
/// at once and the first run's digest is that of a lone run.
#[test]
fn a_second_pair_on_a_taken_vcan_is_refused_in_the_guest() {
    let _serial = serial();
    let Some(text) = in_guest(|amb| {
        format!(
        "{amb} hil --link can --iface vcan0 --mode lockstep --duration 4 --json > /run/first.json 2>/run/first.err & \
         sleep 1; {amb} hil --link can --iface vcan0 --mode lockstep --duration 1 --json; echo \"second exit $?\"; \
         wait $!; echo \"first exit $?\"; tail -n 1 /run/first.json; cat /run/first.err"
    )
    }) else {
        return;
    };
    assert!(text.contains("second exit 2"), "{text}");
    assert!(
        text.contains("CAN interface vcan0 (one rig per bus) is taken"),
        "{text}"
    );
    assert!(text.contains("first exit 0"), "{text}");
    let first: Value = serde_json::from_str(
        text.lines()
            .find(|l| l.starts_with("{\"ctrl"))
            .or_else(|| text.lines().find(|l| l.starts_with('{')))
            .unwrap_or("null"),
    )
    .unwrap();
    assert_eq!(first["trace_digest"], lone_digest("4"), "{text}");
}

/// Two machines on one physical bus, each running a rig with the default
/// ids: emulated in the guest by two launchers on vcan0 with their own
/// claim directories (the claims of one host cannot see the other host's).
/// Each end that reads valid frames on the ids it sends on stops: both
/// launchers exit 5 ("a link failed") and name the bus and the reason,
/// instead of running on with each other's data (before: one exited 0
/// after taking 36 % of its frames for counter errors, the other hung for
/// 60 s and blamed its controller's ids).
#[test]
fn two_rigs_with_the_same_ids_on_one_bus_both_stop_with_a_clear_error_in_the_guest() {
    let _serial = serial();
    let Some(text) = in_guest(|amb| {
        format!(
        "mkdir -p /run/c1 /run/c2; \
         AMB_CLAIM_DIR=/run/c1 {amb} hil --link can --iface vcan0 --mode lockstep --duration 4 --json > /run/a.json 2>/run/a.err & \
         sleep 1; AMB_CLAIM_DIR=/run/c2 {amb} hil --link can --iface vcan0 --mode lockstep --duration 4 --json > /run/b.json 2>/run/b.err; \
         echo \"b exit $?\"; wait $!; echo \"a exit $?\"; echo '--- a'; cat /run/a.err; echo '--- b'; cat /run/b.err"
    )
    }) else {
        return;
    };
    assert!(text.contains("a exit 5"), "{text}");
    assert!(text.contains("b exit 5"), "{text}");
    let (_, errs) = text.split_once("--- a").unwrap_or_else(|| panic!("{text}"));
    let (a, b) = errs.split_once("--- b").unwrap_or_else(|| panic!("{text}"));
    for (who, e) in [("a", a), ("b", b)] {
        assert!(
            e.contains("another rig is on CAN bus vcan0") && e.contains("which this end"),
            "rig {who}: {e}"
        );
        assert!(!e.contains("meanwhile this end received"), "rig {who}: {e}");
    }
}

/// A run that asked for no fault and still ends with its rotor on a
/// touchdown bearing is not a success: a controller too weak to carry the
/// rotor (radial kp a tenth of what the negative stiffness needs) exits 1
/// with the reason, in lockstep, where nothing is left to timing.
#[test]
fn a_run_whose_rotor_touches_down_unasked_exits_1_not_0() {
    let _serial = serial();
    let text = std::fs::read_to_string(root().join("configs/controllers/zhang2023-rigid.toml"))
        .unwrap()
        .replace("kp_a_per_m = 16000.0", "kp_a_per_m = 1600.0");
    let ctrl = std::env::temp_dir().join(format!("amb-attack-{}-weak.toml", std::process::id()));
    std::fs::write(&ctrl, text).unwrap();
    for link in ["inproc", "iceoryx2"] {
        let out = Command::new(bin_dir().join("amb"))
            .args([
                "hil",
                "--link",
                link,
                "--mode",
                "lockstep",
                "--duration",
                "1",
                "--json",
            ])
            .args(["--ctrl", ctrl.to_str().unwrap()])
            .current_dir(root())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{link}: {err}");
        assert!(
            err.contains("the rotor touched down with no fault asked for"),
            "{err}"
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let v: Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
        assert_eq!(v["levitated"], false, "{v}");
        assert!(
            v["plant"]["judged_contact_rows"].as_u64().unwrap() > 0,
            "{v}"
        );
    }
    // The shipped controller on the same rig: 0, no contact.
    let v = hil("inproc", "lockstep", "1", &[]);
    assert_eq!(v["plant"]["judged_contact_rows"], 0, "{v}");
    let _ = std::fs::remove_file(&ctrl);
}

/// Hostile files: a FIFO as a config would block a reader forever,
/// `/dev/zero` would be read until memory runs out, and a rig of 10,000
/// one-element sections would allocate 12.9 GB. Each is refused with exit
/// 2 at once, naming the file and the limit.
#[test]
fn fifos_devices_and_oversized_models_are_refused_before_anything_is_read_or_built() {
    let _serial = serial();
    let dir = claims("files");
    let fifo = dir.join("rig.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let mut huge = std::fs::read_to_string(root().join("configs/rigs/seed001.toml")).unwrap();
    let section = "\n[[shaft.section]]\nlength_m = 0.0001\nouter_diameter_m = 0.02\ninner_diameter_m = 0.0\nmaterial = \"steel\"\nelements = 1\n";
    // Sections appended after the shipped ones (the rig stays valid
    // otherwise): the total is what is refused.
    for _ in 0..10_000 {
        huge.push_str(section);
    }
    let huge_path = dir.join("huge.toml");
    std::fs::write(&huge_path, huge).unwrap();
    for (rig, want) in [
        (fifo.to_str().unwrap(), "not a regular file"),
        ("/dev/zero", "not a regular file"),
        (
            huge_path.to_str().unwrap(),
            "elements in all; allowed 1..=500",
        ),
    ] {
        let t0 = Instant::now();
        let out = Command::new(bin_dir().join("amb"))
            .args(["hil", "--link", "inproc", "--duration", "0.1", "--rig", rig])
            .current_dir(root())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{rig}: {err}");
        assert!(err.contains(want) && err.contains(rig), "{rig}: {err}");
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "{rig}: {:?}",
            t0.elapsed()
        );
    }
    // --rt-priority beyond SCHED_FIFO's 1..=99 is refused, not capped.
    let out = Command::new(bin_dir().join("amb"))
        .args(["hil", "--link", "inproc", "--rt-priority", "150"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("0..=99"));
}

/// A rig whose `name` is a megabyte: the error quoted it whole (1,000,154
/// bytes of stderr). Now a name has 1 ..= 128 characters, the refusal shows
/// its first 40 and its length, and no config error is longer than 2 kB.
#[test]
fn a_1_mb_name_is_refused_and_not_echoed_whole() {
    let dir = claims("bigname");
    let rig = dir.join("big-name.toml");
    let seed = std::fs::read_to_string(root().join("configs/rigs/zhang2023-rigid.toml")).unwrap();
    let body: String = seed
        .lines()
        .filter(|l| !l.starts_with("name"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(
        &rig,
        format!("name = \"{}\"\n{body}", "n".repeat(1_000_000)),
    )
    .unwrap();
    let out = Command::new(bin_dir().join("amb"))
        .args(["sim", "--duration", "0.01", "--rig", rig.to_str().unwrap()])
        .current_dir(root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}", &err[..err.len().min(400)]);
    assert!(err.len() < 2048, "{} bytes of error", err.len());
    assert!(
        err.contains("name: ")
            && err.contains("(1000000 characters) is not a name (allowed: 1 ..= 128"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A plant stopped (SIGSTOP) for 7 s: the controller gives up on it after
/// 5 s of silence, the launcher stops the plant and still prints the
/// summary, naming the controller's exit; exit 5.
#[test]
fn a_plant_stopped_for_7_s_ends_the_run_with_a_summary_and_exit_5() {
    let _serial = serial();
    let dir = claims("sigstop");
    let launcher = iox("realtime", "20", "frozen", &[], &dir);
    let plant = child_pid(launcher.id(), "plant").unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    signal(plant, "STOP");
    std::thread::sleep(Duration::from_secs(7));
    signal(plant, "CONT");
    let (code, v, err) = finish(launcher);
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains("the plant went silent"), "{err}");
    assert_eq!(v["died"]["process"], "controller", "{v}");
    assert_eq!(v["died"]["exit_code"], 5, "{v}");
    assert!(v["steps"].as_u64().unwrap() > 10_000, "{v}");
    assert_eq!(v["plant"]["interrupted"], true, "{v}");
    assert_eq!(files_in(&dir), Vec::<String>::new());
}
