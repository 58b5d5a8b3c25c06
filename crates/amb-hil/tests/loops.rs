//! The loops against an independent implementation of the timing rule: the
//! one-thread interleaving in `sim::run_direct` must give the same trace,
//! bit for bit, as the plant loop and controller loop on two threads over
//! the in-process link, in lockstep and in real time when nothing is late.
use std::time::Duration;

use amb_control::{seed_controller, Controller};
use amb_hil::ctrl_loop::CtrlLoopConfig;
use amb_hil::plant_loop::PlantLoopConfig;
use amb_hil::sim::{run_direct, run_inproc};
use amb_hil::trace::{LevitationCheck, Recorder, TraceSink, TraceSummary};
use amb_hil::Mode;
use amb_plant::{seed_rig, RigidPlant};
use amb_rt::OverrunPolicy;

fn check() -> LevitationCheck {
    LevitationCheck {
        settle_s: 0.2,
        band_m: [30e-6, 30e-6, 30e-6, 30e-6, 40e-6],
    }
}

fn controller() -> Controller {
    let rig = seed_rig();
    Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap()
}

fn direct(steps: u64) -> TraceSummary {
    let rig = seed_rig();
    let mut plant = RigidPlant::new(&rig).unwrap();
    let mut ctrl = controller();
    let mut sink = TraceSink::new(check(), None).unwrap();
    run_direct(&mut plant, &mut ctrl, steps, &mut sink).unwrap();
    sink.finish().unwrap()
}

fn looped(mode: Mode, steps: u64) -> (TraceSummary, amb_hil::plant_loop::PlantLoopReport) {
    let rig = seed_rig();
    let mut plant = RigidPlant::new(&rig).unwrap();
    let cfg = PlantLoopConfig {
        mode,
        steps,
        command_timeout: Duration::from_secs(5),
        handshake_timeout: Duration::from_secs(5),
        busy_tail_ns: 0,
        answer_poll_ns: 50_000,
        min_answer_wait_ns: 20_000,
        overrun: OverrunPolicy::CatchUp,
        ..Default::default()
    };
    let (tx, rec) = Recorder::start(TraceSink::new(check(), None).unwrap(), steps as usize + 16);
    let (prep, crep, _) = run_inproc(
        &mut plant,
        controller(),
        &cfg,
        &CtrlLoopConfig {
            expected_period: (mode == Mode::Realtime).then(|| Duration::from_micros(100)),
            ..Default::default()
        },
        None,
        &tx,
    )
    .unwrap();
    // In real time a backlog after a stall is answered by its newest sample
    // only; every sample is either answered or counted as missed.
    assert_eq!(crep.samples + crep.missed_samples, steps);
    if mode == Mode::Lockstep {
        assert_eq!(crep.samples, steps);
    }
    assert!(crep.ended_cleanly);
    (rec.finish().unwrap(), prep)
}

#[test]
fn lockstep_loops_reproduce_the_direct_interleaving_bit_for_bit() {
    let d = direct(3000);
    let (l, rep) = looped(Mode::Lockstep, 3000);
    assert_eq!(rep.steps, 3000);
    assert_eq!(rep.late_commands, 0);
    assert_eq!(l.rows, 3000);
    assert_eq!(l.digest, d.digest);
    assert!(d.levitated, "{d:?}");
}

#[test]
fn realtime_run_without_late_commands_has_the_lockstep_digest() {
    // Real time is at the mercy of a shared machine: retry a few times for
    // a run with no late command; whatever happens, the counters must add up.
    let d = direct(2000);
    for _ in 0..5 {
        let (t, rep) = looped(Mode::Realtime, 2000);
        assert_eq!(rep.steps, 2000);
        assert_eq!(rep.wakeup.len(), 2000);
        if rep.late_commands == 0 {
            assert_eq!(t.digest, d.digest);
            return;
        }
        assert_ne!(t.digest, d.digest, "late commands change what is applied");
    }
    eprintln!(
        "no real-time run without late commands on this machine; digest equality not checked"
    );
}

#[test]
fn direct_sim_is_deterministic() {
    assert_eq!(direct(1000), direct(1000));
}
