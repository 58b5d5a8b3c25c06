//! Lead-lag, COG coordinates, gain schedule and bias current against closed
//! forms.
mod common;
use amb_control::{
    seed_controller, AxisParams, Biquad, CogParams, ControlError, Controller, ControllerParams,
    Coordinates, Filter, GainScale, GainSchedule, PidGains, SchedulePoint, StartMode,
    SupervisorState, MAX_FILTERS,
};
use amb_signals::AXES;
use common::*;
use core::f64::consts::PI;

// ------------------------------------------------------------- lead-lag

#[test]
fn lead_lag_has_the_prototypes_gain_and_closed_form_phase_at_its_centre() {
    for (fz, fp) in [
        (400.0, 800.0),
        (100.0, 1000.0),
        (1.0, 10.0),
        (2000.0, 500.0),
    ] {
        let f = Filter::LeadLag {
            zero_hz: fz,
            pole_hz: fp,
        };
        let fm = libm::sqrt(fz * fp);
        for (m, ph) in [
            Biquad::new(&f, T).response(fm, T),
            Biquad::<f32>::build(&f, T).response(fm, T),
        ] {
            // Closed forms at sqrt(fz fp): phase asin((fp - fz)/(fp + fz)),
            // gain sqrt(fp / fz).
            let ph_cf = libm::asin((fp - fz) / (fp + fz));
            let m_cf = libm::sqrt(fp / fz);
            assert!(
                libm::fabs(ph - ph_cf) < 1e-6,
                "{fz}/{fp}: phase {ph} vs {ph_cf}"
            );
            assert!(
                libm::fabs(m / m_cf - 1.0) < 1e-6,
                "{fz}/{fp}: gain {m} vs {m_cf}"
            );
        }
        let b = Biquad::new(&f, T);
        // f64 to rounding.
        let (m, ph) = b.response(fm, T);
        assert!(libm::fabs(ph - libm::asin((fp - fz) / (fp + fz))) < 1e-12);
        assert!(libm::fabs(m - libm::sqrt(fp / fz)) < 1e-12 * m);
        // Unity DC gain; at Nyquist the bilinear image of s = inf: fp / fz.
        assert!(libm::fabs(b.response(1e-9, T).0 - 1.0) < 1e-12);
        let (mn, _) = b.response(0.5 / T, T);
        assert!(libm::fabs(mn - fp / fz) < 1e-9 * fp / fz, "{mn}");
        // The maximum phase is at fm (scan).
        let mut best = (0.0, -10.0);
        for i in 1..2000 {
            let fr = fm * libm::pow(10.0, (i as f64 - 1000.0) / 2000.0);
            let p = b.response(fr, T).1;
            if (fp > fz && p > best.1) || (fp < fz && -p > best.1) {
                best = (fr, libm::fabs(p));
            }
        }
        // The discrete filter's extremum is near (not exactly at) fm: the
        // bilinear warp moves it by at most a few percent below Nyquist/4.
        assert!(
            libm::fabs(best.0 / fm - 1.0) < 0.05,
            "{fz}/{fp}: max phase at {}",
            best.0
        );
    }
}

#[test]
fn lead_lag_in_time_matches_its_frequency_response() {
    // A sinusoid at the centre through update(): amplitude and phase by
    // least squares over whole periods after the transient.
    let f = Filter::LeadLag {
        zero_hz: 400.0,
        pole_hz: 800.0,
    };
    let mut b = Biquad::new(&f, T);
    let fm = libm::sqrt(400.0 * 800.0);
    let w = 2.0 * PI * fm;
    let (mut sc, mut ss, mut cc, mut sn, mut cn) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..200_000 {
        let t = i as f64 * T;
        let y = b.update(libm::sin(w * t));
        if i >= 100_000 {
            let (s, c) = (libm::sin(w * t), libm::cos(w * t));
            sn += y * s;
            cn += y * c;
            ss += s * s;
            cc += c * c;
            sc += s * c;
        }
    }
    let _ = sc;
    let (a, bb) = (sn / ss, cn / cc);
    let (m, ph) = (libm::hypot(a, bb), libm::atan2(bb, a));
    let (mr, pr) = b.response(fm, T);
    assert!(libm::fabs(m - mr) < 1e-3 * mr, "{m} vs {mr}");
    assert!(libm::fabs(ph - pr) < 1e-3, "{ph} vs {pr}");
}

// ------------------------------------------------------ COG coordinates

