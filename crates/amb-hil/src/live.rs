//! The plant's live side channel ([`amb_tap`]): counters the loop keeps in
//! atomics, and a thread off the loop that takes every trace row (from the
//! recorder, [`crate::trace::Recorder::start_forwarding`]) and
//! - detects the run's events (faults, watchdog trips, touchdowns,
//!   levitation gained and lost) and publishes them;
//! - publishes every Nth row as [`PlantTelemetry`] with the counters and
//!   the latency histograms;
//! - writes the recording ([`crate::recording`], `--record`);
//! - keeps the drop log ([`crate::droplog`]) and takes triggers from the
//!   panel.
//!
//! The loop's part is relaxed atomic stores at each tick, nothing else: a
//! slow or absent reader, a full queue, a failing file cost the loop
//! nothing; what is lost is counted.
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;

use amb_tap::telemetry::{plant_flags, TapPublisher, TapReader};
use amb_tap::trigger::Trigger;
use amb_tap::{Event, EventKind, EventSource, Histogram, PlantCounters, PlantTelemetry};

use crate::droplog::{DropLog, DropLogConfig};
pub use crate::plant_loop::PlantLiveCounters;
use crate::plant_loop::PlantLoopReport;
use crate::recording::TraceRecording;
use crate::trace::{LevitationCheck, TraceRow};

/// The counters of a finished run, from its report: the values its
/// summary prints.
pub fn final_counters(rep: &PlantLoopReport) -> PlantCounters {
    PlantCounters {
        steps: rep.steps,
        late_commands: rep.late_commands,
        stale_commands: rep.stale_commands,
        rejected_range: rep.rejected_range,
        rejected_frames: rep.link.rejected(),
        overruns: rep.overruns,
        skipped: rep.skipped,
        resent_samples: rep.resent_samples,
        records_dropped: rep.records_dropped,
        telemetry_dropped: 0,
        watchdog_trips: rep.watchdog.trips,
        amplifiers_off_ticks: rep.watchdog.off_ticks,
    }
}

/// The events of a run's end that no row carries: the row of a blow-up
/// is never recorded (no non-finite value in the trace), so the fault
/// injected at its tick and the blow-up itself come from the report.
pub fn final_events(rep: &PlantLoopReport) -> Vec<Event> {
    let mut v = Vec::new();
    if let Some(b) = &rep.blow_up {
        for f in rep.faults.iter().filter(|f| f.at_tick == b.tick) {
            v.push(Event::new(
                EventSource::Plant,
                EventKind::Fault,
                b.tick,
                b.time_s,
                &format!("fault {} injected", f.kind.name()),
            ));
        }
        let what = if b.non_finite {
            "a non-finite value"
        } else {
            "a displacement past the air gap"
        };
        v.push(Event::new(
            EventSource::Plant,
            EventKind::BlowUp,
            b.tick,
            b.time_s,
            &format!("the plant blew up ({what}): the run stopped"),
        ));
    }
    v
}

/// What the live thread gets at the end of a run, from its report.
#[derive(Clone, Debug, Default)]
pub struct PlantFinal {
    /// The run's counters ([`final_counters`]).
    pub counters: PlantCounters,
    /// Events no row carries ([`final_events`]).
    pub events: Vec<Event>,
}

impl PlantFinal {
    /// The end of the run `rep` reports.
    pub fn of(rep: &PlantLoopReport) -> Self {
        Self {
            counters: final_counters(rep),
            events: final_events(rep),
        }
    }
}

/// Settings of the plant's live side channel.
#[derive(Clone, Debug)]
pub struct PlantLiveConfig {
    /// The instance the services live under.
    pub instance: String,
    /// Publish telemetry every this many ticks; 0: publish nothing (the
    /// recording and the drop log still work).
    pub decimation: u64,
    /// Write the recording here (MDF4).
    pub record: Option<PathBuf>,
    /// Keep a drop log.
    pub drop_log: Option<DropLogConfig>,
    /// Exchange rate, Hz.
    pub rate_hz: f64,
    /// Radial and axial touchdown clearance, m.
    pub clearance_m: [f64; 2],
    /// The levitation band and settling time (levitation events).
    pub check: LevitationCheck,
    /// Real-time run (the histograms are filled).
    pub realtime: bool,
    /// Rows the queue from the recorder holds.
    pub capacity: usize,
    /// Facts for the recording's and the drop logs' header comments
    /// (`key=value; ...`: rig, rate, clearances).
    pub header: String,
}

