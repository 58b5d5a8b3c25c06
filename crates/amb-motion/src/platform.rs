//! The seed's 6-UPS Stewart platform (seed 000 section 3.1, Figure 3):
//! inverse kinematics (leg lengths), forward kinematics (Newton), limits
//! (leg stroke, leg speed and acceleration, joint angles, rotation period),
//! and the feasibility check of a motion (`amb motion check`).
//!
//! # Model
//! Robot frame = I with x up. The lower (base) joints `B_i` lie in the plane
//! `x = 0`, the upper (platform) joints `P_i` in the platform plane, both on
//! circles, in pairs at `120 k +- half_angle` deg (hexagons whose long sides
//! meet at 120 deg); the upper hexagon is turned by 60 deg. Leg `i` joins
//! `B_i` to `P_i` (legs 1..6). At home the platform centre O0 is
//! `home_height_m` above the base centre.
//!
//! # Offsets between the motion and the platform
//! A motion describes the stator frame B. The platform centre O0 is the
//! point `platform_centre_i_m` of the motion (where O0 is at rest, in I),
//! rigidly attached to B: `p_O0(t) = p(t) + R(t) (c - p_rest)`, and the
//! platform turns with `R(t)`. So a seed case (I origin at O0, B offset by
//! `l0b` or `h0b`) drives the platform by a pure rotation about its centre.

use crate::math::{add, cross, dot, mul_v, norm, rot, scale, sub, M3, V3};
use crate::{Component, Motion, Profile};
use serde::Deserialize;

/// Platform description (`configs/platform/*.toml`, read by
/// `amb_config::platform`). Lengths m, angles deg.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlatformConfig {
    /// Name, for reports.
    pub name: String,
    /// Radius of the base joint circle, m, > 0.
    pub base_radius_m: f64,
    /// Half the angle between the two base joints of a pair, deg, [0, 60).
    pub base_half_angle_deg: f64,
    /// Radius of the platform joint circle, m, > 0.
    pub platform_radius_m: f64,
    /// Half the angle between the two platform joints of a pair, deg, [0, 60).
    pub platform_half_angle_deg: f64,
    /// Height of the platform centre above the base plane at home, m, > 0.
    pub home_height_m: f64,
    /// Shortest leg (joint centre to joint centre), m, > 0.
    pub leg_min_m: f64,
    /// Longest leg, m, > leg_min_m.
    pub leg_max_m: f64,
    /// Leg speed limit, m/s, > 0.
    pub leg_speed_max_m_s: f64,
    /// Largest angle between a leg and the base normal (universal joint), deg.
    pub base_joint_max_deg: f64,
    /// Largest angle between a leg and the platform normal (spherical joint), deg.
    pub platform_joint_max_deg: f64,
    /// Shortest period of a harmonic rotation the drives follow, s (seed: 1 s).
    pub min_rotation_period_s: f64,
    /// Sample step of the check, s, > 0.
    pub check_step_s: f64,
}

/// A platform description [`Platform::new`] refuses.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlatformError {
    /// A value outside its range (both ends excluded):
    /// `{key}: value {value} is outside the allowed range ({min}, {max})`.
    #[error("{key}: value {value} is outside the allowed range ({min}, {max})")]
    OutOfRange {
        /// The [`PlatformConfig`] field (the file's key).
        key: &'static str,
        /// The refused value.
        value: f64,
        /// Lower bound, excluded.
        min: f64,
        /// Upper bound, excluded.
        max: f64,
    },
    /// The home pose needs legs outside `leg_min_m ..= leg_max_m`.
    #[error("the home pose violates the leg stroke: legs {legs_m:?} m")]
    HomeOutsideStroke {
        /// The six leg lengths at home, m.
        legs_m: [f64; 6],
    },
}

impl PlatformError {
    /// The [`PlatformConfig`] field the error is about (`leg_min_m` for
    /// the home pose: the stroke does not reach it).
    pub fn key(&self) -> &'static str {
        match self {
            PlatformError::OutOfRange { key, .. } => key,
            PlatformError::HomeOutsideStroke { .. } => "leg_min_m",
        }
    }
}

/// The platform, ready for kinematics.
#[derive(Clone, Debug, PartialEq)]
pub struct Platform {
    /// Its description.
    pub cfg: PlatformConfig,
    /// Base joints in I, m.
    pub base_joints_m: [V3; 6],
    /// Platform joints in the platform frame (origin O0), m.
    pub platform_joints_m: [V3; 6],
}

