//! `amb board ...`: bring-up of a drive board (real, or the emulator
//! `amb-plant --board`) from its profile, a thin shell over
//! [`amb_board::bringup`]. Each subcommand takes `--board PROFILE --iface
//! IFACE`, prints a readable report, or one JSON line with `--json`. Exit
//! codes: 0 pass, 1 a check failed, 2 a refused configuration or argument,
//! 5 the link failed or the board stayed silent.
use std::path::PathBuf;

use clap::{Args, Subcommand};

use amb_board::bringup::{self, CtrlSpec};
use amb_board::ErrorKind;

use crate::print_json;

/// What every `amb board` subcommand takes.
#[derive(Args, Clone, Debug)]
pub struct Common {
    /// Board profile (`configs/boards/NAME.toml`, or a path).
    #[arg(long)]
    pub board: PathBuf,
    /// CAN interface the board is on.
    #[arg(long, default_value = "can0")]
    pub iface: String,
    /// Print one JSON line instead of the report.
    #[arg(long)]
    pub json: bool,
}

/// Options of the tools that run the controller (pulse, levitate).
#[derive(Args, Clone, Debug)]
pub struct CtrlOpts {
    /// The rig (rotor, magnets, touchdown bearings of the machine) and a
    /// controller tuned for the board's loop rate.
    #[command(flatten)]
    pub files: amb_launch::RigFiles,
    /// Conservative bring-up: kp, ki and kd times this, 0.5 ..= 1 (the
    /// P stiffness must stay above the magnets' negative stiffness).
    #[arg(long = "gain-scale", default_value_t = 1.0)]
    pub gain_scale: f64,
    /// Lift/landing ramp velocity, acceleration and jerk times this,
    /// 0.1 ..= 1 (slower ramps).
    #[arg(long = "ramp-scale", default_value_t = 1.0)]
    pub ramp_scale: f64,
}

/// `amb board` subcommands.
#[derive(Subcommand, Debug)]
pub enum BoardCmd {
    /// The interface: exists, up, CAN, MTU and bit rates as in the profile.
    Check(Common),
    /// Bus load measured from the frames on the bus (listens only).
    Load {
        #[command(flatten)]
        c: Common,
        /// Listening time, s; 0.1 ..= 3600.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
    /// Sensor readings per axis in micrometres (answers with zero currents).
    Sensors {
        #[command(flatten)]
        c: Common,
        /// Board time to read, s (samples = seconds x loop rate); 0.001 ..= 3600.
        #[arg(long, default_value_t = 1.0)]
        seconds: f64,
    },
    /// Sign and scale of each axis: the rotor's resting position against
    /// gravity, then, levitated, a bounded current pulse per axis on top of
    /// the running controller, against the linearised closed loop's
    /// prediction.
    Pulse {
        #[command(flatten)]
        c: Common,
        #[command(flatten)]
        o: CtrlOpts,
        /// Axes to pulse (comma-separated), default all five.
        #[arg(long, value_delimiter = ',')]
        axis: Vec<String>,
        /// Pulse current added to the axis' + coil and taken from its -
        /// coil, A; > 0 and at most a tenth of the board's current limit.
        #[arg(long = "current-a", default_value_t = 0.05)]
        current_a: f64,
        /// Pulse length, ms; refused if the predicted excursion exceeds a
        /// quarter of the touchdown clearance.
        #[arg(long = "duration-ms", default_value_t = 4.0)]
        duration_ms: f64,
    },
    /// Levitate from the touchdown bearings, hold, report, land.
    Levitate {
        #[command(flatten)]
        c: Common,
        #[command(flatten)]
        o: CtrlOpts,
        /// Time to hold the rotor levitated before landing, s; 0 ..= 3600.
        #[arg(long = "hold-s", default_value_t = 0.5)]
        hold_s: f64,
    },
}

impl CtrlOpts {
    /// The controller the bring-up steps run.
    pub fn spec(&self) -> CtrlSpec {
        CtrlSpec {
            rig: self.files.rig.clone(),
            ctrl: self.files.ctrl.clone(),
            gain_scale: self.gain_scale,
            ramp_scale: self.ramp_scale,
        }
    }
}

/// The exit code of a failure of `kind` ([`amb_launch::error::board_exit_kind`]).
pub fn exit_code(kind: ErrorKind) -> u8 {
    amb_launch::error::board_exit_kind(kind).code()
}

/// Runs one subcommand; maps the outcome to the exit code.
pub fn main(cmd: BoardCmd) -> std::process::ExitCode {
    let (json_out, r) = match cmd {
        BoardCmd::Check(c) => (c.json, bringup::check(&c.board, &c.iface)),
        BoardCmd::Load { c, seconds } => (c.json, bringup::load(&c.board, &c.iface, seconds)),
        BoardCmd::Sensors { c, seconds } => (c.json, bringup::sensors(&c.board, &c.iface, seconds)),
        BoardCmd::Pulse {
            c,
            o,
            axis,
            current_a,
            duration_ms,
        } => (
            c.json,
            bringup::pulse(&c.board, &c.iface, &o.spec(), &axis, current_a, duration_ms),
        ),
        BoardCmd::Levitate { c, o, hold_s } => (
            c.json,
            bringup::levitate(&c.board, &c.iface, &o.spec(), hold_s),
        ),
    };
    match r {
        Ok(rep) => {
            if json_out {
                print_json(&rep.json, false);
            } else {
                print!("{}", rep.text);
            }
            if !rep.passed() {
                if !json_out {
                    eprintln!("amb board: FAILED (see above)");
                }
                return std::process::ExitCode::from(exit_code(ErrorKind::CheckFailed));
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("amb board: error: {e}");
            std::process::ExitCode::from(exit_code(e.kind()))
        }
    }
}