/// What the live side channel did in a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlantLiveReport {
    /// Rows taken.
    pub rows: u64,
    /// Telemetry messages published.
    pub telemetry_published: u64,
    /// Telemetry messages that could not be sent.
    pub telemetry_dropped: u64,
    /// Events detected.
    pub events: u64,
    /// The recording and its rows.
    pub recording: Option<(PathBuf, u64)>,
    /// Drop logs saved.
    pub drop_logs: Vec<PathBuf>,
    /// Drop-log triggers ignored (a capture running, the file limit).
    pub drop_triggers_ignored: u64,
    /// Why the services could not be opened (the run went on without
    /// telemetry), if they could not.
    pub tap_error: Option<String>,
}

/// The live side channel could not do its work.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The recording or a drop log could not be written.
    #[error("{what}: {reason}")]
    File {
        /// What (names the file).
        what: String,
        /// Why.
        reason: String,
    },
    /// The live thread panicked.
    #[error("the live thread panicked")]
    Panicked,
}

/// Hysteresis of the contact and levitation events, s: a state must hold
/// this long before its change is an event (a bouncing rotor gives one
/// touchdown, not hundreds).
pub const EVENT_HOLD_S: f64 = 0.01;

/// The event detector: edges of the row's states, with hysteresis.
struct Detector {
    check: LevitationCheck,
    hold_ticks: u64,
    amps_off: bool,
    landing: bool,
    contact: bool,
    contact_change: u64,
    in_band: Option<bool>,
    band_change: u64,
}

impl Detector {
    fn new(check: LevitationCheck, rate_hz: f64) -> Self {
        Self {
            check,
            hold_ticks: (EVENT_HOLD_S * rate_hz).round().max(1.0) as u64,
            amps_off: false,
            landing: false,
            contact: false,
            contact_change: 0,
            in_band: None,
            band_change: 0,
        }
    }

    fn row(&mut self, r: &TraceRow, out: &mut Vec<Event>) {
        let k = r.tick as u64;
        let ev = |kind, text: &str| Event::new(EventSource::Plant, kind, k, r.time_s, text);
        if k == 0 {
            out.push(ev(EventKind::RunStart, "the run started"));
        }
        if let Some(f) = r.fault {
            out.push(ev(
                EventKind::Fault,
                &format!("fault {} injected", f.name()),
            ));
        }
        if r.landing && !self.landing {
            out.push(ev(
                EventKind::StopRequested,
                "stop requested: amplifiers off, landing",
            ));
        }
        self.landing = r.landing;
        if r.amplifiers_off != self.amps_off {
            if r.amplifiers_off && !r.landing {
                out.push(ev(
                    EventKind::WatchdogTrip,
                    "amplifiers off: no valid command (command watchdog)",
                ));
            } else if !r.amplifiers_off {
                out.push(ev(EventKind::AmplifiersOn, "amplifiers on again"));
            }
            self.amps_off = r.amplifiers_off;
        }
        let f = r.obs.tdb_normal_force_n;
        let contact = f.iter().any(|x| *x > 0.0);
        if contact {
            if !self.contact {
                let which: Vec<&str> = ["tdb1", "tdb2", "tdb_axial"]
                    .iter()
                    .zip(f)
                    .filter(|(_, x)| *x > 0.0)
                    .map(|(n, _)| *n)
                    .collect();
                out.push(ev(
                    EventKind::Touchdown,
                    &format!("touchdown: contact at {}", which.join(", ")),
                ));
                self.contact = true;
            }
            self.contact_change = k;
        } else if self.contact && k - self.contact_change >= self.hold_ticks {
            out.push(ev(EventKind::ContactEnd, "every touchdown bearing clear"));
            self.contact = false;
        }
        if r.time_s >= self.check.settle_s && !r.landing {
            let inside = r
                .obs
                .sensor_displacement_m
                .iter()
                .zip(self.check.band_m)
                .all(|(d, b)| d.abs() < b);
            match self.in_band {
                None => {
                    self.in_band = Some(inside);
                    self.band_change = k;
                    if inside {
                        out.push(ev(
                            EventKind::Levitated,
                            "levitated: every axis in its band",
                        ));
                    }
                }
                Some(was) if was != inside => {
                    if !inside {
                        out.push(ev(
                            EventKind::LostLevitation,
                            "lost levitation: an axis left its band",
                        ));
                        self.in_band = Some(false);
                        self.band_change = k;
                    } else if k - self.band_change >= self.hold_ticks {
                        out.push(ev(
                            EventKind::Levitated,
                            "levitated: every axis in its band",
                        ));
                        self.in_band = Some(true);
                    }
                }
                Some(_) => {
                    if !inside {
                        self.band_change = k;
                    }
                }
            }
        }
    }

