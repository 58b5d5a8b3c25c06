//! The nonlinear analysis of `amb-dynamics` over the built-in systems and a
//! rig's closed loop: a [`System`] built from a typed [`SystemSpec`], its
//! largest Lyapunov exponent ([`lyapunov`]), a parameter sweep into a
//! [`SweepFile`] ([`sweep`]), and the bifurcation diagram of a sweep file
//! ([`plot_bifurcation`]). `amb lyapunov`, `amb sweep` and `amb sweep merge`
//! are thin shells over this module.
//!
//! Errors are [`NonlinearError`]s: [`ErrorKind::Input`] for a bad parameter
//! or input file (the message names the command-line flag or the file and
//! the value), [`ErrorKind::Failed`] when the computation or writing failed.
//!
//! # Adding a system
//! A variant in [`SystemKind`] and [`System`], its fields in [`SystemSpec`]
//! (and in the flag table of [`System::build`]), and one arm in each `match`
//! of `System` (`build`, `validate`, `set_param`, `coords`, `params`,
//! `with_flow!`). Nothing else changes: sweeps, shards, merge and plots work
//! on any `Flow`.
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::{json, Value};

use amb_dynamics::{
    analyse_point, largest_lyapunov, run_sweep, ClassifyOptions, ForcedOscillator, Lorenz,
    LyapunovOptions, LyapunovResult, MotionKind, PointOptions, Shard, SweepError, SweepFile,
    SweepSpec,
};

use crate::rigflow::{RigFlow, RigFlowError, RigSpec, RIG_COORDS};

/// What kind of [`NonlinearError`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// Bad parameters or inputs (`amb` exits with 2).
    Input,
    /// The computation or writing failed (`amb` exits with 1).
    Failed,
}

/// A failure of the nonlinear analysis; its `Display` is the whole message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NonlinearError {
    /// Bad parameters or inputs: the message names the flag or file and the
    /// value.
    #[error("{0}")]
    Input(String),
    /// The computation or writing failed.
    #[error("{0}")]
    Failed(String),
}

impl NonlinearError {
    /// Input or failure.
    pub fn kind(&self) -> ErrorKind {
        match self {
            NonlinearError::Input(_) => ErrorKind::Input,
            NonlinearError::Failed(_) => ErrorKind::Failed,
        }
    }
}

impl From<SweepError> for NonlinearError {
    fn from(e: SweepError) -> Self {
        if e.is_input_error() {
            NonlinearError::Input(e.to_string())
        } else {
            NonlinearError::Failed(e.to_string())
        }
    }
}

impl From<RigFlowError> for NonlinearError {
    fn from(e: RigFlowError) -> Self {
        NonlinearError::Input(e.to_string())
    }
}

fn input(s: impl Into<String>) -> NonlinearError {
    NonlinearError::Input(s.into())
}

/// Which dynamical system.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SystemKind {
    /// Lorenz: x' = sigma (y - x), y' = x (rho - z) - y, z' = x y - beta z.
    #[default]
    Lorenz,
    /// Damped forced oscillator: x'' + 2 zeta wn x' + wn^2 x + cubic x^3 =
    /// accel cos(omega t); one interval per forcing period.
    Oscillator,
    /// A rig's closed loop (finite-element plant and controller), sampled
    /// once per revolution ([`crate::rigflow`]).
    Rig,
}

impl SystemKind {
    /// The name in reports.
    pub fn as_str(&self) -> &'static str {
        match self {
            SystemKind::Lorenz => "lorenz",
            SystemKind::Oscillator => "oscillator",
            SystemKind::Rig => "rig",
        }
    }
}

