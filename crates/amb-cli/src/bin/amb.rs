//! `amb`: the rig's front door. Every subcommand parses its arguments,
//! calls a library and prints; `amb --help` lists the exit codes
//! ([`amb_launch::ExitKind`]).
use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};
use serde_json::Value;

use amb_cli::{print_json, CtrlArgs, PlantArgs};
use amb_launch::jitter::JitterSpec;
use amb_launch::pair::PairSpec;
use amb_launch::sim::SimSpec;
use amb_launch::{ExitKind, LaunchError};

/// AMB hardware-in-the-loop rig.
#[derive(Parser, Debug)]
#[command(version, about, propagate_version = true, after_help = amb_launch::exit_code_table())]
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
    /// Drop test: levitate at speed, trip, record the fall and coast-down on the touchdown bearings; report contact, energy, heat and whirl.
    Drop(DropArgs),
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
    /// The instrument panel: a web page with the orbits, traces, spectrum,
    /// histograms, counters, event log, tuning and drop-log trigger of a
    /// running rig (--instance), or the playback of a recording (--file);
    /// Prometheus metrics at /metrics.
    Panel(amb_cli::panel::PanelArgs),
    /// Tune the running controller of an instance: KEY=VALUE ... (keys of
    /// the controller file, e.g. axis.x1.kp_a_per_m=12000), checked against
    /// the file's ranges (refused: exit 2, nothing changed); --save FILE
    /// writes the live set as a controller file; alone, lists it.
    Tune(amb_cli::panel::TuneArgs),
    /// The A2L (ASAM MCD-2 MC) of the controller's XCP slave for a rig,
    /// controller file and --xcp endpoint: every measurement and
    /// characteristic with address, type, unit and limits (for CANape,
    /// INCA, pyxcp).
    A2l(A2lArgs),
}

#[derive(clap::Args, Debug)]
struct A2lArgs {
    #[command(flatten)]
    common: amb_launch::args::CommonArgs,
    /// Write the A2L to this file (else stdout).
    #[arg(long, short = 'o', value_name = "FILE.a2l")]
    out: Option<PathBuf>,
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
    /// Also count an XCP DAQ list of these measurements (the A2L's names,
    /// comma-separated, e.g. `tick,sensor_x1_counts,sensor_y1_counts`) on
    /// the link file's `[xcp]` slave id.
    #[arg(long = "xcp-daq", value_name = "NAME,...", value_delimiter = ',')]
    xcp_daq: Vec<String>,
    /// The DAQ list's event: `loop_tick` (every sample) or `loop_tick_10`.
    #[arg(long = "xcp-event", default_value = "loop_tick", requires = "xcp_daq")]
    xcp_event: String,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct JitterArgs {
    #[command(flatten)]
    spec: JitterSpec,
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
    /// Exit code 0 feasible, 4 infeasible.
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
struct DropArgs {
    #[command(flatten)]
    spec: amb_launch::drop::DropSpec,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct SimArgs {
    #[command(flatten)]
    spec: SimSpec,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Hil(a) => return hil(a),
        Cmd::Board(b) => return amb_cli::board_cmd::main(b),
        Cmd::Sim(a) => sim_cmd(a),
        Cmd::Drop(a) => return drop_cmd(a),
        Cmd::Modal(a) => modal_cmd(a),
        Cmd::Jitter(a) => jitter_cmd(a),
        Cmd::Sensitivity(a) => amb_cli::sensitivity::main(&a),
        Cmd::Lyapunov(a) => return amb_cli::dynamics::lyapunov_main(a),
        Cmd::Sweep(a) => return amb_cli::dynamics::sweep_main(*a),
        Cmd::CanLoad(a) => return can_load(a),
        Cmd::Panel(a) => return amb_cli::panel::panel_main(&a),
        Cmd::Tune(a) => return amb_cli::panel::tune_main(&a),
        Cmd::A2l(a) => a2l_cmd(a),
        Cmd::Motion(MotionCmd::Plan { sample }) => {
            use amb_motion::PlanCommandErrorKind as K;
            let mut input = String::new();
            if let Err(e) = std::io::stdin().read_to_string(&mut input) {
                // not UTF-8 (or unreadable): bad input like malformed JSON
                eprintln!("amb: error: input is not readable text: {e}");
                return ExitCode::from(ExitKind::BadInput.code());
            }
            match amb_motion::plan_command(&input, sample) {
                Ok(j) => {
                    println!("{j}");
                    Ok(())
                }
                Err(e) => {
                    eprintln!("amb: error: {e}");
                    let kind = match e.kind() {
                        K::NoPlan => ExitKind::Infeasible,
                        _ => ExitKind::BadInput,
                    };
                    return ExitCode::from(kind.code());
                }
            }
        }
        Cmd::Motion(MotionCmd::Check { motion, platform }) => {
            match amb_config::platform::check_files(
                &amb_cli::resolve(&motion),
                &amb_cli::resolve(&platform),
            ) {
                Ok(report) => {
                    println!("{}", report.to_json());
                    if !report.feasible() {
                        return ExitCode::from(ExitKind::Infeasible.code());
                    }
                    Ok(())
                }
                Err(e) => Err(amb_cli::usage::refused(e)),
            }
        }
        Cmd::Plant(a) => {
            let r = amb_launch::process::run_plant_process(&a);
            return amb_cli::exit_with("amb plant", r, false);
        }
        Cmd::Ctrl(a) => {
            let r = amb_launch::process::run_ctrl_process(&a);
            return amb_cli::exit_with("amb ctrl", r, false);
        }
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("amb: error: {e:#}");
            ExitCode::from(amb_cli::exit_code_of(&e))
        }
    }
}

fn can_load(a: CanLoadArgs) -> ExitCode {
    let file = amb_cli::resolve(&a.can_config);
    let xcp = (!a.xcp_daq.is_empty()).then(|| amb_board::bus_load::XcpDaqSpec {
        measurements: a.xcp_daq.clone(),
        event: a.xcp_event.clone(),
    });
    let v = match amb_board::bus_load::load_report(
        &file,
        a.can_fd,
        a.rate,
        &a.timing.plain(),
        xcp.as_ref(),
    ) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("amb: error: {e}");
            return ExitCode::from(amb_cli::board_cmd::exit_code(e.kind()));
        }
    };
    report(&v, a.json, |v| {
        let pct = |k: &Value| k.as_f64().unwrap_or(f64::NAN);
        if v["xcp"].is_null() {
            println!(
                "load {:.1} % (fits: {}), max rate {:.0} Hz",
                pct(&v["load_percent"]),
                v["fits"],
                pct(&v["max_rate_hz"])
            );
        } else {
            println!(
                "loop load {:.1} %, max rate {:.0} Hz without XCP",
                pct(&v["load_percent"]),
                pct(&v["max_rate_hz"])
            );
            println!(
                "with the XCP DAQ list: {} DTO frame(s) per sample at {:.0} Hz, XCP {:.1} %, total {:.1} % (fits: {})",
                v["xcp"]["dto_frames_per_sample"],
                pct(&v["xcp"]["samples_per_s"]),
                pct(&v["xcp"]["load_percent"]),
                pct(&v["total_load_percent"]),
                v["fits"]
            );
        }
        if let Some(r) = v["refusal"].as_str() {
            println!("a real-time run is refused: {r}");
        }
    });
    ExitCode::SUCCESS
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

