//! A DBC file checked against a board profile and the codec: the DBC
//! beside each profile (`configs/boards/<name>.dbc`) must describe exactly
//! what the codec puts on the wire for that profile.
use amb_config::board::Profile;
use amb_signals::can::{
    encode_status, CanId, CanLayout, Encoder, MessageKind, Status, WireFrame,
    COMMAND_FLAGS_ON_WIRE, SAMPLE_FLAGS_ON_WIRE,
};
use amb_signals::e2e::E2eTx;
use amb_signals::{command_flags, sample_flags, CurrentCommand, Scaling, SensorSample, AXIS_NAMES};

/// A DBC that does not describe what the codec sends for a profile (or
/// that cannot be read). Its `Display` names the message and signal.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DbcMismatch(pub String);

/// Checks a DBC against a profile and the codec: the frames (ids, kind,
/// lengths, senders, frame format, E2E data ids), every bit covered once,
/// byte order, signedness, factors and units, and the values of every
/// signal in encoded frames.
pub fn check_dbc(p: &Profile, dbc: &str) -> Result<(), DbcMismatch> {
    let e = Expect {
        layouts: &[p.layout],
        scaling: p.scaling,
        board_node: "AMB_BOARD",
        status: true,
    };
    check(&e, dbc).map_err(DbcMismatch)
}

/// Checks the codec's own DBC (`configs/can/amb.dbc`: the sample and
/// command frames of both presets, [`CanLayout::CLASSIC`] and
/// [`CanLayout::FD`], sent by `AMB_PLANT` and `AMB_CTRL`, with the board
/// status and controller heartbeat frames) at `scaling`, as [`check_dbc`]
/// checks a profile's.
pub fn check_codec_dbc(scaling: Scaling, dbc: &str) -> Result<(), DbcMismatch> {
    let e = Expect {
        layouts: &[CanLayout::CLASSIC, CanLayout::FD],
        scaling,
        board_node: "AMB_PLANT",
        status: true,
    };
    check(&e, dbc).map_err(DbcMismatch)
}

/// What a DBC must describe.
struct Expect<'a> {
    /// The frames of these layouts.
    layouts: &'a [CanLayout],
    /// Factors of the sensor (m) and coil current (A) signals.
    scaling: Scaling,
    /// The node on the sensor side (sender of the sample frames).
    board_node: &'a str,
    /// With the board status and controller heartbeat frames.
    status: bool,
}

#[derive(Debug, Clone)]
struct Sig {
    name: String,
    start: usize,
    len: usize,
    big_endian: bool,
    signed: bool,
    factor: f64,
    unit: String,
    receivers: String,
}

#[derive(Debug, Clone)]
struct Msg {
    id: CanId,
    name: String,
    len: usize,
    sender: String,
    signals: Vec<Sig>,
}

/// `(attribute, id, value)` of the `BA_ ... BO_` lines.
type Attrs = Vec<(String, u32, String)>;

