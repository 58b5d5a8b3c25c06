//! The panel's two helper threads for a live run (iceoryx2's ports stay
//! on the thread that opened them): the reader takes the plant's and the
//! controller's telemetry and events into the [`Hub`]; the commander
//! sends tuning requests and drop-log triggers and refreshes the live
//! parameter set once a second.
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use amb_tap::telemetry::{TapPublisher, TapReader};
use amb_tap::trigger::Trigger;
use amb_tap::tune::{TuneClient, TuneRequest, TuneResponse, TuneStatus};
use amb_tap::{CtrlTelemetry, Event, EventSource, PlantTelemetry, TapError};

use crate::hub::Hub;

/// Locks the hub (a panicked holder leaves usable data).
pub fn lock(h: &Mutex<Hub>) -> std::sync::MutexGuard<'_, Hub> {
    h.lock().unwrap_or_else(|e| e.into_inner())
}

/// Starts the reader of `instance`; returns once its services are open.
pub fn start_reader(
    instance: &str,
    hub: Arc<Mutex<Hub>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> Result<std::thread::JoinHandle<()>, TapError> {
    let inst = instance.to_string();
    let (tx, rx) = std::sync::mpsc::channel();
    let h = std::thread::Builder::new()
        .name("amb-panel-reader".into())
        .spawn(move || {
            let opened = (|| {
                Ok::<_, TapError>((
                    TapReader::<PlantTelemetry>::open("panel-plant", &inst)?,
                    TapReader::<CtrlTelemetry>::open("panel-ctrl", &inst)?,
                    TapReader::<Event>::open_on(
                        "panel-events",
                        &inst,
                        amb_tap::events::leaf(EventSource::Plant),
                    )?,
                    TapReader::<Event>::open_on(
                        "panel-events",
                        &inst,
                        amb_tap::events::leaf(EventSource::Ctrl),
                    )?,
                ))
            })();
            let (mut p, mut c, mut e, mut ec) = match opened {
                Ok(x) => {
                    let _ = tx.send(Ok(()));
                    x
                }
                Err(err) => {
                    let _ = tx.send(Err(err));
                    return;
                }
            };
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let mut n = 0;
                {
                    let mut hub = lock(&hub);
                    while let Ok(Some(m)) = p.try_recv() {
                        hub.plant(m);
                        n += 1;
                    }
                    while let Ok(Some(m)) = c.try_recv() {
                        hub.ctrl = Some(m);
                        n += 1;
                    }
                    for r in [&mut e, &mut ec] {
                        while let Ok(Some(m)) = r.try_recv() {
                            hub.event(&m);
                            n += 1;
                        }
                    }
                    hub.lost = [p.lost, c.lost, e.lost + ec.lost];
                    hub.received = [p.received, c.received, e.received + ec.received];
                }
                if n == 0 {
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
        })
        .map_err(|e| TapError::Open {
            what: "the panel's reader thread".into(),
            reason: e.to_string(),
        })?;
    match rx.recv() {
        Ok(Ok(())) => Ok(h),
        Ok(Err(e)) => {
            let _ = h.join();
            Err(e)
        }
        Err(_) => Err(TapError::Open {
            what: "the panel's reader thread".into(),
            reason: "it ended before opening its services".into(),
        }),
    }
}

/// What a browser asks of the rig.
pub enum Job {
    /// Set parameters.
    Set(Vec<(String, f64)>),
    /// Save a drop log now (`who` asked).
    Trigger(String),
}

/// A job and where its answer goes.
pub type JobMsg = (
    Job,
    tokio::sync::oneshot::Sender<Result<TuneResponse, String>>,
);

/// How long a tuning request may take, s.
pub const TUNE_TIMEOUT_S: f64 = 5.0;

/// Starts the commander of `instance`.
pub fn start_commander(
    instance: &str,
    hub: Arc<Mutex<Hub>>,
    jobs: Receiver<JobMsg>,
) -> std::thread::JoinHandle<()> {
    let inst = instance.to_string();
    std::thread::Builder::new()
        .name("amb-panel-commander".into())
        .spawn(move || {
            let mut client = TuneClient::open(&inst).ok();
            let mut trigger = TapPublisher::<Trigger>::open("panel-trigger", &inst).ok();
            let mut next_refresh = Instant::now();
            loop {
                match jobs.recv_timeout(Duration::from_millis(100)) {
                    Ok((job, reply)) => {
                        let r = match job {
                            Job::Set(pairs) => match (&mut client, TuneRequest::set(&pairs)) {
                                (_, Err(e)) => Err(e),
                                (None, _) => Err("the panel has no tuning client".into()),
                                (Some(c), Ok(req)) => c
                                    .request(&req, Duration::from_secs_f64(TUNE_TIMEOUT_S))
                                    .map_err(|e| e.to_string()),
                            },
                            Job::Trigger(who) => match &mut trigger {
                                Some(t) => {
                                    t.publish(Trigger::by(&who));
                                    Ok(TuneResponse::new(
                                        TuneStatus::Ok,
                                        "drop-log trigger sent to the plant",
                                    ))
                                }
                                None => Err("the panel could not open the trigger service".into()),
                            },
                        };
                        let _ = reply.send(r);
                        next_refresh = Instant::now();
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => break,
                }
                if Instant::now() >= next_refresh {
                    next_refresh = Instant::now() + Duration::from_secs(1);
                    if let Some(c) = &mut client {
                        if c.server_present() {
                            if let Ok(r) =
                                c.request(&TuneRequest::default(), Duration::from_secs(2))
                            {
                                if r.status() == TuneStatus::Ok {
                                    let values = r.values();
                                    let mut hub = lock(&hub);
                                    if hub.params != values {
                                        hub.params = values;
                                        hub.params_changed = true;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        })
        .expect("spawn the panel's commander thread")
}
