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

// ---------------------------------------------------------------------
// Online tuning: `Controller::retune` and the `tunable` table.
// ---------------------------------------------------------------------

/// A tuned axis (the seed controller's radial gains) with room for the
/// test moves: trip 1 mm.
fn tuned_axis() -> AxisParams {
    AxisParams {
        kp_a_per_m: 16_000.0,
        ki_a_per_m_s: 9.6e5,
        kd_a_s_per_m: 40.0,
        d_filter_hz: 1500.0,
        bias_current_a: 1.3,
        max_control_current_a: 1.3,
        max_coil_current_a: 2.6,
        setpoint_m: 0.0,
        trip_displacement_m: 1e-3,
        filters: [Filter::None; MAX_FILTERS],
    }
}

/// Measurement slopes of the ramp of [`ramped`], counts per sample.
const SLOPE: [i16; AXES] = [5, 4, -3, 6, 2];

/// A controller in Run after a 40-sample measurement ramp (up to 23 um):
/// a nonzero error, integral and derivative on every axis. Returns the
/// last sample.
fn ramped<R: Real>(p: &ControllerParams) -> (ControllerOf<R>, SensorSample) {
    let mut c = ControllerOf::<R>::build(p).unwrap();
    let mut last = sample(0, [0; AXES]);
    for n in 0..40u32 {
        last = sample(n, SLOPE.map(|d| d * n as i16));
        c.step(&last);
    }
    assert_eq!(c.state(), SupervisorState::Run);
    (c, last)
}

/// Largest difference of two commands' coil counts.
fn count_diff(a: &CurrentCommand, b: &CurrentCommand) -> i32 {
    (0..COILS)
        .map(|k| (a.coil_counts[k] as i32 - b.coil_counts[k] as i32).abs())
        .max()
        .unwrap()
}

/// Every coil count strictly inside its range (no clamp hides a bump).
fn unsaturated(c: &CurrentCommand, max_counts: u16) -> bool {
    c.coil_counts.iter().all(|&n| n > 0 && n < max_counts)
}

/// `p` with every axis' gains scaled: kp x2, ki x3, kd x0.5.
fn retuned_gains(p: &ControllerParams) -> ControllerParams {
    let mut q = *p;
    for a in &mut q.axes {
        a.kp_a_per_m *= 2.0;
        a.ki_a_per_m_s *= 3.0;
        a.kd_a_s_per_m *= 0.5;
    }
    q
}

/// The naive retune: the new gains' coefficients swapped into the PIDs,
/// every state (integral, derivative, filters) kept as it was.
fn naive_swap<R: Real>(c: &ControllerOf<R>, p: &ControllerParams) -> ControllerOf<R> {
    let fresh = ControllerOf::<R>::build(p).unwrap();
    let mut n = c.clone();
    for (pid, f) in n
        .pid
        .iter_mut()
        .chain(n.cog_pid.iter_mut())
        .zip(fresh.pid.iter().chain(fresh.cog_pid.iter()))
    {
        pid.kp = f.kp;
        pid.ki_t = f.ki_t;
        pid.d_gain = f.d_gain;
        pid.d_pole = f.d_pole;
    }
    n.params = *p;
    n
}

/// Test (a)/(f): kp x2, ki x3, kd x0.5 on a controller in Run: the next
/// step's counts (same measurement as the last) are those without the
/// retune within 1 count; the naive swap is off by more than 10.
fn check_gain_retune_is_bumpless<R: Real>() {
    let p0 = params(tuned_axis());
    let (c0, last) = ramped::<R>(&p0);
    for k in 0..AXES {
        let pid = c0.axis(k);
        assert!(pid.integral_a().to_f64().abs() > 1e-3, "axis {k}: integral");
        assert!(
            pid.derivative_a().to_f64().abs() > 1e-2,
            "axis {k}: derivative"
        );
    }
    let p1 = retuned_gains(&p0);
    let mut c = c0.clone();
    c.retune(&p1).unwrap();
    assert_eq!(c.params(), &p1);
    let next = sample(40, last.adc_counts);
    let mut reference = c0.clone();
    let want = reference.step(&next);
    assert!(unsaturated(&want, 2600), "{want:?}");
    let got = c.step(&next);
    assert!(count_diff(&got, &want) <= 1, "{got:?} vs {want:?}");
    let naive = naive_swap(&c0, &p1).step(&next);
    assert!(count_diff(&naive, &want) > 10, "{naive:?} vs {want:?}");
}