/// A platform pose relative to the base frame: rotation and position of O0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformPose {
    /// Rotation of the platform (platform to base frame).
    pub rotation: M3,
    /// Position of O0 in the base frame, m.
    pub centre_m: V3,
}

fn circle(r: f64, deg: f64) -> V3 {
    let a = deg.to_radians();
    [0.0, r * a.cos(), r * a.sin()]
}

impl Platform {
    /// The platform a description gives, its values checked: each within
    /// its range (documented on [`PlatformConfig`]'s fields), the home pose
    /// within the leg stroke. (Platform files are read by amb-config:
    /// `amb_config::platform::load_platform`.)
    pub fn new(cfg: PlatformConfig) -> Result<Self, PlatformError> {
        let chk = |key: &'static str, value: f64, min: f64, max: f64| {
            if value.is_finite() && value > min && value < max {
                Ok(())
            } else {
                Err(PlatformError::OutOfRange {
                    key,
                    value,
                    min,
                    max,
                })
            }
        };
        chk("base_radius_m", cfg.base_radius_m, 0.0, 100.0)?;
        chk("platform_radius_m", cfg.platform_radius_m, 0.0, 100.0)?;
        chk(
            "base_half_angle_deg",
            cfg.base_half_angle_deg,
            -1e-300,
            60.0,
        )?;
        chk(
            "platform_half_angle_deg",
            cfg.platform_half_angle_deg,
            -1e-300,
            60.0,
        )?;
        chk("home_height_m", cfg.home_height_m, 0.0, 100.0)?;
        chk("leg_min_m", cfg.leg_min_m, 0.0, 100.0)?;
        chk("leg_max_m", cfg.leg_max_m, cfg.leg_min_m, 100.0)?;
        chk("leg_speed_max_m_s", cfg.leg_speed_max_m_s, 0.0, 1e3)?;
        chk("base_joint_max_deg", cfg.base_joint_max_deg, 0.0, 180.0)?;
        chk(
            "platform_joint_max_deg",
            cfg.platform_joint_max_deg,
            0.0,
            180.0,
        )?;
        chk(
            "min_rotation_period_s",
            cfg.min_rotation_period_s,
            -1e-300,
            1e6,
        )?;
        chk("check_step_s", cfg.check_step_s, 0.0, 10.0)?;
        let mut b = [[0.0; 3]; 6];
        let mut p = [[0.0; 3]; 6];
        for k in 0..3 {
            let c = 120.0 * k as f64;
            b[2 * k] = circle(cfg.base_radius_m, c - cfg.base_half_angle_deg);
            b[2 * k + 1] = circle(cfg.base_radius_m, c + cfg.base_half_angle_deg);
            // the platform pair facing base pairs k and k+1 (turned by 60 deg)
            p[2 * k] = circle(
                cfg.platform_radius_m,
                c - 60.0 + cfg.platform_half_angle_deg,
            );
            p[2 * k + 1] = circle(
                cfg.platform_radius_m,
                c + 60.0 - cfg.platform_half_angle_deg,
            );
        }
        let home = Self {
            cfg,
            base_joints_m: b,
            platform_joints_m: p,
        };
        let l = home.leg_lengths(&home.home());
        if l.iter()
            .any(|&x| x < home.cfg.leg_min_m || x > home.cfg.leg_max_m)
        {
            return Err(PlatformError::HomeOutsideStroke { legs_m: l });
        }
        Ok(home)
    }

    /// Home pose: level, O0 at `home_height_m` above the base centre.
    pub fn home(&self) -> PlatformPose {
        PlatformPose {
            rotation: crate::math::IDENTITY,
            centre_m: [self.cfg.home_height_m, 0.0, 0.0],
        }
    }

    /// Platform joint `i` in the base frame, m.
    pub fn upper_joint(&self, pose: &PlatformPose, i: usize) -> V3 {
        add(
            pose.centre_m,
            mul_v(&pose.rotation, self.platform_joints_m[i]),
        )
    }

    /// Inverse kinematics: the six leg lengths, m.
    pub fn leg_lengths(&self, pose: &PlatformPose) -> [f64; 6] {
        std::array::from_fn(|i| norm(sub(self.upper_joint(pose, i), self.base_joints_m[i])))
    }

    /// Forward kinematics: the pose with these leg lengths, by Newton's
    /// method from `guess` (analytic Jacobian: `dl_i = u_i . dp + ((R P_i) x
    /// u_i) . dphi`). Converges to 1e-13 m or returns `None` after 50 steps.
    pub fn pose_from_legs(&self, legs: &[f64; 6], guess: &PlatformPose) -> Option<PlatformPose> {
        let mut x = *guess;
        for _ in 0..50 {
            let mut jac = [[0.0; 6]; 6];
            let mut r = [0.0; 6];
            let mut worst = 0.0f64;
            for i in 0..6 {
                let rp = mul_v(&x.rotation, self.platform_joints_m[i]);
                let d = sub(add(x.centre_m, rp), self.base_joints_m[i]);
                let l = norm(d);
                let u = scale(1.0 / l, d);
                let c = cross(rp, u);
                jac[i] = [u[0], u[1], u[2], c[0], c[1], c[2]];
                r[i] = legs[i] - l;
                worst = worst.max(r[i].abs());
            }
            if worst < 1e-13 {
                return Some(x);
            }
            let dx = solve6(jac, r)?;
            x.centre_m = add(x.centre_m, [dx[0], dx[1], dx[2]]);
            let phi = [dx[3], dx[4], dx[5]];
            let a = norm(phi);
            if a > 0.0 {
                let q = crate::math::mul_m(&rot(scale(1.0 / a, phi), a), &x.rotation);
                x.rotation = q;
            }
        }
        None
    }
}

