//! The run's live side channel as the processes set it up: the plant's
//! telemetry, events, recording and drop log ([`amb_hil::live`]), the
//! controller's telemetry and tuning server ([`amb_hil::tuning`]), and the
//! `amb tune` client.
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use serde_json::{json, Value};

use amb_hil::droplog::DropLogConfig;
use amb_hil::live::{PlantLive, PlantLiveConfig, PlantLiveCounters, PlantLiveReport};
use amb_hil::tuning::{CtrlLive, CtrlLiveConfig, CtrlLiveReport, CtrlLiveShared};
use amb_hil::Mode;
use amb_plant::RigParams;
use amb_tap::tune::{TuneClient, TuneRequest, TuneStatus};

use crate::args::{CommonArgs, PlantArgs};
use crate::{refuse, setup, LaunchError, Result};

/// The largest `--telemetry-every`.
pub const MAX_TELEMETRY_EVERY: u64 = 1_000_000;

/// Checks the live options of a plant run.
pub fn check(a: &PlantArgs) -> Result<()> {
    check_common(&a.common)?;
    for (flag, v) in [
        ("--drop-pre-s", a.drop_pre_s),
        ("--drop-post-s", a.drop_post_s),
    ] {
        if !(0.0..=60.0).contains(&v) {
            refuse!("{flag} {v} is out of range (allowed 0 ..= 60 s)");
        }
    }
    if let Some(t) = a.drop_threshold_um {
        if !(t > 0.0 && t.is_finite()) {
            refuse!("--drop-threshold-um {t} is out of range (allowed > 0 um, finite)");
        }
    }
    if a.drop_log.is_none() && a.drop_threshold_um.is_some() {
        refuse!("--drop-threshold-um needs --drop-log DIR (where the drop logs go)");
    }
    if let Some(r) = &a.record {
        if r.extension().is_none_or(|e| e != "mf4") {
            refuse!(
                "--record {}: a recording is an MDF4 file and its name ends in .mf4",
                r.display()
            );
        }
    }
    Ok(())
}

/// Checks the live options every process has.
pub fn check_common(c: &CommonArgs) -> Result<()> {
    if c.telemetry_every > MAX_TELEMETRY_EVERY {
        refuse!(
            "--telemetry-every {} is out of range (allowed 0 ..= {MAX_TELEMETRY_EVERY} ticks; 0: none)",
            c.telemetry_every
        );
    }
    Ok(())
}

/// The plant's live options as command-line arguments (for the plant
/// child of `amb hil`).
pub fn plant_args(a: &PlantArgs) -> Vec<String> {
    let mut v = vec![
        "--drop-pre-s".to_string(),
        a.drop_pre_s.to_string(),
        "--drop-post-s".into(),
        a.drop_post_s.to_string(),
    ];
    if let Some(r) = &a.record {
        v.extend(["--record".into(), r.display().to_string()]);
    }
    if let Some(d) = &a.drop_log {
        v.extend(["--drop-log".into(), d.display().to_string()]);
    }
    if let Some(t) = a.drop_threshold_um {
        v.extend(["--drop-threshold-um".into(), t.to_string()]);
    }
    v
}

/// The header comment's machine-readable part: what the panel's playback
/// needs to draw a recording.
pub fn header_facts(rig: &RigParams) -> String {
    format!(
        "rig={}; rate_hz={}; radial_clearance_m={:e}; axial_clearance_m={:e}",
        rig.name,
        rig.exchange_rate_hz,
        rig.touchdown.radial_clearance_m,
        rig.touchdown.axial_clearance_m
    )
}

