//! `amb drop`: a drop test as AMB engineers run one. The rotor levitates
//! at the test speed, held there by the speed drive; at the trip the
//! amplifiers, the controller or a sensor fail and the drive is switched
//! off; the rotor falls onto its touchdown bearings and coasts down on
//! them. Every tick is recorded until the spin falls below the rest speed
//! or the time limit; the report gives per bearing the peak contact force
//! and penetration, the energy dissipated, the peak race temperature and
//! the whirl (forward or backward, its frequency and ratio, from the orbit
//! and its two-sided spectrum), the time to rest, and the energy balance.
//!
//! The spin is a state of the plant from the start ([`amb_plant::spin`]):
//! the rig file's `[drive]` table gives the drag and, when its kind is
//! `"speed"`, the drive's gains; otherwise a speed drive of 5 Hz bandwidth
//! holds the test speed until the trip. The rotor starts at the test speed
//! (the spin-up is not simulated: it adds levitated running that changes
//! nothing at the trip).
use std::f64::consts::PI;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use serde_json::{json, Value};

use amb_control::Controller;
use amb_dynamics::whirl::{whirl, Whirl};
use amb_plant::spin::{SpinDrive, SpinDynamics};
use amb_plant::{Plant, PlantModel, RigParams};
use amb_signals::{CurrentCommand, SensorSample};

use crate::args::{CommonArgs, LinkKind, RigFiles};
use crate::{refuse, setup, LaunchError, Result};

/// What fails at the trip.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Trip {
    /// The amplifiers' bridges open: the coil currents decay on L/R.
    Amplifiers,
    /// The controller stops answering: the plant's command watchdog
    /// switches the amplifiers off after `command_watchdog_periods`.
    Controller,
    /// Sensor x1's reading goes to the rail (a broken cable): the
    /// controller's displacement trip sends it to Fault, zero currents.
    Sensor,
}

/// What `amb drop` runs.
#[derive(Args, Clone, Debug)]
pub struct DropSpec {
    /// The rig and controller files.
    #[command(flatten)]
    pub files: RigFiles,
    /// Test speed, r/min (the rotor spins at it until the trip); 0 ..= 1e6.
    /// Needed unless `--speeds` runs a campaign.
    #[arg(long = "speed", required_unless_present = "speeds")]
    pub speed_rpm: Option<f64>,
    /// What fails at the trip.
    #[arg(long, value_enum, default_value_t = Trip::Amplifiers)]
    pub trip: Trip,
    /// Plant time of the trip, s (levitated at speed before it); 0.01 ..= 60.
    #[arg(long = "trip-at", default_value_t = 0.2)]
    pub trip_at_s: f64,
    /// Friction coefficient rotor/race; overrides the rig file's
    /// `touchdown.friction_coefficient`; 0 ..= 1.
    #[arg(long = "friction")]
    pub friction: Option<f64>,
    /// Polar inertia of each touchdown bearing's race as the rotor sees it
    /// (inner race, balls, cage), kg m^2; overrides the rig file's
    /// `touchdown.race_inertia_kg_m2`; 0 ..= 10 (0: a bushing, no race).
    #[arg(long = "race-inertia")]
    pub race_inertia_kg_m2: Option<f64>,
    /// Time limit after the trip, s; > 0 ..= 1000 (the record keeps 136
    /// bytes per tick: 1.4 MB per second at 10 kHz).
    #[arg(long = "max-time", default_value_t = 10.0)]
    pub max_time_s: f64,
    /// The rotor is at rest below this speed, r/min; default 1 % of
    /// `--speed`.
    #[arg(long = "rest-rpm")]
    pub rest_rpm: Option<f64>,
    /// Length of the whirl analysis window, s, from 0.05 s after the first
    /// contact (shorter if the record ends first); > 0.
    #[arg(long = "whirl-window", default_value_t = 0.5)]
    pub whirl_window_s: f64,
    /// The energy balance must close to this fraction of the energy that
    /// went through the run (exit 1 if it does not).
    #[arg(long = "balance-tolerance", default_value_t = 1e-3)]
    pub balance_tolerance: f64,
    /// Record CSV to write (every tick, with units).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record MDF4 to write (the panel's recording format; asammdf reads
    /// it).
    #[arg(long)]
    pub mdf: Option<PathBuf>,
    /// Write PNG plots (orbit in the clearance circle, speeds,
    /// temperatures; for a campaign the whirl map) into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Campaign: the speeds, `FROM:TO:N` r/min (N values, evenly spaced),
    /// each dropped at every `--frictions` value; writes `--campaign-out`
    /// (the `amb sweep` file format: shards merge with `amb sweep merge`).
    #[arg(long, requires_all = ["frictions", "campaign_out"])]
    pub speeds: Option<String>,
    /// Campaign: the friction coefficients, `FROM:TO:M`.
    #[arg(long, requires = "speeds")]
    pub frictions: Option<String>,
    /// Campaign: the file to write (`amb-sweep/1`).
    #[arg(long = "campaign-out", requires = "speeds")]
    pub campaign_out: Option<PathBuf>,
    /// Campaign: run only shard I of N (0-based, e.g. 3/8); default from
    /// the environment (SLURM array task, Kubernetes Indexed Job with
    /// AMB_SHARD_COUNT), else every point.
    #[arg(long, requires = "speeds")]
    pub shard: Option<String>,
    /// Campaign: worker threads (0: every core).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
}