fn hil(a: HilArgs) -> ExitCode {
    let spec = PairSpec {
        run: a.run,
        grace_s: a.grace,
    };
    let v = match amb_launch::pair::run(&spec) {
        Ok(v) => v,
        Err(e) => return fail(&e),
    };
    report(&v, a.json, human);
    match amb_launch::pair::verdict(&spec, &v) {
        Some((kind, why)) => {
            amb_cli::say!("amb: error: {why}");
            ExitCode::from(kind.code())
        }
        None => ExitCode::SUCCESS,
    }
}

/// Prints a summary: one JSON line with `--json`, else the readable lines
/// of `human`.
fn report(v: &Value, json: bool, human: impl FnOnce(&Value)) {
    if json {
        print_json(v, false);
    } else {
        human(v);
    }
}

/// Prints a launcher error and returns its exit code.
fn fail(e: &LaunchError) -> ExitCode {
    eprintln!("amb: error: {e}");
    ExitCode::from(e.kind().code())
}

fn sim_cmd(a: SimArgs) -> Result<()> {
    let v = amb_launch::sim::run(&a.spec)?;
    report(&v, a.json, |v| {
        println!(
            "{} steps in {:.3} s ({:.1}x real time), levitated {}, digest {}, trace {}",
            v["steps"],
            v["wall_s"].as_f64().unwrap_or(0.0),
            v["realtime_factor"].as_f64().unwrap_or(0.0),
            v["levitated"],
            v["trace_digest"].as_str().unwrap_or(""),
            a.spec
                .out
                .as_ref()
                .map_or("none".into(), |p| p.display().to_string())
        )
    });
    Ok(())
}

