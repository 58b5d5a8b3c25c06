//! The drop log, the black box of an AMB controller: a preallocated ring of
//! the last seconds of the trace at full rate; a trigger (a touchdown, a
//! watchdog trip, a fault, a displacement over a threshold, a request from
//! a front end) saves the time before and after it to an MDF4 file
//! ([`crate::recording`]'s layout). A trigger that comes while a capture
//! runs extends it (the time after counts from the newest trigger) as far
//! as the ring holds, so a spurious trip just before the real one does not
//! cut the real one's record short. Runs in the plant's live thread, off
//! the real-time loop.
use std::path::{Path, PathBuf};

use amb_tap::Event;

use crate::recording::TraceRecording;
use crate::trace::TraceRow;

/// Settings of the drop log.
#[derive(Clone, Debug, PartialEq)]
pub struct DropLogConfig {
    /// Directory the files go to (created if missing).
    pub dir: PathBuf,
    /// Time kept before the trigger, s; 0..=60.
    pub pre_s: f64,
    /// Time recorded after the trigger, s; 0..=60.
    pub post_s: f64,
    /// Trigger when a sensor axis' |displacement| first exceeds this, m;
    /// `None`: no threshold trigger.
    pub threshold_m: Option<f64>,
    /// Trigger on the first contact with a touchdown bearing.
    pub on_touchdown: bool,
    /// Trigger on a command-watchdog trip (the amplifiers off).
    pub on_watchdog: bool,
    /// Trigger on an injected fault.
    pub on_fault: bool,
    /// At most this many files per run; later triggers are counted.
    pub max_files: usize,
}

impl Default for DropLogConfig {
    /// 1 s before and after; touchdown, watchdog and faults trigger; at most
    /// 16 files.
    fn default() -> Self {
        Self {
            dir: PathBuf::from("."),
            pre_s: 1.0,
            post_s: 1.0,
            threshold_m: None,
            on_touchdown: true,
            on_watchdog: true,
            on_fault: true,
            max_files: 16,
        }
    }
}

/// A capture in progress.
struct Capture {
    first_tick: u64,
    trigger_tick: u64,
    trigger_time_s: f64,
    reason: String,
    /// The last tick of the capture.
    until_tick: u64,
    /// Later triggers that extended it.
    extended: u64,
}

/// The ring and its triggers.
pub struct DropLog {
    cfg: DropLogConfig,
    instance: String,
    header: String,
    ring: Vec<TraceRow>,
    /// Next slot to write.
    head: usize,
    /// Rows in the ring.
    len: usize,
    pre_ticks: u64,
    post_ticks: u64,
    capture: Option<Capture>,
    /// Recent events (the ring's time span), for the file.
    events: Vec<Event>,
    saved: Vec<PathBuf>,
    /// Triggers that came while a capture ran or after `max_files`.
    pub ignored_triggers: u64,
    above_threshold: bool,
}

impl DropLog {
    /// A drop log for a loop at `rate_hz`; the ring (pre + post time, one
    /// row per tick) is allocated here, once.
    /// `header` (`key=value; ...` facts of the rig) goes into every file's
    /// header comment.
    pub fn new(
        cfg: DropLogConfig,
        rate_hz: f64,
        instance: &str,
        header: &str,
    ) -> std::io::Result<Self> {
        std::fs::create_dir_all(&cfg.dir).map_err(|e| {
            std::io::Error::new(
                e.kind(),
                format!(
                    "cannot create the drop-log directory {}: {e}",
                    cfg.dir.display()
                ),
            )
        })?;
        let pre_ticks = (cfg.pre_s * rate_hz).round() as u64;
        let post_ticks = (cfg.post_s * rate_hz).round() as u64;
        // Room for one extension by a whole `post` time.
        let cap = (pre_ticks + 2 * post_ticks + 1) as usize;
        Ok(Self {
            ring: vec![TraceRow::default(); cap],
            head: 0,
            len: 0,
            pre_ticks,
            post_ticks,
            capture: None,
            events: Vec::with_capacity(256),
            saved: Vec::new(),
            ignored_triggers: 0,
            above_threshold: false,
            instance: instance.into(),
            header: header.into(),
            cfg,
        })
    }

