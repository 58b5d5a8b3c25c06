//! Loading what a run is made of: the rig (with `--rate` or a board
//! profile), the plant with its base motion, the controller, the links,
//! the loops' settings, the real-time setup and the faults of each process.
use std::time::Duration;

use amb_hil::faults::{self, FaultKind};
use amb_hil::plant_loop::PlantLoopConfig;
use amb_hil::trace::LevitationCheck;
use amb_hil::{ctrl_loop, Mode};
use amb_link::faults::{Delayed, TxFaults};
use amb_link::Endpoint;
use amb_plant::RigParams;
use amb_signals::can::CanLayout;
use amb_signals::{CurrentCommand, SensorSample};

use crate::args::{CommonArgs, LinkKind};
use crate::{refuse, LaunchError, Result};

pub use amb_config::resolve;

/// The rig file's path as messages name it.
pub fn rig_origin(args: &CommonArgs) -> String {
    resolve(&args.files.rig).display().to_string()
}

/// Loads the rig, applying a `--rate` override or a board profile's loop
/// rate (a profile and `--rate`/`--can-fd` together are refused).
pub fn load_rig(args: &CommonArgs) -> Result<RigParams> {
    let path = resolve(&args.files.rig);
    let mut rig = amb_config::load_rig(&path)?;
    if let Some(b) = &args.board {
        if args.rate_hz.is_some() || args.can_fd {
            refuse!("--board {} sets the loop rate and the bus kind: drop --rate / --can-fd (or edit the profile's timing.loop_rate_hz / bus.kind)", b.display());
        }
        amb_config::board::load(b)?.apply_to_rig(&mut rig, &path.display().to_string())?;
        return Ok(rig);
    }
    if let Some(r) = args.rate_hz {
        if !(10.0..=1e6).contains(&r) || !r.is_finite() {
            refuse!("--rate {r} is out of range (allowed 10 ..= 1000000 Hz)");
        }
        rig.exchange_rate_hz = r;
        amb_config::check_rig(&rig, &path.display().to_string())
            .map_err(|e| LaunchError::Refused(format!("{e} (with --rate {r})")))?;
    }
    Ok(rig)
}

/// The board profile of a run (`--board`), if it names one.
pub fn board_profile(args: &CommonArgs) -> Result<Option<amb_config::board::Profile>> {
    Ok(args
        .board
        .as_deref()
        .map(amb_config::board::load)
        .transpose()?)
}

/// Builds the plant the rig describes, with the base motion of `--motion`.
pub fn build_plant(args: &CommonArgs, rig: &RigParams) -> Result<amb_plant::Plant> {
    let origin = rig_origin(args);
    let mut plant = amb_plant::Plant::new(rig).map_err(|e| amb_config::rig_error(&origin, &e))?;
    if let Some(m) = &args.motion {
        let path = resolve(m);
        let motion = amb_config::motion::load_motion(&path)?;
        motion
            .check_sampling(rig.exchange_rate_hz)
            .map_err(|e| LaunchError::Refused(format!("{}: {e}", path.display())))?;
        if plant.set_motion(Some(motion)).is_err() {
            refuse!("--motion {}: base motion needs a finite-element rotor ([shaft] in the rig file); {origin} has a rigid [rotor]", m.display());
        }
    }
    Ok(plant)
}

/// Loads the controller for `rig`.
pub fn load_ctrl(args: &CommonArgs, rig: &RigParams) -> Result<amb_control::Controller> {
    amb_control::Controller::new(&load_ctrl_params(args, rig)?)
        .map_err(|e| LaunchError::Refused(format!("{}: {e}", args.files.ctrl.display())))
}

