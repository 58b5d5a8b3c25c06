//! Helpers for the cross-process integration tests in this folder: locate the
//! release binaries, run them, parse their JSON.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use serde_json::Value;

/// Serialises the tests of this crate: each boots processes or a guest that
/// want the machine's two cores to themselves (a real-time run beside a
/// booting guest would measure the guest).
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static M: std::sync::Mutex<()> = std::sync::Mutex::new(());
    M.lock().unwrap_or_else(|e| e.into_inner())
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The directory of the release binaries (`$CARGO_TARGET_DIR/release` or
/// `target/release`); panics with the command to run if `amb` is missing.
pub fn bin_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"));
    let dir = target.join("release");
    assert!(
        dir.join("amb").exists() && dir.join("amb-plant").exists() && dir.join("amb-ctrl").exists(),
        "release binaries missing in {}: run `cargo build --release -p amb-cli` first (hil/test does)",
        dir.display()
    );
    dir
}

/// Runs the release binary `bin` with `args` from the workspace root (any
/// exit status): its output and its stderr as text.
pub fn run(bin: &str, args: &[&str]) -> (Output, String) {
    let out = Command::new(bin_dir().join(bin))
        .args(args)
        .current_dir(root())
        .output()
        .expect("spawn");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, stderr)
}

/// Runs `cmd` from the workspace root with `input` on its stdin (stdout and
/// stderr captured), whatever its exit status.
pub fn run_with_stdin(cmd: &mut Command, input: &[u8]) -> Output {
    let mut child = cmd
        .current_dir(root())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {cmd:?}: {e}"));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input)
        .unwrap_or_else(|e| panic!("write stdin of {cmd:?}: {e}"));
    child.wait_with_output().unwrap()
}

/// Runs `amb ARGS...` from the workspace root and parses the last JSON line.
pub fn amb_json(args: &[&str]) -> Value {
    run_json(Command::new(bin_dir().join("amb")).args(args))
}

/// `amb hil --link LINK --mode MODE --duration S --json EXTRA...`.
pub fn hil(link: &str, mode: &str, duration_s: &str, extra: &[&str]) -> Value {
    let mut args = vec![
        "hil",
        "--link",
        link,
        "--mode",
        mode,
        "--duration",
        duration_s,
        "--json",
    ];
    args.extend_from_slice(extra);
    amb_json(&args)
}

/// Runs a command, asserts success, parses the last JSON line of stdout.
pub fn run_json(cmd: &mut Command) -> Value {
    let out = cmd.current_dir(root()).output().expect("spawn");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{cmd:?} failed with {}\nstdout:\n{stdout}\nstderr:\n{stderr}",
        out.status
    );
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .unwrap_or_else(|| panic!("{cmd:?} printed no JSON\nstdout:\n{stdout}\nstderr:\n{stderr}"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("bad JSON from {cmd:?}: {e}: {line}"))
}

/// `hil/vcan-guest`, or `None` (with the reason printed) when the guest is
/// explicitly skipped with `AMB_SKIP_GUEST=1`.
pub fn guest() -> Option<PathBuf> {
    if std::env::var("AMB_SKIP_GUEST").as_deref() == Ok("1") {
        eprintln!("AMB_SKIP_GUEST=1: vcan guest tests skipped");
        return None;
    }
    let g = root().join("hil/vcan-guest");
    assert!(g.exists(), "{} missing", g.display());
    Some(g)
}

/// `hil/vcan-guest amb ARGS...`: `amb` run inside the vcan guest, its last
/// JSON line; `None` when the guest is skipped.
pub fn guest_amb(args: &[&str]) -> Option<Value> {
    let g = guest()?;
    Some(run_json(
        Command::new(g).arg(bin_dir().join("amb")).args(args),
    ))
}

/// `amb hil` over CAN (CAN FD with `fd`) on `vcan0` in lockstep for
/// `duration_s` inside the vcan guest, with `extra` arguments; `None` when
/// the guest is skipped.
pub fn guest_can_lockstep(fd: bool, duration_s: &str, extra: &[&str]) -> Option<Value> {
    let mut args = vec![
        "hil", "--link", "can", "--iface", "vcan0", "--mode", "lockstep",
    ];
    args.extend(["--duration", duration_s, "--json"]);
    args.extend_from_slice(extra);
    if fd {
        args.push("--can-fd");
    }
    guest_amb(&args)
}

/// The numbers of the JSON array `v` (panics on anything else).
pub fn f64s(v: &Value) -> Vec<f64> {
    let a = v.as_array().unwrap_or_else(|| panic!("not an array: {v}"));
    a.iter().map(|x| x.as_f64().unwrap()).collect()
}

/// The Python of the checkers' venv (`hil/install-deps` makes it); panics
/// with what to run if it is missing.
pub fn checker_python() -> PathBuf {
    let p = root().join("hil/.cache/py/bin/python");
    assert!(
        p.exists(),
        "{} missing: run hil/install-deps (it makes the venv with the checkers)",
        p.display()
    );
    p
}

/// The controller firmware image (`crates/amb-firmware`), built once with
/// `cargo build --locked --release --target-dir target` there, or `None`
/// with the reason printed when `qemu-system-arm` or the target
/// thumbv7em-none-eabihf is not on this machine (`hil/install-deps`
/// installs the one, `hil/run-tests` adds the other).
pub fn firmware_image() -> Option<PathBuf> {
    static IMAGE: std::sync::OnceLock<Option<PathBuf>> = std::sync::OnceLock::new();
    IMAGE
        .get_or_init(|| {
            let qemu = Command::new("qemu-system-arm").arg("--version").output();
            if !qemu.is_ok_and(|o| o.status.success()) {
                eprintln!("SKIPPED: qemu-system-arm is not installed (hil/install-deps installs it)");
                return None;
            }
            let targets = Command::new("rustup")
                .args(["target", "list", "--installed"])
                .output();
            if let Ok(t) = &targets {
                if !String::from_utf8_lossy(&t.stdout).contains("thumbv7em-none-eabihf") {
                    eprintln!("SKIPPED: the target thumbv7em-none-eabihf is not installed (rustup target add thumbv7em-none-eabihf; hil/run-tests does it)");
                    return None;
                }
            }
            let dir = root().join("crates/amb-firmware");
            let out = Command::new("cargo")
                .args(["build", "--locked", "--release", "--target-dir", "target"])
                .current_dir(&dir)
                .env_remove("CARGO_TARGET_DIR")
                .output()
                .expect("spawn cargo");
            assert!(
                out.status.success(),
                "building the firmware failed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
            Some(dir.join("target/thumbv7em-none-eabihf/release/amb-firmware"))
        })
        .clone()
}
