//! Starting, supervising and stopping the plant/controller pair: two
//! threads over the in-process link, or two processes (`amb-plant`,
//! `amb-ctrl`) over iceoryx2 or SocketCAN, with process faults (kill and
//! restart of the controller) and signals passed on to the plant.
use std::io::Read;
use std::os::unix::process::ExitStatusExt;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use amb_hil::faults::FaultKind;
use amb_hil::trace::{Recorder, TraceSink};
use amb_hil::{sim, summary, Mode};

use crate::args::{CommonArgs, LinkKind, PlantArgs};
use crate::error::ExitKind;
use crate::{refuse, setup, LaunchError, Result};

/// A run of the pair: the plant's run specification, and how long past
/// the expected end the pair may take before it is killed.
#[derive(Clone, Debug)]
pub struct PairSpec {
    /// What the plant runs (files, link, mode, duration, faults, trace).
    pub run: PlantArgs,
    /// Kill the pair if it has not finished this long after the expected
    /// end, s (> 0).
    pub grace_s: f64,
}

/// Runs the pair as `spec` says and returns the merged run summary
/// (`link`, `mode`, `steps`, `levitated`, `trace_digest`, `plant`, `ctrl`,
/// `faults`, ...). A run stopped by the blow-up guard returns its summary
/// with `plant.blow_up` set: see [`blow_up`].
pub fn run(spec: &PairSpec) -> Result<Value> {
    match spec.run.common.link {
        LinkKind::Inproc => run_inproc(&spec.run),
        LinkKind::Pil => crate::pil::run(&spec.run),
        _ => run_two_processes(spec),
    }
}

/// The blow-up record of a run summary, if the plant stopped on one.
pub fn blow_up(summary: &Value) -> Option<&Value> {
    let b = &summary["plant"]["blow_up"];
    (!b.is_null()).then_some(b)
}

/// Two threads of this process over the in-process link.
fn run_inproc(a: &PlantArgs) -> Result<Value> {
    amb_hil::signal::install();
    setup::check_cpu(&a.common)?;
    let rig = setup::load_rig(&a.common)?;
    let ctrl = setup::load_ctrl(&a.common, &rig)?;
    let (mut plant, mut pcfg) = setup::plant_and_loop(a, &rig)?;
    let mut ccfg = setup::ctrl_loop_config(a.mode, &rig, &ctrl);
    // A signal is the plant's to act on: it lands the rotor and ends the
    // run with END, which the controller thread answers to the end.
    ccfg.stop_on_signal = false;
    let sink = TraceSink::new(setup::levitation_check(&rig), a.trace.as_deref())
        .map_err(|e| LaunchError::io("opening the trace", e))?;
    // A fresh instance per run unless one was asked for: two runs never collide.
    let instance = if a.common.instance == "default" {
        format!("hil-{}", std::process::id())
    } else {
        a.common.instance.clone()
    };
    crate::claim::check_instance(&instance)?;
    let capacity = (pcfg.steps as usize).clamp(1024, 1 << 17);
    let plive = crate::live::start_plant(a, &rig, a.mode, &instance, capacity, &mut pcfg)?;
    let clive = crate::live::start_ctrl(&a.common, &rig, &ctrl, &instance, &mut ccfg)?;
    let (tx, rec) = Recorder::start_forwarding(sink, capacity, plive.as_ref().map(|l| l.queue()));
    let (pcpu, ccpu) = setup::pair_cpus(&a.common);
    let rt = setup::rt_setup_on(a.mode, &a.common, pcpu);
    let crt = setup::rt_request(a.mode, &a.common, ccpu);
    let r = sim::run_inproc(&mut plant, ctrl, &pcfg, &ccfg, crt, &tx);
    let t = rec
        .finish()
        .map_err(|e| LaunchError::io("writing the trace", e))?;
    let plive = crate::live::finish_plant(plive, r.as_ref().ok().map(|(p, _, _)| p))?;
    let clive = crate::live::finish_ctrl(clive, r.as_ref().ok().map(|(_, c, _)| c));
    let (prep, crep, crt) = r.map_err(LaunchError::Peer)?;
    let mut p = summary::plant(&prep, &t, &rt);
    p["touchdown_stats"] = summary::touchdown(&rig, &plant.touchdown());
    if let Some(l) = &plive {
        p["live"] = crate::live::plant_json(l);
    }
    let mut c = summary::ctrl(&crep, &setup::rt_text(crt));
    if let Some(l) = &clive {
        c["live"] = crate::live::ctrl_json(l);
    }
    let mut v = summary::merge("inproc", a.mode.as_str(), &p, &c);
    v["faults"] = summary::faults(&a.common.faults, rig.period_s(), &p, &[c]);
    Ok(v)
}

