//! Configuration and usage errors: the typed marker behind exit code 2.
//!
//! Anything refused before a run starts because of what the operator gave
//! (a rig, controller, motion, platform or CAN link file that does not
//! load or does not fit the others, an out-of-range command-line value) is
//! a [`ConfigRefused`] in the `anyhow` chain (or an
//! [`amb_config::ConfigError`], or a [`crate::can::BusOverload`]);
//! [`crate::exit_code_of`] maps it to [`crate::EXIT_CONFIG_REFUSED`] (2).
//! Failures of a run (the link, the loop, writing results) stay exit code 1.
use std::fmt;

/// A configuration or command-line value refused before anything ran. Its
/// `Display` is the whole message: file, key, value and what is allowed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigRefused(pub String);

impl fmt::Display for ConfigRefused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigRefused {}

/// A [`ConfigRefused`] as an `anyhow::Error` (for `return Err(...)`).
pub fn refused(message: impl fmt::Display) -> anyhow::Error {
    ConfigRefused(message.to_string()).into()
}

/// Returns early with a [`ConfigRefused`] built like `format!`.
#[macro_export]
macro_rules! refuse {
    ($($arg:tt)*) => {
        return Err($crate::usage::refused(format!($($arg)*)))
    };
}

/// Marks an error as a refused configuration.
pub trait OrRefused<T> {
    /// The error as a [`ConfigRefused`] with the same message.
    fn or_refused(self) -> anyhow::Result<T>;
}

impl<T, E: fmt::Display> OrRefused<T> for Result<T, E> {
    fn or_refused(self) -> anyhow::Result<T> {
        self.map_err(refused)
    }
}

/// Whether `e` is a refused configuration: a [`ConfigRefused`], an
/// [`amb_config::ConfigError`] or an [`amb_board::bus_load::BusOverload`]
/// anywhere in its chain.
pub fn is_refusal(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<ConfigRefused>()
            || c.is::<amb_config::ConfigError>()
            || c.is::<amb_board::bus_load::BusOverload>()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn refusals_are_found_through_context_and_others_are_not() {
        let e = refused("x.toml: a = 1 is out of range (allowed 2 ..= 3)");
        assert!(is_refusal(&e));
        assert!(is_refusal(&e.context("loading")));
        let c: anyhow::Error = amb_config::ConfigError::new("f", "k", "m").into();
        assert!(is_refusal(&c));
        let r: Result<(), anyhow::Error> = Err(anyhow::anyhow!("link down"));
        let r = r.context("running");
        assert!(!is_refusal(&r.unwrap_err()));
        let e = Err::<(), _>("bad").or_refused().unwrap_err();
        assert_eq!(e.to_string(), "bad");
        assert!(is_refusal(&e));
    }
}
