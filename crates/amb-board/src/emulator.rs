//! The board in the loop: the plant emulating a board's profile
//! ([`emulate`]; loop rate, scaling and watchdog come from
//! [`amb_config::board::Profile::apply_to_rig`]), a miswired board
//! ([`Miswired`]), and the controller's end that keeps every coil current
//! within the board's limit ([`Clamped`]).
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde_json::{json, Value};

use amb_config::board::Profile;
use amb_link::{Endpoint, LinkError};
use amb_signals::{CurrentCommand, SensorSample, AXES, AXIS_NAMES};

use crate::{refuse, BoardError};

/// The controller's end with the board's current limit: every coil
/// reference above `max_counts` is clamped to it before it is sent (the
/// board would reject the whole command); the clamped commands are counted
/// in a shared counter. No allocation, no lock.
pub struct Clamped<L> {
    inner: L,
    max_counts: u16,
    clamped: Arc<AtomicU64>,
}

impl<L> Clamped<L> {
    /// Wraps `inner`; `clamped` counts the commands that needed it.
    pub fn new(inner: L, max_counts: u16, clamped: Arc<AtomicU64>) -> Self {
        Self {
            inner,
            max_counts,
            clamped,
        }
    }
}

impl<L: Endpoint<Tx = CurrentCommand, Rx = SensorSample>> Endpoint for Clamped<L> {
    type Tx = CurrentCommand;
    type Rx = SensorSample;
    #[inline]
    fn send(&mut self, msg: &CurrentCommand) -> Result<(), LinkError> {
        if msg.coil_counts.iter().any(|&c| c > self.max_counts) {
            let mut m = *msg;
            for c in m.coil_counts.iter_mut() {
                *c = (*c).min(self.max_counts);
            }
            self.clamped.fetch_add(1, Ordering::Relaxed);
            return self.inner.send(&m);
        }
        self.inner.send(msg)
    }
    amb_link::forward_endpoint!(
        self.inner => try_recv, recv_until, stats, name, set_tx_faults, send_status, peer_status
    );
}

/// Axis index of a name (`x1`, `y1`, `x2`, `y2`, `z`).
pub fn axis_index(name: &str) -> Result<usize, BoardError> {
    AXIS_NAMES.iter().position(|a| *a == name).ok_or_else(|| {
        BoardError::bad_input(format!(
            "axis \"{name}\" is not an axis (allowed: {})",
            AXIS_NAMES.join(", ")
        ))
    })
}

/// The emulated board's wiring fault: the listed axes are wired mirrored,
/// sensor and coil pair both reversed (the sensor reports minus the
/// displacement, the + and - coil commands are swapped), as a board whose
/// axis connector is turned round. The loop still closes, so a controller
/// still levitates; only the world's reference (gravity at rest) shows it.
/// Wraps the plant's end; no allocation.
pub struct Miswired<L> {
    inner: L,
    flip: [bool; AXES],
}

impl<L> Miswired<L> {
    /// Wraps `inner`, flipping the axes set in `flip`.
    pub fn new(inner: L, flip: [bool; AXES]) -> Self {
        Self { inner, flip }
    }
    #[inline]
    fn swap(&self, mut c: CurrentCommand) -> CurrentCommand {
        for (k, f) in self.flip.iter().enumerate() {
            if *f {
                c.coil_counts.swap(2 * k, 2 * k + 1);
            }
        }
        c
    }
}

impl<L: Endpoint<Tx = SensorSample, Rx = CurrentCommand>> Endpoint for Miswired<L> {
    type Tx = SensorSample;
    type Rx = CurrentCommand;
    #[inline]
    fn send(&mut self, msg: &SensorSample) -> Result<(), LinkError> {
        let mut m = *msg;
        for (c, f) in m.adc_counts.iter_mut().zip(self.flip) {
            if f {
                *c = c.saturating_neg();
            }
        }
        self.inner.send(&m)
    }
    fn try_recv(&mut self) -> Result<Option<CurrentCommand>, LinkError> {
        Ok(self.inner.try_recv()?.map(|c| self.swap(c)))
    }
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<CurrentCommand>, LinkError> {
        Ok(self.inner.recv_until(deadline)?.map(|c| self.swap(c)))
    }
    amb_link::forward_endpoint!(self.inner => stats, name, set_tx_faults, send_status, peer_status);
}

/// The plant as this board: the rotor starts resting on its touchdown
/// bearings, commands with a coil above the board's limit are rejected and
/// counted (`rejected_range`), the status frame goes out at the profile's
/// period.
pub fn emulate(
    p: &Profile,
    plant: &mut amb_plant::Plant,
    cfg: &mut amb_hil::plant_loop::PlantLoopConfig,
) -> Result<(), amb_plant::PlantError> {
    plant.rest_on_touchdown_bearings()?;
    cfg.max_coil_counts = cfg.max_coil_counts.min(p.max_coil_counts());
    cfg.status_interval = p.board_status_interval();
    cfg.heartbeat_timeout_ticks = p.heartbeat_timeout_periods();
    Ok(())
}

/// `--miswire` as a mask; refused without `--board` or for a bad axis.
pub fn miswire_mask(axes: &[String], board: bool) -> Result<[bool; AXES], BoardError> {
    let mut m = [false; AXES];
    if !axes.is_empty() && !board {
        refuse!("--miswire emulates a miswired board: it needs --board PROFILE");
    }
    for a in axes {
        let k =
            axis_index(a.trim()).map_err(|e| BoardError::bad_input(format!("--miswire: {e}")))?;
        m[k] = true;
    }
    Ok(m)
}

/// The emulator's part of the plant summary: the profile and what the
/// board counted.
pub fn emulator_json(
    p: &Profile,
    rep: &amb_hil::plant_loop::PlantLoopReport,
    miswire: &[String],
) -> Value {
    let s = rep.link;
    json!({
        "name": p.name,
        "file": p.origin,
        "bus": p.bus_kind(),
        "loop_rate_hz": p.loop_rate_hz,
        "bus_load_percent": p.bus_load().load() * 100.0,
        "commands_received": s.received,
        "samples_sent": s.sent,
        "rejected_over_limit_or_range": rep.rejected_range,
        "rejected_frames": s.rejected(),
        "rejected_crc": s.rejected_crc,
        "rejected_length": s.rejected_length,
        "rejected_counter": s.rejected_repeated + s.rejected_sequence,
        "foreign_ignored": s.foreign_ignored,
        "watchdog_trips": rep.watchdog.trips,
        "miswired_axes": miswire,
    })
}
