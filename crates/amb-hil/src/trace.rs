//! The plant trace: one row per tick, a lock-free hand-off to a recorder
//! thread, the trace digest, CSV output and the run's displacement summary.
use std::io::Write;
use std::sync::Arc;
use std::thread::JoinHandle;

use crossbeam::queue::ArrayQueue;

use amb_plant::Observation;
use amb_signals::{AXES, AXIS_NAMES, COILS};

/// One tick of the plant trace.
///
/// Everything but the `wall_*` fields is physics and goes into the digest:
/// the same config and inputs give the same bits on every link.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TraceRow {
    /// Tick index k.
    pub tick: u32,
    /// Plant time at the start of the tick, s.
    pub time_s: f64,
    /// Sensor ADC counts published at this tick (sample k).
    pub sensor_counts: [i16; AXES],
    /// `answers_tick` of the command applied during this tick
    /// (`u32::MAX`: none yet).
    pub applied_answers_tick: u32,
    /// Flags of the applied command.
    pub applied_flags: u16,
    /// Coil current references applied during this tick, counts.
    pub applied_coil_counts: [u16; COILS],
    /// Physical state at the start of the tick.
    pub obs: Observation,
    /// Wall clock: wake-up latency of this tick, ns (0 in lockstep).
    pub wall_wakeup_latency_ns: u64,
    /// Wall clock: sample-k-sent to its answer received, ns (0 if unknown).
    pub wall_loop_latency_ns: u64,
    /// The amplifiers were off during this tick (the board's command
    /// watchdog had tripped): the applied command was not followed.
    pub amplifiers_off: bool,
    /// A tick of the landing after a stop request
    /// ([`crate::plant_loop::PlantLoopConfig::landing_ticks`]): recorded,
    /// but not judged for levitation (the rotor is being set down).
    pub landing: bool,
    /// A timed fault injected at this tick (the last one, if several).
    pub fault: Option<crate::faults::FaultKind>,
}

/// FNV-1a, 64 bit: a small, fixed, dependency-free hash of the exact bits.
#[derive(Clone, Copy, Debug)]
pub struct Digest(u64);

impl Default for Digest {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Digest {
    #[inline]
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    /// Adds the physics fields of one row (wall-clock fields left out).
    pub fn add_row(&mut self, r: &TraceRow) {
        self.bytes(&r.tick.to_le_bytes());
        self.f64s(&[r.time_s]);
        for c in r.sensor_counts {
            self.bytes(&c.to_le_bytes());
        }
        self.bytes(&r.applied_answers_tick.to_le_bytes());
        self.bytes(&r.applied_flags.to_le_bytes());
        for c in r.applied_coil_counts {
            self.bytes(&c.to_le_bytes());
        }
        self.f64s(&r.obs.sensor_displacement_m);
        self.f64s(&r.obs.coil_current_a);
        self.f64s(&r.obs.amb_force_n);
    }
    /// The digest as 16 hex digits.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// What the recorder learned from the whole trace.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TraceSummary {
    /// Rows recorded.
    pub rows: u64,
    /// Digest of the physics fields of every row, in order.
    pub digest: String,
    /// Largest |displacement| per sensor axis after the settling time, um.
    pub max_abs_displacement_um: [f64; AXES],
    /// Every sensor axis stayed within the levitation band after settling.
    pub levitated: bool,
    /// Rows with a touchdown bearing in contact (any normal force).
    pub contact_rows: u64,
    /// Rows in contact that were judged for levitation (after settling,
    /// not landing): a rotor that should have been levitated but was on
    /// a TDB.
    pub judged_contact_rows: u64,
    /// Plant time of the first and the last row in contact, s.
    pub first_contact_s: Option<f64>,
    /// See `first_contact_s`.
    pub last_contact_s: Option<f64>,
    /// Plant time of the last row after settling with a sensor axis outside
    /// the levitation band, s.
    pub last_out_of_band_s: Option<f64>,
    /// Plant time of the last row, s.
    pub end_s: f64,
    /// Rows with the amplifiers off.
    pub amplifiers_off_rows: u64,
}

impl TraceSummary {
    /// The rotor touched a touchdown bearing during the run.
    pub fn touchdown(&self) -> bool {
        self.contact_rows > 0
    }

