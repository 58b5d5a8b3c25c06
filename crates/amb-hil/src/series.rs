//! What `amb sim` reports about a run's displacements: per sensor axis the
//! peak-to-peak amplitude (after an optional zero-phase low-pass, as the
//! seed paper filtered at 5 Hz) and the dominant frequency, from a chosen
//! time on; and the PNG figures of the run (time traces and orbits). The
//! signal processing is [`crate::analysis`].
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

use amb_signals::{AXES, AXIS_NAMES};

use crate::analysis::{decimate, dominant_hz, lowpass_zero_phase, peak_to_peak};
use crate::trace::TraceRow;

/// Why no figures or plots.
#[derive(Debug, thiserror::Error)]
pub enum SeriesError {
    /// The low-pass cut-off is not below half the exchange rate.
    #[error(
        "--lowpass-hz {lowpass_hz} is out of range (allowed: below half the exchange rate, {limit_hz} Hz)"
    )]
    LowpassOutOfRange {
        /// The cut-off asked for, Hz.
        lowpass_hz: f64,
        /// Half the exchange rate, Hz.
        limit_hz: f64,
    },
    /// Creating the plot directory or writing a PNG failed.
    #[error("{what}: {message}")]
    Write {
        /// `creating DIR` or `writing FILE`.
        what: String,
        /// The reason.
        message: String,
    },
}

impl SeriesError {
    /// Whether the error is a bad input (a refused `--lowpass-hz`) rather
    /// than a failed write.
    pub fn is_input_error(&self) -> bool {
        matches!(self, SeriesError::LowpassOutOfRange { .. })
    }
}

/// The figures of one axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AxisFigures {
    /// Peak-to-peak displacement, um.
    pub peak_to_peak_um: f64,
    /// Dominant frequency (spectrum after decimation to about 1 kHz), Hz;
    /// `None` for a record too short or flat.
    pub dominant_hz: Option<f64>,
    /// Mean displacement, um.
    pub mean_um: f64,
}

/// The true displacement at the sensor planes, per tick.
pub struct Series {
    /// Time of each row, s.
    pub t_s: Vec<f64>,
    /// Displacement per axis (x1, y1, x2, y2, z), m.
    pub disp_m: [Vec<f64>; AXES],
}

