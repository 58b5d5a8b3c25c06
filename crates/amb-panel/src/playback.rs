//! Playing a recording (`amb panel --file REC.mf4`): the trace and the
//! events of an MDF4 file written by the plant (`--record`, or a drop log),
//! sent to a browser as a live run's messages, from a position the page's
//! time slider sets.
use std::path::Path;

use serde_json::{json, Value};

use amb_signals::{AXES, AXIS_NAMES, COILS};
use amb_tap::{Event, EventKind, EventSource, Histogram};

use crate::hub::{event_json, hist_json};

/// A recording loaded for playback.
pub struct Recording {
    /// Plant time per row, s.
    pub time_s: Vec<f64>,
    /// Tick per row.
    pub tick: Vec<u64>,
    /// Displacement per axis per row, m.
    pub disp_m: Vec<[f64; AXES]>,
    /// Coil currents per row, A.
    pub coil_a: Vec<[f64; COILS]>,
    /// Contact forces per row, N.
    pub tdb_force_n: Vec<[f64; 3]>,
    /// Amplifiers off per row.
    pub amplifiers_off: Vec<bool>,
    /// The events.
    pub events: Vec<Value>,
    /// Rows per second of plant time, Hz.
    pub rate_hz: f64,
    /// Radial and axial touchdown clearance from the header, m (NaN if
    /// the header does not say).
    pub clearance_m: [f64; 2],
    /// Wake-up and loop latency over the whole recording.
    pub hist: [Histogram; 2],
    /// The header's comment.
    pub comment: String,
}

/// The recording could not be played.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct PlaybackError {
    /// The file.
    pub path: String,
    /// What is wrong.
    pub reason: String,
}

