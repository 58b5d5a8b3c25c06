//! Self-contained line plots and histograms rendered to PNG.
//!
//! Made for the rig's engineers: time traces of rotor displacement, rotor
//! orbits on equal axes, and latency histograms with a logarithmic count
//! axis in the manner of the usual cyclictest plots. Nothing is needed from
//! the system: text is drawn with an embedded 5x7 bitmap font and PNG is
//! encoded with the pure-Rust `png` crate.
//!
//! # Model
//! A [`Figure`] is a grid of [`Panel`]s (`columns` wide, filled row by row);
//! a panel holds [`Line`]s sharing one pair of axes. [`render`] draws into
//! an [`Image`], [`write_png`] writes that image to a file and [`layout`]
//! tells where each panel's plot area is and how data maps to pixels (for
//! tests and for annotating).
//!
//! # Data rules
//! - A point with a non-finite coordinate (NaN, inf) is skipped and breaks
//!   the line: a gap, not a jump to the next finite point. On a log axis
//!   values `<= 0` are treated the same way.
//! - Empty and constant series do not panic; the axis range falls back to
//!   `[0, 1]` (`[1, 10]` on a log axis) or to a band around the constant.
//! - Series longer than the plot is wide and with non-decreasing `x` are
//!   decimated per pixel column keeping the column's minimum and maximum,
//!   so a single-sample spike in 1e6 points is still drawn.
//! - Everything drawn from data is clipped to the panel's plot area.
//!
//! # Example
//! ```no_run
//! use amb_plot::{Figure, Line, Panel};
//! let t: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
//! let x_um: Vec<f64> = t.iter().map(|t| 20.0 * (50.0 * t).sin()).collect();
//! let mut panel = Panel::new("Rotor x", "time (s)", "x (µm)");
//! panel.lines.push(Line::new("x", t, x_um));
//! let fig = Figure::new("Run 42", vec![panel]);
//! amb_plot::write_png(std::path::Path::new("x.png"), &fig).unwrap();
//! ```
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod font;
mod raster;
mod ticks;

use raster::Canvas;
use std::path::Path;

pub use font::{text_width, CELL_H, CELL_W};
pub use ticks::{linear_ticks, log_label, log_ticks, nice_step, Tick};

/// Default colours, cycled by line index when [`Line::color`] is `None`
/// (the ten-colour "tab10" palette: blue, orange, green, red, purple,
/// brown, pink, grey, olive, cyan).
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// Background of the figure.
pub const BACKGROUND: [u8; 3] = [255, 255, 255];
const FRAME: [u8; 3] = [60, 60, 60];
const GRID: [u8; 3] = [225, 225, 225];
const TEXT: [u8; 3] = [20, 20, 20];
/// Opacity of a histogram's bar fill over the background.
const FILL_ALPHA: f64 = 0.3;

/// Default figure width in pixels.
pub const DEFAULT_WIDTH_PX: u32 = 1200;
/// Default figure height in pixels.
pub const DEFAULT_HEIGHT_PX: u32 = 800;

/// One data series.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Line {
    /// Legend text (the legend is shown when a panel has more than one
    /// line).
    pub label: String,
    /// x values (data units). For a step histogram: bin lower edges.
    pub xs: Vec<f64>,
    /// y values (data units). For a step histogram: counts. Only the first
    /// `min(xs.len(), ys.len())` points are used.
    pub ys: Vec<f64>,
    /// RGB colour; `None` takes [`PALETTE`]`[index % 10]`.
    pub color: Option<[u8; 3]>,
}

impl Line {
    /// A line with the default colour.
    pub fn new(label: impl Into<String>, xs: Vec<f64>, ys: Vec<f64>) -> Self {
        Line {
            label: label.into(),
            xs,
            ys,
            color: None,
        }
    }

    /// The same line in colour `rgb`.
    pub fn with_color(mut self, rgb: [u8; 3]) -> Self {
        self.color = Some(rgb);
        self
    }

