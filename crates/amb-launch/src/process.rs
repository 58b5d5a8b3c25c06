//! The bodies of the plant process (`amb-plant`, `amb plant`) and the
//! controller process (`amb-ctrl`, `amb ctrl`): open the link, run the
//! loop, return the summary.
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam::queue::ArrayQueue;
use serde_json::{json, Value};

use amb_hil::faults::{self, FaultKind};
use amb_hil::trace::{Recorder, TraceSink};
use amb_hil::{ctrl_loop, plant_loop, summary};

use crate::args::{CommonArgs, CtrlArgs, PlantArgs};
use crate::setup::{self, CtrlLink, PlantLink};
use crate::{refuse, LaunchError, Result};

/// The plant's helper thread for process faults: prints each announced
/// event (`{"event":"restart-ctrl","tick":K}`) on stdout for `amb hil`,
/// and takes `ctrl-pid N` lines from stdin. Not a real-time thread.
fn fault_agent(
    events: Arc<ArrayQueue<(FaultKind, u64)>>,
    pid: Arc<AtomicI32>,
    done: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    use std::io::{BufRead, Write};
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(|l| l.ok()) {
            if let Some(n) = line.trim().strip_prefix("ctrl-pid ") {
                if let Ok(n) = n.trim().parse::<i32>() {
                    pid.store(n, Ordering::Relaxed);
                }
            }
        }
    });
    std::thread::spawn(move || loop {
        // Read the flag first: what was queued before it was set is
        // printed by the drain that follows.
        let finished = done.load(Ordering::Acquire);
        while let Some((kind, tick)) = events.pop() {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{{\"event\":\"{}\",\"tick\":{tick}}}", kind.name());
            let _ = out.flush();
        }
        if finished {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    })
}

/// Why no peer was heard (`peer`: "controller" or "plant"), from what this
/// end received meanwhile.
fn silence_diagnosis(e: &dyn std::fmt::Display, peer: &str, s: &amb_link::LinkStats) -> String {
    format!(
        "{e}; meanwhile this end received {} frames with ids it does not own (foreign) and rejected {} (CRC {}, length {}, counter {}), and discarded {} incomplete groups of frames: {}",
        s.foreign_ignored,
        s.rejected(),
        s.rejected_crc,
        s.rejected_length,
        s.rejected_repeated + s.rejected_sequence,
        s.groups_discarded,
        if s.foreign_ignored > 0 {
            format!("the {peer} speaks other ids (another board profile or link file?)")
        } else if s.rejected() > 0 {
            format!("the {peer}'s frames fail the checks (byte order, data ids, FD vs classic?)")
        } else if s.groups_discarded > 0 {
            format!(
                "the {peer}'s frames pass the checks but do not join into messages (their tick \
                 nibbles disagree with the first frame's tick: another byte order?)"
            )
        } else {
            format!("nothing heard: is the {peer} running on this interface?")
        }
    )
}

/// This process's claim of its instance (or CAN interface) in `role`;
/// released at the end with the claims of dead holders (a launcher killed
/// by a signal cannot remove its own).
fn claim(
    args: &crate::CommonArgs,
    role: crate::claim::Role,
    what: &str,
) -> Result<Option<crate::claim::Swept>> {
    crate::claim::key(args, &args.instance)
        .map(|k| crate::claim::Swept::take(k, role, what))
        .transpose()
}

/// What the plant and the controller process do first: take the stop
/// signals, follow the launcher (a process started by `amb hil` ends with
/// it), check the instance name and the CPU, load the rig.
fn start_process(args: &CommonArgs) -> Result<amb_plant::RigParams> {
    amb_hil::signal::install();
    crate::parent::follow_launcher()?;
    crate::claim::check_instance(&args.instance)?;
    setup::check_cpu(args)?;
    setup::load_rig(args)
}

/// The body of the plant process: opens the link, waits for the controller,
/// runs, records, returns the plant summary.
pub fn run_plant_process(a: &PlantArgs) -> Result<Value> {
    let (args, mode, duration_s, trace) = (&a.common, a.mode, a.duration, a.trace.as_deref());
    let rig = start_process(args)?;
    let mut plant = setup::build_plant(args, &rig)?;
    let mut cfg = setup::plant_loop_config(mode, &rig, duration_s, args.busy_tail_us)?;
    let profile = setup::board_profile(args)?;
    let miswire = amb_board::emulator::miswire_mask(&a.miswire, profile.is_some())?;
    if let Some(p) = &profile {
        amb_board::emulator::emulate(p, &mut plant, &mut cfg)
            .map_err(|e| amb_config::rig_error(&setup::rig_origin(args), &e))?;
    }
    if !(a.handshake_timeout_s > 0.0 && a.handshake_timeout_s <= 3600.0) {
        refuse!(
            "--handshake-timeout {} is out of range (allowed > 0 ..= 3600 s)",
            a.handshake_timeout_s
        );
    }
    cfg.handshake_timeout = Duration::from_secs_f64(a.handshake_timeout_s);
    setup::check_faults(args, duration_s)?;
    let process_faults = args.faults.iter().any(|f| f.kind.needs_processes());
    if args.faults.iter().any(|f| f.kind == FaultKind::KillCtrl) && a.ctrl_pid.is_none() {
        return Err(faults::FaultSpecError(
            "--fault kill-ctrl@T needs --ctrl-pid PID (amb hil passes it)".into(),
        )
        .into());
    }
    cfg.faults = faults::plant_schedule(&args.faults, rig.period_s());
    cfg.ctrl_pid
        .store(a.ctrl_pid.unwrap_or(0), Ordering::Relaxed);
    let done = Arc::new(AtomicBool::new(false));
    let mut agent = None;
    if process_faults {
        let q = Arc::new(ArrayQueue::new(64));
        cfg.events = Some(q.clone());
        agent = Some(fault_agent(q, cfg.ctrl_pid.clone(), done.clone()));
    }
    crate::can::check_bus_load(args, mode, rig.exchange_rate_hz)?;
    let _claim = claim(args, crate::claim::Role::Plant, "amb-plant")?;
    let mut link = setup::open_plant_link(args)?;
    link.set_tx_faults(setup::tx_faults(
        args,
        FaultKind::DropSamples,
        FaultKind::CorruptSamples,
        faults::PLANT_TX_SEED,
    )?)?;
    let link: PlantLink = if miswire.iter().any(|&m| m) {
        Box::new(amb_board::emulator::Miswired::new(link, miswire))
    } else {
        link
    };
    let mut link = setup::with_delay(link, args, FaultKind::DelayUs);
    let sink = TraceSink::new(setup::levitation_check(&rig), trace)
        .map_err(|e| LaunchError::io("opening the trace", e))?;
    let capacity = (cfg.steps as usize).clamp(1024, 1 << 17);
    // The recorder and the live thread start before the RT setup so they
    // keep normal scheduling.
    let live = crate::live::start_plant(a, &rig, mode, &args.instance, capacity, &mut cfg)?;
    let (tx, rec) = Recorder::start_forwarding(sink, capacity, live.as_ref().map(|l| l.queue()));
    let rt = setup::rt_setup_on(mode, args, args.cpu);
    match plant_loop::handshake(&mut link, cfg.handshake_timeout) {
        Ok(()) => {}
        // Says what it saw; the traffic counts would only mislead.
        Err(e @ plant_loop::PlantLoopError::Link(amb_link::LinkError::SecondRig { .. })) => {
            return Err(e.into())
        }
        Err(e) => {
            return Err(LaunchError::Peer(silence_diagnosis(
                &e,
                "controller",
                &link.stats(),
            )))
        }
    }
    let rep = plant_loop::run(&mut plant, &mut link, &cfg, &tx);
    let forward_dropped = rec.forward_dropped();
    let trace = rec
        .finish()
        .map_err(|e| LaunchError::io("writing the trace", e))?;
    let live = crate::live::finish_plant(live, rep.as_ref().ok())?;
    // The agent prints what is left, then stops.
    done.store(true, Ordering::Release);
    if let Some(a) = agent {
        let _ = a.join();
    }
    let rep = rep?;
    let mut v = summary::plant(&rep, &trace, &rt);
    v["touchdown_stats"] = summary::touchdown(&rig, &plant.touchdown());
    if let Some(p) = &profile {
        v["board"] = amb_board::emulator::emulator_json(p, &rep, &a.miswire);
    }
    if let Some(l) = &live {
        v["live"] = crate::live::plant_json(l);
        v["live"]["rows_lost_to_the_live_thread"] = json!(forward_dropped);
    }
    Ok(v)
}

/// The body of the controller process.
pub fn run_ctrl_process(a: &CtrlArgs) -> Result<Value> {
    let (args, mode) = (&a.common, a.mode);
    let rig = start_process(args)?;
    let mut ctrl = setup::load_ctrl(args, &rig)?;
    faults::check(&args.faults, f64::INFINITY, args.link.as_str())?;
    crate::can::check_bus_load(args, mode, rig.exchange_rate_hz)?;
    let _claim = claim(args, crate::claim::Role::Ctrl, "amb-ctrl")?;
    let link = setup::open_ctrl_link(args)?;
    let profile = setup::board_profile(args)?;
    let clamped = Arc::new(AtomicU64::new(0));
    let link: CtrlLink = match &profile {
        Some(p) => Box::new(amb_board::emulator::Clamped::new(
            link,
            p.max_coil_counts(),
            clamped.clone(),
        )),
        None => link,
    };
    let mut link = setup::with_delay(link, args, FaultKind::DelaySamplesUs);
    let mut cfg = setup::ctrl_loop_config(mode, &rig, &ctrl);
    // The live thread starts before the RT setup so it keeps normal
    // scheduling and may run on any CPU (a thread inherits both).
    let live = crate::live::start_ctrl(args, &rig, &ctrl, &args.instance, &mut cfg)?;
    let rt = setup::rt_setup_on(mode, args, args.cpu);
    if let Some(p) = &profile {
        cfg.heartbeat_interval = p.heartbeat_interval();
    }
    cfg.tx_faults = setup::tx_faults(
        args,
        FaultKind::DropFrames,
        FaultKind::CorruptFrames,
        faults::CTRL_TX_SEED,
    )?;
    let ran = ctrl_loop::run(&mut ctrl, &mut link, &cfg);
    let live = crate::live::finish_ctrl(live, ran.as_ref().ok());
    let rep = match ran {
        Ok(rep) => rep,
        Err(e @ ctrl_loop::CtrlLoopError::NoSample { after_samples, .. }) => {
            // What this end heard helps when nothing came through, or when
            // more failed than came through (frames that do not join, or
            // fail the checks); after a plain silence it would mislead.
            let s = link.stats();
            let garbled = s.groups_discarded.max(s.rejected()) > s.received;
            if after_samples == 0 || garbled {
                return Err(LaunchError::Peer(silence_diagnosis(&e, "plant", &s)));
            }
            return Err(e.into());
        }
        Err(e) => return Err(e.into()),
    };
    let mut v = summary::ctrl(&rep, &rt);
    if let Some(l) = &live {
        v["live"] = crate::live::ctrl_json(l);
    }
    if let Some(p) = &profile {
        v["board"] = json!({
            "name": p.name,
            "file": p.origin,
            "max_coil_current_a": p.max_coil_current_a,
            "max_coil_counts": p.max_coil_counts(),
            "commands_clamped": clamped.load(Ordering::Relaxed),
        });
    }
    Ok(v)
}
