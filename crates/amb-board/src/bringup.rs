//! The bring-up steps of a drive board (real, or the emulator `amb-plant
//! --board`) from its profile, on a CAN interface: [`check`] the
//! interface, [`load`] (bus load measured from the frames, listening
//! only), [`sensors`], [`pulse`] and [`levitate`]. Each returns a
//! [`Report`]: JSON and the readable text; `pass` false is a failed check.
//!
//! The steps that exchange frames (`sensors`, `pulse`, `levitate`) are the
//! controller end of the link: they send READY, then answer every sensor
//! message (zero currents without ENABLE, unless they levitate), so they
//! work with a board that waits for commands (the emulator in lockstep) and
//! with one that streams. `load` only listens.
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use amb_config::board::Profile;
use amb_control::{Controller, SupervisorState};
use amb_link::can::CanCtrlEnd;
use amb_link::Endpoint;
use amb_plant::RigParams;
use amb_signals::can::{CanId, MessageKind};
use amb_signals::can_timing::{classic_frame_bits, fd_frame_bits};
use amb_signals::{sample_flags, CurrentCommand, SensorSample, AXES, AXIS_NAMES};

use crate::predict::{predict_closed_loop_um, predict_um};
use crate::{refuse, BoardError, Report};

/// The controller the steps that levitate (pulse, levitate) run.
#[derive(Clone, Debug, PartialEq)]
pub struct CtrlSpec {
    /// Rig file: rotor, magnets, touchdown bearings of the machine (found
    /// with [`amb_config::resolve`]).
    pub rig: PathBuf,
    /// Controller file, tuned for the board's loop rate (found with
    /// [`amb_config::resolve`]).
    pub ctrl: PathBuf,
    /// Conservative bring-up: kp, ki and kd times this, 0.5 ..= 1 (the P
    /// stiffness must stay above the magnets' negative stiffness).
    pub gain_scale: f64,
    /// Lift/landing ramp velocity, acceleration and jerk times this,
    /// 0.1 ..= 1 (slower ramps).
    pub ramp_scale: f64,
}

// ------------------------------------------------------------------ check