    /// A histogram of `samples` (non-finite ones ignored) in bins of
    /// `bin_width` aligned to multiples of it: `xs` are the lower edges,
    /// `ys` the counts, ready for a panel with `steps = true`. Bins are
    /// contiguous from the smallest to the largest sample; if that would
    /// need more than 1e6 bins the width is doubled until it does not.
    /// A non-positive or non-finite `bin_width` is taken as 1.
    pub fn histogram(label: impl Into<String>, samples: &[f64], bin_width: f64) -> Self {
        let mut bw = if bin_width.is_finite() && bin_width > 0.0 {
            bin_width
        } else {
            1.0
        };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &s in samples.iter().filter(|s| s.is_finite()) {
            lo = lo.min(s);
            hi = hi.max(s);
        }
        if lo > hi {
            return Line::new(label, Vec::new(), Vec::new());
        }
        let nbins = |bw: f64| ((hi / bw).floor() - (lo / bw).floor()) as usize + 1;
        while nbins(bw) > 1_000_000 {
            bw *= 2.0;
        }
        let first = (lo / bw).floor();
        let n = nbins(bw);
        let mut counts = vec![0.0; n];
        for &s in samples.iter().filter(|s| s.is_finite()) {
            let k = ((s / bw).floor() - first) as usize;
            counts[k.min(n - 1)] += 1.0;
        }
        let xs = (0..n).map(|k| (first + k as f64) * bw).collect();
        Line::new(label, xs, counts)
    }
}

/// One set of axes with its lines.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Panel {
    /// Title above the plot area.
    pub title: String,
    /// Label under the x axis (put the unit in it: `"time (s)"`).
    pub x_label: String,
    /// Label left of the y axis, written bottom to top.
    pub y_label: String,
    /// The series, drawn in order (later ones on top).
    pub lines: Vec<Line>,
    /// Logarithmic y axis: decades labelled 1, 10, 100, 1e3, ... (with 2
    /// and 5 labelled too when there is room); values `<= 0` are skipped.
    pub log_y: bool,
    /// Same pixels per unit on x and y (orbits): the axis with room to spare
    /// is widened around its centre. Ignored with `log_y`.
    pub equal_axes: bool,
    /// Draw each line as a step histogram with filled bars: `xs` are bin
    /// lower edges (the last bin as wide as the one before it, or 1 if it is
    /// alone), `ys` the counts.
    pub steps: bool,
    /// Fixed x range `(lo, hi)`; `None` (or an invalid range) fits the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range `(lo, hi)`; `None` (or an invalid range, or one not
    /// positive on a log axis) fits the data.
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    /// An empty linear panel with these texts.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Panel::default()
        }
    }
}

/// A whole image: an optional title over a grid of panels.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Title centred over all panels; empty for none.
    pub title: String,
    /// Image width in pixels (default 1200; 0 is taken as 1).
    pub width_px: u32,
    /// Image height in pixels (default 800; 0 is taken as 1).
    pub height_px: u32,
    /// Panels, filled into the grid row by row.
    pub panels: Vec<Panel>,
    /// Panels per row (default 1; 0 is taken as 1).
    pub columns: u32,
}

impl Default for Figure {
    fn default() -> Self {
        Figure {
            title: String::new(),
            width_px: DEFAULT_WIDTH_PX,
            height_px: DEFAULT_HEIGHT_PX,
            panels: Vec::new(),
            columns: 1,
        }
    }
}

impl Figure {
    /// A default-sized (1200 x 800), one-column figure.
    pub fn new(title: impl Into<String>, panels: Vec<Panel>) -> Self {
        Figure {
            title: title.into(),
            panels,
            ..Figure::default()
        }
    }
}

/// A rendered RGB image, 8 bits per channel, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes, row-major, `[r, g, b]` per pixel.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The colour at `(x, y)`; panics outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside image"
        );
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The image encoded as an 8-bit RGB PNG.
    pub fn encode_png(&self) -> std::io::Result<Vec<u8>> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(std::io::Error::other)?;
            w.write_image_data(&self.rgb)
                .map_err(std::io::Error::other)?;
        }
        Ok(out)
    }
}

/// An integer pixel rectangle `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// Left edge (inclusive).
    pub x0: i32,
    /// Top edge (inclusive).
    pub y0: i32,
    /// Right edge (exclusive).
    pub x1: i32,
    /// Bottom edge (exclusive).
    pub y1: i32,
}

impl Rect {
    /// The rectangle `[x0, x1) x [y0, y1)`.
    pub fn new(x0: i32, y0: i32, x1: i32, y1: i32) -> Self {
        Rect { x0, y0, x1, y1 }
    }

    /// Width in pixels (0 if empty).
    pub fn width(&self) -> i32 {
        (self.x1 - self.x0).max(0)
    }

    /// Height in pixels (0 if empty).
    pub fn height(&self) -> i32 {
        (self.y1 - self.y0).max(0)
    }