/// One recorded column: name, unit, value of a row.
struct Column {
    name: &'static str,
    unit: &'static str,
}

/// The record's columns, in order (CSV header, MDF channels).
const COLUMNS: [Column; 17] = [
    Column {
        name: "time",
        unit: "s",
    },
    Column {
        name: "spin_speed",
        unit: "rpm",
    },
    Column {
        name: "x_tdb1",
        unit: "m",
    },
    Column {
        name: "y_tdb1",
        unit: "m",
    },
    Column {
        name: "x_tdb2",
        unit: "m",
    },
    Column {
        name: "y_tdb2",
        unit: "m",
    },
    Column {
        name: "normal_force_tdb1",
        unit: "N",
    },
    Column {
        name: "normal_force_tdb2",
        unit: "N",
    },
    Column {
        name: "race_speed_tdb1",
        unit: "rpm",
    },
    Column {
        name: "race_speed_tdb2",
        unit: "rpm",
    },
    Column {
        name: "race_temperature_tdb1",
        unit: "degC",
    },
    Column {
        name: "race_temperature_tdb2",
        unit: "degC",
    },
    Column {
        name: "dissipated_tdb1",
        unit: "J",
    },
    Column {
        name: "dissipated_tdb2",
        unit: "J",
    },
    Column {
        name: "stored_energy",
        unit: "J",
    },
    Column {
        name: "balance_residual",
        unit: "J",
    },
    Column {
        name: "amplifiers_off",
        unit: "",
    },
];

/// The record: one `Vec` per column.
struct Record {
    cols: Vec<Vec<f64>>,
}

impl Record {
    fn with_capacity(n: usize) -> Self {
        Record {
            cols: (0..COLUMNS.len()).map(|_| Vec::with_capacity(n)).collect(),
        }
    }

    fn push(&mut self, row: [f64; COLUMNS.len()]) {
        for (c, v) in self.cols.iter_mut().zip(row) {
            c.push(v);
        }
    }

    fn len(&self) -> usize {
        self.cols[0].len()
    }

    fn col(&self, name: &str) -> &[f64] {
        let k = COLUMNS
            .iter()
            .position(|c| c.name == name)
            .expect("a column");
        &self.cols[k]
    }
}

impl DropSpec {
    fn common(&self) -> CommonArgs {
        CommonArgs {
            files: self.files.clone(),
            link: LinkKind::Inproc,
            rt_priority: 0,
            ..Default::default()
        }
    }

    fn check(&self) -> Result<()> {
        let Some(s) = self.speed_rpm else {
            refuse!("--speed is needed (or --speeds for a campaign)");
        };
        if !(s.is_finite() && (0.0..=1e6).contains(&s)) {
            refuse!("--speed {s} is out of range (allowed 0 ..= 1e6 r/min)");
        }
        let t = self.trip_at_s;
        if !(t.is_finite() && (0.01..=60.0).contains(&t)) {
            refuse!("--trip-at {t} is out of range (allowed 0.01 ..= 60 s)");
        }
        if let Some(mu) = self.friction {
            if !(mu.is_finite() && (0.0..=1.0).contains(&mu)) {
                refuse!("--friction {mu} is out of range (allowed 0 ..= 1)");
            }
        }
        if let Some(j) = self.race_inertia_kg_m2 {
            if !(j.is_finite() && (0.0..=10.0).contains(&j)) {
                refuse!("--race-inertia {j} is out of range (allowed 0 ..= 10 kg m^2)");
            }
        }
        let m = self.max_time_s;
        if !(m.is_finite() && m > 0.0 && m <= 1000.0) {
            refuse!("--max-time {m} is out of range (allowed > 0 ..= 1000 s)");
        }
        if let Some(r) = self.rest_rpm {
            if !(r.is_finite() && r >= 0.0 && r < s) {
                refuse!("--rest-rpm {r} is out of range (allowed 0 ..< --speed {s} r/min)");
            }
        }
        let w = self.whirl_window_s;
        if !(w.is_finite() && w > 0.0) {
            refuse!("--whirl-window {w} is out of range (allowed > 0 s)");
        }
        let b = self.balance_tolerance;
        if !(b.is_finite() && b > 0.0 && b < 1.0) {
            refuse!("--balance-tolerance {b} is out of range (allowed > 0 ..< 1)");
        }
        Ok(())
    }
}