    /// The settings.
    pub fn config(&self) -> &DropLogConfig {
        &self.cfg
    }

    /// Files saved so far.
    pub fn saved(&self) -> &[PathBuf] {
        &self.saved
    }

    /// A capture is running.
    pub fn capturing(&self) -> bool {
        self.capture.is_some()
    }

    /// Starts a capture at the row of `tick` (plant time `time_s`) because
    /// of `reason`, or extends the running one so that it ends `post_s`
    /// after `tick`. If the ring cannot hold the extended capture, the
    /// running one is saved as it is (ending at the newest row) and a new
    /// one starts at `tick`; its path is returned then. `Ok(false)`
    /// (counted) once the file limit is reached.
    pub fn trigger(
        &mut self,
        tick: u64,
        time_s: f64,
        reason: &str,
    ) -> std::io::Result<(bool, Option<PathBuf>)> {
        let cap = self.ring.len() as u64;
        let mut saved = None;
        if let Some(c) = &mut self.capture {
            let until = tick + self.post_ticks;
            if until - c.first_tick < cap {
                c.until_tick = c.until_tick.max(until);
                c.extended += 1;
                return Ok((true, None));
            }
            saved = Some(self.save()?);
        }
        if self.saved.len() >= self.cfg.max_files {
            self.ignored_triggers += 1;
            return Ok((false, saved));
        }
        self.capture = Some(Capture {
            first_tick: tick.saturating_sub(self.pre_ticks),
            trigger_tick: tick,
            trigger_time_s: time_s,
            reason: reason.into(),
            until_tick: tick + self.post_ticks,
            extended: 0,
        });
        Ok((true, saved))
    }

    /// Keeps an event for the file (events older than the ring's span
    /// are forgotten).
    pub fn event(&mut self, e: &Event) {
        let span_s = self.ring.len() as f64 * 2.0;
        let now = e.time_s;
        if self.events.len() >= 256 {
            self.events.retain(|x| now - x.time_s < span_s);
            if self.events.len() >= 256 {
                self.events.remove(0);
            }
        }
        self.events.push(*e);
    }

    /// Checks the threshold trigger on `r`: the tick at which a sensor
    /// axis first went over it (again), else `None`.
    pub fn threshold_crossed(&mut self, r: &TraceRow) -> Option<String> {
        let lim = self.cfg.threshold_m?;
        let over = r
            .obs
            .sensor_displacement_m
            .iter()
            .position(|x| x.abs() > lim);
        let was = self.above_threshold;
        self.above_threshold = over.is_some();
        match (was, over) {
            (false, Some(i)) => Some(format!(
                "|disp_{}| over {:.1} um",
                amb_signals::AXIS_NAMES[i],
                lim * 1e6
            )),
            _ => None,
        }
    }

    /// Takes one row into the ring; when a capture's time after its
    /// trigger is complete, saves the file and returns its path.
    pub fn row(&mut self, r: &TraceRow) -> Option<std::io::Result<PathBuf>> {
        let cap = self.ring.len();
        self.ring[self.head] = *r;
        self.head = (self.head + 1) % cap;
        self.len = (self.len + 1).min(cap);
        let done = self
            .capture
            .as_ref()
            .is_some_and(|c| r.tick as u64 >= c.until_tick);
        done.then(|| self.save())
    }

    /// Saves a capture in progress with the rows there are (the run
    /// ended); `None` if none runs.
    pub fn finish(&mut self) -> Option<std::io::Result<PathBuf>> {
        self.capture.is_some().then(|| self.save())
    }

