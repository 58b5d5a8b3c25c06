//! Motion files (`configs/motion/*.toml`, TOML) into [`amb_motion::Motion`]:
//! errors name the file, the dotted key, the value and the allowed range.
//! Unknown keys are errors. The format is described in amb-motion's
//! README. A replay's CSV (`[replay] csv`) is read here too.

use crate::error::{parse_table, read, ConfigError, ConfigErrorKind};
use amb_motion::math::{norm, scale, V3};
use amb_motion::plan::{plan_sync, AxisTask, AxisTrajectory, Limits, Segment, State};
use amb_motion::profile::Profile;
use amb_motion::replay::CubicSpline;
use amb_motion::{Component, Motion};
use std::f64::consts::PI;
use std::path::Path;
use toml::Value;

/// A table being read: remembers the keys used so unknown ones are errors.
struct Tab<'a> {
    file: &'a str,
    path: String,
    t: &'a toml::Table,
    used: Vec<&'a str>,
}

type R<T> = Result<T, ConfigError>;

/// An error about `key` of `file`: `{key}: {message}`.
fn err(file: &str, key: &str, message: String) -> ConfigError {
    ConfigError::at_key(file, key, message)
}

impl<'a> Tab<'a> {
    fn new(file: &'a str, path: String, t: &'a toml::Table) -> Self {
        Self {
            file,
            path,
            t,
            used: Vec::new(),
        }
    }
    fn key(&self, k: &str) -> String {
        if self.path.is_empty() {
            k.to_string()
        } else {
            format!("{}.{k}", self.path)
        }
    }
    fn err(&self, k: &str, m: String) -> ConfigError {
        err(self.file, &self.key(k), m)
    }
    /// A number out of range: `{what} is outside the allowed range
    /// {allowed}`.
    fn outside(&self, k: &str, what: String, x: f64, allowed: String) -> ConfigError {
        self.err(k, format!("{what} is outside the allowed range {allowed}"))
            .with_kind(ConfigErrorKind::OutOfRange)
            .with_value(x.to_string())
            .with_allowed(allowed)
    }
    /// A wrong type: `value {v} is not {what}`.
    fn not_a(&self, k: &str, v: &Value, what: &str) -> ConfigError {
        self.err(k, format!("value {v} is not {what}"))
            .with_kind(ConfigErrorKind::WrongType)
            .with_value(v.to_string())
    }
    fn has(&self, k: &str) -> bool {
        self.t.contains_key(k)
    }
    fn get(&mut self, k: &'a str) -> Option<&'a Value> {
        let v = self.t.get(k);
        if v.is_some() {
            self.used.push(k);
        }
        v
    }
    fn num(&self, k: &str, v: &Value) -> R<f64> {
        match v {
            Value::Float(x) => Ok(*x),
            Value::Integer(i) => Ok(*i as f64),
            other => Err(self.not_a(k, other, "a number")),
        }
    }
    /// Optional number in `[lo, hi]` (`lo_open`: `lo` itself excluded).
    fn f64_opt(
        &mut self,
        k: &'a str,
        lo: f64,
        lo_open: bool,
        hi: f64,
        unit: &str,
    ) -> R<Option<f64>> {
        let Some(v) = self.get(k) else {
            return Ok(None);
        };
        let x = self.num(k, v)?;
        let ok = x.is_finite() && (if lo_open { x > lo } else { x >= lo }) && x <= hi;
        if !ok {
            let allowed = format!("{}{lo}, {hi}] {unit}", if lo_open { "(" } else { "[" });
            return Err(self.outside(k, format!("value {x}"), x, allowed));
        }
        Ok(Some(x))
    }
    fn f64_req(&mut self, k: &'a str, lo: f64, lo_open: bool, hi: f64, unit: &str) -> R<f64> {
        self.f64_opt(k, lo, lo_open, hi, unit)?.ok_or_else(|| {
            let open = if lo_open { "(" } else { "[" };
            self.missing(k, &format!("a number in {open}{lo}, {hi}] {unit}"))
        })
    }
    /// A required key left out: `missing ({what})`.
    fn missing(&self, k: &str, what: &str) -> ConfigError {
        self.err(k, format!("missing ({what})"))
            .with_kind(ConfigErrorKind::MissingKey)
    }
    /// Required string; `what` says what it may be when it is missing.
    fn str_req(&mut self, k: &'a str, what: &str) -> R<&'a str> {
        self.str_opt(k)?.ok_or_else(|| self.missing(k, what))
    }
    fn str_opt(&mut self, k: &'a str) -> R<Option<&'a str>> {
        match self.get(k) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.as_str())),
            Some(o) => Err(self.not_a(k, o, "a string")),
        }
    }
    fn vec3_opt(&mut self, k: &'a str, bound: f64, unit: &str) -> R<Option<V3>> {
        let Some(v) = self.get(k) else {
            return Ok(None);
        };
        let a = match v {
            Value::Array(a) if a.len() == 3 => a,
            o => return Err(self.not_a(k, o, &format!("an array of 3 numbers ({unit})"))),
        };
        let mut out = [0.0; 3];
        for (i, x) in a.iter().enumerate() {
            let x = self.num(k, x)?;
            if !(x.is_finite() && x.abs() <= bound) {
                let allowed = format!("[-{bound}, {bound}] {unit}");
                return Err(self.outside(k, format!("element {i} = {x}"), x, allowed));
            }
            out[i] = x;
        }
        Ok(Some(out))
    }
    fn table(&mut self, k: &'a str) -> R<Option<Tab<'a>>> {
        match self.get(k) {
            None => Ok(None),
            Some(Value::Table(t)) => Ok(Some(Tab::new(self.file, self.key(k), t))),
            Some(o) => Err(self.not_a(k, o, "a table")),
        }
    }
    fn tables(&mut self, k: &'a str) -> R<Vec<Tab<'a>>> {
        match self.get(k) {
            None => Ok(Vec::new()),
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, v)| match v {
                    Value::Table(t) => Ok(Tab::new(self.file, format!("{}[{i}]", self.key(k)), t)),
                    o => Err(self
                        .err(k, format!("element {i} = {o} is not a table"))
                        .with_kind(ConfigErrorKind::WrongType)),
                })
                .collect(),
            Some(o) => Err(self.not_a(k, o, &format!("an array of tables ([[{k}]])"))),
        }
    }
    /// Every key must have been read.
    fn finish(self, allowed_hint: &str) -> R<()> {
        for k in self.t.keys() {
            if !self.used.contains(&k.as_str()) {
                return Err(self
                    .err(k, format!("unknown key (allowed here: {allowed_hint})"))
                    .with_kind(ConfigErrorKind::UnknownKey));
            }
        }
        Ok(())
    }
}

