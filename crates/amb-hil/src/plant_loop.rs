//! The plant's loop: publishes sample k at tick k, applies the command that
//! answers sample k from tick k+1 on, steps the physics, records the tick.
use std::sync::atomic::{AtomicI32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;

use amb_link::{LinkError, LinkStats, PeerStatus, PlantEnd};
use amb_plant::{Observation, PlantModel};
use amb_rt::{monotonic_ns, DeadlineClock, LatencyHistogram, OverrunPolicy};
use amb_signals::can::Status;
use amb_signals::{command_flags, sample_flags, CurrentCommand, SensorSample, AXES};
use amb_tap::PlantCounters;

use crate::faults::{FaultKind, FaultRecord, TimedFault};
use crate::trace::{RecordTx, TraceRow};
use crate::Mode;

/// Settings of the plant loop.
#[derive(Clone, Debug)]
pub struct PlantLoopConfig {
    /// Lockstep (deterministic) or real-time.
    pub mode: Mode,
    /// Ticks to run (>= 1).
    pub steps: u64,
    /// Lockstep: how long to wait for a command in all, resending the
    /// sample every [`PlantLoopConfig::retry`], before the command watchdog
    /// trips (the controller is taken for dead; the plant then runs on at
    /// the real-time rate with its amplifiers off until it answers again).
    pub command_timeout: Duration,
    /// Lockstep: resend the sample when its answer has not come this long
    /// after it was sent (a frame lost or rejected on the way there or
    /// back); the controller answers a repeated sample with the command it
    /// already computed, so the trace is the same as without the loss.
    pub retry: Duration,
    /// How long to wait for the controller's READY before giving up.
    pub handshake_timeout: Duration,
    /// Real-time: spin this long before each deadline instead of sleeping, ns.
    pub busy_tail_ns: u64,
    /// Real-time: after publishing sample k, poll for its answer this long at
    /// most before stepping (times the sensor-to-command latency), ns;
    /// capped so the step still ends before the next deadline.
    pub answer_poll_ns: u64,
    /// Real-time: the answer's minimum waiting time even when the tick is
    /// behind its deadline, ns (never more than `answer_poll_ns`).
    pub min_answer_wait_ns: u64,
    /// Real-time: overrun policy.
    pub overrun: OverrunPolicy,
    /// Real-time: the amplifier board's command watchdog, periods
    /// ([`amb_plant::AmplifierParams::command_watchdog_periods`]): after
    /// this many on-time ticks in a row without a new valid command the
    /// amplifiers go off. Ticks the plant itself runs late (catching up a
    /// stall of its own) do not count: the controller had no chance to
    /// answer them. 0 disables the watchdog.
    pub watchdog_periods: u32,
    /// A sensor-axis displacement beyond this (per axis, m; the AMB air
    /// gap: the rotor cannot get there) or any non-finite value stops the
    /// run as a numerical blow-up.
    pub blowup_limit_m: [f64; AXES],
    /// Largest valid coil command, counts (the amplifier's current limit);
    /// a command above it is rejected and counted, never applied.
    pub max_coil_counts: u16,
    /// Timed faults to inject ([`crate::faults`]), in tick order.
    pub faults: Vec<TimedFault>,
    /// The controller's process id, for `kill-ctrl` (`amb hil` updates it
    /// after a restart); 0: none known.
    pub ctrl_pid: Arc<AtomicI32>,
    /// Where `restart-ctrl` is announced (to the process that restarts
    /// the controller); the tick it was due at.
    pub events: Option<Arc<ArrayQueue<(FaultKind, u64)>>>,
    /// The board's status frame goes out every this many ticks, where the
    /// link carries one (CAN); 0: never.
    pub status_interval: u64,
    /// A stop request (SIGINT/SIGTERM, the launcher gone) does not end the
    /// run at once: the amplifiers go off and the plant runs this many
    /// more ticks without commands, so the rotor lands on its touchdown
    /// bearings in the record (a free fall through a 0.25 mm clearance
    /// takes 7 ms). 0: end at once.
    pub landing_ticks: u64,
    /// The board's controller-heartbeat timeout, ticks (a board profile's
    /// `heartbeat.controller_heartbeat_timeout_ms`): once a heartbeat has
    /// been seen, this many ticks without a new one switch the amplifiers
    /// off, as the command watchdog does; they come on again with the next
    /// valid command once heartbeats come again. 0: not watched (links
    /// without status frames have none).
    pub heartbeat_timeout_ticks: u64,
    /// Where the loop keeps its counters for the live side channel
    /// (`crate::live`): relaxed atomic stores at every tick, nothing
    /// else; `None`: not kept.
    pub live: Option<Arc<PlantLiveCounters>>,
}

impl PlantLoopConfig {
    /// `self` with the limits the rig sets: the board's command watchdog
    /// ([`amb_plant::AmplifierParams::command_watchdog_periods`]), the
    /// blow-up limit at the AMB air gaps, and the largest valid coil
    /// command at the amplifier's current limit.
    pub fn with_rig_limits(self, rig: &amb_plant::RigParams) -> Self {
        let radial_gap_m = rig.radial_amb[0].air_gap_m.min(rig.radial_amb[1].air_gap_m);
        Self {
            watchdog_periods: rig.amplifier.command_watchdog_periods,
            blowup_limit_m: [
                radial_gap_m,
                radial_gap_m,
                radial_gap_m,
                radial_gap_m,
                rig.axial_amb.air_gap_m,
            ],
            max_coil_counts: (rig.amplifier.max_current_a / rig.scaling.current_a_per_count)
                .ceil()
                .min(u16::MAX as f64) as u16,
            ..self
        }
    }
}

impl Default for PlantLoopConfig {
    /// Lockstep, one tick, generous timeouts, no faults, watchdog of 3
    /// periods, no blow-up limit below 1 m, every command count valid.
    fn default() -> Self {
        Self {
            mode: Mode::Lockstep,
            steps: 1,
            command_timeout: Duration::from_secs(5),
            retry: Duration::from_millis(5),
            handshake_timeout: Duration::from_secs(60),
            busy_tail_ns: 0,
            answer_poll_ns: 50_000,
            min_answer_wait_ns: 20_000,
            overrun: OverrunPolicy::CatchUp,
            watchdog_periods: 3,
            blowup_limit_m: [1.0; AXES],
            max_coil_counts: u16::MAX,
            faults: Vec::new(),
            ctrl_pid: Arc::new(AtomicI32::new(0)),
            events: None,
            status_interval: amb_signals::can_timing::DEFAULT_STATUS_INTERVAL_PERIODS,
            landing_ticks: 0,
            heartbeat_timeout_ticks: 0,
            live: None,
        }
    }
}

/// The run stopped on a numerical blow-up: where, and the plant state
/// before and at it.
#[derive(Clone, Copy, Debug)]
pub struct BlowUp {
    /// Tick at which the state was first bad.
    pub tick: u64,
    /// Plant time then, s.
    pub time_s: f64,
    /// The last good observation (the row of the tick before).
    pub before: Observation,
    /// The bad observation.
    pub at: Observation,
    /// True if a value was NaN or infinite (else: beyond the limit).
    pub non_finite: bool,
}

/// The command watchdog's record.
#[derive(Clone, Copy, Debug, Default)]
pub struct WatchdogReport {
    /// Times the amplifiers went off.
    pub trips: u64,
    /// Ticks with the amplifiers off.
    pub off_ticks: u64,
    /// Longest spell off, ticks.
    pub longest_off_ticks: u64,
    /// Amplifiers off at the end of the run.
    pub off_at_end: bool,
    /// Of the trips, those of the controller-heartbeat timeout
    /// ([`PlantLoopConfig::heartbeat_timeout_ticks`]).
    pub heartbeat_trips: u64,
}

/// What the plant loop measured.
#[derive(Debug, Default)]
pub struct PlantLoopReport {
    /// Ticks run.
    pub steps: u64,
    /// Ticks at which the command answering the previous sample was not there
    /// (the newest one received was held instead).
    pub late_commands: u64,
    /// Commands that arrived after a newer one had been applied, or answered
    /// a sample the plant never sent; ignored.
    pub stale_commands: u64,
    /// Commands rejected for values out of range (a coil count above the
    /// amplifier's limit, unknown flag bits, READY with currents); never
    /// applied.
    pub rejected_range: u64,
    /// Lockstep: samples sent again because their answer did not come.
    pub resent_samples: u64,
    /// Trace rows lost to a full record queue.
    pub records_dropped: u64,
    /// True if SIGINT/SIGTERM ended the run early.
    pub interrupted: bool,
    /// Ticks run after the stop request with the amplifiers off
    /// ([`PlantLoopConfig::landing_ticks`]).
    pub landing_ticks: u64,
    /// Link counters of the plant's end.
    pub link: LinkStats,
    /// Wake-up latency past each deadline (real-time mode).
    pub wakeup: LatencyHistogram,
    /// Period jitter: |actual period - nominal| (real-time mode).
    pub period_jitter: LatencyHistogram,
    /// Physics step time per tick.
    pub compute: LatencyHistogram,
    /// Sample k sent to command answering k received (real-time mode).
    pub loop_latency: LatencyHistogram,
    /// Deadline overruns and skipped deadlines (real-time mode).
    pub overruns: u64,
    /// Deadlines skipped by the overrun policy.
    pub skipped: u64,
    /// The command watchdog.
    pub watchdog: WatchdogReport,
    /// The timed faults injected and when the plant detected them.
    pub faults: Vec<FaultRecord>,
    /// Set if the run stopped on a numerical blow-up.
    pub blow_up: Option<BlowUp>,
    /// The controller's heartbeat frames (CAN), `None` on other links.
    pub peer: Option<PeerStatus>,
}

/// The plant loop failed.
#[derive(Debug, thiserror::Error)]
pub enum PlantLoopError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// No READY from the controller within the handshake timeout.
    #[error(
        "no controller answered within {:.1} s: start amb-ctrl on the same link and instance",
        .0.as_secs_f64()
    )]
    NoController(Duration),
    /// Lockstep: the command answering `tick` did not arrive in time.
    #[error(
        "lockstep fault: no command answering sample {tick} within {:.3} s (controller stalled or died)",
        .waited.as_secs_f64()
    )]
    CommandTimeout { tick: u64, waited: Duration },
    /// A command answered a sample this plant has not sent yet: another
    /// rig's controller is on the link (on CAN: a second rig with the same
    /// ids on the same bus). The run stops rather than mix the two.
    #[error(
        "a command answers sample {answers_tick}, but the newest sample sent is {newest_sent}: \
         another rig's controller is on this link (on CAN: a second rig with the same ids on the \
         same bus; one rig per bus, or give each rig its own ids in the link file), or this end \
         reads the controller's ticks wrong (another byte order in the board profile?)"
    )]
    ForeignController { answers_tick: u32, newest_sent: u32 },
}