/// The drive that holds the test speed until the trip: the rig file's
/// speed drive at `rpm`, or one of 5 Hz bandwidth (`kp = 2 pi 5 Hz Ip`,
/// `ki = kp 2 pi 0.5 Hz`) with the largest torque limit.
fn holding_drive(rig: &RigParams, ip_kg_m2: f64, rpm: f64) -> SpinDrive {
    match rig.spin_dynamics.drive {
        SpinDrive::Speed {
            kp_n_m_s_per_rad,
            ki_n_m_per_rad,
            torque_limit_n_m,
            ..
        } => SpinDrive::Speed {
            speed_rpm: rpm,
            kp_n_m_s_per_rad,
            ki_n_m_per_rad,
            torque_limit_n_m,
        },
        _ => {
            let kp = 2.0 * PI * 5.0 * ip_kg_m2;
            SpinDrive::Speed {
                speed_rpm: rpm,
                kp_n_m_s_per_rad: kp,
                ki_n_m_per_rad: kp * 2.0 * PI * 0.5,
                torque_limit_n_m: 1e4,
            }
        }
    }
}

/// Runs `spec`: one drop and its report (module docs), or a campaign
/// ([`campaign`]) when `--speeds` is given.
pub fn run(spec: &DropSpec) -> Result<Value> {
    if spec.speeds.is_some() {
        return campaign(spec);
    }
    run_one(spec)
}

