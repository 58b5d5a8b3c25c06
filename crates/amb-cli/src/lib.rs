//! Shared pieces of the binaries `amb`, `amb-plant` and `amb-ctrl`: config
//! lookup, link opening, the plant and controller process bodies.
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use serde_json::Value;

use amb_hil::faults::{self, FaultKind, FaultSpec};
use amb_hil::plant_loop::{self, PlantLoopConfig};
use amb_hil::trace::{LevitationCheck, Recorder, TraceSink};
use amb_hil::{ctrl_loop, summary, Mode};
use amb_link::faults::{Delayed, TxFaults};
use amb_link::Endpoint;
use amb_plant::RigParams;
use amb_signals::{CurrentCommand, SensorSample};

/// Which transport.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkKind {
    /// crossbeam channels, both ends in one process.
    Inproc,
    /// iceoryx2 shared memory.
    Iceoryx2,
    /// SocketCAN (classic, or FD with --can-fd).
    Can,
}

impl LinkKind {
    /// Name used in reports.
    pub fn as_str(&self) -> &'static str {
        match self {
            LinkKind::Inproc => "inproc",
            LinkKind::Iceoryx2 => "iceoryx2",
            LinkKind::Can => "can",
        }
    }
}

/// Options common to the plant and the controller processes.
#[derive(Args, Clone, Debug)]
pub struct CommonArgs {
    /// Rig file (TOML).
    #[arg(long, default_value = "configs/rigs/zhang2023-rigid.toml")]
    pub rig: PathBuf,
    /// Controller file (TOML).
    #[arg(
        long = "ctrl",
        default_value = "configs/controllers/zhang2023-rigid.toml"
    )]
    pub ctrl: PathBuf,
    /// Link configuration file for CAN (ids, E2E options).
    #[arg(long = "can-config", default_value = "configs/links/can.toml")]
    pub can_config: PathBuf,
    /// Transport.
    #[arg(long, value_enum, default_value_t = LinkKind::Iceoryx2)]
    pub link: LinkKind,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    pub iface: String,
    /// Use CAN FD frames instead of classic CAN.
    #[arg(long = "can-fd")]
    pub can_fd: bool,
    /// Board profile (`configs/boards/NAME.toml`, or a path): the CAN
    /// layout, bit rates, scaling, limits, watchdog and loop rate of a real
    /// drive board. The plant emulates it (rotor starting on its touchdown
    /// bearings), the controller speaks it; replaces `--can-config`,
    /// `--can-fd` and `--rate`.
    #[arg(long, value_name = "PROFILE")]
    pub board: Option<PathBuf>,
    /// iceoryx2 instance: services live under amb/<instance>/.
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// Exchange rate in Hz; overrides the rig file's `exchange_rate_hz`.
    #[arg(long = "rate")]
    pub rate_hz: Option<f64>,
    /// SCHED_FIFO priority (1-99) in real-time mode; 0 keeps the normal
    /// scheduler.
    #[arg(long = "rt-priority", default_value_t = 80)]
    pub rt_priority: u8,
    /// Pin the loop thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Real-time plant: sleep until this long before each deadline, then
    /// spin (lower wake-up latency; keeps one core busy), us.
    #[arg(long = "busy-tail-us", default_value_t = 0)]
    pub busy_tail_us: u64,
    /// Base motion file (TOML, `configs/motion/`); needs a finite-element
    /// rig. Without it the base stands still.
    #[arg(long)]
    pub motion: Option<PathBuf>,
    /// Inject a fault (repeatable): kill-ctrl@T, restart-ctrl@T,
    /// drop-frames=P, corrupt-frames=P, delay-us=D, mute-plant@T:D,
    /// drop-samples=P, corrupt-samples=P, delay-samples-us=D, nan@T (T
    /// plant time in s, P a probability per frame, D in us or, for
    /// mute-plant, s). Each process applies its own part.
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<FaultSpec>,
}

