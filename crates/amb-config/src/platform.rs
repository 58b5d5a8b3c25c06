//! Platform files (`configs/platform/*.toml`): the 6-UPS robot's
//! description ([`amb_motion::platform::PlatformConfig`], one flat table,
//! lengths m, angles deg) into a checked [`Platform`]; and `amb motion
//! check`'s loading of a motion and a platform file.

use crate::error::{deserialize, read, ConfigError, ConfigErrorKind};
use crate::motion::load_motion;
use amb_motion::platform::{check_report, CheckReport, Platform, PlatformConfig, PlatformError};
use std::path::Path;

/// Parse and check a platform file's text (`origin` names it in errors):
/// unknown, missing and mistyped keys as for every TOML file, then each
/// value's range and the home pose ([`Platform::new`]).
pub fn parse_platform(text: &str, origin: &str) -> Result<Platform, ConfigError> {
    let cfg: PlatformConfig = deserialize(text, origin, false)?;
    Platform::new(cfg).map_err(|e| platform_error(origin, &e).located_in(text))
}

/// Read, parse and check a platform file.
pub fn load_platform(path: &Path) -> Result<Platform, ConfigError> {
    let text = read(path)?;
    parse_platform(&text, &path.display().to_string())
}

/// A platform's refusal, in the file's keys: `origin: key: value ... is
/// outside the allowed range (lo, hi)`.
pub fn platform_error(origin: &str, e: &PlatformError) -> ConfigError {
    let err = ConfigError::new(origin, e.key(), e.to_string());
    match e {
        PlatformError::OutOfRange {
            value, min, max, ..
        } => err
            .with_kind(ConfigErrorKind::OutOfRange)
            .with_value(value.to_string())
            .with_allowed(format!("({min}, {max})")),
        _ => err.with_kind(ConfigErrorKind::Inconsistent),
    }
}

/// `amb motion check MOTION --platform P`: load the motion file, then the
/// platform file, and check the one on the other
/// ([`amb_motion::platform::check_report`]).
pub fn check_files(motion: &Path, platform: &Path) -> Result<CheckReport, ConfigError> {
    let m = load_motion(motion)?;
    let p = load_platform(platform)?;
    Ok(check_report(&m, &p))
}