/// The command that starts process `role` (`plant` or `ctrl`): the
/// `amb-<role>` binary next to the running executable, or else the running
/// executable's own `<role>` subcommand (the same code), so `cargo run --bin
/// amb -- hil` works too.
fn process_command(role: &str) -> Result<Command> {
    let exe = std::env::current_exe()
        .map_err(|e| LaunchError::io("locating the running executable", e))?;
    let sibling = exe.with_file_name(format!("amb-{role}"));
    Ok(if sibling.exists() {
        Command::new(sibling)
    } else {
        let mut c = Command::new(exe);
        c.arg(role);
        c
    })
}

/// The command-line arguments that give a child process the same files,
/// link, instance and mode.
pub fn child_args(c: &CommonArgs, mode: Option<Mode>, instance: &str) -> Vec<String> {
    let mut v = vec![
        "--rig".into(),
        c.files.rig.display().to_string(),
        "--ctrl".into(),
        c.files.ctrl.display().to_string(),
        "--can-config".into(),
        c.can_config.display().to_string(),
        "--link".into(),
        c.link.as_str().into(),
        "--iface".into(),
        c.iface.clone(),
        "--instance".into(),
        instance.into(),
        "--rt-priority".into(),
        c.rt_priority.to_string(),
        "--telemetry-every".into(),
        c.telemetry_every.to_string(),
    ];
    if let Some(m) = mode {
        v.extend(["--mode".into(), m.as_str().into()]);
    }
    if c.can_fd {
        v.push("--can-fd".into());
    }
    if let Some(b) = &c.board {
        v.push("--board".into());
        v.push(b.display().to_string());
    }
    if let Some(m) = &c.motion {
        v.push("--motion".into());
        v.push(m.display().to_string());
    }
    if let Some(r) = c.rate_hz {
        v.push("--rate".into());
        v.push(r.to_string());
    }
    if let Some(x) = &c.xcp {
        v.push("--xcp".into());
        v.push(x.to_string());
    }
    v
}

/// The longest `--grace`, s (a day).
pub const MAX_GRACE_S: f64 = 86_400.0;

/// Checks the flags and configs of a two-process run in this process
/// first, before any child starts: one clear error instead of one per
/// child, and no child left behind by a refusal.
fn precheck(spec: &PairSpec) -> Result<amb_plant::RigParams> {
    let a = &spec.run;
    if !(spec.grace_s > 0.0 && spec.grace_s <= MAX_GRACE_S) {
        refuse!(
            "--grace {} is out of range (allowed > 0 ..= {MAX_GRACE_S} s)",
            spec.grace_s
        );
    }
    crate::claim::check_instance(&a.common.instance)?;
    setup::check_cpu(&a.common)?;
    if !(a.handshake_timeout_s > 0.0 && a.handshake_timeout_s <= 3600.0) {
        refuse!(
            "--handshake-timeout {} is out of range (allowed > 0 ..= 3600 s)",
            a.handshake_timeout_s
        );
    }
    let profile = setup::board_profile(&a.common)?;
    amb_board::emulator::miswire_mask(&a.miswire, profile.is_some())?;
    let rig = setup::load_rig(&a.common)?;
    setup::load_ctrl(&a.common, &rig)?;
    setup::build_plant(&a.common, &rig)?;
    setup::plant_loop_config(a.mode, &rig, a.duration, a.common.busy_tail_us)?;
    if a.common.link == LinkKind::Can {
        crate::can::layout(&a.common)?;
    }
    crate::can::check_bus_load(&a.common, a.mode, rig.exchange_rate_hz)?;
    setup::check_faults(&a.common, a.duration)?;
    crate::live::check(a)?;
    Ok(rig)
}

