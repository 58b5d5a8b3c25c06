//! Stepping never allocates: a counting global allocator around `System`
//! counts every alloc and realloc (of this thread) while f64 and f32 controllers, with every
//! filter kind, COG coordinates and a gain schedule, go through levitate,
//! run (speed sweep, bias change), land, fault, reset, amplifier-off
//! recovery and a silent plant. Construction may allocate (it does not
//! either, but that is not the contract); stepping must not.
mod common;
use amb_control::{Controller, ControllerOf, Real, StartMode, SupervisorState};
use amb_signals::{sample_flags, SensorSample, AXES};
use amb_testkit::{count_allocations, CountingAlloc};
use common::*;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

/// Drive `c` through every state; returns the states seen (bit mask).
fn exercise<R: Real>(c: &mut ControllerOf<R>, counts: bool) -> u32 {
    let mut seen = 0u32;
    let mut tick = 0u32;
    let mut noise = Noise::new(5);
    let rest = [-125e-6, 0.0, -120e-6, 0.0, 0.0];
    let mut step = |c: &mut ControllerOf<R>, flags: u16, seen: &mut u32| {
        let base = match c.state() {
            SupervisorState::Idle | SupervisorState::Fault(_) => rest,
            _ => c.setpoint_m(),
        };
        let mut y = [0.0; AXES];
        for k in 0..AXES {
            y[k] = base[k] + 2e-6 * noise.next();
        }
        if counts {
            let s = SensorSample {
                tick,
                flags,
                adc_counts: y.map(|v| SC.displacement_to_counts(v)),
            };
            std::hint::black_box(c.step(&s));
        } else {
            std::hint::black_box(c.step_flags_r(&y.map(R::from_f64), flags));
        }
        tick = tick.wrapping_add(1);
        *seen |= 1
            << match c.state() {
                SupervisorState::Idle => 0,
                SupervisorState::Levitate => 1,
                SupervisorState::Run => 2,
                SupervisorState::Land => 3,
                SupervisorState::Fault(_) => 4,
            };
    };
    // `n` steps with the sample flags `flags`.
    let mut steps = |c: &mut ControllerOf<R>, n: usize, flags: u16| {
        for _ in 0..n {
            step(c, flags, &mut seen);
        }
    };
    steps(c, 100, 0);
    c.levitate();
    steps(c, 2000, 0);
    for i in 0..2000 {
        c.set_speed_rpm(i as f64 * 6.0);
        steps(c, 1, 0);
    }
    c.set_bias_current_a(2, 1.0).unwrap();
    c.ramp_bias_current_a(0, 0.9, 5.0).unwrap();
    assert!(c.set_bias_current_a(2, 99.0).is_err());
    steps(c, 200, 0);
    c.land();
    steps(c, 3000, 0);
    c.levitate();
    steps(c, 2000, 0);
    steps(c, 100, sample_flags::AMP_OFF);
    steps(c, 2000, 0);
    c.plant_silent();
    steps(c, 10, sample_flags::AMP_OFF);
    steps(c, 2000, 0);
    steps(c, 10, sample_flags::FAULT);
    c.reset();
    c.enable();
    steps(c, 500, 0);
    seen
}

#[test]
fn stepping_allocates_nothing_in_f64_and_f32_in_every_state() {
    let mut runs = 0;
    for cog in [false, true] {
        let p = full_params(StartMode::Idle, cog);
        let mut c64 = Controller::new(&p).unwrap();
        let mut c32 = Controller::<f32>::build(&p).unwrap();
        for counts in [true, false] {
            let ((s64, s32), allocated) =
                count_allocations(|| (exercise(&mut c64, counts), exercise(&mut c32, counts)));
            assert_eq!(
                allocated, 0,
                "cog {cog} counts {counts}: allocations while stepping"
            );
            assert_eq!(s64, 0b11111, "states seen {s64:b}");
            assert_eq!(s32, 0b11111, "states seen {s32:b}");
            assert!(c64.recoveries() >= 2 && c32.recoveries() >= 2);
            runs += 1;
        }
    }
    // The counter does count (the test can fail).
    amb_testkit::assert_counter_counts();
    assert_eq!(runs, 4);
}
