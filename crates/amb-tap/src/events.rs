//! Events of a run: what happened, at which tick, from which process, on
//! `amb/<instance>/events/<source>` ([`leaf`]: one service per process, so
//! the two processes never create one service at the same moment, which
//! iceoryx2 resolves by waiting), each with its own sequence numbers.
use iceoryx2::prelude::*;

use crate::telemetry::TapMessage;
use crate::{get_str, put_str};

/// Which process an event comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum EventSource {
    /// The plant process.
    Plant = 0,
    /// The controller process.
    Ctrl = 1,
    /// A front end (the panel).
    Panel = 2,
}

impl EventSource {
    /// Name on the page and in recordings.
    pub fn name(self) -> &'static str {
        match self {
            EventSource::Plant => "plant",
            EventSource::Ctrl => "ctrl",
            EventSource::Panel => "panel",
        }
    }

    fn from_code(c: u32) -> Self {
        match c {
            1 => EventSource::Ctrl,
            2 => EventSource::Panel,
            _ => EventSource::Plant,
        }
    }
}

/// The service leaf of the events of `source`.
pub fn leaf(source: EventSource) -> &'static str {
    match source {
        EventSource::Plant => "events/plant",
        EventSource::Ctrl => "events/ctrl",
        EventSource::Panel => "events/panel",
    }
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum EventKind {
    /// The run started (the first tick).
    RunStart = 1,
    /// The run ended (the last tick).
    RunEnd = 2,
    /// A timed fault was injected (the text names it).
    Fault = 3,
    /// The command watchdog (or the heartbeat timeout) switched the
    /// amplifiers off.
    WatchdogTrip = 4,
    /// The amplifiers came on again.
    AmplifiersOn = 5,
    /// A touchdown bearing came into contact.
    Touchdown = 6,
    /// Every touchdown bearing is clear again.
    ContactEnd = 7,
    /// Every sensor axis entered the levitation band.
    Levitated = 8,
    /// A sensor axis left the levitation band.
    LostLevitation = 9,
    /// A controller parameter changed (key, old and new value).
    ParamChange = 10,
    /// A drop log was saved (the text names the file).
    DropLogSaved = 11,
    /// A drop log was triggered (the text says by what).
    DropLogTriggered = 12,
    /// The controller's plant watchdog: no sample, safe state.
    PlantSilent = 13,
    /// A stop was requested (SIGINT, SIGTERM, the launcher gone).
    StopRequested = 14,
    /// The plant blew up (a NaN, an infinity, a displacement past the
    /// air gap): the run stopped.
    BlowUp = 15,
}

impl EventKind {
    /// Every kind, in code order.
    pub const ALL: [EventKind; 15] = [
        EventKind::RunStart,
        EventKind::RunEnd,
        EventKind::Fault,
        EventKind::WatchdogTrip,
        EventKind::AmplifiersOn,
        EventKind::Touchdown,
        EventKind::ContactEnd,
        EventKind::Levitated,
        EventKind::LostLevitation,
        EventKind::ParamChange,
        EventKind::DropLogSaved,
        EventKind::DropLogTriggered,
        EventKind::PlantSilent,
        EventKind::StopRequested,
        EventKind::BlowUp,
    ];

    /// Name on the page, in metrics and in recordings.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::RunStart => "run_start",
            EventKind::RunEnd => "run_end",
            EventKind::Fault => "fault",
            EventKind::WatchdogTrip => "watchdog_trip",
            EventKind::AmplifiersOn => "amplifiers_on",
            EventKind::Touchdown => "touchdown",
            EventKind::ContactEnd => "contact_end",
            EventKind::Levitated => "levitated",
            EventKind::LostLevitation => "lost_levitation",
            EventKind::ParamChange => "param_change",
            EventKind::DropLogSaved => "drop_log_saved",
            EventKind::DropLogTriggered => "drop_log_triggered",
            EventKind::PlantSilent => "plant_silent",
            EventKind::StopRequested => "stop_requested",
            EventKind::BlowUp => "blow_up",
        }
    }

    /// The kind of a code (`None` for an unknown one).
    pub fn from_code(c: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == c)
    }
}

/// Length of [`Event::key`], bytes.
pub const EVENT_KEY_LEN: usize = 64;
/// Length of [`Event::text`], bytes.
pub const EVENT_TEXT_LEN: usize = 160;

/// One event.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Event {
    /// Message number of the source, from 0.
    pub seq: u64,
    /// Tick it happened at (the controller: the sample it answered).
    pub tick: u64,
    /// Plant time, s.
    pub time_s: f64,
    /// [`EventKind`] code.
    pub kind: u32,
    /// [`EventSource`] code.
    pub source: u32,
    /// Parameter changes: the value before, in the key's unit (else NaN).
    pub old: f64,
    /// Parameter changes: the value after (else NaN).
    pub new: f64,
    /// Parameter changes: the controller-file key (zero-padded UTF-8).
    pub key: [u8; EVENT_KEY_LEN],
    /// What happened, for people (zero-padded UTF-8).
    pub text: [u8; EVENT_TEXT_LEN],
}

impl Default for Event {
    fn default() -> Self {
        Self {
            seq: 0,
            tick: 0,
            time_s: 0.0,
            kind: 0,
            source: 0,
            old: f64::NAN,
            new: f64::NAN,
            key: [0; EVENT_KEY_LEN],
            text: [0; EVENT_TEXT_LEN],
        }
    }
}

// SAFETY: `#[repr(C)]`, `Copy`, integers, floats and byte arrays only; the
// type name carries a layout version.
unsafe impl ZeroCopySend for Event {
    unsafe fn type_name() -> &'static str {
        "amb::tap::Event/v1"
    }
}

impl TapMessage for Event {
    /// The plant's; see [`leaf`].
    const LEAF: &'static str = "events/plant";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
    fn stream(&self) -> usize {
        self.source as usize
    }
}

impl Event {
    /// An event of `kind` from `source` at `tick` (plant time `time_s`)
    /// with `text`.
    pub fn new(source: EventSource, kind: EventKind, tick: u64, time_s: f64, text: &str) -> Self {
        Self {
            tick,
            time_s,
            kind: kind as u32,
            source: source as u32,
            text: put_str(text),
            ..Default::default()
        }
    }

    /// A parameter change of `key` from `old` to `new`.
    pub fn param_change(
        source: EventSource,
        tick: u64,
        time_s: f64,
        key: &str,
        old: f64,
        new: f64,
    ) -> Self {
        let text = format!("{key}: {old} -> {new}");
        Self {
            old,
            new,
            key: put_str(key),
            ..Self::new(source, EventKind::ParamChange, tick, time_s, &text)
        }
    }

    /// The kind (`None` for a code this build does not know).
    pub fn kind(&self) -> Option<EventKind> {
        EventKind::from_code(self.kind)
    }

    /// The source.
    pub fn source(&self) -> EventSource {
        EventSource::from_code(self.source)
    }

    /// The key, empty if none.
    pub fn key(&self) -> String {
        get_str(&self.key)
    }

    /// The text.
    pub fn text(&self) -> String {
        get_str(&self.text)
    }
}
