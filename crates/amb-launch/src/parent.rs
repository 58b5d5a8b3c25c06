//! The plant and controller die with their launcher: `amb hil` puts its
//! PID in [`LAUNCHER_PID_ENV`] of each child, and the child asks the
//! kernel for SIGTERM when its parent dies (`PR_SET_PDEATHSIG`), so it
//! stops as on Ctrl-C: the plant lands the rotor, both flush their records.
//! A parent gone before the request took effect is seen by `getppid()`.
use crate::{LaunchError, Result};

/// The environment variable with the launcher's PID.
pub const LAUNCHER_PID_ENV: &str = "AMB_LAUNCHER_PID";

/// In a child of `amb hil`: SIGTERM when the launcher dies; an error if it
/// is gone already. A process started by hand (no [`LAUNCHER_PID_ENV`])
/// is left alone.
pub fn follow_launcher() -> Result<()> {
    let Some(pid) = std::env::var(LAUNCHER_PID_ENV)
        .ok()
        .and_then(|s| s.parse::<i32>().ok())
    else {
        return Ok(());
    };
    // SAFETY: prctl(2) with PR_SET_PDEATHSIG and a signal number.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong);
    }
    // SAFETY: getppid(2) has no preconditions.
    let parent = unsafe { libc::getppid() };
    if parent != pid {
        return Err(LaunchError::Peer(format!(
            "the launcher (PID {pid}) is gone: this process's parent is now PID {parent}"
        )));
    }
    Ok(())
}