pub fn check(board: &Path, iface: &str) -> Result<Report, BoardError> {
    let p = amb_config::board::load(board)?;
    let mut lines = vec![format!(
        "board {} ({}), profile {}: {} CAN, {} ids, {} / {} bit/s",
        p.name,
        p.vendor,
        p.origin,
        p.bus_kind(),
        if p.layout.sensor_base_id.is_extended() {
            "29-bit"
        } else {
            "11-bit"
        },
        p.bitrates.nominal_bps,
        p.bitrates.data_bps
    )];
    let mut checks: Vec<(String, bool, String)> = Vec::new();
    let sys = PathBuf::from("/sys/class/net").join(iface);
    let exists = sys.is_dir();
    checks.push((
        "exists".into(),
        exists,
        if exists {
            format!("{} exists", iface)
        } else {
            format!(
                "{} does not exist: `ip link` lists the interfaces; for a USB/PCI adapter load its driver, for a test `ip link add dev {} type vcan` (hil/vcan-up)",
                iface, iface
            )
        },
    ));
    let mut details = Value::Null;
    if exists {
        let read = |f: &str| {
            std::fs::read_to_string(sys.join(f))
                .unwrap_or_default()
                .trim()
                .to_string()
        };
        let ty = read("type");
        let is_can = ty == "280";
        checks.push((
            "can".into(),
            is_can,
            format!(
                "link type {ty} ({})",
                if is_can {
                    "ARPHRD_CAN"
                } else {
                    "not a CAN interface"
                }
            ),
        ));
        let flags = u32::from_str_radix(read("flags").trim_start_matches("0x"), 16).unwrap_or(0);
        let up = flags & 1 != 0;
        checks.push((
            "up".into(),
            up,
            if up {
                "up".into()
            } else {
                format!("down: `ip link set {} up`", iface)
            },
        ));
        let mtu: u32 = read("mtu").parse().unwrap_or(0);
        let mtu_ok = if p.layout.fd {
            mtu == 72
        } else {
            mtu == 16 || mtu == 72
        };
        checks.push((
            "mtu".into(),
            mtu_ok,
            format!(
                "MTU {mtu} ({}; the profile needs {})",
                match mtu {
                    72 => "CAN FD",
                    16 => "classic CAN",
                    _ => "not CAN",
                },
                if p.layout.fd {
                    "72: `ip link set IFACE mtu 72` (vcan) or `... type can ... fd on`"
                } else {
                    "16 or 72"
                }
            ),
        ));
        details = ip_details(iface);
        let kind = details["linkinfo"]["info_kind"].as_str().unwrap_or("");
        if kind == "vcan" {
            checks.push((
                "bit_timing".into(),
                true,
                "virtual (vcan), no bit timing: bit rates not checked; bus load is what the profile computes".into(),
            ));
        } else if details.is_null() {
            checks.push((
                "bit_timing".into(),
                false,
                "`ip -details -json link show` gave nothing: install iproute2".into(),
            ));
        } else {
            let d = &details["linkinfo"]["info_data"];
            let br = d["bittiming"]["bitrate"].as_u64().unwrap_or(0);
            let ok = br == p.bitrates.nominal_bps as u64;
            checks.push((
                "bitrate".into(),
                ok,
                format!(
                    "nominal bit rate {br} bit/s (profile {})",
                    p.bitrates.nominal_bps
                ),
            ));
            if let Some(sp) = d["bittiming"]["sample_point"].as_str() {
                let sp: f64 = sp.parse::<f64>().unwrap_or(0.0) * 100.0;
                let ok = (sp - p.sample_point_percent).abs() <= 2.5;
                checks.push((
                    "sample_point".into(),
                    ok,
                    format!(
                        "sample point {sp:.1} % (profile {} % +- 2.5)",
                        p.sample_point_percent
                    ),
                ));
            }
            let fd_on = d["ctrlmode"]
                .as_array()
                .is_some_and(|m| m.iter().any(|x| x == "FD"));
            checks.push((
                "fd_mode".into(),
                fd_on == p.layout.fd || (!p.layout.fd && fd_on),
                format!(
                    "FD mode {} (profile {})",
                    if fd_on { "on" } else { "off" },
                    p.bus_kind()
                ),
            ));
            if p.layout.fd {
                let dbr = d["data_bittiming"]["bitrate"].as_u64().unwrap_or(0);
                checks.push((
                    "data_bitrate".into(),
                    dbr == p.bitrates.data_bps as u64,
                    format!(
                        "data bit rate {dbr} bit/s (profile {})",
                        p.bitrates.data_bps
                    ),
                ));
            }
            let state = d["state"].as_str().unwrap_or("?");
            checks.push((
                "state".into(),
                state == "ERROR-ACTIVE",
                format!("controller state {state} (want ERROR-ACTIVE; BUS-OFF: check wiring, termination 120 ohm at both ends, bit rate)"),
            ));
        }
    }
    let load = p.bus_load();
    let pass = checks.iter().all(|(_, ok, _)| *ok);
    for (_, ok, text) in &checks {
        lines.push(format!("  [{}] {text}", if *ok { "ok" } else { "FAIL" }));
    }
    lines.push(format!(
        "  profile bus load at {} Hz: {:.1} % worst case (limit {} %, {} frames per period)",
        p.loop_rate_hz,
        load.load() * 100.0,
        p.max_bus_load_percent,
        load.frames_per_period()
    ));
    lines.push(format!("{}\n", if pass { "PASS" } else { "FAIL" }));
    let v = json!({
        "command": "check",
        "iface": iface,
        "profile": crate::profile_json(&p),
        "checks": checks.iter().map(|(k, ok, t)| json!({"check": k, "ok": ok, "detail": t})).collect::<Vec<_>>(),
        "virtual": details["linkinfo"]["info_kind"] == "vcan",
        "pass": pass,
    });
    Ok(Report {
        json: v,
        text: lines.join("\n"),
    })
}

/// `ip -details -json link show IFACE`, first entry (Null if unavailable).
fn ip_details(iface: &str) -> Value {
    let out = std::process::Command::new("ip")
        .args(["-details", "-json", "link", "show", "dev", iface])
        .output();
    match out {
        Ok(o) if o.status.success() => serde_json::from_slice::<Value>(&o.stdout)
            .ok()
            .and_then(|v| v.get(0).cloned())
            .unwrap_or(Value::Null),
        _ => Value::Null,
    }
}

// ------------------------------------------------------------------- load

