//! Unit tests against closed forms.
use super::*;

const T: f64 = 1e-4;
const SC: Scaling = Scaling {
    sensor_m_per_count: 1e-7,
    current_a_per_count: 1e-3,
};

fn axis() -> AxisParams {
    AxisParams {
        kp_a_per_m: 0.0,
        ki_a_per_m_s: 0.0,
        kd_a_s_per_m: 0.0,
        d_filter_hz: 1000.0,
        bias_current_a: 1.0,
        max_control_current_a: 1.0,
        max_coil_current_a: 2.0,
        setpoint_m: 0.0,
        trip_displacement_m: 1e-3,
        filters: [Filter::None; MAX_FILTERS],
    }
}

fn params(a: AxisParams) -> ControllerParams {
    ControllerParams {
        period_s: T,
        scaling: SC,
        axes: [a; AXES],
        start: StartMode::Run,
        levitation: LevitationParams::DEFAULT,
        plant_timeout_periods: 10,
        coordinates: Coordinates::Bearing,
        schedule: GainSchedule::NONE,
    }
}

/// The PID of the axis `a` at the test period.
fn pid_of(a: AxisParams) -> AxisPid {
    AxisPid::new(&a, T)
}

/// The controller with the axis `a` on every axis.
fn ctrl_of(a: AxisParams) -> Controller {
    Controller::new(&params(a)).unwrap()
}

