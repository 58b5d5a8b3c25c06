//! The controller's loop: event-driven, answers every sample it receives.
//! The plant owns time; the controller runs when a sample arrives, as an RX
//! interrupt would trigger it on drive electronics.
use std::time::{Duration, Instant};

use amb_control::Controller;
use amb_link::faults::TxFaults;
use amb_link::{CtrlEnd, LinkError, LinkStats, PeerStatus};
use amb_rt::{monotonic_ns, LatencyHistogram};
use amb_signals::can::Status;
use amb_signals::{sample_flags, CurrentCommand};

/// Settings of the controller loop.
#[derive(Clone, Debug)]
pub struct CtrlLoopConfig {
    /// Give up if no sample arrives for this long (after the first one).
    pub sample_timeout: Duration,
    /// Give up if the plant does not start within this long.
    pub start_timeout: Duration,
    /// READY is repeated at this interval until the first sample arrives.
    pub ready_interval: Duration,
    /// Real-time: the plant's period. After answering a sample the loop
    /// sleeps until `wake_margin` before the next one is due and only then
    /// polls, so a SCHED_FIFO controller does not spin a core at 100 %
    /// (which the kernel's RT throttling would punish with 50 ms stalls).
    /// `None` (lockstep): poll at once.
    pub expected_period: Option<Duration>,
    /// How long before the predicted arrival polling starts.
    pub wake_margin: Duration,
    /// Real-time: the plant watchdog. No sample for this long (after the
    /// first) puts the controller into its safe state
    /// ([`Controller::plant_silent`]), sends its safe command and records
    /// it; the plant back, the controller levitates again. `None`
    /// (lockstep: the plant sets the pace): off.
    pub plant_timeout: Option<Duration>,
    /// Faults injected into what the controller sends, from the first
    /// sample on (frames sent before the plant listens reach nobody and
    /// would be counted as injected but never seen).
    pub tx_faults: TxFaults,
    /// The controller's heartbeat frame goes out every this many samples
    /// answered (and at once on entering the safe state), where the link
    /// carries one (CAN); 0: never.
    pub heartbeat_interval: u64,
    /// The rig's spin profile and exchange period (s): before each sample
    /// the controller's gain schedule is set to the profile's speed at the
    /// sample's plant time `tick * period`
    /// ([`Controller::set_speed_rpm`]); `None`: the speed stays 0.
    pub speed_from_spin: Option<(amb_plant::SpinProfile, f64)>,
    /// The live side channel ([`crate::tuning`]): new parameter sets taken
    /// at sample boundaries, snapshots every Nth sample; `None`: off.
    pub live: Option<std::sync::Arc<crate::tuning::CtrlLiveShared>>,
    /// SIGINT / SIGTERM end the loop (a controller process). `false` where
    /// the plant runs in the same process and ends the run itself: it lands
    /// the rotor on the signal and sends END, which the controller must
    /// still be there to answer (`amb hil --link inproc`).
    pub stop_on_signal: bool,
}

impl Default for CtrlLoopConfig {
    fn default() -> Self {
        Self {
            sample_timeout: Duration::from_secs(5),
            start_timeout: Duration::from_secs(30),
            ready_interval: Duration::from_millis(10),
            expected_period: None,
            wake_margin: Duration::from_micros(30),
            plant_timeout: None,
            tx_faults: TxFaults::NONE,
            heartbeat_interval: amb_signals::can_timing::DEFAULT_STATUS_INTERVAL_PERIODS,
            speed_from_spin: None,
            live: None,
            stop_on_signal: true,
        }
    }
}

/// The spin speed of `spin` at the plant time of sample `tick`, r/min (the
/// gain schedule's input; the same in every runner, so their traces agree).
pub fn spin_rpm(spin: &amb_plant::SpinProfile, tick: u32, period_s: f64) -> f64 {
    spin.at(tick as f64 * period_s).0 * 30.0 / std::f64::consts::PI
}

