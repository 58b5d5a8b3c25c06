//! `amb sensitivity`: the ISO 14839-3 sensitivity function per axis,
//! measured through the real loop (plant loop and controller loop over the
//! in-process link, lockstep) and computed from the linearised closed-loop
//! model ([`amb_hil::sens`]).
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use serde_json::{json, Value};

use amb_hil::sens::{self, MeasureConfig};
use amb_signals::{AXES, AXIS_NAMES};

use crate::{print_json, refuse, resolve, usage};

/// Arguments of `amb sensitivity`.
#[derive(clap::Args, Debug)]
pub struct SensitivityArgs {
    /// Rig file (TOML).
    #[arg(long, default_value = "configs/rigs/zhang2023-rigid.toml")]
    pub rig: PathBuf,
    /// Controller file (TOML).
    #[arg(
        long = "ctrl",
        default_value = "configs/controllers/zhang2023-rigid.toml"
    )]
    pub ctrl: PathBuf,
    /// Board profile (`configs/boards/NAME.toml`, or a path): measure at
    /// the board's loop rate and scaling, as the emulated board runs (the
    /// link stays in-process). `--f-max-hz` must then be within 0.45 times
    /// the board's loop rate.
    #[arg(long)]
    pub board: Option<PathBuf>,
    /// Axes to measure, comma-separated (x1, y1, x2, y2, z).
    #[arg(long, default_value = "x1,y1,x2,y2,z")]
    pub axes: String,
    /// Lowest frequency, Hz; 0.1 ..< --f-max-hz.
    #[arg(long = "f-min-hz", default_value_t = 1.0)]
    pub f_min_hz: f64,
    /// Highest frequency, Hz; up to 0.45 times the exchange rate.
    #[arg(long = "f-max-hz", default_value_t = 2000.0)]
    pub f_max_hz: f64,
    /// Log-spaced tones per decade; 1 ..= 100.
    #[arg(long = "points-per-decade", default_value_t = 10.0)]
    pub points_per_decade: f64,
    /// Amplitude of the injected current up to 100 Hz, A; 0.001 ..= a
    /// third of the smallest max_control_current_a of the measured axes.
    /// Above 100 Hz it rises as f up to 3 times this at 300 Hz (the rotor
    /// moves as 1/f^2 there: the ADC's quantisation), capped per tone at
    /// 50 % of the coils' slew limit over 2 pi f.
    #[arg(long = "amplitude-a", default_value_t = 0.1)]
    pub amplitude_a: f64,
    /// Settling time of each tone before its DFT window, s; 0.01 ..= 10.
    #[arg(long = "settle-s", default_value_t = 0.2)]
    pub settle_s: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_axes(s: &str) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim) {
        match AXIS_NAMES.iter().position(|a| *a == name) {
            Some(k) if !out.contains(&k) => out.push(k),
            Some(_) => refuse!("--axes {s}: {name} is listed twice"),
            None => refuse!(
                "--axes {s}: unknown axis {name:?} (allowed: x1, y1, x2, y2, z, comma-separated)"
            ),
        }
    }
    Ok(out)
}

/// Index and value of the largest `|S|` (dB) of a list.
fn peak(freq_hz: &[f64], db: &[f64]) -> (f64, f64) {
    let mut best = (f64::NEG_INFINITY, f64::NAN);
    for (f, d) in freq_hz.iter().zip(db) {
        if *d > best.0 {
            best = (*d, *f);
        }
    }
    best
}

