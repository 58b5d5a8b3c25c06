//! `configs/can/amb.dbc` read by a third-party tool: cantools (pinned in
//! `hil/install-deps`, in the venv `hil/.cache/py`) decodes frames that
//! `amb_signals::can` encoded, for both presets (classic CAN and CAN FD),
//! every message (samples, commands, the board status and the controller
//! heartbeat), and every signal must come out as the value the codec put
//! in: ADC counts times 1e-7 m, coil counts times 1e-3 A, the flags, the
//! tick, the counter and the CRC byte.
use std::collections::BTreeMap;
use std::process::Command;

use amb_integration_tests::{root, run_with_stdin};
use amb_signals::can::{encode_status, CanLayout, Encoder, MessageKind, Status, WireFrame};
use amb_signals::e2e::E2eTx;
use amb_signals::{command_flags, sample_flags, CurrentCommand, SensorSample};
use serde_json::{json, Value};

const AXES: [&str; 5] = ["x1", "y1", "x2", "y2", "z"];

fn python() -> std::path::PathBuf {
    let p = root().join("hil/.cache/py/bin/python");
    assert!(
        p.exists(),
        "{} missing: run hil/install-deps (it makes the venv with cantools)",
        p.display()
    );
    p
}

/// What the codec put into a frame, by signal name (without the message
/// prefix).
struct Truth {
    frame: WireFrame,
    /// Which message (a classic message is several frames).
    group: usize,
    values: BTreeMap<String, f64>,
}

/// The sensor sample's flag signals, in the order of the status frame's
/// bits.
const SAMPLE_FLAGS: [(&str, u16); 3] = [
    ("END", sample_flags::END),
    ("FAULT", sample_flags::FAULT),
    ("AMP_OFF", sample_flags::AMP_OFF),
];

/// The current command's flag signals, in the order of the status frame's
/// bits.
const COMMAND_FLAGS: [(&str, u16); 3] = [
    ("READY", command_flags::READY),
    ("ENABLE", command_flags::ENABLE),
    ("FAULT", command_flags::FAULT),
];

/// The first frame's signals: the 16-bit tick and each flag as 0 or 1.
fn flag_head(
    tick16: u16,
    flags: u16,
    names: &[(&'static str, u16); 3],
) -> Vec<(&'static str, f64)> {
    let mut head = vec![("Tick16", f64::from(tick16))];
    head.extend(
        names
            .iter()
            .map(|(n, f)| (*n, f64::from(u8::from(flags & f != 0)))),
    );
    head
}

/// Pushes the frames of one message as message `group` (then counts it):
/// every frame carries its CRC byte, the counter and `every`; the first
/// frame also `head`, the later ones the low nibble of `head`'s tick.
fn push_message(
    out: &mut Vec<Truth>,
    group: &mut usize,
    frames: &[WireFrame],
    counter: u8,
    head: &[(&str, f64)],
    every: &[(String, f64)],
) {
    for (slot, f) in frames.iter().enumerate() {
        let mut v: BTreeMap<String, f64> = every.iter().cloned().collect();
        v.insert("CRC".into(), f64::from(f.payload()[0]));
        v.insert("Counter".into(), f64::from(counter));
        if slot == 0 {
            v.extend(head.iter().map(|(k, x)| ((*k).to_string(), *x)));
        } else {
            // Later classic frames carry the tick's low nibble.
            let tick16 = head.iter().find(|(k, _)| *k == "Tick16").unwrap().1;
            v.insert("TickNibble".into(), (tick16 as u32 & 0xF) as f64);
        }
        out.push(Truth {
            frame: *f,
            group: *group,
            values: v,
        });
    }
    *group += 1;
}

fn frames() -> Vec<Truth> {
    let mut out = Vec::new();
    let mut group = 0;
    for (round, layout) in [CanLayout::CLASSIC, CanLayout::FD].iter().enumerate() {
        for k in 0..3u32 {
            let counter = (3 * k + round as u32) as u8 % 15;
            let s = SensorSample {
                tick: 0x0001_2345 + 977 * k,
                flags: [sample_flags::END, sample_flags::AMP_OFF, 0][k as usize],
                adc_counts: [-12_345, 23_456, -1, 32_767, -32_768],
            };
            let c = CurrentCommand {
                answers_tick: 0x0004_0000 + 31 * k,
                flags: [
                    command_flags::ENABLE,
                    command_flags::READY,
                    command_flags::FAULT,
                ][k as usize],
                coil_counts: [
                    1, 258, 515, 772, 1029, 40_000, 50_001, 60_002, 65_535, 12_345,
                ],
            };
            let g = Encoder::<SensorSample>::new(layout)
                .unwrap()
                .encode_with_counter(&s, counter);
            let head = flag_head(s.tick as u16, s.flags, &SAMPLE_FLAGS);
            let adc: Vec<_> = AXES
                .iter()
                .zip(s.adc_counts)
                .map(|(a, n)| ((*a).to_string(), f64::from(n) * 1e-7))
                .collect();
            push_message(&mut out, &mut group, g.as_slice(), counter, &head, &adc);
            let g = Encoder::<CurrentCommand>::new(layout)
                .unwrap()
                .encode_with_counter(&c, counter);
            let head = flag_head(c.answers_tick as u16, c.flags, &COMMAND_FLAGS);
            let coils: Vec<_> = c
                .coil_counts
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    let side = if i % 2 == 0 { "p" } else { "n" };
                    (format!("I_{}{side}", AXES[i / 2]), f64::from(*n) * 1e-3)
                })
                .collect();
            push_message(&mut out, &mut group, g.as_slice(), counter, &head, &coils);
            for kind in [MessageKind::Sensor, MessageKind::Command] {
                let st = Status {
                    state: 1 + k as u8,
                    flags: [1, 2, 4][k as usize],
                    rejected: 0x1234 + k as u16,
                    tick16: 0xBEE0 + k as u16,
                };
                let mut tx = E2eTx::new(layout.status_data_id(kind));
                for _ in 0..counter {
                    encode_status(layout, kind, &mut tx, &st);
                }
                let f = encode_status(layout, kind, &mut tx, &st);
                // The status frame carries the message's flags as bits 0-2.
                let names = match kind {
                    MessageKind::Sensor => SAMPLE_FLAGS,
                    MessageKind::Command => COMMAND_FLAGS,
                };
                let mut head: Vec<_> = names
                    .iter()
                    .enumerate()
                    .map(|(b, (n, _))| (*n, f64::from((st.flags >> b) & 1)))
                    .collect();
                head.push(("State", f64::from(st.state)));
                head.push(("Rejected", f64::from(st.rejected)));
                head.push(("Tick16", f64::from(st.tick16)));
                push_message(&mut out, &mut group, &[f], counter, &head, &[]);
            }
        }
    }
    out
}

