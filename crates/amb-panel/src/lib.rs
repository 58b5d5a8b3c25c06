//! The instrument panel: `amb panel --instance NAME --listen ADDR` (a live
//! run) or `amb panel --file REC.mf4` (a recording), a tokio/axum web
//! server with one page, fed over a WebSocket.
//!
//! - `GET /`, `/panel.js`, `/panel.css`: the page; every asset is compiled
//!   into the binary, so it works with no network.
//! - `GET /ws`: the WebSocket (JSON messages, see `docs/panel.md`): every
//!   browser gets `hello`, then batches of plant rows with the counters and
//!   latency histograms, the controller's state, events and the live
//!   parameter set, 25 times a second; it sends `tune`, `trigger`, and in
//!   file mode `seek`, `play`, `pause`. Several browsers at once.
//! - `GET /metrics`: the Prometheus text exposition (counters, gauges,
//!   latency histograms), per process (`amb_plant_*`, `amb_ctrl_*`), and
//!   the panel's own (`amb_panel_*`).
//! - `GET /api/state`: the newest plant and controller state as JSON.
//!
//! The panel runs beside the rig, never in it: it reads the run's side
//! channel ([`amb_tap`]) from helper threads, and a panel that is slow,
//! stalls or dies costs the loops nothing (their publishers discard what a
//! full reader cannot take; the panel counts what it lost).
pub mod hub;
pub mod live;
pub mod playback;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use serde_json::{json, Value};
use tokio::sync::broadcast;

use crate::hub::Hub;
use crate::live::{lock, Job, JobMsg};
use crate::playback::Recording;

/// The page.
pub const INDEX_HTML: &str = include_str!("../assets/index.html");
/// The page's script.
pub const PANEL_JS: &str = include_str!("../assets/panel.js");
/// The page's style.
pub const PANEL_CSS: &str = include_str!("../assets/panel.css");

/// Batches per second sent to every browser.
pub const BATCHES_PER_S: u64 = 25;

/// What the panel shows.
#[derive(Clone, Debug)]
pub enum Source {
    /// A live run on this iceoryx2 instance.
    Live {
        /// The instance.
        instance: String,
    },
    /// A recording (MDF4).
    File {
        /// The file.
        path: PathBuf,
    },
}

/// Settings of the panel.
#[derive(Clone, Debug)]
pub struct PanelConfig {
    /// Where to listen (e.g. `127.0.0.1:8080`; port 0: any free port).
    pub listen: SocketAddr,
    /// What to show.
    pub source: Source,
}