    /// Whether pixel `(x, y)` lies inside.
    pub fn contains(&self, x: i32, y: i32) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
}

/// One axis of a laid-out panel: its data range, how it maps to pixels and
/// its ticks.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Data value at the low end of the axis (left, or bottom).
    pub lo: f64,
    /// Data value at the high end (right, or top).
    pub hi: f64,
    /// Logarithmic (base 10) mapping.
    pub log: bool,
    /// Pixel coordinate of `lo` (continuous: pixel `i` spans `[i, i + 1)`).
    pub px_lo: f64,
    /// Pixel coordinate of `hi`.
    pub px_hi: f64,
    /// Tick marks, in increasing value.
    pub ticks: Vec<Tick>,
}

impl Axis {
    /// Continuous pixel coordinate of data value `v`; NaN for a non-finite
    /// `v` or, on a log axis, `v <= 0`. Values outside `[lo, hi]` map
    /// outside the plot area (they are clipped when drawn).
    pub fn to_px(&self, v: f64) -> f64 {
        let t = |v: f64| if self.log { v.log10() } else { v };
        if !v.is_finite() || (self.log && v <= 0.0) {
            return f64::NAN;
        }
        let (a, b) = (t(self.lo), t(self.hi));
        self.px_lo + (t(v) - a) / (b - a) * (self.px_hi - self.px_lo)
    }
}

/// Where a panel was placed and how its data maps to pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelLayout {
    /// The grid cell the panel owns (title, labels and plot area).
    pub cell: Rect,
    /// The plot area: data is drawn here and clipped to it; the frame lies
    /// just outside it.
    pub plot: Rect,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis (`px_lo` is the bottom of the plot area).
    pub y: Axis,
    /// The legend box inside the plot area, when there is more than one
    /// line.
    pub legend: Option<Rect>,
}

/// Integer text scale for a figure: 1 font pixel per device pixel up to
/// ~600 px, 2 at the default 1200 x 800, at most 4.
pub fn font_scale(width_px: u32, height_px: u32) -> u32 {
    ((width_px.min(height_px) as f64 / 400.0).round() as u32).clamp(1, 4)
}

/// Metrics derived from the font scale.
#[derive(Clone, Copy)]
struct Metrics {
    s: u32,
    cw: i32,
    ch: i32,
    tick: i32,
    gap: i32,
    line_w: f64,
}

impl Metrics {
    fn new(s: u32) -> Self {
        Metrics {
            s,
            cw: (CELL_W * s) as i32,
            ch: (CELL_H * s) as i32,
            tick: 4 * s as i32,
            gap: 3 * s as i32,
            line_w: 0.5 + 0.75 * s as f64,
        }
    }
}

/// The layout of every panel of `fig`, in the order of `fig.panels`.
pub fn layout(fig: &Figure) -> Vec<PanelLayout> {
    let (w, h) = (fig.width_px.max(1) as i32, fig.height_px.max(1) as i32);
    let m = Metrics::new(font_scale(w as u32, h as u32));
    let title_h = if fig.title.is_empty() {
        0
    } else {
        (CELL_H * (m.s + 1)) as i32 + 2 * m.gap
    };
    let n = fig.panels.len().max(1) as i32;
    let cols = (fig.columns.max(1) as i32).min(n);
    let rows = (n + cols - 1) / cols;
    let cell_w = w / cols;
    let cell_h = ((h - title_h) / rows).max(1);
    fig.panels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (r, c) = (i as i32 / cols, i as i32 % cols);
            let x0 = c * cell_w;
            let y0 = title_h + r * cell_h;
            panel_layout(p, Rect::new(x0, y0, x0 + cell_w, y0 + cell_h), m)
        })
        .collect()
}