/// `amb drop`: exit 1 when the energy balance does not close to its
/// tolerance (the report is printed either way).
fn drop_cmd(a: DropArgs) -> ExitCode {
    let v = match amb_launch::drop::run(&a.spec) {
        Ok(v) => v,
        Err(e) => return fail(&e),
    };
    if !v["campaign_out"].is_null() {
        report(&v, a.json, |v| {
            println!(
                "{} drops in {:.1} s -> {}",
                v["points"],
                v["wall_s"].as_f64().unwrap_or(0.0),
                v["campaign_out"].as_str().unwrap_or("")
            )
        });
        return ExitCode::SUCCESS;
    }
    report(&v, a.json, |v| {
        let w = |j: usize| {
            let b = &v["bearings"][j];
            format!(
                "TDB{}: peak {:.1} N, {:.2} um, {:.3} J, {:.2} degC, whirl {} {:.2} Hz (ratio {:.3})",
                j + 1,
                b["peak_contact_force_n"].as_f64().unwrap_or(f64::NAN),
                b["peak_penetration_um"].as_f64().unwrap_or(f64::NAN),
                b["dissipated_j"].as_f64().unwrap_or(f64::NAN),
                b["peak_race_temperature_c"].as_f64().unwrap_or(f64::NAN),
                b["whirl"]["direction"].as_str().unwrap_or("none"),
                b["whirl"]["frequency_hz"].as_f64().unwrap_or(f64::NAN),
                b["whirl"]["frequency_ratio"].as_f64().unwrap_or(f64::NAN),
            )
        };
        println!(
            "drop at {} r/min ({} trip): {} steps; time to rest {}; {}; {}; energy balance residual {:.2e} of the throughput ({})",
            v["speed_rpm"],
            v["trip"].as_str().unwrap_or(""),
            v["steps"],
            v["time_to_rest_s"].as_f64().map_or("not reached".into(), |t| format!("{t:.3} s")),
            w(0),
            w(1),
            v["energy"]["relative_residual"].as_f64().unwrap_or(f64::NAN),
            if v["energy"]["closes"] == true { "closes" } else { "DOES NOT CLOSE" },
        )
    });
    if !v["blow_up"].is_null() {
        eprintln!(
            "amb: error: the plant blew up at t = {} s ({} past the air gap): the drop stopped there; the report covers the record up to it",
            v["blow_up"]["time_s"], v["blow_up"]["axis"]
        );
        ExitCode::from(amb_launch::ExitKind::BlowUp.code())
    } else if v["energy"]["closes"] == true {
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "amb: the energy balance does not close: residual {} of the throughput, tolerance {}",
            v["energy"]["relative_residual"], v["energy"]["tolerance"]
        );
        ExitCode::from(amb_launch::ExitKind::CriteriaFailed.code())
    }
}

fn jitter_cmd(a: JitterArgs) -> Result<()> {
    let amb =
        std::env::current_exe().map_err(|e| LaunchError::io("locating the amb executable", e))?;
    let v = amb_launch::jitter::run(&a.spec, &amb)?;
    report(&v, a.json, |v| {
        println!(
            "wake-up latency us {}; loop latency us {}; baseline {}; ratio of p99s {}",
            v["wakeup_latency_us"],
            v["loop_latency_us"],
            v["baseline"]["wakeup_latency_us"],
            v["wakeup_p99_ratio"]
        );
        let p = &v["panel"];
        if p.is_object() {
            let within = |b: &serde_json::Value| if b == true { "within" } else { "OUTSIDE" };
            println!(
                "panel ({}): without: wake-up p99 us {} late {}; with: wake-up p99 us {} late {} clients {}; median with p99 {} us, {} the spread without {}; median with late {}, {} the spread without {}",
                p["browser"].as_str().unwrap_or(""),
                p["without"]["wakeup_p99_us"],
                p["without"]["late_commands"],
                p["with"]["wakeup_p99_us"],
                p["with"]["late_commands"],
                p["with"]["clients"],
                p["median_with_p99_us"],
                within(&p["p99_within_spread"]),
                p["spread_without_p99_us"],
                p["median_with_late"],
                within(&p["late_within_spread"]),
                p["spread_without_late"],
            );
        }
    });
    Ok(())
}

fn modal_cmd(a: ModalArgs) -> Result<()> {
    use amb_hil::modal::{ModalErrorKind, ModalModel};
    let refuse_input = |e: amb_hil::modal::ModalError| match e.kind() {
        ModalErrorKind::Input => amb_cli::usage::refused(e),
        ModalErrorKind::Failed => anyhow::Error::msg(e.to_string()),
    };
    let rig_file = amb_cli::resolve(&a.rig);
    let rig = amb_config::load_rig(&rig_file)?;
    let model = ModalModel::new(
        &rig,
        &a.rig.display().to_string(),
        &rig_file.display().to_string(),
    )
    .map_err(refuse_input)?;
    let mut r = model.free_free(a.modes);
    if let Some(c) = &a.ctrl {
        let p = amb_config::load_controller(&amb_cli::resolve(c), &rig)?;
        model
            .add_supported(&mut r, &p, a.modes, a.campbell_max_rpm, a.campbell_steps)
            .map_err(refuse_input)?;
    }
    let v = serde_json::to_value(&r)?;
    report(&v, a.json, |v| {
        println!(
            "{}: {:.3} kg, {:.3} m, {} nodes; free-free bending Hz: {}",
            r.rig, r.mass_kg, r.length_m, r.nodes, v["free_free_hz"]
        );
        if let Some(s) = v.get("supported_hz") {
            println!("supported Hz (AMB stiffness ki kp - ks): {s}");
        }
        println!(
            "reduced model: {} modes per plane",
            r.reduced.modes_per_plane
        );
    });
    Ok(())
}

fn a2l_cmd(a: A2lArgs) -> Result<()> {
    let text = amb_launch::live::a2l_of(&a.common)?;
    match &a.out {
        Some(p) => std::fs::write(p, text)
            .map_err(|e| amb_launch::LaunchError::io(format!("writing {}", p.display()), e).into()),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}