fn parse_dbc(text: &str) -> Result<(Vec<Msg>, Attrs), String> {
    let mut msgs: Vec<Msg> = Vec::new();
    let mut attrs = Vec::new();
    let bad = |l: &str| format!("unparsable DBC line: {l}");
    for line in text.lines() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("BO_ ") {
            let (id, rest) = rest.split_once(' ').ok_or_else(|| bad(t))?;
            let (name, rest) = rest.split_once(':').ok_or_else(|| bad(t))?;
            let mut it = rest.split_whitespace();
            let len = it
                .next()
                .and_then(|x| x.parse().ok())
                .ok_or_else(|| bad(t))?;
            let sender = it.next().ok_or_else(|| bad(t))?.to_string();
            let raw: u32 = id.parse().map_err(|_| bad(t))?;
            let id = if raw & 0x8000_0000 != 0 {
                CanId::Extended(raw & 0x1FFF_FFFF)
            } else {
                CanId::Standard(raw as u16)
            };
            msgs.push(Msg {
                id,
                name: name.trim().into(),
                len,
                sender,
                signals: Vec::new(),
            });
        } else if let Some(rest) = t.strip_prefix("SG_ ") {
            let (name, rest) = rest.split_once(':').ok_or_else(|| bad(t))?;
            let rest = rest.trim();
            let (bits, rest) = rest.split_once(' ').ok_or_else(|| bad(t))?;
            let (start, bits) = bits.split_once('|').ok_or_else(|| bad(t))?;
            let (len, order) = bits.split_once('@').ok_or_else(|| bad(t))?;
            let (factor, rest) = rest
                .trim()
                .strip_prefix('(')
                .and_then(|r| r.split_once(','))
                .ok_or_else(|| bad(t))?;
            let (_offset, rest) = rest.split_once(')').ok_or_else(|| bad(t))?;
            let (_range, rest) = rest.split_once(']').ok_or_else(|| bad(t))?;
            let rest = rest.trim().strip_prefix('"').ok_or_else(|| bad(t))?;
            let (unit, receivers) = rest.split_once('"').ok_or_else(|| bad(t))?;
            let s = Sig {
                name: name.trim().into(),
                start: start.parse().map_err(|_| bad(t))?,
                len: len.parse().map_err(|_| bad(t))?,
                big_endian: order.starts_with('0'),
                signed: order.ends_with('-'),
                factor: factor.parse().map_err(|_| bad(t))?,
                unit: unit.into(),
                receivers: receivers.trim().into(),
            };
            msgs.last_mut().ok_or("SG_ before BO_")?.signals.push(s);
        } else if let Some(rest) = t.strip_prefix("BA_ \"") {
            let (attr, rest) = rest.split_once('"').ok_or_else(|| bad(t))?;
            if let Some(rest) = rest.trim().strip_prefix("BO_ ") {
                let mut it = rest.trim_end_matches(';').split_whitespace();
                let id: u32 = it
                    .next()
                    .and_then(|x| x.parse().ok())
                    .ok_or_else(|| bad(t))?;
                let value = it.next().ok_or_else(|| bad(t))?.to_string();
                attrs.push((attr.to_string(), id & 0x1FFF_FFFF, value));
            }
        }
    }
    Ok((msgs, attrs))
}

/// The bit positions of a signal, most significant first for Motorola,
/// least significant first for Intel.
fn positions(s: &Sig) -> Vec<usize> {
    let mut v = Vec::with_capacity(s.len);
    let mut pos = s.start;
    for _ in 0..s.len {
        v.push(pos);
        if s.big_endian {
            pos = if pos.is_multiple_of(8) {
                pos + 15
            } else {
                pos - 1
            };
        } else {
            pos += 1;
        }
    }
    v
}

fn extract(data: &[u8], s: &Sig) -> i64 {
    let bit = |p: usize| (data[p / 8] >> (p % 8) & 1) as u64;
    let mut v: u64 = 0;
    let ps = positions(s);
    if s.big_endian {
        for p in ps {
            v = v << 1 | bit(p);
        }
    } else {
        for (i, p) in ps.into_iter().enumerate() {
            v |= bit(p) << i;
        }
    }
    if s.signed && v >> (s.len - 1) & 1 != 0 {
        v as i64 - (1i64 << s.len)
    } else {
        v as i64
    }
}

fn ensure(ok: bool, what: impl FnOnce() -> String) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(what())
    }
}