fn panel_layout(p: &Panel, cell: Rect, m: Metrics) -> PanelLayout {
    let top = if p.title.is_empty() {
        2 * m.gap
    } else {
        m.ch + 2 * m.gap
    };
    let bottom = m.tick
        + m.gap
        + m.ch
        + if p.x_label.is_empty() {
            0
        } else {
            m.gap + m.ch
        }
        + m.gap;
    let right = 4 * m.cw;
    let left_fixed = 2 * m.gap
        + m.tick
        + if p.y_label.is_empty() {
            0
        } else {
            m.ch + m.gap
        };
    let plot_h = (cell.height() - top - bottom).max(1);

    let (mut xr, mut yr) = data_ranges(p);
    let y_ticks = |yr: (f64, f64)| y_axis_ticks(p.log_y, yr, plot_h, m);
    let label_w = |ticks: &[Tick]| {
        ticks
            .iter()
            .map(|t| text_width(&t.label, m.s) as i32)
            .max()
            .unwrap_or(0)
    };
    let mut yt = y_ticks(yr);
    let mut left = left_fixed + label_w(&yt);
    let mut plot_w = (cell.width() - left - right).max(1);
    if p.equal_axes && !p.log_y {
        let (exr, eyr) = equalize(xr, yr, plot_w, plot_h);
        yt = y_ticks(eyr);
        let new_left = left_fixed + label_w(&yt);
        if new_left > left {
            left = new_left;
            plot_w = (cell.width() - left - right).max(1);
            let (exr, eyr) = equalize(xr, yr, plot_w, plot_h);
            xr = exr;
            yr = eyr;
            yt = y_ticks(yr);
        } else {
            xr = exr;
            yr = eyr;
        }
    }
    let xt = x_axis_ticks(xr, plot_w, m);
    let plot = Rect::new(
        cell.x0 + left,
        cell.y0 + top,
        cell.x0 + left + plot_w,
        cell.y0 + top + plot_h,
    );
    let x = Axis {
        lo: xr.0,
        hi: xr.1,
        log: false,
        px_lo: plot.x0 as f64,
        px_hi: plot.x1 as f64,
        ticks: xt,
    };
    let y = Axis {
        lo: yr.0,
        hi: yr.1,
        log: p.log_y,
        px_lo: plot.y1 as f64,
        px_hi: plot.y0 as f64,
        ticks: yt,
    };
    let legend = legend_rect(p, plot, m);
    PanelLayout {
        cell,
        plot,
        x,
        y,
        legend,
    }
}

fn x_axis_ticks(xr: (f64, f64), plot_w: i32, m: Metrics) -> Vec<Tick> {
    let mut target = ((plot_w / (7 * m.cw)) as usize).clamp(2, 12);
    loop {
        let t = linear_ticks(xr.0, xr.1, target);
        let widest = t
            .iter()
            .map(|t| text_width(&t.label, m.s) as f64)
            .fold(0.0, f64::max);
        let spacing = if t.len() > 1 {
            plot_w as f64 * (t[1].value - t[0].value) / (xr.1 - xr.0)
        } else {
            f64::INFINITY
        };
        if widest + 2.0 * m.cw as f64 <= spacing || target <= 1 {
            return t;
        }
        target -= 1;
    }
}

fn y_axis_ticks(log: bool, yr: (f64, f64), plot_h: i32, m: Metrics) -> Vec<Tick> {
    if log {
        log_ticks(yr.0, yr.1, plot_h as f64, 1.5 * m.ch as f64)
    } else {
        let target = ((plot_h / (3 * m.ch)) as usize).clamp(2, 12);
        linear_ticks(yr.0, yr.1, target)
    }
}

/// Widen one of the ranges so both have the same pixels per unit.
fn equalize(xr: (f64, f64), yr: (f64, f64), w: i32, h: i32) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (w as f64, h as f64);
    let s = (w / (xr.1 - xr.0)).min(h / (yr.1 - yr.0));
    let (xc, yc) = (0.5 * (xr.0 + xr.1), 0.5 * (yr.0 + yr.1));
    let (hx, hy) = (0.5 * w / s, 0.5 * h / s);
    ((xc - hx, xc + hx), (yc - hy, yc + hy))
}

/// A bin of a step histogram: `[left, right)` and its count.
struct Bin {
    left: f64,
    right: f64,
    count: f64,
}

/// The bins of `line` read as a histogram; bins with a non-finite edge are
/// dropped.
fn bins(line: &Line) -> Vec<Bin> {
    let n = line.xs.len().min(line.ys.len());
    let mut out = Vec::with_capacity(n);
    let mut width = 1.0;
    for i in 0..n {
        let l = line.xs[i];
        if !l.is_finite() {
            continue;
        }
        let next = line
            .xs
            .get(i + 1)
            .copied()
            .filter(|&r| i + 1 < n && r.is_finite() && r > l);
        let r = match next {
            Some(r) => {
                width = r - l;
                r
            }
            None => l + width,
        };
        out.push(Bin {
            left: l,
            right: r,
            count: line.ys[i],
        });
    }
    out
}