/// SIGTERM to a child: it flushes its records and prints its summary.
fn term(c: &Child) {
    // SAFETY: kill(2) on a child's pid.
    unsafe {
        libc::kill(c.id() as i32, libc::SIGTERM);
    }
}

/// The name of signal `n` (`SIGKILL`), or `signal N`.
fn signal_name(n: i32) -> String {
    let names = [
        (libc::SIGHUP, "SIGHUP"),
        (libc::SIGINT, "SIGINT"),
        (libc::SIGQUIT, "SIGQUIT"),
        (libc::SIGILL, "SIGILL"),
        (libc::SIGABRT, "SIGABRT"),
        (libc::SIGBUS, "SIGBUS"),
        (libc::SIGFPE, "SIGFPE"),
        (libc::SIGKILL, "SIGKILL"),
        (libc::SIGSEGV, "SIGSEGV"),
        (libc::SIGPIPE, "SIGPIPE"),
        (libc::SIGTERM, "SIGTERM"),
    ];
    names
        .iter()
        .find(|(k, _)| *k == n)
        .map_or_else(|| format!("signal {n}"), |(_, s)| s.to_string())
}

/// How a child ended, in words: `was killed by signal 9 (SIGKILL)`,
/// `exited with code 5`.
fn how(st: &ExitStatus) -> String {
    match (st.signal(), st.code()) {
        (Some(n), _) => format!("was killed by signal {n} ({})", signal_name(n)),
        (None, Some(c)) => format!("exited with code {c}"),
        _ => st.to_string(),
    }
}

/// Cuts a trace written by a process that was killed to its last whole
/// line; returns the number of data rows (lines after the header).
fn whole_lines(path: &std::path::Path) -> Result<u64> {
    let text = match std::fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(LaunchError::io(format!("reading {}", path.display()), e)),
    };
    let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if keep < text.len() {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .and_then(|f| f.set_len(keep as u64));
        f.map_err(|e| LaunchError::io(format!("cutting {}", path.display()), e))?;
    }
    let lines = text[..keep].iter().filter(|&&b| b == b'\n').count() as u64;
    Ok(lines.saturating_sub(1))
}

/// The process that died in a run summary, if one did: `{process, pid,
/// how, signal, exit_code}`; the run's exit code is then
/// [`ExitKind::PeerOrLink`].
pub fn died(summary: &Value) -> Option<&Value> {
    let d = &summary["died"];
    (!d.is_null()).then_some(d)
}

