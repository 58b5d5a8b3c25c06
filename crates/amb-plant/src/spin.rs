//! The rotor's spin as a state (issue "drop tests"): the drive, the drag,
//! and the friction torques of the touchdown contacts decide the spin
//! speed, instead of a prescribed profile ([`crate::SpinProfile`]).
//!
//! ```text
//! Ip W' = T_drive(W, I) + sum_j T_j - c_v W - c_w W |W|
//! I'    = W_set - W                       (speed drive: the PI's integral)
//! T_drive = off: 0 | torque: T | speed: clamp(kp (W_set - W) + ki I, -T_max, T_max)
//! ```
//!
//! `T_j = -Ft_j R_r` is the friction torque of TDB `j` on the rotor
//! ([`crate::tdb::RadialContact::spin_torque_n_m`]), `c_v` the viscous
//! drag of the motor and the bearings' seals, `c_w` the windage. The speed
//! drive's integral stops while the torque is at its limit (anti-windup by
//! clamping the integration), as a drive's speed loop does.
//!
//! Both plants integrate it when the rig's drive is not `Prescribed`
//! ([`crate::FlexPlant`] in its sub-steps, [`crate::RigidPlant`] in its
//! RK4), with the energy ledger ([`crate::energy`]) and the races'
//! temperatures; `amb drop` runs drop tests on it.

use std::f64::consts::PI;

/// The drive of the spin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum SpinDrive {
    /// The spin follows the rig's [`crate::SpinProfile`] whatever the
    /// torques (today's behaviour: the drive is infinitely stiff).
    #[default]
    Prescribed,
    /// No drive torque (the motor is off: a coast-down).
    Off,
    /// A constant drive torque, N m; -1e4..=1e4.
    Torque {
        /// Torque, N m.
        torque_n_m: f64,
    },
    /// A PI on speed with a torque limit.
    Speed {
        /// Set speed, r/min; -1e6..=1e6.
        speed_rpm: f64,
        /// Proportional gain, N m s/rad; 0..=1e6.
        kp_n_m_s_per_rad: f64,
        /// Integral gain, N m/rad; 0..=1e8.
        ki_n_m_per_rad: f64,
        /// Torque limit, N m; > 0 ..= 1e4.
        torque_limit_n_m: f64,
    },
}

/// The spin's dynamics: drive and drag.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpinDynamics {
    /// The drive.
    pub drive: SpinDrive,
    /// Viscous drag `c_v`, N m s/rad; 0..=100.
    pub viscous_drag_n_m_s_per_rad: f64,
    /// Windage `c_w` (a torque `c_w W |W|`), N m s^2/rad^2; 0..=1.
    pub windage_n_m_s2_per_rad2: f64,
}

/// The rates of the spin's states and the torques behind them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpinRates {
    /// Spin acceleration `W'`, rad/s^2.
    pub accel_rad_s2: f64,
    /// Rate of the speed drive's integral, rad/s (0 for the other drives,
    /// and while the torque is at its limit).
    pub integral_rate_rad_s: f64,
    /// The drive's torque, N m.
    pub drive_torque_n_m: f64,
    /// The drag's torque (viscous and windage, opposing the spin), N m.
    pub drag_torque_n_m: f64,
}

impl SpinDynamics {
    /// Whether the spin is a state (every drive but [`SpinDrive::Prescribed`]).
    pub fn is_free(&self) -> bool {
        self.drive != SpinDrive::Prescribed
    }

