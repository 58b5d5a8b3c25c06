//! Board profiles for the binaries: read by [`amb_config::board`], used by
//! [`amb_board::emulator`] (`--board FILE`: the plant emulates that board,
//! the controller speaks its frames and clamps every coil current to its
//! limit).
pub use amb_board::emulator::{emulate, emulator_json, Clamped, Miswired};
pub use amb_config::board::{load, Profile};

/// `--miswire` as a mask ([`amb_board::emulator::miswire_mask`]); refused
/// (exit code 2) without `--board` or for a bad axis.
pub fn miswire_mask(axes: &[String], board: bool) -> anyhow::Result<[bool; amb_signals::AXES]> {
    amb_board::emulator::miswire_mask(axes, board).map_err(crate::board_cmd::into_anyhow)
}