pub fn load(board: &Path, iface: &str, seconds: f64) -> Result<Report, BoardError> {
    use socketcan::{CanAnyFrame, EmbeddedFrame, Id, Socket};
    if !(seconds.is_finite() && (0.1..=3600.0).contains(&seconds)) {
        refuse!("--seconds {seconds} is out of range (allowed 0.1 ..= 3600 s)");
    }
    let p = amb_config::board::load(board)?;
    amb_link::can::check_interface(iface, p.layout.fd)
        .map_err(|e| BoardError::link_in(&format!("interface {iface}"), &e))?;
    let sock = socketcan::CanFdSocket::open(iface)
        .map_err(|e| BoardError::link_in(&format!("opening a raw CAN socket on {iface}"), &e))?;
    sock.set_read_timeout(Duration::from_millis(50))
        .map_err(|e| BoardError::link(e.to_string()))?;
    // id -> (frames, len, fd, brs)
    let mut per_id: std::collections::BTreeMap<(u32, bool), (u64, usize, bool, bool)> =
        Default::default();
    let start = Instant::now();
    let mut first: Option<Instant> = None;
    let mut last = start;
    let limit = Duration::from_secs_f64(seconds);
    while start.elapsed() < limit {
        let f = match sock.read_frame() {
            Ok(f) => f,
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut =>
            {
                continue
            }
            Err(e) => return Err(BoardError::link_in("reading frames", &e)),
        };
        let now = Instant::now();
        first.get_or_insert(now);
        last = now;
        let raw = |id: Id| match id {
            Id::Standard(s) => (s.as_raw() as u32, false),
            Id::Extended(e) => (e.as_raw(), true),
        };
        let ((id, ext), len, fd, brs) = match &f {
            CanAnyFrame::Normal(d) => (raw(d.id()), d.data().len(), false, false),
            CanAnyFrame::Fd(d) => (raw(d.id()), d.data().len(), true, d.is_brs()),
            _ => continue,
        };
        let e = per_id.entry((id, ext)).or_insert((0, len, fd, brs));
        e.0 += 1;
        e.1 = len;
    }
    let span_s = match first {
        Some(f) if last > f => (last - f).as_secs_f64(),
        _ => seconds,
    };
    let rates = p.bitrates;
    let l = &p.layout;
    let sensor0 = l.frame_id(MessageKind::Sensor, 0);
    let mut rows = Vec::new();
    let mut wire_s = 0.0;
    let mut total = 0u64;
    let mut lines = vec![format!(
        "bus load on {} for {:.2} s (profile {}, {} / {} bit/s)",
        iface, span_s, p.name, rates.nominal_bps, rates.data_bps
    )];
    for ((id, ext), (n, len, fd, brs)) in &per_id {
        let bits = if *fd {
            fd_frame_bits(*ext, *len, *brs)
        } else {
            classic_frame_bits(*ext, *len)
        };
        let t = bits.wire_time_s(rates);
        wire_s += *n as f64 * t;
        total += n;
        let cid = if *ext {
            CanId::Extended(*id)
        } else {
            CanId::Standard(*id as u16)
        };
        let role = role_of(&p, cid);
        lines.push(format!(
            "  {cid:>12} {role:<22} {n:>7} frames {:>9.1} /s, {len:>2} B, {} bits worst case",
            *n as f64 / span_s,
            bits.worst()
        ));
        rows.push(json!({"id": cid.to_string(), "role": role, "frames": n, "frames_per_s": *n as f64 / span_s, "len_bytes": len, "fd": fd, "brs": brs, "bits_worst": bits.worst()}));
    }
    let measured = wire_s / span_s;
    let sensor_msgs = per_id
        .get(&(sensor0.raw(), sensor0.is_extended()))
        .map(|e| e.0)
        .unwrap_or(0);
    // The measured frame mix per sensor message, at the board's loop rate.
    let at_rate = if sensor_msgs > 0 {
        wire_s / sensor_msgs as f64 * p.loop_rate_hz
    } else {
        0.0
    };
    let computed = p.bus_load().load();
    lines.push(format!(
        "  {total} frames, {:.0} frames/s: measured load {:.2} % of the bus at the measured message rate {:.1} Hz",
        total as f64 / span_s,
        measured * 100.0,
        sensor_msgs as f64 / span_s
    ));
    lines.push(format!(
        "  this frame mix at the profile's {} Hz: {:.1} % (profile computes {:.1} % for sample, command and status frames; limit {} %)\n",
        p.loop_rate_hz,
        at_rate * 100.0,
        computed * 100.0,
        p.max_bus_load_percent
    ));
    let pass = total > 0 && at_rate * 100.0 <= p.max_bus_load_percent;
    let v = json!({
        "command": "load",
        "iface": iface,
        "board": p.name,
        "seconds": span_s,
        "frames": total,
        "ids": rows,
        "sensor_messages": sensor_msgs,
        "message_rate_hz": sensor_msgs as f64 / span_s,
        "measured_load_percent": measured * 100.0,
        "load_at_loop_rate_percent": at_rate * 100.0,
        "profile_load_percent": computed * 100.0,
        "max_bus_load_percent": p.max_bus_load_percent,
        "pass": pass,
    });
    Ok(Report {
        json: v,
        text: lines.join("\n"),
    })
}

fn role_of(p: &Profile, id: CanId) -> String {
    let l = &p.layout;
    for kind in [MessageKind::Sensor, MessageKind::Command] {
        if let Some(k) = l.slot_of(kind, id) {
            return format!("{} frame {k}", kind.name());
        }
    }
    if id == l.status_id(MessageKind::Sensor) {
        return "board status".into();
    }
    if id == l.status_id(MessageKind::Command) {
        return "controller heartbeat".into();
    }
    "foreign (not in profile)".into()
}

// ------------------------------------------------------- talking to the board

/// The controller end on the board's interface, after the handshake.
struct Session {
    p: Profile,
    link: CanCtrlEnd,
    first: SensorSample,
    samples: u64,
}