/// Waits for the controller's READY handshake.
pub fn handshake<L: PlantEnd>(link: &mut L, timeout: Duration) -> Result<(), PlantLoopError> {
    let deadline = Instant::now() + timeout;
    loop {
        match link.recv_until(deadline)? {
            Some(c) if c.is_ready() => break,
            Some(_) => continue, // leftovers of an earlier run: ignore
            None => return Err(PlantLoopError::NoController(timeout)),
        }
    }
    // Swallow further READYs already queued.
    while link.try_recv()?.is_some() {}
    Ok(())
}

/// True if every value of the observation is finite.
fn finite(o: &Observation) -> bool {
    o.sensor_displacement_m
        .iter()
        .chain(&o.coil_current_a)
        .chain(&o.amb_force_n)
        .chain(&o.tdb_normal_force_n)
        .all(|x| x.is_finite())
}

/// Runs the plant loop after a successful [`handshake`].
///
/// At tick k: (real-time: wait for the deadline) inject the timed faults
/// due; check the state (a blow-up stops the run); take the command
/// answering k-1 (lockstep: wait for it, resending sample k-1 every
/// `retry`; real-time: use the newest received, count a late command if it
/// is not the answer to k-1); run the command watchdog; publish sample k
/// (flag `AMP_OFF` while the amplifiers are off); step the physics one
/// period; record the row.
pub fn run<P: PlantModel, L: PlantEnd>(
    plant: &mut P,
    link: &mut L,
    cfg: &PlantLoopConfig,
    rec: &RecordTx,
) -> Result<PlantLoopReport, PlantLoopError> {
    let mut rep = PlantLoopReport {
        faults: Vec::with_capacity(cfg.faults.len()),
        ..Default::default()
    };
    let period_ns = (plant.period_s() * 1e9).round() as u64;
    let period = Duration::from_nanos(period_ns);
    // Before any answer the amplifiers get no ENABLE: zero current.
    let mut applied = CurrentCommand {
        answers_tick: u32::MAX,
        ..Default::default()
    };
    // Newest command received but not yet applied.
    let mut pending: Option<CurrentCommand> = None;
    let mut clock = DeadlineClock::new(
        period_ns,
        monotonic_ns() + 2 * period_ns,
        cfg.overrun,
        cfg.busy_tail_ns,
    );
    let mut last_wake = 0u64;
    let mut last_compute_ns = 0u64;
    let steps = cfg.steps.max(1);

    // Command watchdog: on-time ticks since the last new valid command.
    let mut silent_ticks = 0u64;
    let mut armed = false;
    let mut amps_off = false;
    let mut off_since = 0u64;
    let mut next_fault = 0usize;
    let mut mute_until = 0u64;
    let mut prev_obs = plant.observe();
    let mut prev_sample: Option<SensorSample> = None;

    let mut end_sample: Option<SensorSample> = None;
    // Set at a stop request: the last tick of the landing that follows.
    let mut landing_until: Option<u64> = None;
    let mut landing_from = 0u64;
    // Controller heartbeats: how many so far, and the tick the last came.
    let mut heartbeats = 0u64;
    let mut heartbeat_tick: Option<u64> = None;
    let mut k: u64 = 0;
    while k < steps {
        let mut row = TraceRow::default();
        let mut on_time = true;
        if cfg.mode == Mode::Realtime {
            let (deadline, woke) = clock.wait();
            row.wall_wakeup_latency_ns = woke - deadline;
            rep.wakeup.record_ns(woke - deadline);
            on_time = woke - deadline < period_ns;
            if k > 0 {
                rep.period_jitter
                    .record_ns((woke - last_wake).abs_diff(period_ns));
            }
            last_wake = woke;
        }
        // Timed faults due now.
        while let Some(f) = cfg.faults.get(next_fault).filter(|f| f.tick <= k) {
            next_fault += 1;
            let mut detected_tick = None;
            match f.kind {
                FaultKind::KillCtrl => {
                    let pid = cfg.ctrl_pid.load(Ordering::Relaxed);
                    if pid > 0 {
                        // SAFETY: kill(2) with a plain pid and signal number.
                        unsafe {
                            libc::kill(pid, libc::SIGKILL);
                        }
                    }
                }
                FaultKind::RestartCtrl => {
                    if let Some(q) = &cfg.events {
                        let _ = q.push((FaultKind::RestartCtrl, k));
                    }
                    if !amps_off {
                        detected_tick = Some(k);
                    }
                }
                FaultKind::MutePlant => mute_until = k + f.ticks.max(1),
                FaultKind::Nan => plant.inject_non_finite(),
                _ => {}
            }
            rep.faults.push(FaultRecord {
                kind: f.kind,
                at_tick: k,
                detected_tick,
            });
            row.fault = Some(f.kind);
        }
        let muted = k < mute_until;
        let stop = crate::signal::stop_requested();
        if stop && landing_until.is_none() && cfg.landing_ticks > 0 && k + 1 < steps {
            landing_until = Some((k + cfg.landing_ticks - 1).min(steps - 1));
            landing_from = k;
            if !amps_off {
                amps_off = true;
                off_since = k;
                plant.set_amplifiers_off(true);
            }
        }
        let landing = landing_until.is_some();
        let last = k + 1 == steps || landing_until == Some(k) || (stop && cfg.landing_ticks == 0);
        if last && k + 1 != steps {
            rep.interrupted = true;
        }
        row.obs = plant.observe();
        // Blow-up guard: never a non-finite value in the trace.
        let bad = !finite(&row.obs)
            || row
                .obs
                .sensor_displacement_m
                .iter()
                .zip(&cfg.blowup_limit_m)
                .any(|(x, lim)| x.abs() > *lim);
        if bad {
            rep.blow_up = Some(BlowUp {
                tick: k,
                time_s: plant.time_s(),
                before: prev_obs,
                at: row.obs,
                non_finite: !finite(&row.obs),
            });
            for r in rep.faults.iter_mut() {
                if r.kind == FaultKind::Nan && r.detected_tick.is_none() {
                    r.detected_tick = Some(k);
                }
            }
            break;
        }
        prev_obs = row.obs;
        let mut sample = SensorSample {
            tick: k as u32,
            flags: if last { sample_flags::END } else { 0 },
            adc_counts: plant.read_sensors(),
        };
        row.tick = sample.tick;
        row.time_s = plant.time_s();
        row.sensor_counts = sample.adc_counts;

        // The command answering k-1 is due now.
        let mut fresh = false;
        if k > 0 && !landing {
            let want = (k - 1) as u32;
            match cfg.mode {
                Mode::Lockstep if !amps_off => {
                    let start = Instant::now();
                    let give_up = start + cfg.command_timeout;
                    let mut resend_at = start + cfg.retry;
                    loop {
                        if pending.is_some_and(|c| c.answers_tick == want) {
                            break;
                        }
                        let now = Instant::now();
                        if now >= give_up {
                            if cfg.watchdog_periods == 0 {
                                return Err(PlantLoopError::CommandTimeout {
                                    tick: k - 1,
                                    waited: cfg.command_timeout,
                                });
                            }
                            // Taken for dead: the watchdog trips below.
                            armed = true;
                            silent_ticks = u64::MAX;
                            break;
                        }
                        if now >= resend_at {
                            if let Some(s) = prev_sample {
                                link.send(&s)?;
                                rep.resent_samples += 1;
                            }
                            resend_at = now + cfg.retry;
                        }
                        if let Some(c) = link.recv_until(give_up.min(resend_at))? {
                            accept(c, want, &applied, &mut pending, &mut rep, cfg)?;
                        }
                    }
                }
                Mode::Lockstep => {
                    // No controller: run on at the real-time rate, listening.
                    std::thread::sleep(period);
                    while let Some(c) = link.try_recv()? {
                        accept(c, want, &applied, &mut pending, &mut rep, cfg)?;
                    }
                }
                Mode::Realtime => {
                    while let Some(c) = link.try_recv()? {
                        accept(c, want, &applied, &mut pending, &mut rep, cfg)?;
                    }
                    if pending.is_none_or(|c| c.answers_tick != want) {
                        rep.late_commands += 1;
                    }
                }
            }
            if let Some(c) = pending.take() {
                applied = c;
                fresh = true;
            }
        }
        // The controller's heartbeat, where the link carries one.
        let mut heartbeat_lost = false;
        if cfg.heartbeat_timeout_ticks > 0 {
            if let Some(p) = link.peer_status() {
                if p.received > heartbeats {
                    heartbeats = p.received;
                    heartbeat_tick = Some(k);
                }
            }
            heartbeat_lost = heartbeat_tick.is_some_and(|t| k - t > cfg.heartbeat_timeout_ticks);
        }
        // Command watchdog (real-time: counted in on-time ticks; lockstep:
        // tripped above when the controller stopped answering).
        if fresh {
            armed = true;
            silent_ticks = 0;
            if amps_off && !heartbeat_lost && applied.flags & command_flags::ENABLE != 0 {
                amps_off = false;
                plant.set_amplifiers_off(false);
                let spell = k - off_since;
                rep.watchdog.longest_off_ticks = rep.watchdog.longest_off_ticks.max(spell);
                for r in rep.faults.iter_mut() {
                    if r.kind == FaultKind::RestartCtrl && r.detected_tick.is_none() {
                        r.detected_tick = Some(k);
                    }
                }
            }
        } else if armed && k > 0 && (on_time || silent_ticks == u64::MAX) {
            silent_ticks = silent_ticks.saturating_add(1);
        }
        let command_lost =
            armed && cfg.watchdog_periods > 0 && silent_ticks >= cfg.watchdog_periods as u64;
        if !amps_off && (command_lost || heartbeat_lost) {
            if heartbeat_lost && !command_lost {
                rep.watchdog.heartbeat_trips += 1;
            }
            amps_off = true;
            off_since = k;
            plant.set_amplifiers_off(true);
            rep.watchdog.trips += 1;
            for r in rep.faults.iter_mut() {
                if r.kind == FaultKind::KillCtrl && r.detected_tick.is_none() {
                    r.detected_tick = Some(k);
                }
            }
        }
        if amps_off {
            rep.watchdog.off_ticks += 1;
            sample.flags |= sample_flags::AMP_OFF;
        }
        if !muted {
            link.send(&sample)?;
            if cfg.status_interval > 0 && k.is_multiple_of(cfg.status_interval) {
                let rejected = link.stats().rejected() + rep.rejected_range;
                link.send_status(&Status {
                    state: amps_off as u8,
                    flags: (sample.flags & 0x0F) as u8,
                    rejected: rejected.min(u16::MAX as u64) as u16,
                    tick16: k as u16,
                })?;
            }
        }
        let sent_at_ns = monotonic_ns();
        prev_sample = (!muted).then_some(sample);
        if last {
            end_sample = Some(sample);
        }

        row.applied_answers_tick = applied.answers_tick;
        row.applied_flags = applied.flags;
        row.applied_coil_counts = applied.coil_counts;
        row.amplifiers_off = amps_off;
        row.landing = landing;

        if cfg.mode == Mode::Realtime && !muted && !landing {
            // Poll for the answer to sample k until it comes or the window
            // closes, then step. The answer is applied only from tick k+1,
            // so waiting here changes nothing in the trace; it times the
            // sensor-to-command latency exactly. The window leaves the step
            // its time before the next deadline.
            // When behind (an overrun being caught up) the answer still gets
            // `min_answer_wait_ns`: the tick is late anyway, and a held
            // command for every caught-up tick would open the loop.
            let by_deadline = clock
                .next_deadline_ns()
                .saturating_sub(2 * last_compute_ns + 5_000);
            let until = (sent_at_ns + cfg.answer_poll_ns)
                .min(by_deadline.max(sent_at_ns + cfg.min_answer_wait_ns));
            let want = k as u32;
            loop {
                if let Some(c) = link.try_recv()? {
                    let now = monotonic_ns();
                    if c.answers_tick == want && !c.is_ready() {
                        row.wall_loop_latency_ns = now - sent_at_ns;
                        rep.loop_latency.record_ns(now - sent_at_ns);
                    }
                    accept(c, want, &applied, &mut pending, &mut rep, cfg)?;
                    if pending.is_some_and(|p| p.answers_tick == want) {
                        break;
                    }
                    continue;
                }
                if monotonic_ns() >= until {
                    break;
                }
                std::hint::spin_loop();
            }
        }

        let t0 = monotonic_ns();
        plant.step(&applied);
        let t1 = monotonic_ns();
        rep.compute.record_ns(t1 - t0);
        last_compute_ns = t1 - t0;

        if !rec.push(row) {
            rep.records_dropped += 1;
        }
        if let Some(live) = &cfg.live {
            live.store(&rep, k + 1, clock.overruns, clock.skipped);
            if k.is_multiple_of(64) {
                live.store_rejected_frames(link.stats().rejected());
            }
        }
        k += 1;
        if last {
            break;
        }
    }
    rep.steps = k;
    if landing_until.is_some() {
        rep.landing_ticks = k - landing_from;
    }
    rep.overruns = clock.overruns;
    rep.skipped = clock.skipped;
    rep.watchdog.off_at_end = amps_off;
    if amps_off {
        rep.watchdog.longest_off_ticks = rep.watchdog.longest_off_ticks.max(k - off_since);
    }
    // Let the controller's answer to the END sample arrive (not applied).
    // A real-time link may have dropped the END sample (a receive buffer
    // full after a stall of the controller): send it again every 10 ms
    // until it is answered, for at most 200 ms. After a blow-up, send one
    // END so the controller stops too.
    if end_sample.is_none() && rep.blow_up.is_some() {
        end_sample = Some(SensorSample {
            tick: k as u32,
            flags: sample_flags::END,
            adc_counts: [0; AXES],
        });
        if let Some(e) = end_sample {
            let _ = link.send(&e);
        }
    }
    let deadline = Instant::now() + Duration::from_millis(200);
    'end: while Instant::now() < deadline {
        let retry = (Instant::now() + Duration::from_millis(10)).min(deadline);
        while let Some(c) = link.recv_until(retry)? {
            if c.answers_tick as u64 + 1 >= k {
                break 'end;
            }
        }
        // A peer that is gone has nothing left to answer.
        if let Some(end) = end_sample {
            if link.send(&end).is_err() {
                break;
            }
        }
    }
    rep.link = link.stats();
    rep.peer = link.peer_status();
    Ok(rep)
}

