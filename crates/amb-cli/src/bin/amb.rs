//! `amb`: the rig's front door.
//!
//! - `amb hil`: plant and controller as two OS processes over iceoryx2 or
//!   SocketCAN (or two threads over the in-process link), one JSON summary.
//! - `amb sim`: the same loop in one process, as fast as it goes; writes the
//!   trace as CSV.
//!
//! Exit codes: 0 success, 1 run failed (message on stderr), 2 usage error.
use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde_json::{json, Value};

use amb_cli::{
    levitation_check, load_ctrl, load_rig, plant_loop_config, print_json, refuse, CommonArgs,
    CtrlArgs, LinkKind, PlantArgs,
};
use amb_hil::trace::{Recorder, TraceSink};

#[path = "../jitter.rs"]
mod jitter;
use amb_hil::faults::FaultKind;
use amb_hil::{sim, summary, Mode};

/// AMB hardware-in-the-loop rig.
#[derive(Parser, Debug)]
#[command(version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Close the loop: plant and controller as two processes over a link.
    Hil(HilArgs),
    /// Run plant and controller in one thread as fast as possible; write the trace.
    Sim(SimArgs),
    /// The plant process (what `amb-plant` runs).
    Plant(PlantArgs),
    /// The controller process (what `amb-ctrl` runs).
    Ctrl(CtrlArgs),
    /// Modal analysis of a rig's finite-element rotor: mass properties,
    /// free-free and supported natural frequencies, the reduced model,
    /// Campbell data.
    Modal(ModalArgs),
    /// Base motion: time-optimal jerk-limited plans, platform feasibility.
    #[command(subcommand)]
    Motion(MotionCmd),
    /// Timing-jitter test of the real-time loop (two processes over the
    /// link), optionally against cyclictest in the same invocation.
    Jitter(JitterArgs),
    /// CAN bus load of a real-time configuration (worst-case bit stuffing),
    /// against the link file's limit.
    CanLoad(CanLoadArgs),
    /// Bring-up of a real (or emulated) drive board: check, load, sensors,
    /// pulse, levitate.
    #[command(subcommand)]
    Board(amb_cli::board_cmd::BoardCmd),
    /// Largest Lyapunov exponent of a system (Benettin).
    Lyapunov(amb_cli::dynamics::LyapunovArgs),
    /// Parameter sweep (Poincaré samples, Lyapunov exponent, motion class
    /// per value), sharded for clusters; `amb sweep merge` joins shards.
    Sweep(Box<amb_cli::dynamics::SweepArgs>),
    /// ISO 14839-3 sensitivity function per axis: measured through the
    /// real loop (stepped sine added to the control current) and computed
    /// from the linearised closed-loop model; peaks and zones.
    Sensitivity(amb_cli::sensitivity::SensitivityArgs),
}