/// The panel could not run.
#[derive(Debug, thiserror::Error)]
pub enum PanelError {
    /// The recording could not be read (bad input).
    #[error(transparent)]
    File(#[from] playback::PlaybackError),
    /// The address could not be bound (taken, not ours).
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The side channel's services could not be opened.
    #[error(transparent)]
    Tap(#[from] amb_tap::TapError),
    /// The server failed while running.
    #[error("the web server failed: {0}")]
    Serve(std::io::Error),
}

#[derive(Clone)]
struct AppState {
    hub: Arc<Mutex<Hub>>,
    tx: broadcast::Sender<Arc<String>>,
    jobs: Option<std::sync::mpsc::Sender<JobMsg>>,
    recording: Option<Arc<Recording>>,
    hello: Arc<Value>,
}

/// Runs the panel until SIGINT or SIGTERM; `on_listening` is called with
/// the bound address once it accepts connections (port 0 picks one).
pub fn serve(cfg: PanelConfig, on_listening: impl FnOnce(SocketAddr)) -> Result<(), PanelError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("amb-panel")
        .build()
        .map_err(PanelError::Serve)?;
    rt.block_on(run(cfg, on_listening))
}

async fn run(cfg: PanelConfig, on_listening: impl FnOnce(SocketAddr)) -> Result<(), PanelError> {
    let hub = Arc::new(Mutex::new(Hub::default()));
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, _) = broadcast::channel::<Arc<String>>(256);
    let mut threads = Vec::new();
    let (jobs, recording, hello) = match &cfg.source {
        Source::Live { instance } => {
            lock(&hub).instance = instance.clone();
            threads.push(live::start_reader(instance, hub.clone(), stop.clone())?);
            let (jtx, jrx) = std::sync::mpsc::channel();
            threads.push(live::start_commander(instance, hub.clone(), jrx));
            let hello = json!({"type": "hello", "source": "live", "instance": instance, "file": null, "duration_s": null});
            (Some(jtx), None, hello)
        }
        Source::File { path } => {
            let rec = Recording::load(path)?;
            lock(&hub).instance = path.display().to_string();
            let (t0, t1) = rec.span_s();
            let hello = json!({
                "type": "hello", "source": "file", "instance": path.file_name().map(|n| n.to_string_lossy().into_owned()),
                "file": path.display().to_string(), "duration_s": t1 - t0, "start_s": t0,
                "rate_hz": rec.rate_hz, "decimation": decimation(rec.rate_hz),
                "radial_clearance_m": finite(rec.clearance_m[0]), "axial_clearance_m": finite(rec.clearance_m[1]),
                "comment": rec.comment,
            });
            (None, Some(Arc::new(rec)), hello)
        }
    };
    let state = AppState {
        hub: hub.clone(),
        tx: tx.clone(),
        jobs,
        recording,
        hello: Arc::new(hello),
    };
    if matches!(cfg.source, Source::Live { .. }) {
        let (hub, tx) = (hub.clone(), tx.clone());
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_millis(1000 / BATCHES_PER_S));
            loop {
                tick.tick().await;
                let msgs = lock(&hub).batch();
                for m in msgs {
                    let _ = tx.send(Arc::new(m));
                }
            }
        });
    }
    let app = Router::new()
        .route(
            "/",
            get(|| async {
                (
                    [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
                    INDEX_HTML,
                )
            }),
        )
        .route(
            "/panel.js",
            get(|| async {
                (
                    [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
                    PANEL_JS,
                )
            }),
        )
        .route(
            "/panel.css",
            get(|| async {
                (
                    [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
                    PANEL_CSS,
                )
            }),
        )
        .route("/metrics", get(metrics))
        .route("/api/state", get(api_state))
        .route("/ws", get(ws))
        .with_state(state);
    let listener = tokio::net::TcpListener::bind(cfg.listen)
        .await
        .map_err(|source| PanelError::Bind {
            addr: cfg.listen,
            source,
        })?;
    let addr = listener.local_addr().map_err(PanelError::Serve)?;
    on_listening(addr);
    let served = axum::serve(listener, app)
        .with_graceful_shutdown(shutdown())
        .await
        .map_err(PanelError::Serve);
    stop.store(true, Ordering::Relaxed);
    served
}

fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// Rows a file's playback sends per row of the recording: about 1 kHz.
fn decimation(rate_hz: f64) -> usize {
    if rate_hz.is_finite() && rate_hz > 1000.0 {
        (rate_hz / 1000.0).round() as usize
    } else {
        1
    }
}

async fn shutdown() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).expect("install the SIGTERM handler");
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}

async fn metrics(State(s): State<AppState>) -> Response {
    let text = lock(&s.hub).metrics();
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
        .into_response()
}

async fn api_state(State(s): State<AppState>) -> Response {
    let hub = lock(&s.hub);
    let v = json!({
        "instance": hub.instance,
        "plant": hub.plant.as_ref().map(hub::row_json),
        "plant_counters": hub.plant.as_ref().map(|t| t.counters.named().iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>()),
        "ctrl": hub.ctrl.as_ref().map(hub::ctrl_json),
        "params": hub.params_json()["values"].clone(),
        "events": hub.events.iter().cloned().collect::<Vec<_>>(),
        "lost": hub.lost,
        "received": hub.received,
        "run_ended": hub.run_ended,
        "clients": hub.clients,
    });
    axum::Json(v).into_response()
}

