//! The single-precision core against the f64 one, and the f32 filters'
//! coefficients at the worst cases (independent truth: the f64
//! implementation, the analog prototypes, the direct-form alternative).
mod common;
use amb_control::{Biquad, Controller, Filter, StartMode, SupervisorState};
use amb_signals::{sample_flags, SensorSample, AXES};
use common::*;
use core::f64::consts::PI;

/// A scripted run through every supervisor state with closed-loop-like
/// input (the rotor at the f64 controller's setpoint of the previous
/// sample plus 50 Hz, 1.5 kHz and noise disturbances of some um), fed to
/// both controllers alike. Returns the largest coil-current difference (A)
/// of the continuous outputs, the largest command-count difference, the
/// samples compared and the states visited.
fn run_pair(cog: bool) -> (f64, u16, usize, [bool; 5]) {
    let p = full_params(StartMode::Idle, cog);
    let mut c64 = Controller::new(&p).unwrap();
    let mut c32 = Controller::<f32>::build(&p).unwrap();
    // Twins for the continuous path (step_flags), driven alike.
    let mut m64 = Controller::new(&p).unwrap();
    let mut m32 = Controller::<f32>::build(&p).unwrap();
    let mut noise = Noise::new(7);
    let rest = [-125e-6, 10e-6, -120e-6, -5e-6, 20e-6];
    let mut max_da = 0.0_f64;
    let mut max_dc = 0u16;
    let mut n = 0usize;
    let mut seen = [false; 5];
    let mut tick = 0u32;
    let mut step = |c64: &mut Controller,
                    c32: &mut Controller<f32>,
                    m64: &mut Controller,
                    m32: &mut Controller<f32>,
                    flags: u16| {
        let t = tick as f64 * T;
        let base = match c64.state() {
            SupervisorState::Idle | SupervisorState::Fault(_) => rest,
            _ => c64.setpoint_m(),
        };
        let mut y = [0.0; AXES];
        for k in 0..AXES {
            let ph = k as f64;
            y[k] = base[k]
                + 20e-6 * libm::sin(2.0 * PI * 50.0 * t + ph)
                + 3e-6 * libm::sin(2.0 * PI * 1500.0 * t + 2.0 * ph)
                + 2e-6 * noise.next();
        }
        let s = SensorSample {
            tick,
            flags,
            adc_counts: y.map(|v| SC.displacement_to_counts(v)),
        };
        let a = c64.step(&s);
        let b = c32.step(&s);
        assert_eq!(c64.state(), c32.state(), "tick {tick}");
        assert_eq!(a.flags, b.flags, "tick {tick}");
        for k in 0..a.coil_counts.len() {
            max_dc = max_dc.max(a.coil_counts[k].abs_diff(b.coil_counts[k]));
        }
        let (ia, fa) = m64.step_flags(&y, flags);
        let (ib, fb) = m32.step_flags(&y, flags);
        assert_eq!(fa, fb);
        for k in 0..ia.len() {
            max_da = max_da.max(libm::fabs(ia[k] - ib[k]));
        }
        seen[match c64.state() {
            SupervisorState::Idle => 0,
            SupervisorState::Levitate => 1,
            SupervisorState::Run => 2,
            SupervisorState::Land => 3,
            SupervisorState::Fault(_) => 4,
        }] = true;
        tick += 1;
        n += 1;
    };
    macro_rules! all {
        ($($call:tt)*) => {
            c64.$($call)*;
            c32.$($call)*;
            m64.$($call)*;
            m32.$($call)*;
        };
    }
    for _ in 0..200 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    all!(levitate());
    for _ in 0..4000 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    assert_eq!(c64.state(), SupervisorState::Run);
    // Speed sweep through the whole schedule and beyond.
    for i in 0..6000 {
        let rpm = 12_000.0 * i as f64 / 6000.0;
        all!(set_speed_rpm(rpm));
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    all!(set_bias_current_a(0, 1.0).unwrap());
    for _ in 0..500 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    all!(set_bias_current_a(0, 1.3).unwrap());
    all!(land());
    for _ in 0..4000 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    assert_eq!(c64.state(), SupervisorState::Idle);
    all!(levitate());
    for _ in 0..3000 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    // Amplifier-off spell (10 ms > 5 ms): recovery lift.
    for _ in 0..100 {
        step(
            &mut c64,
            &mut c32,
            &mut m64,
            &mut m32,
            sample_flags::AMP_OFF,
        );
    }
    for _ in 0..3000 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    assert_eq!(c64.recoveries(), 1);
    // A silent plant, back with its amplifiers on: carries on.
    all!(plant_silent());
    for _ in 0..500 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    // Fault, reset, enable.
    for _ in 0..100 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, sample_flags::FAULT);
    }
    all!(reset());
    all!(enable());
    for _ in 0..1000 {
        step(&mut c64, &mut c32, &mut m64, &mut m32, 0);
    }
    (max_da, max_dc, n, seen)
}