#[test]
fn retune_gains_is_bumpless_where_a_naive_swap_kicks() {
    check_gain_retune_is_bumpless::<f64>();
}

#[test]
fn retune_gains_is_bumpless_in_f32() {
    check_gain_retune_is_bumpless::<f32>();
}

#[test]
fn retuned_controller_follows_the_new_gains() {
    let p0 = params(tuned_axis());
    let dy = [3e-6, -2e-6, 1e-6, 4e-6, -5e-6];
    let y_of = |s: &SensorSample| s.adc_counts.map(|n| n as f64 * SC.sensor_m_per_count);
    // P only after the retune: a measurement step dy gives -kp_new dy.
    let (mut c, last) = ramped::<f64>(&p0);
    let mut p1 = p0;
    for a in &mut p1.axes {
        a.kp_a_per_m = 40_000.0;
        a.ki_a_per_m_s = 0.0;
        a.kd_a_s_per_m = 0.0;
    }
    c.retune(&p1).unwrap();
    let y1 = y_of(&last);
    c.step_m(&y1, false);
    let ic1 = c.control_current_a();
    let y2: [f64; AXES] = core::array::from_fn(|k| y1[k] + dy[k]);
    c.step_m(&y2, false);
    let ic2 = c.control_current_a();
    for k in 0..AXES {
        let d = ic2[k] - ic1[k];
        assert!(close(d, -40_000.0 * dy[k], 1e-12), "axis {k}: {d}");
        assert!(!close(d, -16_000.0 * dy[k], 1e-3 * 24_000.0 * dy[k].abs()));
    }
    // The (a) gains: the step follows kp, ki, kd and the filter of the new
    // gains by the documented equations.
    let (mut c, last) = ramped::<f64>(&p0);
    let p1 = retuned_gains(&p0);
    c.retune(&p1).unwrap();
    c.step_m(&y1, false);
    let ic1 = c.control_current_a();
    let d1: [f64; AXES] = core::array::from_fn(|k| c.axis(k).derivative_a());
    c.step_m(&y2, false);
    let ic2 = c.control_current_a();
    let a = &p1.axes[0];
    let tau = 1.0 / (2.0 * PI * a.d_filter_hz);
    let pole = (2.0 * tau - T) / (2.0 * tau + T);
    let cd = 2.0 * a.kd_a_s_per_m / (2.0 * tau + T);
    assert_eq!(y_of(&last), y1);
    for k in 0..AXES {
        let e2 = -y2[k];
        let want =
            -a.kp_a_per_m * dy[k] + a.ki_a_per_m_s * T * e2 + (pole * d1[k] - cd * dy[k]) - d1[k];
        let d = ic2[k] - ic1[k];
        assert!(close(d, want, 1e-12), "axis {k}: {d} vs {want}");
    }
}