/// One drop.
fn run_one(spec: &DropSpec) -> Result<Value> {
    spec.check()?;
    let speed_rpm = spec.speed_rpm.expect("check() requires it");
    let common = spec.common();
    let mut rig = setup::load_rig(&common)?;
    if let Some(mu) = spec.friction {
        rig.touchdown.contact.friction_coefficient = mu;
    }
    if let Some(j) = spec.race_inertia_kg_m2 {
        rig.touchdown.contact.race_inertia_kg_m2 = j;
    }
    rig.spin = amb_plant::SpinProfile {
        start_rpm: speed_rpm,
        end_rpm: speed_rpm,
        ramp_s: 0.0,
    };
    let ip = rig.rotor.polar_inertia_kg_m2;
    rig.spin_dynamics = SpinDynamics {
        drive: holding_drive(&rig, ip, speed_rpm),
        ..rig.spin_dynamics
    };
    let params = setup::load_ctrl_params(&common, &rig)?;
    let mut ctrl = Controller::<f64>::build(&params)
        .map_err(|e| LaunchError::Refused(format!("{}: {e}", spec.files.ctrl.display())))?;
    let mut plant = setup::build_plant(&common, &rig)?;
    let rate = rig.exchange_rate_hz;
    let trip_tick = (spec.trip_at_s * rate).round() as u64;
    let limit_tick = trip_tick + (spec.max_time_s * rate).round() as u64;
    let rest_rad_s = spec.rest_rpm.unwrap_or(0.01 * speed_rpm) * PI / 30.0;
    // Room for 10 s; a longer coast-down grows the record.
    let mut rec =
        Record::with_capacity((limit_tick + 1).min((10.0 * rate) as u64 + trip_tick) as usize);
    let t0 = Instant::now();
    let watchdog = rig.amplifier.command_watchdog_periods as u64;
    let mut applied = CurrentCommand {
        answers_tick: u32::MAX,
        ..Default::default()
    };
    let limit_m = amb_hil::plant_loop::PlantLoopConfig::default()
        .with_rig_limits(&rig)
        .blowup_limit_m;
    let mut amps_off = false;
    let mut rest_tick = None;
    let mut blow_up = None;
    let mut contacts_before_trip = 0;
    let mut k = 0u64;
    loop {
        let mut adc = plant.read_sensors();
        if k >= trip_tick {
            match spec.trip {
                Trip::Amplifiers if k == trip_tick => amps_off = true,
                Trip::Controller if k == trip_tick + watchdog => amps_off = true,
                Trip::Sensor => adc[0] = i16::MAX,
                _ => {}
            }
            if k == trip_tick {
                plant
                    .set_spin_drive(SpinDrive::Off)
                    .expect("the plant was built with a free spin");
                // The report's contacts are the drop's.
                contacts_before_trip = plant.touchdown().total_contacts();
                plant.clear_touchdown_stats();
            }
            plant.set_amplifiers_off(amps_off);
        }
        let obs = plant.observe();
        let finite = obs.sensor_displacement_m.iter().all(|x| x.is_finite());
        if let Some(k) = obs
            .sensor_displacement_m
            .iter()
            .zip(&limit_m)
            .position(|(x, lim)| x.is_nan() || x.abs() > *lim)
        {
            // Past the air gap (or not finite): the model ends there, as
            // the plant loop's blow-up guard ends a run.
            blow_up = Some(json!({
                "time_s": plant.time_s(),
                "axis": amb_signals::AXIS_NAMES[k],
                "non_finite": !finite,
                "sensor_displacement_m": obs.sensor_displacement_m,
            }));
            break;
        }
        rec.push(row(&plant, amps_off));
        let w = plant.spin_speed_rad_s();
        if k >= trip_tick && w.abs() <= rest_rad_s {
            rest_tick = Some(k);
            break;
        }
        if k >= limit_tick || !w.is_finite() {
            break;
        }
        let sample = SensorSample {
            tick: k as u32,
            flags: 0,
            adc_counts: adc,
        };
        // The answer to sample k is applied from tick k+1 on; a tripped
        // controller answers nothing and the last command stays.
        let answer = if spec.trip == Trip::Controller && k >= trip_tick {
            applied
        } else {
            ctrl.step(&sample)
        };
        plant.step(&applied);
        applied = answer;
        k += 1;
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let mut v = report(spec, &rig, &plant, &rec, trip_tick, rest_tick, wall_s)?;
    v["blow_up"] = blow_up.unwrap_or(Value::Null);
    v["contacts_before_trip"] = json!(contacts_before_trip);
    Ok(v)
}

/// One record row of the plant now.
fn row(p: &Plant, amps_off: bool) -> [f64; COLUMNS.len()] {
    let d = p.tdb_displacement_m();
    let n = p.observe().tdb_normal_force_n;
    let races = p.touchdown().race_speed_rad_s;
    let temp = p.race_temperature_c();
    let b = p.energy_balance().expect("a free spin keeps the ledger");
    let rpm = 30.0 / PI;
    [
        p.time_s(),
        p.spin_speed_rad_s() * rpm,
        d[0],
        d[1],
        d[2],
        d[3],
        n[0],
        n[1],
        races[0] * rpm,
        races[1] * rpm,
        temp[0],
        temp[1],
        b.ledger.tdb_dissipated_j(0),
        b.ledger.tdb_dissipated_j(1),
        b.now.total_j(),
        b.residual_j(),
        if amps_off { 1.0 } else { 0.0 },
    ]
}

#[allow(clippy::too_many_arguments)]
fn report(
    spec: &DropSpec,
    rig: &RigParams,
    plant: &Plant,
    rec: &Record,
    trip_tick: u64,
    rest_tick: Option<u64>,
    wall_s: f64,
) -> Result<Value> {
    let dt = rig.period_s();
    let speed_rpm = spec.speed_rpm.expect("check() requires it");
    let td = plant.touchdown();
    let b = plant
        .energy_balance()
        .expect("a free spin keeps the ledger");
    let trip_s = trip_tick as f64 * dt;
    let n = rec.len();
    // A blow-up before the trip ends the record there.
    let after = (trip_tick as usize).min(n - 1)..n;
    let peak = |name: &str| {
        rec.col(name)[after.clone()]
            .iter()
            .fold(f64::NEG_INFINITY, |a, &v| a.max(v))
    };
    // The whirl window: from 50 ms after the drop's first contact.
    let first = if td.first_contact_s >= trip_s && trip_tick as usize <= n {
        Some(((td.first_contact_s + 0.05) / dt).round() as usize)
    } else {
        None
    };
    let window = first.and_then(|s| {
        let e = (s + (spec.whirl_window_s / dt).round() as usize).min(n);
        (e > s + 16).then_some(s..e)
    });
    let spin_col = rec.col("spin_speed");
    let mut whirls = Vec::new();
    if let Some(w) = &window {
        let spin_hz = spin_col[w.clone()].iter().sum::<f64>() / w.len() as f64 / 60.0;
        for (x, y) in [("x_tdb1", "y_tdb1"), ("x_tdb2", "y_tdb2")] {
            let r: Whirl = whirl(&rec.col(x)[w.clone()], &rec.col(y)[w.clone()], dt, spin_hz)
                .map_err(|e| LaunchError::Refused(format!("whirl analysis: {e}")))?;
            whirls.push(r);
        }
    }
    let bearings: Vec<Value> = (0..2)
        .map(|j| {
            json!({
                "peak_contact_force_n": td.max_normal_force_n[j],
                "peak_penetration_um": td.max_penetration_m[j] * 1e6,
                "contacts": td.contacts[j],
                "dissipated_j": b.ledger.tdb_dissipated_j(j),
                "friction_j": b.ledger.friction_j[j],
                "contact_damping_j": b.ledger.contact_damping_j[j],
                "race_drag_j": b.ledger.race_drag_j[j],
                "peak_race_temperature_c": peak(["race_temperature_tdb1", "race_temperature_tdb2"][j]),
                "final_race_speed_rpm": rec.col(["race_speed_tdb1", "race_speed_tdb2"][j])[n - 1],
                "whirl": whirls.get(j),
            })
        })
        .collect();
    let closes = b.relative_residual() <= spec.balance_tolerance;
    let mut plots = Vec::new();
    if let Some(dir) = &spec.plot {
        plots = write_plots(dir, rig, rec, after.start, window.clone())?;
    }
    if let Some(path) = &spec.out {
        write_csv(path, rec)
            .map_err(|e| LaunchError::io(format!("writing {}", path.display()), e))?;
    }
    if let Some(path) = &spec.mdf {
        write_mdf(path, rig, rec)?;
    }
    let l = &b.ledger;
    Ok(json!({
        "rig": rig.name,
        "speed_rpm": speed_rpm,
        "trip": format!("{:?}", spec.trip).to_lowercase(),
        "trip_at_s": trip_s,
        "friction_coefficient": rig.touchdown.contact.friction_coefficient,
        "race_inertia_kg_m2": rig.touchdown.contact.race_inertia_kg_m2,
        "steps": n,
        "recorded_s": rec.col("time")[n - 1],
        "rest_rpm": spec.rest_rpm.unwrap_or(0.01 * speed_rpm),
        "time_to_rest_s": rest_tick.map(|k| k as f64 * dt - trip_s),
        "final_speed_rpm": spin_col[n - 1],
        "first_contact_after_trip_s": (td.first_contact_s >= 0.0).then_some(td.first_contact_s - trip_s),
        "bearings": bearings,
        "whirl_window_s": window.as_ref().map(|w| [w.start as f64 * dt, w.end as f64 * dt]),
        "energy": {
            "stored_start_j": b.start.total_j(),
            "stored_end_j": b.now.total_j(),
            "spin_kinetic_start_j": b.start.spin_kinetic_j,
            "spin_kinetic_end_j": b.now.spin_kinetic_j,
            "work_in_j": l.work_in_j(),
            "drive_work_j": l.drive_work_j,
            "amb_work_j": l.amb_work_j,
            "loads_work_j": l.loads_work_j,
            "unbalance_work_j": l.unbalance_work_j,
            "coupling_work_j": l.coupling_work_j,
            "dissipated_j": l.dissipated_j(),
            "spin_drag_j": l.spin_drag_j,
            "structure_j": l.structure_j,
            "axial_stop_damping_j": l.contact_damping_j[2],
            "residual_j": b.residual_j(),
            "relative_residual": b.relative_residual(),
            "tolerance": spec.balance_tolerance,
            "closes": closes,
        },
        "trace": spec.out,
        "mdf": spec.mdf,
        "plots": plots,
        "wall_s": wall_s,
        "realtime_factor": n as f64 * dt / wall_s,
    }))
}

fn write_csv(path: &Path, rec: &Record) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let header: Vec<String> = COLUMNS
        .iter()
        .map(|c| {
            if c.unit.is_empty() {
                c.name.to_string()
            } else {
                format!("{}_{}", c.name, c.unit)
            }
        })
        .collect();
    writeln!(w, "{}", header.join(","))?;
    let mut line = String::new();
    for i in 0..rec.len() {
        line.clear();
        for (k, c) in rec.cols.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            line.push_str(&format!("{:e}", c[i]));
        }
        writeln!(w, "{line}")?;
    }
    w.flush()
}

