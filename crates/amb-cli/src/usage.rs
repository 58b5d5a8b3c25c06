//! Refusals in the binaries' `anyhow` chains: anything refused before a
//! run starts because of what the operator gave is an
//! [`amb_launch::LaunchError::Refused`] (or an [`amb_config::ConfigError`],
//! or an [`amb_board::bus_load::BusOverload`]) in the chain;
//! [`crate::exit_code_of`] maps it to exit code 2.
use std::fmt;

use amb_launch::{ExitKind, LaunchError};

/// A refusal as an `anyhow::Error` (for `return Err(...)`): the message
/// names the file or flag, the value and what is allowed.
pub fn refused(message: impl fmt::Display) -> anyhow::Error {
    LaunchError::Refused(message.to_string()).into()
}

/// Returns early with a refusal built like `format!`.
#[macro_export]
macro_rules! refuse {
    ($($arg:tt)*) => {
        return Err($crate::usage::refused(format!($($arg)*)))
    };
}

/// Whether `e` is a refused configuration: a bad-input [`LaunchError`], an
/// [`amb_config::ConfigError`] or an [`amb_board::bus_load::BusOverload`]
/// anywhere in its chain.
pub fn is_refusal(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<LaunchError>()
            .is_some_and(|l| l.kind() == ExitKind::BadInput)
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
        let e = refused("bad");
        assert_eq!(e.to_string(), "bad");
        assert!(is_refusal(&e));
    }
}