impl Session {
    fn open(board: &Path, iface: &str) -> Result<Session, BoardError> {
        let p = amb_config::board::load(board)?;
        let mut link = amb_link::can::open_ctrl(iface, &p.layout)?;
        let start = Instant::now();
        let first = loop {
            link.send(&CurrentCommand::ready())?;
            if let Some(s) = link.recv_until(Instant::now() + Duration::from_millis(20))? {
                break s;
            }
            if start.elapsed() > Duration::from_secs(30) {
                let s = link.stats();
                return Err(BoardError::link(format!(
                    "no sensor message from the board on {} within 30 s ({} frames with other ids, {} rejected: CRC {}, length {}): check the profile's ids and byte order against the board's DBC, and that the board is powered",
                    iface,
                    s.foreign_ignored,
                    s.rejected(),
                    s.rejected_crc,
                    s.rejected_length
                )));
            }
        };
        Ok(Session {
            p,
            link,
            first,
            samples: 0,
        })
    }

    /// The next sample (the first one first), or `None` after END or 2 s of
    /// silence.
    fn next(&mut self) -> Result<Option<SensorSample>, BoardError> {
        if self.samples == 0 {
            self.samples = 1;
            return Ok(Some(self.first));
        }
        let s = self
            .link
            .recv_until(Instant::now() + Duration::from_secs(2))?;
        if s.is_some() {
            self.samples += 1;
        }
        Ok(s)
    }

    fn um(&self, counts: i16) -> f64 {
        self.p.scaling.counts_to_displacement_m(counts) * 1e6
    }
}

/// Per-axis running statistics, micrometres.
#[derive(Clone, Copy)]
struct Stat {
    n: u64,
    sum: f64,
    sum2: f64,
    min: f64,
    max: f64,
}

impl Stat {
    const NEW: Stat = Stat {
        n: 0,
        sum: 0.0,
        sum2: 0.0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };
    fn add(&mut self, x: f64) {
        self.n += 1;
        self.sum += x;
        self.sum2 += x * x;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }
    fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
    fn std(&self) -> f64 {
        let m = self.mean();
        (self.sum2 / self.n.max(1) as f64 - m * m).max(0.0).sqrt()
    }
    fn json(&self) -> Value {
        json!({"mean_um": self.mean(), "std_um": self.std(), "min_um": self.min, "max_um": self.max, "samples": self.n})
    }
}

fn zero_answer(s: &SensorSample) -> CurrentCommand {
    CurrentCommand {
        answers_tick: s.tick,
        flags: 0,
        coil_counts: [0; amb_signals::COILS],
    }
}

fn link_json(link: &CanCtrlEnd) -> Value {
    let s = link.stats();
    json!({
        "samples_received": s.received,
        "commands_sent": s.sent,
        "rejected": s.rejected(),
        "rejected_crc": s.rejected_crc,
        "rejected_length": s.rejected_length,
        "rejected_counter": s.rejected_repeated + s.rejected_sequence,
        "foreign_ignored": s.foreign_ignored,
        "board_status_frames": link.peer_status().map(|p| p.received).unwrap_or(0),
    })
}

// ---------------------------------------------------------------- sensors

pub fn sensors(board: &Path, iface: &str, seconds: f64) -> Result<Report, BoardError> {
    if !(seconds.is_finite() && (0.001..=3600.0).contains(&seconds)) {
        refuse!("--seconds {seconds} is out of range (allowed 0.001 ..= 3600 s)");
    }
    let mut s = Session::open(board, iface)?;
    let want = (seconds * s.p.loop_rate_hz).round().max(1.0) as u64;
    let mut st = [Stat::NEW; AXES];
    let mut amp_off = 0u64;
    let mut fault = 0u64;
    let mut n = 0u64;
    let mut last_tick = None;
    while n < want {
        let Some(x) = s.next()? else { break };
        if last_tick.is_some_and(|t| x.tick <= t) && x.flags & sample_flags::END == 0 {
            s.link.send(&zero_answer(&x))?;
            continue;
        }
        last_tick = Some(x.tick);
        for (a, c) in st.iter_mut().zip(x.adc_counts) {
            a.add(s.um(c));
        }
        amp_off += (x.flags & sample_flags::AMP_OFF != 0) as u64;
        fault += (x.flags & sample_flags::FAULT != 0) as u64;
        n += 1;
        if x.flags & sample_flags::END != 0 {
            break;
        }
        s.link.send(&zero_answer(&x))?;
    }
    let mut lines = vec![format!(
        "sensors of {} on {}: {n} samples ({:.3} s of board time at {} Hz), m/count {}",
        s.p.name,
        iface,
        n as f64 / s.p.loop_rate_hz,
        s.p.loop_rate_hz,
        s.p.scaling.sensor_m_per_count
    )];
    lines.push("  axis      mean um    std um    min um    max um".into());
    for (name, a) in AXIS_NAMES.iter().zip(&st) {
        lines.push(format!(
            "  {name:<4} {:>11.2} {:>9.3} {:>9.2} {:>9.2}",
            a.mean(),
            a.std(),
            a.min,
            a.max
        ));
    }
    let lj = link_json(&s.link);
    lines.push(format!(
        "  rejected frames {}, foreign {}, samples with AMP_OFF {amp_off}, FAULT {fault}\n",
        lj["rejected"], lj["foreign_ignored"]
    ));
    let axes: serde_json::Map<String, Value> = AXIS_NAMES
        .iter()
        .zip(&st)
        .map(|(n, a)| (n.to_string(), a.json()))
        .collect();
    let v = json!({
        "command": "sensors",
        "iface": iface,
        "board": s.p.name,
        "samples": n,
        "axes": axes,
        "amp_off_samples": amp_off,
        "fault_samples": fault,
        "link": lj,
        "pass": n == want && lj["rejected"] == 0,
    });
    Ok(Report {
        json: v,
        text: lines.join("\n"),
    })
}

