//! Processor-in-the-loop: the controller as firmware (`crates/amb-firmware`)
//! in QEMU's `mps2-an386` (a Cortex-M4 with FPU), the plant in this
//! process, the two joined by the emulated UART0 bound to a Unix socket
//! (`-serial unix:PATH`), over which the CAN FD frames travel with their
//! E2E protection ([`amb_link::serial`]).
//!
//! QEMU runs with `-icount shift=0`: the guest's clock advances one
//! nanosecond per instruction, so the firmware's SysTick (25 MHz on the
//! MPS2 models) counts instructions in steps of 40, and the step times it
//! reports are instruction counts, not the host's time. The emulator's time
//! is not real time: PIL runs in lockstep only.
use std::io::Read;
use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use amb_hil::faults::FaultKind;
use amb_hil::trace::{Recorder, TraceSink};
use amb_hil::{plant_loop, summary, Mode};
use amb_link::serial::{DownloadError, SerialPlantEnd};
use amb_signals::serial::{StepStats, CALIB_INSTRUCTIONS};

use crate::args::PlantArgs;
use crate::{refuse, setup, LaunchError, Result};

/// The QEMU machine the firmware is built for.
pub const MACHINE: &str = "mps2-an386";

/// QEMU, killed and reaped when dropped (a failed run leaves no emulator
/// behind), and its socket file removed.
struct Qemu {
    child: Child,
    socket: PathBuf,
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.socket);
    }
}

impl Qemu {
    /// What QEMU printed on stderr (after it exited).
    fn stderr(&mut self) -> String {
        let mut s = String::new();
        if let Some(e) = self.child.stderr.as_mut() {
            let _ = e.read_to_string(&mut s);
        }
        s.trim().to_string()
    }
}