const TOP_KEYS: &str = "name, description, rest_origin_i_m, platform_centre_i_m, duration_s, and one of [zhang2023], [[component]], [move], [replay]";

/// Parse a motion file's text; `origin` (the file name) is used in
/// errors, and as the directory against which a replay's CSV path is
/// resolved.
pub fn parse_motion(text: &str, origin: &str) -> Result<Motion, ConfigError> {
    let root = parse_table(text, origin)?;
    motion_of(&root, origin).map_err(|e| {
        if e.file == origin {
            e.located_in(text)
        } else {
            e
        }
    })
}

/// Read and parse a motion file.
pub fn load_motion(path: &Path) -> Result<Motion, ConfigError> {
    let text = read(path)?;
    parse_motion(&text, &path.display().to_string())
}

fn motion_of(root: &toml::Table, origin: &str) -> R<Motion> {
    let mut top = Tab::new(origin, String::new(), root);
    let stem = std::path::Path::new(origin)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| origin.to_string());
    let name = top.str_opt("name")?.map(str::to_string).unwrap_or(stem);
    let _ = top.str_opt("description")?;
    let rest = top.vec3_opt("rest_origin_i_m", 1e3, "m")?;
    let hint = top.f64_opt("duration_s", 0.0, false, 1e7, "s")?;
    let pc = top.vec3_opt("platform_centre_i_m", 1e3, "m")?;
    if pc.is_some() && !top.has("component") {
        return Err(top.err(
            "platform_centre_i_m",
            "only with [[component]] (seed cases, moves and replays use their own centre)".into(),
        ));
    }
    let kinds: Vec<&str> = ["zhang2023", "component", "move", "replay"]
        .into_iter()
        .filter(|k| top.has(k))
        .collect();
    if kinds.len() != 1 {
        return Err(err(
            origin,
            kinds.get(1).copied().unwrap_or(""),
            format!(
                "a motion file needs exactly one of [zhang2023], [[component]], [move], [replay]; found {}",
                if kinds.is_empty() { "none".to_string() } else { kinds.join(", ") }
            ),
        ));
    }
    let mut m = match kinds[0] {
        "zhang2023" => {
            if rest.is_some() {
                return Err(top.err(
                    "rest_origin_i_m",
                    "not allowed with [zhang2023]: the rest origin follows from l0b_m / h0b_m"
                        .into(),
                ));
            }
            let t = top.table("zhang2023")?.unwrap();
            zhang(t)?
        }
        "component" => {
            let mut comps = Vec::new();
            let mut hint = 0.0f64;
            for t in top.tables("component")? {
                let (c, h) = component(t)?;
                hint = hint.max(h);
                comps.push(c);
            }
            if comps.is_empty() {
                return Err(top.err("component", "needs at least one [[component]]".into()));
            }
            let centre = pc.unwrap_or_else(|| {
                comps
                    .iter()
                    .find_map(|c| match c {
                        Component::Rotation { centre_i_m, .. } => Some(*centre_i_m),
                        _ => None,
                    })
                    .unwrap_or([0.0; 3])
            });
            Motion {
                name: String::new(),
                rest_origin_i_m: rest.unwrap_or([0.0; 3]),
                platform_centre_i_m: centre,
                components: comps,
                duration_hint_s: hint,
            }
        }
        "move" => {
            let t = top.table("move")?.unwrap();
            moves(t, rest.unwrap_or([0.0; 3]))?
        }
        _ => {
            let t = top.table("replay")?.unwrap();
            replay(t, rest.unwrap_or([0.0; 3]), origin)?
        }
    };
    top.finish(TOP_KEYS)?;
    m.name = name;
    if let Some(h) = hint {
        m.duration_hint_s = h;
    }
    Ok(m)
}

