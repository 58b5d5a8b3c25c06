//! The plant loop and the controller loop over any link, in lockstep or
//! real-time mode; the recorder and trace digest; the one-process runners
//! used by `amb sim` and `amb hil --link inproc`; JSON summaries; the
//! analyses behind `amb sim`'s figures ([`series`]), `amb modal`
//! ([`modal`]), `amb sensitivity` ([`sens_report`]) and `amb lyapunov` /
//! `amb sweep` over a rig's closed loop ([`rigflow`], [`nonlinear`]).
//!
//! Timing rule, everywhere: the plant owns time. At tick k it publishes
//! sample k; the command answering sample k is applied from tick k+1 on.
//! Lockstep waits for that command (a timeout is a fault) and is
//! deterministic over any link. Real-time ticks on absolute deadlines and
//! holds the newest command when the due one is late, counting it; a
//! real-time run with no late command reproduces the lockstep trace exactly.
pub mod analysis;
pub mod ctrl_loop;
pub mod ctrl_view;
pub mod droplog;
pub mod faults;
pub mod live;
pub mod modal;
pub mod nonlinear;
pub mod plant_loop;
pub mod recording;
pub mod rigflow;
pub mod sens;
pub mod sens_report;
pub mod series;
pub mod signal;
pub mod sim;
pub mod summary;
pub mod trace;
pub mod tuning;
pub mod xcp;

/// How the plant paces its ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Wait for each answer; as fast as the pair can go; deterministic.
    Lockstep,
    /// Absolute-deadline clock at the configured rate.
    Realtime,
}

impl Mode {
    /// `lockstep` or `realtime`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Mode::Lockstep),
            "realtime" => Ok(Mode::Realtime),
            _ => Err(format!("unknown mode {s:?} (allowed: lockstep, realtime)")),
        }
    }
}