#[derive(clap::Args, Debug)]
struct CanLoadArgs {
    /// Loop rate, Hz.
    #[arg(long, default_value_t = 10_000.0)]
    rate: f64,
    /// CAN FD frames (else classic CAN).
    #[arg(long = "can-fd")]
    can_fd: bool,
    /// Link configuration file (ids, bit rates, load limit).
    #[arg(long = "can-config", default_value = "configs/links/can.toml")]
    can_config: PathBuf,
    #[command(flatten)]
    timing: amb_cli::can::TimingOverrides,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Baseline {
    /// cyclictest (rt-tests) at the plant's interval, priority and CPU.
    Cyclictest,
}

#[derive(clap::Args, Debug)]
struct JitterArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Total plant time, s (split over the rounds).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Plant runs, alternating with the baseline's.
    #[arg(long, default_value_t = 4)]
    rounds: u32,
    /// Measure the kernel's wake-up latency too, alternating with the plant.
    #[arg(long, value_enum)]
    baseline: Option<Baseline>,
    /// Write the latency histogram (log counts) as PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand, Debug)]
enum MotionCmd {
    /// Read `{"dofs":[{"p0","v0","a0","p1","v1","a1","vmax","amax","jmax"}, ...]}`
    /// on stdin; print the synchronised and per-axis minimum durations.
    Plan {
        /// Also print the synchronised trajectory sampled every DT seconds.
        #[arg(long)]
        sample: Option<f64>,
    },
    /// Check a motion file against a platform's limits (leg stroke, leg
    /// speed, joint angles, period): feasible, or the first violation.
    /// Exit code 0 feasible, 3 infeasible.
    Check {
        /// Motion file (TOML).
        motion: PathBuf,
        /// Platform file (TOML).
        #[arg(long)]
        platform: PathBuf,
    },
}

#[derive(clap::Args, Debug)]
struct ModalArgs {
    /// Rig file with a [shaft] (finite-element rotor).
    #[arg(long)]
    rig: PathBuf,
    /// Controller file: gives the AMBs' equivalent stiffness
    /// `ki kp - ks` for the supported modes and the Campbell diagram.
    #[arg(long = "ctrl")]
    ctrl: Option<PathBuf>,
    /// How many bending frequencies to list.
    #[arg(long, default_value_t = 6)]
    modes: usize,
    /// Campbell data up to this speed, r/min (needs --ctrl); 0: none.
    #[arg(long = "campbell-max-rpm", default_value_t = 0.0)]
    campbell_max_rpm: f64,
    /// Speeds in the Campbell data.
    #[arg(long = "campbell-steps", default_value_t = 11)]
    campbell_steps: usize,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct HilArgs {
    #[command(flatten)]
    run: PlantArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Kill the pair if it has not finished this long after the expected end, s.
    #[arg(long, default_value_t = 120.0)]
    grace: f64,
}

#[derive(clap::Args, Debug)]
struct SimArgs {
    /// Rig file (TOML).
    #[arg(long, default_value = "configs/rigs/zhang2023-rigid.toml")]
    rig: PathBuf,
    /// Controller file (TOML).
    #[arg(
        long = "ctrl",
        default_value = "configs/controllers/zhang2023-rigid.toml"
    )]
    ctrl: PathBuf,
    /// Plant time to run, s.
    #[arg(long, default_value_t = 2.0)]
    duration: f64,
    /// Exchange rate in Hz; overrides the rig file.
    #[arg(long = "rate")]
    rate_hz: Option<f64>,
    /// Trace CSV to write (every tick, every signal, with units); none if
    /// not given (the digest covers every row either way).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Base motion file (TOML); needs a finite-element rig.
    #[arg(long)]
    motion: Option<PathBuf>,
    /// Zero-phase low-pass of the displacement records before the
    /// peak-to-peak figures, Hz (the seed paper filtered at 5 Hz).
    #[arg(long = "lowpass-hz")]
    lowpass_hz: Option<f64>,
    /// Analyse the records from this time on, s (the paper's figures skip
    /// the start-up); default 2 s, or 0 for runs of 4 s or less.
    #[arg(long = "analyse-from-s")]
    analyse_from_s: Option<f64>,
    /// Write PNG plots (time traces, orbits) into this directory.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Switch the amplifiers off at this plant time, s (the controller goes
    /// Idle: zero coil references, no ENABLE): the rotor drops onto the
    /// touchdown bearings.
    #[arg(long = "drop-at")]
    drop_at_s: Option<f64>,
    /// Levitate from rest on the touchdown bearings at this plant time, s
    /// (the controller's jerk-limited lift-off ramp from where the rotor
    /// sits).
    #[arg(long = "liftoff-at")]
    liftoff_at_s: Option<f64>,
    /// Constant spin speed, r/min; overrides the rig file's [spin].
    #[arg(long = "speed-rpm")]
    speed_rpm: Option<f64>,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Hil(a) => hil(a),
        Cmd::Board(b) => return amb_cli::board_cmd::main(b),
        Cmd::Sim(a) => sim_cmd(a),
        Cmd::Modal(a) => modal_cmd(a),
        Cmd::Jitter(a) => jitter_cmd(a),
        Cmd::Sensitivity(a) => amb_cli::sensitivity::main(&a),
        Cmd::Lyapunov(a) => return amb_cli::dynamics::lyapunov_main(a),
        Cmd::Sweep(a) => return amb_cli::dynamics::sweep_main(*a),
        Cmd::CanLoad(a) => amb_cli::can::load_report(
            &amb_cli::resolve(&a.can_config),
            a.can_fd,
            a.rate,
            &a.timing,
        )
        .map(|v| {
            if a.json {
                print_json(&v, false);
            } else {
                println!(
                    "load {:.1} % (fits: {}), max rate {:.0} Hz",
                    v["load_percent"].as_f64().unwrap_or(f64::NAN),
                    v["fits"],
                    v["max_rate_hz"].as_f64().unwrap_or(f64::NAN)
                );
            }
        }),
        Cmd::Motion(MotionCmd::Plan { sample }) => {
            let mut input = String::new();
            let r = std::io::stdin()
                .read_to_string(&mut input)
                .map_err(anyhow::Error::from)
                .and_then(|_| amb_motion::plan_command(&input, sample).map_err(anyhow::Error::msg));
            r.map(|j| println!("{j}"))
        }
        Cmd::Motion(MotionCmd::Check { motion, platform }) => {
            match amb_config::platform::check_files(
                &amb_cli::resolve(&motion),
                &amb_cli::resolve(&platform),
            ) {
                Ok(report) => {
                    println!("{}", report.to_json());
                    if !report.feasible() {
                        return std::process::ExitCode::from(3);
                    }
                    Ok(())
                }
                Err(e) => Err(amb_cli::usage::refused(e)),
            }
        }
        Cmd::Plant(a) => {
            return amb_cli::exit_with("amb plant", amb_cli::run_plant_process(&a), false)
        }
        Cmd::Ctrl(a) => {
            return amb_cli::exit_with("amb ctrl", amb_cli::run_ctrl_process(&a), false)
        }
    };
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("amb: error: {e:#}");
            std::process::ExitCode::from(amb_cli::exit_code_of(&e))
        }
    }
}

