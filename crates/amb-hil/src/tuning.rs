//! The controller's live side channel ([`amb_tap`]): online tuning and
//! controller telemetry.
//!
//! The loop ([`crate::ctrl_loop`]) takes a new parameter set from a
//! preallocated queue at a sample boundary and applies it bumplessly
//! ([`amb_control::ControllerOf::retune`]), and every Nth sample leaves a
//! snapshot in another; both are lock-free and never waited on. A helper
//! thread ([`CtrlLive`]) serves `amb/<instance>/tune`: it checks a request
//! against the same ranges as the controller file
//! ([`amb_config::controller::check_tuned`]), hands the new set to the
//! loop, waits for the tick it applied at, answers, and publishes one
//! `param_change` event per changed key with that tick and the old and new
//! values. It also publishes the snapshots as [`CtrlTelemetry`].
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;

use amb_control::tunable::{self, Param};
use amb_control::{Controller, ControllerParams};
use amb_plant::RigParams;
use amb_signals::AXES;
use amb_tap::telemetry::TapPublisher;
use amb_tap::tune::{TuneOp, TuneRequest, TuneResponse, TuneServer, TuneStatus, TuneValue};
use amb_tap::{CtrlCounters, CtrlTelemetry, Event, EventSource};

pub use crate::ctrl_view::{key_of, state_code};
use crate::xcp::{Calibrator, XcpRecord, XcpSlave};

/// How long the tuning server waits for the loop to apply a set, s.
pub const APPLY_TIMEOUT_S: f64 = 2.0;

/// What the loop and the helper thread share: lock-free queues, no lock.
#[derive(Debug)]
pub struct CtrlLiveShared {
    params_in: ArrayQueue<(u64, ControllerParams)>,
    applied: ArrayQueue<(u64, u64)>,
    snapshots: ArrayQueue<CtrlTelemetry>,
    /// A snapshot every this many samples answered; 0: none.
    pub decimation: u64,
    snapshots_dropped: AtomicU64,
    retunes: AtomicU64,
    /// With an XCP slave: a record of every sample answered.
    xcp: Option<ArrayQueue<XcpRecord>>,
    xcp_dropped: AtomicU64,
}

/// XCP records the queue holds: 1.6 s at 10 kHz (7 MB).
pub const XCP_QUEUE: usize = 16384;

impl CtrlLiveShared {
    /// Queues for a loop taking a snapshot every `decimation` samples.
    pub fn new(decimation: u64) -> Arc<Self> {
        Self::with_xcp(decimation, false)
    }

    /// Queues for a loop taking a snapshot every `decimation` samples and,
    /// with `xcp`, an [`XcpRecord`] of every sample.
    pub fn with_xcp(decimation: u64, xcp: bool) -> Arc<Self> {
        Arc::new(Self {
            params_in: ArrayQueue::new(2),
            applied: ArrayQueue::new(8),
            snapshots: ArrayQueue::new(4096),
            decimation,
            snapshots_dropped: AtomicU64::new(0),
            retunes: AtomicU64::new(0),
            xcp: xcp.then(|| ArrayQueue::new(XCP_QUEUE)),
            xcp_dropped: AtomicU64::new(0),
        })
    }