    /// The rotor touched down and was levitated again: for the last
    /// `hold_s` of the run it was clear of every TDB and inside the
    /// levitation band.
    pub fn relevitated(&self, hold_s: f64) -> bool {
        let since = self.end_s - hold_s;
        self.touchdown()
            && since > 0.0
            && self.last_contact_s.is_some_and(|t| t < since)
            && self.last_out_of_band_s.is_none_or(|t| t < since)
    }
}

/// Settings of the displacement summary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevitationCheck {
    /// Rows before this plant time are not judged, s.
    pub settle_s: f64,
    /// Allowed |displacement| per sensor axis, m (`amb_cli::levitation_check`: half the touchdown clearance).
    pub band_m: [f64; AXES],
}

/// Consumes rows in tick order: digest, displacement summary, optional CSV.
pub struct TraceSink {
    digest: Digest,
    check: LevitationCheck,
    max_abs_m: [f64; AXES],
    rows: u64,
    judged: u64,
    contact_rows: u64,
    judged_contact_rows: u64,
    first_contact_s: Option<f64>,
    last_contact_s: Option<f64>,
    last_out_of_band_s: Option<f64>,
    end_s: f64,
    amplifiers_off_rows: u64,
    csv: Option<std::io::BufWriter<std::fs::File>>,
}

/// The type of a trace column's values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnType {
    /// 64-bit float.
    F64,
    /// Integer of this many bits, signed or not.
    Int {
        /// Bits: 8, 16, 32 or 64.
        bits: u8,
        /// Signed.
        signed: bool,
    },
}

/// One column of the trace (the CSV's and the recording's).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Column {
    /// Name, ending in its unit (`disp_x1_m`).
    pub name: String,
    /// Unit as text (`m`, `A`, `N`, `counts`, `ns`, `s`; empty: none).
    pub unit: &'static str,
    /// Value type.
    pub kind: ColumnType,
}

/// Every column of the trace in order, with its unit and type: the CSV
/// header, the recording's channels ([`row_values`] gives a row's values).
pub fn columns() -> Vec<Column> {
    let int = |bits, signed| ColumnType::Int { bits, signed };
    let mut c = Vec::new();
    let mut add =
        |name: String, unit: &'static str, kind: ColumnType| c.push(Column { name, unit, kind });
    add("tick".into(), "", int(32, false));
    add("time_s".into(), "s", ColumnType::F64);
    for a in AXIS_NAMES {
        add(format!("sensor_{a}_counts"), "counts", int(16, true));
    }
    // -1: no command applied yet.
    add("applied_answers_tick".into(), "", int(64, true));
    add("applied_flags".into(), "", int(16, false));
    for a in AXIS_NAMES {
        add(format!("coil_{a}_pos_ref_counts"), "counts", int(16, false));
        add(format!("coil_{a}_neg_ref_counts"), "counts", int(16, false));
    }
    for a in AXIS_NAMES {
        add(format!("disp_{a}_m"), "m", ColumnType::F64);
    }
    for a in AXIS_NAMES {
        add(format!("coil_{a}_pos_a"), "A", ColumnType::F64);
        add(format!("coil_{a}_neg_a"), "A", ColumnType::F64);
    }
    for a in ["x_amb1", "y_amb1", "x_amb2", "y_amb2", "z_thrust"] {
        add(format!("force_{a}_n"), "N", ColumnType::F64);
    }
    add("wall_wakeup_latency_ns".into(), "ns", int(64, false));
    add("wall_loop_latency_ns".into(), "ns", int(64, false));
    for t in ["tdb1", "tdb2", "tdb_axial"] {
        add(format!("{t}_normal_force_n"), "N", ColumnType::F64);
    }
    add("amplifiers_off_flag".into(), "", int(8, false));
    c
}

/// Columns of the trace.
pub const COLUMNS: usize = 2 + AXES + 2 + COILS + AXES + COILS + AXES + 2 + 3 + 1;

