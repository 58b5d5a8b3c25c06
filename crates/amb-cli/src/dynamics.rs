//! `amb lyapunov` and `amb sweep` (with `amb sweep merge`): the nonlinear
//! analysis of `amb-dynamics` on the command line.
//!
//! Exit codes: 0 success; 2 bad arguments or inputs (the message names the
//! flag or file and the value); 1 the computation or writing failed.
//!
//! # Adding the rig (`--rig R --ctrl C`)
//! Every place is marked `RIG:`. In short: a `Rig` value in [`SystemKind`],
//! the two path flags in [`SystemArgs`], a `System::Rig(..)` variant holding
//! a `Flow` over the closed loop (plant + controller, scaled by the
//! touchdown clearance, one interval per revolution), and one arm in each
//! `match` of `System` (`build`, `set_param`, `coord_index`, `context`,
//! `with_flow!`). Nothing else changes: sweeps, shards, merge and plots
//! work on any `Flow`.
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Subcommand, ValueEnum};
use serde_json::{json, Value};

use amb_dynamics::{
    analyse_point, largest_lyapunov, merge_files, run_sweep, ClassifyOptions, ForcedOscillator,
    Lorenz, LyapunovOptions, MotionKind, PointOptions, Shard, SweepError, SweepFile, SweepSpec,
};

/// Which dynamical system.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SystemKind {
    /// Lorenz: x' = sigma (y - x), y' = x (rho - z) - y, z' = x y - beta z.
    Lorenz,
    /// Damped forced oscillator: x'' + 2 zeta wn x' + wn^2 x + cubic x^3 =
    /// accel cos(omega t); one interval per forcing period.
    Oscillator,
    /// A rig's closed loop (`--rig R --ctrl C`: finite-element plant and
    /// controller), sampled once per revolution ([`crate::rigflow`]).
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

/// The system and its parameters. Parameters left out take the system's
/// defaults; one that the chosen system does not have is an error.
#[derive(Args, Clone, Debug)]
pub struct SystemArgs {
    /// The system.
    #[arg(long, value_enum, default_value_t = SystemKind::Lorenz)]
    pub system: SystemKind,
    /// Lorenz sigma (default 10).
    #[arg(long, allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// Lorenz rho (default 28).
    #[arg(long, allow_negative_numbers = true)]
    pub rho: Option<f64>,
    /// Lorenz beta (default 8/3).
    #[arg(long, allow_negative_numbers = true)]
    pub beta: Option<f64>,
    /// Lorenz RK4 step, dimensionless time (default 0.01; 0 < dt <= 0.1).
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// RK4 steps per interval (Lorenz, default 10) or per forcing period
    /// (oscillator, default 256); 1 ..= 1000000.
    #[arg(long = "interval-steps")]
    pub interval_steps: Option<usize>,
    /// Oscillator damping ratio zeta (default 0.05; >= 0).
    #[arg(long, allow_negative_numbers = true)]
    pub zeta: Option<f64>,
    /// Oscillator natural frequency, rad/s (default 1; > 0).
    #[arg(long = "omega-n", allow_negative_numbers = true)]
    pub omega_n: Option<f64>,
    /// Oscillator forcing amplitude per unit mass, m/s^2 (default 1).
    #[arg(long, allow_negative_numbers = true)]
    pub accel: Option<f64>,
    /// Oscillator forcing frequency, rad/s (default 1.3; > 0).
    #[arg(long, allow_negative_numbers = true)]
    pub omega: Option<f64>,
    /// Oscillator cubic (Duffing) stiffness per unit mass, 1/(m^2 s^2)
    /// (default 0: linear).
    #[arg(long, allow_negative_numbers = true)]
    pub cubic: Option<f64>,
    /// Rig file (TOML; a finite-element rotor), with `--system rig`.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Controller file (TOML), with `--system rig`.
    #[arg(long)]
    pub ctrl: Option<PathBuf>,
    /// Spin speed, r/min (60 ..= 1e6), with `--system rig`; default the rig
    /// file's constant or final speed.
    #[arg(long = "speed-rpm", allow_negative_numbers = true)]
    pub speed_rpm: Option<f64>,
    /// Nominal exchange rate the steps per revolution are rounded from, Hz,
    /// with `--system rig`; default the rig file's.
    #[arg(long = "rate")]
    pub rate_hz: Option<f64>,
}