    fn save(&mut self) -> std::io::Result<PathBuf> {
        let c = self.capture.take().expect("a capture to save");
        let cap = self.ring.len();
        let first_tick = c.first_tick;
        let path = self
            .cfg
            .dir
            .join(format!("drop-{}-{:010}.mf4", self.instance, c.trigger_tick));
        let comment = format!(
            "amb drop log of instance {}: triggered by {} at tick {} (plant time {:.6} s), extended by {} later triggers to tick {}; {:.3} s before and {:.3} s after the last trigger at full rate; {}",
            self.instance, c.reason, c.trigger_tick, c.trigger_time_s, c.extended, c.until_tick, self.cfg.pre_s, self.cfg.post_s, self.header
        );
        let rows = self.len;
        let start = (self.head + cap - rows) % cap;
        let write = |path: &Path| -> Result<(), amb_mdf::MdfError> {
            let mut rec = TraceRecording::create(path, &comment)?;
            for i in 0..rows {
                let r = &self.ring[(start + i) % cap];
                if (r.tick as u64) >= first_tick {
                    rec.row(r)?;
                }
            }
            let t0 = self.ring[start].time_s;
            for e in self.events.iter().filter(|e| e.time_s >= t0) {
                rec.event(e)?;
            }
            rec.finish().map(|_| ())
        };
        write(&path).map_err(std::io::Error::other)?;
        self.saved.push(path.clone());
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(tick: u32) -> TraceRow {
        TraceRow {
            tick,
            time_s: tick as f64 * 1e-3,
            ..Default::default()
        }
    }

    #[test]
    fn a_trigger_saves_the_time_before_and_after_it_and_one_capture_runs_at_a_time() {
        let dir = std::env::temp_dir().join(format!("amb-droplog-{}", std::process::id()));
        let cfg = DropLogConfig {
            dir: dir.clone(),
            pre_s: 0.1,
            post_s: 0.05,
            ..Default::default()
        };
        let mut d = DropLog::new(cfg, 1000.0, "t", "rate_hz=1000").unwrap();
        let mut saved = None;
        for k in 0..400u32 {
            if k == 300 {
                assert_eq!(d.trigger(300, 0.3, "test").unwrap(), (true, None));
            }
            if k == 320 {
                let (started, cut) = d.trigger(320, 0.32, "again: extends to 370").unwrap();
                assert!(started && cut.is_none());
            }
            if let Some(p) = d.row(&row(k)) {
                saved = Some(p.unwrap());
                assert_eq!(
                    k, 370,
                    "saved once the 50 ticks after the last trigger are in"
                );
            }
        }
        let p = saved.expect("a file");
        let rec = amb_mdf::read(&p).unwrap();
        let tick = &rec.groups[0]
            .channels
            .iter()
            .find(|c| c.name == "tick")
            .unwrap()
            .values;
        assert_eq!(
            tick.first().copied(),
            Some(200.0),
            "100 ticks before the first"
        );
        assert_eq!(tick.last().copied(), Some(370.0), "50 ticks after the last");
        assert_eq!(tick.len(), 171, "every tick, none missing");
        assert!(tick.windows(2).all(|w| w[1] == w[0] + 1.0));
        assert!(!d.capturing());
        // A trigger the ring cannot extend the capture to: the running one
        // is saved as it stands and a new one starts.
        for k in 400..700u32 {
            if k == 500 {
                d.trigger(500, 0.5, "first").unwrap();
            }
            if k == 540 {
                assert_eq!(
                    d.trigger(540, 0.54, "extends to 590").unwrap(),
                    (true, None)
                );
            }
            if k == 585 {
                // To 635 would need 236 rows from 400: the ring holds 201.
                let (started, cut) = d.trigger(585, 0.585, "far").unwrap();
                assert!(started);
                let cut = cut.expect("the running capture saved");
                let rec = amb_mdf::read(&cut).unwrap();
                let t = &rec.groups[0]
                    .channels
                    .iter()
                    .find(|c| c.name == "tick")
                    .unwrap()
                    .values;
                assert_eq!((t[0], *t.last().unwrap()), (400.0, 584.0));
            }
            d.row(&row(k));
        }
        assert_eq!(d.saved().len(), 3, "{:?}", d.saved());
        assert_eq!(d.ignored_triggers, 0);
        std::fs::remove_dir_all(dir).ok();
    }
}