#[test]
fn retuned_notch_is_primed_on_its_last_input_and_does_not_kick() {
    let mut a = tuned_axis();
    a.ki_a_per_m_s = 1e5;
    a.filters[0] = Filter::Notch {
        freq_hz: 500.0,
        damping: 0.1,
        depth: 0.0,
    };
    a.filters[1] = Filter::LowPass2 {
        freq_hz: 2000.0,
        damping: 0.7,
    };
    let p0 = params(a);
    let mut c0 = Controller::new(&p0).unwrap();
    // A quiet signal: 5 um (50 counts) on every axis for 0.2 s.
    let quiet = [50i16; AXES];
    for n in 0..2000 {
        c0.step(&sample(n, quiet));
    }
    assert!(c0.axis(0).integral_a().abs() > 1e-3);
    let moved = Filter::Notch {
        freq_hz: 700.0,
        damping: 0.1,
        depth: 0.0,
    };
    let mut p1 = p0;
    for a in &mut p1.axes {
        a.filters[0] = moved;
    }
    let mut c = c0.clone();
    c.retune(&p1).unwrap();
    let y0 = 50.0 * SC.sensor_m_per_count;
    for k in 0..AXES {
        // Rebuilt for 700 Hz and primed at steady state on 5 um ...
        let mut want = Biquad::new(&moved, T);
        want.prime(y0);
        assert_eq!(c.axis(k).filters()[0], want, "axis {k}");
        let (g, _) = c.axis(k).filters()[0].response(700.0, T);
        assert!(g < 1e-6, "the notch moved: {g}");
        // ... the unchanged low-pass kept its state exactly.
        assert_eq!(c.axis(k).filters()[1], c0.axis(k).filters()[1]);
    }
    let mut reference = c0.clone();
    for n in 2000..2100 {
        let (got, want) = (c.step(&sample(n, quiet)), reference.step(&sample(n, quiet)));
        assert!(unsaturated(&want, 2600));
        assert!(
            count_diff(&got, &want) <= 1,
            "sample {n}: {got:?} vs {want:?}"
        );
    }
    // Without the priming (the section rebuilt from zero state) the next
    // sample kicks.
    let mut naive = c0.clone();
    naive.retune(&p1).unwrap();
    for pid in &mut naive.pid {
        pid.chain[0] = Biquad::new(&moved, T);
    }
    let want = c0.clone().step(&sample(2000, quiet));
    let kicked = naive.step(&sample(2000, quiet));
    assert!(count_diff(&kicked, &want) > 10, "{kicked:?} vs {want:?}");
}

#[test]
fn retuned_bias_ramps_at_the_documented_rate() {
    assert_eq!(RETUNE_BIAS_RATE_A_PER_S, 10.0);
    let p0 = params(AxisParams {
        bias_current_a: 1.0,
        ..axis()
    });
    let mut c = Controller::new(&p0).unwrap();
    c.step(&sample(0, [0; AXES]));
    let mut p1 = p0;
    p1.axes[0].bias_current_a = 1.5;
    p1.axes[3].bias_current_a = 0.7;
    c.retune(&p1).unwrap();
    assert_eq!(c.params().axes[0].bias_current_a, 1.5);
    let per_sample = 10.0 * T; // 1 mA
    let mut prev = c.step(&sample(1, [0; AXES]));
    for n in 1..=600u32 {
        let b = c.bias_current_a();
        let up = (1.0 + n as f64 * per_sample).min(1.5);
        let down = (1.0 - n as f64 * per_sample).max(0.7);
        assert!(close(b[0], up, 1e-9), "sample {n}: {}", b[0]);
        assert!(close(b[3], down, 1e-9), "sample {n}: {}", b[3]);
        assert_eq!(b[1], 1.0);
        let cmd = c.step(&sample(n + 1, [0; AXES]));
        // A ramp: one count (1 mA) per sample at most, no step.
        assert!(count_diff(&cmd, &prev) <= 1, "sample {n}");
        prev = cmd;
    }
    assert_eq!(c.bias_current_a()[0], 1.5);
    assert_eq!(c.bias_current_a()[3], 0.7);
}

