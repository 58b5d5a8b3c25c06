//! Where a configuration file named on the command line is found.

use std::path::{Path, PathBuf};

/// The file a configuration path names: the path itself when it is
/// absolute or exists (relative to the working directory), else the first
/// that exists of `$AMB_CONFIG_ROOT/path` and `path` relative to the
/// repository of the running binary (two and three directories above it:
/// `target/release/amb`, `target/release/deps/test`); else the path as
/// given (its error then names it).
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