/// The system and its parameters. Parameters left out (`None`) take the
/// system's defaults; one that the chosen system does not have is an error.
/// Errors name each field by its `amb` flag (given after the field).
#[derive(Clone, Debug, Default)]
pub struct SystemSpec {
    /// The system (`--system`).
    pub kind: SystemKind,
    /// Lorenz sigma (default 10; `--sigma`).
    pub sigma: Option<f64>,
    /// Lorenz rho (default 28; `--rho`).
    pub rho: Option<f64>,
    /// Lorenz beta (default 8/3; `--beta`).
    pub beta: Option<f64>,
    /// Lorenz RK4 step, dimensionless time (default 0.01; 0 < dt <= 0.1;
    /// `--dt`).
    pub dt: Option<f64>,
    /// RK4 steps per interval (Lorenz, default 10) or per forcing period
    /// (oscillator, default 256); 1 ..= 1000000 (`--interval-steps`).
    pub interval_steps: Option<usize>,
    /// Oscillator damping ratio zeta (default 0.05; >= 0; `--zeta`).
    pub zeta: Option<f64>,
    /// Oscillator natural frequency, rad/s (default 1; > 0; `--omega-n`).
    pub omega_n_rad_s: Option<f64>,
    /// Oscillator forcing amplitude per unit mass, m/s^2 (default 1;
    /// `--accel`).
    pub accel_m_s2: Option<f64>,
    /// Oscillator forcing frequency, rad/s (default 1.3; > 0; `--omega`).
    pub omega_rad_s: Option<f64>,
    /// Oscillator cubic (Duffing) stiffness per unit mass, 1/(m^2 s^2)
    /// (default 0: linear; `--cubic`).
    pub cubic: Option<f64>,
    /// Rig file (TOML; a finite-element rotor), as given (`--rig`).
    pub rig: Option<PathBuf>,
    /// Controller file (TOML), as given (`--ctrl`).
    pub ctrl: Option<PathBuf>,
    /// Spin speed, r/min (60 ..= 1e6); default the rig file's constant or
    /// final speed (`--speed-rpm`).
    pub speed_rpm: Option<f64>,
    /// Nominal exchange rate the steps per revolution are rounded from, Hz
    /// (10 ..= 1e6); default the rig file's (`--rate`).
    pub rate_hz: Option<f64>,
}

/// A rig system: what it is built from and the built closed loop.
#[derive(Clone, Debug)]
pub struct RigSystem {
    /// The rig, controller and speed.
    pub spec: RigSpec,
    /// The closed loop built from `spec`.
    pub flow: RigFlow,
}

/// A built system.
#[derive(Clone, Debug)]
pub enum System {
    /// [`Lorenz`].
    Lorenz(Lorenz),
    /// [`ForcedOscillator`].
    Oscillator(ForcedOscillator),
    /// A rig's closed loop.
    Rig(Box<RigSystem>),
}

/// Runs `$body` with `$f` bound to the system's flow (a generic `Flow`).
macro_rules! with_flow {
    ($sys:expr, $f:ident => $body:expr) => {
        match $sys {
            System::Lorenz($f) => $body,
            System::Oscillator($f) => $body,
            System::Rig(r) => {
                let $f = &r.flow;
                $body
            }
        }
    };
}

fn finite(flag: &str, v: f64) -> Result<f64, NonlinearError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(input(format!("--{flag} {v} is not a finite number")))
    }
}