/// What the codec puts in the signal `field` of a frame.
#[allow(clippy::too_many_arguments)]
fn expected(
    field: &str,
    kind: MessageKind,
    status: bool,
    frame: &WireFrame,
    counter: u8,
    s: &SensorSample,
    c: &CurrentCommand,
    st: &Status,
) -> Result<(i64, bool), String> {
    let flags = if status {
        st.flags as u16
    } else if kind == MessageKind::Sensor {
        s.flags
    } else {
        c.flags
    };
    let flag = |b: u16| -> Result<(i64, bool), String> { Ok(((flags & b != 0) as i64, false)) };
    Ok(match (kind, field) {
        (_, "CRC") => (frame.data[0] as i64, false),
        (_, "Counter") => (counter as i64, false),
        (_, f) if f.starts_with("Rsv") => (0, false),
        (MessageKind::Sensor, "END") => flag(sample_flags::END)?,
        (MessageKind::Sensor, "FAULT") => flag(sample_flags::FAULT)?,
        (MessageKind::Sensor, "AMP_OFF") => flag(sample_flags::AMP_OFF)?,
        (MessageKind::Command, "READY") => flag(command_flags::READY)?,
        (MessageKind::Command, "ENABLE") => flag(command_flags::ENABLE)?,
        (MessageKind::Command, "FAULT") => flag(command_flags::FAULT)?,
        (_, "State") if status => (st.state as i64, false),
        (_, "Rejected") if status => (st.rejected as i64, false),
        (_, "Tick16") if status => (st.tick16 as i64, false),
        (MessageKind::Sensor, "TickNibble") => ((s.tick & 0xF) as i64, false),
        (MessageKind::Command, "TickNibble") => ((c.answers_tick & 0xF) as i64, false),
        (MessageKind::Sensor, "Tick16") => ((s.tick & 0xFFFF) as i64, false),
        (MessageKind::Command, "Tick16") => ((c.answers_tick & 0xFFFF) as i64, false),
        (MessageKind::Sensor, f) => {
            let a = AXIS_NAMES
                .iter()
                .position(|x| *x == f)
                .ok_or(format!("unknown sensor signal {f}"))?;
            (s.adc_counts[a] as i64, true)
        }
        (MessageKind::Command, f) => {
            let f = f.strip_prefix("I_").ok_or(format!("unknown signal {f}"))?;
            let (axis, side) = f.split_at(f.len() - 1);
            let a = AXIS_NAMES
                .iter()
                .position(|x| *x == axis)
                .ok_or(format!("unknown axis in {f}"))?;
            let k = 2 * a
                + match side {
                    "p" => 0,
                    "n" => 1,
                    _ => return Err(format!("coil side of {f}")),
                };
            (c.coil_counts[k] as i64, false)
        }
    })
}