fn sample(tick: u32, counts: [i16; AXES]) -> SensorSample {
    SensorSample {
        tick,
        flags: 0,
        adc_counts: counts,
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    libm::fabs(a - b) <= tol
}

#[test]
fn p_only_is_minus_kp_times_displacement() {
    let mut pid = pid_of(AxisParams {
        kp_a_per_m: 2000.0,
        ..axis()
    });
    for k in 0..10 {
        let y = (k as f64 - 4.0) * 1e-4;
        let ic = pid.update(y);
        assert!(close(ic, -2000.0 * y, 1e-12), "y {y} ic {ic}");
    }
}

#[test]
fn integral_ramp_matches_backward_euler_closed_form() {
    let mut pid = pid_of(AxisParams {
        ki_a_per_m_s: 5.0e4,
        ..axis()
    });
    let y = -1e-5; // error +1e-5
    for k in 0..100 {
        let ic = pid.update(y);
        let expect = (k + 1) as f64 * 5.0e4 * T * 1e-5;
        assert!(close(ic, expect, 1e-12), "k {k}: {ic} vs {expect}");
    }
    // After 100 samples = 10 ms: Ki * e * t = 5e4 * 1e-5 * 0.01 = 5 mA.
    assert!(close(pid.integral_a(), 5e-3, 1e-12));
}

#[test]
fn derivative_filter_step_matches_discrete_closed_form() {
    let kd = 20.0;
    let fd = 1500.0;
    let a = AxisParams {
        kd_a_s_per_m: kd,
        d_filter_hz: fd,
        max_control_current_a: 100.0,
        ..axis()
    };
    let mut pid = pid_of(a);
    assert_eq!(pid.update(0.0), 0.0); // primes, no kick
    let step = 2e-5;
    let tau = 1.0 / (2.0 * PI * fd);
    let p = (2.0 * tau - T) / (2.0 * tau + T);
    let c = 2.0 * kd / (2.0 * tau + T);
    let mut area = 0.0;
    let mut pk = 1.0;
    for k in 0..2000 {
        let d = pid.update(step);
        let expect = -c * step * pk;
        assert!(
            close(d, expect, 1e-12 + 1e-9 * libm::fabs(expect)),
            "k {k}: {d} vs {expect}"
        );
        pk *= p;
        area += d * T;
    }
    // The impulse area of a filtered derivative equals -Kd * step exactly
    // (Tustin preserves the DC gain of the integrated response).
    assert!(close(area, -kd * step, 1e-9 * kd * step), "area {area}");
    // Close to the continuous first-order decay -Kd y / tau exp(-t / tau) at t >= 3T.
    let mut pid = pid_of(a);
    pid.update(0.0);
    for k in 0..20 {
        let d = pid.update(step);
        if k >= 3 {
            let t = k as f64 * T + T / 2.0;
            let cont = -kd * step / tau * libm::exp(-t / tau);
            assert!(
                libm::fabs(d - cont) <= 0.1 * libm::fabs(-kd * step / tau),
                "k {k}: {d} vs {cont}"
            );
        }
    }
}

#[test]
fn setpoint_change_does_not_kick_the_derivative() {
    let mut pid = pid_of(AxisParams {
        kd_a_s_per_m: 20.0,
        ..axis()
    });
    pid.update(0.0);
    pid.setpoint = 1e-5;
    pid.update(0.0);
    assert_eq!(pid.derivative_a(), 0.0);
}

#[test]
fn anti_windup_freezes_integrator_while_saturated_and_recovers_at_once() {
    let lim = 0.455;
    let mut pid = pid_of(AxisParams {
        kp_a_per_m: 1000.0,
        ki_a_per_m_s: 1.0e6,
        max_control_current_a: lim,
        ..axis()
    });
    let y = -1e-4; // e = +1e-4: P = 0.1 A, integral grows 0.01 A per sample
    let mut saturated_at = None;
    for k in 0..1000 {
        let ic = pid.update(y);
        if saturated_at.is_none() && close(ic, lim, 1e-12) {
            saturated_at = Some(k);
        }
        if let Some(ks) = saturated_at {
            // Once saturated it stays at the limit and the integral is frozen.
            assert!(close(ic, lim, 1e-12), "k {k} (saturated at {ks}): {ic}");
            assert!(
                close(pid.integral_a(), lim - 0.1, 1e-12),
                "k {k}: {}",
                pid.integral_a()
            );
        }
    }
    // 0.1 + 0.01 (k+1) first exceeds 0.455 at k = 35; the integral then takes
    // just the headroom: 0.355 A, not 1000 samples' worth (10 A).
    assert_eq!(saturated_at, Some(35));
    let i_sat = pid.integral_a();
    // Error reverses: the output leaves saturation at the first sample.
    let ic = pid.update(1e-4);
    assert!(close(ic, -0.1 + i_sat - 0.01, 1e-12), "ic {ic}");
    // Back at zero error: output equals the (unwound) integral, below the limit.
    let ic = pid.update(0.0);
    assert!(close(ic, i_sat - 0.01, 1e-12), "ic {ic}");
    // A naive integrator would hold 10 A and need ~965 samples to unwind.
}

#[test]
fn anti_windup_integrates_out_of_saturation() {
    // Saturated high by a large P term, but the error is negative: the
    // integrator must keep integrating (it pulls the output out).
    let mut pid = pid_of(AxisParams {
        kp_a_per_m: 1000.0,
        ki_a_per_m_s: 1.0e6,
        max_control_current_a: 0.5,
        ..axis()
    });
    pid.integral_a = 0.5;
    pid.primed = true;
    let ic = pid.update(1e-5); // e = -1e-5: P = -0.01, I -> 0.499
    assert!(close(pid.integral_a(), 0.499, 1e-12));
    assert!(close(ic, 0.489, 1e-12));
}

#[test]
fn output_is_limited() {
    let mut pid = pid_of(AxisParams {
        kp_a_per_m: 1e6,
        max_control_current_a: 0.7,
        ..axis()
    });
    assert_eq!(pid.update(1e-3), -0.7);
    assert_eq!(pid.update(-1e-3), 0.7);
    assert!(close(pid.update(1e-7), -0.1, 1e-12));
}

#[test]
fn bias_and_differential_currents_with_clamping() {
    assert_eq!(differential_currents(1.3, 0.5, 2.6), (1.8, 0.8));
    assert_eq!(differential_currents(1.3, -0.5, 2.6), (0.8, 1.8));
    // i- would be negative: clamped to 0; i+ above i_max: clamped.
    assert_eq!(differential_currents(1.3, 1.5, 2.6), (2.6, 0.0));
    assert_eq!(differential_currents(1.3, -1.5, 2.6), (0.0, 2.6));
    assert_eq!(differential_currents(1.3, 0.0, 1.0), (1.0, 1.0));
}

#[test]
fn command_quantises_and_drives_the_minus_coil_for_positive_displacement() {
    let mut c = ctrl_of(AxisParams {
        kp_a_per_m: 1000.0,
        bias_current_a: 1.3,
        max_coil_current_a: 2.6,
        ..axis()
    });
    // +100 counts = +10 um -> ic = -10 mA: i+ = 1.290 A, i- = 1.310 A.
    let cmd = c.step(&sample(7, [100, -100, 0, 3, -1]));
    assert_eq!(cmd.answers_tick, 7);
    assert_eq!(cmd.flags, command_flags::ENABLE);
    assert_eq!(&cmd.coil_counts[0..2], &[1290, 1310]);
    assert_eq!(&cmd.coil_counts[2..4], &[1310, 1290]);
    assert_eq!(&cmd.coil_counts[4..6], &[1300, 1300]);
    // 0.3 um -> ic = -0.3 mA: rounds to 1300 (1299.7 and 1300.3 counts).
    assert_eq!(&cmd.coil_counts[6..8], &[1300, 1300]);
    // -0.1 um -> +0.1 mA -> rounds to bias.
    assert_eq!(&cmd.coil_counts[8..10], &[1300, 1300]);
    // Sub-count currents round to the nearest count: 1300.7 -> 1301, 1299.3 -> 1299.
    let mut c = ctrl_of(AxisParams {
        kp_a_per_m: 7000.0,
        bias_current_a: 1.3,
        max_coil_current_a: 2.6,
        ..axis()
    });
    let cmd = c.step(&sample(0, [-1, 0, 0, 0, 0]));
    assert_eq!(&cmd.coil_counts[0..2], &[1301, 1299]);
}

#[test]
fn controller_saturates_coils_at_limit() {
    let mut c = ctrl_of(AxisParams {
        kp_a_per_m: 1e5,
        bias_current_a: 1.3,
        max_control_current_a: 2.0,
        max_coil_current_a: 2.6,
        ..axis()
    });
    let cmd = c.step(&sample(0, [-9000, 9000, 0, 0, 0]));
    assert_eq!(&cmd.coil_counts[0..4], &[2600, 0, 0, 2600]);
}

#[test]
fn supervisor_faults_on_plant_fault_flag_and_latches() {
    let mut c = ctrl_of(AxisParams {
        kp_a_per_m: 1000.0,
        ..axis()
    });
    assert_eq!(c.state(), SupervisorState::Run);
    let mut s = sample(1, [0; AXES]);
    s.flags = sample_flags::FAULT;
    let cmd = c.step(&s);
    assert_eq!(cmd.flags, command_flags::FAULT);
    assert_eq!(cmd.coil_counts, [0; COILS]);
    assert_eq!(c.state(), SupervisorState::Fault(FaultCause::PlantFault));
    let cmd = c.step(&sample(2, [0; AXES]));
    assert_eq!(cmd.flags, command_flags::FAULT);
    c.enable();
    assert!(matches!(c.state(), SupervisorState::Fault(_)));
    c.reset();
    assert_eq!(c.state(), SupervisorState::Run);
    assert_eq!(c.step(&sample(3, [0; AXES])).flags, command_flags::ENABLE);
}

#[test]
fn supervisor_trips_beyond_limit() {
    let mut c = ctrl_of(AxisParams {
        trip_displacement_m: 0.2e-3,
        filters: [Filter::None; MAX_FILTERS],
        ..axis()
    });
    // 2000 counts = 0.2 mm exactly: not beyond.
    assert_eq!(
        c.step(&sample(0, [0, 0, 2000, 0, 0])).flags,
        command_flags::ENABLE
    );
    let cmd = c.step(&sample(1, [0, 0, -2001, 0, 0]));
    assert_eq!(cmd.flags, command_flags::FAULT);
    assert_eq!(cmd.coil_counts, [0; COILS]);
    assert_eq!(
        c.state(),
        SupervisorState::Fault(FaultCause::Trip { axis: 2 })
    );
}

#[test]
fn idle_start_sends_zero_without_enable_until_enabled() {
    let mut p = params(AxisParams {
        kp_a_per_m: 1000.0,
        ..axis()
    });
    p.start = StartMode::Idle;
    let mut c = Controller::new(&p).unwrap();
    assert_eq!(c.state(), SupervisorState::Idle);
    let cmd = c.step(&sample(0, [50; AXES]));
    assert_eq!(cmd.flags, 0);
    assert_eq!(cmd.coil_counts, [0; COILS]);
    // Idle does not trip (the rotor may rest on its touchdown bearings).
    let cmd = c.step(&sample(1, [i16::MAX; AXES]));
    assert_eq!(c.state(), SupervisorState::Idle);
    assert_eq!(cmd.flags, 0);
    c.enable();
    let cmd = c.step(&sample(2, [0; AXES]));
    assert_eq!(cmd.flags, command_flags::ENABLE);
    assert_eq!(cmd.coil_counts[0], 1000);
    c.disable();
    assert_eq!(c.step(&sample(3, [0; AXES])).flags, 0);
}

#[test]
fn reset_clears_integrators() {
    let mut c = ctrl_of(AxisParams {
        ki_a_per_m_s: 1e5,
        ..axis()
    });
    for k in 0..10 {
        c.step(&sample(k, [10; AXES]));
    }
    assert!(c.axis(0).integral_a() < 0.0);
    c.reset();
    assert_eq!(c.axis(0).integral_a(), 0.0);
    assert_eq!(c.control_current_a(), [0.0; AXES]);
}

#[test]
fn invalid_parameters_are_rejected_with_field_and_range() {
    let mut p = params(axis());
    p.axes[3].kp_a_per_m = -1.0;
    let e = Controller::new(&p).unwrap_err();
    assert_eq!(
        e,
        ControlError::OutOfRange {
            axis: Some(3),
            field: "kp_a_per_m",
            value: -1.0,
            min: 0.0,
            max: 1e7
        }
    );
    let mut p = params(axis());
    p.axes[0].d_filter_hz = 4000.0; // above fs / pi = 3183 Hz
    assert!(matches!(
        Controller::new(&p),
        Err(ControlError::OutOfRange {
            field: "d_filter_hz",
            ..
        })
    ));
    let mut p = params(axis());
    p.axes[0].bias_current_a = 3.0; // above max_coil_current_a
    assert!(matches!(
        Controller::new(&p),
        Err(ControlError::OutOfRange {
            field: "bias_current_a",
            ..
        })
    ));
    let mut p = params(axis());
    p.period_s = f64::NAN;
    assert!(matches!(
        Controller::new(&p),
        Err(ControlError::OutOfRange {
            field: "period_s",
            axis: None,
            ..
        })
    ));
}

#[test]
fn seed_controller_is_valid() {
    assert!(Controller::new(&seed_controller(1e-4, SC)).is_ok());
}

#[test]
fn nan_free_on_extreme_samples() {
    let mut c = Controller::new(&seed_controller(1e-4, SC)).unwrap();
    c.params
        .axes
        .iter_mut()
        .for_each(|a| a.trip_displacement_m = 1.0);
    c.pid = [pid_of(c.params.axes[0]); AXES];
    for k in 0..100 {
        let v = if k % 2 == 0 { i16::MAX } else { i16::MIN };
        let cmd = c.step(&sample(k, [v; AXES]));
        assert!(cmd.coil_counts.iter().all(|&n| n <= 3000));
    }
}