fn write_mdf(path: &Path, rig: &RigParams, rec: &Record) -> Result<()> {
    use amb_mdf::{ChannelSpec, DataType, GroupSpec, Header, Writer};
    let channels = COLUMNS
        .iter()
        .enumerate()
        .map(|(k, c)| {
            if k == 0 {
                ChannelSpec::time_s(c.name)
            } else {
                ChannelSpec::new(c.name, c.unit, DataType::F64)
            }
        })
        .collect();
    let header = Header {
        program: "amb-drop".into(),
        comment: format!("amb drop of rig {}", rig.name),
        start_time_ns: 0,
    };
    let mdf_err = |e: amb_mdf::MdfError| {
        LaunchError::io(
            "writing the MDF4 record",
            std::io::Error::other(e.to_string()),
        )
    };
    let mut w = Writer::create(path, &header, GroupSpec::new("drop", channels), Vec::new())
        .map_err(mdf_err)?;
    let mut v = vec![0.0; COLUMNS.len()];
    for i in 0..rec.len() {
        for (k, c) in rec.cols.iter().enumerate() {
            v[k] = c[i];
        }
        w.push(&v).map_err(mdf_err)?;
    }
    w.finish().map_err(mdf_err)?;
    Ok(())
}

fn write_plots(
    dir: &Path,
    rig: &RigParams,
    rec: &Record,
    trip: usize,
    window: Option<std::ops::Range<usize>>,
) -> Result<Vec<PathBuf>> {
    use amb_plot::{write_png, Figure, Line, Panel};
    std::fs::create_dir_all(dir)
        .map_err(|e| LaunchError::io(format!("creating {}", dir.display()), e))?;
    let um = |v: &[f64]| v.iter().map(|x| x * 1e6).collect::<Vec<f64>>();
    let c_um = rig.touchdown.radial_clearance_m * 1e6;
    let circle: (Vec<f64>, Vec<f64>) = (0..=360)
        .map(|d| {
            let a = (d as f64).to_radians();
            (c_um * a.cos(), c_um * a.sin())
        })
        .unzip();
    let after = trip..rec.len();
    let mut orbit = Vec::new();
    for (j, (x, y)) in [("x_tdb1", "y_tdb1"), ("x_tdb2", "y_tdb2")]
        .iter()
        .enumerate()
    {
        let mut p = Panel::new(
            format!("TDB{} orbit after the trip", j + 1),
            "x, um",
            "y, um",
        );
        p.equal_axes = true;
        p.lines.push(
            Line::new("clearance", circle.0.clone(), circle.1.clone()).with_color([150, 150, 150]),
        );
        p.lines.push(Line::new(
            "orbit",
            um(&rec.col(x)[after.clone()]),
            um(&rec.col(y)[after.clone()]),
        ));
        if let Some(w) = &window {
            p.lines.push(
                Line::new(
                    "whirl window",
                    um(&rec.col(x)[w.clone()]),
                    um(&rec.col(y)[w.clone()]),
                )
                .with_color([200, 40, 40]),
            );
        }
        orbit.push(p);
    }
    let t = rec.col("time").to_vec();
    let mut speeds = Panel::new("Speeds", "t, s", "r/min");
    for c in ["spin_speed", "race_speed_tdb1", "race_speed_tdb2"] {
        speeds
            .lines
            .push(Line::new(c, t.clone(), rec.col(c).to_vec()));
    }
    let mut temps = Panel::new("Race temperatures", "t, s", "deg C");
    for c in ["race_temperature_tdb1", "race_temperature_tdb2"] {
        temps
            .lines
            .push(Line::new(c, t.clone(), rec.col(c).to_vec()));
    }
    let mut out = Vec::new();
    for (name, fig) in [
        ("drop_orbit.png", {
            let mut f = Figure::new(format!("{}: drop orbits", rig.name), orbit);
            f.columns = 2;
            f
        }),
        (
            "drop_speed.png",
            Figure::new(format!("{}: coast-down", rig.name), vec![speeds]),
        ),
        (
            "drop_temperature.png",
            Figure::new(format!("{}: race temperatures", rig.name), vec![temps]),
        ),
    ] {
        let path = dir.join(name);
        write_png(&path, &fig)
            .map_err(|e| LaunchError::io(format!("writing {}", path.display()), e))?;
        out.push(path);
    }
    Ok(out)
}