/// Min and max of the finite values.
fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    vals.filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
}

/// A non-degenerate linear range: `frac` of the span added each side; a
/// single value gets a band around it; nothing gives `[0, 1]`.
fn pad_linear(r: Option<(f64, f64)>, frac: f64) -> (f64, f64) {
    match r {
        None => (0.0, 1.0),
        Some((lo, hi)) => {
            let span = hi - lo;
            if !(span > f64::EPSILON * lo.abs().max(hi.abs()) && span.is_finite()) {
                let half = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
                (lo - half, lo + half)
            } else {
                (lo - frac * span, hi + frac * span)
            }
        }
    }
}

/// Whole decades around positive `r` (a little headroom first); `[1, 10]`
/// for nothing.
fn decades(r: Option<(f64, f64)>) -> (f64, f64) {
    match r {
        None => (1.0, 10.0),
        Some((lo, hi)) => {
            let e0 = (lo / 1.2).log10().floor();
            let mut e1 = (hi * 1.2).log10().ceil();
            if e1 <= e0 {
                e1 = e0 + 1.0;
            }
            (10f64.powf(e0), 10f64.powf(e1))
        }
    }
}

fn valid_range(r: Option<(f64, f64)>, log: bool) -> Option<(f64, f64)> {
    r.filter(|&(a, b)| a.is_finite() && b.is_finite() && a < b && (!log || a > 0.0))
}

/// Axis ranges of a panel from its data (or its fixed ranges).
fn data_ranges(p: &Panel) -> ((f64, f64), (f64, f64)) {
    let y_ok = |y: f64| y.is_finite() && (!p.log_y || y > 0.0);
    let (xr, yr) = if p.steps {
        let all: Vec<Bin> = p.lines.iter().flat_map(bins).collect();
        let xr = finite_range(all.iter().flat_map(|b| [b.left, b.right]));
        let yr = finite_range(all.iter().map(|b| b.count).filter(|&y| y_ok(y)));
        let x = pad_linear(xr, 0.0);
        let y = if p.log_y {
            decades(yr)
        } else {
            let (lo, hi) = yr.map_or((0.0, 1.0), |(a, b)| (a.min(0.0), b.max(0.0)));
            let (lo, hi) = pad_linear(Some((lo, hi)), 0.0);
            (lo, hi + 0.05 * (hi - lo))
        };
        (x, y)
    } else {
        let pts = || {
            p.lines.iter().flat_map(|l| {
                l.xs.iter()
                    .zip(l.ys.iter())
                    .filter(|&(&x, &y)| x.is_finite() && y_ok(y))
            })
        };
        let xr = finite_range(pts().map(|(&x, _)| x));
        let yr = finite_range(pts().map(|(_, &y)| y));
        let x = pad_linear(xr, if p.equal_axes { 0.05 } else { 0.0 });
        let y = if p.log_y {
            decades(yr)
        } else {
            pad_linear(yr, 0.05)
        };
        (x, y)
    };
    (
        valid_range(p.x_range, false).unwrap_or(xr),
        valid_range(p.y_range, p.log_y).unwrap_or(yr),
    )
}

/// Size of one legend row and the swatch length.
fn legend_rect(p: &Panel, plot: Rect, m: Metrics) -> Option<Rect> {
    if p.lines.len() < 2 {
        return None;
    }
    let widest = p
        .lines
        .iter()
        .map(|l| text_width(&l.label, m.s) as i32)
        .max()
        .unwrap_or(0);
    let w = m.gap + 3 * m.cw + m.gap + widest + m.gap;
    let h = p.lines.len() as i32 * (m.ch + m.gap) + m.gap;
    let x1 = plot.x1 - 2 * m.gap;
    let y0 = plot.y0 + 2 * m.gap;
    Some(Rect::new(
        (x1 - w).max(plot.x0),
        y0,
        x1.max(plot.x0),
        (y0 + h).min(plot.y1),
    ))
}

/// Draw `fig` into an image of `width_px x height_px`.
pub fn render(fig: &Figure) -> Image {
    let (w, h) = (fig.width_px.max(1), fig.height_px.max(1));
    let m = Metrics::new(font_scale(w, h));
    let mut cv = Canvas::new(w, h, BACKGROUND);
    if !fig.title.is_empty() {
        let ts = m.s + 1;
        let tw = text_width(&fig.title, ts) as i64;
        cv.text((w as i64 - tw) / 2, m.gap as i64, &fig.title, ts, TEXT);
    }
    for (p, lay) in fig.panels.iter().zip(layout(fig)) {
        draw_panel(&mut cv, p, &lay, m);
    }
    cv.img
}