/// Starts the plant's live side channel, if the run asks for any of it;
/// the counters go into `cfg.live`.
pub fn start_plant(
    a: &PlantArgs,
    rig: &RigParams,
    mode: Mode,
    instance: &str,
    capacity: usize,
    cfg: &mut amb_hil::plant_loop::PlantLoopConfig,
) -> Result<Option<PlantLive>> {
    check(a)?;
    if a.common.telemetry_every == 0 && a.record.is_none() && a.drop_log.is_none() {
        return Ok(None);
    }
    let counters = Arc::new(PlantLiveCounters::default());
    cfg.live = Some(counters.clone());
    let live = PlantLiveConfig {
        instance: instance.into(),
        decimation: a.common.telemetry_every,
        record: a.record.clone(),
        drop_log: a.drop_log.as_ref().map(|d| DropLogConfig {
            dir: d.clone(),
            pre_s: a.drop_pre_s,
            post_s: a.drop_post_s,
            threshold_m: a.drop_threshold_um.map(|t| t * 1e-6),
            ..Default::default()
        }),
        rate_hz: rig.exchange_rate_hz,
        clearance_m: [
            rig.touchdown.radial_clearance_m,
            rig.touchdown.axial_clearance_m,
        ],
        check: setup::levitation_check(rig),
        realtime: mode == Mode::Realtime,
        capacity,
        header: header_facts(rig),
    };
    PlantLive::start(live, counters)
        .map(Some)
        .map_err(|e| LaunchError::Refused(e.to_string()))
}

/// Ends the plant's live side channel with the run's report (`None`: the
/// run failed; the last counters stored are published).
pub fn finish_plant(
    live: Option<PlantLive>,
    rep: Option<&amb_hil::plant_loop::PlantLoopReport>,
) -> Result<Option<PlantLiveReport>> {
    live.map(|l| l.finish(rep.map(amb_hil::live::PlantFinal::of)))
        .transpose()
        .map_err(|e| {
            LaunchError::io(
                "the live side channel",
                std::io::Error::other(e.to_string()),
            )
        })
}

/// Ends the controller's live side channel with the run's report (`None`:
/// the run failed).
pub fn finish_ctrl(
    live: Option<CtrlLive>,
    rep: Option<&amb_hil::ctrl_loop::CtrlLoopReport>,
) -> Option<CtrlLiveReport> {
    live.map(|l| {
        let retunes = l.shared().retunes();
        let fin = rep
            .map(|r| r.counters(r.link.rejected(), retunes))
            .unwrap_or_default();
        l.finish(fin)
    })
}

/// The plant summary's `live` part.
pub fn plant_json(r: &PlantLiveReport) -> Value {
    json!({
        "rows": r.rows,
        "telemetry_published": r.telemetry_published,
        "telemetry_dropped": r.telemetry_dropped,
        "events": r.events,
        "recording": r.recording.as_ref().map(|(p, n)| json!({"file": p.display().to_string(), "rows": n})),
        "drop_logs": r.drop_logs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "drop_triggers_ignored": r.drop_triggers_ignored,
        "tap_error": r.tap_error,
    })
}

/// Starts the controller's live side channel (tuning and telemetry), if
/// telemetry is on; the queues go into `cfg.live`.
pub fn start_ctrl(
    args: &CommonArgs,
    rig: &RigParams,
    ctrl: &amb_control::Controller,
    instance: &str,
    cfg: &mut amb_hil::ctrl_loop::CtrlLoopConfig,
) -> Result<Option<CtrlLive>> {
    check_common(args)?;
    if args.telemetry_every == 0 && args.xcp.is_none() {
        return Ok(None);
    }
    let xcp = match &args.xcp {
        None => None,
        Some(e) => {
            let (transport, frames) = xcp_transport(args, e)?;
            let desc =
                amb_hil::xcp::description(ctrl.params(), &rig.name, rig.period_s(), transport);
            let x = match e {
                amb_xcp::Endpoint::Can(iface) => {
                    amb_hil::xcp::XcpSlave::open_can(&desc, frames, ctrl.params()).map_err(
                        |err| LaunchError::io(format!("opening the XCP slave on CAN {iface}"), err),
                    )?
                }
                amb_xcp::Endpoint::Udp(addr) => {
                    amb_hil::xcp::XcpSlave::bind(*addr, &desc, ctrl.params()).map_err(|err| {
                        LaunchError::io(format!("binding the XCP slave to udp:{addr}"), err)
                    })?
                }
            };
            eprintln!("amb-ctrl: XCP on {}", x.endpoint());
            Some(x)
        }
    };
    let shared = CtrlLiveShared::with_xcp(args.telemetry_every, xcp.is_some());
    cfg.live = Some(shared.clone());
    Ok(Some(CtrlLive::start(
        CtrlLiveConfig {
            instance: instance.into(),
            rig: rig.clone(),
            rig_name: rig.name.clone(),
            params: *ctrl.params(),
            period_s: rig.period_s(),
        },
        shared,
        xcp,
    )))
}