/// Options of the plant process (`amb-plant`, `amb plant`, and the core of
/// `amb hil`).
#[derive(Args, Clone, Debug)]
pub struct PlantArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// lockstep (deterministic) or realtime (absolute-deadline clock).
    #[arg(long, default_value = "lockstep")]
    pub mode: Mode,
    /// Plant time to run, s.
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// Write the plant trace as CSV to this file.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Process id of the controller, for `--fault kill-ctrl@T`; `amb hil`
    /// passes it, and a later one as a `ctrl-pid N` line on stdin after a
    /// restart.
    #[arg(long = "ctrl-pid")]
    pub ctrl_pid: Option<i32>,
    /// Board emulation (with `--board`): these sensor axes report the wrong
    /// sign, as a miswired board would (comma-separated, e.g. `x1`).
    #[arg(long, value_delimiter = ',', value_name = "AXES")]
    pub miswire: Vec<String>,
    /// Seconds to wait for the controller's READY before giving up.
    #[arg(long = "handshake-timeout", default_value_t = 60.0)]
    pub handshake_timeout_s: f64,
}

/// Options of the controller process (`amb-ctrl`, `amb ctrl`).
#[derive(Args, Clone, Debug)]
pub struct CtrlArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// realtime applies the RT setup and paces polling by the plant's
    /// period; the controller is always driven by the plant's samples.
    #[arg(long, default_value = "lockstep")]
    pub mode: Mode,
}

/// Exit code of a configuration refused before anything started (a file
/// that does not load or does not fit the others, an out-of-range
/// command-line value, a real-time CAN run over its bus-load limit): 2, the
/// usage-error code.
pub const EXIT_CONFIG_REFUSED: u8 = 2;

/// The exit code for an error: [`EXIT_CONFIG_REFUSED`] for a refused
/// configuration ([`usage::is_refusal`]), 1 for anything else.
pub fn exit_code_of(e: &anyhow::Error) -> u8 {
    if usage::is_refusal(e) || e.downcast_ref::<faults::FaultSpecError>().is_some() {
        EXIT_CONFIG_REFUSED
    } else {
        1
    }
}

/// Exit code of a run stopped by its blow-up guard (a NaN, an infinity or
/// a displacement past the air gap): the summary, with its state dump, is
/// still printed.
pub const EXIT_BLOW_UP: u8 = 3;

/// Runs a process body and maps it to an exit code: 0 success, 1 failure,
/// 2 configuration refused ([`exit_code_of`]); the message on stderr as
/// `<who>: error: ...` with its whole chain.
pub fn exit_with(who: &str, r: Result<Value>, pretty: bool) -> std::process::ExitCode {
    match r {
        Ok(v) => {
            print_json(&v, pretty);
            if v.get("blow_up").is_some_and(|b| !b.is_null()) {
                eprintln!(
                    "{who}: error: the run stopped on a numerical blow-up at t = {} s; the state is in the summary's blow_up",
                    v["blow_up"]["time_s"]
                );
                return std::process::ExitCode::from(EXIT_BLOW_UP);
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{who}: error: {e:#}");
            std::process::ExitCode::from(exit_code_of(&e))
        }
    }
}

/// For checks made before anything starts, in a caller that cannot return an
/// exit code itself: on an error prints `<who>: error: ...` and ends the
/// process with [`exit_code_of`] the error. Nothing must be running yet.
pub fn exit_on_refusal(who: &str, r: Result<()>) {
    if let Err(e) = r {
        eprintln!("{who}: error: {e:#}");
        std::process::exit(exit_code_of(&e).into());
    }
}

/// Resolves a config path: as given if it exists, else relative to the
/// repository the executable was built in (`target/<profile>/../../`), else
/// `$AMB_CONFIG_ROOT`.
pub fn resolve(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    let mut candidates = Vec::new();
    if let Ok(root) = std::env::var("AMB_CONFIG_ROOT") {
        candidates.push(PathBuf::from(root).join(path));
    }
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            candidates.push(dir.join("../..").join(path));
            candidates.push(dir.join("../../..").join(path));
        }
    }
    candidates
        .into_iter()
        .find(|c| c.exists())
        .unwrap_or_else(|| path.to_path_buf())
}