async fn ws(State(s): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    upgrade.on_upgrade(move |socket| client(socket, s))
}

async fn send(socket: &mut WebSocket, text: String) -> bool {
    socket.send(Message::Text(text.into())).await.is_ok()
}

async fn client(mut socket: WebSocket, s: AppState) {
    lock(&s.hub).clients += 1;
    let _ = match &s.recording {
        Some(rec) => play(&mut socket, &s, rec.clone()).await,
        None => live_client(&mut socket, &s).await,
    };
    lock(&s.hub).clients -= 1;
}

async fn live_client(socket: &mut WebSocket, s: &AppState) -> Option<()> {
    let mut rx = s.tx.subscribe();
    let (hello, welcome) = {
        let hub = lock(&s.hub);
        let mut hello = (*s.hello).clone();
        if let Some(t) = &hub.plant {
            hello["rate_hz"] = json!(t.rate_hz);
            hello["decimation"] = json!(t.decimation);
            hello["radial_clearance_m"] = json!(t.clearance_m[0]);
            hello["axial_clearance_m"] = json!(t.clearance_m[1]);
        }
        hello["axes"] = json!(amb_signals::AXIS_NAMES);
        hello["signals"] = json!(signals());
        hello["tunables"] = hub.tunables_json();
        (hello, hub.welcome())
    };
    send_all(socket, std::iter::once(hello.to_string()).chain(welcome)).await?;
    loop {
        tokio::select! {
            m = rx.recv() => match m {
                Ok(m) => { if !send(socket, (*m).clone()).await { return None; } }
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(_) => return None,
            },
            m = socket.recv() => {
                let text = match m {
                    Some(Ok(Message::Text(t))) => t.to_string(),
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                    Some(Ok(_)) => continue,
                };
                let reply = command(s, &text).await;
                if !send(socket, reply.to_string()).await { return None; }
            }
        }
    }
}

async fn send_all(socket: &mut WebSocket, msgs: impl Iterator<Item = String>) -> Option<()> {
    for m in msgs {
        if !send(socket, m).await {
            return None;
        }
    }
    Some(())
}

/// The names of the signals a spectrum can be taken of.
fn signals() -> Vec<String> {
    let mut v: Vec<String> = amb_signals::AXIS_NAMES
        .iter()
        .map(|a| format!("disp_{a}_m"))
        .collect();
    for a in amb_signals::AXIS_NAMES {
        v.push(format!("coil_{a}_pos_a"));
        v.push(format!("coil_{a}_neg_a"));
    }
    v
}

/// A browser's request in live mode.
async fn command(s: &AppState, text: &str) -> Value {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => return json!({"type": "error", "message": format!("not JSON: {e}")}),
    };
    let Some(jobs) = &s.jobs else {
        return json!({"type": "error", "message": "a recording cannot be tuned"});
    };
    let (job, kind) = match v["type"].as_str() {
        Some("tune") => {
            let Some(set) = v["set"].as_object() else {
                return json!({"type": "tune_result", "ok": false, "message": "tune needs \"set\": {KEY: VALUE}", "tick": null});
            };
            let mut pairs = Vec::new();
            for (k, x) in set {
                match x
                    .as_f64()
                    .or_else(|| x.as_str().and_then(|t| t.trim().parse().ok()))
                {
                    Some(x) => pairs.push((k.clone(), x)),
                    None => {
                        return json!({"type": "tune_result", "ok": false, "message": format!("{k}: {x} is not a number; nothing changed"), "tick": null})
                    }
                }
            }
            (Job::Set(pairs), "tune_result")
        }
        Some("trigger") => (Job::Trigger("the panel".into()), "trigger_result"),
        other => return json!({"type": "error", "message": format!("unknown request {other:?}")}),
    };
    let (rtx, rrx) = tokio::sync::oneshot::channel();
    if jobs.send((job, rtx)).is_err() {
        return json!({"type": kind, "ok": false, "message": "the panel's commander is gone", "tick": null});
    }
    match rrx.await {
        Ok(Ok(r)) => {
            let ok = r.status() == amb_tap::tune::TuneStatus::Ok;
            json!({"type": kind, "ok": ok, "message": r.message(), "tick": if ok && kind == "tune_result" { json!(r.applied_tick) } else { Value::Null }})
        }
        Ok(Err(e)) => json!({"type": kind, "ok": false, "message": e, "tick": null}),
        Err(_) => json!({"type": kind, "ok": false, "message": "no answer", "tick": null}),
    }
}