/// Tolerance: one command count (1 mA) on the quantised commands; the
/// continuous currents within 0.1 count (100 uA), so that the two cores'
/// counts differ only where the f64 value lies within 100 uA of a rounding
/// boundary. What to expect: f32 rounds at 6e-8 relative; that on the
/// ~1e-4 m readings (6e-12 m) times the largest gain in the path (the
/// derivative's input gain 2 kd / (2 tau + T) = 2.6e5 A/m, times the
/// lead-lag's high-frequency gain 2 and the schedule's kd scale 2) is
/// ~6e-6 A; the 1 Hz notch in the radial path is worse conditioned (its
/// states move by g ~ 3e-4 of their input per sample): ~5 nm in f32
/// (`f32_1_hz_sections_follow_f64_in_time`), times kp 1.4 x 16000 A/m,
/// ~1e-4 A. Measured: 1.2e-5 A (bearing), 1.7e-5 A (COG).
#[test]
fn f32_core_follows_the_f64_core_within_one_count_through_every_state() {
    for cog in [false, true] {
        let (da, dc, n, seen) = run_pair(cog);
        eprintln!("cog {cog}: {n} samples, max |di| = {da:e} A, max count difference {dc}");
        assert!(seen.iter().all(|&s| s), "states visited {seen:?}");
        assert!(dc <= 1, "counts differ by {dc}");
        assert!(
            da <= 0.1 * SC.current_a_per_count,
            "currents differ by {da} A"
        );
        // Not trivially equal: f32 does round differently.
        assert!(da > 0.0);
    }
}

/// Direct-form II coefficients of a filter, from the analog prototype by
/// the pre-warped bilinear transform (the textbook route, independent of
/// the crate's state-variable realisation): `(b, a)` with `a0 = 1`.
fn direct_form(f: &Filter, t: f64) -> ([f64; 3], [f64; 2]) {
    let (num, den, w) = match *f {
        Filter::Notch {
            freq_hz,
            damping,
            depth,
        } => {
            let w = 2.0 * PI * freq_hz;
            (
                [1.0, 2.0 * depth * damping * w, w * w],
                [1.0, 2.0 * damping * w, w * w],
                w,
            )
        }
        Filter::LowPass2 { freq_hz, damping } => {
            let w = 2.0 * PI * freq_hz;
            ([0.0, 0.0, w * w], [1.0, 2.0 * damping * w, w * w], w)
        }
        Filter::LeadLag { zero_hz, pole_hz } => {
            let (wz, wp) = (2.0 * PI * zero_hz, 2.0 * PI * pole_hz);
            // (1 + s/wz)/(1 + s/wp) = (wp/wz s + wp)/(s + wp)
            ([0.0, wp / wz, wp], [0.0, 1.0, wp], libm::sqrt(wz * wp))
        }
        Filter::None => return ([1.0, 0.0, 0.0], [0.0, 0.0]),
    };
    let k = w / libm::tan(0.5 * w * t);
    let bil = |c: [f64; 3]| {
        [
            c[0] * k * k + c[1] * k + c[2],
            -2.0 * c[0] * k * k + 2.0 * c[2],
            c[0] * k * k - c[1] * k + c[2],
        ]
    };
    let (n, d) = (bil(num), bil(den));
    (
        [n[0] / d[0], n[1] / d[0], n[2] / d[0]],
        [d[1] / d[0], d[2] / d[0]],
    )
}

/// Analog prototype response at `f_hz`: (magnitude, phase).
fn analog(f: &Filter, f_hz: f64) -> (f64, f64) {
    let w = 2.0 * PI * f_hz;
    let (nr, ni, dr, di) = match *f {
        Filter::Notch {
            freq_hz,
            damping,
            depth,
        } => {
            let w0 = 2.0 * PI * freq_hz;
            (
                w0 * w0 - w * w,
                2.0 * depth * damping * w0 * w,
                w0 * w0 - w * w,
                2.0 * damping * w0 * w,
            )
        }
        Filter::LowPass2 { freq_hz, damping } => {
            let w0 = 2.0 * PI * freq_hz;
            (w0 * w0, 0.0, w0 * w0 - w * w, 2.0 * damping * w0 * w)
        }
        Filter::LeadLag { zero_hz, pole_hz } => {
            (1.0, w / (2.0 * PI * zero_hz), 1.0, w / (2.0 * PI * pole_hz))
        }
        Filter::None => (1.0, 0.0, 1.0, 0.0),
    };
    (
        libm::sqrt((nr * nr + ni * ni) / (dr * dr + di * di)),
        libm::atan2(ni, nr) - libm::atan2(di, dr),
    )
}