#[test]
fn retune_refuses_untunable_changes_and_changes_nothing() {
    let mut a = tuned_axis();
    a.filters[0] = Filter::Notch {
        freq_hz: 500.0,
        damping: 0.1,
        depth: 0.0,
    };
    let p0 = params(a);
    let (c0, last) = ramped::<f64>(&p0);
    type Edit = fn(&mut ControllerParams);
    let cases: [(Edit, Option<usize>, &str); 11] = [
        (|p| p.period_s = 2e-4, None, "period_s"),
        (|p| p.scaling.current_a_per_count = 2e-3, None, "scaling"),
        (|p| p.start = StartMode::Idle, None, "start"),
        (|p| p.levitation.settle_s = 0.2, None, "levitation"),
        (
            |p| p.plant_timeout_periods = 11,
            None,
            "plant_timeout_periods",
        ),
        (
            |p| {
                p.schedule = GainSchedule {
                    len: 1,
                    ..GainSchedule::NONE
                }
            },
            None,
            "schedule",
        ),
        (
            |p| p.axes[2].max_control_current_a = 1.0,
            Some(2),
            "max_control_current_a",
        ),
        (
            |p| p.axes[4].max_coil_current_a = 2.0,
            Some(4),
            "max_coil_current_a",
        ),
        (
            |p| p.axes[1].trip_displacement_m = 5e-4,
            Some(1),
            "trip_displacement_m",
        ),
        (
            |p| {
                p.axes[3].filters[0] = Filter::LowPass2 {
                    freq_hz: 500.0,
                    damping: 0.7,
                }
            },
            Some(3),
            "filter.kind",
        ),
        (
            |p| {
                p.coordinates = Coordinates::Cog(CogParams {
                    sensor_z_m: [-0.04, 0.56],
                    bearing_z_m: [0.0, 0.52],
                    cog_z_m: 0.26,
                    translation: PidGains::of_axis(&p.axes[0]),
                    tilt: PidGains::of_axis(&p.axes[0]),
                })
            },
            None,
            "coordinates",
        ),
    ];
    let next = sample(40, last.adc_counts);
    let want = c0.clone().step(&next);
    let check_unchanged = |c: &Controller| {
        // Bit for bit: the shortest round-trip forms of every float.
        extern crate std;
        assert_eq!(
            std::format!("{:?}", c.params()),
            std::format!("{:?}", c0.params())
        );
        let mut c = c.clone();
        assert_eq!(c.step(&next), want);
    };
    for (edit, axis, field) in cases {
        // A tunable change (kp) together with the untunable one: all or
        // nothing.
        let mut p = retuned_gains(&p0);
        edit(&mut p);
        assert!(validate(&p).is_ok(), "{field}");
        let mut c = c0.clone();
        assert_eq!(
            c.retune(&p),
            Err(RetuneError::NotTunable { axis, field }),
            "{field}"
        );
        check_unchanged(&c);
    }
    // Invalid: validate's error, nothing changes.
    let mut p = retuned_gains(&p0);
    p.axes[2].kd_a_s_per_m = -1.0;
    let mut c = c0.clone();
    assert!(matches!(
        c.retune(&p),
        Err(RetuneError::Invalid(ControlError::OutOfRange {
            axis: Some(2),
            field: "kd_a_s_per_m",
            ..
        }))
    ));
    check_unchanged(&c);
    // The same set again is accepted and changes nothing either.
    let mut c = c0.clone();
    c.retune(&p0).unwrap();
    check_unchanged(&c);
}

#[test]
fn retune_in_cog_coordinates_with_a_schedule_is_bumpless_at_the_current_speed() {
    let mut p0 = params(tuned_axis());
    p0.coordinates = Coordinates::Cog(CogParams {
        sensor_z_m: [-0.04, 0.56],
        bearing_z_m: [0.0, 0.52],
        cog_z_m: 0.20,
        translation: PidGains::of_axis(&tuned_axis()),
        tilt: PidGains {
            kp_a_per_m: 14_000.0,
            ki_a_per_m_s: 8.4e5,
            kd_a_s_per_m: 35.0,
            d_filter_hz: 1500.0,
        },
    });
    let mut s = GainSchedule::NONE;
    s.points[0] = SchedulePoint::ONE;
    s.points[1] = SchedulePoint {
        speed_rpm: 12_000.0,
        radial: GainScale {
            kp: 1.1,
            ki: 1.0,
            kd: 1.2,
        },
        axial: GainScale {
            kp: 0.9,
            ki: 1.0,
            kd: 1.0,
        },
    };
    s.len = 2;
    p0.schedule = s;
    let mut c0 = Controller::new(&p0).unwrap();
    c0.set_speed_rpm(9000.0);
    let mut last = sample(0, [0; AXES]);
    for n in 0..40u32 {
        last = sample(n, SLOPE.map(|d| d * n as i16));
        c0.step(&last);
    }
    let mut p1 = p0;
    if let Coordinates::Cog(cp) = &mut p1.coordinates {
        cp.translation.kp_a_per_m *= 2.0;
        cp.translation.ki_a_per_m_s *= 3.0;
        cp.tilt.kd_a_s_per_m *= 0.5;
        cp.tilt.d_filter_hz = 1000.0;
    }
    p1.axes[4].kp_a_per_m *= 2.0;
    let mut c = c0.clone();
    c.retune(&p1).unwrap();
    assert_eq!(c.speed_rpm(), 9000.0);
    // The schedule's multiplier at 9000 r/min stays: kp 1 + 0.1 * 0.75.
    let kp_t = c.cog_pid(0).unwrap().kp_a_per_m();
    assert!(close(kp_t, 32_000.0 * 1.075, 1e-9), "{kp_t}");
    assert!(close(
        c.axis(4).kp_a_per_m(),
        32_000.0 * (1.0 - 0.1 * 0.75),
        1e-9
    ));
    let next = sample(40, last.adc_counts);
    let want = c0.clone().step(&next);
    assert!(unsaturated(&want, 2600), "{want:?}");
    let got = c.step(&next);
    assert!(count_diff(&got, &want) <= 1, "{got:?} vs {want:?}");
    let naive = naive_swap(&c0, &p1).step(&next);
    assert!(count_diff(&naive, &want) > 10, "{naive:?} vs {want:?}");
}

