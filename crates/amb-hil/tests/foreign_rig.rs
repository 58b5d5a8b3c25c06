//! A second rig's messages on the link stop the loops instead of mixing in
//! (issue 19, item 1). One rig's ticks only go up and its controller only
//! answers samples it was sent, so:
//! - a command answering a sample the plant has not sent yet comes from
//!   another rig's controller: the plant stops with `ForeignController`;
//! - a sample older than one already answered comes from another rig's
//!   plant: the controller stops with `ForeignPlant`.
//!
//! Each loop runs against its real peer over an in-process link, with one
//! foreign message slipped in by a wrapper end; lockstep, so the tick at
//! which it arrives is exact.
use std::time::{Duration, Instant};

use amb_control::{seed_controller, Controller};
use amb_hil::ctrl_loop::{self, CtrlLoopConfig, CtrlLoopError};
use amb_hil::plant_loop::{self, PlantLoopConfig, PlantLoopError};
use amb_hil::trace::{LevitationCheck, Recorder, TraceSink};
use amb_link::inproc::{InprocCtrlEnd, InprocPlantEnd};
use amb_link::{Endpoint, LinkError};
use amb_plant::{seed_rig, RigidPlant};
use amb_signals::{CurrentCommand, SensorSample};

/// The tick after which the foreign message comes.
const AT_TICK: u32 = 500;

/// A plant end that, once sample `AT_TICK` was sent, receives one command
/// from a controller 1,000 ticks ahead.
struct ForeignCommand {
    inner: InprocPlantEnd,
    newest_sent: u32,
    injected: bool,
}

impl ForeignCommand {
    fn inject(&mut self) -> Option<CurrentCommand> {
        if self.injected || self.newest_sent < AT_TICK {
            return None;
        }
        self.injected = true;
        Some(CurrentCommand {
            answers_tick: self.newest_sent + 1000,
            flags: amb_signals::command_flags::ENABLE,
            coil_counts: [0; 10],
        })
    }
}

impl Endpoint for ForeignCommand {
    type Tx = SensorSample;
    type Rx = CurrentCommand;
    fn send(&mut self, msg: &SensorSample) -> Result<(), LinkError> {
        self.newest_sent = self.newest_sent.max(msg.tick);
        self.inner.send(msg)
    }
    fn try_recv(&mut self) -> Result<Option<CurrentCommand>, LinkError> {
        match self.inject() {
            Some(c) => Ok(Some(c)),
            None => self.inner.try_recv(),
        }
    }
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<CurrentCommand>, LinkError> {
        match self.inject() {
            Some(c) => Ok(Some(c)),
            None => self.inner.recv_until(deadline),
        }
    }
    amb_link::forward_endpoint!(self.inner => stats, name, set_tx_faults, send_status, peer_status);
}

/// A controller end that, once sample `AT_TICK` was received, receives
/// one sample of tick 100 from a plant behind it.
struct ForeignSample {
    inner: InprocCtrlEnd,
    seen: u32,
    injected: bool,
}

impl ForeignSample {
    fn pass(&mut self, s: Option<SensorSample>) -> Option<SensorSample> {
        if let Some(s) = s {
            self.seen = self.seen.max(s.tick);
            if !self.injected && s.tick > AT_TICK {
                self.injected = true;
                return Some(SensorSample { tick: 100, ..s });
            }
        }
        s
    }
}

impl Endpoint for ForeignSample {
    type Tx = CurrentCommand;
    type Rx = SensorSample;
    fn send(&mut self, msg: &CurrentCommand) -> Result<(), LinkError> {
        self.inner.send(msg)
    }
    fn try_recv(&mut self) -> Result<Option<SensorSample>, LinkError> {
        let s = self.inner.try_recv()?;
        Ok(self.pass(s))
    }
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<SensorSample>, LinkError> {
        let s = self.inner.recv_until(deadline)?;
        Ok(self.pass(s))
    }
    amb_link::forward_endpoint!(self.inner => stats, name, set_tx_faults, send_status, peer_status);
}

fn parts() -> (RigidPlant, Controller, PlantLoopConfig, CtrlLoopConfig) {
    let rig = seed_rig();
    let plant = RigidPlant::new(&rig).unwrap();
    let ctrl = Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap();
    let pcfg = PlantLoopConfig {
        steps: 2000,
        handshake_timeout: Duration::from_secs(5),
        ..Default::default()
    };
    let ccfg = CtrlLoopConfig {
        sample_timeout: Duration::from_secs(2),
        ..Default::default()
    };
    (plant, ctrl, pcfg, ccfg)
}

fn recorder() -> (amb_hil::trace::RecordTx, Recorder) {
    let check = LevitationCheck {
        settle_s: 0.2,
        band_m: [30e-6, 30e-6, 30e-6, 30e-6, 40e-6],
    };
    Recorder::start(TraceSink::new(check, None).unwrap(), 4096)
}

#[test]
fn a_command_answering_a_sample_not_sent_yet_stops_the_plant() {
    let (mut plant, mut ctrl, pcfg, ccfg) = parts();
    let (tx, rec) = recorder();
    let (pe, mut ce) = amb_link::inproc::pair(64);
    let mut pe = ForeignCommand {
        inner: pe,
        newest_sent: 0,
        injected: false,
    };
    let r = std::thread::scope(|s| {
        s.spawn(move || ctrl_loop::run(&mut ctrl, &mut ce, &ccfg));
        plant_loop::handshake(&mut pe, pcfg.handshake_timeout).unwrap();
        plant_loop::run(&mut plant, &mut pe, &pcfg, &tx)
    });
    drop(rec);
    match r {
        Err(PlantLoopError::ForeignController {
            answers_tick,
            newest_sent,
        }) => {
            assert_eq!(newest_sent, AT_TICK);
            assert_eq!(answers_tick, AT_TICK + 1000);
        }
        other => panic!("the plant ran on: {other:?}"),
    }
    let text = PlantLoopError::ForeignController {
        answers_tick: 1500,
        newest_sent: 500,
    }
    .to_string();
    assert!(
        text.contains("another rig's controller is on this link"),
        "{text}"
    );
}

#[test]
fn a_sample_older_than_one_answered_stops_the_controller() {
    let (mut plant, mut ctrl, pcfg, ccfg) = parts();
    let (tx, rec) = recorder();
    let (mut pe, ce) = amb_link::inproc::pair(64);
    let mut ce = ForeignSample {
        inner: ce,
        seen: 0,
        injected: false,
    };
    let r = std::thread::scope(|s| {
        let c = s.spawn(move || ctrl_loop::run(&mut ctrl, &mut ce, &ccfg));
        plant_loop::handshake(&mut pe, pcfg.handshake_timeout).unwrap();
        // The plant loses its controller and ends on its own.
        let _ = plant_loop::run(&mut plant, &mut pe, &pcfg, &tx);
        c.join().unwrap()
    });
    drop(rec);
    match r {
        Err(CtrlLoopError::ForeignPlant { tick, answered }) => {
            assert_eq!(tick, 100);
            assert_eq!(answered, AT_TICK);
        }
        other => panic!("the controller ran on: {other:?}"),
    }
}
