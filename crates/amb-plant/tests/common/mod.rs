//! What the plant's integration tests share.
use amb_plant::{seed_rig, FlexParams, RigParams};

/// The seed rig with a finite-element rotor (`amb_rotor::seed_like_rotor`,
/// modes to 2 kHz, no unbalance) and 2 sub-steps.
pub fn fe_rig() -> RigParams {
    let mut rig = seed_rig();
    rig.flexible = Some(FlexParams {
        rotor: amb_rotor::seed_like_rotor(),
        reduction_max_freq_hz: 2000.0,
        unbalance: vec![],
    });
    rig.substeps = 2;
    rig
}