/// Checks a DBC against a profile and the codec: the frames (ids, kind,
/// lengths, senders, frame format, E2E data ids), every bit covered once,
/// byte order, signedness, factors and units, and the values of every
/// signal in encoded frames.
fn check(e: &Expect, dbc: &str) -> Result<(), String> {
    let (msgs, attrs) = parse_dbc(dbc)?;
    let attr = |name: &str, id: CanId| {
        attrs
            .iter()
            .find(|(a, i, _)| a == name && *i == id.raw())
            .map(|(_, _, v)| v.clone())
    };
    // (layout, kind, slot, status frame?)
    let mut want = Vec::new();
    for l in e.layouts {
        for kind in [MessageKind::Sensor, MessageKind::Command] {
            for k in 0..l.frames(kind) {
                want.push((l, kind, k, false));
            }
            if e.status {
                want.push((l, kind, l.frames(kind), true));
            }
        }
    }
    ensure(msgs.len() == want.len(), || {
        format!(
            "{} BO_ in the DBC, the profile has {} frames",
            msgs.len(),
            want.len()
        )
    })?;
    for (l, kind, slot, status) in want {
        let id = if status {
            l.status_id(kind)
        } else {
            l.frame_id(kind, slot)
        };
        let m = msgs
            .iter()
            .find(|m| m.id == id)
            .ok_or(format!("no BO_ for {} frame {slot} (id {id})", kind.name()))?;
        let len = if status {
            amb_signals::can::STATUS_LEN
        } else {
            l.frame_len(kind)
        };
        ensure(m.len == len, || {
            format!("{}: length {} (codec {len})", m.name, m.len)
        })?;
        let (tx, rx) = match kind {
            MessageKind::Sensor => (e.board_node, "AMB_CTRL"),
            MessageKind::Command => ("AMB_CTRL", e.board_node),
        };
        ensure(m.sender == tx, || {
            format!("{}: sender {}", m.name, m.sender)
        })?;
        let ff = attr("VFrameFormat", id).unwrap_or_else(|| "0".into());
        let want_ff = match (l.fd, id.is_extended()) {
            (false, false) => "0",
            (false, true) => "1",
            (true, false) => "14",
            (true, true) => "15",
        };
        ensure(ff == want_ff, || {
            format!("{}: VFrameFormat {ff}, want {want_ff}", m.name)
        })?;
        let did = if status {
            l.status_data_id(kind)
        } else {
            l.data_id(kind, slot)
        };
        let got = attr("AMB_E2E_DataID", id).ok_or(format!("{}: no AMB_E2E_DataID", m.name))?;
        ensure(got == did.to_string(), || {
            format!("{}: AMB_E2E_DataID {got}, codec {did}", m.name)
        })?;
        let mut cover = vec![0u8; len * 8];
        for s in &m.signals {
            ensure(s.big_endian == l.big_endian, || {
                format!(
                    "{}: byte order @{} but the profile says {}",
                    s.name,
                    if s.big_endian { 0 } else { 1 },
                    if l.big_endian { "big" } else { "little" }
                )
            })?;
            ensure(s.receivers == rx, || {
                format!("{}: receivers {}", s.name, s.receivers)
            })?;
            for b in positions(s) {
                ensure(b < len * 8, || format!("{} runs past the frame", s.name))?;
                cover[b] += 1;
            }
        }
        for (b, n) in cover.iter().enumerate() {
            ensure(*n == 1, || format!("{}: bit {b} covered {n} times", m.name))?;
        }
        // Each flag alone, then all flags the wire carries.
        for round in 0..5u32 {
            let s = SensorSample {
                tick: 0x0003_8421 + round,
                flags: [
                    0,
                    sample_flags::END,
                    sample_flags::FAULT,
                    sample_flags::AMP_OFF,
                    SAMPLE_FLAGS_ON_WIRE,
                ][round as usize],
                adc_counts: [-12_345, 23_456, -1, 32_767, -32_768],
            };
            let c = CurrentCommand {
                answers_tick: 0x0005_F00D + round,
                flags: [
                    0,
                    command_flags::READY,
                    command_flags::ENABLE,
                    command_flags::FAULT,
                    COMMAND_FLAGS_ON_WIRE,
                ][round as usize],
                coil_counts: [
                    1, 258, 515, 772, 1029, 40_000, 50_001, 60_002, 65_535, 12_345,
                ],
            };
            let st = Status {
                state: 1 + (round % 4) as u8,
                flags: [0, 1, 2, 4, 0][round as usize],
                rejected: 0x1234 + round as u16,
                tick16: 0xBEE0 + round as u16,
            };
            let counter = 11 - round as u8;
            let frame = if status {
                let mut tx = E2eTx::new(l.status_data_id(kind));
                for _ in 0..counter {
                    encode_status(l, kind, &mut tx, &st);
                }
                encode_status(l, kind, &mut tx, &st)
            } else {
                let g = match kind {
                    MessageKind::Sensor => Encoder::<SensorSample>::new(l)
                        .unwrap()
                        .encode_with_counter(&s, counter),
                    MessageKind::Command => Encoder::<CurrentCommand>::new(l)
                        .unwrap()
                        .encode_with_counter(&c, counter),
                };
                g.as_slice()[slot]
            };
            ensure(frame.id == id, || {
                format!("{}: codec id {}", m.name, frame.id)
            })?;
            for sg in &m.signals {
                let (prefix, field) = sg
                    .name
                    .split_once('_')
                    .ok_or(format!("signal name {}", sg.name))?;
                ensure(m.name.ends_with(prefix), || {
                    format!("signal {} in {}", sg.name, m.name)
                })?;
                let (w, signed) = expected(field, kind, status, &frame, counter, &s, &c, &st)?;
                ensure(sg.signed == signed, || format!("{}: signedness", sg.name))?;
                let got = extract(frame.payload(), sg);
                ensure(got == w, || {
                    format!(
                        "{} in {} (round {round}): DBC reads {got}, codec wrote {w}",
                        sg.name, m.name
                    )
                })?;
                let (f, u) = if status {
                    (1.0, "")
                } else if AXIS_NAMES.contains(&field) {
                    (e.scaling.sensor_m_per_count, "m")
                } else if field.starts_with("I_") {
                    (e.scaling.current_a_per_count, "A")
                } else {
                    (1.0, "")
                };
                ensure(
                    (sg.factor - f).abs() <= 1e-12 * f.abs() && sg.unit == u,
                    || {
                        format!(
                            "{}: factor {} \"{}\", profile {f} \"{u}\"",
                            sg.name, sg.factor, sg.unit
                        )
                    },
                )?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The shipped profiles' DBC files match the codec; a DBC that
    //! disagrees with its profile fails the check.
    use super::*;
    use amb_config::board::parse;
    use std::path::{Path, PathBuf};

    fn boards_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/boards")
    }

    /// (path, profile text, DBC text) of every shipped profile.
    fn shipped() -> Vec<(String, String, String)> {
        let mut v = Vec::new();
        for e in std::fs::read_dir(boards_dir()).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let toml = std::fs::read_to_string(&p).unwrap();
                let dbc = std::fs::read_to_string(p.with_extension("dbc"))
                    .unwrap_or_else(|_| panic!("{} has no .dbc beside it", p.display()));
                v.push((p.display().to_string(), toml, dbc));
            }
        }
        v.sort();
        assert!(v.len() >= 2, "at least two board profiles");
        v
    }

    #[test]
    fn the_codec_dbc_matches_the_codec() {
        let dbc = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/can/amb.dbc"),
        )
        .unwrap();
        let scaling = Scaling {
            sensor_m_per_count: 1e-7,
            current_a_per_count: 1e-3,
        };
        check_codec_dbc(scaling, &dbc).unwrap_or_else(|e| panic!("configs/can/amb.dbc: {e}"));
        // A board's DBC is not the codec's.
        let (_, _, board_dbc) = shipped().into_iter().next().unwrap();
        assert!(check_codec_dbc(scaling, &board_dbc).is_err());
    }

    #[test]
    fn profile_dbcs_match_the_codec() {
        for (path, toml, dbc) in shipped() {
            let p = parse(&toml, &path).unwrap_or_else(|e| panic!("{path}: {e}"));
            check_dbc(&p, &dbc).unwrap_or_else(|e| panic!("{path} vs its DBC: {e}"));
        }
    }

    #[test]
    fn a_dbc_that_disagrees_with_its_profile_fails_the_check() {
        let (path, toml, dbc) = shipped()
            .into_iter()
            .find(|(p, _, _)| p.ends_with("amb-ref-fd.toml"))
            .unwrap();
        let p = parse(&toml, &path).unwrap();
        // Byte order flipped in the profile.
        let le = parse(
            &toml.replace("byte_order = \"big\"", "byte_order = \"little\""),
            &path,
        )
        .unwrap();
        let e = check_dbc(&le, &dbc).unwrap_err().0;
        assert!(e.contains("byte order"), "{e}");
        // Another scaling in the profile.
        let sc = parse(
            &toml.replace("sensor_m_per_count = 5e-8", "sensor_m_per_count = 1e-7"),
            &path,
        )
        .unwrap();
        assert!(check_dbc(&sc, &dbc).unwrap_err().0.contains("factor"));
        // Another id in the DBC.
        let moved = dbc.replacen("BO_ 2364604672 ", "BO_ 2364604680 ", 1);
        assert!(check_dbc(&p, &moved).unwrap_err().0.contains("no BO_"));
        // A signal one bit off.
        let off = dbc.replacen("SensFD_x1 : 39|16@0-", "SensFD_x1 : 38|16@0-", 1);
        assert!(check_dbc(&p, &off).is_err());
        // The classic DBC does not describe the FD profile.
        let (_, _, classic_dbc) = shipped()
            .into_iter()
            .find(|(p, _, _)| p.ends_with("amb-ref-classic.toml"))
            .unwrap();
        assert!(check_dbc(&p, &classic_dbc).is_err());
    }
}
