//! The panel's state: the newest telemetry of the plant and the
//! controller, the rows not yet sent to the browsers, the event log, the
//! live parameter set; and what is built from it: the page's JSON
//! messages and the Prometheus text of `/metrics`.
use std::collections::VecDeque;
use std::fmt::Write as _;

use serde_json::{json, Value};

use amb_signals::AXIS_NAMES;
use amb_tap::telemetry::{plant_flags, CTRL_STATES};
use amb_tap::tune::TuneValue;
use amb_tap::{CtrlTelemetry, Event, Histogram, PlantTelemetry, HIST_LE_US};

/// Events the log keeps.
pub const EVENT_LOG: usize = 500;
/// Rows kept for the next batch (older ones are dropped, counted).
pub const PENDING_ROWS: usize = 8192;

/// An event as the page shows it.
pub fn event_json(e: &Event) -> Value {
    let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let key = e.key();
    json!({
        "type": "event",
        "source": e.source().name(),
        "tick": e.tick,
        "time_s": e.time_s,
        "kind": e.kind().map_or("unknown", |k| k.name()),
        "text": e.text(),
        "key": if key.is_empty() { Value::Null } else { json!(key) },
        "old": num(e.old),
        "new": num(e.new),
    })
}

/// A plant row as the page draws it.
pub fn row_json(t: &PlantTelemetry) -> Value {
    json!({
        "tick": t.tick,
        "time_s": t.time_s,
        "disp_m": t.disp_m,
        "coil_a": t.coil_a,
        "tdb_force_n": t.tdb_force_n,
        "amplifiers_off": t.flags & plant_flags::AMPLIFIERS_OFF != 0,
        "contact": t.flags & plant_flags::CONTACT != 0,
    })
}

/// A histogram as the page draws it: cumulative counts per `le` (µs;
/// `null` is +Inf).
pub fn hist_json(h: &Histogram) -> Value {
    let mut le: Vec<Value> = HIST_LE_US.iter().map(|x| json!(x)).collect();
    le.push(Value::Null);
    json!({"le": le, "counts": h.cumulative().to_vec()})
}

/// Everything the panel knows.
#[derive(Default)]
pub struct Hub {
    /// The instance (or the file) shown.
    pub instance: String,
    /// The newest plant message.
    pub plant: Option<PlantTelemetry>,
    /// The newest controller message.
    pub ctrl: Option<CtrlTelemetry>,
    /// Plant rows not yet sent.
    pub pending: Vec<PlantTelemetry>,
    /// Rows dropped because no batch took them in time.
    pub pending_dropped: u64,
    /// The event log, newest last.
    pub events: VecDeque<Value>,
    /// Events not yet sent.
    pub pending_events: Vec<Value>,
    /// The live parameter set, with units and ranges.
    pub params: Vec<TuneValue>,
    /// `params` changed since the last batch.
    pub params_changed: bool,
    /// Telemetry messages lost on the way (gaps in sequence numbers) per
    /// stream: plant, ctrl, events.
    pub lost: [u64; 3],
    /// Messages received per stream.
    pub received: [u64; 3],
    /// Browsers connected.
    pub clients: u64,
    /// The plant's final message came.
    pub run_ended: bool,
    /// The run-end note was sent.
    pub run_end_sent: bool,
}

impl Hub {
    /// Takes a plant message.
    pub fn plant(&mut self, t: PlantTelemetry) {
        if t.flags & plant_flags::FINAL != 0 {
            self.run_ended = true;
        } else if self.run_ended && t.seq == 0 {
            // A new run on the instance.
            self.run_ended = false;
            self.run_end_sent = false;
        }
        if self.pending.len() >= PENDING_ROWS {
            self.pending.remove(0);
            self.pending_dropped += 1;
        }
        self.pending.push(t);
        self.plant = Some(t);
    }

    /// Takes an event.
    pub fn event(&mut self, e: &Event) {
        let v = event_json(e);
        if self.events.len() >= EVENT_LOG {
            self.events.pop_front();
        }
        self.events.push_back(v.clone());
        self.pending_events.push(v);
    }