/// What the controller loop measured.
#[derive(Debug, Default)]
pub struct CtrlLoopReport {
    /// Samples answered.
    pub samples: u64,
    /// Ticks missing between consecutive samples (lost or rejected samples).
    pub missed_samples: u64,
    /// The plant's END sample was received (clean end of run).
    pub ended_cleanly: bool,
    /// Controller step time.
    pub compute: LatencyHistogram,
    /// Link counters of the controller's end.
    pub link: LinkStats,
    /// Samples that repeated the one answered last (the plant resending
    /// after a lost answer): answered again with the same command.
    pub resent_commands: u64,
    /// Samples with values out of range (unknown flag bits): rejected,
    /// not answered.
    pub rejected_range: u64,
    /// Samples reporting the board's amplifiers off (`AMP_OFF`).
    pub amp_off_samples: u64,
    /// Levitations the supervisor started by itself (restart onto a board
    /// with its amplifiers off, an amplifier-off spell, the plant back).
    pub recoveries: u64,
    /// The plant watchdog's record.
    pub plant_silent: PlantSilentReport,
    /// The board's status frames (CAN), `None` on other links.
    pub peer: Option<PeerStatus>,
}

impl CtrlLoopReport {
    /// The counters of the live side channel ([`amb_tap::CtrlCounters`]),
    /// with the link's `rejected_frames` and the parameter sets applied
    /// (`retunes`): the summary's values.
    pub fn counters(&self, rejected_frames: u64, retunes: u64) -> amb_tap::CtrlCounters {
        amb_tap::CtrlCounters {
            samples: self.samples,
            missed_samples: self.missed_samples,
            rejected_range: self.rejected_range,
            rejected_frames,
            resent_commands: self.resent_commands,
            amp_off_samples: self.amp_off_samples,
            retunes,
            telemetry_dropped: 0,
        }
    }
}

/// A hook the controller loop calls on every command it computes: after
/// [`Controller::step`], before the command is sent (and inside the timed
/// compute span). It may change the command; it must not allocate or
/// block (it runs in the hot loop). The sensitivity measurement adds its
/// disturbance here; [`run`] uses `()`, which does nothing and compiles
/// away.
pub trait CommandHook {
    /// `cmd` is what `ctrl` just computed for the sample `cmd.answers_tick`.
    fn on_command(&mut self, ctrl: &Controller, cmd: &mut CurrentCommand);
}

/// No hook: the command goes out as the controller computed it.
impl CommandHook for () {
    #[inline(always)]
    fn on_command(&mut self, _ctrl: &Controller, _cmd: &mut CurrentCommand) {}
}

/// What the controller's plant watchdog saw.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlantSilentReport {
    /// Times the plant went silent past the timeout.
    pub events: u64,
    /// Tick of the last sample before the first silence.
    pub first_after_tick: Option<u32>,
    /// The first detection: time from the last sample to the safe state,
    /// in plant periods.
    pub first_detected_after_periods: Option<f64>,
    /// Longest silence, s.
    pub longest_s: f64,
}

/// The controller loop failed.
#[derive(Debug, thiserror::Error)]
pub enum CtrlLoopError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// No sample within the timeout.
    #[error("{}", no_sample_message(*.after_samples, *.waited))]
    NoSample {
        after_samples: u64,
        waited: Duration,
    },
    /// A sample older than one already answered: the plant's ticks only go
    /// up, so another rig's plant is on the link (on CAN: a second rig with
    /// the same ids on the same bus). The run stops rather than mix the two.
    #[error(
        "sample {tick} arrived after sample {answered} was answered, and one plant's ticks only \
         go up: another rig's plant is on this link (on CAN: a second rig with the same ids on \
         the same bus; one rig per bus, or give each rig its own ids in the link file), or this \
         end reads the plant's ticks wrong (another byte order in the board profile?)"
    )]
    ForeignPlant { tick: u32, answered: u32 },
}

/// [`CtrlLoopError::NoSample`]'s message: none at all, or silent after some.
fn no_sample_message(after_samples: u64, waited: Duration) -> String {
    let waited = waited.as_secs_f64();
    if after_samples == 0 {
        format!(
            "no sample from the plant within {waited:.1} s: start amb-plant on the same link and instance"
        )
    } else {
        format!("the plant went silent after {after_samples} samples (nothing for {waited:.1} s)")
    }
}