/// Files a received command: keeps the newest answer not newer than `want`
/// (the newest sample sent), counts anything older than what was applied as
/// stale, rejects and counts a command with values out of range. A command
/// answering a sample not sent yet cannot come from this rig's controller:
/// [`PlantLoopError::ForeignController`].
#[inline]
fn accept(
    c: CurrentCommand,
    want: u32,
    applied: &CurrentCommand,
    pending: &mut Option<CurrentCommand>,
    rep: &mut PlantLoopReport,
    cfg: &PlantLoopConfig,
) -> Result<(), PlantLoopError> {
    if c.is_ready() {
        if c.flags != command_flags::READY || c.coil_counts.iter().any(|&n| n != 0) {
            rep.rejected_range += 1;
        }
        return Ok(());
    }
    let known = command_flags::ENABLE | command_flags::FAULT;
    if c.flags & !known != 0 || c.coil_counts.iter().any(|&n| n > cfg.max_coil_counts) {
        rep.rejected_range += 1;
        return Ok(());
    }
    if c.answers_tick > want {
        return Err(PlantLoopError::ForeignController {
            answers_tick: c.answers_tick,
            newest_sent: want,
        });
    }
    let newer_than_applied =
        applied.answers_tick == u32::MAX || c.answers_tick > applied.answers_tick;
    let newer_than_pending = pending.is_none_or(|p| c.answers_tick > p.answers_tick);
    if c.answers_tick <= want && newer_than_applied && newer_than_pending {
        *pending = Some(c);
    } else {
        rep.stale_commands += 1;
    }
    Ok(())
}