fn human(v: &Value) {
    println!(
        "link {} mode {}: {} steps, levitated {}, late commands {}, rejected frames {}, digest {}",
        v["link"],
        v["mode"],
        v["steps"],
        v["levitated"],
        v["late_commands"],
        v["rejected_frames"],
        v["trace_digest"]
    );
    println!(
        "max |displacement| after 0.2 s, um: {}",
        v["max_abs_displacement_um"]
    );
    if v["mode"] == "realtime" {
        println!("wake-up latency us: {}", v["wakeup_latency_us"]);
        println!("sensor-to-command latency us: {}", v["loop_latency_us"]);
    }
}

fn sim_cmd(a: SimArgs) -> Result<()> {
    let common = CommonArgs {
        rig: a.rig,
        ctrl: a.ctrl,
        can_config: "configs/links/can.toml".into(),
        link: LinkKind::Inproc,
        iface: String::new(),
        can_fd: false,
        board: None,
        instance: String::new(),
        rate_hz: a.rate_hz,
        rt_priority: 0,
        cpu: None,
        busy_tail_us: 0,
        motion: a.motion.clone(),
        faults: Vec::new(),
    };
    if !(a.duration > 0.0 && a.duration <= 86_400.0) {
        refuse!(
            "--duration {} is out of range (allowed > 0 ..= 86400 s)",
            a.duration
        );
    }
    if let Some(f) = a.lowpass_hz {
        if !(f.is_finite() && f > 0.0) {
            refuse!(
                "--lowpass-hz {f} is out of range (allowed: > 0 Hz, below half the exchange rate)"
            );
        }
    }
    let from_s = a
        .analyse_from_s
        .unwrap_or(if a.duration > 4.0 { 2.0 } else { 0.0 });
    if !(from_s.is_finite() && from_s >= 0.0 && from_s < a.duration) {
        refuse!(
            "--analyse-from-s {from_s} is out of range (allowed 0 ..< --duration {})",
            a.duration
        );
    }
    for (flag, v) in [("--drop-at", a.drop_at_s), ("--liftoff-at", a.liftoff_at_s)] {
        if let Some(t) = v {
            if !(t.is_finite() && t >= 0.0 && t < a.duration) {
                refuse!(
                    "{flag} {t} is out of range (allowed 0 ..< --duration {})",
                    a.duration
                );
            }
        }
    }
    if let (Some(d), Some(l)) = (a.drop_at_s, a.liftoff_at_s) {
        if l <= d {
            refuse!("--liftoff-at {l} must come after --drop-at {d}");
        }
    }
    let mut rig = load_rig(&common)?;
    if let Some(rpm) = a.speed_rpm {
        if !(rpm.is_finite() && rpm.abs() <= 1e6) {
            refuse!("--speed-rpm {rpm} is out of range (allowed -1e6 ..= 1e6 r/min)");
        }
        rig.spin = amb_plant::SpinProfile {
            start_rpm: rpm,
            end_rpm: rpm,
            ramp_s: 0.0,
        };
    }
    if let Some(f) = a.lowpass_hz {
        if f >= 0.5 * rig.exchange_rate_hz {
            refuse!(
                "--lowpass-hz {f} is out of range (allowed: below half the exchange rate, {} Hz)",
                0.5 * rig.exchange_rate_hz
            );
        }
    }
    let mut ctrl = load_ctrl(&common, &rig)?;
    let mut plant = amb_cli::build_plant(&common, &rig)?;
    let steps = plant_loop_config(Mode::Lockstep, &rig, a.duration, 0)?.steps;
    let mut sink = TraceSink::new(levitation_check(&rig), a.out.as_deref())?;
    let mut series = amb_cli::analysis::Series::with_capacity(steps as usize);
    let tick_of = |t: Option<f64>| t.map(|t| (t * rig.exchange_rate_hz).round() as u64);
    let (drop_tick, lift_tick) = (tick_of(a.drop_at_s), tick_of(a.liftoff_at_s));
    let t0 = Instant::now();
    sim::run_direct_scripted(
        &mut plant,
        &mut ctrl,
        steps,
        &mut sink,
        |row| series.push(row),
        |k, c| {
            c.set_speed_rpm(amb_hil::ctrl_loop::spin_rpm(
                &rig.spin,
                k as u32,
                rig.period_s(),
            ));
            if Some(k) == drop_tick {
                c.disable();
            }
            if Some(k) == lift_tick {
                c.levitate();
            }
        },
    )?;
    let wall = t0.elapsed().as_secs_f64();
    let td = plant.touchdown();
    let touchdown = amb_cli::touchdown_json(&rig, &td);
    // Levitated again: back in Run and, over the last 0.1 s, within the
    // levitation band (half the TDB clearances) on every axis.
    let relevitated = a.liftoff_at_s.map(|_| {
        let band = levitation_check(&rig).band_m;
        let tail = ((0.1 * rig.exchange_rate_hz) as usize).min(series.t_s.len());
        ctrl.state() == amb_control::SupervisorState::Run
            && (0..amb_signals::AXES).all(|k| {
                let d = &series.disp_m[k];
                d[d.len() - tail..].iter().all(|x| x.abs() <= band[k])
            })
    });
    let t = sink.finish()?;
    let axes = series.axes(rig.period_s(), from_s, a.lowpass_hz)?;
    let plots = match &a.plot {
        Some(dir) => series.plot(dir, rig.period_s(), from_s, a.lowpass_hz, &rig.name)?,
        None => Vec::new(),
    };
    let v = json!({
        "rig": rig.name,
        "motion": a.motion,
        "steps": t.rows,
        "duration_s": steps as f64 * rig.period_s(),
        "trace": a.out,
        "trace_digest": t.digest,
        "levitated": t.levitated,
        "max_abs_displacement_um": summary::per_axis(&t.max_abs_displacement_um),
        "lowpass_hz": a.lowpass_hz,
        "analysed_from_s": from_s,
        "axes": axes,
        "plots": plots,
        "drop_at_s": a.drop_at_s,
        "liftoff_at_s": a.liftoff_at_s,
        "touchdown": touchdown,
        "relevitated": relevitated,
        "controller_state": format!("{:?}", ctrl.state()),
        "wall_s": wall,
        "realtime_factor": steps as f64 / rig.exchange_rate_hz / wall,
    });
    if a.json {
        print_json(&v, false);
    } else {
        println!(
            "{} steps in {wall:.3} s ({:.1}x real time), levitated {}, digest {}, trace {}",
            t.rows,
            v["realtime_factor"].as_f64().unwrap_or(0.0),
            t.levitated,
            t.digest,
            a.out
                .as_ref()
                .map_or("none".into(), |p| p.display().to_string())
        );
    }
    Ok(())
}