/// Loads the rig, applying a rate override.
pub fn load_rig(args: &CommonArgs) -> Result<RigParams> {
    let path = resolve(&args.rig);
    let mut rig = amb_config::load_rig(&path)?;
    if let Some(b) = &args.board {
        if args.rate_hz.is_some() || args.can_fd {
            refuse!("--board {} sets the loop rate and the bus kind: drop --rate / --can-fd (or edit the profile's timing.loop_rate_hz / bus.kind)", b.display());
        }
        board::load(b)?.apply_to_rig(&mut rig, &path.display().to_string())?;
        return Ok(rig);
    }
    if let Some(r) = args.rate_hz {
        if !(10.0..=1e6).contains(&r) || !r.is_finite() {
            refuse!("--rate {r} is out of range (allowed 10 ..= 1000000 Hz)");
        }
        rig.exchange_rate_hz = r;
        amb_config::check_rig(&rig, &path.display().to_string())
            .map_err(|e| usage::refused(format!("{e} (with --rate {r})")))?;
    }
    Ok(rig)
}

/// Builds the plant the rig describes, with the base motion of `--motion`.
pub fn build_plant(args: &CommonArgs, rig: &RigParams) -> Result<amb_plant::Plant> {
    let origin = resolve(&args.rig).display().to_string();
    let mut plant = amb_plant::Plant::new(rig).map_err(|e| amb_config::rig_error(&origin, &e))?;
    if let Some(m) = &args.motion {
        let motion = amb_config::load_motion(&resolve(m)).or_refused()?;
        motion
            .check_sampling(rig.exchange_rate_hz)
            .map_err(|e| usage::refused(format!("{}: {e}", resolve(m).display())))?;
        plant.set_motion(Some(motion)).map_err(|_| {
            usage::refused(format!("--motion {}: base motion needs a finite-element rotor ([shaft] in the rig file); {origin} has a rigid [rotor]", m.display()))
        })?;
    }
    Ok(plant)
}

/// Loads the controller for `rig`.
pub fn load_ctrl(args: &CommonArgs, rig: &RigParams) -> Result<amb_control::Controller> {
    let p = amb_config::load_controller(&resolve(&args.ctrl), rig)?;
    amb_control::Controller::new(&p)
        .map_err(|e| usage::refused(format!("{}: {e}", args.ctrl.display())))
}

/// The levitation band of each sensor axis: half the touchdown clearance
/// (radial for x/y, axial for z), judged after 0.2 s. A rotor inside it is
/// carried by the magnets with margin; one outside it is close to, or on,
/// the touchdown bearings.
pub fn levitation_check(rig: &RigParams) -> LevitationCheck {
    let (r, a) = (
        rig.touchdown.radial_clearance_m,
        rig.touchdown.axial_clearance_m,
    );
    LevitationCheck {
        settle_s: 0.2,
        band_m: [r, r, r, r, a].map(|x| 0.5 * x),
    }
}