#[test]
fn cantools_reads_every_frame_of_the_codec_as_the_codec_wrote_it() {
    let truth = frames();
    let req = json!({
        "dbc": root().join("configs/can/amb.dbc"),
        "frames": truth.iter().map(|t| {
            let hex: String = t.frame.payload().iter().map(|b| format!("{b:02x}")).collect();
            json!({"id": t.frame.id.raw(), "data": hex})
        }).collect::<Vec<_>>(),
    });
    let out = run_with_stdin(
        Command::new(python()).arg(root().join("tests/checkers/cantools_decode.py")),
        req.to_string().as_bytes(),
    );
    assert!(
        out.status.success(),
        "cantools: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let decoded: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(decoded.len(), truth.len());
    let mut messages = std::collections::BTreeSet::new();
    let mut seen: BTreeMap<usize, std::collections::BTreeSet<String>> = BTreeMap::new();
    for (t, d) in truth.iter().zip(&decoded) {
        let name = d["name"].as_str().unwrap();
        messages.insert(name.to_string());
        assert_eq!(d["is_fd"], t.frame.fd, "{name}: FD flag");
        let sigs = d["signals"].as_object().unwrap();
        for (full, got) in sigs {
            let (_, field) = full.split_once('_').unwrap();
            let got = got.as_f64().unwrap();
            let want = if field.starts_with("Rsv") {
                0.0
            } else {
                *t.values.get(field).unwrap_or_else(|| {
                    panic!("{name}: cantools has {full}, the codec has no {field}")
                })
            };
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{name}.{full}: cantools {got}, codec {want}"
            );
        }
        for full in sigs.keys() {
            let field = full.split_once('_').unwrap().1.to_string();
            seen.entry(t.group).or_default().insert(field);
        }
    }
    // Every field the codec wrote is a signal of one of its message's frames.
    for t in &truth {
        for field in t.values.keys() {
            assert!(
                seen[&t.group].contains(field),
                "message {}: no signal for {field}",
                t.group
            );
        }
    }
    // Every message of the DBC was seen: 2 + 4 + 2 classic, 1 + 1 + 2 FD.
    assert_eq!(messages.len(), 12, "{messages:?}");
}