/// `FROM:TO:N` as `N` evenly spaced values (the sweep's spacing).
fn grid(flag: &str, text: &str, lo: f64, hi: f64) -> Result<Vec<f64>> {
    let parts: Vec<&str> = text.split(':').collect();
    let bad = || {
        LaunchError::Refused(format!(
            "{flag} {text:?}: expected FROM:TO:N with FROM and TO in {lo} ..= {hi} and N in 1 ..= 1000"
        ))
    };
    let [a, b, n] = parts[..] else {
        return Err(bad());
    };
    let (a, b, n): (f64, f64, usize) = (
        a.parse().map_err(|_| bad())?,
        b.parse().map_err(|_| bad())?,
        n.parse().map_err(|_| bad())?,
    );
    if !((lo..=hi).contains(&a) && (lo..=hi).contains(&b) && (1..=1000).contains(&n)) {
        return Err(bad());
    }
    let spec = amb_dynamics::sweep::SweepSpec {
        param: flag.into(),
        from: a,
        to: b,
        steps: n,
    };
    Ok(spec.values())
}

/// A drop campaign: every speed of `--speeds` at every friction of
/// `--frictions` (point `i` is speed `i / M`, friction `i % M`), through
/// the sweep machinery ([`amb_dynamics::sweep::run_sweep`]: every core,
/// shards); each point's `extra` holds its speed, friction, whirl per TDB,
/// time to rest, peak contact force and energy residual. Writes
/// `--campaign-out`; with `--plot`, the whirl map ([`plot_whirl_map`]).
pub fn campaign(spec: &DropSpec) -> Result<Value> {
    use amb_dynamics::sweep::{run_sweep, Shard, SweepFile, SweepSpec};
    let speeds = grid("--speeds", spec.speeds.as_deref().unwrap_or(""), 0.0, 1e6)?;
    let frictions = grid(
        "--frictions",
        spec.frictions.as_deref().unwrap_or(""),
        0.0,
        1.0,
    )?;
    let m = frictions.len();
    let sweep = SweepSpec {
        param: "drop_point".into(),
        from: 0.0,
        to: (speeds.len() * m - 1) as f64,
        steps: speeds.len() * m,
    };
    let shard = match &spec.shard {
        Some(s) => {
            Some(Shard::parse(s).map_err(|e| LaunchError::Refused(format!("--shard: {e}")))?)
        }
        None => Shard::from_env().map_err(|e| LaunchError::Refused(e.to_string()))?,
    };
    let point_spec = |i: usize| DropSpec {
        speed_rpm: Some(speeds[i / m]),
        friction: Some(frictions[i % m]),
        out: None,
        mdf: None,
        plot: None,
        speeds: None,
        frictions: None,
        campaign_out: None,
        shard: None,
        ..spec.clone()
    };
    // Refuse bad flags once, before the workers start.
    point_spec(0).check()?;
    let t0 = Instant::now();
    let points = run_sweep(&sweep, shard, spec.jobs, false, |i, v| {
        let r = run_one(&point_spec(i)).map_err(|e| e.to_string())?;
        let whirl = |j: usize| r["bearings"][j]["whirl"].clone();
        Ok(amb_dynamics::sweep::SweepPoint {
            index: i,
            value: v,
            samples: Vec::new(),
            lambda_max: None,
            kind: None,
            extra: json!({
                "speed_rpm": speeds[i / m],
                "friction": frictions[i % m],
                "whirl": [whirl(0), whirl(1)],
                "time_to_rest_s": r["time_to_rest_s"],
                "final_speed_rpm": r["final_speed_rpm"],
                "peak_contact_force_n": [r["bearings"][0]["peak_contact_force_n"], r["bearings"][1]["peak_contact_force_n"]],
                "dissipated_j": [r["bearings"][0]["dissipated_j"], r["bearings"][1]["dissipated_j"]],
                "relative_residual": r["energy"]["relative_residual"],
                "blow_up_s": r["blow_up"]["time_s"],
            }),
        })
    })
    .map_err(|e| LaunchError::Refused(e.to_string()))?;
    let file = SweepFile {
        format: amb_dynamics::sweep::FILE_FORMAT.into(),
        spec: sweep,
        context: json!({
            "system": "drop",
            "rig": spec.files.rig,
            "ctrl": spec.files.ctrl,
            "speeds_rpm": speeds,
            "frictions": frictions,
            "trip": format!("{:?}", spec.trip).to_lowercase(),
            "trip_at_s": spec.trip_at_s,
            "race_inertia_kg_m2": spec.race_inertia_kg_m2,
            "max_time_s": spec.max_time_s,
            "whirl_window_s": spec.whirl_window_s,
        }),
        shard,
        points,
    };
    let out = spec
        .campaign_out
        .as_ref()
        .expect("clap requires --campaign-out");
    file.write(out).map_err(|e| {
        LaunchError::io(
            format!("writing {}", out.display()),
            std::io::Error::other(e.to_string()),
        )
    })?;
    let plot = match &spec.plot {
        Some(dir) => Some(plot_whirl_map(dir, &file)?),
        None => None,
    };
    Ok(json!({
        "campaign_out": out,
        "points": file.points.len(),
        "shard": shard.map(|s| s.to_string()),
        "plot": plot,
        "wall_s": t0.elapsed().as_secs_f64(),
    }))
}