fn jitter_cmd(a: JitterArgs) -> Result<()> {
    if !(a.duration.is_finite() && a.duration > 0.0) {
        refuse!("--duration {} is out of range (allowed > 0 s)", a.duration);
    }
    let rig = load_rig(&a.common)?;
    load_ctrl(&a.common, &rig)?;
    amb_cli::build_plant(&a.common, &rig)?;
    if !(1..=100).contains(&a.rounds) {
        refuse!("--rounds {} is out of range (allowed 1 ..= 100)", a.rounds);
    }
    amb_cli::can::check_bus_load(&a.common, Mode::Realtime, rig.exchange_rate_hz)?;
    if a.common.link == LinkKind::Can {
        amb_cli::can::layout(&a.common)?;
    }
    let (pcpu, _) = amb_cli::pair_cpus(&a.common);
    let mut hil_args = common_args(&a.common, Mode::Realtime, "default");
    // `common_args` carries the mode for the children; `amb hil` sets it.
    if let Some(i) = hil_args.iter().position(|x| x == "--mode") {
        hil_args.drain(i..i + 2);
    }
    if let Some(c) = a.common.cpu {
        hil_args.extend(["--cpu".into(), c.to_string()]);
    }
    hil_args.extend(["--busy-tail-us".into(), a.common.busy_tail_us.to_string()]);
    let plan = jitter::JitterPlan {
        amb: std::env::current_exe().context("locating the amb executable")?,
        hil_args,
        rate_hz: rig.exchange_rate_hz,
        duration_s: a.duration,
        rounds: a.rounds,
        cyclictest: a.baseline == Some(Baseline::Cyclictest),
        priority: a.common.rt_priority,
        cpu: pcpu,
    };
    let (mut v, plant, base) = jitter::run(&plan)?;
    if let Some(p) = &a.plot {
        jitter::plot(
            p,
            &plant,
            base.as_ref(),
            &format!(
                "{} at {} Hz, {} s",
                a.common.link.as_str(),
                rig.exchange_rate_hz,
                a.duration
            ),
        )?;
        v["plot"] = json!(p);
    }
    v["cpu"] = json!(pcpu);
    if a.json {
        print_json(&v, false);
    } else {
        println!(
            "wake-up latency us {}; loop latency us {}; baseline {}; ratio of p99s {}",
            v["wakeup_latency_us"],
            v["loop_latency_us"],
            v["baseline"]["wakeup_latency_us"],
            v["wakeup_p99_ratio"]
        );
    }
    Ok(())
}