/// A row's values in [`columns`] order, as `f64` (every integer column's
/// value is exact: all are below 2^53).
pub fn row_values(r: &TraceRow) -> [f64; COLUMNS] {
    let mut v = [0.0; COLUMNS];
    let mut i = 0;
    let mut put = |x: f64| {
        v[i] = x;
        i += 1;
    };
    put(r.tick as f64);
    put(r.time_s);
    r.sensor_counts.iter().for_each(|&c| put(c as f64));
    put(if r.applied_answers_tick == u32::MAX {
        -1.0
    } else {
        r.applied_answers_tick as f64
    });
    put(r.applied_flags as f64);
    r.applied_coil_counts.iter().for_each(|&c| put(c as f64));
    r.obs.sensor_displacement_m.iter().for_each(|&x| put(x));
    r.obs.coil_current_a.iter().for_each(|&x| put(x));
    r.obs.amb_force_n.iter().for_each(|&x| put(x));
    put(r.wall_wakeup_latency_ns as f64);
    put(r.wall_loop_latency_ns as f64);
    r.obs.tdb_normal_force_n.iter().for_each(|&x| put(x));
    put(r.amplifiers_off as u8 as f64);
    v
}

/// CSV header: every column with its unit.
pub fn csv_header() -> String {
    columns()
        .iter()
        .map(|c| c.name.as_str())
        .collect::<Vec<_>>()
        .join(",")
}

impl TraceSink {
    /// A sink; `csv_path` writes the trace as CSV.
    pub fn new(
        check: LevitationCheck,
        csv_path: Option<&std::path::Path>,
    ) -> std::io::Result<Self> {
        let csv = match csv_path {
            Some(p) => {
                let f = std::fs::File::create(p).map_err(|e| {
                    std::io::Error::new(
                        e.kind(),
                        format!("cannot create trace file {}: {e}", p.display()),
                    )
                })?;
                let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
                writeln!(w, "{}", csv_header())?;
                Some(w)
            }
            None => None,
        };
        Ok(Self {
            digest: Digest::default(),
            check,
            max_abs_m: [0.0; AXES],
            rows: 0,
            judged: 0,
            contact_rows: 0,
            judged_contact_rows: 0,
            first_contact_s: None,
            last_contact_s: None,
            last_out_of_band_s: None,
            end_s: 0.0,
            amplifiers_off_rows: 0,
            csv,
        })
    }

    /// Takes one row.
    pub fn push(&mut self, r: &TraceRow) -> std::io::Result<()> {
        self.digest.add_row(r);
        self.rows += 1;
        self.end_s = r.time_s;
        if r.time_s >= self.check.settle_s && !r.landing {
            self.judged += 1;
            for (m, d) in self.max_abs_m.iter_mut().zip(r.obs.sensor_displacement_m) {
                *m = m.max(d.abs());
            }
            let out = r
                .obs
                .sensor_displacement_m
                .iter()
                .zip(self.check.band_m)
                .any(|(d, b)| d.abs() >= b);
            if out {
                self.last_out_of_band_s = Some(r.time_s);
            }
        }
        if r.obs.tdb_normal_force_n.iter().any(|f| *f > 0.0) {
            self.contact_rows += 1;
            if r.time_s >= self.check.settle_s && !r.landing {
                self.judged_contact_rows += 1;
            }
            self.first_contact_s.get_or_insert(r.time_s);
            self.last_contact_s = Some(r.time_s);
        }
        if r.amplifiers_off {
            self.amplifiers_off_rows += 1;
        }
        if let Some(w) = self.csv.as_mut() {
            write!(w, "{},{:e}", r.tick, r.time_s)?;
            for c in r.sensor_counts {
                write!(w, ",{c}")?;
            }
            let at = if r.applied_answers_tick == u32::MAX {
                -1
            } else {
                r.applied_answers_tick as i64
            };
            write!(w, ",{at},{}", r.applied_flags)?;
            for c in r.applied_coil_counts {
                write!(w, ",{c}")?;
            }
            for v in r
                .obs
                .sensor_displacement_m
                .iter()
                .chain(&r.obs.coil_current_a)
                .chain(&r.obs.amb_force_n)
            {
                // `{:e}` of an f64 is the shortest representation that
                // round-trips: the CSV holds the exact bits.
                write!(w, ",{v:e}")?;
            }
            write!(
                w,
                ",{},{}",
                r.wall_wakeup_latency_ns, r.wall_loop_latency_ns
            )?;
            for f in r.obs.tdb_normal_force_n {
                write!(w, ",{f:e}")?;
            }
            writeln!(w, ",{}", r.amplifiers_off as u8)?;
        }
        Ok(())
    }