/// The whirl map of a campaign file: friction against speed, one mark per
/// point and TDB1's whirl (forward, backward, planar, no contact, blew up),
/// as `whirl-map.png` in `dir`.
pub fn plot_whirl_map(dir: &Path, f: &amb_dynamics::sweep::SweepFile) -> Result<PathBuf> {
    use amb_plot::{write_png, Figure, Line, Panel};
    std::fs::create_dir_all(dir)
        .map_err(|e| LaunchError::io(format!("creating {}", dir.display()), e))?;
    let speeds: Vec<f64> = f64s(&f.context["speeds_rpm"]);
    let frictions: Vec<f64> = f64s(&f.context["frictions"]);
    let dx = span(&speeds) * 0.015;
    let dy = span(&frictions) * 0.015;
    let classes = [
        ("forward", [40, 160, 40]),
        ("backward", [210, 30, 30]),
        ("planar", [120, 120, 120]),
        ("no contact", [40, 90, 220]),
        ("blew up", [0, 0, 0]),
    ];
    let mut lines: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); classes.len()];
    for p in &f.points {
        let (x, y) = (
            p.extra["speed_rpm"].as_f64().unwrap_or(0.0),
            p.extra["friction"].as_f64().unwrap_or(0.0),
        );
        let class = if !p.extra["blow_up_s"].is_null() {
            4
        } else {
            match p.extra["whirl"][0]["direction"].as_str() {
                Some("forward") => 0,
                Some("backward") => 1,
                Some("planar") => 2,
                _ => 3,
            }
        };
        // A cross, then NaN to break the polyline.
        let (xs, ys) = &mut lines[class];
        xs.extend([x - dx, x + dx, f64::NAN, x, x, f64::NAN]);
        ys.extend([y, y, f64::NAN, y - dy, y + dy, f64::NAN]);
    }
    let mut panel = Panel::new(
        "Whirl after the drop (TDB1)",
        "speed, r/min",
        "friction coefficient",
    );
    for ((name, rgb), (xs, ys)) in classes.iter().zip(lines) {
        if !xs.is_empty() {
            panel.lines.push(Line::new(*name, xs, ys).with_color(*rgb));
        }
    }
    panel.x_range = Some(pad(&speeds, dx));
    // Room at the top for the legend.
    let (lo, hi) = pad(&frictions, dy);
    panel.y_range = Some((lo, hi + 0.3 * (hi - lo)));
    let path = dir.join("whirl-map.png");
    let rig = f.context["rig"].as_str().unwrap_or("");
    write_png(
        &path,
        &Figure::new(format!("Drop campaign: {rig}"), vec![panel]),
    )
    .map_err(|e| LaunchError::io(format!("writing {}", path.display()), e))?;
    Ok(path)
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn span(v: &[f64]) -> f64 {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if hi > lo {
        hi - lo
    } else {
        lo.abs().max(1.0)
    }
}

fn pad(v: &[f64], d: f64) -> (f64, f64) {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    (lo - 4.0 * d, hi + 4.0 * d)
}