/// Solve a 6x6 system by Gaussian elimination with partial pivoting.
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for c in 0..6 {
        let p = (c..6).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-14 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..6 {
            let f = a[r][c] / a[c][c];
            let pivot = a[c];
            for (x, y) in a[r][c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * y;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 6];
    for c in (0..6).rev() {
        let s: f64 = (c + 1..6).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    Some(x)
}

/// First limit violation found by [`check`].
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Time, s.
    pub t_s: f64,
    /// Leg 1..6 (0: not a leg quantity).
    pub leg: usize,
    /// What: "leg_length_min", "leg_length_max", "leg_speed", "base_joint_angle",
    /// "platform_joint_angle", "rotation_period".
    pub quantity: &'static str,
    /// Value (m, m/s, deg, s).
    pub value: f64,
    /// The limit it crosses (same unit).
    pub limit: f64,
}

/// Extremes reached by a feasible motion.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Extremes {
    /// Shortest and longest leg, m.
    pub leg_m: (f64, f64),
    /// Fastest leg, m/s.
    pub leg_speed_m_s: f64,
    /// Largest base and platform joint angles, deg.
    pub joint_deg: (f64, f64),
}

/// Platform pose and its spatial velocity (`dp_O0`, `w`) for a motion at `t`.
pub fn platform_pose(motion: &Motion, plat: &Platform, t_s: f64) -> (PlatformPose, V3, V3) {
    let s = motion.state(t_s);
    let r = s.rotation_b_to_i;
    let off = sub(motion.platform_centre_i_m, motion.rest_origin_i_m);
    let roff = mul_v(&r, off);
    let c = add(s.origin_i_m, roff);
    let w = mul_v(&r, s.omega_b_rad_s);
    let v = add(motion.velocity_i_m_s(t_s), cross(w, roff));
    let pose = PlatformPose {
        rotation: r,
        centre_m: add(plat.home().centre_m, sub(c, motion.platform_centre_i_m)),
    };
    (pose, v, w)
}