    /// The messages of one batch for every browser: the plant rows since
    /// the last batch with the counters and histograms, the controller's
    /// newest state, new events, changed parameters.
    pub fn batch(&mut self) -> Vec<String> {
        let mut out = Vec::new();
        if !self.pending.is_empty() {
            let rows: Vec<Value> = self.pending.iter().map(row_json).collect();
            self.pending.clear();
            let mut m = json!({"type": "plant", "rows": rows});
            if let Some(t) = &self.plant {
                self.plant_extras(&mut m, t);
            }
            out.push(m.to_string());
        }
        if let Some(c) = &self.ctrl {
            out.push(ctrl_json(c).to_string());
        }
        for e in self.pending_events.drain(..) {
            out.push(e.to_string());
        }
        if self.params_changed {
            self.params_changed = false;
            out.push(self.params_json().to_string());
        }
        if self.run_ended && !self.run_end_sent {
            self.run_end_sent = true;
            out.push(json!({"type": "run_end", "message": "the run ended; the panel shows its last state"}).to_string());
        }
        out
    }

    fn plant_extras(&self, m: &mut Value, t: &PlantTelemetry) {
        let c = &t.counters;
        let mut counters = serde_json::Map::new();
        for (k, v) in c.named() {
            counters.insert(k.into(), json!(v));
        }
        counters.insert("telemetry_lost".into(), json!(self.lost[0]));
        m["counters"] = Value::Object(counters);
        m["hist"] = json!({"wakeup_us": hist_json(&t.wakeup), "loop_latency_us": hist_json(&t.loop_latency)});
        m["state"] = json!({
            "levitated": t.flags & plant_flags::IN_BAND != 0,
            "amplifiers_off": t.flags & plant_flags::AMPLIFIERS_OFF != 0,
            "contact": t.flags & plant_flags::CONTACT != 0,
        });
    }

    /// The `params` message.
    pub fn params_json(&self) -> Value {
        let mut values = serde_json::Map::new();
        for p in &self.params {
            values.insert(p.key.clone(), json!(p.value));
        }
        json!({"type": "params", "values": values})
    }

    /// The tunables as `hello` lists them.
    pub fn tunables_json(&self) -> Value {
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        Value::Array(
            self.params
                .iter()
                .map(|p| json!({"key": p.key, "unit": p.unit, "min": num(p.min), "max": num(p.max), "value": p.value}))
                .collect(),
        )
    }

    /// What a browser that connects now is sent after `hello`: the event
    /// log, the newest state.
    pub fn welcome(&self) -> Vec<String> {
        let mut out: Vec<String> = self.events.iter().map(|e| e.to_string()).collect();
        if let Some(t) = &self.plant {
            let mut m = json!({"type": "plant", "rows": [row_json(t)]});
            self.plant_extras(&mut m, t);
            out.push(m.to_string());
        }
        if let Some(c) = &self.ctrl {
            out.push(ctrl_json(c).to_string());
        }
        out.push(self.params_json().to_string());
        out
    }