impl System {
    /// Builds the system `a` describes; an error names the flag. File
    /// names are looked up through `resolve` (the configuration search
    /// path); messages name them as given.
    pub fn build(
        a: &SystemSpec,
        resolve: impl Fn(&Path) -> PathBuf,
    ) -> Result<System, NonlinearError> {
        // Every system flag and the systems it applies to: one given for
        // another system is an error naming it.
        {
            use SystemKind::{Lorenz as L, Oscillator as O, Rig as R};
            let flags: [(&str, bool, &[SystemKind]); 14] = [
                ("sigma", a.sigma.is_some(), &[L]),
                ("rho", a.rho.is_some(), &[L]),
                ("beta", a.beta.is_some(), &[L]),
                ("dt", a.dt.is_some(), &[L]),
                ("interval-steps", a.interval_steps.is_some(), &[L, O]),
                ("zeta", a.zeta.is_some(), &[O]),
                ("omega-n", a.omega_n_rad_s.is_some(), &[O]),
                ("accel", a.accel_m_s2.is_some(), &[O]),
                ("omega", a.omega_rad_s.is_some(), &[O]),
                ("cubic", a.cubic.is_some(), &[O]),
                ("rig", a.rig.is_some(), &[R]),
                ("ctrl", a.ctrl.is_some(), &[R]),
                ("speed-rpm", a.speed_rpm.is_some(), &[R]),
                ("rate", a.rate_hz.is_some(), &[R]),
            ];
            for (flag, given, applies) in flags {
                if given && !applies.contains(&a.kind) {
                    return Err(input(format!(
                        "--{flag} does not apply to --system {}",
                        a.kind.as_str()
                    )));
                }
            }
        }
        let steps = match a.interval_steps {
            Some(n) if !(1..=1_000_000).contains(&n) => {
                return Err(input(format!(
                    "--interval-steps {n} is out of range (allowed 1 ..= 1000000)"
                )))
            }
            s => s,
        };
        let sys = match a.kind {
            SystemKind::Rig => {
                let (Some(rig_path), Some(ctrl_path)) = (&a.rig, &a.ctrl) else {
                    return Err(input("--system rig needs --rig FILE and --ctrl FILE"));
                };
                let rig_file = resolve(rig_path);
                let rig = amb_config::load_rig(&rig_file).map_err(|e| input(e.to_string()))?;
                if rig.flexible.is_none() {
                    return Err(input(format!(
                        "--rig {}: the nonlinear analysis needs a finite-element rotor ([shaft])",
                        rig_path.display()
                    )));
                }
                let ctrl_file = resolve(ctrl_path);
                let ctrl_text = amb_config::error::read_text(&ctrl_file)
                    .map_err(|e| input(format!("--ctrl {}: {e}", ctrl_path.display())))?;
                let speed_rpm = match a.speed_rpm {
                    Some(v) => finite("speed-rpm", v)?,
                    None if rig.spin.ramp_s > 0.0 => rig.spin.end_rpm,
                    None => rig.spin.start_rpm,
                };
                let nominal_rate_hz = match a.rate_hz {
                    Some(r) if !(r.is_finite() && (10.0..=1e6).contains(&r)) => {
                        return Err(input(format!(
                            "--rate {r} is out of range (allowed 10 ..= 1000000 Hz)"
                        )))
                    }
                    Some(r) => r,
                    None => rig.exchange_rate_hz,
                };
                let spec = RigSpec {
                    rig,
                    ctrl_text,
                    ctrl_origin: ctrl_file.display().to_string(),
                    rig_origin: rig_file.display().to_string(),
                    speed_rpm,
                    nominal_rate_hz,
                };
                let flow = spec.build()?;
                System::Rig(Box::new(RigSystem { spec, flow }))
            }
            SystemKind::Lorenz => {
                let mut l = Lorenz::classical();
                if let Some(v) = a.sigma {
                    l.sigma = finite("sigma", v)?;
                }
                if let Some(v) = a.rho {
                    l.rho = finite("rho", v)?;
                }
                if let Some(v) = a.beta {
                    l.beta = finite("beta", v)?;
                }
                if let Some(v) = a.dt {
                    if !(v.is_finite() && v > 0.0 && v <= 0.1) {
                        return Err(input(format!(
                            "--dt {v} is out of range (allowed > 0 ..= 0.1)"
                        )));
                    }
                    l.dt = v;
                }
                if let Some(n) = steps {
                    l.steps_per_interval = n;
                }
                System::Lorenz(l)
            }
            SystemKind::Oscillator => {
                let mut o = ForcedOscillator::linear(
                    finite("zeta", a.zeta.unwrap_or(0.05))?,
                    finite("omega-n", a.omega_n_rad_s.unwrap_or(1.0))?,
                    finite("accel", a.accel_m_s2.unwrap_or(1.0))?,
                    finite("omega", a.omega_rad_s.unwrap_or(1.3))?,
                );
                o.cubic = finite("cubic", a.cubic.unwrap_or(0.0))?;
                if let Some(n) = steps {
                    o.steps_per_period = n;
                }
                System::Oscillator(o)
            }
        };
        sys.validate()?;
        Ok(sys)
    }