/// A rig system: what it is built from and the built closed loop.
#[derive(Clone, Debug)]
pub struct RigSystem {
    /// The rig, controller and speed.
    pub spec: crate::rigflow::RigSpec,
    /// The closed loop built from `spec`.
    pub flow: crate::rigflow::RigFlow,
}

/// A failure and its exit code.
#[derive(Debug)]
pub enum Failure {
    /// Bad arguments or inputs: exit code 2.
    Usage(String),
    /// The computation or writing failed: exit code 1.
    Internal(String),
}

impl From<SweepError> for Failure {
    fn from(e: SweepError) -> Self {
        if e.is_input_error() {
            Failure::Usage(e.to_string())
        } else {
            Failure::Internal(e.to_string())
        }
    }
}

fn usage(s: impl Into<String>) -> Failure {
    Failure::Usage(s.into())
}

/// Prints the error as `amb <who>: error: ...` and gives its exit code.
pub fn finish(who: &str, r: Result<(), Failure>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(m)) => {
            eprintln!("amb {who}: error: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Internal(m)) => {
            eprintln!("amb {who}: error: {m}");
            ExitCode::from(1)
        }
    }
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

fn finite(flag: &str, v: f64) -> Result<f64, Failure> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(usage(format!("--{flag} {v} is not a finite number")))
    }
}