#[test]
fn retuned_setpoint_steps_the_reference_and_leaves_a_lift_alone() {
    // Run: a step of the reference; no derivative kick (the derivative is
    // on the measurement): delta ic = (kp + ki T) dr.
    let p0 = params(tuned_axis());
    let (c0, last) = ramped::<f64>(&p0);
    let mut p1 = p0;
    p1.axes[1].setpoint_m = 5e-6;
    let mut c = c0.clone();
    c.retune(&p1).unwrap();
    let y: [f64; AXES] = last.adc_counts.map(|n| n as f64 * SC.sensor_m_per_count);
    let mut reference = c0.clone();
    c.step_m(&y, false);
    reference.step_m(&y, false);
    let (a, b) = (c.control_current_a(), reference.control_current_a());
    let want = (16_000.0 + 9.6e5 * T) * 5e-6;
    assert!(close(a[1] - b[1], want, 1e-12), "{} vs {want}", a[1] - b[1]);
    for k in [0, 2, 3, 4] {
        assert_eq!(a[k], b[k]);
    }
    assert_eq!(c.setpoint_m()[1], 5e-6);

    // A lift in progress goes on as planned; the new setpoint applies from
    // the first Run sample after it.
    let mut pl = params(tuned_axis());
    pl.start = StartMode::Levitate;
    let mut c = Controller::new(&pl).unwrap();
    let mut reference = c.clone();
    let rest = [-100e-6, 0.0, -100e-6, 0.0, 0.0];
    let mut y = rest;
    let mut n = 0;
    while c.state() != SupervisorState::Run {
        if n == 100 {
            let mut p = pl;
            p.axes[0].setpoint_m = 10e-6;
            c.retune(&p).unwrap();
        }
        c.step_m(&y, false);
        reference.step_m(&y, false);
        assert_eq!(c.setpoint_m(), reference.setpoint_m(), "sample {n}");
        y = c.setpoint_m();
        n += 1;
        assert!(n < 100_000);
    }
    assert!(n > 200, "the lift took {n} samples");
    assert_eq!(c.setpoint_m()[0], 0.0);
    c.step_m(&y, false);
    assert_eq!(c.setpoint_m()[0], 10e-6);
    assert_eq!(c.setpoint_m()[2], 0.0);

    // A lift not yet started plans to the new setpoint.
    let mut c = Controller::new(&pl).unwrap();
    let mut p = pl;
    p.axes[0].setpoint_m = 10e-6;
    c.retune(&p).unwrap();
    let mut y = rest;
    while c.state() != SupervisorState::Run {
        c.step_m(&y, false);
        y = c.setpoint_m();
    }
    assert_eq!(c.setpoint_m()[0], 10e-6);
}

