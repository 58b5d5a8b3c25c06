//! Stability margins of the seed controller on the seed rig, from the
//! linearised loop (the figures quoted in
//! configs/controllers/zhang2023-rigid.toml):
//!
//! L(jw) = C(z) z^-1 ZOH(jw) A(jw) S(jw) P(jw),  z = exp(jwT)
//!
//! with the discrete PID as implemented (backward-Euler integral, Tustin
//! filtered derivative), one period of command delay, the DAC's zero-order
//! hold, the first-order amplifier and sensor, and the rigid mode
//! `P = g ki / (m_eff s^2 - ks)` (parallel mode: m/2, g = 1; conical mode:
//! Id / (2 l_a^2), g = l_s / l_a for the outboard sensors).
use amb_control::seed_controller;
use amb_plant::force::MagnetAxis;
use amb_plant::seed_rig;
use std::f64::consts::PI;

#[derive(Clone, Copy)]
struct C(f64, f64);
impl C {
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
    fn scale(self, k: f64) -> C {
        C(self.0 * k, self.1 * k)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    fn arg(self) -> f64 {
        self.1.atan2(self.0)
    }
    fn expi(phi: f64) -> C {
        C(phi.cos(), phi.sin())
    }
}

struct Margins {
    phase_margin_deg: f64,
    crossover_hz: f64,
    gain_margin_down_db: f64,
    gain_margin_up_db: f64,
    max_sensitivity: f64,
}

fn margins(axis: usize, m_eff: f64, gain: f64) -> Margins {
    let rig = seed_rig();
    let cp = seed_controller(rig.period_s(), rig.scaling);
    let a = cp.axes[axis];
    let t = cp.period_s;
    let (ki, ks) = if axis < 4 {
        let r = &rig.radial_amb[0];
        let m = MagnetAxis::new(
            r.air_gap_m,
            r.pole_area_m2,
            r.turns_per_coil,
            r.pole_angle_deg,
        );
        (
            m.ki_n_per_a(a.bias_current_a),
            m.ks_n_per_m(a.bias_current_a),
        )
    } else {
        let r = &rig.axial_amb;
        let m = MagnetAxis::new(r.air_gap_m, r.pole_area_m2, r.turns_per_coil, 0.0);
        (
            m.ki_n_per_a(a.bias_current_a),
            m.ks_n_per_m(a.bias_current_a),
        )
    };
    let tau = 1.0 / (2.0 * PI * a.d_filter_hz);
    let lp = |f_c: f64, w: f64| C(1.0, 0.0).div(C(1.0, w / (2.0 * PI * f_c)));
    let l_of = |w: f64| {
        let zi = C::expi(-w * t); // z^-1
        let one_minus_zi = C(1.0, 0.0).add(zi.scale(-1.0));
        let pid = C(a.kp_a_per_m, 0.0)
            .add(C(a.ki_a_per_m_s * t, 0.0).div(one_minus_zi))
            .add(
                one_minus_zi
                    .scale(2.0 * a.kd_a_s_per_m)
                    .div(C(2.0 * tau + t, 0.0).add(zi.scale(-(2.0 * tau - t)))),
            );
        let zoh = one_minus_zi.div(C(0.0, w * t));
        let plant = C(gain * ki, 0.0).div(C(-m_eff * w * w - ks, 0.0));
        pid.mul(zi)
            .mul(zoh)
            .mul(lp(rig.amplifier.cutoff_hz, w))
            .mul(lp(rig.sensors.cutoff_hz, w))
            .mul(plant)
    };
    let mut out = Margins {
        phase_margin_deg: f64::INFINITY,
        crossover_hz: 0.0,
        gain_margin_down_db: f64::INFINITY,
        gain_margin_up_db: f64::INFINITY,
        max_sensitivity: 0.0,
    };
    let mut prev: Option<(f64, f64)> = None;
    let mut f = 1.0;
    while f < 0.5 / t {
        let l = l_of(2.0 * PI * f);
        let (mag, ph) = (l.abs(), l.arg());
        out.max_sensitivity = out.max_sensitivity.max(1.0 / C(1.0, 0.0).add(l).abs());
        if let Some((pm, pp)) = prev {
            if (pm - 1.0) * (mag - 1.0) < 0.0 {
                let pm_deg = 180.0 + ph.to_degrees();
                if pm_deg < out.phase_margin_deg {
                    out.phase_margin_deg = pm_deg;
                    out.crossover_hz = f;
                }
            }
            // Phase crosses -180 deg (the atan2 branch cut, not a wrap near 0).
            if pp * ph < 0.0 && ph.abs() > 2.0 {
                let db = 20.0 * mag.log10();
                if db > 0.0 {
                    out.gain_margin_down_db = out.gain_margin_down_db.min(db);
                } else {
                    out.gain_margin_up_db = out.gain_margin_up_db.min(-db);
                }
            }
        }
        prev = Some((mag, ph));
        f *= 1.001;
    }
    out
}

#[test]
fn seed_controller_has_healthy_margins_on_both_rigid_modes_and_axial() {
    let rig = seed_rig();
    let r = &rig.rotor;
    let l_a = rig.radial_amb[0].z_m - r.center_of_mass_z_m;
    let l_s = rig.sensors.plane_z_m[0] - r.center_of_mass_z_m;
    let cases = [
        ("parallel", 0, r.mass_kg / 2.0, 1.0),
        (
            "conical",
            0,
            r.transverse_inertia_kg_m2 / (2.0 * l_a * l_a),
            l_s / l_a,
        ),
        ("axial", 4, r.mass_kg, 1.0),
    ];
    for (name, axis, m_eff, g) in cases {
        let m = margins(axis, m_eff, g);
        eprintln!(
            "{name}: PM {:.1} deg at {:.0} Hz, GM down {:.1} dB, up {:.1} dB, |S| max {:.2}",
            m.phase_margin_deg,
            m.crossover_hz,
            m.gain_margin_down_db,
            m.gain_margin_up_db,
            m.max_sensitivity
        );
        assert!(m.phase_margin_deg > 40.0, "{name}");
        assert!(m.gain_margin_down_db > 6.0, "{name}");
        assert!(m.gain_margin_up_db > 10.0, "{name}");
        assert!(m.max_sensitivity < 2.0, "{name}");
    }
}