/// Plays `rec` to one browser: seek, play and pause from its slider.
async fn play(socket: &mut WebSocket, s: &AppState, rec: Arc<Recording>) -> Option<()> {
    let mut hello = (*s.hello).clone();
    hello["axes"] = json!(amb_signals::AXIS_NAMES);
    hello["signals"] = json!(signals());
    hello["tunables"] = json!([]);
    send(socket, hello.to_string()).await.then_some(())?;
    let (t0, t1) = rec.span_s();
    let step = decimation(rec.rate_hz);
    let mut pos = 0usize;
    let mut playing = false;
    let mut sent_events = 0usize;
    let mut tick = tokio::time::interval(Duration::from_millis(1000 / BATCHES_PER_S));
    let per_batch = ((rec.rate_hz.max(1.0) / BATCHES_PER_S as f64).round() as usize).max(1);
    // The start: the first 0.5 s.
    let mut target = rec.index_at(t0 + 0.5);
    loop {
        if target != pos {
            let from = if target > pos && target - pos <= 4 * per_batch {
                pos
            } else {
                // A jump: the 0.5 s before the new position.
                rec.index_at(
                    rec.time_s
                        .get(target.min(rec.time_s.len().saturating_sub(1)))
                        .copied()
                        .unwrap_or(t0)
                        - 0.5,
                )
            };
            if target < pos || from != pos {
                sent_events = 0;
            }
            send(socket, rec.rows_json(from, target, step).to_string())
                .await
                .then_some(())?;
            let now_s = rec
                .time_s
                .get(target.saturating_sub(1))
                .copied()
                .unwrap_or(t0);
            while sent_events < rec.events.len()
                && rec.events[sent_events]["time_s"].as_f64().unwrap_or(0.0) <= now_s
            {
                send(socket, rec.events[sent_events].to_string())
                    .await
                    .then_some(())?;
                sent_events += 1;
            }
            pos = target;
            let m = json!({"type": "position", "time_s": now_s - t0, "duration_s": t1 - t0, "playing": playing});
            send(socket, m.to_string()).await.then_some(())?;
        }
        tokio::select! {
            _ = tick.tick() => {
                if playing {
                    target = (pos + per_batch).min(rec.time_s.len());
                    if target == rec.time_s.len() { playing = false; }
                }
            }
            m = socket.recv() => {
                let text = match m {
                    Some(Ok(Message::Text(t))) => t.to_string(),
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                    Some(Ok(_)) => continue,
                };
                let v: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
                match v["type"].as_str() {
                    Some("seek") => {
                        let t = v["time_s"].as_f64().unwrap_or(0.0).clamp(0.0, t1 - t0);
                        target = rec.index_at(t0 + t).max(1);
                        pos = usize::MAX; // force a jump
                    }
                    Some("play") => { playing = true; }
                    Some("pause") => { playing = false; let m = json!({"type": "position", "time_s": rec.time_s.get(pos.saturating_sub(1)).copied().unwrap_or(t0) - t0, "duration_s": t1 - t0, "playing": false}); send(socket, m.to_string()).await.then_some(())?; }
                    _ => { send(socket, json!({"type": "error", "message": "a recording can be played, paused and sought, not tuned"}).to_string()).await.then_some(())?; }
                }
            }
        }
    }
}