/// Starts QEMU on `image`, its UART0 connected to a socket this process
/// listens on; returns QEMU and the accepted stream.
fn start_qemu(image: &Path) -> Result<(Qemu, std::os::unix::net::UnixStream)> {
    if !image.is_file() {
        refuse!(
            "--firmware {}: no such file (build it: cd crates/amb-firmware && cargo build --release; the image is target/thumbv7em-none-eabihf/release/amb-firmware)",
            image.display()
        );
    }
    let socket = std::env::temp_dir().join(format!("amb-pil-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&socket);
    let listener = UnixListener::bind(&socket)
        .map_err(|e| LaunchError::io(format!("listening on {}", socket.display()), e))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| LaunchError::io("setting the PIL socket non-blocking", e))?;
    let child = Command::new("qemu-system-arm")
        .args(["-machine", MACHINE, "-nographic", "-monitor", "none"])
        .args(["-icount", "shift=0"])
        .arg("-serial")
        .arg(format!("unix:{}", socket.display()))
        .arg("-kernel")
        .arg(image)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            LaunchError::Peer(format!(
                "cannot start qemu-system-arm: {e} (Debian: apt-get install qemu-system-arm; hil/install-deps does it)"
            ))
        })?;
    let mut q = Qemu { child, socket };
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        match listener.accept() {
            Ok((s, _)) => return Ok((q, s)),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(LaunchError::io("accepting QEMU's UART connection", e)),
        }
        if let Ok(Some(st)) = q.child.try_wait() {
            let err = q.stderr();
            return Err(LaunchError::Peer(format!(
                "qemu-system-arm exited ({st}) before connecting its UART: {err}"
            )));
        }
        if Instant::now() > end {
            return Err(LaunchError::Peer(
                "qemu-system-arm did not connect its UART within 20 s".into(),
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs the plant in this process against the firmware in QEMU and returns
/// the run summary (as [`crate::pair::run`] does for the other links).
pub fn run(a: &PlantArgs) -> Result<Value> {
    let image = match &a.firmware {
        Some(f) => f.clone(),
        None => refuse!(
            "--link pil needs --firmware IMAGE (crates/amb-firmware: cargo build --release)"
        ),
    };
    if a.mode != Mode::Lockstep {
        refuse!("--link pil runs in lockstep only: the emulator's time is not real time (drop --mode realtime)");
    }
    if let Some(f) = a
        .common
        .faults
        .iter()
        .find(|f| !matches!(f.kind, FaultKind::KillCtrl | FaultKind::Nan))
    {
        refuse!(
            "--link pil: --fault {f} is not available over PIL (allowed: kill-ctrl@T, which kills QEMU, and nan@T)"
        );
    }
    if a.common.xcp.is_some() {
        refuse!("--link pil: the firmware does not serve XCP (--xcp is for the host controller)");
    }
    amb_hil::signal::install();
    let rig = setup::load_rig(&a.common)?;
    let params = setup::load_ctrl_params(&a.common, &rig)?;
    if params.schedule.len > 0 {
        refuse!(
            "--link pil: {} has a gain schedule, and the firmware has no speed input yet: use a controller without [schedule]",
            a.common.files.ctrl.display()
        );
    }
    let blob = postcard::to_allocvec(&params)
        .map_err(|e| LaunchError::Peer(format!("encoding the controller's parameters: {e}")))?;
    let (mut plant, mut pcfg) = setup::plant_and_loop(a, &rig)?;
    pcfg.handshake_timeout = Duration::from_secs_f64(a.handshake_timeout_s);
    // Nothing is lost on the socket; a resend only covers an emulator that
    // was not scheduled for a while (the host's 5 ms retry saw 6 in 20,000
    // samples).
    pcfg.retry = Duration::from_millis(50);
    let sink = TraceSink::new(setup::levitation_check(&rig), a.trace.as_deref())
        .map_err(|e| LaunchError::io("opening the trace", e))?;
    let (mut qemu, stream) = start_qemu(&image)?;
    let what = format!("QEMU {MACHINE} UART0 ({})", qemu.socket.display());
    let mut link = SerialPlantEnd::new(stream, &what)?;
    // kill-ctrl@T: the plant loop kills QEMU at tick T.
    pcfg.ctrl_pid
        .store(qemu.child.id() as i32, std::sync::atomic::Ordering::Relaxed);
    let t_boot = Instant::now();
    match link.download(&blob, Duration::from_secs(30)) {
        Ok(()) => {}
        Err(DownloadError::Closed) => {
            let _ = qemu.child.wait();
            let err = qemu.stderr();
            return Err(LaunchError::Peer(format!(
                "qemu-system-arm closed the UART before answering the parameter download: {err}"
            )));
        }
        Err(e) => return Err(LaunchError::Peer(e.to_string())),
    }
    let boot_s = t_boot.elapsed().as_secs_f64();
    let capacity = (pcfg.steps as usize).clamp(1024, 1 << 17);
    let (tx, rec) = Recorder::start_forwarding(sink, capacity, None);
    let t0 = Instant::now();
    plant_loop::handshake(&mut link, pcfg.handshake_timeout)
        .map_err(|e| LaunchError::Peer(format!("PIL handshake: {e}")))?;
    let prep = plant_loop::run(&mut plant, &mut link, &pcfg, &tx)
        .map_err(|e| LaunchError::Peer(e.to_string()))?;
    let wall_s = t0.elapsed().as_secs_f64();
    let stats = link
        .await_step_stats(Instant::now() + Duration::from_secs(5))
        .map_err(|e| LaunchError::Peer(e.to_string()))?;
    let t = rec
        .finish()
        .map_err(|e| LaunchError::io("writing the trace", e))?;
    let qemu_alive = matches!(qemu.child.try_wait(), Ok(None));
    let mut p = summary::plant(&prep, &t, "not applied: lockstep");
    p["touchdown_stats"] = summary::touchdown(&rig, &plant.touchdown());
    let c = json!({
        "pid": qemu.child.id(),
        "firmware": image.display().to_string(),
        "machine": MACHINE,
        "qemu_running_at_end": qemu_alive,
        "uart_closed": link.peer_closed(),
        "boot_and_download_s": boot_s,
        // The host controller's counters, as the firmware counted them.
        "samples": stats.map(|s| s.steps),
        "resent_commands": stats.map(|s| s.resent),
        "ended_cleanly": stats.is_some(),
        "state": stats.map(|s| s.state),
        "wall_s": wall_s,
        // The firmware's end of the link, as it reported it (nothing
        // when it did not come to the END sample).
        "link": {
            "rejected": stats.map(|s| s.rejected),
            "malformed_packets": stats.map(|s| s.malformed),
        },
        "step": stats.map(|s| step_json(&s)),
    });
    let mut v = summary::merge("pil", a.mode.as_str(), &p, &c);
    v["faults"] = summary::faults(&a.common.faults, rig.period_s(), &p, &[c]);
    Ok(v)
}

/// The firmware's report as JSON: its counts, and the instructions they
/// stand for (the boot calibration's instructions per SysTick count: 40
/// under `-icount shift=0` at the MPS2's 25 MHz).
pub fn step_json(s: &StepStats) -> Value {
    let per_tick = if s.calib_ticks > 0 {
        f64::from(CALIB_INSTRUCTIONS) / f64::from(s.calib_ticks)
    } else {
        f64::NAN
    };
    let mean = |total: u64| {
        if s.steps > 0 {
            total as f64 / f64::from(s.steps)
        } else {
            f64::NAN
        }
    };
    let instr = |ticks: f64| (ticks * per_tick).round();
    json!({
        "steps": s.steps,
        "resent": s.resent,
        "state": s.state,
        "calib_ticks": s.calib_ticks,
        "instructions_per_tick": per_tick,
        "step_instructions": {
            "mean": instr(mean(s.step_ticks_total)),
            "min": instr(f64::from(s.step_ticks_min)),
            "max": instr(f64::from(s.step_ticks_max)),
        },
        "sample_instructions": {
            "mean": instr(mean(s.sample_ticks_total)),
            "max": instr(f64::from(s.sample_ticks_max)),
        },
        "stack_peak_bytes": s.stack_peak_bytes,
        "malformed_packets": s.malformed,
        "rejected_frames": s.rejected,
    })
}
