//! Shared parameter sets of the feature tests: the seed controller with
//! every filter kind, COG coordinates on the seed rig's geometry and a gain
//! schedule.
#![allow(dead_code)]
use amb_control::{
    seed_controller, CogParams, ControllerParams, Coordinates, Filter, GainScale, GainSchedule,
    PidGains, SchedulePoint, StartMode,
};
use amb_signals::Scaling;

pub const T: f64 = 1e-4;
pub const SC: Scaling = Scaling {
    sensor_m_per_count: 1e-7,
    current_a_per_count: 1e-3,
};

/// The seed rig's geometry: sensors at -0.04 and 0.56 m, AMBs at 0 and
/// 0.52 m; the centre of gravity moved to 0.20 m (asymmetric).
pub fn cog_params(cog_z_m: f64) -> CogParams {
    CogParams {
        sensor_z_m: [-0.04, 0.56],
        bearing_z_m: [0.0, 0.52],
        cog_z_m,
        translation: PidGains {
            kp_a_per_m: 16_000.0,
            ki_a_per_m_s: 9.6e5,
            kd_a_s_per_m: 40.0,
            d_filter_hz: 1500.0,
        },
        tilt: PidGains {
            kp_a_per_m: 14_000.0,
            ki_a_per_m_s: 8.4e5,
            kd_a_s_per_m: 35.0,
            d_filter_hz: 1500.0,
        },
    }
}

/// A group's gain multipliers.
pub fn scale(kp: f64, ki: f64, kd: f64) -> GainScale {
    GainScale { kp, ki, kd }
}

/// The schedule of [`SchedulePoint::ONE`] followed by `points`.
pub fn schedule_after_one(points: &[SchedulePoint]) -> GainSchedule {
    let mut s = GainSchedule::NONE;
    s.points[0] = SchedulePoint::ONE;
    s.points[1..=points.len()].copy_from_slice(points);
    s.len = points.len() + 1;
    s
}

pub fn schedule() -> GainSchedule {
    schedule_after_one(&[
        SchedulePoint {
            speed_rpm: 3000.0,
            radial: scale(1.2, 0.8, 1.5),
            axial: scale(0.9, 1.0, 1.1),
        },
        SchedulePoint {
            speed_rpm: 9000.0,
            radial: scale(1.4, 0.6, 2.0),
            axial: GainScale::ONE,
        },
    ])
}

/// Seed controller with a notch (incl. the 1.5 kHz worst case), a
/// low-pass, a 1 Hz notch and a lead-lag on the radial axes, a lead-lag
/// and a low-pass on z; optionally in COG coordinates; with the schedule.
pub fn full_params(start: StartMode, cog: bool) -> ControllerParams {
    let mut p = seed_controller(T, SC);
    p.start = start;
    for k in 0..4 {
        p.axes[k].filters = [
            Filter::Notch {
                freq_hz: 1500.0,
                damping: 0.1,
                depth: 0.0,
            },
            Filter::LowPass2 {
                freq_hz: 3000.0,
                damping: 0.707,
            },
            Filter::Notch {
                freq_hz: 1.0,
                damping: 0.2,
                depth: 0.5,
            },
            Filter::LeadLag {
                zero_hz: 400.0,
                pole_hz: 800.0,
            },
        ];
    }
    p.axes[4].filters[0] = Filter::LeadLag {
        zero_hz: 300.0,
        pole_hz: 600.0,
    };
    p.axes[4].filters[1] = Filter::LowPass2 {
        freq_hz: 1.0,
        damping: 0.707,
    };
    if cog {
        p.coordinates = Coordinates::Cog(cog_params(0.2));
    }
    p.schedule = schedule();
    p
}

/// A small deterministic pseudo-random sequence in -1..1.
pub struct Noise(u64);
impl Noise {
    pub fn new(seed: u64) -> Self {
        Self(seed | 1)
    }
    pub fn next(&mut self) -> f64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}