/// The A2L's transport for the slave on `e`. UDP: an unspecified address
/// is written as 127.0.0.1 (the tool must be told the host's address).
/// CAN: the link file's `[xcp]` ids (checked against the run's loop
/// layout), its nominal bit rate and, on CAN FD, its data bit rate. With
/// it, the frames the slave sends on CAN: the loop's kind (classic when
/// on UDP, where it is unused).
fn xcp_transport(
    args: &CommonArgs,
    e: &amb_xcp::Endpoint,
) -> Result<(amb_xcp::Transport, amb_xcp::can::CanFrames)> {
    Ok(match e {
        amb_xcp::Endpoint::Udp(addr) => {
            let host = match addr.ip() {
                std::net::IpAddr::V4(h) if !h.is_unspecified() => h,
                _ => std::net::Ipv4Addr::LOCALHOST,
            };
            let t = amb_xcp::Transport::Udp {
                host,
                port: addr.port(),
            };
            (t, amb_xcp::can::CanFrames::Classic)
        }
        amb_xcp::Endpoint::Can(iface) => {
            let (ids, timing, layout) = crate::can::xcp_ids(args)?;
            // The A2L's convention: bit 31 marks a 29-bit identifier.
            let a2l_id = |id: amb_signals::can::CanId| match id {
                amb_signals::can::CanId::Standard(v) => v as u32,
                amb_signals::can::CanId::Extended(v) => v | 0x8000_0000,
            };
            let t = amb_xcp::Transport::Can {
                interface: iface.clone(),
                cmd_id: a2l_id(ids.master),
                resp_id: a2l_id(ids.slave),
                baudrate: timing.bitrates.nominal_bps,
                fd_data_baudrate: layout.fd.then_some(timing.bitrates.data_bps),
            };
            let frames = if layout.fd {
                amb_xcp::can::CanFrames::Fd { brs: layout.fd_brs }
            } else {
                amb_xcp::can::CanFrames::Classic
            };
            (t, frames)
        }
    })
}

/// `amb a2l --rig R --ctrl C [--xcp udp:ADDR:PORT | can:IFACE [--can-fd]]
/// [--rate HZ]`: the A2L of that controller served on `--xcp` (default
/// `udp:127.0.0.1:5555`), from the same tables the running slave serves.
pub fn a2l_of(args: &CommonArgs) -> Result<String> {
    let rig = crate::setup::load_rig(args)?;
    let ctrl = crate::setup::load_ctrl(args, &rig)?;
    let default = amb_xcp::Endpoint::Udp(std::net::SocketAddr::from(([127, 0, 0, 1], 5555)));
    let (transport, _) = xcp_transport(args, args.xcp.as_ref().unwrap_or(&default))?;
    let d = amb_hil::xcp::description(ctrl.params(), &rig.name, rig.period_s(), transport);
    Ok(amb_xcp::a2l::write_a2l(&d))
}