// ------------------------------------------------------- levitate and pulse

/// The rig as the board runs it, and the controller (with the bring-up
/// scales applied).
fn rig_and_ctrl(p: &Profile, o: &CtrlSpec) -> Result<(RigParams, Controller), BoardError> {
    if !(o.gain_scale.is_finite() && (0.5..=1.0).contains(&o.gain_scale)) {
        refuse!(
            "--gain-scale {} is out of range (allowed 0.5 ..= 1)",
            o.gain_scale
        );
    }
    if !(o.ramp_scale.is_finite() && (0.1..=1.0).contains(&o.ramp_scale)) {
        refuse!(
            "--ramp-scale {} is out of range (allowed 0.1 ..= 1)",
            o.ramp_scale
        );
    }
    let rig_path = amb_config::resolve(&o.rig);
    let mut rig = amb_config::load_rig(&rig_path)?;
    p.apply_to_rig(&mut rig, &rig_path.display().to_string())?;
    let mut cp = amb_config::load_controller(&amb_config::resolve(&o.ctrl), &rig)?;
    for a in cp.axes.iter_mut() {
        a.kp_a_per_m *= o.gain_scale;
        a.ki_a_per_m_s *= o.gain_scale;
        a.kd_a_s_per_m *= o.gain_scale;
    }
    let lv = &mut cp.levitation;
    lv.ramp_velocity_m_s *= o.ramp_scale;
    lv.ramp_accel_m_s2 *= o.ramp_scale;
    lv.ramp_jerk_m_s3 *= o.ramp_scale;
    let ctrl = Controller::new(&cp).map_err(|e| {
        BoardError::bad_input(format!(
            "{} with --gain-scale {} --ramp-scale {}: {e}",
            o.ctrl.display(),
            o.gain_scale,
            o.ramp_scale
        ))
    })?;
    Ok((rig, ctrl))
}

/// The resting check: on the touchdown bearings under gravity (x up) the x
/// sensors read about minus the radial clearance, y and z about zero.
fn rest_check(rig: &RigParams, rest_um: &[f64; AXES]) -> [(bool, String); AXES] {
    let c_um = rig.touchdown.radial_clearance_m * 1e6;
    let ca_um = rig.touchdown.axial_clearance_m * 1e6;
    core::array::from_fn(|k| {
        let r = rest_um[k];
        match k {
            0 | 2 => {
                let ok = r < -0.5 * c_um;
                (
                    ok,
                    if ok {
                        format!(
                            "rests at {r:.1} um (x is up: below -{:.1} um, gravity)",
                            0.5 * c_um
                        )
                    } else {
                        format!("rests at {r:.1} um, but on its TDBs under gravity it must read about -{c_um:.0} um: sensor or axis sign wrong, or offset")
                    },
                )
            }
            _ => {
                let lim = if k == 4 { ca_um } else { c_um };
                let ok = r.abs() <= lim * 1.1;
                (
                    ok,
                    format!("rests at {r:.1} um (within +-{:.0} um)", lim * 1.1),
                )
            }
        }
    })
}

/// Drives the board with the controller: levitates (if the controller is
/// idle at the first sample) and calls `each` on every sample with the
/// controller's command, which it may change; stops when `each` returns
/// false, at END, or when the board goes silent.
fn drive(
    s: &mut Session,
    ctrl: &mut Controller,
    mut each: impl FnMut(&SensorSample, &mut Controller, &mut CurrentCommand) -> bool,
) -> Result<bool, BoardError> {
    let mut last: Option<(u32, CurrentCommand)> = None;
    loop {
        let Some(x) = s.next()? else { return Ok(false) };
        // A board that did not get the answer sends the sample again: the
        // same command again, the controller not stepped twice.
        if let Some((t, c)) = last {
            if x.tick == t && x.flags & sample_flags::END == 0 {
                s.link.send(&c)?;
                continue;
            }
            if x.tick < t {
                continue;
            }
        }
        if ctrl.state() == SupervisorState::Idle && last.is_none() {
            ctrl.levitate();
        }
        let mut cmd = ctrl.step(&x);
        let go_on = each(&x, ctrl, &mut cmd);
        if x.flags & sample_flags::END != 0 {
            return Ok(false);
        }
        for c in cmd.coil_counts.iter_mut() {
            *c = (*c).min(s.p.max_coil_counts());
        }
        s.link.send(&cmd)?;
        last = Some((x.tick, cmd));
        if !go_on {
            return Ok(true);
        }
    }
}

