//! The launcher's error and the one exit-code table of every binary.
use amb_config::ConfigError;
use amb_hil::ctrl_loop::CtrlLoopError;
use amb_hil::faults::FaultSpecError;
use amb_hil::plant_loop::PlantLoopError;
use amb_link::LinkError;

/// What an exit code means: one meaning per code, for `amb` (every
/// subcommand), `amb-plant` and `amb-ctrl`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum ExitKind {
    /// 0: the run or check finished and met its criteria.
    Ok = 0,
    /// 1: the run finished but its criteria failed (a board check, pulse
    /// or levitation step that did not pass; a run with no fault asked
    /// for whose rotor ended up on its touchdown bearings).
    CriteriaFailed = 1,
    /// 2: bad input: arguments, files, a configuration refused before
    /// anything started (file, key, value and what is allowed on stderr).
    BadInput = 2,
    /// 3: the plant blew up (a NaN, an infinity, or a displacement past the
    /// air gap); the summary with its state dump is still printed.
    BlowUp = 3,
    /// 4: the request is infeasible (`amb motion check`: the motion exceeds
    /// the platform's limits).
    Infeasible = 4,
    /// 5: the other process died, did not answer, or a link failed.
    PeerOrLink = 5,
    /// 6: the machine refused something (a file could not be written, a
    /// process could not be started).
    System = 6,
}

impl ExitKind {
    /// The process exit code.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// Every kind, in code order (for the help text and the tests).
    pub const ALL: [ExitKind; 7] = [
        ExitKind::Ok,
        ExitKind::CriteriaFailed,
        ExitKind::BadInput,
        ExitKind::BlowUp,
        ExitKind::Infeasible,
        ExitKind::PeerOrLink,
        ExitKind::System,
    ];

    /// One line of the table.
    pub fn meaning(self) -> &'static str {
        match self {
            ExitKind::Ok => "ok",
            ExitKind::CriteriaFailed => "the run's criteria failed (a board check, pulse or levitation step; a rotor on its TDBs with no fault asked for)",
            ExitKind::BadInput => "bad input: arguments or files (the message names file, key, value and what is allowed); an instance or CAN bus another rig holds",
            ExitKind::BlowUp => "the plant blew up (NaN, infinity, past the air gap); the summary is still printed",
            ExitKind::Infeasible => "infeasible request (a motion beyond the platform's limits, a plan the planner cannot find)",
            ExitKind::PeerOrLink => "the other process died (the summary says which and how) or did not answer, or a link failed (another rig's frames on the CAN bus)",
            ExitKind::System => "the machine refused (a file not written, a process not started)",
        }
    }
}

/// The exit-code table as text, for `amb --help`.
pub fn exit_code_table() -> String {
    let mut s = String::from("Exit codes:\n");
    for k in ExitKind::ALL {
        s.push_str(&format!("  {}  {}\n", k.code(), k.meaning()));
    }
    s
}

/// The exit-code meaning of a board error's kind: bad input 2, a failed
/// check 1, a link failure or a silent board 5.
pub fn board_exit_kind(kind: amb_board::ErrorKind) -> ExitKind {
    match kind {
        amb_board::ErrorKind::BadInput => ExitKind::BadInput,
        amb_board::ErrorKind::CheckFailed => ExitKind::CriteriaFailed,
        amb_board::ErrorKind::Link => ExitKind::PeerOrLink,
    }
}

/// Why a launch failed. `?` lifts each wrapped error into its variant;
/// a wrapped error shows as itself.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A file that does not load or does not fit the others.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A command-line value or combination refused before anything ran;
    /// the whole message names the flag, the value and what is allowed.
    #[error("{0}")]
    Refused(String),
    /// A `--fault` specification that does not fit the run.
    #[error(transparent)]
    Fault(#[from] FaultSpecError),
    /// A board profile's step refused or failed.
    #[error(transparent)]
    Board(#[from] amb_board::BoardError),
    /// A real-time CAN run whose worst-case bus load is over its limit.
    #[error(transparent)]
    BusOverload(#[from] amb_board::bus_load::BusOverload),
    /// A link could not be opened or failed while running.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The plant loop stopped: no controller, or a lockstep timeout.
    #[error(transparent)]
    Loop(#[from] PlantLoopError),
    /// The controller loop stopped: no sample from the plant.
    #[error(transparent)]
    CtrlLoop(#[from] CtrlLoopError),
    /// The other process died, printed no summary, or the pair hung.
    #[error("{0}")]
    Peer(String),
    /// Writing results or starting a process failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done ("writing the trace").
        what: String,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl LaunchError {
    /// The exit-code meaning of this error.
    pub fn kind(&self) -> ExitKind {
        match self {
            LaunchError::Config(_) | LaunchError::Refused(_) | LaunchError::Fault(_) => {
                ExitKind::BadInput
            }
            LaunchError::BusOverload(_) => ExitKind::BadInput,
            LaunchError::Board(e) => board_exit_kind(e.kind()),
            LaunchError::Link(_)
            | LaunchError::Loop(_)
            | LaunchError::CtrlLoop(_)
            | LaunchError::Peer(_) => ExitKind::PeerOrLink,
            LaunchError::Io { .. } => ExitKind::System,
        }
    }

    /// An I/O error with what was being done.
    pub fn io(what: impl Into<String>, source: std::io::Error) -> Self {
        LaunchError::Io {
            what: what.into(),
            source,
        }
    }
}

/// The launcher's result.
pub type Result<T, E = LaunchError> = std::result::Result<T, E>;

/// Returns early with a [`LaunchError::Refused`] built like `format!`.
#[macro_export]
macro_rules! refuse {
    ($($arg:tt)*) => {
        return Err($crate::LaunchError::Refused(format!($($arg)*)))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_has_one_meaning_and_the_table_lists_each_once() {
        let codes: Vec<u8> = ExitKind::ALL.iter().map(|k| k.code()).collect();
        assert_eq!(codes, (0..7).collect::<Vec<u8>>());
        let t = exit_code_table();
        for k in ExitKind::ALL {
            assert_eq!(t.matches(&format!("  {}  ", k.code())).count(), 1, "{t}");
        }
    }

    #[test]
    fn errors_map_to_their_codes() {
        let c = LaunchError::Config(ConfigError::new("f", "k", "m"));
        assert_eq!(c.kind(), ExitKind::BadInput);
        assert_eq!(LaunchError::Refused("x".into()).kind().code(), 2);
        assert_eq!(LaunchError::Peer("x".into()).kind().code(), 5);
        let io = LaunchError::io("writing", std::io::Error::other("full"));
        assert_eq!(io.kind().code(), 6);
        assert_eq!(io.to_string(), "writing: full");
    }
}