/// Pole radius and angle (rad) of `z^2 + a1 z + a2`.
fn df_pole(a: [f64; 2]) -> (f64, f64) {
    let disc = a[0] * a[0] - 4.0 * a[1];
    if disc < 0.0 {
        let re = -0.5 * a[0];
        let im = 0.5 * libm::sqrt(-disc);
        (libm::sqrt(re * re + im * im), libm::atan2(im, re))
    } else {
        let r = libm::sqrt(disc);
        (
            libm::fabs(-0.5 * a[0] + 0.5 * r).max(libm::fabs(-0.5 * a[0] - 0.5 * r)),
            0.0,
        )
    }
}

fn worst_cases() -> [Filter; 9] {
    [
        Filter::Notch {
            freq_hz: 1500.0,
            damping: 0.1,
            depth: 0.0,
        },
        Filter::Notch {
            freq_hz: 4900.0,
            damping: 0.01,
            depth: 0.0,
        },
        Filter::Notch {
            freq_hz: 1.0,
            damping: 0.01,
            depth: 0.0,
        },
        Filter::Notch {
            freq_hz: 1.0,
            damping: 0.2,
            depth: 0.5,
        },
        Filter::LowPass2 {
            freq_hz: 1.0,
            damping: 0.05,
        },
        Filter::LowPass2 {
            freq_hz: 1.0,
            damping: 0.707,
        },
        Filter::LowPass2 {
            freq_hz: 4900.0,
            damping: 0.707,
        },
        Filter::LeadLag {
            zero_hz: 1.0,
            pole_hz: 10.0,
        },
        Filter::LeadLag {
            zero_hz: 400.0,
            pole_hz: 800.0,
        },
    ]
}

#[test]
fn f32_filter_coefficients_are_stable_and_keep_the_response_at_the_worst_cases() {
    let grid = [
        0.01, 0.1, 0.5, 0.9, 1.0, 1.1, 2.0, 10.0, 100.0, 450.0, 1000.0, 1400.0, 1500.0, 1600.0,
        3000.0, 4800.0, 4900.0, 4990.0,
    ];
    for f in worst_cases() {
        let b64 = Biquad::new(&f, T);
        let b32 = Biquad::<f32>::build(&f, T);
        let r32 = b32.poles_radius();
        assert!(r32 < 1.0, "{f:?}: f32 pole radius {r32}");
        // The f64 realisation is the prototype: exact at the pre-warping
        // frequency.
        let f0 = f.prewarp_hz().unwrap();
        let (m, ph) = b64.response(f0, T);
        let (ma, pa) = analog(&f, f0);
        assert!(
            libm::fabs(m - ma) <= 1e-9 * ma + 1e-10,
            "{f:?}: {m} vs {ma}"
        );
        if ma > 1e-6 {
            // (The phase of a full null is undefined.)
            assert!(libm::fabs(ph - pa) <= 1e-7, "{f:?}: {ph} vs {pa}");
        }
        // The f64 state-variable section has the direct-form design's
        // response (what Biquad computed before the change of form), to
        // 1e-9 relative; 1e-7 absolute at a null, whose depth in f64 is
        // limited by the direct form's own rounding at 1 Hz (4e-8).
        let (bd, ad) = direct_form(&f, T);
        for fr in grid {
            let th = 2.0 * PI * fr * T;
            let z1 = (libm::cos(th), -libm::sin(th));
            let z2 = (libm::cos(2.0 * th), -libm::sin(2.0 * th));
            let n = (
                bd[0] + bd[1] * z1.0 + bd[2] * z2.0,
                bd[1] * z1.1 + bd[2] * z2.1,
            );
            let d = (
                1.0 + ad[0] * z1.0 + ad[1] * z2.0,
                ad[0] * z1.1 + ad[1] * z2.1,
            );
            let md = libm::hypot(n.0, n.1) / libm::hypot(d.0, d.1);
            let (m, _) = b64.response(fr, T);
            assert!(
                libm::fabs(m - md) <= 1e-9 * md + 1e-7,
                "{f:?} at {fr}: {m} vs {md}"
            );
        }
        // f32 against f64: the response changes by at most 1e-3 of the
        // gain (absolute 1e-4 where the gain is below 0.1, at a null), at
        // every frequency; 1e-5 away from a 1 Hz section's own band.
        let mut worst = 0.0_f64;
        for fr in grid {
            let (m64, p64) = b64.response(fr, T);
            let (m32, p32) = b32.response(fr, T);
            let h64 = (m64 * libm::cos(p64), m64 * libm::sin(p64));
            let h32 = (m32 * libm::cos(p32), m32 * libm::sin(p32));
            let d = libm::hypot(h64.0 - h32.0, h64.1 - h32.1);
            let rel = d / m64.max(0.1);
            worst = worst.max(rel);
            assert!(rel <= 1e-3, "{f:?} at {fr} Hz: |dH| = {d} (|H| {m64})");
        }
        eprintln!("{f:?}: f32 pole radius {r32:.9}, worst |dH|/|H| {worst:e}");
    }
}