/// `key=value` in a header comment.
fn header_value(comment: &str, key: &str) -> f64 {
    comment
        .split([';', ' ', ','])
        .filter_map(|t| t.trim().strip_prefix(key)?.strip_prefix('='))
        .find_map(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

impl Recording {
    /// Loads `path`.
    pub fn load(path: &Path) -> Result<Self, PlaybackError> {
        let err = |reason: String| PlaybackError {
            path: path.display().to_string(),
            reason,
        };
        let rec = amb_mdf::read(path).map_err(|e| err(e.to_string()))?;
        let trace = rec
            .groups
            .iter()
            .find(|g| g.name == "trace")
            .ok_or_else(|| err("no channel group \"trace\": not a recording of the plant (amb hil --record, or a drop log)".into()))?;
        let col = |name: &str| -> Result<&Vec<f64>, PlaybackError> {
            trace
                .channels
                .iter()
                .find(|c| c.name == name)
                .map(|c| &c.values)
                .ok_or_else(|| err(format!("the trace has no channel {name}")))
        };
        let time_s = col("time_s")?.clone();
        let n = time_s.len();
        let tick = col("tick")?.iter().map(|x| *x as u64).collect();
        let mut disp_m = vec![[0.0; AXES]; n];
        for (a, name) in AXIS_NAMES.iter().enumerate() {
            for (row, x) in disp_m.iter_mut().zip(col(&format!("disp_{name}_m"))?) {
                row[a] = *x;
            }
        }
        let mut coil_a = vec![[0.0; COILS]; n];
        for (a, name) in AXIS_NAMES.iter().enumerate() {
            for (s, sign) in ["pos", "neg"].iter().enumerate() {
                for (row, x) in coil_a
                    .iter_mut()
                    .zip(col(&format!("coil_{name}_{sign}_a"))?)
                {
                    row[2 * a + s] = *x;
                }
            }
        }
        let mut tdb_force_n = vec![[0.0; 3]; n];
        for (i, name) in ["tdb1", "tdb2", "tdb_axial"].iter().enumerate() {
            for (row, x) in tdb_force_n
                .iter_mut()
                .zip(col(&format!("{name}_normal_force_n"))?)
            {
                row[i] = *x;
            }
        }
        let amplifiers_off = col("amplifiers_off_flag")?
            .iter()
            .map(|x| *x != 0.0)
            .collect();
        let mut hist = [Histogram::default(); 2];
        for (h, name) in hist
            .iter_mut()
            .zip(["wall_wakeup_latency_ns", "wall_loop_latency_ns"])
        {
            for x in col(name)?.iter().skip(1).filter(|x| **x > 0.0) {
                h.record_ns(*x as u64);
            }
        }
        let mut events = Vec::new();
        if let Some(g) = rec.groups.iter().find(|g| g.name == "events") {
            let ch = |name: &str| {
                g.channels
                    .iter()
                    .find(|c| c.name == name)
                    .map(|c| &c.values)
            };
            if let (Some(t), Some(k), Some(kind), Some(src), Some(old), Some(new)) = (
                ch("time_s"),
                ch("tick"),
                ch("kind"),
                ch("source"),
                ch("old"),
                ch("new"),
            ) {
                for i in 0..t.len() {
                    let kind = EventKind::from_code(kind[i] as u32).unwrap_or(EventKind::Fault);
                    let source = match src[i] as u32 {
                        1 => EventSource::Ctrl,
                        2 => EventSource::Panel,
                        _ => EventSource::Plant,
                    };
                    let mut e = Event::new(source, kind, k[i] as u64, t[i], kind.name());
                    e.old = old[i];
                    e.new = new[i];
                    events.push(event_json(&e));
                }
            }
        }
        let rate_hz = if n > 1 && time_s[n - 1] > time_s[0] {
            (n - 1) as f64 / (time_s[n - 1] - time_s[0])
        } else {
            f64::NAN
        };
        Ok(Self {
            clearance_m: [
                header_value(&rec.header_comment, "radial_clearance_m"),
                header_value(&rec.header_comment, "axial_clearance_m"),
            ],
            comment: rec.header_comment,
            time_s,
            tick,
            disp_m,
            coil_a,
            tdb_force_n,
            amplifiers_off,
            events,
            rate_hz,
            hist,
        })
    }

    /// Plant time of the first and the last row, s.
    pub fn span_s(&self) -> (f64, f64) {
        (
            self.time_s.first().copied().unwrap_or(0.0),
            self.time_s.last().copied().unwrap_or(0.0),
        )
    }

    /// The first row at or after plant time `t_s`.
    pub fn index_at(&self, t_s: f64) -> usize {
        self.time_s.partition_point(|x| *x < t_s)
    }

    /// A `plant` message with every `step`-th row of `from..to`.
    pub fn rows_json(&self, from: usize, to: usize, step: usize) -> Value {
        let to = to.min(self.time_s.len());
        let rows: Vec<Value> = (from..to)
            .step_by(step.max(1))
            .map(|i| {
                let contact = self.tdb_force_n[i].iter().any(|x| *x > 0.0);
                json!({
                    "tick": self.tick[i],
                    "time_s": self.time_s[i],
                    "disp_m": self.disp_m[i],
                    "coil_a": self.coil_a[i],
                    "tdb_force_n": self.tdb_force_n[i],
                    "amplifiers_off": self.amplifiers_off[i],
                    "contact": contact,
                })
            })
            .collect();
        let last = to
            .saturating_sub(1)
            .min(self.time_s.len().saturating_sub(1));
        let mut m = json!({"type": "plant", "rows": rows});
        if !self.time_s.is_empty() {
            m["state"] = json!({
                "levitated": !self.amplifiers_off[last] && !self.tdb_force_n[last].iter().any(|x| *x > 0.0),
                "amplifiers_off": self.amplifiers_off[last],
                "contact": self.tdb_force_n[last].iter().any(|x| *x > 0.0),
            });
            m["counters"] = json!({"steps": last + 1, "events": self.events.len()});
            m["hist"] = json!({"wakeup_us": hist_json(&self.hist[0]), "loop_latency_us": hist_json(&self.hist[1])});
        }
        m
    }
}