pub fn levitate(
    board: &Path,
    iface: &str,
    o: &CtrlSpec,
    hold_s: f64,
) -> Result<Report, BoardError> {
    if !(hold_s.is_finite() && (0.0..=3600.0).contains(&hold_s)) {
        refuse!("--hold-s {hold_s} is out of range (allowed 0 ..= 3600 s)");
    }
    let p = amb_config::board::load(board)?;
    let (rig, mut ctrl) = rig_and_ctrl(&p, o)?;
    let mut s = Session::open(board, iface)?;
    let rate = p.loop_rate_hz;
    let band_um = [0.5, 0.5, 0.5, 0.5, 0.5].map(|f| f * rig.touchdown.radial_clearance_m * 1e6);
    let rest: [f64; AXES] = s.first.adc_counts.map(|n| s.um(n));
    let scaling = p.scaling;
    let um = |n: i16| scaling.counts_to_displacement_m(n) * 1e6;
    // Phases: lift (until Run), settle 0.2 s, hold, land (until Idle).
    let mut phase = 0u8;
    let mut t_run = 0u64;
    let mut lift_samples = 0u64;
    let mut hold = [Stat::NEW; AXES];
    let mut land_samples = 0u64;
    let mut landed = [0.0; AXES];
    let settle = (0.2 * rate).round() as u64;
    let hold_n = (hold_s * rate).round() as u64;
    let mut fault = None;
    let mut n = 0u64;
    let finished = drive(&mut s, &mut ctrl, |x, ctrl, _cmd| {
        n += 1;
        if let SupervisorState::Fault(f) = ctrl.state() {
            fault = Some(format!("{f:?}"));
            return false;
        }
        match phase {
            0 => {
                lift_samples += 1;
                if ctrl.state() == SupervisorState::Run {
                    phase = 1;
                    t_run = n;
                }
                if lift_samples as f64 > 10.0 * rate {
                    return false;
                }
            }
            1 => {
                if n - t_run >= settle {
                    phase = 2;
                }
            }
            2 => {
                for (a, c) in hold.iter_mut().zip(x.adc_counts) {
                    a.add(um(c));
                }
                if hold[0].n >= hold_n.max(1) {
                    ctrl.land();
                    phase = 3;
                }
            }
            _ => {
                land_samples += 1;
                if ctrl.state() == SupervisorState::Idle {
                    landed = x.adc_counts.map(um);
                    return false;
                }
                if land_samples as f64 > 10.0 * rate {
                    return false;
                }
            }
        }
        true
    })?;
    // Answer a few more samples with zero currents (the board sees a clean
    // stop, not a silent controller).
    let checks = rest_check(&rig, &rest);
    let held_ok = hold
        .iter()
        .zip(band_um)
        .all(|(a, b)| a.n > 0 && a.max.abs().max(a.min.abs()) <= b);
    let landed_ok = phase == 3 && ctrl.state() == SupervisorState::Idle;
    let pass = finished && fault.is_none() && held_ok && landed_ok;
    let mut lines = vec![format!(
        "levitate {} on {} ({} Hz, gain scale {}, ramp scale {}):",
        p.name, iface, rate, o.gain_scale, o.ramp_scale
    )];
    for (k, name) in AXIS_NAMES.iter().enumerate() {
        lines.push(format!(
            "  {name:<3} rest {:>8.1} um | hold mean {:>7.2} um, std {:>6.3}, peak {:>7.2} um (band +-{:.1}) | landed {:>8.1} um   {}",
            rest[k],
            hold[k].mean(),
            hold[k].std(),
            hold[k].max.abs().max(hold[k].min.abs()),
            band_um[k],
            landed[k],
            checks[k].1
        ));
    }
    lines.push(format!(
        "  lift {:.3} s, held {:.3} s, landing {:.3} s; fault {:?}; {}\n",
        lift_samples as f64 / rate,
        hold[0].n as f64 / rate,
        land_samples as f64 / rate,
        fault,
        if pass { "PASS" } else { "FAIL" }
    ));
    let lj = link_json(&s.link);
    let axes: serde_json::Map<String, Value> = AXIS_NAMES
        .iter()
        .enumerate()
        .map(|(k, n)| {
            (
                n.to_string(),
                json!({"rest_um": rest[k], "hold": hold[k].json(), "landed_um": landed[k], "rest_ok": checks[k].0}),
            )
        })
        .collect();
    let v = json!({
        "command": "levitate",
        "iface": iface,
        "board": p.name,
        "gain_scale": o.gain_scale,
        "ramp_scale": o.ramp_scale,
        "lift_s": lift_samples as f64 / rate,
        "hold_s": hold[0].n as f64 / rate,
        "land_s": land_samples as f64 / rate,
        "levitated": held_ok,
        "landed": landed_ok,
        "fault": fault,
        "axes": axes,
        "link": lj,
        "pass": pass,
    });
    Ok(Report {
        json: v,
        text: lines.join("\n"),
    })
}