/// What a finished run's summary means for its exit code, beyond "ok":
/// a blow-up (3), a process that died (5), or a run that asked for no
/// fault and still had its rotor on a touchdown bearing after settling
/// (1: the machine's load is more than the loop tolerates, the rotor
/// dropped although nobody asked for it; short watchdog trips that the
/// rotor rides through are counted, not failed). `None`: ok.
pub fn verdict(spec: &PairSpec, summary: &Value) -> Option<(ExitKind, String)> {
    if let Some(b) = blow_up(summary) {
        return Some((
            ExitKind::BlowUp,
            format!(
                "the run stopped on a numerical blow-up at t = {} s (tick {}); the state before and at it is in the summary's plant.blow_up",
                b["time_s"], b["tick"]
            ),
        ));
    }
    if let Some(d) = died(summary) {
        return Some((
            ExitKind::PeerOrLink,
            format!(
                "the {} (PID {}) {}; the other process was stopped with SIGTERM and the summary has what it recorded",
                d["process"].as_str().unwrap_or("?"),
                d["pid"],
                d["how"].as_str().unwrap_or("?"),
            ),
        ));
    }
    let contact = summary["plant"]["judged_contact_rows"]
        .as_u64()
        .unwrap_or(0);
    if spec.run.common.faults.is_empty() && contact > 0 {
        return Some((
            ExitKind::CriteriaFailed,
            format!(
                "the rotor touched down with no fault asked for: {contact} ticks on a touchdown bearing after settling (watchdog trips {}, longest spell off {} ticks, {} late commands, {} overruns); the controller's commands did not come in time, the machine is too loaded for this rate (docs/timing.md)",
                summary["watchdog_trips"],
                summary["plant"]["watchdog"]["longest_off_ticks"],
                summary["late_commands"],
                summary["overruns"]
            ),
        ));
    }
    None
}

/// The last JSON line of a child's stdout.
fn last_json(s: &str, who: &str) -> Result<Value> {
    let line = s
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .unwrap_or("");
    serde_json::from_str(line)
        .map_err(|_| LaunchError::Peer(format!("{who} printed no JSON summary: {s:?}")))
}