    fn in_band(&self) -> bool {
        self.in_band == Some(true)
    }
}

fn drop_log_error(e: std::io::Error) -> LiveError {
    LiveError::File {
        what: "saving a drop log".into(),
        reason: e.to_string(),
    }
}

/// The running live side channel of the plant.
pub struct PlantLive {
    queue: Arc<ArrayQueue<TraceRow>>,
    done: Arc<AtomicBool>,
    final_counters: Arc<Mutex<Option<PlantFinal>>>,
    handle: JoinHandle<Result<PlantLiveReport, LiveError>>,
}

/// What the live thread owns (created inside it: iceoryx2's ports stay on
/// the thread that opened them).
struct Worker {
    cfg: PlantLiveConfig,
    counters: Arc<PlantLiveCounters>,
    telemetry: Option<TapPublisher<PlantTelemetry>>,
    events_out: Option<TapPublisher<Event>>,
    triggers: Option<TapReader<Trigger>>,
    recording: Option<TraceRecording>,
    drop_log: Option<DropLog>,
    detector: Detector,
    wakeup: Histogram,
    loop_latency: Histogram,
    last: PlantTelemetry,
    events: Vec<Event>,
    rep: PlantLiveReport,
}

impl Worker {
    fn open(cfg: PlantLiveConfig, counters: Arc<PlantLiveCounters>) -> Result<Self, LiveError> {
        let mut rep = PlantLiveReport::default();
        let (mut telemetry, mut events_out, mut triggers) = (None, None, None);
        if cfg.decimation > 0 {
            let opened = (|| -> Result<_, amb_tap::TapError> {
                Ok((
                    TapPublisher::<PlantTelemetry>::open("tap-plant", &cfg.instance)?,
                    TapPublisher::<Event>::open_on(
                        "events-plant",
                        &cfg.instance,
                        amb_tap::events::leaf(EventSource::Plant),
                    )?,
                    TapReader::<Trigger>::open("trigger-plant", &cfg.instance)?,
                ))
            })();
            match opened {
                Ok((t, e, g)) => {
                    telemetry = Some(t);
                    events_out = Some(e);
                    triggers = Some(g);
                }
                Err(e) => rep.tap_error = Some(e.to_string()),
            }
        }
        let recording = match &cfg.record {
            Some(p) => Some(
                TraceRecording::create(
                    p,
                    &format!(
                        "amb-hil plant recording, instance {}; {}",
                        cfg.instance, cfg.header
                    ),
                )
                .map_err(|e| LiveError::File {
                    what: format!("creating the recording {}", p.display()),
                    reason: e.to_string(),
                })?,
            ),
            None => None,
        };
        let drop_log = match &cfg.drop_log {
            Some(d) => Some(
                DropLog::new(d.clone(), cfg.rate_hz, &cfg.instance, &cfg.header).map_err(|e| {
                    LiveError::File {
                        what: "the drop log".into(),
                        reason: e.to_string(),
                    }
                })?,
            ),
            None => None,
        };
        Ok(Self {
            detector: Detector::new(cfg.check, cfg.rate_hz),
            last: PlantTelemetry {
                rate_hz: cfg.rate_hz,
                decimation: cfg.decimation,
                clearance_m: cfg.clearance_m,
                ..Default::default()
            },
            cfg,
            counters,
            telemetry,
            events_out,
            triggers,
            recording,
            drop_log,
            wakeup: Histogram::default(),
            loop_latency: Histogram::default(),
            events: Vec::with_capacity(16),
            rep,
        })
    }

    fn event(&mut self, e: Event) -> Result<(), LiveError> {
        self.rep.events += 1;
        if let Some(p) = &mut self.events_out {
            p.publish(e);
        }
        if let Some(r) = &mut self.recording {
            r.event(&e).map_err(|x| self.file_error(x))?;
        }
        if let Some(d) = &mut self.drop_log {
            d.event(&e);
        }
        Ok(())
    }

    /// A drop log saved to `p` (`why`: how it ended) is an event.
    fn saved(
        &mut self,
        saved: std::io::Result<PathBuf>,
        tick: u64,
        time_s: f64,
        why: &str,
    ) -> Result<(), LiveError> {
        let p = saved.map_err(drop_log_error)?;
        let text = format!("drop log saved ({why}): {}", p.display());
        self.event(Event::new(
            EventSource::Plant,
            EventKind::DropLogSaved,
            tick,
            time_s,
            &text,
        ))
    }

    fn file_error(&self, e: amb_mdf::MdfError) -> LiveError {
        LiveError::File {
            what: "writing the recording".into(),
            reason: e.to_string(),
        }
    }