fn modal_cmd(a: ModalArgs) -> Result<()> {
    let rig_file = amb_cli::resolve(&a.rig);
    let rig = amb_config::load_rig(&rig_file)?;
    let Some(fx) = &rig.flexible else {
        refuse!(
            "{}: this rig has a rigid rotor ([rotor]); modal analysis needs a finite-element rotor ([shaft])",
            a.rig.display()
        );
    };
    let plant = amb_plant::FlexPlant::new(&rig)
        .map_err(|e| amb_config::rig_error(&rig_file.display().to_string(), &e))?;
    let mut model = fx.rotor.clone();
    model.stations_z_m.extend(rig.planes_z_m());
    let asm = model
        .assemble()
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.rig.display()))?;
    let ff = amb_rotor::free_free_modes(&asm);
    // The two rigid-body modes come first (~0 Hz).
    let bending: Vec<f64> = ff.freq_hz.iter().skip(2).take(a.modes).copied().collect();
    // Bending mode shapes: translation along the rotor, scaled to a largest
    // |x| of 1, and their values at the AMB and sensor planes (a sensor and
    // its actuator on opposite sides of a node see the mode with opposite
    // signs: non-collocation).
    let stations = [
        ("amb1", rig.radial_amb[0].z_m),
        ("amb2", rig.radial_amb[1].z_m),
        ("sensor1", rig.sensors.plane_z_m[0]),
        ("sensor2", rig.sensors.plane_z_m[1]),
    ];
    let shapes: Vec<Value> = (2..ff.freq_hz.len().min(a.modes + 2))
        .map(|m| {
            let x: Vec<f64> = (0..asm.node_z_m.len())
                .map(|i| ff.shapes[(2 * i, m)])
                .collect();
            let big = x.iter().fold(0.0f64, |b, v| b.max(v.abs())).max(1e-300);
            let x: Vec<f64> = x.iter().map(|v| v / big).collect();
            let at: serde_json::Map<String, Value> = stations
                .iter()
                .filter_map(|(n, z)| asm.node_at(*z).map(|i| (n.to_string(), json!(x[i]))))
                .collect();
            json!({"freq_hz": ff.freq_hz[m], "at": at, "x": x})
        })
        .collect();
    let mut v = json!({
        "rig": rig.name,
        "node_z_m": asm.node_z_m,
        "free_free_shapes": shapes,
        "mass_kg": asm.mass_kg,
        "length_m": asm.length_m,
        "center_of_mass_z_m": asm.center_of_mass_z_m,
        "diametral_inertia_kg_m2": asm.diametral_inertia_kg_m2,
        "polar_inertia_kg_m2": asm.polar_inertia_kg_m2,
        "nodes": asm.node_z_m.len(),
        "free_free_hz": bending,
        "reduced": {
            "modes_per_plane": plant.modal_dofs(),
            "max_freq_hz": fx.reduction_max_freq_hz,
            "frequencies_hz": plant.modal_frequencies_hz(),
        },
    });
    if let Some(c) = &a.ctrl {
        let p = amb_config::load_controller(&amb_cli::resolve(c), &rig)?;
        let mut supports = Vec::new();
        let mut stiff = Vec::new();
        for j in 0..2 {
            let amb = &rig.radial_amb[j];
            let m = amb_plant::force::MagnetAxis::new(
                amb.air_gap_m,
                amb.pole_area_m2,
                amb.turns_per_coil,
                amb.pole_angle_deg,
            );
            let ax = &p.axes[2 * j];
            let k =
                m.ki_n_per_a(ax.bias_current_a) * ax.kp_a_per_m - m.ks_n_per_m(ax.bias_current_a);
            let c = m.ki_n_per_a(ax.bias_current_a) * ax.kd_a_s_per_m;
            stiff.push(json!({"z_m": amb.z_m, "stiffness_n_per_m": k, "damping_n_s_per_m": c}));
            supports.push(amb_rotor::Support {
                z_m: amb.z_m,
                stiffness_n_per_m: k,
                damping_n_s_per_m: c,
            });
        }
        let sm = amb_rotor::supported_modes(&asm, &supports)
            .map_err(|e| anyhow::anyhow!("{}: {e}", a.rig.display()))?;
        v["supports"] = json!(stiff);
        v["supported_hz"] = json!(sm.freq_hz.iter().take(a.modes + 2).collect::<Vec<_>>());
        if a.campbell_max_rpm > 0.0 {
            let n = a.campbell_steps.max(2);
            let speeds: Vec<f64> = (0..n)
                .map(|i| {
                    a.campbell_max_rpm * i as f64 / (n - 1) as f64 * std::f64::consts::PI / 30.0
                })
                .collect();
            let cd = amb_rotor::campbell(&asm, &supports, &speeds, a.modes + 2)
                .map_err(|e| anyhow::anyhow!("{}: {e}", a.rig.display()))?;
            v["campbell"] = json!(cd
                .iter()
                .map(|p| json!({
                    "speed_rpm": p.speed_rad_s * 30.0 / std::f64::consts::PI,
                    "whirl_hz": p.whirl.iter().map(|w| w.0).collect::<Vec<_>>(),
                    "forward": p.whirl.iter().map(|w| w.1).collect::<Vec<_>>(),
                }))
                .collect::<Vec<_>>());
        }
    }
    if a.json {
        print_json(&v, false);
    } else {
        println!(
            "{}: {:.3} kg, {:.3} m, {} nodes; free-free bending Hz: {}",
            rig.name,
            asm.mass_kg,
            asm.length_m,
            asm.node_z_m.len(),
            v["free_free_hz"]
        );
        if let Some(s) = v.get("supported_hz") {
            println!("supported Hz (AMB stiffness ki kp - ks): {s}");
        }
        println!("reduced model: {} modes per plane", plant.modal_dofs());
    }
    Ok(())
}