/// Parameters with every kind of tunable: filters of every kind in both
/// groups, COG coordinates.
fn rich_params() -> ControllerParams {
    let mut p = params(tuned_axis());
    for (k, a) in p.axes.iter_mut().enumerate() {
        a.kp_a_per_m += k as f64;
        a.filters = if k < 4 {
            [
                Filter::Notch {
                    freq_hz: 450.0,
                    damping: 0.1,
                    depth: 0.05,
                },
                Filter::LeadLag {
                    zero_hz: 400.0,
                    pole_hz: 800.0,
                },
                Filter::None,
                Filter::None,
            ]
        } else {
            [
                Filter::LowPass2 {
                    freq_hz: 2000.0,
                    damping: 0.7,
                },
                Filter::None,
                Filter::None,
                Filter::None,
            ]
        };
    }
    p.coordinates = Coordinates::Cog(CogParams {
        sensor_z_m: [-0.04, 0.56],
        bearing_z_m: [0.0, 0.52],
        cog_z_m: 0.26,
        translation: PidGains::of_axis(&tuned_axis()),
        tilt: PidGains {
            kp_a_per_m: 14_000.0,
            ki_a_per_m_s: 8.4e5,
            kd_a_s_per_m: 35.0,
            d_filter_hz: 1200.0,
        },
    });
    p
}

/// A fixed-size `core::fmt::Write` buffer (the crate is `no_std`).
struct Buf {
    b: [u8; 96],
    n: usize,
}

impl Buf {
    fn new() -> Self {
        Self { b: [0; 96], n: 0 }
    }
    fn as_str(&self) -> &str {
        core::str::from_utf8(&self.b[..self.n]).unwrap()
    }
}

impl fmt::Write for Buf {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.n + s.len();
        if end > self.b.len() {
            return Err(fmt::Error);
        }
        self.b[self.n..end].copy_from_slice(s.as_bytes());
        self.n = end;
        Ok(())
    }
}

fn key_of(q: &tunable::Param) -> Buf {
    let mut b = Buf::new();
    q.write_key(&mut b).unwrap();
    b
}

/// The next float up and down (finite, nonzero steps).
fn next_up(v: f64) -> f64 {
    v.next_up()
}
fn next_down(v: f64) -> f64 {
    v.next_down()
}

#[test]
fn table_lists_every_applicable_param_once_in_order_and_keys_parse_back() {
    use tunable::*;
    let p = rich_params();
    let mut n = 0;
    let mut seen = [None; 80];
    for_each(&p, |q| {
        seen[n] = Some(q);
        n += 1;
    });
    // 5 axes x 6, radial notch (3) + lead-lag (2), axial lowpass2 (2),
    // COG 2 x 4.
    assert_eq!(n, 30 + 5 + 2 + 8);
    let keys = [
        "axis.x1.kp_a_per_m",
        "axis.x1.ki_a_per_m_s",
        "axis.x1.kd_a_s_per_m",
        "axis.x1.d_filter_hz",
        "axis.x1.bias_current_a",
        "axis.x1.setpoint_m",
        "axis.y1.kp_a_per_m",
    ];
    for (i, k) in keys.iter().enumerate() {
        assert_eq!(key_of(&seen[i].unwrap()).as_str(), *k);
    }
    let tail = [
        "radial.filter[0].freq_hz",
        "radial.filter[0].damping",
        "radial.filter[0].depth",
        "radial.filter[1].zero_hz",
        "radial.filter[1].pole_hz",
        "axial.filter[0].freq_hz",
        "axial.filter[0].damping",
        "cog.translation.kp_a_per_m",
        "cog.translation.ki_a_per_m_s",
        "cog.translation.kd_a_s_per_m",
        "cog.translation.d_filter_hz",
        "cog.tilt.kp_a_per_m",
        "cog.tilt.ki_a_per_m_s",
        "cog.tilt.kd_a_s_per_m",
        "cog.tilt.d_filter_hz",
    ];
    for (i, k) in tail.iter().enumerate() {
        assert_eq!(key_of(&seen[30 + i].unwrap()).as_str(), *k);
    }
    for q in seen[..n].iter().map(|q| q.unwrap()) {
        let key = key_of(&q);
        assert_eq!(Param::parse(key.as_str()), Ok(q));
        assert!(q.get(&p).is_some());
    }
    // Values and units.
    let v = |k: &str| Param::parse(k).unwrap().get(&p);
    assert_eq!(v("axis.y2.kp_a_per_m"), Some(16_003.0));
    assert_eq!(v("radial.filter[0].depth"), Some(0.05));
    assert_eq!(v("radial.filter[1].pole_hz"), Some(800.0));
    assert_eq!(v("axial.filter[0].damping"), Some(0.7));
    assert_eq!(v("cog.tilt.d_filter_hz"), Some(1200.0));
    let u = |k: &str| Param::parse(k).unwrap().unit();
    assert_eq!(
        [
            u("axis.z.kp_a_per_m"),
            u("axis.z.ki_a_per_m_s"),
            u("axis.z.kd_a_s_per_m"),
            u("axis.z.d_filter_hz"),
            u("axis.z.bias_current_a"),
            u("axis.z.setpoint_m"),
            u("radial.filter[3].damping"),
            u("axial.filter[0].freq_hz"),
        ],
        ["A/m", "A/(m s)", "A s/m", "Hz", "A", "m", "1", "Hz"]
    );
}