fn axis(t: &mut Tab<'_>, k: &'static str) -> R<V3> {
    match t.get(k) {
        None => Err(t.err(k, "missing (\"x\", \"y\", \"z\" or [ux, uy, uz])".into())),
        Some(Value::String(s)) => match s.as_str() {
            "x" => Ok([1.0, 0.0, 0.0]),
            "y" => Ok([0.0, 1.0, 0.0]),
            "z" => Ok([0.0, 0.0, 1.0]),
            o => Err(t.err(
                k,
                format!("value \"{o}\" is not an axis (\"x\", \"y\", \"z\" or [ux, uy, uz])"),
            )),
        },
        Some(Value::Array(_)) => {
            t.used.pop();
            let v = t.vec3_opt(k, 1e6, "(direction)")?.unwrap();
            let n = norm(v);
            if n < 1e-9 {
                return Err(t.err(
                    k,
                    format!("value {v:?} has zero length; an axis needs a direction"),
                ));
            }
            let u = scale(1.0 / n, v);
            // keep exact coordinate axes exact
            Ok(if u.iter().filter(|x| **x == 0.0).count() == 2 {
                u.map(|x| x.signum() * (x != 0.0) as i32 as f64)
            } else {
                u
            })
        }
        Some(o) => Err(t.err(
            k,
            format!("value {o} is not an axis (\"x\", \"y\", \"z\" or [ux, uy, uz])"),
        )),
    }
}

/// Harmonic angular frequency from `period_s` or `frequency_hz` (one of).
fn omega(t: &mut Tab<'_>) -> R<(f64, f64)> {
    let p = t.f64_opt("period_s", 0.0, true, 1e6, "s")?;
    let f = t.f64_opt("frequency_hz", 0.0, true, 1e5, "Hz")?;
    match (p, f) {
        (Some(p), None) => Ok((2.0 * PI / p, p)),
        (None, Some(f)) => Ok((2.0 * PI * f, 1.0 / f)),
        (Some(_), Some(_)) => Err(t.err(
            "frequency_hz",
            "give period_s or frequency_hz, not both".into(),
        )),
        (None, None) => Err(t
            .err(
                "period_s",
                "missing (period_s in (0, 1e6] s, or frequency_hz)".into(),
            )
            .with_kind(ConfigErrorKind::MissingKey)),
    }
}

