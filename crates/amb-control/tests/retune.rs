//! Online tuning through the public API: `retune` never allocates (f64
//! and f32, bearing and COG coordinates, every filter kind including 1 Hz
//! sections, a gain schedule at speed), and after a noisy run and a quiet
//! spell (5 s: long for the 1 Hz sections too) it does not kick: every gain of the table changed, or every gain
//! and filter value, the next command equals the one without the retune
//! within a count. (On a moving measurement the new gains act on the
//! change of the filtered measurement from the next sample on, and a
//! re-primed filter steps by its transient: that is not a bump of the
//! stored state, and the unit tests pin the exact cases.)
mod common;
use amb_control::tunable::{for_each, Param};
use amb_control::{ControllerOf, ControllerParams, Real, StartMode, SupervisorState};
use amb_signals::{SensorSample, AXES};
use amb_testkit::{assert_counter_counts, count_allocations, CountingAlloc};
use common::*;

/// The quiet reading, counts (3 um).
const QUIET: i16 = 30;

/// The tick after the quiet spell.
const QUIET_END: u32 = 53_000;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

/// `p` with every gain (and, with `filters`, every filter value) of the
/// table changed by a few per cent (bias and setpoints left: they ramp /
/// step by design).
fn retuned(p: &ControllerParams, filters: bool) -> ControllerParams {
    let mut q = *p;
    let mut i = 0.0;
    for_each(p, |k| {
        let key = k.to_string();
        if key.ends_with("bias_current_a")
            || key.ends_with("setpoint_m")
            || (!filters && matches!(k, Param::Filter { .. }))
        {
            return;
        }
        i += 1.0;
        let (lo, hi) = k.static_range(p).unwrap();
        let v = k.get(p).unwrap();
        let w = (v * (1.0 + 0.03 * (1.0 + i % 3.0))).clamp(lo, hi);
        let w = if w == v { lo + 0.5 * (hi - lo) } else { w };
        k.set(&mut q, w).unwrap();
    });
    q
}

/// Largest coil count difference of the next command with and without a
/// retune to `retuned(p, filters)` after 3000 noisy and 50000 quiet samples; asserts that
/// neither the retune nor its refusal allocates.
fn next_count_diff<R: Real>(cog: bool, filters: bool) -> i32 {
    // The setpoint at 3 um: the quiet reading (30 counts) has no error, so
    // the integrators hold still, and the filters sit at 3 um, not at 0
    // (where a section rebuilt from zero state would not kick either).
    let mut p0 = full_params(StartMode::Run, cog);
    for a in &mut p0.axes {
        a.setpoint_m = QUIET as f64 * SC.sensor_m_per_count;
    }
    let mut c = ControllerOf::<R>::build(&p0).unwrap();
    c.set_speed_rpm(6000.0);
    let mut noise = Noise::new(3);
    // +-2 counts (0.2 um) of noise about 3.3 um.
    let counts = |n: &mut Noise| -> [i16; AXES] {
        core::array::from_fn(|_| (QUIET as f64 + 3.0 + 2.0 * n.next()).round() as i16)
    };
    for tick in 0..QUIET_END {
        // Noise, then 5 s quiet at the setpoint (the 1 Hz sections'
        // transients decay by exp(-zeta w t) < 2e-3).
        let reading = if tick < 3000 {
            counts(&mut noise)
        } else {
            [QUIET; AXES]
        };
        c.step(&SensorSample {
            tick,
            flags: 0,
            adc_counts: reading,
        });
    }
    let last = [QUIET; AXES];
    assert_eq!(c.state(), SupervisorState::Run);
    let p1 = retuned(&p0, filters);
    assert_ne!(p1, p0);
    let before = c.clone();
    let (r, allocs) = count_allocations(|| c.retune(&p1));
    r.unwrap();
    assert_eq!(allocs, 0, "retune allocated");
    assert_eq!(c.params(), &p1);
    // Refusals do not allocate either.
    let mut bad = p1;
    bad.period_s *= 2.0;
    let (r, allocs) = count_allocations(|| c.retune(&bad));
    assert!(r.is_err());
    assert_eq!(allocs, 0);
    let s = SensorSample {
        tick: QUIET_END,
        flags: 0,
        adc_counts: last,
    };
    let (a, b) = (c.step(&s), before.clone().step(&s));
    assert!(
        a.coil_counts.iter().all(|&n| n > 0 && n < 2600),
        "saturated: {a:?}"
    );
    (0..a.coil_counts.len())
        .map(|k| (a.coil_counts[k] as i32 - b.coil_counts[k] as i32).abs())
        .max()
        .unwrap()
}

#[test]
fn retune_does_not_allocate_and_does_not_kick() {
    assert_counter_counts();
    for cog in [false, true] {
        for filters in [false, true] {
            let d = next_count_diff::<f64>(cog, filters);
            assert!(d <= 1, "cog {cog}, filters {filters}: f64 {d} counts");
            let d = next_count_diff::<f32>(cog, filters);
            assert!(d <= 1, "cog {cog}, filters {filters}: f32 {d} counts");
        }
    }
}