    fn trigger(&mut self, tick: u64, time_s: f64, reason: &str) -> Result<(), LiveError> {
        let Some(d) = &mut self.drop_log else {
            return Ok(());
        };
        let (started, cut) = d.trigger(tick, time_s, reason).map_err(drop_log_error)?;
        if let Some(p) = cut {
            self.saved(Ok(p), tick, time_s, "cut by the next capture")?;
        }
        if started {
            let text = format!("drop log triggered by {reason}");
            self.event(Event::new(
                EventSource::Plant,
                EventKind::DropLogTriggered,
                tick,
                time_s,
                &text,
            ))?;
        }
        Ok(())
    }

    fn row(&mut self, r: &TraceRow) -> Result<(), LiveError> {
        self.rep.rows += 1;
        let mut evs = std::mem::take(&mut self.events);
        evs.clear();
        self.detector.row(r, &mut evs);
        for e in evs.drain(..) {
            let reason = match e.kind() {
                Some(EventKind::Touchdown) if self.on(|d| d.on_touchdown) => Some("a touchdown"),
                Some(EventKind::WatchdogTrip) if self.on(|d| d.on_watchdog) => {
                    Some("a watchdog trip")
                }
                Some(EventKind::Fault) if self.on(|d| d.on_fault) => Some("a fault"),
                _ => None,
            };
            self.event(e)?;
            if let Some(why) = reason {
                self.trigger(e.tick, e.time_s, why)?;
            }
        }
        self.events = evs;
        if let Some(why) = self.drop_log.as_mut().and_then(|d| d.threshold_crossed(r)) {
            self.trigger(r.tick as u64, r.time_s, &why)?;
        }
        if let Some(rec) = &mut self.recording {
            if let Err(e) = rec.row(r) {
                return Err(self.file_error(e));
            }
        }
        if let Some(d) = &mut self.drop_log {
            if let Some(saved) = d.row(r) {
                self.saved(
                    saved,
                    r.tick as u64,
                    r.time_s,
                    "its time after the trigger complete",
                )?;
            }
        }
        if self.cfg.realtime {
            self.wakeup.record_ns(r.wall_wakeup_latency_ns);
            if r.wall_loop_latency_ns > 0 {
                self.loop_latency.record_ns(r.wall_loop_latency_ns);
            }
        }
        self.fill(r);
        if self.cfg.decimation > 0 && (r.tick as u64).is_multiple_of(self.cfg.decimation) {
            self.publish(self.counters.snapshot(), 0);
        }
        Ok(())
    }

    fn on(&self, f: impl Fn(&DropLogConfig) -> bool) -> bool {
        self.drop_log.as_ref().is_some_and(|d| f(d.config()))
    }

    fn fill(&mut self, r: &TraceRow) {
        let t = &mut self.last;
        t.tick = r.tick as u64;
        t.time_s = r.time_s;
        t.disp_m = r.obs.sensor_displacement_m;
        t.coil_a = r.obs.coil_current_a;
        t.tdb_force_n = r.obs.tdb_normal_force_n;
        let mut flags = 0;
        if r.amplifiers_off {
            flags |= plant_flags::AMPLIFIERS_OFF;
        }
        if r.obs.tdb_normal_force_n.iter().any(|x| *x > 0.0) {
            flags |= plant_flags::CONTACT;
        }
        if self.detector.in_band() {
            flags |= plant_flags::IN_BAND;
        }
        if self.cfg.realtime {
            flags |= plant_flags::REALTIME;
        }
        t.flags = flags;
    }

    fn publish(&mut self, mut counters: PlantCounters, extra_flags: u32) {
        let Some(p) = &mut self.telemetry else {
            return;
        };
        counters.telemetry_dropped = p.failed();
        let mut m = self.last;
        m.counters = counters;
        m.wakeup = self.wakeup;
        m.loop_latency = self.loop_latency;
        m.flags |= extra_flags;
        p.publish(m);
    }

    fn poll_triggers(&mut self) -> Result<(), LiveError> {
        let mut asked = Vec::new();
        if let Some(t) = &mut self.triggers {
            while let Ok(Some(x)) = t.try_recv() {
                asked.push(x.who());
            }
        }
        for who in asked {
            let (tick, time_s) = (self.last.tick, self.last.time_s);
            let why = format!("a request from {who}");
            if self.drop_log.is_none() {
                self.event(Event::new(
                    EventSource::Plant,
                    EventKind::DropLogTriggered,
                    tick,
                    time_s,
                    &format!("{why} ignored: the run keeps no drop log (--drop-log DIR)"),
                ))?;
            } else {
                self.trigger(tick, time_s, &why)?;
            }
        }
        Ok(())
    }