fn hil(a: HilArgs) -> Result<()> {
    let v = match a.run.common.link {
        LinkKind::Inproc => hil_inproc(&a)?,
        _ => hil_two_processes(&a)?,
    };
    if a.json {
        print_json(&v, false);
    } else {
        human(&v);
    }
    let b = &v["plant"]["blow_up"];
    if !b.is_null() {
        eprintln!(
            "amb: error: the run stopped on a numerical blow-up at t = {} s (tick {}); the state before and at it is in the summary's plant.blow_up",
            b["time_s"], b["tick"]
        );
        std::process::exit(amb_cli::EXIT_BLOW_UP.into());
    }
    Ok(())
}

fn hil_inproc(a: &HilArgs) -> Result<Value> {
    amb_hil::signal::install();
    let rig = load_rig(&a.run.common)?;
    let ctrl = load_ctrl(&a.run.common, &rig)?;
    let mut plant = amb_cli::build_plant(&a.run.common, &rig)?;
    let mut pcfg = plant_loop_config(a.run.mode, &rig, a.run.duration, a.run.common.busy_tail_us)?;
    if let Some(b) = &a.run.common.board {
        // The board's rig, limits and resting start; no wire format here.
        let p = amb_cli::board::load(b)?;
        amb_cli::board::emulate(&p, &mut plant, &mut pcfg).map_err(anyhow::Error::msg)?;
    }
    amb_cli::check_faults(&a.run.common, a.run.duration)?;
    pcfg.faults = amb_hil::faults::plant_schedule(&a.run.common.faults, rig.period_s());
    let ccfg = amb_cli::ctrl_loop_config(a.run.mode, &rig, &ctrl);
    let sink = TraceSink::new(levitation_check(&rig), a.run.trace.as_deref())?;
    let (tx, rec) = Recorder::start(sink, (pcfg.steps as usize).clamp(1024, 1 << 17));
    let (pcpu, ccpu) = amb_cli::pair_cpus(&a.run.common);
    let rt = amb_cli::rt_setup_on(a.run.mode, &a.run.common, pcpu);
    let crt = amb_cli::rt_request(a.run.mode, &a.run.common, ccpu);
    let r = sim::run_inproc(&mut plant, ctrl, &pcfg, &ccfg, crt, &tx);
    let t = rec.finish()?;
    let (prep, crep, crt) = r.map_err(anyhow::Error::msg)?;
    let mut p = summary::plant(&prep, &t, &rt);
    p["touchdown_stats"] = amb_cli::touchdown_json(&rig, &plant.touchdown());
    let c = summary::ctrl(&crep, &amb_cli::rt_text(crt));
    let mut v = summary::merge("inproc", a.run.mode.as_str(), &p, &c);
    v["faults"] = summary::faults(&a.run.common.faults, rig.period_s(), &p, &[c]);
    Ok(v)
}

/// The command that starts process `role` (`plant` or `ctrl`): the
/// `amb-<role>` binary next to this one, or else this binary's own `<role>`
/// subcommand (the same code), so `cargo run --bin amb -- hil` works too.
fn process_command(role: &str) -> Result<Command> {
    let exe = std::env::current_exe().context("locating the amb executable")?;
    let sibling = exe.with_file_name(format!("amb-{role}"));
    Ok(if sibling.exists() {
        Command::new(sibling)
    } else {
        let mut c = Command::new(exe);
        c.arg(role);
        c
    })
}

