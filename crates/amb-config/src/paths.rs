//! Where a configuration path given on the command line points.
use std::path::{Path, PathBuf};

/// Resolves a config path: as given if it exists, else relative to the
/// repository the executable was built in (`target/<profile>/../../`), else
/// `$AMB_CONFIG_ROOT`.
pub fn resolve(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    let mut candidates = Vec::new();
    if let Ok(root) = std::env::var("AMB_CONFIG_ROOT") {
        candidates.push(PathBuf::from(root).join(path));
    }
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            candidates.push(dir.join("../..").join(path));
            candidates.push(dir.join("../../..").join(path));
        }
    }
    candidates
        .into_iter()
        .find(|c| c.exists())
        .unwrap_or_else(|| path.to_path_buf())
}