const COMPONENT_KEYS: &str = "kind, axis, centre_i_m (rotation), profile, and the profile's keys: harmonic: amplitude_deg|amplitude_m, period_s|frequency_hz, phase_deg, offset_deg|offset_m; half_sine: start_s, duration_s, peak_deg_s2|peak_m_s2; trapezoid: start_s, rise_s, hold_s, fall_s, peak_deg_s2|peak_m_s2";

fn component(mut t: Tab<'_>) -> R<(Component, f64)> {
    let kind = t.str_req("kind", "\"rotation\" or \"translation\"")?;
    let rotation = match kind {
        "rotation" => true,
        "translation" => false,
        o => {
            return Err(t.err(
                "kind",
                format!("value \"{o}\" is not \"rotation\" or \"translation\""),
            ))
        }
    };
    let ax = axis(&mut t, "axis")?;
    let centre = if rotation {
        t.vec3_opt("centre_i_m", 1e3, "m")?.unwrap_or([0.0; 3])
    } else {
        if t.has("centre_i_m") {
            return Err(t.err("centre_i_m", "only a rotation has a centre".into()));
        }
        [0.0; 3]
    };
    let (prof, hint) = profile(&mut t, rotation)?;
    t.finish(COMPONENT_KEYS)?;
    let c = if rotation {
        Component::Rotation {
            axis_i: ax,
            centre_i_m: centre,
            angle: prof,
        }
    } else {
        Component::Translation {
            axis_i: ax,
            displacement: prof,
        }
    };
    Ok((c, hint))
}

/// A profile from the keys of `t`; returns it and a duration hint, s.
fn profile(t: &mut Tab<'_>, rotation: bool) -> R<(Profile, f64)> {
    let kind = t.str_req("profile", "\"harmonic\", \"half_sine\" or \"trapezoid\"")?;
    // unit conversion: degrees for rotations, metres for translations
    let (k, amp_key, off_key, peak_key, amp_hi, peak_hi, unit) = if rotation {
        (
            PI / 180.0,
            "amplitude_deg",
            "offset_deg",
            "peak_deg_s2",
            180.0,
            1e7,
            "deg",
        )
    } else {
        (1.0, "amplitude_m", "offset_m", "peak_m_s2", 100.0, 1e5, "m")
    };
    let wrong = |t: &Tab<'_>, keys: [&str; 3]| -> R<()> {
        for w in keys {
            if t.has(w) {
                return Err(t.err(
                    w,
                    format!(
                        "not a key of a {} (use {unit})",
                        if rotation { "rotation" } else { "translation" }
                    ),
                ));
            }
        }
        Ok(())
    };
    if rotation {
        wrong(t, ["amplitude_m", "offset_m", "peak_m_s2"])?;
    } else {
        wrong(t, ["amplitude_deg", "offset_deg", "peak_deg_s2"])?;
    }
    match kind {
        "harmonic" => {
            let a = t.f64_req(amp_key, 0.0, false, amp_hi, unit)?;
            let (w, period) = omega(t)?;
            let ph = t
                .f64_opt("phase_deg", -360.0, false, 360.0, "deg")?
                .unwrap_or(0.0);
            let off = t
                .f64_opt(off_key, -amp_hi, false, amp_hi, unit)?
                .unwrap_or(0.0);
            Ok((
                Profile::Harmonic {
                    amplitude: if rotation { a.to_radians() } else { a },
                    omega_rad_s: w,
                    phase_rad: ph.to_radians(),
                    offset: if rotation { off.to_radians() } else { off },
                },
                period,
            ))
        }
        "half_sine" => {
            let start = t.f64_opt("start_s", 0.0, false, 1e6, "s")?.unwrap_or(0.0);
            let d = t.f64_req("duration_s", 0.0, true, 1e3, "s")?;
            let peak = t.f64_req(peak_key, -peak_hi, false, peak_hi, &format!("{unit}/s^2"))?;
            Ok((
                Profile::HalfSine {
                    start_s: start,
                    duration_s: d,
                    peak: peak * k,
                },
                start + d,
            ))
        }
        "trapezoid" => {
            let start = t.f64_opt("start_s", 0.0, false, 1e6, "s")?.unwrap_or(0.0);
            let rise = t.f64_req("rise_s", 0.0, true, 1e3, "s")?;
            let hold = t.f64_opt("hold_s", 0.0, false, 1e3, "s")?.unwrap_or(0.0);
            let fall = t.f64_req("fall_s", 0.0, true, 1e3, "s")?;
            let peak = t.f64_req(peak_key, -peak_hi, false, peak_hi, &format!("{unit}/s^2"))? * k;
            let segs = [
                Segment {
                    duration_s: start,
                    jerk: 0.0,
                },
                Segment {
                    duration_s: rise,
                    jerk: peak / rise,
                },
                Segment {
                    duration_s: hold,
                    jerk: 0.0,
                },
                Segment {
                    duration_s: fall,
                    jerk: -peak / fall,
                },
            ];
            Ok((
                Profile::Jerk(AxisTrajectory::new(State::default(), &segs)),
                start + rise + hold + fall,
            ))
        }
        o => Err(t.err(
            "profile",
            format!("value \"{o}\" is not \"harmonic\", \"half_sine\" or \"trapezoid\""),
        )),
    }
}