    /// Flushes the CSV and returns the summary.
    pub fn finish(mut self) -> std::io::Result<TraceSummary> {
        if let Some(w) = self.csv.as_mut() {
            w.flush()?;
        }
        let levitated = self.judged > 0
            && self
                .max_abs_m
                .iter()
                .zip(self.check.band_m)
                .all(|(m, b)| m.is_finite() && *m < b);
        Ok(TraceSummary {
            rows: self.rows,
            digest: self.digest.hex(),
            max_abs_displacement_um: self.max_abs_m.map(|m| m * 1e6),
            levitated,
            contact_rows: self.contact_rows,
            judged_contact_rows: self.judged_contact_rows,
            first_contact_s: self.first_contact_s,
            last_contact_s: self.last_contact_s,
            last_out_of_band_s: self.last_out_of_band_s,
            end_s: self.end_s,
            amplifiers_off_rows: self.amplifiers_off_rows,
        })
    }
}

/// The real-time side of the recorder: a preallocated lock-free queue.
/// `push` never blocks or allocates; a full queue is counted.
#[derive(Clone)]
pub struct RecordTx {
    q: Arc<ArrayQueue<TraceRow>>,
}

impl RecordTx {
    /// Hands one row to the recorder thread; `false` if the queue was full
    /// (the row is lost and the caller counts it).
    #[inline]
    pub fn push(&self, r: TraceRow) -> bool {
        self.q.push(r).is_ok()
    }

    /// A record queue of `capacity` rows and its receiving end, for a
    /// consumer of the rows other than [`Recorder`] (the sensitivity
    /// measurement's DFT).
    pub fn queue(capacity: usize) -> (RecordTx, Arc<ArrayQueue<TraceRow>>) {
        let q = Arc::new(ArrayQueue::new(capacity.max(16)));
        (RecordTx { q: q.clone() }, q)
    }
}

/// The recorder thread: drains the queue into a [`TraceSink`].
pub struct Recorder {
    stop: Arc<std::sync::atomic::AtomicBool>,
    handle: JoinHandle<std::io::Result<TraceSummary>>,
    forward_dropped: Arc<std::sync::atomic::AtomicU64>,
}

impl Recorder {
    /// Starts the recorder thread with a queue of `capacity` rows.
    pub fn start(sink: TraceSink, capacity: usize) -> (RecordTx, Recorder) {
        Self::start_forwarding(sink, capacity, None)
    }

    /// [`Recorder::start`], handing each row on to `forward` after the
    /// sink took it (the live side channel, [`crate::live`]); a full
    /// `forward` queue loses the row there, counted in the returned
    /// counter, never in the trace.
    pub fn start_forwarding(
        sink: TraceSink,
        capacity: usize,
        forward: Option<Arc<ArrayQueue<TraceRow>>>,
    ) -> (RecordTx, Recorder) {
        let q = Arc::new(ArrayQueue::new(capacity.max(16)));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let forward_dropped = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (q2, stop2, fd2) = (q.clone(), stop.clone(), forward_dropped.clone());
        let handle = std::thread::Builder::new()
            .name("amb-recorder".into())
            .spawn(move || {
                let mut sink = sink;
                loop {
                    let stopping = stop2.load(std::sync::atomic::Ordering::Acquire);
                    let mut n = 0;
                    while let Some(r) = q2.pop() {
                        sink.push(&r)?;
                        if let Some(f) = &forward {
                            if f.push(r).is_err() {
                                fd2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            }
                        }
                        n += 1;
                    }
                    if stopping {
                        break;
                    }
                    if n == 0 {
                        std::thread::sleep(std::time::Duration::from_millis(1));
                    }
                }
                sink.finish()
            })
            .expect("spawn recorder thread");
        (
            RecordTx { q },
            Recorder {
                stop,
                handle,
                forward_dropped,
            },
        )
    }