/// The controller file's parameters for `rig` (what [`load_ctrl`] builds
/// the controller from, and what a PIL run downloads to the firmware).
pub fn load_ctrl_params(
    args: &CommonArgs,
    rig: &RigParams,
) -> Result<amb_control::ControllerParams> {
    Ok(amb_config::load_controller(
        &resolve(&args.files.ctrl),
        rig,
    )?)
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

/// One end of the chosen link: sends `T`, receives `R`.
pub type Link<T, R> = Box<dyn Endpoint<Tx = T, Rx = R>>;
/// The plant end of the chosen link.
pub type PlantLink = Link<SensorSample, CurrentCommand>;
/// The controller end of the chosen link.
pub type CtrlLink = Link<CurrentCommand, SensorSample>;

fn iox_settings(args: &CommonArgs) -> amb_link::iox::IoxSettings {
    amb_link::iox::IoxSettings {
        instance: args.instance.clone(),
        ..Default::default()
    }
}

const PIL_IS_AMB_HIL: &str = "the pil link joins this process's plant to the firmware in QEMU: use `amb hil --link pil --firmware IMAGE`";

const INPROC_IS_ONE_PROCESS: &str =
    "the inproc link joins two threads of one process: use `amb hil --link inproc` or `amb sim`";

/// Opens one end of the run's link: `iox` and `can` open that end of each
/// transport.
fn open_link<T: Copy + 'static, R: Copy + 'static>(
    args: &CommonArgs,
    iox: impl FnOnce(&amb_link::iox::IoxSettings) -> Result<Link<T, R>, amb_link::LinkError>,
    can: impl FnOnce(&str, &CanLayout) -> Result<Link<T, R>, amb_link::LinkError>,
) -> Result<Link<T, R>> {
    Ok(match args.link {
        LinkKind::Inproc => refuse!("{INPROC_IS_ONE_PROCESS}"),
        LinkKind::Iceoryx2 => iox(&iox_settings(args))?,
        LinkKind::Can => can(&args.iface, &crate::can::layout(args)?)?,
        LinkKind::Pil => refuse!("{PIL_IS_AMB_HIL}"),
    })
}

/// Opens the plant end.
pub fn open_plant_link(args: &CommonArgs) -> Result<PlantLink> {
    open_link(
        args,
        |s| Ok(Box::new(amb_link::iox::IoxPlantEnd::plant(s)?)),
        |i, l| Ok(Box::new(amb_link::can::open_plant(i, l)?)),
    )
}

/// Opens the controller end.
pub fn open_ctrl_link(args: &CommonArgs) -> Result<CtrlLink> {
    open_link(
        args,
        |s| Ok(Box::new(amb_link::iox::IoxCtrlEnd::ctrl(s)?)),
        |i, l| Ok(Box::new(amb_link::can::open_ctrl(i, l)?)),
    )
}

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

/// Checks `--cpu`: one of the CPUs this process may run on
/// (`0 ..= N-1`).
pub fn check_cpu(args: &CommonArgs) -> Result<()> {
    let n = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    if let Some(c) = args.cpu.filter(|&c| c >= n) {
        refuse!(
            "--cpu {c} is out of range (allowed 0 ..= {}: this machine's {n} CPUs)",
            n - 1
        );
    }
    Ok(())
}

/// Checks a run's duration, s: `> 0 ..= 86400`.
pub fn check_duration(duration_s: f64) -> Result<()> {
    if !(duration_s > 0.0 && duration_s <= 86_400.0) {
        refuse!("--duration {duration_s} is out of range (allowed > 0 ..= 86400 s)");
    }
    Ok(())
}

/// How long a stopped run goes on with the amplifiers off so that the
/// rotor lands in the record, s.
pub const LANDING_S: f64 = 0.05;

/// The plant of a run whose plant loop runs in this process (`amb hil`
/// over inproc or PIL) and its loop settings: a board profile's emulation
/// applied (its rig, limits and resting start; no wire format here), the
/// faults checked and the plant's timed ones scheduled.
pub fn plant_and_loop(
    a: &crate::args::PlantArgs,
    rig: &RigParams,
) -> Result<(amb_plant::Plant, PlantLoopConfig)> {
    let mut plant = build_plant(&a.common, rig)?;
    let mut cfg = plant_loop_config(a.mode, rig, a.duration, a.common.busy_tail_us)?;
    if let Some(p) = board_profile(&a.common)? {
        amb_board::emulator::emulate(&p, &mut plant, &mut cfg)
            .map_err(|e| amb_config::rig_error(&rig_origin(&a.common), &e))?;
    }
    check_faults(&a.common, a.duration)?;
    cfg.faults = faults::plant_schedule(&a.common.faults, rig.period_s());
    Ok((plant, cfg))
}

/// Plant loop settings for a run of `duration_s` at the rig's rate.
pub fn plant_loop_config(
    mode: Mode,
    rig: &RigParams,
    duration_s: f64,
    busy_tail_us: u64,
) -> Result<PlantLoopConfig> {
    check_duration(duration_s)?;
    let period_ns = (rig.period_s() * 1e9).round() as u64;
    if busy_tail_us > period_ns / 1000 {
        refuse!(
            "--busy-tail-us {busy_tail_us} is out of range (allowed 0 ..= {} us, the loop period)",
            period_ns / 1000
        );
    }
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
        landing_ticks: (LANDING_S * rig.exchange_rate_hz).round().max(1.0) as u64,
        ..Default::default()
    }
    .with_rig_limits(rig))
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

/// Checks `--fault` for a run of `duration_s` over the run's link.
pub fn check_faults(args: &CommonArgs, duration_s: f64) -> Result<()> {
    faults::check(&args.faults, duration_s, args.link.as_str())?;
    Ok(())
}

/// The sender-side faults of one process: (drop, corrupt) kinds and seed.
pub(crate) fn tx_faults(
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
    .map_err(|e| faults::FaultSpecError(e.to_string()).into())
}

/// Wraps a link into the receiver-side delay of `kind`, if given.
pub(crate) fn with_delay<T: Copy + 'static, R: Copy + 'static>(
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