/// Runs the controller until the plant's END sample, a signal, or a timeout.
pub fn run<L: CtrlEnd>(
    ctrl: &mut Controller,
    link: &mut L,
    cfg: &CtrlLoopConfig,
) -> Result<CtrlLoopReport, CtrlLoopError> {
    run_with_hook(ctrl, link, cfg, &mut ())
}

/// [`run`], handing every command to `hook` before it is sent.
pub fn run_with_hook<L: CtrlEnd, H: CommandHook + ?Sized>(
    ctrl: &mut Controller,
    link: &mut L,
    cfg: &CtrlLoopConfig,
    hook: &mut H,
) -> Result<CtrlLoopReport, CtrlLoopError> {
    let mut rep = CtrlLoopReport::default();
    // Handshake: READY until the first sample.
    let start = Instant::now();
    let first = loop {
        link.send(&CurrentCommand::ready())?;
        if let Some(s) = link.recv_until(Instant::now() + cfg.ready_interval)? {
            break s;
        }
        if start.elapsed() > cfg.start_timeout {
            return Err(CtrlLoopError::NoSample {
                after_samples: 0,
                waited: cfg.start_timeout,
            });
        }
    };
    link.set_tx_faults(cfg.tx_faults)?;
    let known = sample_flags::END | sample_flags::FAULT | sample_flags::AMP_OFF;
    let mut sample = first;
    let mut last_tick: Option<u32> = None;
    let mut last_cmd = CurrentCommand::ready();
    let mut rx_ns = monotonic_ns();
    loop {
        let mut skip = sample.flags & !known != 0;
        if skip {
            rep.rejected_range += 1;
        }
        if let (Some(t), false) = (last_tick, skip) {
            if sample.tick == t && sample.flags & sample_flags::END == 0 {
                // The plant did not get the answer: the same command again.
                link.send(&last_cmd)?;
                rep.resent_commands += 1;
                skip = true;
            } else if sample.tick < t {
                return Err(CtrlLoopError::ForeignPlant {
                    tick: sample.tick,
                    answered: t,
                });
            } else if sample.tick == t {
                // The END sample again (the plant did not get its answer).
                skip = true;
            } else {
                rep.missed_samples += (sample.tick - t - 1) as u64;
            }
        }
        if skip {
            match next(link, cfg, ctrl, last_tick, rx_ns, &mut rep)? {
                Some(s) => {
                    sample = s;
                    rx_ns = monotonic_ns();
                    continue;
                }
                None => break,
            }
        }
        if sample.flags & sample_flags::AMP_OFF != 0 {
            rep.amp_off_samples += 1;
        }
        let t0 = monotonic_ns();
        if let Some(live) = &cfg.live {
            live.take_params(ctrl, sample.tick);
        }
        if let Some((spin, period_s)) = &cfg.speed_from_spin {
            ctrl.set_speed_rpm(spin_rpm(spin, sample.tick, *period_s));
        }
        let mut cmd = ctrl.step(&sample);
        hook.on_command(ctrl, &mut cmd);
        let compute_ns = monotonic_ns() - t0;
        rep.compute.record_ns(compute_ns);
        link.send(&cmd)?;
        last_cmd = cmd;
        rep.samples += 1;
        if let Some(live) = cfg.live.as_ref().filter(|l| l.has_xcp()) {
            let counters = rep.counters(link.stats().rejected(), 0);
            live.xcp_record(
                ctrl,
                sample.tick,
                &sample.adc_counts,
                rx_ns,
                compute_ns,
                counters,
            );
        }
        if let Some(live) = cfg.live.as_ref().filter(|l| l.due(rep.samples)) {
            live.snapshot(ctrl, rep.counters(link.stats().rejected(), 0), sample.tick);
        }
        if cfg.heartbeat_interval > 0 && rep.samples % cfg.heartbeat_interval == 1 {
            link.send_status(&heartbeat(ctrl, &cmd, link.stats(), &rep))?;
        }
        last_tick = Some(sample.tick);
        if sample.flags & sample_flags::END != 0 {
            rep.ended_cleanly = true;
            break;
        }
        if cfg.stop_on_signal && crate::signal::stop_requested() {
            break;
        }
        // A backlog (after a stall) is answered at once; only an empty
        // queue waits, sleeping first when the period is known. In real
        // time only the newest sample of a backlog is worth answering (the
        // plant holds the newest command): the older ones are skipped and
        // counted as missed, and the receive buffer is emptied so it never
        // stays full.
        if let Some(mut s) = link.try_recv()? {
            if cfg.expected_period.is_some() {
                while s.flags & sample_flags::END == 0 {
                    match link.try_recv()? {
                        Some(newer) => s = newer,
                        None => break,
                    }
                }
            }
            sample = s;
            rx_ns = monotonic_ns();
            continue;
        }
        if let Some(t) = cfg.expected_period {
            let wake = rx_ns + (t.saturating_sub(cfg.wake_margin)).as_nanos() as u64;
            if wake > monotonic_ns() {
                amb_rt::sleep_until_ns(wake);
            }
        }
        match next(link, cfg, ctrl, last_tick, rx_ns, &mut rep)? {
            Some(s) => {
                sample = s;
                rx_ns = monotonic_ns();
            }
            None => break,
        }
    }
    rep.recoveries = ctrl.recoveries();
    rep.link = link.stats();
    rep.peer = link.peer_status();
    Ok(rep)
}

