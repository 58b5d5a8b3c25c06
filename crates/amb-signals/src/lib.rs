//! Messages exchanged between the AMB plant (or a real amplifier board) and
//! the controller.
//!
//! `no_std`, allocation-free. Everything on a link is integer counts, exactly
//! as real hardware exchanges them: the sensor sample carries ADC counts, the
//! command carries amplifier current-reference counts. The physical scaling
//! (metres per count, amperes per count) is part of the rig / board profile
//! ([`Scaling`]), so every link carries exactly the same values and a
//! lockstep trace is bit-identical whatever the transport.
//!
//! Axis order everywhere: [`AXIS_NAMES`] = `x1, y1, x2, y2, z` (sensor plane
//! 1 near AMB1, sensor plane 2 near AMB2, axial). Coil order: two coils per
//! axis, `[axis0+, axis0-, axis1+, axis1-, ...]`, where the `+` coil pulls the
//! rotor towards the positive axis direction.
//!
//! Timing rule: the plant publishes sample `k` at tick `k`; the command that
//! answers sample `k` carries `answers_tick = k` and is applied from tick
//! `k + 1` on.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

pub mod can;
pub mod can_timing;
pub mod e2e;
pub mod serial;
pub mod shm;

/// Number of measured axes: `x1, y1, x2, y2, z`.
pub const AXES: usize = 5;
/// Number of coils driven by the amplifier board: a pair per axis.
pub const COILS: usize = 2 * AXES;
/// Names of the measured axes, in wire order.
pub const AXIS_NAMES: [&str; AXES] = ["x1", "y1", "x2", "y2", "z"];

/// Flags of a [`SensorSample`].
pub mod sample_flags {
    /// This is the last sample of the run: answer it, then stop.
    pub const END: u16 = 1 << 0;
    /// The plant (board) reports a fault; the controller must not levitate.
    pub const FAULT: u16 = 1 << 1;
    /// The board's amplifiers are off: its command watchdog saw no valid
    /// command for its timeout, the bridges are open and the coil currents
    /// decay at the coils' own time constant `L/R`. Set in every sample
    /// while it lasts; the next valid command with `ENABLE` turns the
    /// amplifiers on again. Not a latched fault: a controller that just
    /// started and sees it levitates from the touchdown bearings.
    pub const AMP_OFF: u16 = 1 << 2;
}

/// Flags of a [`CurrentCommand`].
pub mod command_flags {
    /// Handshake: the controller is up and subscribed; carries no currents.
    pub const READY: u16 = 1 << 0;
    /// The controller asks the amplifiers to be enabled. Without it the
    /// board drives zero current.
    pub const ENABLE: u16 = 1 << 1;
    /// The controller's supervisor is in its fault state.
    pub const FAULT: u16 = 1 << 2;
}

/// One sensor sample: what the displacement sensors' ADCs read at tick
/// `tick`. Fixed-size `#[repr(C)]` so it can be placed directly in shared
/// memory (iceoryx2) and has one layout on every machine.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct SensorSample {
    /// Plant tick at which the sample was taken, 0-based.
    pub tick: u32,
    /// Bit set of [`sample_flags`].
    pub flags: u16,
    /// ADC counts per axis, order [`AXIS_NAMES`]; displacement =
    /// counts * [`Scaling::sensor_m_per_count`].
    pub adc_counts: [i16; AXES],
}

/// One command: the current references of every coil, answering one sample.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct CurrentCommand {
    /// Tick of the sample this command answers.
    pub answers_tick: u32,
    /// Bit set of [`command_flags`].
    pub flags: u16,
    /// Current reference per coil in amplifier counts (coil current =
    /// counts * [`Scaling::current_a_per_count`]); order: `+`/`-` coil per axis.
    pub coil_counts: [u16; COILS],
}

impl CurrentCommand {
    /// The handshake command sent by a controller before the first sample.
    pub const fn ready() -> Self {
        Self {
            answers_tick: u32::MAX,
            flags: command_flags::READY,
            coil_counts: [0; COILS],
        }
    }
    /// True for the handshake command.
    pub const fn is_ready(&self) -> bool {
        self.flags & command_flags::READY != 0
    }
}