/// Touchdown statistics as JSON, with the penetration bound of a drop:
/// a free fall through the radial clearance `g1` onto a TDB of stiffness
/// `k` with the rigid-body effective mass `m_eff` at that plane hits at
/// `v = sqrt(2 g g1)` and penetrates by at most `v sqrt(m_eff / k) + m_eff g / k`
/// (the spring's energy and static sag; damping only lowers it). The
/// bound reported is twice that for the heavier TDB plane (margin for the
/// rotor's whirl energy at speed and the magnets' decaying pull).
pub fn touchdown_json(rig: &RigParams, td: &amb_plant::TouchdownStats) -> serde_json::Value {
    let c = amb_plant::tdb::Contact::new(rig);
    let g = amb_motion::GRAVITY_I_M_S2[0].abs();
    let m = c.effective_mass_kg[0].max(c.effective_mass_kg[1]);
    let k = c.p.stiffness_n_per_m;
    let v = (2.0 * g * c.clearance_m).sqrt();
    let bound_m = 2.0 * (v * (m / k).sqrt() + m * g / k);
    let um = |x: f64| x * 1e6;
    let t = |x: f64| if x < 0.0 { None } else { Some(x) };
    serde_json::json!({
        "contacts": td.total_contacts(),
        "contacts_per_tdb": {"tdb1": td.contacts[0], "tdb2": td.contacts[1], "axial": td.contacts[2]},
        "max_penetration_um": um(td.max_penetration_m.iter().cloned().fold(0.0, f64::max)),
        "max_penetration_um_per_tdb": {"tdb1": um(td.max_penetration_m[0]), "tdb2": um(td.max_penetration_m[1]), "axial": um(td.max_penetration_m[2])},
        "penetration_bound_um": um(bound_m),
        "max_contact_force_n": td.max_normal_force_n.iter().cloned().fold(0.0, f64::max),
        "max_contact_force_n_per_tdb": {"tdb1": td.max_normal_force_n[0], "tdb2": td.max_normal_force_n[1], "axial": td.max_normal_force_n[2]},
        "first_contact_s": t(td.first_contact_s),
        "last_contact_s": t(td.last_contact_s),
        "contact_time_s": td.contact_time_s,
        "race_speed_rpm": td.race_speed_rad_s.map(|w| w * 30.0 / std::f64::consts::PI),
        "contact_steps": td.fine_steps,
    })
}

/// The plant end of the chosen link.
pub type PlantLink = Box<dyn Endpoint<Tx = SensorSample, Rx = CurrentCommand>>;
/// The controller end of the chosen link.
pub type CtrlLink = Box<dyn Endpoint<Tx = CurrentCommand, Rx = SensorSample>>;

fn iox_settings(args: &CommonArgs) -> amb_link::iox::IoxSettings {
    amb_link::iox::IoxSettings {
        instance: args.instance.clone(),
        ..Default::default()
    }
}

/// Opens the plant end.
pub fn open_plant_link(args: &CommonArgs) -> Result<PlantLink> {
    Ok(match args.link {
        LinkKind::Inproc => refuse!("the inproc link joins two threads of one process: use `amb hil --link inproc` or `amb sim`"),
        LinkKind::Iceoryx2 => Box::new(amb_link::iox::IoxPlantEnd::plant(&iox_settings(args))?),
        LinkKind::Can => Box::new(crate::can::open_plant(args)?),
    })
}

/// Opens the controller end.
pub fn open_ctrl_link(args: &CommonArgs) -> Result<CtrlLink> {
    Ok(match args.link {
        LinkKind::Inproc => refuse!("the inproc link joins two threads of one process: use `amb hil --link inproc` or `amb sim`"),
        LinkKind::Iceoryx2 => Box::new(amb_link::iox::IoxCtrlEnd::ctrl(&iox_settings(args))?),
        LinkKind::Can => Box::new(crate::can::open_ctrl(args)?),
    })
}

pub mod analysis;
pub mod board;
pub mod board_cmd;
pub mod can;
pub mod dynamics;
pub mod rigflow;
pub mod sensitivity;
pub mod usage;
use usage::OrRefused;

/// The real-time setup a loop thread asks for in `mode` (`None` in
/// lockstep: normal scheduling), pinned to `cpu`.
pub fn rt_request(mode: Mode, args: &CommonArgs, cpu: Option<usize>) -> Option<amb_rt::RtSetup> {
    (mode == Mode::Realtime).then(|| amb_rt::RtSetup {
        lock_memory: true,
        fifo_priority: (args.rt_priority > 0).then_some(args.rt_priority.min(99)),
        cpu,
        timer_slack_ns: Some(1),
    })
}

