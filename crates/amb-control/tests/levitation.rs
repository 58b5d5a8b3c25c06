//! Lift-off from the touchdown bearings and landing, driven with synthetic
//! samples (the rotor "stays" wherever the samples say): the supervisor's
//! setpoints are checked bit for bit against the [`Ramp`], the transitions
//! at their sample counts, and `step` for allocations.
use amb_control::{
    seed_controller, ControlError, Controller, ControllerParams, FaultCause, LevitationParams,
    Ramp, StartMode, SupervisorState,
};
use amb_signals::{command_flags, sample_flags, Scaling, SensorSample, AXES, COILS};

#[global_allocator]
static A: amb_testkit::CountingAlloc = amb_testkit::CountingAlloc;

const T: f64 = 1e-4;
const SC: Scaling = Scaling {
    sensor_m_per_count: 1e-7,
    current_a_per_count: 1e-3,
};
/// The rotor resting on the TDBs: x1, x2 at about -0.125 mm, the rest off
/// centre by a few um (counts of 0.1 um).
const REST: [i16; AXES] = [-1250, 30, -1240, -20, 100];

/// The seed controller with working setpoints off the centre (so that the
/// axes move different distances) and the given start mode.
fn params(start: StartMode) -> ControllerParams {
    let mut p = seed_controller(T, SC);
    p.start = start;
    p.axes[0].setpoint_m = 10e-6;
    p.axes[4].setpoint_m = -5e-6;
    p
}

fn sample(tick: u32, counts: [i16; AXES]) -> SensorSample {
    SensorSample {
        tick,
        flags: 0,
        adc_counts: counts,
    }
}

fn meters(counts: [i16; AXES]) -> [f64; AXES] {
    counts.map(|c| SC.counts_to_displacement_m(c))
}

fn working(p: &ControllerParams) -> [f64; AXES] {
    p.axes.map(|a| a.setpoint_m)
}

/// The ramp the supervisor must use from `from` to `to`, and its sample
/// count `ceil(duration / T)`.
fn expected_ramp(p: &ControllerParams, from: [f64; AXES], to: [f64; AXES]) -> (Ramp, u64) {
    let d = (0..AXES)
        .map(|k| (to[k] - from[k]).abs())
        .fold(0.0, f64::max);
    let l = &p.levitation;
    let r = Ramp::new(d, l.ramp_velocity_m_s, l.ramp_accel_m_s2, l.ramp_jerk_m_s3);
    let n = (r.duration_s() / T).ceil() as u64;
    (r, n)
}

/// `from + (to - from) s(n T)`, the setpoint of ramp sample `n < N`.
fn on_ramp(r: &Ramp, n: u64, from: [f64; AXES], to: [f64; AXES]) -> [f64; AXES] {
    let s = r.fraction(n as f64 * T);
    std::array::from_fn(|k| from[k] + (to[k] - from[k]) * s)
}

/// Drive a levitation from `REST` and check it sample by sample; returns
/// the next tick.
fn lift(c: &mut Controller, mut tick: u32) -> u32 {
    let p = *c.params();
    let (y0, sp) = (meters(REST), working(&p));
    let (ramp, n_ramp) = expected_ramp(&p, y0, sp);
    assert!(n_ramp > 100, "a real ramp: {n_ramp} samples");
    for n in 0..=n_ramp {
        assert_eq!(c.state(), SupervisorState::Levitate, "sample {n}");
        let cmd = c.step(&sample(tick, REST));
        tick += 1;
        assert_eq!(cmd.flags, command_flags::ENABLE, "sample {n}");
        if n == 0 {
            // Recorded the resting position; PID reset and setpoint at the
            // measurement: zero error, so exactly the bias currents.
            assert_eq!(c.resting_position_m(), Some(y0));
            assert_eq!(c.control_current_a(), [0.0; AXES]);
            let bias = p.axes.map(|a| SC.current_to_counts(a.bias_current_a));
            let expect: [u16; COILS] = std::array::from_fn(|i| bias[i / 2]);
            assert_eq!(cmd.coil_counts, expect);
        }
        if n < n_ramp {
            assert_eq!(c.setpoint_m(), on_ramp(&ramp, n, y0, sp), "sample {n}");
        } else {
            assert_eq!(c.setpoint_m(), sp, "the last sample is at the target");
        }
    }
    assert_eq!(c.state(), SupervisorState::Run, "Run after sample N");
    tick
}