    /// The rates at spin speed `w_rad_s`, speed-drive integral
    /// `integral_rad`, with the contacts' torque `contact_torque_n_m` on a
    /// rotor of polar inertia `ip_kg_m2` (> 0).
    pub fn rates(
        &self,
        w_rad_s: f64,
        integral_rad: f64,
        contact_torque_n_m: f64,
        ip_kg_m2: f64,
    ) -> SpinRates {
        let (drive, integral_rate) = match self.drive {
            SpinDrive::Prescribed | SpinDrive::Off => (0.0, 0.0),
            SpinDrive::Torque { torque_n_m } => (torque_n_m, 0.0),
            SpinDrive::Speed {
                speed_rpm,
                kp_n_m_s_per_rad,
                ki_n_m_per_rad,
                torque_limit_n_m,
            } => {
                let err = speed_rpm * PI / 30.0 - w_rad_s;
                let t = kp_n_m_s_per_rad * err + ki_n_m_per_rad * integral_rad;
                let lim = torque_limit_n_m;
                let clamped = t.max(-lim).min(lim);
                // Integrate only while the limit does not hold the torque,
                // or when the error would bring it back inside.
                let windup = (t > lim && err > 0.0) || (t < -lim && err < 0.0);
                (clamped, if windup { 0.0 } else { err })
            }
        };
        let drag = -self.viscous_drag_n_m_s_per_rad * w_rad_s
            - self.windage_n_m_s2_per_rad2 * w_rad_s * w_rad_s.abs();
        SpinRates {
            accel_rad_s2: (drive + drag + contact_torque_n_m) / ip_kg_m2,
            integral_rate_rad_s: integral_rate,
            drive_torque_n_m: drive,
            drag_torque_n_m: drag,
        }
    }
}