    /// The loop's part for XCP after a sample was answered: its record
    /// into the queue (a full queue loses it, counted). No allocation, no
    /// lock, no wait; nothing without an XCP slave.
    #[inline]
    pub fn xcp_record(
        &self,
        ctrl: &Controller,
        tick: u32,
        counts: &[i16; AXES],
        rx_ns: u64,
        compute_ns: u64,
        counters: CtrlCounters,
    ) {
        if let Some(q) = &self.xcp {
            let counters = self.with_retunes(counters);
            let r = XcpRecord::of(ctrl, tick, counts, rx_ns, compute_ns, counters);
            if q.push(r).is_err() {
                self.xcp_dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// `counters` with the parameter sets applied so far (the loop's
    /// report does not count them; this does).
    #[inline]
    fn with_retunes(&self, counters: CtrlCounters) -> CtrlCounters {
        CtrlCounters {
            retunes: self.retunes.load(Ordering::Relaxed),
            ..counters
        }
    }

    /// Whether the loop leaves XCP records.
    pub fn has_xcp(&self) -> bool {
        self.xcp.is_some()
    }

    /// The loop's part at a sample boundary, before the step: applies a
    /// waiting parameter set, says at which tick (or that it was refused).
    /// No allocation, no lock, no wait.
    #[inline]
    pub fn take_params(&self, ctrl: &mut Controller, tick: u32) {
        if let Some((id, p)) = self.params_in.pop() {
            let at = match ctrl.retune(&p) {
                Ok(()) => {
                    self.retunes.fetch_add(1, Ordering::Relaxed);
                    tick as u64
                }
                Err(_) => u64::MAX,
            };
            let _ = self.applied.push((id, at));
        }
    }

    /// The loop's part after a sample was answered: every `decimation`
    /// samples a snapshot into the queue (a full queue loses it, counted).
    #[inline]
    pub fn snapshot(&self, ctrl: &Controller, counters: CtrlCounters, tick: u32) {
        let s = snapshot_of(ctrl, self.with_retunes(counters), tick);
        if self.snapshots.push(s).is_err() {
            self.snapshots_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Whether a snapshot is due after `samples` answered.
    #[inline]
    pub fn due(&self, samples: u64) -> bool {
        self.decimation > 0 && samples.is_multiple_of(self.decimation)
    }

    /// Parameter sets applied so far.
    pub fn retunes(&self) -> u64 {
        self.retunes.load(Ordering::Relaxed)
    }
}

fn snapshot_of(ctrl: &Controller, counters: CtrlCounters, tick: u32) -> CtrlTelemetry {
    let mut integral_a = [0.0; AXES];
    for (k, x) in integral_a.iter_mut().enumerate() {
        *x = ctrl.axis(k).integral_a();
    }
    CtrlTelemetry {
        tick: tick as u64,
        state: state_code(ctrl),
        setpoint_m: ctrl.setpoint_m(),
        control_a: ctrl.control_current_a(),
        integral_a,
        bias_a: ctrl.bias_current_a(),
        counters,
        ..Default::default()
    }
}

/// Settings of the controller's live side channel.
#[derive(Clone, Debug)]
pub struct CtrlLiveConfig {
    /// The instance the services live under.
    pub instance: String,
    /// The rig (the tuned set is checked against it, as a file is).
    pub rig: RigParams,
    /// The rig's name, for the saved controller file.
    pub rig_name: String,
    /// The parameter set the controller starts with.
    pub params: ControllerParams,
    /// The exchange period, s (a tick's plant time in events).
    pub period_s: f64,
}

/// What the controller's live side channel did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CtrlLiveReport {
    /// Telemetry messages published.
    pub telemetry_published: u64,
    /// Snapshots lost to a full queue.
    pub snapshots_dropped: u64,
    /// Tuning requests answered.
    pub requests: u64,
    /// Parameter sets applied.
    pub retunes: u64,
    /// Requests refused (nothing changed).
    pub refused: u64,
    /// Why the services could not be opened (the run went on without
    /// them), if they could not.
    pub tap_error: Option<String>,
    /// The XCP slave's report, if one ran.
    pub xcp: Option<crate::xcp::XcpReport>,
    /// Why the XCP slave stopped serving (a socket error), if it did.
    pub xcp_error: Option<String>,
}

/// The controller's live helper thread.
pub struct CtrlLive {
    shared: Arc<CtrlLiveShared>,
    done: Arc<AtomicBool>,
    final_counters: Arc<std::sync::Mutex<Option<CtrlCounters>>>,
    handle: JoinHandle<CtrlLiveReport>,
}

pub(crate) struct Server {
    cfg: CtrlLiveConfig,
    live: ControllerParams,
    next_id: u64,
    shared: Arc<CtrlLiveShared>,
    events: TapPublisher<Event>,
    rep: CtrlLiveReport,
}

/// Every tunable key of `p` with its value, unit and range, in the
/// table's order.
pub fn values_of(p: &ControllerParams) -> Vec<TuneValue> {
    let mut v = Vec::new();
    tunable::for_each(p, |param| {
        if let Some(x) = param.get(p) {
            let (min, max) = param.static_range(p).unwrap_or((f64::NAN, f64::NAN));
            v.push(TuneValue {
                key: key_of(&param),
                value: x,
                unit: param.unit().into(),
                min,
                max,
            });
        }
    });
    v
}

impl Server {
    fn answer(&mut self, req: &TuneRequest) -> TuneResponse {
        self.rep.requests += 1;
        let r = if req.op == TuneOp::Get as u32 {
            self.get()
        } else if req.op == TuneOp::Set as u32 {
            self.set(req)
        } else {
            TuneResponse::new(TuneStatus::Refused, &format!("unknown request {}", req.op))
        };
        if r.status() == TuneStatus::Refused {
            self.rep.refused += 1;
        }
        r
    }

    fn get(&self) -> TuneResponse {
        let mut r = TuneResponse::new(TuneStatus::Ok, "the live parameter set");
        if let Err(e) = r.set_values(&values_of(&self.live)) {
            return TuneResponse::new(TuneStatus::Failed, &e);
        }
        match amb_config::controller::to_toml(&self.live, &self.cfg.rig_name) {
            Ok(text) => {
                if let Err(e) = r.set_text(&text) {
                    return TuneResponse::new(TuneStatus::Failed, &e);
                }
            }
            Err(e) => r.set_message(&format!("the live set as a file: {e}")),
        }
        r
    }

    fn set(&mut self, req: &TuneRequest) -> TuneResponse {
        let mut changes = Vec::new();
        for (key, value) in req.pairs() {
            match Param::parse(&key) {
                Ok(p) => changes.push((p, value)),
                Err(e) => return TuneResponse::new(TuneStatus::Refused, &format!("{key}: {e}")),
            }
        }
        match self.apply(&changes, "amb tune") {
            Ok((t, applied)) => {
                let time_s = t as f64 * self.cfg.period_s;
                let mut r = TuneResponse::new(
                    TuneStatus::Ok,
                    &format!("applied at tick {t} (plant time {time_s:.4} s)"),
                );
                r.applied_tick = t;
                let _ = r.set_values(&applied);
                r
            }
            Err(Refusal::Refused(m)) => TuneResponse::new(TuneStatus::Refused, &m),
            Err(Refusal::Failed(m)) => TuneResponse::new(TuneStatus::Failed, &m),
        }
    }

    /// Checks `changes` against the file's ranges and rules (`origin`
    /// names the requester in the error), hands the set to the loop, waits
    /// for the tick it applied at and publishes one `param_change` event
    /// per key. All or nothing: a refusal changes nothing.
    pub(crate) fn apply(
        &mut self,
        changes: &[(Param, f64)],
        origin: &str,
    ) -> Result<(u64, Vec<TuneValue>), Refusal> {
        let mut cand = self.live;
        let mut changed = Vec::new();
        for &(param, value) in changes {
            let old = param.get(&cand);
            if let Err(e) = param.set(&mut cand, value) {
                return Err(Refusal::Refused(format!("{}: {e}", key_of(&param))));
            }
            changed.push((param, old.unwrap_or(f64::NAN), value));
        }
        let checked =
            amb_config::controller::check_tuned(&cand, &self.cfg.rig, &self.cfg.rig_name, origin)
                .map_err(|e| Refusal::Refused(format!("{e}; nothing changed")))?;
        let id = self.next_id;
        self.next_id += 1;
        if self.shared.params_in.push((id, checked)).is_err() {
            return Err(Refusal::Failed(
                "the loop has not taken the previous set yet; nothing changed".into(),
            ));
        }
        let start = Instant::now();
        let tick = loop {
            if let Some((got, tick)) = self.shared.applied.pop() {
                if got == id {
                    break Some(tick);
                }
                continue;
            }
            if start.elapsed().as_secs_f64() > APPLY_TIMEOUT_S {
                break None;
            }
            std::thread::sleep(Duration::from_micros(100));
        };
        match tick {
            Some(t) if t != u64::MAX => {
                self.live = checked;
                let time_s = t as f64 * self.cfg.period_s;
                let mut applied = Vec::new();
                for (param, old, new) in &changed {
                    let key = key_of(param);
                    self.events.publish(Event::param_change(
                        EventSource::Ctrl,
                        t,
                        time_s,
                        &key,
                        *old,
                        *new,
                    ));
                    applied.push(TuneValue {
                        key,
                        value: *new,
                        unit: param.unit().into(),
                        min: f64::NAN,
                        max: f64::NAN,
                    });
                }
                Ok((t, applied))
            }
            Some(_) => Err(Refusal::Refused(
                "the controller refused the set (a non-tunable value differs); nothing changed"
                    .into(),
            )),
            None => {
                // Take it back if the loop never took it.
                let _ = self.shared.params_in.pop();
                Err(Refusal::Failed(format!(
                    "the loop did not apply the set within {APPLY_TIMEOUT_S} s (is it running?); nothing changed"
                )))
            }
        }
    }
}

impl Calibrator for Server {
    fn live(&self) -> &ControllerParams {
        &self.live
    }

    fn reference(&self) -> &ControllerParams {
        &self.cfg.params
    }

    fn apply(&mut self, changes: &[(Param, f64)]) -> Result<(), amb_xcp::ErrCode> {
        match Server::apply(self, changes, "XCP") {
            Ok(_) => Ok(()),
            Err(Refusal::Refused(_)) => Err(amb_xcp::ErrCode::OutOfRange),
            Err(Refusal::Failed(_)) => Err(amb_xcp::ErrCode::Generic),
        }
    }
}

/// Why a parameter change did not happen (nothing changed either way).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Refusal {
    /// The values break the file's ranges or rules.
    Refused(String),
    /// The loop did not take the set.
    Failed(String),
}

impl CtrlLive {
    /// Starts the helper thread (its services are opened inside it; one
    /// that cannot be opened is reported in [`CtrlLiveReport::tap_error`],
    /// the loop runs on without it).
    /// With `xcp`, it also serves that XCP slave (the queues need
    /// [`CtrlLiveShared::with_xcp`]).
    pub fn start(cfg: CtrlLiveConfig, shared: Arc<CtrlLiveShared>, xcp: Option<XcpSlave>) -> Self {
        let done = Arc::new(AtomicBool::new(false));
        let final_counters = Arc::new(std::sync::Mutex::new(None));
        let (sh, d, f) = (shared.clone(), done.clone(), final_counters.clone());
        let handle = std::thread::Builder::new()
            .name("amb-ctrl-live".into())
            .spawn(move || run_thread(cfg, sh, d, f, xcp))
            .expect("spawn the controller's live thread");
        Self {
            shared,
            done,
            final_counters,
            handle,
        }
    }

    /// The queues the loop uses.
    pub fn shared(&self) -> Arc<CtrlLiveShared> {
        self.shared.clone()
    }

    /// Publishes the final counters (the run's own), stops the thread.
    pub fn finish(self, final_counters: CtrlCounters) -> CtrlLiveReport {
        *self
            .final_counters
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = Some(final_counters);
        self.done.store(true, Ordering::Release);
        self.handle.join().unwrap_or_default()
    }
}

fn run_thread(
    cfg: CtrlLiveConfig,
    shared: Arc<CtrlLiveShared>,
    done: Arc<AtomicBool>,
    final_counters: Arc<std::sync::Mutex<Option<CtrlCounters>>>,
    mut xcp: Option<XcpSlave>,
) -> CtrlLiveReport {
    let opened = (|| -> Result<_, amb_tap::TapError> {
        Ok((
            TuneServer::open(&cfg.instance)?,
            TapPublisher::<CtrlTelemetry>::open("tap-ctrl", &cfg.instance)?,
            TapPublisher::<Event>::open_on(
                "events-ctrl",
                &cfg.instance,
                amb_tap::events::leaf(EventSource::Ctrl),
            )?,
        ))
    })();
    let (mut tune, mut telemetry, events) = match opened {
        Ok(x) => x,
        Err(e) => {
            // Said at once (this is the helper thread, not the loop): the
            // summary's `tap_error` comes only at the end of the run.
            eprintln!(
                "amb-ctrl: the live side channel cannot open ({e}): no telemetry, no amb tune{}",
                if shared.xcp.is_some() { ", no XCP" } else { "" }
            );
            // Keep the loop's queues drained so nothing piles up.
            while !done.load(Ordering::Acquire) {
                while shared.snapshots.pop().is_some() {}
                if let Some(q) = &shared.xcp {
                    while q.pop().is_some() {}
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            return CtrlLiveReport {
                tap_error: Some(e.to_string()),
                ..Default::default()
            };
        }
    };
    let mut server = Server {
        live: cfg.params,
        cfg,
        next_id: 0,
        shared: shared.clone(),
        events,
        rep: CtrlLiveReport::default(),
    };
    let mut last = CtrlTelemetry::default();
    loop {
        let finished = done.load(Ordering::Acquire);
        while let Some(mut s) = shared.snapshots.pop() {
            s.counters.telemetry_dropped = shared.snapshots_dropped.load(Ordering::Relaxed);
            last = s;
            telemetry.publish(s);
        }
        if finished {
            break;
        }
        if let Err(e) = tune.poll(|req| server.answer(req)) {
            server.rep.tap_error = Some(e.to_string());
        }
        if let Some(q) = shared.xcp.as_ref() {
            let dropped = shared.xcp_dropped.load(Ordering::Relaxed);
            match xcp.as_mut() {
                Some(x) => {
                    if let Err(e) = x.service(q, dropped, &mut server) {
                        server.rep.xcp_error = Some(e.to_string());
                        server.rep.xcp = Some(x.report(dropped));
                        xcp = None;
                    }
                }
                // The slave stopped on a socket error: keep the loop's
                // queue drained so its records are not counted as lost.
                None => while q.pop().is_some() {},
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    if let Some(c) = *final_counters.lock().unwrap_or_else(|e| e.into_inner()) {
        last.counters = CtrlCounters {
            telemetry_dropped: shared.snapshots_dropped.load(Ordering::Relaxed),
            ..c
        };
        last.final_flag = 1;
        telemetry.publish(last);
        if telemetry.readers() > 0 {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    let mut rep = server.rep;
    if let Some(x) = &xcp {
        rep.xcp = Some(x.report(shared.xcp_dropped.load(Ordering::Relaxed)));
    }
    rep.telemetry_published = telemetry.published();
    rep.snapshots_dropped = shared.snapshots_dropped.load(Ordering::Relaxed);
    rep.retunes = shared.retunes();
    rep
}