#[test]
fn levitate_follows_the_ramp_bit_for_bit_and_ends_in_run_at_its_duration() {
    let p = params(StartMode::Idle);
    let mut c = Controller::new(&p).unwrap();
    assert_eq!(c.state(), SupervisorState::Idle);
    // Some Idle samples first: nothing recorded yet.
    for k in 0..5 {
        assert_eq!(c.step(&sample(k, REST)).flags, 0);
    }
    assert_eq!(c.resting_position_m(), None);
    c.levitate();
    let tick = lift(&mut c, 5);
    // All axes arrive together: the largest move (x1: 0.135 mm) sets the
    // ramp, and mid-way every axis has done the same fraction of its own.
    let (y0, sp) = (meters(REST), working(&p));
    let (ramp, n_ramp) = expected_ramp(&p, y0, sp);
    assert!(((sp[0] - y0[0]) - (10e-6 + 0.125e-3)).abs() < 1e-15);
    let mid = on_ramp(&ramp, n_ramp / 2, y0, sp);
    let f0 = (mid[0] - y0[0]) / (sp[0] - y0[0]);
    for k in 1..AXES {
        let fk = (mid[k] - y0[k]) / (sp[k] - y0[k]);
        assert!((fk - f0).abs() < 1e-9, "axis {k}: {fk} vs {f0}");
    }
    // Run stays at the working setpoints.
    c.step(&sample(tick, [0; AXES]));
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.setpoint_m(), sp);
}

#[test]
fn land_ramps_back_to_the_recorded_rest_then_idle_after_settle() {
    let p = params(StartMode::Idle);
    let mut c = Controller::new(&p).unwrap();
    c.levitate();
    let mut tick = lift(&mut c, 0);
    for _ in 0..50 {
        c.step(&sample(tick, [0; AXES]));
        tick += 1;
    }
    c.land();
    assert_eq!(c.state(), SupervisorState::Land);
    let (y0, sp) = (meters(REST), working(&p));
    let (ramp, n_ramp) = expected_ramp(&p, sp, y0);
    let n_settle = (p.levitation.settle_s / T).ceil() as u64;
    assert_eq!(n_settle, 1000);
    for n in 0..=n_ramp + n_settle {
        assert_eq!(c.state(), SupervisorState::Land, "sample {n}");
        let cmd = c.step(&sample(tick, [0; AXES]));
        tick += 1;
        assert_eq!(cmd.flags, command_flags::ENABLE, "sample {n}");
        if n < n_ramp {
            assert_eq!(c.setpoint_m(), on_ramp(&ramp, n, sp, y0), "sample {n}");
        } else {
            assert_eq!(c.setpoint_m(), y0, "sample {n}: at the resting position");
        }
    }
    assert_eq!(c.state(), SupervisorState::Idle);
    let cmd = c.step(&sample(tick, REST));
    assert_eq!(cmd.flags, 0);
    assert_eq!(cmd.coil_counts, [0; COILS]);
    assert_eq!(c.control_current_a(), [0.0; AXES]);
    // And up again: a second levitation records afresh.
    c.levitate();
    lift(&mut c, tick + 1);
}