fn p_only(cog: CogParams) -> ControllerParams {
    let mut p = seed_controller(T, SC);
    for a in &mut p.axes {
        a.ki_a_per_m_s = 0.0;
        a.kd_a_s_per_m = 0.0;
        a.max_control_current_a = 10.0;
        a.max_coil_current_a = 20.0;
        a.bias_current_a = 10.0;
    }
    let mut c = cog;
    for g in [&mut c.translation, &mut c.tilt] {
        g.ki_a_per_m_s = 0.0;
        g.kd_a_s_per_m = 0.0;
    }
    p.coordinates = Coordinates::Cog(c);
    p
}

#[test]
fn pure_translation_gives_bearing_currents_without_moment_demand() {
    let cp = cog_params(0.2); // asymmetric: a1 = -0.2, a2 = 0.32
    let p = p_only(cp);
    let mut c = Controller::new(&p).unwrap();
    let x = 10e-6;
    // Parallel displacement of the rotor: equal readings at both planes.
    c.step_m(&[x, 0.0, x, 0.0, 0.0], false);
    let ic = c.control_current_a();
    let (a1, a2) = (0.0 - 0.2, 0.52 - 0.2);
    // Closed forms: u_t = -kp_t x; ic1 = 2 a2/(a2 - a1) u_t, ic2 = -2 a1/(a2 - a1) u_t.
    let u_t = -cp.translation.kp_a_per_m * x;
    let ic1 = 2.0 * a2 / (a2 - a1) * u_t;
    let ic2 = -2.0 * a1 / (a2 - a1) * u_t;
    assert!(libm::fabs(ic[0] - ic1) < 1e-12, "{} vs {ic1}", ic[0]);
    assert!(libm::fabs(ic[2] - ic2) < 1e-12, "{} vs {ic2}", ic[2]);
    // Ratio set by the bearing positions about the COG; zero moment.
    assert!(libm::fabs(ic[0] / ic[2] - 0.32 / 0.2) < 1e-12);
    assert!(libm::fabs(a1 * ic[0] + a2 * ic[2]) < 1e-15);
    // Net force demand 2 u_t.
    assert!(libm::fabs(ic[0] + ic[2] - 2.0 * u_t) < 1e-12);
    // y unaffected.
    assert_eq!((ic[1], ic[3]), (0.0, 0.0));
}

#[test]
fn pure_tilt_about_the_cog_gives_a_pure_moment() {
    let cp = cog_params(0.2);
    let p = p_only(cp);
    let mut c = Controller::new(&p).unwrap();
    let th = 1e-5; // rad, about the COG
    let (s1, s2) = (-0.04, 0.56);
    let y1 = th * (s1 - 0.2);
    let y2 = th * (s2 - 0.2);
    c.step_m(&[0.0, y1, 0.0, y2, 0.0], false);
    let ic = c.control_current_a();
    // y pair: zero net force, ic1 = -u_r, ic2 = u_r, u_r = -kp_r (y2 - y1)/2.
    let u_r = -cp.tilt.kp_a_per_m * 0.5 * (y2 - y1);
    assert!(libm::fabs(ic[1] + ic[3]) < 1e-15, "net {}", ic[1] + ic[3]);
    assert!(libm::fabs(ic[3] - u_r) < 1e-12, "{} vs {u_r}", ic[3]);
    // Moment demand u_r (a2 - a1).
    let (a1, a2) = (-0.2, 0.32);
    assert!(libm::fabs(a1 * ic[1] + a2 * ic[3] - u_r * (a2 - a1)) < 1e-12);
}