/// Check a motion over `[0, duration_s]` in steps of `check_step_s`: the
/// first violation, or the extremes reached.
pub fn check(motion: &Motion, plat: &Platform, duration_s: f64) -> Result<Extremes, Violation> {
    let cfg = &plat.cfg;
    for c in &motion.components {
        if let Component::Rotation {
            angle:
                Profile::Harmonic {
                    omega_rad_s,
                    amplitude,
                    ..
                },
            ..
        } = c
        {
            let period = 2.0 * std::f64::consts::PI / omega_rad_s;
            if *amplitude > 0.0 && period < cfg.min_rotation_period_s {
                return Err(Violation {
                    t_s: 0.0,
                    leg: 0,
                    quantity: "rotation_period",
                    value: period,
                    limit: cfg.min_rotation_period_s,
                });
            }
        }
    }
    let n = (duration_s / cfg.check_step_s).ceil().max(1.0) as usize;
    let mut ex = Extremes {
        leg_m: (f64::INFINITY, 0.0),
        ..Default::default()
    };
    for k in 0..=n {
        let t = (k as f64 * cfg.check_step_s).min(duration_s);
        let (pose, v, w) = platform_pose(motion, plat, t);
        let normal = mul_v(&pose.rotation, [1.0, 0.0, 0.0]);
        for i in 0..6 {
            let rp = mul_v(&pose.rotation, plat.platform_joints_m[i]);
            let d = sub(add(pose.centre_m, rp), plat.base_joints_m[i]);
            let l = norm(d);
            let u = scale(1.0 / l, d);
            let speed = dot(u, add(v, cross(w, rp)));
            let ab = dot(u, [1.0, 0.0, 0.0]).clamp(-1.0, 1.0).acos().to_degrees();
            let ap = dot(u, normal).clamp(-1.0, 1.0).acos().to_degrees();
            let fail = |q, value, limit| Violation {
                t_s: t,
                leg: i + 1,
                quantity: q,
                value,
                limit,
            };
            if l < cfg.leg_min_m {
                return Err(fail("leg_length_min", l, cfg.leg_min_m));
            }
            if l > cfg.leg_max_m {
                return Err(fail("leg_length_max", l, cfg.leg_max_m));
            }
            if speed.abs() > cfg.leg_speed_max_m_s {
                return Err(fail("leg_speed", speed.abs(), cfg.leg_speed_max_m_s));
            }
            if ab > cfg.base_joint_max_deg {
                return Err(fail("base_joint_angle", ab, cfg.base_joint_max_deg));
            }
            if ap > cfg.platform_joint_max_deg {
                return Err(fail("platform_joint_angle", ap, cfg.platform_joint_max_deg));
            }
            ex.leg_m = (ex.leg_m.0.min(l), ex.leg_m.1.max(l));
            ex.leg_speed_m_s = ex.leg_speed_m_s.max(speed.abs());
            ex.joint_deg = (ex.joint_deg.0.max(ab), ex.joint_deg.1.max(ap));
        }
    }
    Ok(ex)
}

/// What `amb motion check` reports: the motion checked on the platform
/// over [`check_duration`], feasible (the extremes reached) or not (the
/// first violation).
#[derive(Clone, Debug, PartialEq)]
pub struct CheckReport {
    /// The motion's name.
    pub motion: String,
    /// The platform's name.
    pub platform: String,
    /// The span checked, s.
    pub checked_s: f64,
    /// The extremes of a feasible motion, or the first violation.
    pub outcome: Result<Extremes, Violation>,
}

impl CheckReport {
    /// Whether the motion stays within the platform's limits.
    pub fn feasible(&self) -> bool {
        self.outcome.is_ok()
    }

    /// The report as one line of JSON (`amb motion check`'s output).
    pub fn to_json(&self) -> String {
        use serde_json::json;
        let (m, p, dur) = (&self.motion, &self.platform, self.checked_s);
        match &self.outcome {
            Ok(ex) => json!({
                "motion": m, "platform": p, "checked_s": dur, "feasible": true,
                "leg_min_m": ex.leg_m.0, "leg_max_m": ex.leg_m.1, "leg_speed_max_m_s": ex.leg_speed_m_s,
                "base_joint_max_deg": ex.joint_deg.0, "platform_joint_max_deg": ex.joint_deg.1,
            }),
            Err(v) => json!({
                "motion": m, "platform": p, "checked_s": dur, "feasible": false,
                "violation": {"t_s": v.t_s, "leg": v.leg, "quantity": v.quantity, "value": v.value, "limit": v.limit},
            }),
        }
        .to_string()
    }
}

/// `amb motion check MOTION --platform P`: the motion checked on the
/// platform over its duration hint (at least 1 s; two periods for
/// harmonic motions).
pub fn check_report(motion: &Motion, plat: &Platform) -> CheckReport {
    let dur = check_duration(motion);
    CheckReport {
        motion: motion.name.clone(),
        platform: plat.cfg.name.clone(),
        checked_s: dur,
        outcome: check(motion, plat, dur),
    }
}

/// The span a check covers, s: the duration hint (two periods for
/// harmonic motions), at least 1 s.
pub fn check_duration(m: &Motion) -> f64 {
    let harmonic = m.components.iter().any(|c| {
        matches!(
            c,
            Component::Rotation {
                angle: Profile::Harmonic { .. },
                ..
            } | Component::Translation {
                displacement: Profile::Harmonic { .. },
                ..
            }
        )
    });
    (if harmonic { 2.0 } else { 1.0 } * m.duration_hint_s).max(1.0)
}