#[test]
fn land_without_a_recorded_rest_goes_to_the_configured_landing_target() {
    let p = params(StartMode::Run);
    let target = p.levitation.landing_target_m;
    assert_eq!(target, [-0.125e-3, 0.0, -0.125e-3, 0.0, 0.0]);
    let mut c = Controller::new(&p).unwrap();
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.resting_position_m(), None);
    for k in 0..10 {
        c.step(&sample(k, [0; AXES]));
    }
    c.land();
    let (ramp, n_ramp) = expected_ramp(&p, working(&p), target);
    let n_settle = (p.levitation.settle_s / T).ceil() as u64;
    for n in 0..=n_ramp + n_settle {
        c.step(&sample(10 + n as u32, [0; AXES]));
        if n < n_ramp {
            assert_eq!(c.setpoint_m(), on_ramp(&ramp, n, working(&p), target));
        } else {
            assert_eq!(c.setpoint_m(), target);
        }
    }
    assert_eq!(c.state(), SupervisorState::Idle);
}

#[test]
fn trip_during_levitate_and_land_faults_and_latches() {
    let p = params(StartMode::Idle);
    let mut c = Controller::new(&p).unwrap();
    c.levitate();
    for k in 0..100 {
        c.step(&sample(k, REST));
    }
    assert_eq!(c.state(), SupervisorState::Levitate);
    // y2 beyond its 0.2 mm trip limit.
    let cmd = c.step(&sample(100, [0, 0, 0, 2001, 0]));
    assert_eq!(cmd.flags, command_flags::FAULT);
    assert_eq!(cmd.coil_counts, [0; COILS]);
    assert_eq!(
        c.state(),
        SupervisorState::Fault(FaultCause::Trip { axis: 3 })
    );
    c.levitate();
    c.land();
    c.enable();
    c.disable();
    assert!(matches!(c.state(), SupervisorState::Fault(_)));
    assert_eq!(c.step(&sample(101, REST)).flags, command_flags::FAULT);
    c.reset();
    assert_eq!(c.state(), SupervisorState::Idle);
    assert_eq!(c.resting_position_m(), None);

    // In Land too, and from the plant's FAULT flag.
    let mut c = Controller::new(&params(StartMode::Run)).unwrap();
    c.land();
    c.step(&sample(0, [0; AXES]));
    assert_eq!(c.state(), SupervisorState::Land);
    c.step(&sample(1, [0, 0, 0, 0, -3001]));
    assert_eq!(
        c.state(),
        SupervisorState::Fault(FaultCause::Trip { axis: 4 })
    );
    let mut c = Controller::new(&params(StartMode::Levitate)).unwrap();
    let mut s = sample(0, REST);
    s.flags = sample_flags::FAULT;
    assert_eq!(c.step(&s).flags, command_flags::FAULT);
    assert_eq!(c.state(), SupervisorState::Fault(FaultCause::PlantFault));
    assert_eq!(
        c.resting_position_m(),
        None,
        "a faulted sample records nothing"
    );
}

#[test]
fn start_mode_levitate_lifts_from_the_first_sample_and_after_reset() {
    let mut c = Controller::new(&params(StartMode::Levitate)).unwrap();
    assert_eq!(c.state(), SupervisorState::Levitate);
    let tick = lift(&mut c, 0);
    c.step(&sample(tick, [0; AXES]));
    c.reset();
    assert_eq!(c.state(), SupervisorState::Levitate);
    assert_eq!(c.resting_position_m(), None);
    assert_eq!(c.axis(0).integral_a(), 0.0);
    lift(&mut c, tick + 1);
}

#[test]
fn levitate_at_the_setpoint_is_in_run_after_one_sample() {
    let mut p = params(StartMode::Idle);
    let at_setpoint = [100, 0, 0, 0, -50]; // x1 = 10 um, z = -5 um
    for (a, y) in p.axes.iter_mut().zip(meters(at_setpoint)) {
        a.setpoint_m = y; // bit for bit what the controller measures
    }
    let mut c = Controller::new(&p).unwrap();
    c.levitate();
    c.step(&sample(0, at_setpoint));
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.setpoint_m(), working(&p));
}