    /// The system's name in reports.
    pub fn name(&self) -> &'static str {
        match self {
            System::Lorenz(_) => "lorenz",
            System::Oscillator(_) => "oscillator",
            System::Rig(_) => "rig",
        }
    }

    /// Checks the parameter ranges (after a sweep has set one); the error
    /// is an [`ErrorKind::Input`] naming the parameter.
    pub fn validate(&self) -> Result<(), NonlinearError> {
        match self {
            System::Lorenz(_) => Ok(()),
            // Checked when the closed loop is (re)built.
            System::Rig(_) => Ok(()),
            System::Oscillator(o) => {
                if o.zeta < 0.0 {
                    Err(input(format!(
                        "zeta {} is out of range (allowed >= 0)",
                        o.zeta
                    )))
                } else if o.omega_n_rad_s <= 0.0 {
                    Err(input(format!(
                        "omega_n {} is out of range (allowed > 0 rad/s)",
                        o.omega_n_rad_s
                    )))
                } else if o.omega_rad_s <= 0.0 {
                    Err(input(format!(
                        "omega {} is out of range (allowed > 0 rad/s)",
                        o.omega_rad_s
                    )))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Sets the swept parameter `name` to `value` (a rig's closed loop is
    /// rebuilt); the error is an [`ErrorKind::Input`].
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<(), NonlinearError> {
        match self {
            System::Lorenz(l) => l.set_param(name, value).map_err(input),
            System::Oscillator(o) => o.set_param(name, value).map_err(input),
            System::Rig(r) => {
                r.spec.set_param(name, value)?;
                r.flow = r.spec.build()?;
                Ok(())
            }
        }
    }

    /// Names of the scaled state's coordinates.
    pub fn coords(&self) -> &'static [&'static str] {
        match self {
            System::Lorenz(_) => &["x", "y", "z"],
            System::Oscillator(_) => &["x", "v"],
            System::Rig(_) => &RIG_COORDS,
        }
    }

    /// Index of coordinate `name` in the scaled state.
    pub fn coord_index(&self, name: &str) -> Result<usize, NonlinearError> {
        self.coords()
            .iter()
            .position(|c| *c == name)
            .ok_or_else(|| {
                input(format!(
                    "--coord {name:?} is not a coordinate of {} (allowed: {})",
                    self.name(),
                    self.coords().join(", ")
                ))
            })
    }

    /// The parameters, for reports and a sweep's context.
    pub fn params(&self) -> Value {
        match self {
            System::Lorenz(l) => json!({
                "sigma": l.sigma, "rho": l.rho, "beta": l.beta,
                "dt": l.dt, "interval_steps": l.steps_per_interval,
            }),
            System::Oscillator(o) => json!({
                "zeta": o.zeta, "omega_n_rad_s": o.omega_n_rad_s, "accel_m_s2": o.accel_m_s2,
                "omega_rad_s": o.omega_rad_s, "cubic": o.cubic,
                "interval_steps": o.steps_per_period,
            }),
            System::Rig(r) => r.spec.params(),
        }
    }

    /// The closed-form largest exponent where one is known (the linear
    /// oscillator), 1/s.
    pub fn closed_form_lambda(&self) -> Option<f64> {
        match self {
            System::Oscillator(o) => o.closed_form_lambda(),
            _ => None,
        }
    }
}

/// The largest Lyapunov exponent of `sys`. `opts.intervals` must be >= 1
/// and `opts.d0` in > 0 ..= 1e-2 (errors name `--intervals`, `--d0`).
pub fn lyapunov(sys: &System, opts: LyapunovOptions) -> Result<LyapunovResult, NonlinearError> {
    if opts.intervals == 0 {
        return Err(input("--intervals 0 is out of range (allowed >= 1)"));
    }
    if !(opts.d0.is_finite() && opts.d0 > 0.0 && opts.d0 <= 1e-2) {
        return Err(input(format!(
            "--d0 {} is out of range (allowed > 0 ..= 1e-2)",
            opts.d0
        )));
    }
    with_flow!(sys, f => largest_lyapunov(f, opts))
        .map_err(|e| NonlinearError::Failed(e.to_string()))
}

/// A sweep to run over a base [`System`]. Errors name each field by its
/// `amb sweep` flag.
#[derive(Clone, Debug)]
pub struct SweepRequest {
    /// The swept parameter (lorenz: sigma, rho, beta; oscillator: zeta,
    /// omega_n, cubic, accel, omega; rig: [`crate::rigflow::RIG_PARAMS`]).
    pub param: String,
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Number of values (1 ..= 10000000).
    pub steps: usize,
    /// Coordinate whose Poincaré samples are written; `None`: the first.
    pub coord: Option<String>,
    /// Intervals dropped per point before sampling.
    pub transient_intervals: usize,
    /// Poincaré samples per point (>= 1).
    pub samples: usize,
    /// Lyapunov intervals per point (0: no exponent, no class).
    pub lyapunov_intervals: usize,
    /// Largest period recognised as periodic (>= 1).
    pub max_period: usize,
    /// Run only this shard (`I/N`, 0-based); `None`: from the environment
    /// ([`Shard::from_env`]), else the whole sweep.
    pub shard: Option<String>,
    /// Worker threads (0: every core).
    pub jobs: usize,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// A finished sweep.
#[derive(Clone, Debug)]
pub struct SweepRun {
    /// The points, spec, context and shard, ready to write.
    pub file: SweepFile,
    /// The shard run, if any.
    pub shard: Option<Shard>,
    /// Worker threads used.
    pub threads: usize,
    /// Wall time of the points, s.
    pub wall_s: f64,
}

/// Runs the sweep `r` over `base` (every point a copy of `base` with the
/// parameter set). Checks the request first: the parameter exists and
/// both ends are in range, the coordinate, the counts and the shard.
pub fn sweep(base: &System, r: &SweepRequest) -> Result<SweepRun, NonlinearError> {
    let param = &r.param;
    let spec = SweepSpec {
        param: param.clone(),
        from: r.from,
        to: r.to,
        steps: r.steps,
    };
    spec.validate().map_err(|e| input(e.to_string()))?;
    // The parameter exists and both ends are in range.
    for (flag, v) in [("from", r.from), ("to", r.to)] {
        let mut s = base.clone();
        s.set_param(param, v)
            .map_err(|e| input(format!("--param: {e}")))?;
        s.validate()
            .map_err(|e| input(format!("--{flag} {v}: {e}")))?;
    }
    let coord_name = r
        .coord
        .clone()
        .unwrap_or_else(|| base.coords()[0].to_string());
    let coord = base.coord_index(&coord_name)?;
    if r.samples == 0 {
        return Err(input("--samples 0 is out of range (allowed >= 1)"));
    }
    if r.max_period == 0 {
        return Err(input("--max-period 0 is out of range (allowed >= 1)"));
    }
    let shard = match &r.shard {
        Some(s) => Some(Shard::parse(s).map_err(|e| input(format!("--shard: {e}")))?),
        None => Shard::from_env()?,
    };
    let opts = PointOptions {
        transient_intervals: r.transient_intervals,
        samples: r.samples,
        coord,
        lyapunov_intervals: r.lyapunov_intervals,
        d0: 1e-8,
        classify: ClassifyOptions {
            max_period: r.max_period,
            ..ClassifyOptions::default()
        },
    };
    let mut fixed = base.params();
    if let Some(m) = fixed.as_object_mut() {
        m.remove(param.as_str());
    }
    let context = json!({
        "system": base.name(),
        "params": fixed,
        "coord": coord_name,
        "transient_intervals": r.transient_intervals,
        "samples": r.samples,
        "lyapunov_intervals": r.lyapunov_intervals,
        "d0": opts.d0,
        "classify": {
            "rel_tol": opts.classify.rel_tol,
            "max_period": opts.classify.max_period,
            "eps_per_interval": opts.classify.eps_per_interval,
        },
    });
    let t0 = Instant::now();
    let points = run_sweep(&spec, shard, r.jobs, r.progress, |i, v| {
        let mut s = base.clone();
        s.set_param(param, v).map_err(|e| e.to_string())?;
        s.validate().map_err(|e| e.to_string())?;
        with_flow!(&s, f => analyse_point(i, v, f, &opts))
    })?;
    let wall_s = t0.elapsed().as_secs_f64();
    let file = SweepFile::new(spec, context, shard, points);
    let threads = amb_dynamics::sweep::resolve_threads(r.jobs).min(file.points.len().max(1));
    Ok(SweepRun {
        file,
        shard,
        threads,
        wall_s,
    })
}

/// How many points of `f` are of each motion kind: `{kind: count}` with
/// kinds `none`, `period_N`, `quasi_periodic`, `chaotic`, `inconsistent`.
pub fn kinds_count(f: &SweepFile) -> Value {
    let mut m = serde_json::Map::new();
    for p in &f.points {
        let k = match p.kind {
            None => "none".to_string(),
            Some(MotionKind::Periodic { period }) => format!("period_{period}"),
            Some(MotionKind::QuasiPeriodic) => "quasi_periodic".into(),
            Some(MotionKind::Chaotic) => "chaotic".into(),
            Some(MotionKind::Inconsistent { .. }) => "inconsistent".into(),
        };
        let e = m.entry(k).or_insert(json!(0));
        *e = json!(e.as_u64().unwrap_or(0) + 1);
    }
    Value::Object(m)
}

/// Writes `DIR/bifurcation-<param>.png`: the Poincaré samples over the
/// parameter (each sample a short horizontal tick), and the largest
/// exponent over the parameter. Returns the file's path; an error
/// ([`ErrorKind::Failed`]) names `--plot` and the path.
pub fn plot_bifurcation(dir: &Path, f: &SweepFile) -> Result<PathBuf, NonlinearError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| NonlinearError::Failed(format!("--plot {}: {e}", dir.display())))?;
    let safe: String = f
        .spec
        .param
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let path = dir.join(format!("bifurcation-{safe}.png"));
    let spacing = if f.spec.steps > 1 {
        ((f.spec.to - f.spec.from) / (f.spec.steps - 1) as f64).abs()
    } else {
        1.0
    };
    let w = 0.2 * spacing;
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for p in &f.points {
        for &s in &p.samples {
            // A tick, then a NaN to break the polyline.
            xs.extend([p.value - w, p.value + w, f64::NAN]);
            ys.extend([s, s, f64::NAN]);
        }
    }
    let coord = f.context["coord"].as_str().unwrap_or("sample").to_string();
    let system = f.context["system"].as_str().unwrap_or("").to_string();
    let mut top = amb_plot::Panel::new(
        format!("Poincare samples of {coord} ({system})"),
        f.spec.param.clone(),
        format!("{coord} (scaled)"),
    );
    top.lines.push(amb_plot::Line::new("samples", xs, ys));
    let mut bottom = amb_plot::Panel::new(
        "largest Lyapunov exponent",
        f.spec.param.clone(),
        "lambda_max (1/time unit)",
    );
    let lam: Vec<(f64, f64)> = f
        .points
        .iter()
        .filter_map(|p| p.lambda_max.map(|l| (p.value, l)))
        .collect();
    if !lam.is_empty() {
        bottom.lines.push(amb_plot::Line::new(
            "lambda_max",
            lam.iter().map(|p| p.0).collect(),
            lam.iter().map(|p| p.1).collect(),
        ));
        bottom.lines.push(
            amb_plot::Line::new(
                "0",
                vec![f.spec.from.min(f.spec.to), f.spec.from.max(f.spec.to)],
                vec![0.0, 0.0],
            )
            .with_color([128, 128, 128]),
        );
    }
    let fig = amb_plot::Figure::new(
        format!(
            "bifurcation diagram over {} ({} points)",
            f.spec.param,
            f.points.len()
        ),
        vec![top, bottom],
    );
    amb_plot::write_png(&path, &fig)
        .map_err(|e| NonlinearError::Failed(format!("--plot {}: {e}", path.display())))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn oscillator() -> SystemSpec {
        SystemSpec {
            kind: SystemKind::Oscillator,
            ..SystemSpec::default()
        }
    }

    #[test]
    fn a_parameter_of_another_system_is_an_input_error_naming_its_flag() {
        let spec = SystemSpec {
            rho: Some(3.0),
            ..oscillator()
        };
        let e = System::build(&spec, Path::to_path_buf).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Input);
        assert_eq!(e.to_string(), "--rho does not apply to --system oscillator");
    }

    #[test]
    fn a_sweep_checks_both_ends_before_running() {
        let base = System::build(&oscillator(), Path::to_path_buf).unwrap();
        let r = SweepRequest {
            param: "omega".into(),
            from: 0.0,
            to: 2.0,
            steps: 2,
            coord: None,
            transient_intervals: 1,
            samples: 1,
            lyapunov_intervals: 0,
            max_period: 1,
            shard: Some("0/1".into()),
            jobs: 1,
            progress: false,
        };
        let e = sweep(&base, &r).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Input);
        assert_eq!(
            e.to_string(),
            "--from 0: omega 0 is out of range (allowed > 0 rad/s)"
        );
    }
}