/// The controller summary's `live` part.
pub fn ctrl_json(r: &CtrlLiveReport) -> Value {
    json!({
        "telemetry_published": r.telemetry_published,
        "snapshots_dropped": r.snapshots_dropped,
        "tune_requests": r.requests,
        "retunes": r.retunes,
        "tune_refused": r.refused,
        "tap_error": r.tap_error,
        "xcp": r.xcp.as_ref().map(|x| json!({
            "endpoint": x.endpoint,
            "commands": x.slave.commands,
            "errors": x.slave.errors,
            "writes": x.slave.writes,
            "writes_refused": x.slave.writes_refused,
            "daq_samples": x.slave.daq_samples,
            "dtos": x.slave.dtos,
            "read_failures": x.slave.read_failures,
            "datagrams_in": x.eth.datagrams_in,
            "datagrams_out": x.eth.datagrams_out,
            "malformed": x.eth.malformed,
            "masters_lost": x.eth.masters_lost + x.can.map_or(0, |c| c.masters_lost),
            "dto_bytes_dropped": x.eth.dto_bytes_dropped,
            "can": x.can.map(|c| json!({
                "frames_in": c.frames_in,
                "frames_out": c.frames_out,
                "foreign_frames": c.foreign,
                "dtos_dropped": c.dtos_dropped,
            })),
            "records": x.records,
            "records_dropped": x.records_dropped,
        })),
        "xcp_error": r.xcp_error,
    })
}

/// How long `amb tune` waits for the controller, s.
pub const TUNE_TIMEOUT_S: f64 = 5.0;

/// `amb tune --instance NAME [KEY=VALUE ...] [--save FILE]`: sets the
/// parameters (all or none; refused: [`LaunchError::Refused`], exit 2),
/// then, with `save`, writes the live parameter set as a controller file.
/// Without either, lists the live set. Returns what was done as JSON.
pub fn tune(instance: &str, sets: &[String], save: Option<&Path>) -> Result<Value> {
    crate::claim::check_instance(instance)?;
    let mut pairs = Vec::new();
    for s in sets {
        let Some((k, v)) = s.split_once('=') else {
            refuse!("{s:?} is not KEY=VALUE (e.g. axis.x1.kp_a_per_m=12000)");
        };
        let v: f64 = v
            .trim()
            .parse()
            .map_err(|_| LaunchError::Refused(format!("{s:?}: the value {v:?} is not a number")))?;
        pairs.push((k.trim().to_string(), v));
    }
    let req = if pairs.is_empty() {
        None
    } else {
        Some(TuneRequest::set(&pairs).map_err(LaunchError::Refused)?)
    };
    let peer = |e: amb_tap::TapError| LaunchError::Peer(e.to_string());
    let mut client = TuneClient::open(instance).map_err(peer)?;
    let timeout = Duration::from_secs_f64(TUNE_TIMEOUT_S);
    let mut out = json!({"instance": instance});
    if let Some(req) = req {
        let r = client.request(&req, timeout).map_err(peer)?;
        match r.status() {
            TuneStatus::Ok => {
                out["applied_tick"] = json!(r.applied_tick);
                out["message"] = json!(r.message());
                out["set"] = Value::Object(
                    r.values()
                        .into_iter()
                        .map(|v| (v.key, json!(v.value)))
                        .collect(),
                );
            }
            TuneStatus::Refused => return Err(LaunchError::Refused(r.message())),
            TuneStatus::Failed => return Err(LaunchError::Peer(r.message())),
        }
    }
    if save.is_some() || out.get("set").is_none() {
        let r = client
            .request(&TuneRequest::default(), timeout)
            .map_err(peer)?;
        if r.status() != TuneStatus::Ok {
            return Err(LaunchError::Peer(r.message()));
        }
        out["values"] = Value::Array(
            r.values()
                .into_iter()
                .map(|v| json!({"key": v.key, "value": v.value, "unit": v.unit, "min": finite(v.min), "max": finite(v.max)}))
                .collect(),
        );
        if let Some(path) = save {
            let text = r.text();
            if text.is_empty() {
                return Err(LaunchError::Peer(format!(
                    "the controller sent no controller file: {}",
                    r.message()
                )));
            }
            std::fs::write(path, text)
                .map_err(|e| LaunchError::io(format!("writing {}", path.display()), e))?;
            out["saved"] = json!(path.display().to_string());
        }
    }
    Ok(out)
}

fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}