    fn finish(mut self, fin: Option<PlantFinal>) -> Result<PlantLiveReport, LiveError> {
        let (tick, time_s) = (self.last.tick, self.last.time_s);
        let (final_counters, end_events) = match fin {
            Some(f) => (Some(f.counters), f.events),
            None => (None, Vec::new()),
        };
        for e in end_events {
            self.event(e)?;
        }
        if let Some(saved) = self.drop_log.as_mut().and_then(|d| d.finish()) {
            self.saved(saved, tick, time_s, "the run ended")?;
        }
        if let Some(d) = &self.drop_log {
            self.rep.drop_logs = d.saved().to_vec();
            self.rep.drop_triggers_ignored = d.ignored_triggers;
        }
        self.event(Event::new(
            EventSource::Plant,
            EventKind::RunEnd,
            tick,
            time_s,
            "the run ended",
        ))?;
        if let Some(rec) = self.recording.take() {
            let path = self.cfg.record.clone().unwrap_or_default();
            let rows = rec.finish().map_err(|e| LiveError::File {
                what: format!("completing the recording {}", path.display()),
                reason: e.to_string(),
            })?;
            self.rep.recording = Some((path, rows));
        }
        let counters = final_counters.unwrap_or_else(|| self.counters.snapshot());
        self.publish(counters, plant_flags::FINAL);
        if let Some(p) = &self.telemetry {
            self.rep.telemetry_published = p.published();
            self.rep.telemetry_dropped = p.failed();
        }
        // Readers poll every few ms: give them the final message before
        // the publisher (and its shared memory) goes.
        if self.telemetry.as_ref().is_some_and(|p| p.readers() > 0) {
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(self.rep)
    }
}

impl PlantLive {
    /// Starts the live thread; returns once its services and files are
    /// open (an error if a file cannot be created; services that cannot be
    /// opened are reported in [`PlantLiveReport::tap_error`] and the run
    /// goes on without telemetry).
    pub fn start(
        cfg: PlantLiveConfig,
        counters: Arc<PlantLiveCounters>,
    ) -> Result<Self, LiveError> {
        let queue = Arc::new(ArrayQueue::new(cfg.capacity.max(1024)));
        let done = Arc::new(AtomicBool::new(false));
        let final_counters = Arc::new(Mutex::new(None));
        let (q, d, f) = (queue.clone(), done.clone(), final_counters.clone());
        let (opened_tx, opened_rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("amb-live".into())
            .spawn(move || {
                let mut w = match Worker::open(cfg, counters) {
                    Ok(w) => {
                        let _ = opened_tx.send(Ok(()));
                        w
                    }
                    Err(e) => {
                        let text = e.to_string();
                        let _ = opened_tx.send(Err(e));
                        return Err(LiveError::File {
                            what: "opening".into(),
                            reason: text,
                        });
                    }
                };
                let mut next_poll = Instant::now();
                loop {
                    let finished = d.load(Ordering::Acquire);
                    let mut n = 0;
                    while let Some(r) = q.pop() {
                        w.row(&r)?;
                        n += 1;
                        if n % 256 == 0 && Instant::now() >= next_poll {
                            break;
                        }
                    }
                    if Instant::now() >= next_poll {
                        w.poll_triggers()?;
                        next_poll = Instant::now() + Duration::from_millis(10);
                    }
                    if finished && q.is_empty() {
                        break;
                    }
                    if n == 0 {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
                let fin = f.lock().unwrap_or_else(|e| e.into_inner()).take();
                w.finish(fin)
            })
            .map_err(|e| LiveError::File {
                what: "starting the live thread".into(),
                reason: e.to_string(),
            })?;
        match opened_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                queue,
                done,
                final_counters,
                handle,
            }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err(LiveError::Panicked),
        }
    }

    /// The queue the recorder hands rows to.
    pub fn queue(&self) -> Arc<ArrayQueue<TraceRow>> {
        self.queue.clone()
    }

    /// Takes what is left, records the end's events, saves a drop log in
    /// progress, completes the recording and publishes the final counters
    /// (`fin`: the run's own, from its report, [`PlantFinal::of`]; `None`:
    /// the last ones stored).
    pub fn finish(self, fin: Option<PlantFinal>) -> Result<PlantLiveReport, LiveError> {
        *self
            .final_counters
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = fin;
        self.done.store(true, Ordering::Release);
        self.handle.join().map_err(|_| LiveError::Panicked)?
    }
}