/// Why the state-variable form: a direct-form biquad rounded to f32 loses a
/// 1 Hz pole (its frequency off by percent or the pole outside the unit
/// circle), the state-variable form keeps it to 1e-5.
#[test]
fn direct_form_f32_would_lose_a_1_hz_pole_the_state_variable_form_keeps_it() {
    let f = Filter::LowPass2 {
        freq_hz: 1.0,
        damping: 0.05,
    };
    let (_, a) = direct_form(&f, T);
    let (r64, th64) = df_pole(a);
    let a32 = a.map(|x| x as f32 as f64);
    let (r32, th32) = df_pole(a32);
    let df_freq_err = libm::fabs(th32 - th64) / th64;
    let df_radius_err = libm::fabs(r32 - r64) / (1.0 - r64);
    // The state-variable f32 section: its resonance (peak) frequency.
    let b32 = Biquad::<f32>::build(&f, T);
    let b64 = Biquad::new(&f, T);
    let peak = |b: &Biquad<f32>| {
        let mut best = (0.0, 0.0);
        for i in 0..4000 {
            let fr = 0.8 + 0.4 * i as f64 / 4000.0;
            let m = b.response(fr, T).0;
            if m > best.1 {
                best = (fr, m);
            }
        }
        best
    };
    let (fp32, mp32) = peak(&b32);
    let (m64, _) = b64.response(fp32, T);
    eprintln!(
        "direct form f32: pole frequency error {df_freq_err:e}, (1 - r) error {df_radius_err:e}; \
         state-variable f32: peak at {fp32} Hz, |H| {mp32} vs f64 {m64}"
    );
    assert!(
        df_freq_err > 1e-2 || df_radius_err > 0.1,
        "direct form f32 did not lose the pole"
    );
    assert!(libm::fabs(fp32 - 0.9975) < 2e-3, "peak at {fp32}");
    assert!(libm::fabs(mp32 - m64) <= 1e-5 * m64, "{mp32} vs {m64}");
}

/// Time domain at 1 Hz: a 100 um step through the f32 and f64 1 Hz
/// low-pass (and notch), 3 s: the f32 output stays within 1e-4 of the step
/// (10 nm, a tenth of a sensor count) of the f64 one.
#[test]
fn f32_1_hz_sections_follow_f64_in_time() {
    for f in [
        Filter::LowPass2 {
            freq_hz: 1.0,
            damping: 0.707,
        },
        Filter::Notch {
            freq_hz: 1.0,
            damping: 0.2,
            depth: 0.0,
        },
        Filter::LeadLag {
            zero_hz: 1.0,
            pole_hz: 10.0,
        },
    ] {
        let mut b64 = Biquad::new(&f, T);
        let mut b32 = Biquad::<f32>::build(&f, T);
        b64.prime(-50e-6);
        b32.prime(-50e-6_f32);
        let mut worst = 0.0_f64;
        for i in 0..30_000 {
            let x = if i < 10 { -50e-6 } else { 50e-6 };
            let y64 = b64.update(x);
            let y32 = b32.update(x as f32) as f64;
            worst = worst.max(libm::fabs(y64 - y32));
        }
        eprintln!("{f:?}: max |y32 - y64| = {worst:e} m over 3 s");
        assert!(worst <= 1e-4 * 100e-6, "{f:?}: {worst}");
    }
}