/// Runs `amb sensitivity`; the JSON result.
pub fn run(a: &SensitivityArgs) -> Result<Value> {
    let rig_file = resolve(&a.rig);
    let mut rig = amb_config::load_rig(&rig_file)?;
    if let Some(b) = &a.board {
        crate::board::load(b)?.apply_to_rig(&mut rig, &rig_file.display().to_string())?;
    }
    let cp = amb_config::load_controller(&resolve(&a.ctrl), &rig)?;
    let axes = parse_axes(&a.axes)?;
    let nyq = 0.45 * rig.exchange_rate_hz;
    if !(a.f_max_hz.is_finite() && a.f_max_hz > 0.0 && a.f_max_hz <= nyq) {
        refuse!(
            "--f-max-hz {} is out of range (allowed > 0 ..= {} Hz, 0.45 times the exchange rate)",
            a.f_max_hz,
            nyq
        );
    }
    if !(a.f_min_hz.is_finite() && a.f_min_hz >= 0.1 && a.f_min_hz < a.f_max_hz) {
        refuse!(
            "--f-min-hz {} is out of range (allowed 0.1 ..< --f-max-hz {} Hz)",
            a.f_min_hz,
            a.f_max_hz
        );
    }
    if !(1.0..=100.0).contains(&a.points_per_decade) {
        refuse!(
            "--points-per-decade {} is out of range (allowed 1 ..= 100)",
            a.points_per_decade
        );
    }
    let max_amp = axes
        .iter()
        .map(|&k| cp.axes[k].max_control_current_a)
        .fold(f64::INFINITY, f64::min)
        / 3.0;
    if !(a.amplitude_a >= 1e-3 && a.amplitude_a <= max_amp) {
        refuse!(
            "--amplitude-a {} is out of range (allowed 0.001 ..= {} A, a third of the measured axes' max_control_current_a)",
            a.amplitude_a,
            amb_plant::round_significant(max_amp, 3, false)
        );
    }
    if !(0.01..=10.0).contains(&a.settle_s) {
        refuse!(
            "--settle-s {} is out of range (allowed 0.01 ..= 10 s)",
            a.settle_s
        );
    }
    let model = sens::model(&rig, &cp).map_err(|e| {
        usage::refused(format!(
            "{} with {}: no linearised model: {e}",
            a.rig.display(),
            a.ctrl.display()
        ))
    })?;
    let cfg = MeasureConfig {
        f_min_hz: a.f_min_hz,
        f_max_hz: a.f_max_hz,
        points_per_decade: a.points_per_decade,
        amplitude_a: a.amplitude_a,
        settle_s: a.settle_s,
        ..Default::default()
    };
    let t0 = Instant::now();
    let mut out = Vec::with_capacity(AXES);
    for &k in &axes {
        // The model's peak on a fine grid (200 per decade) between the
        // same limits: the true peak the tones may straddle. It is
        // measured too, as one more tone, so the measured peak is the peak.
        let decades = (a.f_max_hz / a.f_min_hz).log10();
        let nf = (decades * 200.0).ceil() as usize + 1;
        let fine: Vec<f64> = (0..nf)
            .map(|i| a.f_min_hz * 10f64.powf(decades * i as f64 / (nf - 1) as f64))
            .collect();
        let fine_db: Vec<f64> = fine.iter().map(|f| sens::db(model.s_kk(k, *f))).collect();
        let (pk_f, pk_f_hz) = peak(&fine, &fine_db);
        let cfg = MeasureConfig {
            extra_tone_hz: Some(pk_f_hz),
            ..cfg
        };
        let m = sens::measure_axis(&rig, &cp, k, &cfg).map_err(anyhow::Error::msg)?;
        let sm: Vec<_> = m.freq_hz.iter().map(|f| model.s_kk(k, *f)).collect();
        let meas_db: Vec<f64> = m.s.iter().map(|s| sens::db(*s)).collect();
        let model_db: Vec<f64> = sm.iter().map(|s| sens::db(*s)).collect();
        let (pk_m, pk_m_hz) = peak(&m.freq_hz, &meas_db);
        let (pk_k, pk_k_hz) = peak(&m.freq_hz, &model_db);
        let diff = meas_db
            .iter()
            .zip(&model_db)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let lin = |db: f64| 10f64.powf(db / 20.0);
        let round = |v: &[f64], d: i32| -> Vec<f64> {
            let s = 10f64.powi(d);
            v.iter().map(|x| (x * s).round() / s).collect()
        };
        out.push(json!({
            "axis": AXIS_NAMES[k],
            "freq_hz": round(&m.freq_hz, 4),
            "amplitude_a": round(&m.amplitude_a, 5),
            "measured_db": round(&meas_db, 3),
            "measured_phase_deg": round(&m.s.iter().map(|s| s.arg().to_degrees()).collect::<Vec<_>>(), 2),
            "model_db": round(&model_db, 3),
            "model_phase_deg": round(&sm.iter().map(|s| s.arg().to_degrees()).collect::<Vec<_>>(), 2),
            "peak_db_measured": pk_m,
            "peak_hz_measured": pk_m_hz,
            "peak_abs_measured": lin(pk_m),
            "peak_db_model": pk_k,
            "peak_hz_model": pk_k_hz,
            "peak_db_model_fine": pk_f,
            "peak_hz_model_fine": pk_f_hz,
            "max_abs_diff_db": diff,
            "zone": sens::zone(lin(pk_m)),
            "zone_model": sens::zone(lin(pk_f)),
            "injection_clamped": m.injection_clamped,
            "coil_limit_rows": m.coil_limit_rows,
            "slew_limited_rows": m.slew_limited_rows,
            "gap_clamped": m.gap_clamped,
            "command_faults": m.command_faults,
            "simulated_s": m.simulated_s,
            "wall_s": m.wall_s,
        }));
    }
    let lin_model: Vec<Value> = model
        .magnets
        .iter()
        .zip(AXIS_NAMES)
        .map(|(m, n)| {
            json!({"axis": n, "ki_n_per_a": m.ki_n_per_a, "ks_n_per_m": m.kss_n_per_m, "static_control_current_a": m.ic0_a})
        })
        .collect();
    Ok(json!({
        "rig": rig.name,
        "ctrl": a.ctrl.display().to_string(),
        "link": "inproc",
        "mode": "lockstep",
        "injection": "control current after the controller, e = ic + d from the applied coil counts",
        "f_min_hz": a.f_min_hz,
        "f_max_hz": a.f_max_hz,
        "points_per_decade": a.points_per_decade,
        "amplitude_a": a.amplitude_a,
        "settle_s": a.settle_s,
        "operating_point": lin_model,
        "axes": out,
        "wall_s": t0.elapsed().as_secs_f64(),
    }))
}

