//! What the side channels (the tuning server, telemetry, XCP) read of the
//! controller: its state as a number and its parameters' keys.
use amb_control::tunable::Param;
use amb_control::Controller;

/// The supervisor state's index in [`amb_tap::telemetry::CTRL_STATES`].
pub fn state_code(ctrl: &Controller) -> u32 {
    u32::from(ctrl.state().code())
}

/// The controller-file key of `p`.
pub fn key_of(p: &Param) -> String {
    let mut s = String::new();
    let _ = p.write_key(&mut s);
    s
}