#[test]
fn table_refuses_unknown_keys_and_params_that_do_not_apply() {
    use tunable::*;
    for bad in [
        "",
        "axis.x3.kp_a_per_m",
        "axis.x1.max_coil_current_a",
        "axis.x1.trip_displacement_m",
        " axis.x1.kp_a_per_m",
        "axis.x1.kp_a_per_m ",
        "radial.kp_a_per_m",
        "radial.filter[4].freq_hz",
        "radial.filter[01].freq_hz",
        "radial.filter[+1].freq_hz",
        "radial.filter[].freq_hz",
        "radial.filter[0].kind",
        "radial.filter.freq_hz",
        "cog.roll.kp_a_per_m",
        "cog.tilt.bias_current_a",
        "period_s",
    ] {
        assert_eq!(Param::parse(bad), Err(ParamError::UnknownKey), "{bad:?}");
    }
    // The message lists the patterns.
    let mut b = [0u8; 1024];
    let mut w = BufN { b: &mut b, n: 0 };
    fmt::write(&mut w, format_args!("{}", ParamError::UnknownKey)).unwrap();
    let n = w.n;
    let msg = core::str::from_utf8(&b[..n]).unwrap();
    for part in [
        "axis.<x1|y1|x2|y2|z>.<kp_a_per_m|ki_a_per_m_s|kd_a_s_per_m|d_filter_hz|bias_current_a|setpoint_m>",
        "<radial|axial>.filter[<0..3>].<freq_hz|damping|depth|zero_hz|pole_hz>",
        "cog.<translation|tilt>.<kp_a_per_m|ki_a_per_m_s|kd_a_s_per_m|d_filter_hz> (COG coordinates only)",
    ] {
        assert!(msg.contains(part), "{msg}");
    }
    // Not applicable: COG keys in bearing coordinates, an empty slot, a
    // field the kind lacks; refused by set with no change.
    let bearing = params(tuned_axis());
    let mut p = rich_params();
    p.coordinates = Coordinates::Bearing;
    for key in [
        "cog.tilt.kp_a_per_m",
        "radial.filter[2].freq_hz",
        "radial.filter[0].zero_hz",
        "radial.filter[1].freq_hz",
        "axial.filter[0].depth",
    ] {
        let q = Param::parse(key).unwrap();
        assert_eq!(q.get(&p), None, "{key}");
        assert_eq!(q.static_range(&p), None, "{key}");
        let before = p;
        assert!(
            matches!(q.set(&mut p, 1.0), Err(ParamError::NotApplicable { .. })),
            "{key}"
        );
        assert_eq!(p, before);
    }
    let q = Param::parse("radial.filter[0].freq_hz").unwrap();
    assert_eq!(q.get(&bearing), None);
    // Radial axes with filters of different kinds in a slot: the key does
    // not apply.
    let mut p = rich_params();
    p.axes[2].filters[1] = Filter::None;
    assert_eq!(
        Param::parse("radial.filter[1].zero_hz").unwrap().get(&p),
        None
    );
    // A filter key sets the filter of every axis of its group only.
    let mut p = rich_params();
    Param::parse("radial.filter[0].freq_hz")
        .unwrap()
        .set(&mut p, 470.0)
        .unwrap();
    for k in 0..4 {
        assert_eq!(
            p.axes[k].filters[0],
            Filter::Notch {
                freq_hz: 470.0,
                damping: 0.1,
                depth: 0.05
            }
        );
    }
    assert_eq!(p.axes[4].filters, rich_params().axes[4].filters);
    // A hand-built Param out of range has no key.
    let q = Param::Axis {
        axis: 7,
        field: AxisField::Kp,
    };
    assert!(q.write_key(&mut Buf::new()).is_err());
    assert_eq!(q.get(&p), None);
    assert_eq!(q.set(&mut p, 1.0), Err(ParamError::UnknownKey));
}