/// Collocated sensors and bearings, symmetric about the COG, equal gains:
/// the COG controller is the bearing controller (full PID, filters,
/// levitation ramp, run, landing), to 1e-12 A.
#[test]
fn collocated_symmetric_cog_reproduces_bearing_mode() {
    let mut pb = full_params(StartMode::Idle, false);
    pb.schedule = GainSchedule::NONE;
    // No 1 Hz notch: open loop, its lag of the ramp would wind the
    // integrators up to the limits (where the modes differ by design).
    for k in 0..4 {
        pb.axes[k].filters[2] = Filter::None;
        pb.axes[k].max_control_current_a = 2.0;
        pb.axes[k].max_coil_current_a = 4.0;
    }
    let g = PidGains::of_axis(&pb.axes[0]);
    let mut pc = pb;
    pc.coordinates = Coordinates::Cog(CogParams {
        sensor_z_m: [0.0, 0.52],
        bearing_z_m: [0.0, 0.52],
        cog_z_m: 0.26,
        translation: g,
        tilt: g,
    });
    let mut b = Controller::new(&pb).unwrap();
    let mut c = Controller::new(&pc).unwrap();
    let mut noise = Noise::new(3);
    let mut worst = 0.0_f64;
    let mut states = 0;
    let rest = [-125e-6, 10e-6, -120e-6, -5e-6, 0.0];
    b.levitate();
    c.levitate();
    for i in 0..8000 {
        if i == 4000 {
            b.land();
            c.land();
        }
        let base = if i == 0 { rest } else { b.setpoint_m() };
        let mut y = [0.0; AXES];
        for k in 0..AXES {
            y[k] = base[k]
                + 5e-6 * libm::sin(2.0 * PI * 50.0 * i as f64 * T + k as f64)
                + 1e-6 * noise.next();
        }
        let (ib, fb) = b.step_m(&y, false);
        let (ic, fc) = c.step_m(&y, false);
        assert_eq!(fb, fc);
        assert_eq!(b.state(), c.state());
        for k in 0..ib.len() {
            worst = worst.max(libm::fabs(ib[k] - ic[k]));
        }
        let cb = b.control_current_a();
        // Stay off the output limits (where the modes differ by design).
        assert!(cb.iter().all(|v| libm::fabs(*v) < 1.9), "{cb:?}");
        if matches!(b.state(), SupervisorState::Land) {
            states |= 1;
        }
        if matches!(b.state(), SupervisorState::Run) {
            states |= 2;
        }
    }
    assert_eq!(states, 3);
    eprintln!("collocated symmetric COG vs bearing: max |di| = {worst:e} A");
    assert!(worst <= 1e-12, "{worst}");
    assert!(c.cog_pid(0).is_some() && b.cog_pid(0).is_none());
}

/// The seed rig's geometry (sensors outboard, symmetric): the COG ramp
/// setpoints are the bearing ramp's transformed.
#[test]
fn cog_levitation_ramps_the_transformed_bearing_setpoints() {
    let mut p = full_params(StartMode::Levitate, true);
    if let Coordinates::Cog(c) = &mut p.coordinates {
        c.cog_z_m = 0.2;
    }
    let mut c = Controller::new(&p).unwrap();
    let rest = [-125e-6, 0.0, -110e-6, 5e-6, 0.0];
    let l = (0.2 + 0.04) / 0.6;
    let mut n = 0;
    loop {
        let y = if n == 0 { rest } else { c.setpoint_m() };
        c.step_m(&y, false);
        let r = c.setpoint_m();
        let (rt, rr) = (
            c.cog_pid(0).unwrap().setpoint_m(),
            c.cog_pid(1).unwrap().setpoint_m(),
        );
        assert!(libm::fabs(rt - ((1.0 - l) * r[0] + l * r[2])) < 1e-18);
        assert!(libm::fabs(rr - 0.5 * (r[2] - r[0])) < 1e-18);
        n += 1;
        if c.state() == SupervisorState::Run {
            break;
        }
        assert!(n < 5000);
    }
    // Lifted from the TDBs to the centre within the ramp time (0.13 s).
    assert!(n > 1000 && n < 1400, "{n}");
    assert_eq!(c.setpoint_m(), [0.0; AXES]);
}

// --------------------------------------------------------- gain schedule

#[test]
fn schedule_interpolates_linearly_and_clamps_outside() {
    let s = schedule();
    let (r, a) = s.scales_at(1500.0); // halfway 0..3000
    assert!(libm::fabs(r.kp - 1.1) < 1e-15 && libm::fabs(r.ki - 0.9) < 1e-15);
    assert!(libm::fabs(r.kd - 1.25) < 1e-15 && libm::fabs(a.kp - 0.95) < 1e-15);
    let (r, _) = s.scales_at(6000.0); // halfway 3000..9000
    assert!(libm::fabs(r.kp - 1.3) < 1e-15 && libm::fabs(r.kd - 1.75) < 1e-15);
    assert_eq!(s.scales_at(20_000.0).0, s.points[2].radial);
    assert_eq!(s.scales_at(-20_000.0).0, s.points[2].radial); // |speed|
    assert_eq!(s.scales_at(0.0).0, GainScale::ONE);
    assert_eq!(GainSchedule::NONE.scales_at(5000.0).0, GainScale::ONE);
    // Applied to the PIDs.
    let mut c = Controller::new(&full_params(StartMode::Run, false)).unwrap();
    c.set_speed_rpm(6000.0);
    assert!(libm::fabs(c.axis(0).kp_a_per_m() - 16_000.0 * 1.3) < 1e-9);
    assert!(libm::fabs(c.axis(4).kp_a_per_m() - 14_000.0 * 0.95) < 1e-9);
    c.set_speed_rpm(f64::NAN); // ignored
    assert_eq!(c.speed_rpm(), 6000.0);
    let mut c = Controller::new(&full_params(StartMode::Run, true)).unwrap();
    c.set_speed_rpm(9000.0);
    assert!(libm::fabs(c.cog_pid(1).unwrap().kp_a_per_m() - 14_000.0 * 1.4) < 1e-9);
}

