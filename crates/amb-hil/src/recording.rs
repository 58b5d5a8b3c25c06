//! Recordings of the plant trace in ASAM MDF 4.1 ([`amb_mdf`]): every
//! trace column at full rate with its unit (the CSV's columns, the same
//! values), and the run's events as a second channel group.
//!
//! Why MDF4 and not Parquet: it is the measurement format of the field
//! (CANape, INCA, asammdf, MATLAB's Vehicle Network Toolbox read it), a
//! recording is written as a stream of fixed-size records with units and
//! value-to-text conversions per channel, and the writer is a few hundred
//! lines with no dependency, where Parquet would pull in the arrow stack.
use std::path::Path;

use amb_mdf::{ChannelSpec, DataType, GroupSpec, Header, MdfError, Writer};
use amb_tap::{Event, EventKind};

use crate::trace::{columns, row_values, ColumnType, TraceRow, COLUMNS};

/// Index of `time_s` among the trace columns (the recording's master).
const TIME_COLUMN: usize = 1;

fn data_type(k: ColumnType) -> DataType {
    match k {
        ColumnType::F64 => DataType::F64,
        ColumnType::Int { bits, signed } => match (bits, signed) {
            (8, false) => DataType::U8,
            (8, true) => DataType::I8,
            (16, false) => DataType::U16,
            (16, true) => DataType::I16,
            (32, false) => DataType::U32,
            (32, true) => DataType::I32,
            (64, false) => DataType::U64,
            _ => DataType::I64,
        },
    }
}

fn channel(name: &str, unit: &str, comment: &str, t: DataType) -> ChannelSpec {
    ChannelSpec {
        name: name.into(),
        unit: unit.into(),
        comment: comment.into(),
        data_type: t,
        value_texts: Vec::new(),
    }
}

/// The trace group: `time_s` first (the master channel), then every other
/// trace column in the CSV's order.
pub fn trace_group() -> GroupSpec {
    let cols = columns();
    let mut chans = vec![channel(
        "time_s",
        "s",
        "plant time at the start of the tick",
        DataType::F64,
    )];
    for (i, c) in cols.iter().enumerate() {
        if i != TIME_COLUMN {
            chans.push(channel(&c.name, c.unit, "", data_type(c.kind)));
        }
    }
    GroupSpec {
        name: "trace".into(),
        comment: "the plant trace, one record per tick".into(),
        channels: chans,
    }
}

/// The events group: time, tick, source and kind (as text), and a
/// parameter change's old and new value.
pub fn events_group() -> GroupSpec {
    let mut source = channel("source", "", "which process", DataType::U8);
    source.value_texts = vec![(0, "plant".into()), (1, "ctrl".into()), (2, "panel".into())];
    let mut kind = channel("kind", "", "what happened", DataType::U8);
    kind.value_texts = EventKind::ALL
        .iter()
        .map(|k| (*k as u64, k.name().to_string()))
        .collect();
    GroupSpec {
        name: "events".into(),
        comment: "events of the run (faults, watchdog trips, touchdowns, levitation, parameter changes, drop logs)".into(),
        channels: vec![
            channel("time_s", "s", "plant time of the event", DataType::F64),
            channel("tick", "", "tick of the event", DataType::U64),
            source,
            kind,
            channel("old", "", "a parameter change's old value (its key's unit), else NaN", DataType::F64),
            channel("new", "", "a parameter change's new value, else NaN", DataType::F64),
        ],
    }
}

/// A recording being written.
pub struct TraceRecording {
    w: Writer,
    vals: [f64; COLUMNS],
}

impl TraceRecording {
    /// Creates the recording at `path`; `comment` goes into its header.
    pub fn create(path: &Path, comment: &str) -> Result<Self, MdfError> {
        let start_time_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let header = Header {
            program: "amb-hil".into(),
            comment: comment.into(),
            start_time_ns,
        };
        Ok(Self {
            w: Writer::create(path, &header, trace_group(), vec![events_group()])?,
            vals: [0.0; COLUMNS],
        })
    }

    /// Appends one row.
    pub fn row(&mut self, r: &TraceRow) -> Result<(), MdfError> {
        let v = row_values(r);
        self.vals[0] = v[TIME_COLUMN];
        let mut j = 1;
        for (i, x) in v.iter().enumerate() {
            if i != TIME_COLUMN {
                self.vals[j] = *x;
                j += 1;
            }
        }
        self.w.push(&self.vals)
    }

    /// Appends one event.
    pub fn event(&mut self, e: &Event) -> Result<(), MdfError> {
        self.w.push_side(
            0,
            &[
                e.time_s,
                e.tick as f64,
                e.source as f64,
                e.kind as f64,
                e.old,
                e.new,
            ],
        )
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.w.records()
    }

    /// Completes the file; returns the rows written.
    pub fn finish(self) -> Result<u64, MdfError> {
        self.w.finish()
    }
}