    /// Rows the forward queue could not take so far.
    pub fn forward_dropped(&self) -> u64 {
        self.forward_dropped
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Drains what is left, flushes and returns the summary.
    pub fn finish(self) -> std::io::Result<TraceSummary> {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        self.handle
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("recorder thread panicked")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(tick: u32, x: f64) -> TraceRow {
        let mut r = TraceRow {
            tick,
            time_s: tick as f64 * 1e-4,
            ..Default::default()
        };
        r.obs.sensor_displacement_m = [x, -x, x, -x, 0.0];
        r
    }

    fn check() -> LevitationCheck {
        LevitationCheck {
            settle_s: 0.2,
            band_m: [30e-6; AXES],
        }
    }

    #[test]
    fn digest_ignores_wall_clock_but_not_physics() {
        let mut a = Digest::default();
        let mut b = Digest::default();
        let mut c = Digest::default();
        let r = row(3, 1e-6);
        let mut r_wall = r;
        r_wall.wall_wakeup_latency_ns = 12345;
        r_wall.wall_loop_latency_ns = 999;
        let mut r_bit = r;
        r_bit.obs.coil_current_a[9] = f64::from_bits(1); // one bit differs
        a.add_row(&r);
        b.add_row(&r_wall);
        c.add_row(&r_bit);
        assert_eq!(a.hex(), b.hex());
        assert_ne!(a.hex(), c.hex());
    }

    #[test]
    fn levitation_judged_after_settling_only() {
        let mut s = TraceSink::new(check(), None).unwrap();
        s.push(&row(0, 100e-6)).unwrap(); // t = 0: not judged
        s.push(&row(2000, 10e-6)).unwrap();
        s.push(&row(3000, -12e-6)).unwrap();
        let sum = s.finish().unwrap();
        assert!(sum.levitated);
        assert!((sum.max_abs_displacement_um[0] - 12.0).abs() < 1e-9);
        let mut s = TraceSink::new(check(), None).unwrap();
        s.push(&row(2500, 31e-6)).unwrap();
        assert!(!s.finish().unwrap().levitated);
    }

    #[test]
    fn csv_has_a_unit_on_every_column_and_round_trips_bits() {
        let dir = std::env::temp_dir().join(format!("amb-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.csv");
        let mut s = TraceSink::new(check(), Some(&p)).unwrap();
        let r = row(1, 1.0 / 3.0 * 1e-5);
        s.push(&r).unwrap();
        s.finish().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let units = [
            "_s", "_counts", "_m", "_a", "_n", "_ns", "_tick", "_flags", "_flag", "tick",
        ];
        for h in &head {
            assert!(
                units.iter().any(|u| h.ends_with(u)),
                "column {h} has no unit"
            );
        }
        let vals: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(vals.len(), head.len());
        let i = head.iter().position(|h| *h == "disp_x1_m").unwrap();
        assert_eq!(
            vals[i].parse::<f64>().unwrap().to_bits(),
            r.obs.sensor_displacement_m[0].to_bits()
        );
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn the_column_table_and_the_values_of_a_row_agree_with_the_csv() {
        assert_eq!(columns().len(), COLUMNS);
        let dir = std::env::temp_dir().join(format!("amb-cols-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.csv");
        let mut s = TraceSink::new(check(), Some(&p)).unwrap();
        let mut r = row(7, 2.5e-6);
        r.applied_coil_counts[3] = 1234;
        r.wall_loop_latency_ns = 4321;
        r.amplifiers_off = true;
        s.push(&r).unwrap();
        s.finish().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let vals: Vec<f64> = text
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .map(|x| x.parse().unwrap())
            .collect();
        let mine = row_values(&r);
        assert_eq!(vals.len(), mine.len());
        for (i, (a, b)) in vals.iter().zip(mine).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "column {i}");
        }
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn recorder_thread_sees_every_row_in_order() {
        let sink = TraceSink::new(check(), None).unwrap();
        let (tx, rec) = Recorder::start(sink, 64);
        let mut expect = TraceSink::new(check(), None).unwrap();
        for k in 0..10_000u32 {
            let r = row(k, (k as f64).sin() * 1e-6);
            while !tx.push(r) {
                std::thread::yield_now();
            }
            expect.push(&r).unwrap();
        }
        let got = rec.finish().unwrap();
        assert_eq!(got, expect.finish().unwrap());
        assert_eq!(got.rows, 10_000);
    }
}