/// The plant loop's counters for the live side channel: stored with
/// relaxed atomics at each tick ([`PlantLoopConfig::live`]).
#[derive(Debug, Default)]
pub struct PlantLiveCounters {
    steps: AtomicU64,
    late_commands: AtomicU64,
    stale_commands: AtomicU64,
    rejected_range: AtomicU64,
    rejected_frames: AtomicU64,
    overruns: AtomicU64,
    skipped: AtomicU64,
    resent_samples: AtomicU64,
    records_dropped: AtomicU64,
    watchdog_trips: AtomicU64,
    amplifiers_off_ticks: AtomicU64,
}

impl PlantLiveCounters {
    /// Stores the loop's counters after `steps` ticks. Relaxed stores
    /// only: no lock, no allocation.
    #[inline]
    pub fn store(&self, rep: &PlantLoopReport, steps: u64, overruns: u64, skipped: u64) {
        let r = Ordering::Relaxed;
        self.steps.store(steps, r);
        self.late_commands.store(rep.late_commands, r);
        self.stale_commands.store(rep.stale_commands, r);
        self.rejected_range.store(rep.rejected_range, r);
        self.overruns.store(overruns, r);
        self.skipped.store(skipped, r);
        self.resent_samples.store(rep.resent_samples, r);
        self.records_dropped.store(rep.records_dropped, r);
        self.watchdog_trips.store(rep.watchdog.trips, r);
        self.amplifiers_off_ticks.store(rep.watchdog.off_ticks, r);
    }

    /// Stores the link's rejected frames.
    #[inline]
    pub fn store_rejected_frames(&self, n: u64) {
        self.rejected_frames.store(n, Ordering::Relaxed);
    }

    /// The counters now.
    pub fn snapshot(&self) -> PlantCounters {
        let r = Ordering::Relaxed;
        PlantCounters {
            steps: self.steps.load(r),
            late_commands: self.late_commands.load(r),
            stale_commands: self.stale_commands.load(r),
            rejected_range: self.rejected_range.load(r),
            rejected_frames: self.rejected_frames.load(r),
            overruns: self.overruns.load(r),
            skipped: self.skipped.load(r),
            resent_samples: self.resent_samples.load(r),
            records_dropped: self.records_dropped.load(r),
            telemetry_dropped: 0,
            watchdog_trips: self.watchdog_trips.load(r),
            amplifiers_off_ticks: self.amplifiers_off_ticks.load(r),
        }
    }
}