impl Series {
    /// Room for `n` rows.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t_s: Vec::with_capacity(n),
            disp_m: std::array::from_fn(|_| Vec::with_capacity(n)),
        }
    }

    /// Record one row.
    pub fn push(&mut self, row: &TraceRow) {
        self.t_s.push(row.time_s);
        for k in 0..AXES {
            self.disp_m[k].push(row.obs.sensor_displacement_m[k]);
        }
    }

    /// Axis `k`, low-passed if asked, m.
    pub fn filtered(
        &self,
        k: usize,
        dt_s: f64,
        lowpass_hz: Option<f64>,
    ) -> Result<Vec<f64>, SeriesError> {
        Ok(match lowpass_hz {
            Some(f) => {
                if f >= 0.5 / dt_s {
                    return Err(SeriesError::LowpassOutOfRange {
                        lowpass_hz: f,
                        limit_hz: 0.5 / dt_s,
                    });
                }
                lowpass_zero_phase(&self.disp_m[k], dt_s, f)
            }
            None => self.disp_m[k].clone(),
        })
    }

    /// `{axis: figures}` from `from_s` on.
    pub fn axes(
        &self,
        dt_s: f64,
        from_s: f64,
        lowpass_hz: Option<f64>,
    ) -> Result<BTreeMap<String, AxisFigures>, SeriesError> {
        let start = self
            .t_s
            .iter()
            .position(|&t| t >= from_s)
            .unwrap_or(self.t_s.len());
        let mut m = BTreeMap::new();
        for (k, name) in AXIS_NAMES.iter().enumerate() {
            let y = self.filtered(k, dt_s, lowpass_hz)?;
            let y = &y[start..];
            // The spectrum of the slow base-motion response: decimate to
            // about 1 kHz first (block means).
            let factor = ((1e-3 / dt_s).round() as usize).max(1);
            let d = decimate(y, factor);
            let span = y.len() as f64 * dt_s;
            let dom = dominant_hz(&d, dt_s * factor as f64, 1.5 / span.max(1e-9));
            let mean = if y.is_empty() {
                0.0
            } else {
                y.iter().sum::<f64>() / y.len() as f64
            };
            m.insert(
                name.to_string(),
                AxisFigures {
                    peak_to_peak_um: peak_to_peak(y) * 1e6,
                    dominant_hz: dom,
                    mean_um: mean * 1e6,
                },
            );
        }
        Ok(m)
    }

    /// PNG plots into `dir` (created), in the manner of the seed paper's
    /// figures: `displacement.png`, the time trace of every radial sensor
    /// axis (Figures 5, 7, 10, 11; low-passed when asked, raw in grey
    /// behind), and `orbit_amb1.png`, `orbit_amb2.png`, the orbits at the
    /// sensor planes from `from_s` on (Figures 8, 9). Returns the files.
    pub fn plot(
        &self,
        dir: &Path,
        dt_s: f64,
        from_s: f64,
        lowpass_hz: Option<f64>,
        title: &str,
    ) -> Result<Vec<PathBuf>, SeriesError> {
        use amb_plot::{write_png, Figure, Line, Panel};
        let failed = |what: String, e: &dyn fmt::Display| SeriesError::Write {
            what,
            message: e.to_string(),
        };
        std::fs::create_dir_all(dir)
            .map_err(|e| failed(format!("creating {}", dir.display()), &e))?;
        let um = |v: &[f64]| v.iter().map(|x| x * 1e6).collect::<Vec<f64>>();
        let filt: Vec<Vec<f64>> = (0..AXES)
            .map(|k| self.filtered(k, dt_s, lowpass_hz))
            .collect::<Result<_, _>>()?;
        let label = match lowpass_hz {
            Some(f) => format!("low-passed {f} Hz"),
            None => "raw".to_string(),
        };
        let mut panels = Vec::new();
        for k in 0..4 {
            let mut p = Panel::new(
                format!("sensor {}", AXIS_NAMES[k]),
                "time (s)",
                "displacement (um)",
            );
            if lowpass_hz.is_some() {
                p.lines.push(
                    Line::new("raw", self.t_s.clone(), um(&self.disp_m[k]))
                        .with_color([190, 190, 190]),
                );
            }
            p.lines
                .push(Line::new(label.clone(), self.t_s.clone(), um(&filt[k])));
            panels.push(p);
        }
        let mut out = Vec::new();
        let f = dir.join("displacement.png");
        write_png(
            &f,
            &Figure {
                columns: 2,
                ..Figure::new(
                    format!("{title}: displacement at the sensor planes"),
                    panels,
                )
            },
        )
        .map_err(|e| failed(format!("writing {}", f.display()), &e))?;
        out.push(f);
        let start = self.t_s.iter().position(|&t| t >= from_s).unwrap_or(0);
        for (plane, (kx, ky)) in [(1, (0, 1)), (2, (2, 3))] {
            let mut p = Panel::new(
                format!("orbit at sensor plane {plane} (from {from_s} s, {label})"),
                "x (um)",
                "y (um)",
            );
            p.equal_axes = true;
            p.lines.push(Line::new(
                "orbit",
                um(&filt[kx][start..]),
                um(&filt[ky][start..]),
            ));
            let f = dir.join(format!("orbit_amb{plane}.png"));
            write_png(&f, &Figure::new(format!("{title}: orbit"), vec![p]))
                .map_err(|e| failed(format!("writing {}", f.display()), &e))?;
            out.push(f);
        }
        Ok(out)
    }
}