/// Quantisation of the hardware interface: ADC and amplifier command
/// resolution. Shared by plant and controller (from the rig file or the board
/// profile), never by transports.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Scaling {
    /// Displacement per sensor ADC count, m/count; typical 1e-8..1e-6.
    pub sensor_m_per_count: f64,
    /// Coil current per amplifier command count, A/count; typical 1e-4..1e-2.
    pub current_a_per_count: f64,
}

impl Scaling {
    /// Displacement in metres to ADC counts: round to nearest, saturate at
    /// the i16 range (as a real ADC clips).
    pub fn displacement_to_counts(&self, displacement_m: f64) -> i16 {
        let c = displacement_m / self.sensor_m_per_count;
        if c.is_nan() {
            0
        } else {
            round_half_away(c.clamp(i16::MIN as f64, i16::MAX as f64)) as i16
        }
    }
    /// ADC counts to displacement in metres.
    pub fn counts_to_displacement_m(&self, counts: i16) -> f64 {
        counts as f64 * self.sensor_m_per_count
    }
    /// Coil current in amperes to command counts: round to nearest,
    /// saturate at 0 and u16::MAX (a coil current is never negative).
    pub fn current_to_counts(&self, current_a: f64) -> u16 {
        let c = current_a / self.current_a_per_count;
        if c.is_nan() {
            0
        } else {
            round_half_away(c.clamp(0.0, u16::MAX as f64)) as u16
        }
    }
    /// Command counts to coil current in amperes.
    pub fn counts_to_current_a(&self, counts: u16) -> f64 {
        counts as f64 * self.current_a_per_count
    }
}

/// `f64::round` (half away from zero) without `std`: exact for |x| < 2^52,
/// which the callers guarantee by clamping first.
fn round_half_away(x: f64) -> f64 {
    let t = x as i64 as f64; // truncation toward zero, exact here
    let frac = x - t; // exact: x and t share the integer part
    if frac >= 0.5 {
        t + 1.0
    } else if frac <= -0.5 {
        t - 1.0
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Scaling = Scaling {
        sensor_m_per_count: 1e-7,
        current_a_per_count: 1e-3,
    };

    #[test]
    fn displacement_round_trip_within_half_a_count() {
        for i in -3000..3000 {
            let x = i as f64 * 1.37e-8;
            let back = S.counts_to_displacement_m(S.displacement_to_counts(x));
            assert!((back - x).abs() <= 0.5e-7 + 1e-18, "{x} -> {back}");
        }
    }

    #[test]
    fn rounding_matches_std_round() {
        let mut x = -40_000.0f64;
        while x < 70_000.0 {
            for d in [0.0, 0.5, -0.5, 0.49999999999999994, 1e-9] {
                let v = (x + d).clamp(-32768.0, 65535.0);
                assert_eq!(round_half_away(v), std_round(v), "{v}");
            }
            x += 0.37;
        }
    }

    fn std_round(v: f64) -> f64 {
        // Reference: f64::round from std, via the i16/u16 conversions'
        // definition (half away from zero), computed independently.
        let a = v.abs();
        let fl = a - (a % 1.0);
        let r = if a - fl >= 0.5 { fl + 1.0 } else { fl };
        if v < 0.0 {
            -r
        } else {
            r
        }
    }

    #[test]
    fn adc_saturates_like_hardware() {
        assert_eq!(S.displacement_to_counts(1.0), i16::MAX);
        assert_eq!(S.displacement_to_counts(-1.0), i16::MIN);
        assert_eq!(S.displacement_to_counts(f64::NAN), 0);
        assert_eq!(S.current_to_counts(-0.5), 0);
        assert_eq!(S.current_to_counts(1e9), u16::MAX);
        assert_eq!(S.current_to_counts(1.3), 1300);
    }

    #[test]
    fn payloads_have_fixed_layout() {
        assert_eq!(core::mem::size_of::<SensorSample>(), 16);
        assert_eq!(core::mem::size_of::<CurrentCommand>(), 28);
    }
}