fn common_args(c: &CommonArgs, mode: Mode, instance: &str) -> Vec<String> {
    let mut v = vec![
        "--rig".into(),
        c.rig.display().to_string(),
        "--ctrl".into(),
        c.ctrl.display().to_string(),
        "--can-config".into(),
        c.can_config.display().to_string(),
        "--link".into(),
        c.link.as_str().into(),
        "--iface".into(),
        c.iface.clone(),
        "--instance".into(),
        instance.into(),
        "--mode".into(),
        mode.as_str().into(),
        "--rt-priority".into(),
        c.rt_priority.to_string(),
    ];
    if c.can_fd {
        v.push("--can-fd".into());
    }
    if let Some(b) = &c.board {
        v.push("--board".into());
        v.push(b.display().to_string());
    }
    if let Some(m) = &c.motion {
        v.push("--motion".into());
        v.push(m.display().to_string());
    }
    if let Some(r) = c.rate_hz {
        v.push("--rate".into());
        v.push(r.to_string());
    }
    v
}

fn hil_two_processes(a: &HilArgs) -> Result<Value> {
    // Check the configs here first: one clear error instead of one per child.
    let rig = load_rig(&a.run.common)?;
    load_ctrl(&a.run.common, &rig)?;
    amb_cli::build_plant(&a.run.common, &rig)?;
    plant_loop_config(a.run.mode, &rig, a.run.duration, a.run.common.busy_tail_us)?;
    if a.run.common.link == LinkKind::Can {
        amb_cli::can::layout(&a.run.common)?;
    }
    amb_cli::exit_on_refusal(
        "amb",
        amb_cli::can::check_bus_load(&a.run.common, a.run.mode, rig.exchange_rate_hz),
    );
    amb_cli::exit_on_refusal("amb", amb_cli::check_faults(&a.run.common, a.run.duration));
    let faults = &a.run.common.faults;
    // A fresh instance per run unless one was asked for: two runs never collide.
    let instance = if a.run.common.instance == "default" {
        format!("hil-{}", std::process::id())
    } else {
        a.run.common.instance.clone()
    };
    let mut cargs = common_args(&a.run.common, a.run.mode, &instance);
    for f in faults {
        cargs.extend(["--fault".into(), f.to_string()]);
    }
    let mut pargs = cargs.clone();
    let (pcpu, ccpu) = amb_cli::pair_cpus(&a.run.common);
    if let Some(c) = pcpu {
        pargs.extend(["--cpu".into(), c.to_string()]);
    }
    if let Some(c) = ccpu {
        cargs.extend(["--cpu".into(), c.to_string()]);
    }
    pargs.extend(["--duration".into(), a.run.duration.to_string()]);
    pargs.extend([
        "--busy-tail-us".into(),
        a.run.common.busy_tail_us.to_string(),
    ]);
    if let Some(t) = &a.run.trace {
        pargs.extend(["--trace".into(), t.display().to_string()]);
    }
    if !a.run.miswire.is_empty() {
        pargs.extend(["--miswire".into(), a.run.miswire.join(",")]);
    }
    pargs.extend([
        "--handshake-timeout".into(),
        a.run.handshake_timeout_s.to_string(),
    ]);
    let spawn_ctrl = || -> Result<std::process::Child> {
        process_command("ctrl")?
            .args(&cargs)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .context("starting amb-ctrl")
    };
    let mut ctrls = vec![spawn_ctrl()?];
    pargs.extend(["--ctrl-pid".into(), ctrls[0].id().to_string()]);
    let mut plant = match process_command("plant")?
        .args(&pargs)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
    {
        Ok(p) => p,
        Err(e) => {
            let _ = ctrls[0].kill();
            return Err(e).context("starting amb-plant");
        }
    };
    // The plant's stdout, line by line: fault events while it runs, the
    // summary last.
    let (line_tx, line_rx) = std::sync::mpsc::channel::<String>();
    let pout = plant.stdout.take();
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut summary = String::new();
        if let Some(o) = pout {
            for line in std::io::BufReader::new(o).lines().map_while(|l| l.ok()) {
                if line.starts_with("{\"event\"") {
                    let _ = line_tx.send(line);
                } else {
                    summary.push_str(&line);
                    summary.push('\n');
                }
            }
        }
        summary
    });
    let mut pstdin = plant.stdin.take();
    let kills = faults
        .iter()
        .filter(|f| f.kind == FaultKind::KillCtrl)
        .count();
    let limit = Duration::from_secs_f64(a.run.duration * 20.0 + a.grace);
    let start = Instant::now();
    let mut pdone = None;
    let mut cdone: Vec<Option<std::process::ExitStatus>> = vec![None];
    let term = |c: &std::process::Child| {
        // SAFETY: kill(2) on a child's pid; SIGTERM lets it flush its records.
        unsafe {
            libc::kill(c.id() as i32, libc::SIGTERM);
        }
    };
    let killed_by_fault = |st: &std::process::ExitStatus, i: usize| {
        use std::os::unix::process::ExitStatusExt;
        i < kills && st.signal() == Some(libc::SIGKILL)
    };
    let mut terminated = false;
    // SIGINT / SIGTERM to `amb hil`: passed on to the plant, which ends the
    // run (END to the controller), flushes its trace and prints its summary.
    amb_hil::signal::install();
    loop {
        if amb_hil::signal::stop_requested() && !terminated && pdone.is_none() {
            term(&plant);
            terminated = true;
        }
        while let Ok(ev) = line_rx.try_recv() {
            if ev.contains("\"restart-ctrl\"") {
                let c = spawn_ctrl()?;
                if let Some(w) = pstdin.as_mut() {
                    use std::io::Write;
                    let _ = writeln!(w, "ctrl-pid {}", c.id());
                    let _ = w.flush();
                }
                ctrls.push(c);
                cdone.push(None);
            }
        }
        if pdone.is_none() {
            pdone = plant.try_wait()?;
        }
        for (i, c) in ctrls.iter_mut().enumerate() {
            if cdone[i].is_none() {
                cdone[i] = c.try_wait()?;
            }
        }
        let ctrl_failed = cdone
            .iter()
            .enumerate()
            .any(|(i, st)| st.is_some_and(|st| !st.success() && !killed_by_fault(&st, i)));
        // A child that failed leaves its peer waiting for it: stop the peer
        // (the plant with SIGTERM, so that it still writes its trace).
        if pdone.is_some_and(|st| !st.success()) {
            for (i, c) in ctrls.iter_mut().enumerate() {
                if cdone[i].is_none() {
                    let _ = c.kill();
                }
            }
        }
        if ctrl_failed && pdone.is_none() && !terminated {
            term(&plant);
            terminated = true;
        }
        if pdone.is_some() && cdone.iter().all(|d| d.is_some()) {
            break;
        }
        if start.elapsed() > limit {
            let _ = plant.kill();
            for c in ctrls.iter_mut() {
                let _ = c.kill();
            }
            bail!(
                "the plant/controller pair did not finish within {:.0} s: killed",
                limit.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(pstdin);
    let pout = reader.join().unwrap_or_default();
    let read = |c: &mut std::process::Child| -> String {
        let mut s = String::new();
        if let Some(mut o) = c.stdout.take() {
            let _ = o.read_to_string(&mut s);
        }
        s
    };
    let couts: Vec<String> = ctrls.iter_mut().map(read).collect();
    let ps = pdone.unwrap();
    let blown = ps.code() == Some(amb_cli::EXIT_BLOW_UP.into());
    let bad_ctrl = cdone
        .iter()
        .enumerate()
        .find(|(i, st)| st.is_some_and(|st| !st.success() && !killed_by_fault(&st, *i)));
    if (!ps.success() && !blown) || bad_ctrl.is_some() {
        let cs = bad_ctrl.and_then(|(_, s)| *s).or(cdone[0]).unwrap();
        bail!("plant exited with {ps}, controller with {cs} (their messages are above)");
    }
    let last_json = |s: &str, who: &str| -> Result<Value> {
        let line = s
            .lines()
            .rev()
            .find(|l| l.trim_start().starts_with('{'))
            .unwrap_or("");
        serde_json::from_str(line).with_context(|| format!("{who} printed no JSON summary: {s:?}"))
    };
    let p = last_json(&pout, "amb-plant")?;
    // Controllers killed by a fault print no summary.
    let cs: Vec<Value> = couts
        .iter()
        .enumerate()
        .filter(|(i, _)| !cdone[*i].is_some_and(|st| killed_by_fault(&st, *i)))
        .map(|(_, o)| last_json(o, "amb-ctrl"))
        .collect::<Result<_>>()?;
    let board = a
        .run
        .common
        .board
        .as_deref()
        .map(amb_cli::board::load)
        .transpose()?;
    let fd = a.run.common.can_fd || board.as_ref().is_some_and(|p| p.layout.fd);
    let link = if a.run.common.link == LinkKind::Can && fd {
        "canfd"
    } else {
        a.run.common.link.as_str()
    };
    let null = Value::Null;
    let c = cs.last().unwrap_or(&null);
    let mut v = summary::merge(link, a.run.mode.as_str(), &p, c);
    v["instance"] = json!(instance);
    v["faults"] = summary::faults(faults, rig.period_s(), &p, &cs);
    v["ctrl_processes"] = json!(ctrls.len());
    if ctrls.len() > 1 {
        v["ctrls"] = json!(cs);
    }
    if blown {
        v["blow_up"] = p["blow_up"].clone();
    }
    if board.is_some() {
        v["board"] = p["board"].clone();
        v["ctrl_board"] = c["board"].clone();
    }
    Ok(v)
}