struct BufN<'a> {
    b: &'a mut [u8],
    n: usize,
}

impl fmt::Write for BufN<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.n + s.len();
        if end > self.b.len() {
            return Err(fmt::Error);
        }
        self.b[self.n..end].copy_from_slice(s.as_bytes());
        self.n = end;
        Ok(())
    }
}

#[test]
fn static_range_is_exactly_what_validate_enforces() {
    use tunable::*;
    let p = rich_params();
    assert!(validate(&p).is_ok());
    let mut count = 0;
    for_each(&p, |q| {
        count += 1;
        let (lo, hi) = q.static_range(&p).unwrap();
        assert!(lo < hi, "{}", key_of(&q).as_str());
        let with = |v: f64| {
            let mut r = p;
            q.set(&mut r, v).unwrap();
            validate(&r)
        };
        let k = key_of(&q);
        assert!(with(lo).is_ok(), "{} = {lo}", k.as_str());
        assert!(with(hi).is_ok(), "{} = {hi}", k.as_str());
        assert!(with(next_down(lo)).is_err(), "{} below {lo}", k.as_str());
        assert!(with(next_up(hi)).is_err(), "{} above {hi}", k.as_str());
        assert!(with(f64::NAN).is_err(), "{} NaN", k.as_str());
    });
    assert_eq!(count, 45);
    // Some of them by number: bias up to the axis' coil limit, setpoint
    // within the trip limit, the derivative filter below 1/(pi T), filter
    // frequencies below Nyquist, a notch's damping from 0.01, a lowpass2's
    // from 0.05.
    let r = |k: &str| Param::parse(k).unwrap().static_range(&p).unwrap();
    assert_eq!(r("axis.x2.bias_current_a"), (0.0, 2.6));
    assert_eq!(r("axis.z.setpoint_m"), (-1e-3, 1e-3));
    let (lo, hi) = r("cog.tilt.d_filter_hz");
    assert_eq!(lo, 1e-3);
    assert!(close(hi, 1.0 / (PI * T), 1e-5) && hi < 1.0 / (PI * T));
    let (_, hi) = r("radial.filter[1].zero_hz");
    assert!(close(hi, 5000.0, 1e-4) && hi < 5000.0);
    assert_eq!(r("radial.filter[0].damping"), (0.01, 2.0));
    assert_eq!(r("axial.filter[0].damping"), (0.05, 2.0));
    assert_eq!(r("radial.filter[0].depth"), (0.0, 1.0));
    assert_eq!(r("axis.y1.kp_a_per_m"), (0.0, 1e7));
    assert_eq!(r("axis.y1.ki_a_per_m_s"), (0.0, 1e10));
    assert_eq!(r("axis.y1.kd_a_s_per_m"), (0.0, 1e4));
}

#[test]
fn retune_with_every_tunable_changed_is_accepted() {
    use tunable::*;
    let p0 = rich_params();
    let mut c = Controller::new(&p0).unwrap();
    for n in 0..40u32 {
        c.step(&sample(n, SLOPE.map(|d| d * n as i16)));
    }
    let mut p1 = p0;
    for_each(&p0, |q| {
        let (lo, hi) = q.static_range(&p0).unwrap();
        let v = q.get(&p0).unwrap();
        let w = if v * 1.1 <= hi && v * 1.1 >= lo && v != 0.0 {
            v * 1.1
        } else {
            lo + (hi - lo) * 0.55
        };
        q.set(&mut p1, w).unwrap();
    });
    c.retune(&p1).unwrap();
    assert_eq!(c.params(), &p1);
    for n in 40..400u32 {
        let cmd = c.step(&sample(n, [20; AXES]));
        assert!(cmd.coil_counts.iter().all(|&n| n <= 2600));
    }
}