/// Applies [`rt_request`] for `cpu` to the calling thread; the report as text.
pub fn rt_setup_on(mode: Mode, args: &CommonArgs, cpu: Option<usize>) -> String {
    rt_text(rt_request(mode, args, cpu).map(|r| r.apply()))
}

/// The summary's `rt` field: what was applied and refused, or that the loop
/// ran with normal scheduling (lockstep).
pub fn rt_text(report: Option<amb_rt::RtReport>) -> String {
    match report {
        Some(r) => r.to_string(),
        None => "lockstep: normal scheduling".into(),
    }
}

/// Applies [`rt_request`] for `--cpu` to the calling thread.
pub fn rt_setup(mode: Mode, args: &CommonArgs) -> String {
    rt_setup_on(mode, args, args.cpu)
}

/// CPUs of the (plant, controller) pair: `--cpu` pins the plant and puts
/// the controller on the CPU before it; by default [`amb_rt::pair_cpus`].
pub fn pair_cpus(args: &CommonArgs) -> (Option<usize>, Option<usize>) {
    let n = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    match args.cpu {
        Some(c) => (Some(c), Some((c + n - 1) % n)),
        None => amb_rt::pair_cpus(),
    }
}

/// Plant loop settings for a run of `duration_s` at the rig's rate.
pub fn plant_loop_config(
    mode: Mode,
    rig: &RigParams,
    duration_s: f64,
    busy_tail_us: u64,
) -> Result<PlantLoopConfig> {
    if !(duration_s > 0.0 && duration_s <= 86_400.0) {
        refuse!("--duration {duration_s} is out of range (allowed > 0 ..= 86400 s)");
    }
    let period_ns = (rig.period_s() * 1e9).round() as u64;
    Ok(PlantLoopConfig {
        mode,
        steps: (duration_s * rig.exchange_rate_hz).round().max(1.0) as u64,
        command_timeout: Duration::from_secs(2),
        retry: Duration::from_millis(5),
        handshake_timeout: Duration::from_secs(60),
        busy_tail_ns: busy_tail_us * 1000,
        answer_poll_ns: period_ns / 2,
        min_answer_wait_ns: (period_ns / 5).min(period_ns / 2),
        overrun: amb_rt::OverrunPolicy::CatchUp,
        ..Default::default()
    }
    .with_rig_limits(rig))
}

/// Checks `--fault` for a run of `duration_s` over `link` (exit code 2 on
/// an error).
pub fn check_faults(args: &CommonArgs, duration_s: f64) -> Result<()> {
    faults::check(&args.faults, duration_s, args.link.as_str())?;
    Ok(())
}

/// The sender-side faults of one process: (drop, corrupt) kinds and seed.
fn tx_faults(
    args: &CommonArgs,
    drop: FaultKind,
    corrupt: FaultKind,
    seed: u64,
) -> Result<TxFaults> {
    let f = &args.faults;
    TxFaults::new(
        faults::value_of(f, drop).unwrap_or(0.0),
        faults::value_of(f, corrupt).unwrap_or(0.0),
        seed,
    )
    .map_err(|e| faults::FaultSpecError(e).into())
}

/// Wraps a link into the receiver-side delay of `kind`, if given.
fn with_delay<T: Copy + 'static, R: Copy + 'static>(
    link: Box<dyn Endpoint<Tx = T, Rx = R>>,
    args: &CommonArgs,
    kind: FaultKind,
) -> Box<dyn Endpoint<Tx = T, Rx = R>> {
    match faults::value_of(&args.faults, kind) {
        Some(us) if us > 0.0 => Box::new(Delayed::new(
            link,
            Duration::from_nanos((us * 1e3).round() as u64),
        )),
        _ => link,
    }
}

