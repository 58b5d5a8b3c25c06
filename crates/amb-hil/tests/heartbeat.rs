//! The board's controller-heartbeat timeout acts on the amplifiers: a
//! plant end whose peer reports a heartbeat every 10 ticks until tick
//! 1,000 and none after (the controller's commands keep coming) trips once,
//! 50 ticks after the last heartbeat, and keeps the amplifiers off to the
//! end; with heartbeats all along nothing trips. Lockstep: exact ticks.
use std::time::{Duration, Instant};

use amb_control::{seed_controller, Controller};
use amb_hil::ctrl_loop::{self, CtrlLoopConfig};
use amb_hil::plant_loop::{self, PlantLoopConfig, PlantLoopReport};
use amb_hil::trace::{LevitationCheck, Recorder, TraceSink};
use amb_link::inproc::InprocPlantEnd;
use amb_link::{Endpoint, LinkError, PeerStatus};
use amb_plant::{seed_rig, RigidPlant};
use amb_signals::{CurrentCommand, SensorSample};

/// An in-process plant end whose peer "sent" a heartbeat every 10 ticks
/// sent, up to tick `until`.
struct Heartbeats {
    inner: InprocPlantEnd,
    /// Ticks sent so far (the highest tick + 1).
    sent: u64,
    until: u64,
}

impl Endpoint for Heartbeats {
    type Tx = SensorSample;
    type Rx = CurrentCommand;
    fn send(&mut self, msg: &SensorSample) -> Result<(), LinkError> {
        // Ticks sent, not sends: a lockstep plant resends a sample when the
        // controller is slow to answer (a loaded machine), and a resend is
        // no new heartbeat.
        self.sent = self.sent.max(u64::from(msg.tick) + 1);
        self.inner.send(msg)
    }
    fn try_recv(&mut self) -> Result<Option<CurrentCommand>, LinkError> {
        self.inner.try_recv()
    }
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<CurrentCommand>, LinkError> {
        self.inner.recv_until(deadline)
    }
    fn peer_status(&self) -> Option<PeerStatus> {
        Some(PeerStatus {
            last: None,
            received: self.sent.min(self.until) / 10,
            rejected: 0,
        })
    }
    amb_link::forward_endpoint!(self.inner => stats, name, set_tx_faults, send_status);
}

fn run(until: u64) -> PlantLoopReport {
    let rig = seed_rig();
    let mut plant = RigidPlant::new(&rig).unwrap();
    let mut ctrl = Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap();
    let cfg = PlantLoopConfig {
        steps: 3000,
        handshake_timeout: Duration::from_secs(5),
        heartbeat_timeout_ticks: 50,
        ..Default::default()
    };
    let check = LevitationCheck {
        settle_s: 0.2,
        band_m: [30e-6, 30e-6, 30e-6, 30e-6, 40e-6],
    };
    let (tx, rec) = Recorder::start(TraceSink::new(check, None).unwrap(), 4096);
    let (pe, mut ce) = amb_link::inproc::pair(64);
    let mut pe = Heartbeats {
        inner: pe,
        sent: 0,
        until,
    };
    let rep = std::thread::scope(|s| {
        let c = s.spawn(move || ctrl_loop::run(&mut ctrl, &mut ce, &CtrlLoopConfig::default()));
        plant_loop::handshake(&mut pe, cfg.handshake_timeout).unwrap();
        let rep = plant_loop::run(&mut plant, &mut pe, &cfg, &tx).unwrap();
        c.join().unwrap().unwrap();
        rep
    });
    rec.finish().unwrap();
    rep
}

#[test]
fn a_board_whose_controller_heartbeat_stops_switches_its_amplifiers_off() {
    let rep = run(1000);
    assert_eq!(rep.watchdog.heartbeat_trips, 1, "{:?}", rep.watchdog);
    assert_eq!(rep.watchdog.trips, 1, "{:?}", rep.watchdog);
    assert!(rep.watchdog.off_at_end);
    // The 100th heartbeat is seen at tick 1000 (after the 1000th sample
    // went out); the amplifiers go off at the first tick more than 50
    // ticks later, 1051, and stay off to the end (tick 2999).
    let off = rep.watchdog.longest_off_ticks;
    assert_eq!(off, 3000 - (1000 + 51), "{:?}", rep.watchdog);
    let ok = run(u64::MAX);
    assert_eq!(ok.watchdog.trips, 0, "{:?}", ok.watchdog);
}