    /// The Prometheus text exposition of everything counted.
    pub fn metrics(&self) -> String {
        let inst = escape(&self.instance);
        let mut s = String::new();
        let counter = |s: &mut String, name: &str, help: &str, v: u64| {
            let _ = writeln!(s, "# HELP {name}_total {help}");
            let _ = writeln!(s, "# TYPE {name}_total counter");
            let _ = writeln!(s, "{name}_total{{instance=\"{inst}\"}} {v}");
        };
        if let Some(t) = &self.plant {
            for (k, v) in t.counters.named() {
                counter(
                    &mut s,
                    &format!("amb_plant_{k}"),
                    &format!("the plant's {}", k.replace('_', " ")),
                    v,
                );
            }
        }
        if let Some(c) = &self.ctrl {
            for (k, v) in c.counters.named() {
                counter(
                    &mut s,
                    &format!("amb_ctrl_{k}"),
                    &format!("the controller's {}", k.replace('_', " ")),
                    v,
                );
            }
        }
        for (i, stream) in ["plant", "ctrl", "events"].iter().enumerate() {
            counter(
                &mut s,
                &format!("amb_panel_{stream}_messages_lost"),
                &format!("{stream} telemetry messages the panel lost (sequence gaps)"),
                self.lost[i],
            );
            counter(
                &mut s,
                &format!("amb_panel_{stream}_messages_received"),
                &format!("{stream} telemetry messages the panel received"),
                self.received[i],
            );
        }
        let gauge = |s: &mut String, name: &str, help: &str, labels: &[(String, f64)]| {
            let _ = writeln!(s, "# HELP {name} {help}");
            let _ = writeln!(s, "# TYPE {name} gauge");
            for (l, v) in labels {
                let _ = writeln!(s, "{name}{{instance=\"{inst}\"{l}}} {}", num(*v));
            }
        };
        gauge(
            &mut s,
            "amb_panel_clients",
            "browsers connected",
            &[(String::new(), self.clients as f64)],
        );
        if let Some(t) = &self.plant {
            let axes: Vec<(String, f64)> = AXIS_NAMES
                .iter()
                .zip(t.disp_m)
                .map(|(a, x)| (format!(",axis=\"{a}\""), x))
                .collect();
            gauge(
                &mut s,
                "amb_plant_displacement_meters",
                "sensor displacement",
                &axes,
            );
            let f = |b| if t.flags & b != 0 { 1.0 } else { 0.0 };
            gauge(
                &mut s,
                "amb_plant_levitated",
                "1 if every axis is in its levitation band",
                &[(String::new(), f(plant_flags::IN_BAND))],
            );
            gauge(
                &mut s,
                "amb_plant_amplifiers_off",
                "1 if the amplifiers are off",
                &[(String::new(), f(plant_flags::AMPLIFIERS_OFF))],
            );
            gauge(
                &mut s,
                "amb_plant_contact",
                "1 if a touchdown bearing is in contact",
                &[(String::new(), f(plant_flags::CONTACT))],
            );
            gauge(
                &mut s,
                "amb_plant_run_ended",
                "1 once the run's final message came",
                &[(String::new(), f(plant_flags::FINAL))],
            );
            gauge(
                &mut s,
                "amb_plant_time_seconds",
                "plant time",
                &[(String::new(), t.time_s)],
            );
            histogram(
                &mut s,
                &inst,
                "amb_plant_wakeup_latency_seconds",
                "wake-up latency past each deadline",
                &t.wakeup,
            );
            histogram(
                &mut s,
                &inst,
                "amb_plant_loop_latency_seconds",
                "sample sent to its answer received",
                &t.loop_latency,
            );
        }
        if let Some(c) = &self.ctrl {
            let states: Vec<(String, f64)> = CTRL_STATES
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    (
                        format!(",state=\"{n}\""),
                        if i as u32 == c.state { 1.0 } else { 0.0 },
                    )
                })
                .collect();
            gauge(
                &mut s,
                "amb_ctrl_state",
                "the controller's supervisor state (1: in this state)",
                &states,
            );
        }
        s
    }
}

fn num(x: f64) -> String {
    if x.is_nan() {
        "NaN".into()
    } else if x.is_infinite() {
        if x > 0.0 {
            "+Inf".into()
        } else {
            "-Inf".into()
        }
    } else {
        format!("{x:e}")
    }
}

fn escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

fn histogram(s: &mut String, inst: &str, name: &str, help: &str, h: &Histogram) {
    let _ = writeln!(s, "# HELP {name} {help}");
    let _ = writeln!(s, "# TYPE {name} histogram");
    let cum = h.cumulative();
    for (le, c) in HIST_LE_US.iter().zip(cum) {
        let _ = writeln!(
            s,
            "{name}_bucket{{instance=\"{inst}\",le=\"{}\"}} {c}",
            num(le * 1e-6)
        );
    }
    let _ = writeln!(
        s,
        "{name}_bucket{{instance=\"{inst}\",le=\"+Inf\"}} {}",
        h.total()
    );
    let _ = writeln!(
        s,
        "{name}_sum{{instance=\"{inst}\"}} {}",
        num(h.sum_ns as f64 * 1e-9)
    );
    let _ = writeln!(s, "{name}_count{{instance=\"{inst}\"}} {}", h.total());
}

/// The controller's state as the page shows it.
pub fn ctrl_json(c: &CtrlTelemetry) -> Value {
    let mut counters = serde_json::Map::new();
    for (k, v) in c.counters.named() {
        counters.insert(k.into(), json!(v));
    }
    json!({
        "type": "ctrl",
        "tick": c.tick,
        "state": CTRL_STATES.get(c.state as usize).copied().unwrap_or("unknown"),
        "setpoint_m": c.setpoint_m,
        "control_a": c.control_a,
        "integral_a": c.integral_a,
        "bias_a": c.bias_a,
        "counters": counters,
    })
}
