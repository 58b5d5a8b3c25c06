//! `amb lyapunov` and `amb sweep` (with `amb sweep merge`): the nonlinear
//! analysis of [`amb_hil::nonlinear`] on the command line. This module
//! parses the flags into a [`SystemSpec`] and a [`SweepRequest`], calls the
//! library and prints.
//!
//! Exit codes: 0 success; 2 bad arguments or inputs (the message names the
//! flag or file and the value); 1 the computation or writing failed.
use std::path::PathBuf;
use std::process::ExitCode;

use amb_launch::ExitKind;
use std::time::Instant;

use clap::{Args, Subcommand, ValueEnum};
use serde_json::json;

use amb_dynamics::{merge_files, LyapunovOptions};
use amb_hil::nonlinear::{
    self, kinds_count, plot_bifurcation, NonlinearError, SweepRequest, System, SystemSpec,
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
    /// controller), sampled once per revolution ([`amb_hil::rigflow`]).
    Rig,
}

impl From<SystemKind> for nonlinear::SystemKind {
    fn from(k: SystemKind) -> Self {
        match k {
            SystemKind::Lorenz => nonlinear::SystemKind::Lorenz,
            SystemKind::Oscillator => nonlinear::SystemKind::Oscillator,
            SystemKind::Rig => nonlinear::SystemKind::Rig,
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

impl SystemArgs {
    /// The typed spec of these flags.
    pub fn spec(&self) -> SystemSpec {
        SystemSpec {
            kind: self.system.into(),
            sigma: self.sigma,
            rho: self.rho,
            beta: self.beta,
            dt: self.dt,
            interval_steps: self.interval_steps,
            zeta: self.zeta,
            omega_n_rad_s: self.omega_n,
            accel_m_s2: self.accel,
            omega_rad_s: self.omega,
            cubic: self.cubic,
            rig: self.rig.clone(),
            ctrl: self.ctrl.clone(),
            speed_rpm: self.speed_rpm,
            rate_hz: self.rate_hz,
        }
    }

    /// Builds the system (files looked up by [`crate::resolve`]).
    pub fn build(&self) -> Result<System, NonlinearError> {
        System::build(&self.spec(), crate::resolve)
    }
}

/// Prints the error as `amb <who>: error: ...` and gives its exit code
/// ([`amb_launch::ExitKind`]): 2 for bad input, 6 for a computation or
/// a file that failed.
pub fn finish(who: &str, r: Result<(), NonlinearError>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("amb {who}: error: {e}");
            match e.kind() {
                nonlinear::ErrorKind::Input => ExitCode::from(ExitKind::BadInput.code()),
                nonlinear::ErrorKind::Failed => ExitCode::from(ExitKind::System.code()),
            }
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

fn lyapunov(a: &LyapunovArgs) -> Result<(), NonlinearError> {
    let sys = a.system.build()?;
    let opts = LyapunovOptions {
        transient_intervals: a.transient,
        intervals: a.intervals,
        d0: a.d0,
    };
    let t0 = Instant::now();
    let r = nonlinear::lyapunov(&sys, opts)?;
    let closed = sys.closed_form_lambda();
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
    /// Write the bifurcation diagram PNG (a drop campaign: the whirl map)
    /// into this directory.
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

fn sweep(a: &SweepRunArgs) -> Result<(), NonlinearError> {
    let base = a.system.build()?;
    let (Some(param), Some(from), Some(to), Some(steps), Some(out)) =
        (&a.param, a.from, a.to, a.steps, &a.out)
    else {
        return Err(NonlinearError::Input(
            "--param, --from, --to, --steps and --out are all needed".into(),
        ));
    };
    let run = nonlinear::sweep(
        &base,
        &SweepRequest {
            param: param.clone(),
            from,
            to,
            steps,
            coord: a.coord.clone(),
            transient_intervals: a.transient,
            samples: a.samples,
            lyapunov_intervals: a.lyapunov_intervals,
            max_period: a.max_period,
            shard: a.shard.clone(),
            jobs: a.jobs,
            progress: !a.no_progress,
        },
    )?;
    let (file, shard, wall) = (&run.file, run.shard, run.wall_s);
    file.write(out)?;
    let plot = match &a.plot {
        Some(dir) => Some(plot_bifurcation(dir, file)?),
        None => None,
    };
    let v = json!({
        "out": out,
        "system": base.name(),
        "param": param,
        "shard": shard.map(|s| s.to_string()),
        "points": file.points.len(),
        "threads": run.threads,
        "wall_s": wall,
        "points_per_s": file.points.len() as f64 / wall.max(1e-9),
        "kinds": kinds_count(file),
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

fn merge(a: &MergeArgs) -> Result<(), NonlinearError> {
    let file = merge_files(&a.shards)?;
    file.write(&a.out)?;
    let plot = match &a.plot {
        // A drop campaign's map of whirl against speed and friction.
        Some(dir) if file.context["system"] == "drop" => Some(
            amb_launch::drop::plot_whirl_map(dir, &file)
                .map_err(|e| NonlinearError::Failed(e.to_string()))?,
        ),
        Some(dir) => Some(plot_bifurcation(dir, &file)?),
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