/// `amb sensitivity`: runs and prints (a table, or JSON with `--json`).
pub fn main(a: &SensitivityArgs) -> Result<()> {
    let v = run(a)?;
    if a.json {
        print_json(&v, false);
        return Ok(());
    }
    println!(
        "sensitivity of {} ({} link, {}), {} .. {} Hz",
        v["rig"], v["link"], v["mode"], a.f_min_hz, a.f_max_hz
    );
    for ax in v["axes"].as_array().into_iter().flatten() {
        println!(
            "\naxis {}: peak measured {:.2} dB at {:.0} Hz (zone {}), model {:.2} dB at {:.0} Hz (fine grid {:.2} dB at {:.0} Hz, zone {}), max |diff| {:.3} dB; clamped {}, coil-limit rows {}, slew-limited rows {}, gap clamps {}; {:.1} s simulated in {:.1} s",
            ax["axis"].as_str().unwrap_or("?"),
            ax["peak_db_measured"].as_f64().unwrap_or(f64::NAN),
            ax["peak_hz_measured"].as_f64().unwrap_or(f64::NAN),
            ax["zone"].as_str().unwrap_or("?"),
            ax["peak_db_model"].as_f64().unwrap_or(f64::NAN),
            ax["peak_hz_model"].as_f64().unwrap_or(f64::NAN),
            ax["peak_db_model_fine"].as_f64().unwrap_or(f64::NAN),
            ax["peak_hz_model_fine"].as_f64().unwrap_or(f64::NAN),
            ax["zone_model"].as_str().unwrap_or("?"),
            ax["max_abs_diff_db"].as_f64().unwrap_or(f64::NAN),
            ax["injection_clamped"],
            ax["coil_limit_rows"],
            ax["slew_limited_rows"],
            ax["gap_clamped"],
            ax["simulated_s"].as_f64().unwrap_or(f64::NAN),
            ax["wall_s"].as_f64().unwrap_or(f64::NAN),
        );
        println!(
            "{:>10} {:>9} {:>11} {:>12} {:>11} {:>12} {:>9}",
            "freq_hz", "amp_a", "meas_db", "meas_deg", "model_db", "model_deg", "diff_db"
        );
        let col = |k: &str| -> Vec<f64> {
            ax[k]
                .as_array()
                .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
                .unwrap_or_default()
        };
        let (f, amp, md, mp, kd, kp) = (
            col("freq_hz"),
            col("amplitude_a"),
            col("measured_db"),
            col("measured_phase_deg"),
            col("model_db"),
            col("model_phase_deg"),
        );
        for i in 0..f.len() {
            println!(
                "{:>10.2} {:>9.4} {:>11.3} {:>12.2} {:>11.3} {:>12.2} {:>+9.3}",
                f[i],
                amp[i],
                md[i],
                mp[i],
                kd[i],
                kp[i],
                md[i] - kd[i]
            );
        }
    }
    println!("\ntotal {:.1} s", v["wall_s"].as_f64().unwrap_or(f64::NAN));
    Ok(())
}