/// The refusal of `set_spin_drive` by both plants: the spin is prescribed,
/// or the drive asked for is [`SpinDrive::Prescribed`].
pub(crate) fn drive_change_refused() -> crate::PlantError {
    crate::PlantError::Inconsistent {
        field: "spin_dynamics.drive.kind".into(),
        reason: "the drive can change only between free-spin drives (off, torque, speed) of a plant built with one".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tdb::{Contact, ContactParams};

    /// A contact held closed: the journal pressed on the race of TDB 0 at
    /// a fixed penetration, so the normal force is constant and, with the
    /// slip far above the regularisation speed, the friction torque is
    /// `mu Fn R_r`. The rotor then decelerates linearly, `W(t) = W0 - mu Fn
    /// R_r t / Ip`, and the race spins up as `J w' = mu Fn R_i - c_r w`:
    /// `w(t) = (mu Fn R_i / c_r) (1 - exp(-c_r t / J))`. Both are
    /// integrated here with RK4 through the contact law and the spin model
    /// and compared with the closed forms to 1e-3.
    #[test]
    fn a_held_contact_decelerates_the_spin_linearly_and_spins_up_the_race() {
        let rig = crate::seed_rig();
        let mut c = Contact::new(&rig);
        c.p = ContactParams {
            friction_coefficient: 0.2,
            slip_regularisation_m_s: 1e-4,
            race_inertia_kg_m2: 1e-4,
            race_drag_n_m_s: 1e-3,
            ..c.p
        };
        let ip = 5e-4;
        let dynamics = SpinDynamics {
            drive: SpinDrive::Off,
            ..SpinDynamics::default()
        };
        // 1 um into the race along +x, at rest laterally.
        let pos = [c.clearance_m + 1e-6, 0.0];
        let fnorm = c.p.stiffness_n_per_m * 1e-6;
        let rr = c.p.journal_radius_m;
        let ri = c.race_radius_m;
        let (mu, j, cr) = (
            c.p.friction_coefficient,
            c.p.race_inertia_kg_m2,
            c.p.race_drag_n_m_s,
        );
        let w0 = 3000.0 * PI / 30.0;
        let f = |s: [f64; 2]| {
            let rc = c.radial(0, pos, [0.0, 0.0], s[0], s[1]);
            assert!((rc.normal_n - fnorm).abs() <= 1e-9 * fnorm);
            let r = dynamics.rates(s[0], 0.0, rc.spin_torque_n_m, ip);
            [r.accel_rad_s2, rc.race_accel_rad_s2]
        };
        let h = 1e-5;
        let t_end = 0.1;
        let mut s = [w0, 0.0];
        let n = (t_end / h) as usize;
        for _ in 0..n {
            let k1 = f(s);
            let k2 = f([s[0] + 0.5 * h * k1[0], s[1] + 0.5 * h * k1[1]]);
            let k3 = f([s[0] + 0.5 * h * k2[0], s[1] + 0.5 * h * k2[1]]);
            let k4 = f([s[0] + h * k3[0], s[1] + h * k3[1]]);
            for i in 0..2 {
                s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        let t = n as f64 * h;
        // Still slipping at the end (the closed forms hold while it does).
        assert!(rr * s[0] - ri * s[1] > 100.0 * c.p.slip_regularisation_m_s);
        let w_closed = w0 - mu * fnorm * rr * t / ip;
        let drop = w0 - w_closed;
        assert!(drop > 0.1 * w0, "a visible deceleration: {drop} rad/s");
        assert!(
            ((w0 - s[0]) - drop).abs() <= 1e-3 * drop,
            "deceleration {} against {drop} rad/s",
            w0 - s[0]
        );
        let race_closed = mu * fnorm * ri / cr * (1.0 - (-cr * t / j).exp());
        assert!(
            (s[1] - race_closed).abs() <= 1e-3 * race_closed,
            "race {} against {race_closed} rad/s",
            s[1]
        );
    }

    /// The speed drive holds its set speed against a constant load torque
    /// below its limit (the integral takes the load), and at the limit the
    /// speed falls at `(T_max - T_load) / Ip` with the integral frozen.
    #[test]
    fn the_speed_drive_holds_its_speed_and_saturates_at_its_limit() {
        let ip = 1e-2;
        let set = 6000.0 * PI / 30.0;
        let d = |limit| SpinDynamics {
            drive: SpinDrive::Speed {
                speed_rpm: 6000.0,
                kp_n_m_s_per_rad: 0.5,
                ki_n_m_per_rad: 20.0,
                torque_limit_n_m: limit,
            },
            ..SpinDynamics::default()
        };
        let load = -0.3;
        let run = |dy: SpinDynamics, t_end: f64| {
            let (mut w, mut i) = (set, 0.0);
            let h = 1e-4;
            for _ in 0..(t_end / h) as usize {
                let r = dy.rates(w, i, load, ip);
                w += h * r.accel_rad_s2;
                i += h * r.integral_rate_rad_s;
            }
            (w, i, dy.rates(w, i, load, ip))
        };
        let (w, _, r) = run(d(1.0), 5.0);
        assert!((w - set).abs() < 1e-3 * set, "{w} against {set}");
        assert!((r.drive_torque_n_m + load).abs() < 1e-3, "{r:?}");
        // A limit below the load: the speed falls at a constant rate.
        // (After the first milliseconds, in which the torque rises to it.)
        let (w_half, _, _) = run(d(0.1), 0.5);
        let (w1, i1, r1) = run(d(0.1), 1.0);
        let expected = -(0.3 - 0.1) / ip * 0.5;
        assert!(
            ((w1 - w_half) - expected).abs() < 1e-9 * set,
            "{} against {expected}",
            w1 - w_half
        );
        assert_eq!(r1.integral_rate_rad_s, 0.0, "frozen at the limit");
        assert!(i1.abs() < 1.0, "no wind-up: {i1}");
    }

    #[test]
    fn drag_opposes_the_spin_in_either_direction() {
        let d = SpinDynamics {
            drive: SpinDrive::Off,
            viscous_drag_n_m_s_per_rad: 1e-4,
            windage_n_m_s2_per_rad2: 1e-7,
        };
        for w in [-500.0, 500.0] {
            let r = d.rates(w, 0.0, 0.0, 1.0);
            assert!(r.accel_rad_s2 * w < 0.0);
            assert_eq!(r.drag_torque_n_m, -(1e-4 * w + 1e-7 * w * w.abs()));
        }
        assert!(!SpinDynamics::default().is_free());
        assert!(d.is_free());
    }
}