const ZHANG_KEYS: &str = "case (1, 2, 3); case 1: alpha_b_deg, period_s, l0b_m; cases 2 and 3: gamma_b_deg, period_s, h0b_m; case 3 also translation_amplitude_m, translation_frequency_hz";

/// The seed's platform cases (seed 000 section 3.2). I's origin is the
/// platform centre O0 at rest; B's origin sits at `-l0b` along z (case 1) or
/// `+h0b` along x (cases 2, 3) from O0, so eqs. 8, 10, 11 hold literally.
fn zhang(mut t: Tab<'_>) -> R<Motion> {
    let case = match t.get("case") {
        Some(Value::Integer(c)) if (1..=3).contains(c) => *c,
        Some(o) => return Err(t.err("case", format!("value {o} is not 1, 2 or 3"))),
        None => {
            return Err(t
                .err("case", "missing (1, 2 or 3)".into())
                .with_kind(ConfigErrorKind::MissingKey))
        }
    };
    let m = if case == 1 {
        let a = t.f64_req("alpha_b_deg", 0.0, false, 90.0, "deg")?;
        let p = t.f64_req("period_s", 0.0, true, 1e6, "s")?;
        let l = t.f64_req("l0b_m", 0.0, false, 10.0, "m")?;
        Motion {
            name: String::new(),
            rest_origin_i_m: [0.0, 0.0, -l],
            platform_centre_i_m: [0.0; 3],
            components: vec![zhang_rot([1.0, 0.0, 0.0], a, p)],
            duration_hint_s: p,
        }
    } else {
        let g = t.f64_req("gamma_b_deg", 0.0, false, 90.0, "deg")?;
        let p = t.f64_req("period_s", 0.0, true, 1e6, "s")?;
        let h = t.f64_req("h0b_m", 0.0, false, 10.0, "m")?;
        let mut comps = Vec::new();
        let mut hint = p;
        if case == 3 {
            let a = t.f64_req("translation_amplitude_m", 0.0, false, 10.0, "m")?;
            let f = t.f64_req("translation_frequency_hz", 0.0, true, 1e3, "Hz")?;
            comps.push(Component::Translation {
                axis_i: [1.0, 0.0, 0.0],
                displacement: Profile::Harmonic {
                    amplitude: a,
                    omega_rad_s: 2.0 * PI * f,
                    phase_rad: 0.0,
                    offset: 0.0,
                },
            });
            hint = hint.max(1.0 / f);
        }
        comps.push(zhang_rot([0.0, 0.0, 1.0], g, p));
        Motion {
            name: String::new(),
            rest_origin_i_m: [h, 0.0, 0.0],
            platform_centre_i_m: [0.0; 3],
            components: comps,
            duration_hint_s: hint,
        }
    };
    t.finish(ZHANG_KEYS)?;
    Ok(m)
}