/// The controller's heartbeat: supervisor state (0 idle, 1 levitate, 2
/// run, 3 land, 4 fault), the flags of its last command, its rejections.
fn heartbeat(
    ctrl: &Controller,
    cmd: &CurrentCommand,
    link: LinkStats,
    rep: &CtrlLoopReport,
) -> Status {
    Status {
        state: ctrl.state().code(),
        flags: (cmd.flags & 0x0F) as u8,
        rejected: (link.rejected() + rep.rejected_range).min(u16::MAX as u64) as u16,
        tick16: cmd.answers_tick as u16,
    }
}

/// Waits for the next sample: `None` on a stop signal, an error after
/// `sample_timeout`. Past `plant_timeout` the controller goes to its safe
/// state once per silence and the silence is recorded.
fn next<L: CtrlEnd>(
    link: &mut L,
    cfg: &CtrlLoopConfig,
    ctrl: &mut Controller,
    last_tick: Option<u32>,
    last_rx_ns: u64,
    rep: &mut CtrlLoopReport,
) -> Result<Option<amb_signals::SensorSample>, CtrlLoopError> {
    // The silence counts from the last sample received.
    let ago = Duration::from_nanos(monotonic_ns().saturating_sub(last_rx_ns));
    let now0 = Instant::now();
    let since = now0.checked_sub(ago).unwrap_or(now0);
    let deadline = now0 + cfg.sample_timeout;
    let silent_at = cfg.plant_timeout.map(|d| since + d);
    let mut silent = false;
    loop {
        let mut until = deadline.min(Instant::now() + Duration::from_millis(50));
        if let (Some(at), false) = (silent_at, silent) {
            until = until.min(at);
        }
        if let Some(s) = link.recv_until(until)? {
            if silent {
                let d = since.elapsed().as_secs_f64();
                rep.plant_silent.longest_s = rep.plant_silent.longest_s.max(d);
            }
            return Ok(Some(s));
        }
        let now = Instant::now();
        if let (Some(at), false) = (silent_at, silent) {
            if now >= at {
                silent = true;
                ctrl.plant_silent();
                if let Some(t) = last_tick {
                    let safe = ctrl.safe_command(t);
                    link.send(&safe)?;
                    let mut hb = heartbeat(ctrl, &safe, link.stats(), rep);
                    hb.state = 5;
                    link.send_status(&hb)?;
                }
                let p = &mut rep.plant_silent;
                p.events += 1;
                if p.first_after_tick.is_none() {
                    p.first_after_tick = last_tick;
                    if let Some(period) = cfg.expected_period {
                        p.first_detected_after_periods =
                            Some((now - since).as_secs_f64() / period.as_secs_f64());
                    }
                }
            }
        }
        if cfg.stop_on_signal && crate::signal::stop_requested() {
            return Ok(None);
        }
        if now >= deadline {
            return Err(CtrlLoopError::NoSample {
                after_samples: rep.samples,
                waited: cfg.sample_timeout,
            });
        }
    }
}
