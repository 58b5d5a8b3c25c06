//! A drop-log trigger from a front end (the panel's button, a test) to the
//! plant, on `amb/<instance>/trigger`: the plant's recorder saves its ring
//! of the last seconds and the time after the trigger.
use iceoryx2::prelude::*;

use crate::telemetry::TapMessage;
use crate::{get_str, put_str};

/// One trigger.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Trigger {
    /// Message number of the sender.
    pub seq: u64,
    /// Who asked, for the event log (zero-padded UTF-8).
    pub who: [u8; 64],
}

impl Default for Trigger {
    fn default() -> Self {
        Self {
            seq: 0,
            who: [0; 64],
        }
    }
}

impl Trigger {
    /// A trigger asked by `who`.
    pub fn by(who: &str) -> Self {
        Self {
            seq: 0,
            who: put_str(who),
        }
    }

    /// Who asked.
    pub fn who(&self) -> String {
        get_str(&self.who)
    }
}

// SAFETY: `#[repr(C)]`, `Copy`, an integer and bytes only.
unsafe impl ZeroCopySend for Trigger {
    unsafe fn type_name() -> &'static str {
        "amb::tap::Trigger/v1"
    }
}

impl TapMessage for Trigger {
    const LEAF: &'static str = "trigger";
    fn seq(&self) -> u64 {
        self.seq
    }
    fn set_seq(&mut self, seq: u64) {
        self.seq = seq;
    }
}