fn zhang_rot(axis_i: V3, amp_deg: f64, period_s: f64) -> Component {
    Component::Rotation {
        axis_i,
        centre_i_m: [0.0; 3],
        angle: Profile::Harmonic {
            amplitude: amp_deg.to_radians(),
            omega_rad_s: 2.0 * PI / period_s,
            phase_rad: 0.0,
            offset: 0.0,
        },
    }
}

/// Translations along x, y, z of I, then rotations about x, y, z of I
/// through `centre` (`R = Rx Ry Rz`), each driven by one profile.
fn six_axis(rest: V3, centre: V3, prof: [Profile; 6], hint: f64) -> Motion {
    let e = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut comps = Vec::new();
    let mut it = prof.into_iter();
    for ax in e {
        comps.push(Component::Translation {
            axis_i: ax,
            displacement: it.next().unwrap(),
        });
    }
    for ax in e {
        comps.push(Component::Rotation {
            axis_i: ax,
            centre_i_m: centre,
            angle: it.next().unwrap(),
        });
    }
    Motion {
        name: String::new(),
        rest_origin_i_m: rest,
        platform_centre_i_m: centre,
        components: comps,
        duration_hint_s: hint,
    }
}

const MOVE_KEYS: &str = "centre_i_m, start_s, dwell_s, v_max_m_s, a_max_m_s2, j_max_m_s3, v_max_deg_s, a_max_deg_s2, j_max_deg_s3, [[move.pose]] (position_m, angles_deg)";

/// Jerk-limited point-to-point moves through a list of poses: each leg is a
/// 6-axis synchronised rest-to-rest time-optimal plan.
fn moves(mut t: Tab<'_>, rest: V3) -> R<Motion> {
    let centre = t.vec3_opt("centre_i_m", 1e3, "m")?.unwrap_or([0.0; 3]);
    let start = t.f64_opt("start_s", 0.0, false, 1e6, "s")?.unwrap_or(0.0);
    let dwell = t.f64_opt("dwell_s", 0.0, false, 1e6, "s")?.unwrap_or(0.0);
    let lt = Limits {
        v_max: t.f64_req("v_max_m_s", 0.0, true, 100.0, "m/s")?,
        a_max: t.f64_req("a_max_m_s2", 0.0, true, 1e4, "m/s^2")?,
        j_max: t.f64_req("j_max_m_s3", 0.0, true, 1e7, "m/s^3")?,
    };
    let lr = Limits {
        v_max: t
            .f64_req("v_max_deg_s", 0.0, true, 1e4, "deg/s")?
            .to_radians(),
        a_max: t
            .f64_req("a_max_deg_s2", 0.0, true, 1e6, "deg/s^2")?
            .to_radians(),
        j_max: t
            .f64_req("j_max_deg_s3", 0.0, true, 1e9, "deg/s^3")?
            .to_radians(),
    };
    let mut poses = Vec::new();
    for mut p in t.tables("pose")? {
        let pos = p.vec3_opt("position_m", 10.0, "m")?.unwrap_or([0.0; 3]);
        let ang = p.vec3_opt("angles_deg", 90.0, "deg")?.unwrap_or([0.0; 3]);
        p.finish("position_m, angles_deg")?;
        poses.push([
            pos[0],
            pos[1],
            pos[2],
            ang[0].to_radians(),
            ang[1].to_radians(),
            ang[2].to_radians(),
        ]);
    }
    if poses.len() < 2 {
        return Err(t.err(
            "pose",
            format!(
                "{} pose(s) given; a move needs at least 2 [[move.pose]]",
                poses.len()
            ),
        ));
    }
    let mut segs: [Vec<Segment>; 6] = Default::default();
    for s in segs.iter_mut() {
        s.push(Segment {
            duration_s: start,
            jerk: 0.0,
        });
    }
    let mut end = start;
    for (leg, w) in poses.windows(2).enumerate() {
        let tasks: Vec<AxisTask> = (0..6)
            .map(|i| AxisTask {
                start: State {
                    p: w[0][i],
                    v: 0.0,
                    a: 0.0,
                },
                target: State {
                    p: w[1][i],
                    v: 0.0,
                    a: 0.0,
                },
                limits: if i < 3 { lt } else { lr },
            })
            .collect();
        let sp = plan_sync(&tasks).map_err(|e| {
            t.err(
                &format!("pose[{}]", leg + 1),
                format!("cannot plan the move: {e}"),
            )
        })?;
        for (s, p) in segs.iter_mut().zip(&sp.plans) {
            let used: f64 = p.segments().iter().map(|g| g.duration_s).sum();
            s.extend_from_slice(p.segments());
            // pad to the common duration (rounding) and dwell
            s.push(Segment {
                duration_s: (sp.duration_s - used).max(0.0) + dwell,
                jerk: 0.0,
            });
        }
        end += sp.duration_s + dwell;
    }
    t.finish(MOVE_KEYS)?;
    let prof: [Profile; 6] = std::array::from_fn(|i| {
        Profile::Jerk(AxisTrajectory::new(
            State {
                p: poses[0][i],
                v: 0.0,
                a: 0.0,
            },
            &segs[i],
        ))
    });
    Ok(six_axis(rest, centre, prof, end))
}