#[test]
fn disable_drops_a_lift_or_a_landing_and_enable_steps_to_run() {
    let p = params(StartMode::Idle);
    let mut c = Controller::new(&p).unwrap();
    c.land(); // not from Idle
    assert_eq!(c.state(), SupervisorState::Idle);
    c.levitate();
    c.step(&sample(0, REST));
    c.disable();
    assert_eq!(c.state(), SupervisorState::Idle);
    assert_eq!(c.step(&sample(1, REST)).flags, 0);
    c.enable();
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.setpoint_m(), working(&p));
    c.levitate(); // not from Run
    assert_eq!(c.state(), SupervisorState::Run);
    c.land();
    c.step(&sample(2, [0; AXES]));
    c.disable();
    assert_eq!(c.state(), SupervisorState::Idle);
    // enable() after a landing returns to the working setpoints.
    c.enable();
    c.step(&sample(3, [0; AXES]));
    assert_eq!(c.setpoint_m(), working(&p));
}

#[test]
fn levitation_parameters_are_validated_with_field_and_range() {
    let mut p = params(StartMode::Idle);
    p.levitation.ramp_jerk_m_s3 = 0.0;
    assert_eq!(
        Controller::new(&p).unwrap_err(),
        ControlError::OutOfRange {
            axis: None,
            field: "levitation.ramp_jerk_m_s3",
            value: 0.0,
            min: 1e-6,
            max: 1e6
        }
    );
    let mut p = params(StartMode::Idle);
    p.levitation.settle_s = f64::NAN;
    let e = Controller::new(&p).unwrap_err();
    assert!(matches!(
        e,
        ControlError::OutOfRange {
            field: "levitation.settle_s",
            ..
        }
    ));
    for (field, set) in [
        ("levitation.ramp_velocity_m_s", 0),
        ("levitation.ramp_accel_m_s2", 1),
    ] {
        let mut p = params(StartMode::Idle);
        let l = &mut p.levitation;
        *[&mut l.ramp_velocity_m_s, &mut l.ramp_accel_m_s2][set] = -1.0;
        assert!(
            matches!(Controller::new(&p), Err(ControlError::OutOfRange { field: f, .. }) if f == field)
        );
    }
    // A landing target beyond the trip limit would trip the landing itself.
    let mut p = params(StartMode::Idle);
    p.levitation.landing_target_m[2] = -0.21e-3;
    let e = Controller::new(&p).unwrap_err();
    assert_eq!(
        e,
        ControlError::OutOfRange {
            axis: Some(2),
            field: "levitation.landing_target_m",
            value: -0.21e-3,
            min: -0.2e-3,
            max: 0.2e-3
        }
    );
    assert!(e
        .to_string()
        .contains("axis x2 levitation.landing_target_m"));
    assert_eq!(LevitationParams::default(), LevitationParams::DEFAULT);
}

#[test]
fn lift_run_land_cycle_does_not_allocate() {
    let mut c = Controller::new(&params(StartMode::Levitate)).unwrap();
    let mut tick = 0;
    let mut states = [0u32; 4];
    let ((), allocated) = amb_testkit::count_allocations(|| {
        for cycle in 0..2 {
            if cycle == 1 {
                c.levitate();
            }
            while c.state() == SupervisorState::Levitate {
                c.step(&sample(tick, REST));
                tick += 1;
                states[0] += 1;
            }
            for _ in 0..100 {
                c.step(&sample(tick, [3, -2, 1, 0, 5]));
                tick += 1;
                states[1] += 1;
            }
            c.land();
            while c.state() == SupervisorState::Land {
                c.step(&sample(tick, REST));
                tick += 1;
                states[2] += 1;
            }
            c.step(&sample(tick, REST));
            tick += 1;
            states[3] += 1;
        }
    });
    assert_eq!(allocated, 0);
    amb_testkit::assert_counter_counts();
    assert!(states.iter().all(|&n| n > 0), "{states:?}");
    assert_eq!(c.state(), SupervisorState::Idle);
}
