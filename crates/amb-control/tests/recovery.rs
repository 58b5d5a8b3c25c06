//! The supervisor's recovery rules, driven with synthetic samples: a
//! controller started onto a board whose amplifiers are off levitates from
//! where the rotor lies; a short amplifier-off spell is ridden through, a
//! long one lifts the rotor again; a silent plant puts the controller into
//! its safe state, and when the plant is back it carries on or lifts.
use amb_control::{seed_controller, Controller, StartMode, SupervisorState};
use amb_signals::{command_flags, sample_flags, Scaling, SensorSample, AXES};

const T: f64 = 1e-4;
const SC: Scaling = Scaling {
    sensor_m_per_count: 1e-7,
    current_a_per_count: 1e-3,
};
/// The rotor on its TDBs: x1, x2 at -0.125 mm.
const REST: [i16; AXES] = [-1250, 0, -1250, 0, 0];

fn ctrl() -> Controller {
    let mut p = seed_controller(T, SC);
    p.start = StartMode::Run;
    Controller::new(&p).unwrap()
}

fn s(tick: u32, counts: [i16; AXES], flags: u16) -> SensorSample {
    SensorSample {
        tick,
        flags,
        adc_counts: counts,
    }
}

#[test]
fn a_controller_started_onto_amplifiers_that_are_off_levitates_from_the_tdbs() {
    let mut c = ctrl();
    // While the board reports its amplifiers off, the lift waits: ENABLE
    // with the bias currents only, no resting position recorded yet.
    for t in 0..3 {
        let cmd = c.step(&s(t, REST, sample_flags::AMP_OFF));
        assert_eq!(c.state(), SupervisorState::Levitate);
        assert!(cmd.flags & command_flags::ENABLE != 0);
        assert_eq!(c.resting_position_m(), None);
        // Bias 1.3 A radial, 1.5 A axial (seed controller), the PID reset
        // on the measurement: no control current.
        assert_eq!(cmd.coil_counts[0], 1300, "{cmd:?}");
        assert_eq!(cmd.coil_counts[1], 1300, "{cmd:?}");
        assert_eq!(cmd.coil_counts[8], 1500, "{cmd:?}");
    }
    // The amplifiers on: the lift starts from where the rotor lies.
    c.step(&s(3, REST, 0));
    let rest = c.resting_position_m().unwrap();
    assert!((rest[0] + 0.125e-3).abs() < 1e-12, "{rest:?}");
    assert_eq!(c.recoveries(), 1);
    let mut t = 4;
    while c.state() == SupervisorState::Levitate {
        c.step(&s(t, REST, 0));
        t += 1;
        assert!(t < 20_000, "the lift never ends");
    }
    assert_eq!(c.state(), SupervisorState::Run);
    // The seed limits lift 0.125 mm in 0.13 s.
    assert!((1200..1500).contains(&t), "lift took {t} samples");
}

#[test]
fn a_controller_started_normally_runs_at_once() {
    let mut c = ctrl();
    c.step(&s(0, [0; AXES], 0));
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.recoveries(), 0);
}

#[test]
fn short_amplifier_off_spells_are_ridden_through_long_ones_lift_the_rotor_again() {
    let mut c = ctrl();
    let limit = (0.005 / T).ceil() as u32; // relevitate_after_amp_off_s
    for t in 0..100 {
        c.step(&s(t, [0; AXES], 0));
    }
    let integral = c.axis(0).integral_a();
    for t in 100..100 + limit {
        c.step(&s(t, [0; AXES], sample_flags::AMP_OFF));
        assert_eq!(c.state(), SupervisorState::Run, "sample {t}");
    }
    c.step(&s(100 + limit, [0; AXES], 0));
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.recoveries(), 0);
    assert_eq!(c.axis(0).integral_a(), integral, "the PID state is kept");
    // One sample more than the limit: the rotor is taken for fallen.
    let t0 = 200;
    for t in t0..=t0 + limit {
        c.step(&s(t, REST, sample_flags::AMP_OFF));
    }
    assert_eq!(c.state(), SupervisorState::Levitate);
    assert_eq!(c.recoveries(), 1);
}

#[test]
fn a_silent_plant_gives_the_safe_state_and_the_controller_resumes_or_lifts() {
    for amp_off in [false, true] {
        let mut c = ctrl();
        for t in 0..50 {
            c.step(&s(t, [0; AXES], 0));
        }
        let integral = c.axis(0).integral_a();
        c.plant_silent();
        assert_eq!(c.state(), SupervisorState::Idle);
        let safe = c.safe_command(49);
        assert_eq!(safe.flags, command_flags::FAULT);
        assert_eq!(safe.answers_tick, 49);
        assert!(safe.coil_counts.iter().all(|&n| n == 0));
        let flags = if amp_off { sample_flags::AMP_OFF } else { 0 };
        let cmd = c.step(&s(60, [0; AXES], flags));
        assert!(cmd.flags & command_flags::ENABLE != 0);
        if amp_off {
            // The board dropped the rotor: lift it again.
            assert_eq!(c.state(), SupervisorState::Levitate);
            assert_eq!(c.recoveries(), 1);
        } else {
            // The board held the last command: carry on where it was.
            assert_eq!(c.state(), SupervisorState::Run);
            assert_eq!(c.recoveries(), 0);
            assert!((c.axis(0).integral_a() - integral).abs() < 1e-12);
        }
    }
}
