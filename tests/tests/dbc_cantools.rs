//! `configs/can/amb.dbc` read by a third-party tool: cantools (pinned in
//! `hil/install-deps`, in the venv `hil/.cache/py`) decodes frames that
//! `amb_signals::can` encoded, for both presets (classic CAN and CAN FD),
//! every message (samples, commands, the board status and the controller
//! heartbeat), and every signal must come out as the value the codec put
//! in: ADC counts times 1e-7 m, coil counts times 1e-3 A, the flags, the
//! tick, the counter and the CRC byte.
use std::collections::BTreeMap;
use std::io::Write;
use std::process::{Command, Stdio};

use amb_integration_tests::root;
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

fn bit(flags: u16, f: u16) -> f64 {
    f64::from(u8::from(flags & f != 0))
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
            for (slot, f) in g.as_slice().iter().enumerate() {
                let mut v = BTreeMap::new();
                v.insert("CRC".into(), f64::from(f.payload()[0]));
                v.insert("Counter".into(), f64::from(counter));
                if slot == 0 {
                    v.insert("Tick16".into(), f64::from(s.tick as u16));
                    v.insert("END".into(), bit(s.flags, sample_flags::END));
                    v.insert("FAULT".into(), bit(s.flags, sample_flags::FAULT));
                    v.insert("AMP_OFF".into(), bit(s.flags, sample_flags::AMP_OFF));
                }
                for (a, n) in AXES.iter().zip(s.adc_counts) {
                    v.insert((*a).into(), f64::from(n) * 1e-7);
                }
                out.push(Truth {
                    frame: *f,
                    group,
                    values: v,
                });
            }
            group += 1;
            let g = Encoder::<CurrentCommand>::new(layout)
                .unwrap()
                .encode_with_counter(&c, counter);
            for (slot, f) in g.as_slice().iter().enumerate() {
                let mut v = BTreeMap::new();
                v.insert("CRC".into(), f64::from(f.payload()[0]));
                v.insert("Counter".into(), f64::from(counter));
                if slot == 0 {
                    v.insert("Tick16".into(), f64::from(c.answers_tick as u16));
                    v.insert("READY".into(), bit(c.flags, command_flags::READY));
                    v.insert("ENABLE".into(), bit(c.flags, command_flags::ENABLE));
                    v.insert("FAULT".into(), bit(c.flags, command_flags::FAULT));
                }
                for (i, n) in c.coil_counts.iter().enumerate() {
                    let name = format!("I_{}{}", AXES[i / 2], if i % 2 == 0 { "p" } else { "n" });
                    v.insert(name, f64::from(*n) * 1e-3);
                }
                out.push(Truth {
                    frame: *f,
                    group,
                    values: v,
                });
            }
            group += 1;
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
                let names: [&str; 3] = match kind {
                    MessageKind::Sensor => ["END", "FAULT", "AMP_OFF"],
                    MessageKind::Command => ["READY", "ENABLE", "FAULT"],
                };
                let mut v = BTreeMap::new();
                v.insert("CRC".into(), f64::from(f.payload()[0]));
                v.insert("Counter".into(), f64::from(counter));
                for (b, n) in names.iter().enumerate() {
                    v.insert((*n).into(), f64::from((st.flags >> b) & 1));
                }
                v.insert("State".into(), f64::from(st.state));
                v.insert("Rejected".into(), f64::from(st.rejected));
                v.insert("Tick16".into(), f64::from(st.tick16));
                out.push(Truth {
                    frame: f,
                    group,
                    values: v,
                });
                group += 1;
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
    let mut child = Command::new(python())
        .arg(root().join("tests/checkers/cantools_decode.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(req.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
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