/// A schedule change keeps the integral and derivative states: the output
/// moves at the change only by `dKp e + dKi T e + d(c) dy` (`c` =
/// 2 kd / (2 tau + T)) against an unchanged twin; rescaling the stored
/// integral (what `Ki * sum(e T)` bookkeeping would do) would move it by
/// `(dKi/Ki) I`, here some 100x more.
#[test]
fn schedule_change_is_bumpless() {
    let mut p = seed_controller(T, SC);
    p.schedule = schedule_after_one(&[SchedulePoint {
        speed_rpm: 1000.0,
        radial: scale(1.5, 3.0, 2.0),
        axial: GainScale::ONE,
    }]);
    let mut a = Controller::new(&p).unwrap();
    let mut b = Controller::new(&p).unwrap();
    // A constant offset builds up the integral (0.2 A), plus a slow motion.
    let y = |i: usize| {
        [
            -2e-6 + 1e-7 * libm::sin(i as f64 * 0.01),
            0.0,
            0.0,
            0.0,
            0.0,
        ]
    };
    for i in 0..1000 {
        a.step_m(&y(i), false);
        b.step_m(&y(i), false);
    }
    let integral = a.axis(0).integral_a();
    assert!(integral > 0.1, "{integral}");
    a.set_speed_rpm(1000.0);
    let y0 = y(999)[0];
    let y1 = y(1000)[0];
    let (ia, _) = a.step_m(&y(1000), false);
    let (ib, _) = b.step_m(&y(1000), false);
    let jump = libm::fabs(ia[0] - ib[0]);
    let e = -y1;
    let tau = 1.0 / (2.0 * PI * 1500.0);
    let c = 2.0 * 40.0 / (2.0 * tau + T);
    let bound = 0.5 * 16_000.0 * libm::fabs(e)
        + 2.0 * 9.6e5 * T * libm::fabs(e)
        + 1.0 * c * libm::fabs(y1 - y0);
    let naive = 2.0 * integral;
    eprintln!("schedule change: jump {jump:e} A, bound {bound:e} A, rescaled integral would jump {naive:e} A");
    assert!(jump <= bound * (1.0 + 1e-9) + 1e-15, "{jump} > {bound}");
    assert!(
        jump > 0.5 * bound,
        "the gains did change: {jump} vs {bound}"
    );
    assert!(naive > 10.0 * bound);
    // The integrator is continuous: only the new sample's increment differs.
    let di = a.axis(0).integral_a() - b.axis(0).integral_a();
    assert!(libm::fabs(di - 2.0 * 9.6e5 * T * e) < 1e-12, "{di}");
}

// ---------------------------------------------------------- bias current

#[test]
fn bias_current_can_be_set_at_run_time_and_coils_stay_in_range() {
    let p = seed_controller(T, SC);
    let mut c = Controller::new(&p).unwrap();
    // Out of range: refused, nothing changes.
    assert!(matches!(
        c.set_bias_current_a(0, 2.7),
        Err(ControlError::OutOfRange {
            field: "bias_current_a",
            ..
        })
    ));
    assert!(c.set_bias_current_a(0, -0.1).is_err());
    assert!(c.set_bias_current_a(0, f64::NAN).is_err());
    assert!(c.set_bias_current_a(5, 1.0).is_err());
    assert_eq!(c.bias_current_a()[0], 1.3);
    // i+- = i0 +- ic with the new bias.
    c.set_bias_current_a(0, 0.8).unwrap();
    assert_eq!(c.params().axes[0].bias_current_a, 0.8);
    let (i, _) = c.step_m(&[1e-6, 0.0, 0.0, 0.0, 0.0], false);
    let ic = c.control_current_a()[0];
    assert!(libm::fabs(i[0] - (0.8 + ic)) < 1e-15 && libm::fabs(i[1] - (0.8 - ic)) < 1e-15);
    assert_eq!(i[2], 1.3);
    // Kept over a reset.
    c.reset();
    assert_eq!(c.bias_current_a()[0], 0.8);
    // Any bias in range and any displacement: both coils within 0..=max.
    let mut noise = Noise::new(11);
    for bias in [0.0, 0.1, 1.3, 2.0, 2.6] {
        c.set_bias_current_a(0, bias).unwrap();
        for _ in 0..2000 {
            let (i, _) = c.step_m(&[150e-6 * noise.next(), 0.0, 0.0, 0.0, 0.0], false);
            assert!(
                (0.0..=2.6).contains(&i[0]) && (0.0..=2.6).contains(&i[1]),
                "{i:?}"
            );
        }
    }
}