/// Render `fig` and write it to `path` as an 8-bit RGB PNG.
pub fn write_png(path: &Path, fig: &Figure) -> std::io::Result<()> {
    let bytes = render(fig).encode_png()?;
    std::fs::write(path, bytes)
}

fn draw_panel(cv: &mut Canvas, p: &Panel, lay: &PanelLayout, m: Metrics) {
    let plot = lay.plot;
    let (px0, py0, px1, py1) = (
        plot.x0 as i64,
        plot.y0 as i64,
        plot.x1 as i64,
        plot.y1 as i64,
    );

    // Grid and data, clipped to the plot area.
    cv.set_clip(plot);
    for t in lay.x.ticks.iter().filter(|t| t.major) {
        let x = lay.x.to_px(t.value).floor() as i64;
        cv.fill_rect(x, py0, x + 1, py1, GRID, 1.0);
    }
    for t in lay.y.ticks.iter().filter(|t| t.major) {
        let y = lay.y.to_px(t.value).floor() as i64;
        cv.fill_rect(px0, y, px1, y + 1, GRID, 1.0);
    }
    if p.steps {
        // All fills first, so no bar hides another line's outline.
        for (i, line) in p.lines.iter().enumerate() {
            fill_steps(cv, &bins(line), lay, line_color(line, i));
        }
    }
    for (i, line) in p.lines.iter().enumerate() {
        let c = line_color(line, i);
        if p.steps {
            outline_steps(cv, &bins(line), lay, m.line_w, c);
        } else {
            draw_polyline(cv, &line.xs, &line.ys, lay, m.line_w, c);
        }
    }

    // Frame, ticks and text, clipped to the cell.
    cv.set_clip(lay.cell);
    cv.fill_rect(px0 - 1, py0 - 1, px1 + 1, py0, FRAME, 1.0);
    cv.fill_rect(px0 - 1, py1, px1 + 1, py1 + 1, FRAME, 1.0);
    cv.fill_rect(px0 - 1, py0, px0, py1, FRAME, 1.0);
    cv.fill_rect(px1, py0, px1 + 1, py1, FRAME, 1.0);
    let (tick, gap, ch) = (m.tick as i64, m.gap as i64, m.ch as i64);
    let glyph_h = 7 * m.s as i64;
    for t in &lay.x.ticks {
        let x = lay.x.to_px(t.value).floor() as i64;
        if x < px0 - 1 || x > px1 {
            continue;
        }
        let len = if t.major { tick } else { tick / 2 };
        cv.fill_rect(x, py1 + 1, x + 1, py1 + 1 + len, FRAME, 1.0);
        if !t.label.is_empty() {
            let tw = text_width(&t.label, m.s) as i64;
            cv.text(x - tw / 2, py1 + 1 + tick + gap, &t.label, m.s, TEXT);
        }
    }
    for t in &lay.y.ticks {
        let y = lay.y.to_px(t.value).floor() as i64;
        if y < py0 - 1 || y > py1 {
            continue;
        }
        let len = if t.major { tick } else { tick / 2 };
        cv.fill_rect(px0 - 1 - len, y, px0 - 1, y + 1, FRAME, 1.0);
        if !t.label.is_empty() {
            let tw = text_width(&t.label, m.s) as i64;
            cv.text(
                px0 - 1 - tick - gap - tw,
                y - glyph_h / 2,
                &t.label,
                m.s,
                TEXT,
            );
        }
    }
    if !p.x_label.is_empty() {
        let tw = text_width(&p.x_label, m.s) as i64;
        let y = py1 + 1 + tick + gap + ch + gap;
        cv.text((px0 + px1 - tw) / 2, y, &p.x_label, m.s, TEXT);
    }
    if !p.y_label.is_empty() {
        let tw = text_width(&p.y_label, m.s) as i64;
        let x = lay.cell.x0 as i64 + gap;
        cv.text_vertical(x, (py0 + py1 + tw) / 2, &p.y_label, m.s, TEXT);
    }
    if !p.title.is_empty() {
        let tw = text_width(&p.title, m.s) as i64;
        cv.text(
            (px0 + px1 - tw) / 2,
            lay.cell.y0 as i64 + gap,
            &p.title,
            m.s,
            TEXT,
        );
    }
    if let Some(r) = lay.legend {
        draw_legend(cv, p, r, m);
    }
    cv.set_clip(cv.full());
}