pub fn pulse(
    board: &Path,
    iface: &str,
    o: &CtrlSpec,
    axes: &[String],
    current_a: f64,
    duration_ms: f64,
) -> Result<Report, BoardError> {
    let p = amb_config::board::load(board)?;
    let (rig, mut ctrl) = rig_and_ctrl(&p, o)?;
    let bound_a = 0.1 * p.max_coil_current_a;
    if !(current_a.is_finite() && current_a > 0.0 && current_a <= bound_a) {
        refuse!("--current-a {current_a} is out of range (allowed > 0 ..= {bound_a} A: a tenth of the board's limits.max_coil_current_a = {} A)", p.max_coil_current_a);
    }
    if !(duration_ms.is_finite() && duration_ms > 0.0 && duration_ms <= 100.0) {
        refuse!("--duration-ms {duration_ms} is out of range (allowed > 0 ..= 100 ms)");
    }
    let which: Vec<usize> = if axes.is_empty() {
        (0..AXES).collect()
    } else {
        axes.iter()
            .map(|a| crate::emulator::axis_index(a.trim()))
            .collect::<Result<_, _>>()?
    };
    // Safe bound: the predicted excursion within a quarter of the clearance.
    let mut expected = [0.0; AXES];
    let mut gains = [(0.0, 0.0); AXES];
    for &k in &which {
        let (x, ki, ks) = predict_um(&rig, &ctrl, k, current_a, duration_ms * 1e-3);
        let clear_um = if k == 4 {
            rig.touchdown.axial_clearance_m
        } else {
            rig.touchdown.radial_clearance_m
        } * 1e6;
        if x.abs() > 0.25 * clear_um {
            refuse!("--current-a {current_a} for --duration-ms {duration_ms} on {} would move the rotor {x:.1} um (ki {ki:.1} N/A, ks {ks:.3e} N/m, currents held): over a quarter of the {clear_um:.0} um touchdown clearance; use a shorter or smaller pulse", AXIS_NAMES[k]);
        }
        expected[k] = x;
        gains[k] = (ki, ks);
    }
    let rate = p.loop_rate_hz;
    let pulse_n = ((duration_ms * 1e-3 * rate).round() as u64).max(1);
    let di_counts = (current_a / p.scaling.current_a_per_count).round() as i32;
    let di_q_a = di_counts as f64 * p.scaling.current_a_per_count;
    // What the closed loop does with the pulse (the pass criterion); the
    // held-currents figure above only bounds the excursion.
    let mut predicted = [f64::NAN; AXES];
    for &k in &which {
        predicted[k] =
            predict_closed_loop_um(&rig, ctrl.params(), k, di_q_a, pulse_n, pulse_n + 2)?;
    }
    let mut s = Session::open(board, iface)?;
    let rest: [f64; AXES] = s.first.adc_counts.map(|n| s.um(n));
    let scaling = p.scaling;
    let um = |n: i16| scaling.counts_to_displacement_m(n) * 1e6;
    let settle = (0.3 * rate).round() as u64;
    let base_n = ((0.01 * rate).round() as u64).max(5);
    // Per pulsed axis: the excursion over the pulse minus the drift over
    // the same samples without a pulse (the null trial just before it).
    let mut measured = [f64::NAN; AXES];
    let mut drift = [f64::NAN; AXES];
    let mut idx = 0usize; // which[idx] is being pulsed
    let mut since = 0u64; // samples in the current phase
    let mut phase = 0u8; // 0 lift, 1 settle, 2 baseline, 3 hold (+ pulse), 4 recover, 5 land
    let mut trial_pulse = false; // false: the null trial, true: the pulse
    let mut base = Stat::NEW;
    let mut fault = None;
    let mut n = 0u64;
    let done = drive(&mut s, &mut ctrl, |x, ctrl, cmd| {
        n += 1;
        since += 1;
        if let SupervisorState::Fault(f) = ctrl.state() {
            fault = Some(format!("{f:?}"));
            return false;
        }
        if n as f64 > 60.0 * rate {
            return false;
        }
        let k = which[idx.min(which.len() - 1)];
        match phase {
            0 => {
                if ctrl.state() == SupervisorState::Run {
                    phase = 1;
                    since = 0;
                }
            }
            1 => {
                if since >= settle {
                    phase = 2;
                    since = 0;
                    base = Stat::NEW;
                }
            }
            2 => {
                base.add(um(x.adc_counts[k]));
                if since >= base_n {
                    phase = 3;
                    since = 0;
                }
            }
            3 => {
                // The controller keeps control; the commands answering
                // samples 1..=n carry the pulse on axis k on top of its
                // currents. The board applies a command one period after
                // the sample it answers, so sample n+2 is the state after
                // the n pulsed periods.
                if trial_pulse && since <= pulse_n {
                    let (pi, ni) = (2 * k, 2 * k + 1);
                    cmd.coil_counts[pi] =
                        (cmd.coil_counts[pi] as i32 + di_counts).clamp(0, u16::MAX as i32) as u16;
                    cmd.coil_counts[ni] =
                        (cmd.coil_counts[ni] as i32 - di_counts).clamp(0, u16::MAX as i32) as u16;
                }
                if since == pulse_n + 2 {
                    let d = um(x.adc_counts[k]) - base.mean();
                    if trial_pulse {
                        measured[k] = d - drift[k];
                    } else {
                        drift[k] = d;
                    }
                    phase = 4;
                    since = 0;
                }
            }
            _ => {
                if since >= settle {
                    if trial_pulse {
                        idx += 1;
                    }
                    trial_pulse = !trial_pulse;
                    if idx >= which.len() {
                        ctrl.land();
                        phase = 5;
                    } else {
                        phase = 2;
                        base = Stat::NEW;
                    }
                    since = 0;
                }
            }
        }
        if phase == 5 {
            return ctrl.state() != SupervisorState::Idle;
        }
        true
    })?;
    let _ = done;
    let checks = rest_check(&rig, &rest);
    let (lo, hi) = (0.5, 2.0);
    let mut lines = vec![format!(
        "pulse check of {} on {}: {current_a} A for {duration_ms} ms per axis ({pulse_n} periods at {rate} Hz) on top of the running controller, minus the drift of the same samples without a pulse; pass: resting position as gravity says, and the excursion of the sign and {lo}x ..= {hi}x the linearised closed loop's prediction",
        p.name, iface
    )];
    let mut per_axis = serde_json::Map::new();
    let mut all = true;
    for &k in &which {
        let m = measured[k];
        let e = predicted[k];
        let ratio = m / e;
        let sign_ok = m.is_finite() && m.signum() == e.signum() && m.abs() > 0.0;
        let scale_ok = ratio.is_finite() && (lo..=hi).contains(&ratio);
        let ok = sign_ok && scale_ok && checks[k].0;
        all &= ok;
        let why = if !m.is_finite() {
            "not measured (no levitation, or the run stopped)".to_string()
        } else if !checks[k].0 {
            format!("resting position wrong: {}", checks[k].1)
        } else if !sign_ok {
            "moved the wrong way: sensor or coil pair reversed".to_string()
        } else if !scale_ok {
            "moved the right way by the wrong amount: check ki (bias, air gap), m/count, A/count"
                .to_string()
        } else {
            "ok".to_string()
        };
        lines.push(format!(
            "  {:<3} drift {:>7.2} um; measured {:>8.2} um, expected {:>8.2} um (ki {:.1} N/A, ks {:.3e} N/m), ratio {:>6.2}, rest {:>7.1} um  {}  {}",
            AXIS_NAMES[k],
            drift[k],
            m,
            e,
            gains[k].0,
            gains[k].1,
            ratio,
            rest[k],
            if ok { "PASS" } else { "FAIL" },
            why
        ));
        per_axis.insert(
            AXIS_NAMES[k].to_string(),
            json!({"drift_um": if drift[k].is_finite() { json!(drift[k]) } else { Value::Null }, "measured_um": if m.is_finite() { json!(m) } else { Value::Null }, "expected_um": e, "held_currents_bound_um": expected[k], "ratio": if ratio.is_finite() { json!(ratio) } else { Value::Null }, "rest_um": rest[k], "rest_ok": checks[k].0, "sign_ok": sign_ok, "scale_ok": scale_ok, "pass": ok, "why": why}),
        );
    }
    lines.push(format!(
        "  fault {:?}; landed {}; {}\n",
        fault,
        ctrl.state() == SupervisorState::Idle,
        if all { "PASS" } else { "FAIL" }
    ));
    let v = json!({
        "command": "pulse",
        "iface": iface,
        "board": p.name,
        "current_a": current_a,
        "duration_ms": duration_ms,
        "tolerance_ratio": [lo, hi],
        "axes": per_axis,
        "fault": fault,
        "link": link_json(&s.link),
        "pass": all,
    });
    Ok(Report {
        json: v,
        text: lines.join("\n"),
    })
}