#[test]
fn validate_refuses_bad_new_parameters() {
    let base = full_params(StartMode::Run, true);
    let field = |p: &ControllerParams| match Controller::new(p) {
        Err(ControlError::OutOfRange { field, .. }) => field,
        Ok(_) => "ok",
    };
    let mut p = base;
    p.axes[0].filters[3] = Filter::LeadLag {
        zero_hz: 0.5,
        pole_hz: 10.0,
    };
    assert_eq!(field(&p), "filter.zero_hz");
    let mut p = base;
    p.schedule.points[2].speed_rpm = 100.0;
    assert_eq!(field(&p), "schedule.speed_rpm");
    let mut p = base;
    p.schedule.points[1].radial.kd = 11.0;
    assert_eq!(field(&p), "schedule.radial.kd_scale");
    let mut p = base;
    if let Coordinates::Cog(c) = &mut p.coordinates {
        c.sensor_z_m = [0.1, 0.1];
    }
    assert_eq!(field(&p), "cog.sensor_span_m");
    let mut p = base;
    if let Coordinates::Cog(c) = &mut p.coordinates {
        c.tilt.kp_a_per_m = -1.0;
    }
    assert_eq!(field(&p), "cog.tilt.kp_a_per_m");
    let mut p = base;
    p.schedule.len = 9;
    assert_eq!(field(&p), "schedule.len");
    assert_eq!(field(&base), "ok");
    let _ = [AxisParams { ..base.axes[0] }; 1];
    let _ = MAX_FILTERS;
}

#[test]
fn bias_ramp_moves_linearly_to_the_target_and_stops_exactly_there() {
    let p = seed_controller(T, SC);
    let mut c = Controller::new(&p).unwrap();
    assert!(c.ramp_bias_current_a(0, 0.8, 0.0).is_err());
    assert!(c.ramp_bias_current_a(0, 3.0, 10.0).is_err());
    assert_eq!(c.bias_current_a()[0], 1.3);
    // 10 A/s at 10 kHz: 1 mA per sample, 1.3 A -> 0.8 A in 500 samples.
    c.ramp_bias_current_a(0, 0.8, 10.0).unwrap();
    assert_eq!(c.params().axes[0].bias_current_a, 0.8);
    let mut prev = 1.3;
    for n in 1..=600 {
        let (i, _) = c.step_m(&[2e-6, 0.0, 0.0, 0.0, 0.0], false);
        let b = c.bias_current_a()[0];
        let expect = if n < 500 { 1.3 - 1e-3 * n as f64 } else { 0.8 };
        assert!(libm::fabs(b - expect) < 1e-12, "n {n}: {b} vs {expect}");
        assert!(prev - b <= 1e-3 + 1e-12 && b <= prev);
        let ic = c.control_current_a()[0];
        assert!(libm::fabs(i[0] - (b + ic).clamp(0.0, 2.6)) < 1e-15);
        assert!(libm::fabs(i[1] - (b - ic).clamp(0.0, 2.6)) < 1e-15);
        prev = b;
    }
    assert_eq!(c.bias_current_a()[0], 0.8);
    // Up again, and a set during a ramp ends it at once.
    c.ramp_bias_current_a(0, 2.0, 10.0).unwrap();
    c.step_m(&[0.0; AXES], false);
    assert!(libm::fabs(c.bias_current_a()[0] - 0.801) < 1e-12);
    c.set_bias_current_a(0, 1.0).unwrap();
    c.step_m(&[0.0; AXES], false);
    assert_eq!(c.bias_current_a()[0], 1.0);
}