fn line_color(line: &Line, index: usize) -> [u8; 3] {
    line.color.unwrap_or(PALETTE[index % PALETTE.len()])
}

fn draw_legend(cv: &mut Canvas, p: &Panel, r: Rect, m: Metrics) {
    cv.set_clip(r);
    let (x0, y0, x1, y1) = (r.x0 as i64, r.y0 as i64, r.x1 as i64, r.y1 as i64);
    cv.fill_rect(x0, y0, x1, y1, BACKGROUND, 0.9);
    cv.fill_rect(x0, y0, x1, y0 + 1, FRAME, 1.0);
    cv.fill_rect(x0, y1 - 1, x1, y1, FRAME, 1.0);
    cv.fill_rect(x0, y0, x0 + 1, y1, FRAME, 1.0);
    cv.fill_rect(x1 - 1, y0, x1, y1, FRAME, 1.0);
    let (gap, ch, cw) = (m.gap as i64, m.ch as i64, m.cw as i64);
    for (i, line) in p.lines.iter().enumerate() {
        let row_y = y0 + gap + i as i64 * (ch + gap);
        let mid = row_y as f64 + 3.5 * m.s as f64;
        let sx = (x0 + gap) as f64;
        cv.line(
            sx,
            mid,
            sx + 3.0 * cw as f64,
            mid,
            2.0 * m.line_w,
            line_color(line, i),
        );
        cv.text(x0 + gap + 3 * cw + gap, row_y, &line.label, m.s, TEXT);
    }
}

/// Draw a polyline through `(xs[i], ys[i])`, breaking it at invalid
/// points.
fn draw_polyline(cv: &mut Canvas, xs: &[f64], ys: &[f64], lay: &PanelLayout, w: f64, c: [u8; 3]) {
    let n = xs.len().min(ys.len());
    let map = |i: usize| -> Option<(f64, f64)> {
        let (px, py) = (lay.x.to_px(xs[i]), lay.y.to_px(ys[i]));
        (px.is_finite() && py.is_finite()).then_some((px, py))
    };
    let monotonic = {
        let mut last = f64::NEG_INFINITY;
        xs[..n].iter().filter(|x| x.is_finite()).all(|&x| {
            let ok = x >= last;
            last = x;
            ok
        })
    };
    if monotonic && n > 2 * lay.plot.width().max(1) as usize {
        draw_columns(cv, n, map, Pen { w, c });
    } else {
        draw_dedup(cv, n, map, Pen { w, c });
    }
}

/// A polyline's width and colour.
#[derive(Clone, Copy)]
struct Pen {
    w: f64,
    c: [u8; 3],
}

impl Pen {
    /// The segment from `p` to `q` (a dot where they are one point).
    fn stroke(self, cv: &mut Canvas, p: (f64, f64), q: (f64, f64)) {
        cv.line(p.0, p.1, q.0, q.1, self.w, self.c);
    }
}

/// Every segment, skipping points that stay in the pen's pixel.
fn draw_dedup(cv: &mut Canvas, n: usize, map: impl Fn(usize) -> Option<(f64, f64)>, style: Pen) {
    let same_pixel =
        |a: (f64, f64), b: (f64, f64)| a.0.floor() == b.0.floor() && a.1.floor() == b.1.floor();
    let mut pen: Option<(f64, f64)> = None;
    let mut drew = false;
    let dot = |cv: &mut Canvas, p: (f64, f64)| style.stroke(cv, p, p);
    for i in 0..n {
        match (map(i), pen) {
            (None, Some(p)) => {
                if !drew {
                    dot(cv, p);
                }
                pen = None;
            }
            (None, None) => {}
            (Some(q), None) => {
                pen = Some(q);
                drew = false;
            }
            (Some(q), Some(p)) => {
                if !same_pixel(p, q) {
                    style.stroke(cv, p, q);
                    pen = Some(q);
                    drew = true;
                }
            }
        }
    }
    if let (Some(p), false) = (pen, drew) {
        dot(cv, p);
    }
}