impl System {
    /// Builds the system `a` describes; an error names the flag.
    pub fn build(a: &SystemArgs) -> Result<System, Failure> {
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
                ("omega-n", a.omega_n.is_some(), &[O]),
                ("accel", a.accel.is_some(), &[O]),
                ("omega", a.omega.is_some(), &[O]),
                ("cubic", a.cubic.is_some(), &[O]),
                ("rig", a.rig.is_some(), &[R]),
                ("ctrl", a.ctrl.is_some(), &[R]),
                ("speed-rpm", a.speed_rpm.is_some(), &[R]),
                ("rate", a.rate_hz.is_some(), &[R]),
            ];
            for (flag, given, applies) in flags {
                if given && !applies.contains(&a.system) {
                    return Err(usage(format!(
                        "--{flag} does not apply to --system {}",
                        a.system.as_str()
                    )));
                }
            }
        }
        let steps = match a.interval_steps {
            Some(n) if !(1..=1_000_000).contains(&n) => {
                return Err(usage(format!(
                    "--interval-steps {n} is out of range (allowed 1 ..= 1000000)"
                )))
            }
            s => s,
        };
        let sys = match a.system {
            SystemKind::Rig => {
                let (Some(rig_path), Some(ctrl_path)) = (&a.rig, &a.ctrl) else {
                    return Err(usage("--system rig needs --rig FILE and --ctrl FILE"));
                };
                let rig_file = crate::resolve(rig_path);
                let rig = amb_config::load_rig(&rig_file).map_err(|e| usage(e.to_string()))?;
                if rig.flexible.is_none() {
                    return Err(usage(format!(
                        "--rig {}: the nonlinear analysis needs a finite-element rotor ([shaft])",
                        rig_path.display()
                    )));
                }
                let ctrl_file = crate::resolve(ctrl_path);
                let ctrl_text = std::fs::read_to_string(&ctrl_file)
                    .map_err(|e| usage(format!("--ctrl {}: {e}", ctrl_path.display())))?;
                let speed_rpm = match a.speed_rpm {
                    Some(v) => finite("speed-rpm", v)?,
                    None if rig.spin.ramp_s > 0.0 => rig.spin.end_rpm,
                    None => rig.spin.start_rpm,
                };
                let nominal_rate_hz = match a.rate_hz {
                    Some(r) if !(r.is_finite() && (10.0..=1e6).contains(&r)) => {
                        return Err(usage(format!(
                            "--rate {r} is out of range (allowed 10 ..= 1000000 Hz)"
                        )))
                    }
                    Some(r) => r,
                    None => rig.exchange_rate_hz,
                };
                let spec = crate::rigflow::RigSpec {
                    rig,
                    ctrl_text,
                    ctrl_origin: ctrl_file.display().to_string(),
                    rig_origin: rig_file.display().to_string(),
                    speed_rpm,
                    nominal_rate_hz,
                };
                let flow = spec.build().map_err(usage)?;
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
                        return Err(usage(format!(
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
                    finite("omega-n", a.omega_n.unwrap_or(1.0))?,
                    finite("accel", a.accel.unwrap_or(1.0))?,
                    finite("omega", a.omega.unwrap_or(1.3))?,
                );
                o.cubic = finite("cubic", a.cubic.unwrap_or(0.0))?;
                if let Some(n) = steps {
                    o.steps_per_period = n;
                }
                System::Oscillator(o)
            }
        };
        sys.validate().map_err(usage)?;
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

    /// Checks the parameter ranges (after a sweep has set one).
    pub fn validate(&self) -> Result<(), String> {
        match self {
            System::Lorenz(_) => Ok(()),
            // Checked when the closed loop is (re)built.
            System::Rig(_) => Ok(()),
            System::Oscillator(o) => {
                if o.zeta < 0.0 {
                    Err(format!("zeta {} is out of range (allowed >= 0)", o.zeta))
                } else if o.omega_n_rad_s <= 0.0 {
                    Err(format!(
                        "omega_n {} is out of range (allowed > 0 rad/s)",
                        o.omega_n_rad_s
                    ))
                } else if o.omega_rad_s <= 0.0 {
                    Err(format!(
                        "omega {} is out of range (allowed > 0 rad/s)",
                        o.omega_rad_s
                    ))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Sets the swept parameter `name` to `value`.
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<(), String> {
        match self {
            System::Lorenz(l) => l.set_param(name, value),
            System::Oscillator(o) => o.set_param(name, value),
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
            System::Rig(_) => &crate::rigflow::RIG_COORDS,
        }
    }

    /// Index of coordinate `name` in the scaled state.
    pub fn coord_index(&self, name: &str) -> Result<usize, Failure> {
        self.coords()
            .iter()
            .position(|c| *c == name)
            .ok_or_else(|| {
                usage(format!(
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
}

/// `amb lyapunov`.
#[derive(Args, Clone, Debug)]
pub struct LyapunovArgs {
    #[command(flatten)]
    pub system: SystemArgs,
    /// Intervals run and dropped before measuring.
    #[arg(long, default_value_t = 1000)]
    pub transient: usize,
    /// Intervals averaged over (>= 1).
    #[arg(long, default_value_t = 20_000)]
    pub intervals: usize,
    /// Initial and renormalised separation, scaled coordinates (> 0 ..= 1e-2).
    #[arg(long, default_value_t = 1e-8, allow_negative_numbers = true)]
    pub d0: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `amb lyapunov`: prints the largest Lyapunov exponent; the exit code.
pub fn lyapunov_main(a: LyapunovArgs) -> ExitCode {
    finish("lyapunov", lyapunov(&a))
}

fn lyapunov(a: &LyapunovArgs) -> Result<(), Failure> {
    let sys = System::build(&a.system)?;
    if a.intervals == 0 {
        return Err(usage("--intervals 0 is out of range (allowed >= 1)"));
    }
    if !(a.d0.is_finite() && a.d0 > 0.0 && a.d0 <= 1e-2) {
        return Err(usage(format!(
            "--d0 {} is out of range (allowed > 0 ..= 1e-2)",
            a.d0
        )));
    }
    let opts = LyapunovOptions {
        transient_intervals: a.transient,
        intervals: a.intervals,
        d0: a.d0,
    };
    let t0 = Instant::now();
    let r = with_flow!(&sys, f => largest_lyapunov(f, opts))
        .map_err(|e| Failure::Internal(e.to_string()))?;
    let closed = match &sys {
        System::Oscillator(o) => o.closed_form_lambda(),
        _ => None,
    };
    let v = json!({
        "system": sys.name(),
        "params": sys.params(),
        "lambda_max": r.lambda_max,
        "unit": "1/time unit (1/s for the oscillator)",
        "lambda_per_interval": r.lambda_max * r.interval,
        "interval": r.interval,
        "transient_intervals": a.transient,
        "intervals": r.intervals,
        "d0": r.d0,
        "late_spread": r.late_spread(),
        "convergence": r.convergence.iter()
            .map(|c| json!({"intervals": c.intervals, "lambda": c.lambda}))
            .collect::<Vec<_>>(),
        "closed_form_lambda": closed,
        "wall_s": t0.elapsed().as_secs_f64(),
    });
    if a.json {
        println!("{v}");
    } else {
        println!(
            "{}: lambda_max {:.6} per time unit ({} intervals of {}; late spread {:.2e}){}",
            sys.name(),
            r.lambda_max,
            r.intervals,
            r.interval,
            r.late_spread(),
            closed.map_or(String::new(), |c| format!(", closed form {c:.6}"))
        );
    }
    Ok(())
}

/// `amb sweep` (a run) or `amb sweep merge` (shards into one file).
#[derive(Args, Clone, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub cmd: Option<SweepCmd>,
    #[command(flatten)]
    pub run: SweepRunArgs,
}

/// Subcommands of `amb sweep`.
#[derive(Subcommand, Clone, Debug)]
pub enum SweepCmd {
    /// Merge shard files into the whole sweep: the same bytes a whole run
    /// writes. Checks that spec and context agree and every point is there
    /// exactly once.
    Merge(MergeArgs),
}

/// `amb sweep merge`.
#[derive(Args, Clone, Debug)]
pub struct MergeArgs {
    /// The shard files (any order).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// The merged file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Write the bifurcation diagram PNG into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// `amb sweep` run flags.
#[derive(Args, Clone, Debug)]
pub struct SweepRunArgs {
    #[command(flatten)]
    pub system: SystemArgs,
    /// The swept parameter (lorenz: sigma, rho, beta; oscillator: zeta,
    /// omega_n, cubic, accel, omega).
    #[arg(long, required = true)]
    pub param: Option<String>,
    /// First value.
    #[arg(long, required = true, allow_negative_numbers = true)]
    pub from: Option<f64>,
    /// Last value.
    #[arg(long, required = true, allow_negative_numbers = true)]
    pub to: Option<f64>,
    /// Number of values (1 ..= 10000000).
    #[arg(long, required = true)]
    pub steps: Option<usize>,
    /// Coordinate whose Poincaré samples are written (lorenz: x, y, z;
    /// oscillator: x, v; rig: tdb1_x, tdb1_y, tdb2_x, tdb2_y, disk_x,
    /// disk_y, in units of the TDB clearance); default the first.
    #[arg(long)]
    pub coord: Option<String>,
    /// Intervals dropped per point before sampling.
    #[arg(long, default_value_t = 500)]
    pub transient: usize,
    /// Poincaré samples per point (>= 1; a few times --max-period or more).
    #[arg(long, default_value_t = 200)]
    pub samples: usize,
    /// Lyapunov intervals per point (0: no exponent, no class).
    #[arg(long = "lyapunov-intervals", default_value_t = 1000)]
    pub lyapunov_intervals: usize,
    /// Largest period recognised as periodic.
    #[arg(long = "max-period", default_value_t = 32)]
    pub max_period: usize,
    /// The file to write.
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Run only shard I of N (0-based, e.g. 3/8); default from the
    /// environment (SLURM array task, Kubernetes Indexed Job with
    /// AMB_SHARD_COUNT), else the whole sweep.
    #[arg(long)]
    pub shard: Option<String>,
    /// Worker threads (0: every core).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// No progress bar on stderr.
    #[arg(long = "no-progress")]
    pub no_progress: bool,
    /// Write the bifurcation diagram PNG into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `amb sweep` and `amb sweep merge`; the exit code.
pub fn sweep_main(a: SweepArgs) -> ExitCode {
    match &a.cmd {
        Some(SweepCmd::Merge(m)) => finish("sweep merge", merge(m)),
        None => finish("sweep", sweep(&a.run)),
    }
}

fn kinds_count(f: &SweepFile) -> Value {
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

fn sweep(a: &SweepRunArgs) -> Result<(), Failure> {
    let base = System::build(&a.system)?;
    let (Some(param), Some(from), Some(to), Some(steps), Some(out)) =
        (&a.param, a.from, a.to, a.steps, &a.out)
    else {
        return Err(usage(
            "--param, --from, --to, --steps and --out are all needed",
        ));
    };
    let spec = SweepSpec {
        param: param.clone(),
        from,
        to,
        steps,
    };
    spec.validate().map_err(|e| usage(e.to_string()))?;
    // The parameter exists and both ends are in range.
    for (flag, v) in [("from", from), ("to", to)] {
        let mut s = base.clone();
        s.set_param(param, v)
            .map_err(|e| usage(format!("--param: {e}")))?;
        s.validate()
            .map_err(|e| usage(format!("--{flag} {v}: {e}")))?;
    }
    let coord_name = a
        .coord
        .clone()
        .unwrap_or_else(|| base.coords()[0].to_string());
    let coord = base.coord_index(&coord_name)?;
    if a.samples == 0 {
        return Err(usage("--samples 0 is out of range (allowed >= 1)"));
    }
    if a.max_period == 0 {
        return Err(usage("--max-period 0 is out of range (allowed >= 1)"));
    }
    let shard = match &a.shard {
        Some(s) => Some(Shard::parse(s).map_err(|e| usage(format!("--shard: {e}")))?),
        None => Shard::from_env()?,
    };
    let opts = PointOptions {
        transient_intervals: a.transient,
        samples: a.samples,
        coord,
        lyapunov_intervals: a.lyapunov_intervals,
        d0: 1e-8,
        classify: ClassifyOptions {
            max_period: a.max_period,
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
        "transient_intervals": a.transient,
        "samples": a.samples,
        "lyapunov_intervals": a.lyapunov_intervals,
        "d0": opts.d0,
        "classify": {
            "rel_tol": opts.classify.rel_tol,
            "max_period": opts.classify.max_period,
            "eps_per_interval": opts.classify.eps_per_interval,
        },
    });
    let t0 = Instant::now();
    let points = run_sweep(&spec, shard, a.jobs, !a.no_progress, |i, v| {
        let mut s = base.clone();
        s.set_param(param, v)?;
        s.validate()?;
        with_flow!(&s, f => analyse_point(i, v, f, &opts))
    })?;
    let wall = t0.elapsed().as_secs_f64();
    let file = SweepFile::new(spec, context, shard, points);
    file.write(out)?;
    let plot = match &a.plot {
        Some(dir) => Some(plot(dir, &file)?),
        None => None,
    };
    let v = json!({
        "out": out,
        "system": base.name(),
        "param": param,
        "shard": shard.map(|s| s.to_string()),
        "points": file.points.len(),
        "threads": amb_dynamics::sweep::resolve_threads(a.jobs).min(file.points.len().max(1)),
        "wall_s": wall,
        "points_per_s": file.points.len() as f64 / wall.max(1e-9),
        "kinds": kinds_count(&file),
        "plot": plot,
    });
    if a.json {
        println!("{v}");
    } else {
        println!(
            "{} points in {wall:.2} s -> {} ({})",
            file.points.len(),
            out.display(),
            v["kinds"]
        );
    }
    Ok(())
}

fn merge(a: &MergeArgs) -> Result<(), Failure> {
    let file = merge_files(&a.shards)?;
    file.write(&a.out)?;
    let plot = match &a.plot {
        Some(dir) => Some(plot(dir, &file)?),
        None => None,
    };
    println!(
        "{}",
        json!({
            "out": a.out,
            "shards": a.shards.len(),
            "points": file.points.len(),
            "kinds": kinds_count(&file),
            "plot": plot,
        })
    );
    Ok(())
}

/// Writes `DIR/bifurcation-<param>.png`: the Poincaré samples over the
/// parameter (each sample a short horizontal tick), and the largest
/// exponent over the parameter. Returns the file's path.
pub fn plot(dir: &Path, f: &SweepFile) -> Result<PathBuf, Failure> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Failure::Internal(format!("--plot {}: {e}", dir.display())))?;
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
        .map_err(|e| Failure::Internal(format!("--plot {}: {e}", path.display())))?;
    Ok(path)
}
