//! The launcher as a library: what the binaries `amb`, `amb-plant` and
//! `amb-ctrl` run, for any front end (the CLI, the tests, a panel, a
//! user's own Rust program).
//!
//! - [`args`]: the run specification (files, link, mode, duration, faults),
//!   clap `Args` so the binaries flatten it;
//! - [`setup`]: loading a run's rig, plant, controller, links, loop
//!   settings and real-time setup;
//! - [`process`]: the plant and controller process bodies;
//! - [`pair`]: starting, supervising and stopping the pair (two threads
//!   over inproc, two processes over iceoryx2 or CAN), with process faults
//!   and signals;
//! - [`pil`]: processor in the loop: the plant here, the firmware in QEMU;
//! - [`claim`]: one rig per instance and per CAN interface;
//! - [`parent`]: the children die with their launcher;
//! - [`sim`]: the one-thread run of `amb sim`;
//! - [`jitter`]: the timing-jitter test against cyclictest;
//! - [`live`]: the run's live side channel (telemetry for `amb panel`,
//!   `amb tune`, the recording, the drop log) as the processes set it up;
//! - [`error`]: [`LaunchError`] and the one exit-code table ([`ExitKind`]).
pub mod args;
pub mod can;
pub mod claim;
pub mod drop;
pub mod error;
pub mod jitter;
pub mod live;
pub mod pair;
pub mod parent;
pub mod pil;
pub mod process;
pub mod setup;
pub mod sim;

pub use args::{CommonArgs, CtrlArgs, LinkKind, PlantArgs, RigFiles};
pub use error::{exit_code_table, ExitKind, LaunchError, Result};