/// Per pixel column: a vertical stroke from the column's minimum to its
/// maximum, joined to the neighbouring columns' last and first points.
fn draw_columns(cv: &mut Canvas, n: usize, map: impl Fn(usize) -> Option<(f64, f64)>, style: Pen) {
    struct Bucket {
        col: f64,
        first: (f64, f64),
        last: (f64, f64),
        ymin: f64,
        ymax: f64,
    }
    let mut prev: Option<(f64, f64)> = None;
    let mut cur: Option<Bucket> = None;
    let flush = |cv: &mut Canvas, b: Bucket, prev: &mut Option<(f64, f64)>| {
        if let Some(p) = *prev {
            style.stroke(cv, p, b.first);
        }
        style.stroke(cv, (b.first.0, b.ymin), (b.first.0, b.ymax));
        *prev = Some(b.last);
    };
    for i in 0..n {
        let Some(q) = map(i) else {
            if let Some(b) = cur.take() {
                flush(cv, b, &mut prev);
            }
            prev = None;
            continue;
        };
        let col = q.0.floor();
        match &mut cur {
            Some(b) if b.col == col => {
                b.last = q;
                b.ymin = b.ymin.min(q.1);
                b.ymax = b.ymax.max(q.1);
            }
            _ => {
                if let Some(b) = cur.take() {
                    flush(cv, b, &mut prev);
                }
                cur = Some(Bucket {
                    col,
                    first: q,
                    last: q,
                    ymin: q.1,
                    ymax: q.1,
                });
            }
        }
    }
    if let Some(b) = cur.take() {
        flush(cv, b, &mut prev);
    }
}

/// The value histogram bars rise from: 0, or the bottom of a log axis.
fn steps_base(lay: &PanelLayout) -> f64 {
    if lay.y.log {
        lay.y.lo
    } else {
        0.0
    }
}

/// Whether a bin's count is drawn as a bar.
fn count_ok(lay: &PanelLayout, y: f64) -> bool {
    y.is_finite() && (!lay.y.log || y > 0.0)
}

/// Translucent bars of a step histogram: per pixel column, the tallest bar
/// covering it, so 1e6 bins cost no more than the plot is wide.
fn fill_steps(cv: &mut Canvas, bins: &[Bin], lay: &PanelLayout, c: [u8; 3]) {
    let plot = lay.plot;
    let base_px = lay.y.to_px(steps_base(lay));
    let ncols = plot.width().max(0) as usize;
    let mut tops = vec![f64::INFINITY; ncols];
    for b in bins.iter().filter(|b| count_ok(lay, b.count)) {
        let (l, r) = (lay.x.to_px(b.left), lay.x.to_px(b.right));
        let top = lay.y.to_px(b.count).max(plot.y0 as f64 - 1.0);
        let c0 = (l.floor() as i64 - plot.x0 as i64).clamp(0, ncols as i64);
        let c1 = (r.ceil() as i64 - plot.x0 as i64).clamp(c0 + 1, ncols as i64);
        for t in tops.iter_mut().take(c1 as usize).skip(c0 as usize) {
            *t = t.min(top);
        }
    }
    let base_row = base_px.round().min(plot.y1 as f64) as i64;
    for (k, &t) in tops.iter().enumerate() {
        if t.is_finite() {
            let x = plot.x0 as i64 + k as i64;
            cv.fill_rect(x, t.round() as i64, x + 1, base_row, c, FILL_ALPHA);
        }
    }
}

/// The outline of a step histogram.
fn outline_steps(cv: &mut Canvas, bins: &[Bin], lay: &PanelLayout, w: f64, c: [u8; 3]) {
    let base = steps_base(lay);
    // Outline as a polyline: up and across each bin, down to the base
    // where bins are not contiguous.
    let mut xs = Vec::with_capacity(bins.len() * 2 + 4);
    let mut ys = Vec::with_capacity(bins.len() * 2 + 4);
    let mut prev_right: Option<f64> = None;
    for b in bins {
        let y = if count_ok(lay, b.count) {
            b.count
        } else {
            base
        };
        if prev_right != Some(b.left) {
            if prev_right.is_some() {
                ys.push(base);
                xs.push(*xs.last().unwrap_or(&b.left));
                xs.push(f64::NAN);
                ys.push(f64::NAN);
            }
            xs.push(b.left);
            ys.push(base);
        }
        xs.push(b.left);
        ys.push(y);
        xs.push(b.right);
        ys.push(y);
        prev_right = Some(b.right);
    }
    if let Some(r) = prev_right {
        xs.push(r);
        ys.push(base);
    }
    draw_polyline(cv, &xs, &ys, lay, w, c);
}