const CSV_HEADER: [&str; 7] = ["t_s", "x_m", "y_m", "z_m", "rx_deg", "ry_deg", "rz_deg"];

/// Replay of a recorded pose log.
fn replay(mut t: Tab<'_>, rest: V3, origin: &str) -> R<Motion> {
    let centre = t.vec3_opt("centre_i_m", 1e3, "m")?.unwrap_or([0.0; 3]);
    let csv = t.str_req("csv", "path of the CSV, relative to the motion file")?;
    let key = t.key("csv");
    t.finish("csv, centre_i_m")?;
    let base = std::path::Path::new(origin)
        .parent()
        .unwrap_or(std::path::Path::new(""));
    let path = base.join(csv);
    let text = crate::error::read_text(&path).map_err(|e| {
        err(
            origin,
            &key,
            format!("value \"{csv}\": cannot read {}: {e}", path.display()),
        )
        .with_kind(ConfigErrorKind::Unreadable)
    })?;
    let cf = path.display().to_string();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let (_, head) = lines
        .next()
        .ok_or_else(|| err(&cf, "header", "empty CSV".into()))?;
    let cols: Vec<&str> = head.split(',').map(str::trim).collect();
    if cols != CSV_HEADER {
        return Err(err(
            &cf,
            "header",
            format!(
                "header is \"{head}\"; expected \"{}\"",
                CSV_HEADER.join(",")
            ),
        ));
    }
    let mut data: [Vec<f64>; 7] = Default::default();
    for (n, l) in lines {
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != 7 {
            return Err(err(
                &cf,
                &format!("line {}", n + 1),
                format!("{} fields; expected 7", f.len()),
            ));
        }
        for (i, x) in f.iter().enumerate() {
            let v: f64 = x
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    err(
                        &cf,
                        &format!("line {}.{}", n + 1, CSV_HEADER[i]),
                        format!("value \"{x}\" is not a finite number"),
                    )
                })?;
            // Poses of a real base: positions within +-1 km, angles within
            // +-360 deg (a log is unwrapped by the tool that wrote it).
            let (lim, unit) = match i {
                0 => (1e7, "s"),
                1..=3 => (1e3, "m"),
                _ => (360.0, "deg"),
            };
            if v.abs() > lim {
                return Err(err(
                    &cf,
                    &format!("line {}.{}", n + 1, CSV_HEADER[i]),
                    format!("value {x} is out of range (allowed -{lim} ..= {lim} {unit})"),
                ));
            }
            data[i].push(if i >= 4 { v.to_radians() } else { v });
        }
        let k = data[0].len();
        if k >= 2
            && data[0][k - 1].partial_cmp(&data[0][k - 2]) != Some(std::cmp::Ordering::Greater)
        {
            return Err(err(
                &cf,
                &format!("line {}.t_s", n + 1),
                format!("time {} does not increase", data[0][k - 1]),
            ));
        }
    }
    if data[0].len() < 2 {
        return Err(err(&cf, "rows", "a replay needs at least 2 samples".into()));
    }
    let prof: [Profile; 6] = std::array::from_fn(|i| {
        Profile::Spline(CubicSpline::clamped(&data[0], &data[i + 1]).expect("checked samples"))
    });
    let hint = *data[0].last().unwrap();
    Ok(six_axis(rest, centre, prof, hint))
}