/// The plant's helper thread for process faults: prints each announced
/// event (`{"event":"restart-ctrl","tick":K}`) on stdout for `amb hil`,
/// and takes `ctrl-pid N` lines from stdin. Not a real-time thread.
fn fault_agent(
    events: std::sync::Arc<crossbeam::queue::ArrayQueue<(FaultKind, u64)>>,
    pid: std::sync::Arc<std::sync::atomic::AtomicI32>,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<()> {
    use std::io::{BufRead, Write};
    use std::sync::atomic::Ordering;
    let p = pid.clone();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(|l| l.ok()) {
            if let Some(n) = line.trim().strip_prefix("ctrl-pid ") {
                if let Ok(n) = n.trim().parse::<i32>() {
                    p.store(n, Ordering::Relaxed);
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

/// The body of the plant process: opens the link, waits for the controller,
/// runs, records, returns the plant summary.
pub fn run_plant_process(a: &PlantArgs) -> Result<Value> {
    let (args, mode, duration_s, trace) = (&a.common, a.mode, a.duration, a.trace.as_deref());
    amb_hil::signal::install();
    let rig = load_rig(args)?;
    let mut plant = build_plant(args, &rig)?;
    let mut cfg = plant_loop_config(mode, &rig, duration_s, args.busy_tail_us)?;
    let profile = args.board.as_deref().map(board::load).transpose()?;
    let miswire = board::miswire_mask(&a.miswire, profile.is_some())?;
    if let Some(p) = &profile {
        board::emulate(p, &mut plant, &mut cfg)
            .map_err(|e| amb_config::rig_error(&resolve(&args.rig).display().to_string(), &e))?;
    }
    if !(a.handshake_timeout_s > 0.0 && a.handshake_timeout_s <= 3600.0) {
        refuse!(
            "--handshake-timeout {} is out of range (allowed > 0 ..= 3600 s)",
            a.handshake_timeout_s
        );
    }
    cfg.handshake_timeout = Duration::from_secs_f64(a.handshake_timeout_s);
    check_faults(args, duration_s)?;
    let process_faults = args.faults.iter().any(|f| f.kind.needs_processes());
    if args.faults.iter().any(|f| f.kind == FaultKind::KillCtrl) && a.ctrl_pid.is_none() {
        return Err(faults::FaultSpecError(
            "--fault kill-ctrl@T needs --ctrl-pid PID (amb hil passes it)".into(),
        )
        .into());
    }
    cfg.faults = faults::plant_schedule(&args.faults, rig.period_s());
    cfg.ctrl_pid.store(
        a.ctrl_pid.unwrap_or(0),
        std::sync::atomic::Ordering::Relaxed,
    );
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut agent = None;
    if process_faults {
        let q = std::sync::Arc::new(crossbeam::queue::ArrayQueue::new(64));
        cfg.events = Some(q.clone());
        agent = Some(fault_agent(q, cfg.ctrl_pid.clone(), done.clone()));
    }
    can::check_bus_load(args, mode, rig.exchange_rate_hz)?;
    let mut link = open_plant_link(args)?;
    link.set_tx_faults(tx_faults(
        args,
        FaultKind::DropSamples,
        FaultKind::CorruptSamples,
        faults::PLANT_TX_SEED,
    )?)?;
    let link: PlantLink = if miswire.iter().any(|&m| m) {
        Box::new(board::Miswired::new(link, miswire))
    } else {
        link
    };
    let mut link = with_delay(link, args, FaultKind::DelayUs);
    let sink = TraceSink::new(levitation_check(&rig), trace)?;
    // The recorder starts before the RT setup so it keeps normal scheduling.
    let (tx, rec) = Recorder::start(sink, (cfg.steps as usize).clamp(1024, 1 << 17));
    let rt = rt_setup(mode, args);
    if let Err(e) = plant_loop::handshake(&mut link, cfg.handshake_timeout) {
        let s = link.stats();
        anyhow::bail!(
            "{e}; meanwhile this end received {} frames with ids it does not own (foreign) and rejected {} (CRC {}, length {}, counter {}): {}",
            s.foreign_ignored,
            s.rejected(),
            s.rejected_crc,
            s.rejected_length,
            s.rejected_repeated + s.rejected_sequence,
            if s.foreign_ignored > 0 { "the controller speaks other ids (another board profile or link file?)" } else if s.rejected() > 0 { "the controller's frames fail the checks (byte order, data ids, FD vs classic?)" } else { "nothing heard: is the controller running on this interface?" }
        );
    }
    let rep = plant_loop::run(&mut plant, &mut link, &cfg, &tx);
    let trace = rec.finish().context("writing the trace")?;
    // The agent prints what is left, then stops.
    done.store(true, std::sync::atomic::Ordering::Release);
    if let Some(a) = agent {
        let _ = a.join();
    }
    let rep = rep?;
    let mut v = summary::plant(&rep, &trace, &rt);
    v["touchdown_stats"] = touchdown_json(&rig, &plant.touchdown());
    if let Some(p) = &profile {
        v["board"] = board::emulator_json(p, &rep, &a.miswire);
    }
    Ok(v)
}

/// Controller loop settings: in real-time mode it sleeps until just before
/// each sample is due.
pub fn ctrl_loop_config(
    mode: Mode,
    rig: &RigParams,
    ctrl: &amb_control::Controller,
) -> ctrl_loop::CtrlLoopConfig {
    let rt = mode == Mode::Realtime;
    let period = Duration::from_secs_f64(rig.period_s());
    ctrl_loop::CtrlLoopConfig {
        expected_period: rt.then_some(period),
        plant_timeout: rt.then(|| period * ctrl.params().plant_timeout_periods),
        speed_from_spin: Some((rig.spin, rig.period_s())),
        ..Default::default()
    }
}

/// The body of the controller process.
pub fn run_ctrl_process(a: &CtrlArgs) -> Result<Value> {
    let (args, mode) = (&a.common, a.mode);
    amb_hil::signal::install();
    let rig = load_rig(args)?;
    let mut ctrl = load_ctrl(args, &rig)?;
    faults::check(&args.faults, f64::INFINITY, args.link.as_str())?;
    can::check_bus_load(args, mode, rig.exchange_rate_hz)?;
    let link = open_ctrl_link(args)?;
    let profile = args.board.as_deref().map(board::load).transpose()?;
    let clamped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let link: CtrlLink = match &profile {
        Some(p) => Box::new(board::Clamped::new(
            link,
            p.max_coil_counts(),
            clamped.clone(),
        )),
        None => link,
    };
    let mut link = with_delay(link, args, FaultKind::DelaySamplesUs);
    let rt = rt_setup(mode, args);
    let mut cfg = ctrl_loop_config(mode, &rig, &ctrl);
    if let Some(p) = &profile {
        cfg.heartbeat_interval = p.heartbeat_interval();
    }
    cfg.tx_faults = tx_faults(
        args,
        FaultKind::DropFrames,
        FaultKind::CorruptFrames,
        faults::CTRL_TX_SEED,
    )?;
    let rep = ctrl_loop::run(&mut ctrl, &mut link, &cfg)?;
    let mut v = summary::ctrl(&rep, &rt);
    if let Some(p) = &profile {
        v["board"] = serde_json::json!({
            "name": p.name,
            "file": p.origin,
            "max_coil_current_a": p.max_coil_current_a,
            "max_coil_counts": p.max_coil_counts(),
            "commands_clamped": clamped.load(std::sync::atomic::Ordering::Relaxed),
        });
    }
    Ok(v)
}

/// Prints a JSON value on one line (the last line of stdout is the summary).
pub fn print_json(v: &Value, pretty: bool) {
    if pretty {
        println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
    } else {
        println!("{v}");
    }
}