/// Two processes over iceoryx2 or SocketCAN.
fn run_two_processes(spec: &PairSpec) -> Result<Value> {
    let a = &spec.run;
    let rig = precheck(spec)?;
    let faults = &a.common.faults;
    // A fresh instance per run unless one was asked for: two runs never collide.
    let instance = if a.common.instance == "default" {
        format!("hil-{}", std::process::id())
    } else {
        a.common.instance.clone()
    };
    // One rig per instance (and per CAN interface): refused here, before
    // anything starts, if another run holds it.
    let key = crate::claim::key(&a.common, &instance);
    let _claim = key
        .as_deref()
        .map(|k| crate::claim::Claim::take(k, crate::claim::Role::Rig, "amb hil"))
        .transpose()?;
    let me = std::process::id().to_string();
    let mut cargs = child_args(&a.common, Some(a.mode), &instance);
    for f in faults {
        cargs.extend(["--fault".into(), f.to_string()]);
    }
    let mut pargs = cargs.clone();
    let (pcpu, ccpu) = setup::pair_cpus(&a.common);
    if let Some(c) = pcpu {
        pargs.extend(["--cpu".into(), c.to_string()]);
    }
    if let Some(c) = ccpu {
        cargs.extend(["--cpu".into(), c.to_string()]);
    }
    pargs.extend(["--duration".into(), a.duration.to_string()]);
    pargs.extend(["--busy-tail-us".into(), a.common.busy_tail_us.to_string()]);
    if let Some(t) = &a.trace {
        pargs.extend(["--trace".into(), t.display().to_string()]);
    }
    if !a.miswire.is_empty() {
        pargs.extend(["--miswire".into(), a.miswire.join(",")]);
    }
    pargs.extend(crate::live::plant_args(a));
    pargs.extend([
        "--handshake-timeout".into(),
        a.handshake_timeout_s.to_string(),
    ]);
    let spawn_ctrl = || -> Result<Child> {
        process_command("ctrl")?
            .args(&cargs)
            .env(crate::parent::LAUNCHER_PID_ENV, &me)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| LaunchError::io("starting amb-ctrl", e))
    };
    let mut ctrls = vec![spawn_ctrl()?];
    pargs.extend(["--ctrl-pid".into(), ctrls[0].id().to_string()]);
    let mut plant = match process_command("plant")?
        .args(&pargs)
        .env(crate::parent::LAUNCHER_PID_ENV, &me)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
    {
        Ok(p) => p,
        Err(e) => {
            let _ = ctrls[0].kill();
            return Err(LaunchError::io("starting amb-plant", e));
        }
    };
    // The plant's stdout, line by line: fault events while it runs, the
    // summary last.
    let (line_tx, line_rx) = std::sync::mpsc::channel::<String>();
    let pout = plant.stdout.take();
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut summary = String::new();
        if let Some(o) = pout {
            for line in std::io::BufReader::new(o).lines().map_while(|l| l.ok()) {
                if line.starts_with("{\"event\"") {
                    let _ = line_tx.send(line);
                } else {
                    summary.push_str(&line);
                    summary.push('\n');
                }
            }
        }
        summary
    });
    let mut pstdin = plant.stdin.take();
    let kills = faults
        .iter()
        .filter(|f| f.kind == FaultKind::KillCtrl)
        .count();
    let limit = Duration::from_secs_f64(a.duration * 20.0 + spec.grace_s);
    let start = Instant::now();
    let mut pdone: Option<ExitStatus> = None;
    let mut cdone: Vec<Option<ExitStatus>> = vec![None];
    let killed_by_fault =
        |st: &ExitStatus, i: usize| i < kills && st.signal() == Some(libc::SIGKILL);
    let mut terminated = false;
    // When the plant was seen to have failed (its controllers got SIGTERM then).
    let mut plant_gone: Option<Instant> = None;
    let wait = |c: &mut Child| {
        c.try_wait()
            .map_err(|e| LaunchError::io("waiting for a child", e))
    };
    // SIGINT / SIGTERM to the launcher: passed on to the plant, which ends
    // the run (END to the controller), flushes its trace and prints its
    // summary.
    amb_hil::signal::install();
    loop {
        if amb_hil::signal::stop_requested() && !terminated && pdone.is_none() {
            term(&plant);
            terminated = true;
        }
        while let Ok(ev) = line_rx.try_recv() {
            if ev.contains("\"restart-ctrl\"") {
                let c = spawn_ctrl()?;
                if let Some(w) = pstdin.as_mut() {
                    use std::io::Write;
                    let _ = writeln!(w, "ctrl-pid {}", c.id());
                    let _ = w.flush();
                }
                ctrls.push(c);
                cdone.push(None);
            }
        }
        if pdone.is_none() {
            pdone = wait(&mut plant)?;
        }
        for (i, c) in ctrls.iter_mut().enumerate() {
            if cdone[i].is_none() {
                cdone[i] = wait(c)?;
            }
        }
        let ctrl_failed = cdone
            .iter()
            .enumerate()
            .any(|(i, st)| st.is_some_and(|st| !st.success() && !killed_by_fault(&st, i)));
        // A child that failed leaves its peer waiting for it: stop the peer
        // with SIGTERM, so that its safe state runs and it still prints its
        // summary (and the plant writes its trace); SIGKILL only if it has
        // not stopped 2 s later.
        if pdone.is_some_and(|st| !st.success()) {
            let first = plant_gone.is_none();
            let since = *plant_gone.get_or_insert_with(Instant::now);
            for (i, c) in ctrls.iter_mut().enumerate() {
                if cdone[i].is_none() {
                    if first {
                        term(c);
                    } else if since.elapsed() > Duration::from_secs(2) {
                        let _ = c.kill();
                    }
                }
            }
        }
        if ctrl_failed && pdone.is_none() && !terminated {
            term(&plant);
            terminated = true;
        }
        if pdone.is_some() && cdone.iter().all(|d| d.is_some()) {
            break;
        }
        if start.elapsed() > limit {
            let _ = plant.kill();
            for c in ctrls.iter_mut() {
                let _ = c.kill();
            }
            return Err(LaunchError::Peer(format!(
                "the plant/controller pair did not finish within {:.0} s: killed",
                limit.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(pstdin);
    let pout = reader.join().unwrap_or_default();
    let read = |c: &mut Child| -> String {
        let mut s = String::new();
        if let Some(mut o) = c.stdout.take() {
            let _ = o.read_to_string(&mut s);
        }
        s
    };
    let couts: Vec<String> = ctrls.iter_mut().map(read).collect();
    let ps = pdone.expect("the loop ends when the plant has exited");
    let blown = ps.code() == Some(ExitKind::BlowUp.code().into());
    let bad_ctrl = cdone
        .iter()
        .enumerate()
        .find(|(i, st)| st.is_some_and(|st| !st.success() && !killed_by_fault(&st, *i)))
        .map(|(i, st)| (i, st.expect("found among the exited")));
    // A refusal (exit 2) of either child is the user's input: its message
    // is above, from the child.
    let refused_by = [Some(ps)]
        .into_iter()
        .chain(cdone.iter().copied())
        .flatten()
        .find(|st| st.code() == Some(ExitKind::BadInput.code().into()));
    if let Some(st) = refused_by {
        return Err(LaunchError::Refused(format!(
            "a process of the pair refused its input ({st}); its message is above"
        )));
    }
    // Which process died, and how (a signal from outside, a crash, an
    // exit code other than the table's "ok" and "blew up").
    let plant_died = !ps.success() && !blown;
    let died = if plant_died {
        Some(("plant", plant.id(), ps))
    } else {
        bad_ctrl.map(|(i, st)| ("controller", ctrls[i].id(), st))
    };
    let died_json = died.map(|(who, pid, st)| {
        json!({
            "process": who,
            "pid": pid,
            "how": how(&st),
            "signal": st.signal(),
            "exit_code": st.code(),
        })
    });
    if died.is_some_and(|(_, _, st)| st.signal().is_some()) {
        // Nothing of a process killed by a signal removes its own files.
        if let Some(k) = &key {
            crate::claim::sweep(k);
        }
        if a.common.link == LinkKind::Iceoryx2 {
            let _ = amb_link::iox::cleanup_dead_nodes();
        }
    }
    let trace_rows = match (&a.trace, plant_died) {
        (Some(t), true) => Some(whole_lines(t)?),
        _ => None,
    };
    let p = if plant_died {
        last_json(&pout, "amb-plant").unwrap_or_else(|_| json!({"trace_rows": trace_rows}))
    } else {
        last_json(&pout, "amb-plant")?
    };
    // Controllers killed by a fault, or that died, print no summary.
    let cs: Vec<Value> = couts
        .iter()
        .enumerate()
        .filter(|(i, _)| !cdone[*i].is_some_and(|st| killed_by_fault(&st, *i)))
        .filter_map(|(i, o)| match last_json(o, "amb-ctrl") {
            Ok(v) => Some(Ok(v)),
            Err(_) if bad_ctrl.is_some_and(|(j, _)| j == i) || plant_died => None,
            Err(e) => Some(Err(e)),
        })
        .collect::<Result<_>>()?;
    let board = setup::board_profile(&a.common)?;
    let fd = a.common.can_fd || board.as_ref().is_some_and(|p| p.layout.fd);
    let link = if a.common.link == LinkKind::Can && fd {
        "canfd"
    } else {
        a.common.link.as_str()
    };
    let null = Value::Null;
    let c = cs.last().unwrap_or(&null);
    let mut v = summary::merge(link, a.mode.as_str(), &p, c);
    v["instance"] = json!(instance);
    v["faults"] = summary::faults(faults, rig.period_s(), &p, &cs);
    v["ctrl_processes"] = json!(ctrls.len());
    if ctrls.len() > 1 {
        v["ctrls"] = json!(cs);
    }
    if blown {
        v["blow_up"] = p["blow_up"].clone();
    }
    if let Some(d) = died_json {
        v["died"] = d;
    }
    if board.is_some() {
        v["board"] = p["board"].clone();
        v["ctrl_board"] = c["board"].clone();
    }
    Ok(v)
}
