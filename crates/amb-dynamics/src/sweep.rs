//! Parameter sweeps: the values, sharding over cluster tasks, running on
//! every core, the file format and the merge of shard files.
//!
//! # Shards
//! Shard `I/N` (0-based, `I < N`) owns the points whose index `i` has
//! `i % N == I` (round-robin). Neighbouring parameter values often cost
//! alike (a chaotic band, a region of contact), so round-robin spreads the
//! cost evenly over the tasks where contiguous blocks would not.
//!
//! # File format (`amb-sweep/1`)
//! One JSON object, deterministic bytes: keys in this fixed order,
//! floats in serde_json's shortest round-trip form (ryu), points sorted by
//! index, one point per line, a trailing newline:
//!
//! ```text
//! {"format":"amb-sweep/1","spec":{"param":"rho","from":24.0,"to":30.0,"steps":8},"context":{...},"shard":{"index":1,"count":4},"points":[
//! {"index":1,"value":24.857142857142858,"samples":[...],"lambda_max":0.83,"kind":{"kind":"chaotic"},"extra":{...}},
//! {"index":5,...}
//! ]}
//! ```
//!
//! `shard` is `null` for a whole sweep. `context` is the caller's object
//! (system, its fixed parameters, reported coordinate, integration
//! settings, a rig file's hash): shards merge only when it is identical.
//! `lambda_max` and `kind` are `null` when not computed.
//! [`merge`] of all shards of a sweep writes exactly the bytes of the whole
//! run (tested).
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::poincare::MotionKind;
use crate::progress::Progress;

/// The `format` tag of sweep files this version writes and reads.
pub const FILE_FORMAT: &str = "amb-sweep/1";

/// Most points in one sweep.
pub const MAX_STEPS: usize = 10_000_000;

/// A one-parameter sweep: `steps` values from `from` to `to`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Name of the swept parameter (as the system knows it, e.g. `rho`).
    pub param: String,
    /// First value (the parameter's unit), finite.
    pub from: f64,
    /// Last value, finite (may be below `from`).
    pub to: f64,
    /// Number of values, 1 ..= 10 000 000.
    pub steps: usize,
}

impl SweepSpec {
    /// Checks the ranges; the error names the field and the value.
    pub fn validate(&self) -> Result<(), SweepError> {
        if self.param.trim().is_empty() {
            return Err(SweepError::Spec("param is empty".into()));
        }
        if !self.from.is_finite() {
            return Err(SweepError::Spec(format!(
                "from {} is not a finite number",
                self.from
            )));
        }
        if !self.to.is_finite() {
            return Err(SweepError::Spec(format!(
                "to {} is not a finite number",
                self.to
            )));
        }
        if !(1..=MAX_STEPS).contains(&self.steps) {
            return Err(SweepError::Spec(format!(
                "steps {} is out of range (allowed 1 ..= {MAX_STEPS})",
                self.steps
            )));
        }
        Ok(())
    }

    /// The value of point `i`: `from + (to - from) * i / (steps - 1)`, and
    /// `from` when `steps == 1`. The one formula used everywhere (runs,
    /// shards, merge checks), so a value is the same bits in every file.
    pub fn value(&self, i: usize) -> f64 {
        if self.steps <= 1 {
            self.from
        } else {
            self.from + (self.to - self.from) * i as f64 / (self.steps - 1) as f64
        }
    }

    /// All values in index order.
    pub fn values(&self) -> Vec<f64> {
        (0..self.steps).map(|i| self.value(i)).collect()
    }
}

/// One shard of a sweep: `index` of `count` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shard {
    /// This shard, 0 ..< count.
    pub index: usize,
    /// Number of shards, >= 1.
    pub count: usize,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Shard `index` of `count`, checked.
    pub fn new(index: usize, count: usize) -> Result<Self, SweepError> {
        if count == 0 {
            return Err(SweepError::Shard(format!(
                "shard {index}/{count}: the count must be >= 1"
            )));
        }
        if index >= count {
            return Err(SweepError::Shard(format!(
                "shard {index}/{count}: the index must be < the count (0-based: 0/{count} ..= {}/{count})",
                count - 1
            )));
        }
        Ok(Shard { index, count })
    }

    /// Parses `"I/N"` (0-based `I < N`, e.g. `"3/8"`).
    pub fn parse(s: &str) -> Result<Self, SweepError> {
        let bad = || {
            SweepError::Shard(format!(
                "shard {s:?} is not of the form I/N (0-based index I < count N, e.g. 0/4)"
            ))
        };
        let (i, n) = s.trim().split_once('/').ok_or_else(bad)?;
        let i: usize = i.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n)
    }

    /// The shard a cluster task runs as, from the environment; `None`
    /// outside an array task. See [`Shard::from_env_with`].
    pub fn from_env() -> Result<Option<Self>, SweepError> {
        Shard::from_env_with(|k| std::env::var(k).ok())
    }

    /// The shard from variables looked up by `get`:
    /// - SLURM array job: index `SLURM_ARRAY_TASK_ID` minus
    ///   `SLURM_ARRAY_TASK_MIN` (when set), count `SLURM_ARRAY_TASK_COUNT`;
    /// - else Kubernetes Indexed Job: index `JOB_COMPLETION_INDEX`, count
    ///   `AMB_SHARD_COUNT` (Kubernetes has no count variable: the manifest
    ///   sets it to `completions`);
    /// - else `None`. An index without its count is an error.
    pub fn from_env_with(get: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, SweepError> {
        let num = |k: &str| -> Result<Option<usize>, SweepError> {
            match get(k) {
                None => Ok(None),
                Some(v) if v.trim().is_empty() => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| {
                    SweepError::Shard(format!("{k}={v:?} is not a non-negative integer"))
                }),
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                SweepError::Shard(
                    "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not: pass --shard I/N"
                        .into(),
                )
            })?;
            let index = id.checked_sub(min).ok_or_else(|| {
                SweepError::Shard(format!(
                    "SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"
                ))
            })?;
            return Shard::new(index, count)
                .map(Some)
                .map_err(|e| SweepError::Shard(format!(
                    "from SLURM_ARRAY_TASK_ID {id} - SLURM_ARRAY_TASK_MIN {min} and SLURM_ARRAY_TASK_COUNT {count}: {e} (use a contiguous --array=A-B without a step, or pass --shard)"
                )));
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = num("AMB_SHARD_COUNT")?.ok_or_else(|| {
                SweepError::Shard(
                    "JOB_COMPLETION_INDEX is set but AMB_SHARD_COUNT is not: set it to the Job's completions"
                        .into(),
                )
            })?;
            return Shard::new(index, count).map(Some).map_err(|e| {
                SweepError::Shard(format!(
                    "from JOB_COMPLETION_INDEX {index} and AMB_SHARD_COUNT {count}: {e}"
                ))
            });
        }
        Ok(None)
    }

    /// Whether this shard owns point `index` (`index % count == self.index`).
    pub fn owns(&self, index: usize) -> bool {
        index % self.count == self.index
    }

    /// The indices this shard owns among `steps` points, increasing.
    pub fn indices(&self, steps: usize) -> impl Iterator<Item = usize> {
        (self.index..steps).step_by(self.count.max(1))
    }
}

/// The result at one parameter value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepPoint {
    /// Index in the sweep, 0 ..< steps.
    pub index: usize,
    /// The parameter value, [`SweepSpec::value`]`(index)` (same bits).
    pub value: f64,
    /// Poincaré samples of the reported coordinate (scaled units), all
    /// finite; for a bifurcation diagram.
    pub samples: Vec<f64>,
    /// Largest Lyapunov exponent, per time unit (1/s for rigs), finite;
    /// `None` when not computed.
    pub lambda_max: Option<f64>,
    /// Motion class; `None` when not computed.
    pub kind: Option<MotionKind>,
    /// Anything else the point function reports (`null` for nothing).
    pub extra: Value,
}

/// A sweep file: header and points (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// [`FILE_FORMAT`].
    pub format: String,
    /// The sweep.
    pub spec: SweepSpec,
    /// The caller's description of what was swept (a JSON object).
    pub context: Value,
    /// The shard this file holds, `None` for the whole sweep.
    pub shard: Option<Shard>,
    /// Points sorted by index.
    pub points: Vec<SweepPoint>,
}

/// What went wrong in a sweep, a shard, a file or a merge.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// The sweep spec is out of range.
    #[error("sweep: {0}")]
    Spec(String),
    /// A shard (text or environment) is invalid.
    #[error("{0}")]
    Shard(String),
    /// The point function failed at this point.
    #[error("sweep point {index} (value {value}): {message}")]
    Point {
        /// Point index.
        index: usize,
        /// Parameter value.
        value: f64,
        /// The function's message.
        message: String,
    },
    /// A point result cannot be written (not finite, wrong index or value).
    #[error("sweep result: {0}")]
    Invalid(String),
    /// Reading an input file failed.
    #[error("{path}: cannot read: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// Writing a file failed.
    #[error("{path}: cannot write: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// A file is not a valid sweep file.
    #[error("{path}: not a valid sweep file: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Shard files do not make one whole sweep.
    #[error("merge: {0}")]
    Merge(String),
}

impl SweepError {
    /// True for errors in what the user gave (spec, shard, unreadable or
    /// invalid input files, a merge that does not fit): exit code 2 in the
    /// CLI; false for failures of the computation or of writing (exit
    /// code 1).
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            SweepError::Spec(_)
                | SweepError::Shard(_)
                | SweepError::Read { .. }
                | SweepError::Format { .. }
                | SweepError::Merge(_)
        )
    }
}

/// Worker threads for `threads` (0: every core, from
/// `std::thread::available_parallelism`).
pub fn resolve_threads(threads: usize) -> usize {
    if threads > 0 {
        threads
    } else {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    }
}

fn check_point(spec: &SweepSpec, i: usize, p: &SweepPoint) -> Result<(), String> {
    if p.index != i {
        return Err(format!(
            "the point function returned index {} for point {i}",
            p.index
        ));
    }
    let v = spec.value(i);
    if p.value.to_bits() != v.to_bits() {
        return Err(format!(
            "point {i}: value {} is not the sweep's value {v}",
            p.value
        ));
    }
    if let Some(k) = p.samples.iter().position(|s| !s.is_finite()) {
        return Err(format!("point {i}: sample {k} is {}", p.samples[k]));
    }
    if let Some(l) = p.lambda_max.filter(|l| !l.is_finite()) {
        return Err(format!("point {i}: lambda_max is {l}"));
    }
    Ok(())
}

struct LiveGuard<'a>(&'a AtomicUsize);
impl Drop for LiveGuard<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Runs `f(index, value)` for every point of `spec` the shard owns (all of
/// them for `None`) on `threads` worker threads (0: every core), and
/// returns the points sorted by index.
///
/// The points are independent: workers take the next index from an atomic
/// counter and results are stored by index, so the output never depends on
/// the scheduling or the thread count. With `progress`, a bar is drawn on
/// stderr ([`Progress`]). The first failure stops the other workers after
/// their current point; the error returned is that of the lowest failing
/// index seen. A panic in `f` is passed on.
pub fn run_sweep<F>(
    spec: &SweepSpec,
    shard: Option<Shard>,
    threads: usize,
    progress: bool,
    f: F,
) -> Result<Vec<SweepPoint>, SweepError>
where
    F: Fn(usize, f64) -> Result<SweepPoint, String> + Sync,
{
    spec.validate()?;
    if let Some(s) = shard {
        Shard::new(s.index, s.count)?;
    }
    let indices: Vec<usize> = match shard {
        Some(s) => s.indices(spec.steps).collect(),
        None => (0..spec.steps).collect(),
    };
    let total = indices.len();
    let workers = resolve_threads(threads).min(total).max(1);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let live = AtomicUsize::new(workers);
    let stop = AtomicBool::new(false);
    let failure: Mutex<Option<SweepError>> = Mutex::new(None);
    let mut slots: Vec<Option<SweepPoint>> = vec![None; total];
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                sc.spawn(|| {
                    let _guard = LiveGuard(&live);
                    let mut out = Vec::new();
                    while !stop.load(Ordering::SeqCst) {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        if k >= total {
                            break;
                        }
                        let i = indices[k];
                        let v = spec.value(i);
                        let r = f(i, v).and_then(|p| check_point(spec, i, &p).map(|_| p));
                        match r {
                            Ok(p) => out.push((k, p)),
                            Err(message) => {
                                let e = SweepError::Point {
                                    index: i,
                                    value: v,
                                    message,
                                };
                                let mut g = failure.lock().unwrap_or_else(|p| p.into_inner());
                                let lower = match &*g {
                                    Some(SweepError::Point { index, .. }) => i < *index,
                                    _ => true,
                                };
                                if lower {
                                    *g = Some(e);
                                }
                                stop.store(true, Ordering::SeqCst);
                            }
                        }
                        done.fetch_add(1, Ordering::SeqCst);
                    }
                    out
                })
            })
            .collect();
        let mut bar = Progress::new(total, progress);
        if progress {
            while live.load(Ordering::SeqCst) > 0 {
                bar.update(done.load(Ordering::SeqCst));
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            bar.finish(done.load(Ordering::SeqCst));
        }
        for h in handles {
            match h.join() {
                Ok(out) => {
                    for (k, p) in out {
                        slots[k] = Some(p);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    slots
        .into_iter()
        .enumerate()
        .map(|(k, p)| {
            p.ok_or_else(|| SweepError::Invalid(format!("point {} was not computed", indices[k])))
        })
        .collect()
}

fn json<T: Serialize>(v: &T) -> Result<String, SweepError> {
    serde_json::to_string(v).map_err(|e| SweepError::Invalid(e.to_string()))
}

impl SweepFile {
    /// A file of `points` (sorted here by index) for `spec`, `context` and
    /// `shard`.
    pub fn new(
        spec: SweepSpec,
        context: Value,
        shard: Option<Shard>,
        mut points: Vec<SweepPoint>,
    ) -> Self {
        points.sort_by_key(|p| p.index);
        SweepFile {
            format: FILE_FORMAT.into(),
            spec,
            context,
            shard,
            points,
        }
    }

    /// The file's bytes (see the module docs). Fails on a non-finite
    /// number, which JSON cannot hold.
    pub fn to_bytes(&self) -> Result<Vec<u8>, SweepError> {
        for p in &self.points {
            check_point(&self.spec, p.index, p).map_err(SweepError::Invalid)?;
        }
        let mut s = String::new();
        s.push_str("{\"format\":");
        s.push_str(&json(&self.format)?);
        s.push_str(",\"spec\":");
        s.push_str(&json(&self.spec)?);
        s.push_str(",\"context\":");
        s.push_str(&json(&self.context)?);
        s.push_str(",\"shard\":");
        s.push_str(&json(&self.shard)?);
        s.push_str(",\"points\":[\n");
        for (k, p) in self.points.iter().enumerate() {
            s.push_str(&json(p)?);
            if k + 1 < self.points.len() {
                s.push(',');
            }
            s.push('\n');
        }
        s.push_str("]}\n");
        Ok(s.into_bytes())
    }

    /// Parses a file's bytes; `path` only names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, SweepError> {
        let bad = |message: String| SweepError::Format {
            path: path.to_path_buf(),
            message,
        };
        let f: SweepFile = serde_json::from_slice(bytes).map_err(|e| bad(e.to_string()))?;
        if f.format != FILE_FORMAT {
            return Err(bad(format!(
                "format {:?}, expected {FILE_FORMAT:?}",
                f.format
            )));
        }
        f.spec.validate().map_err(|e| bad(e.to_string()))?;
        if let Some(s) = f.shard {
            Shard::new(s.index, s.count).map_err(|e| bad(e.to_string()))?;
        }
        for p in &f.points {
            if p.index >= f.spec.steps {
                return Err(bad(format!(
                    "point index {} is out of range (steps {})",
                    p.index, f.spec.steps
                )));
            }
            check_point(&f.spec, p.index, p).map_err(bad)?;
        }
        Ok(f)
    }

    /// Reads and parses a file.
    pub fn read(path: &Path) -> Result<Self, SweepError> {
        let bytes = std::fs::read(path).map_err(|e| SweepError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        SweepFile::from_bytes(&bytes, path)
    }

    /// Writes the file atomically: to a temporary file beside `path`, then
    /// renamed over it, so a reader (a merge step polling for shards) never
    /// sees half a file.
    pub fn write(&self, path: &Path) -> Result<(), SweepError> {
        let bytes = self.to_bytes()?;
        let io = |e: std::io::Error| SweepError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep.json".into());
        let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        std::fs::write(&tmp, &bytes).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }
}

/// Merges the shard files of one sweep (each `(name, file)`; the name is
/// used in errors) into the whole sweep, `shard: None`, whose bytes are
/// exactly those of a whole run. Checks: every file is a shard (not a
/// whole sweep); all have the same spec, context and shard count; no shard
/// is given twice; every point belongs to its file's shard; every index
/// 0 ..< steps is present exactly once. Errors name the files and indices.
pub fn merge(files: &[(String, SweepFile)]) -> Result<SweepFile, SweepError> {
    let Some((first_name, first)) = files.first() else {
        return Err(SweepError::Merge("no shard files given".into()));
    };
    let spec_json = json(&first.spec)?;
    let ctx_json = json(&first.context)?;
    let mut count = None;
    let mut seen_shards: BTreeMap<usize, &str> = BTreeMap::new();
    let mut owner: BTreeMap<usize, &str> = BTreeMap::new();
    let mut points = Vec::new();
    for (name, f) in files {
        let Some(shard) = f.shard else {
            return Err(SweepError::Merge(format!(
                "{name} is a whole sweep (shard null), not a shard file"
            )));
        };
        let s = json(&f.spec)?;
        if s != spec_json {
            return Err(SweepError::Merge(format!(
                "{name} has spec {s}, but {first_name} has {spec_json}: shards of different sweeps"
            )));
        }
        let c = json(&f.context)?;
        if c != ctx_json {
            return Err(SweepError::Merge(format!(
                "{name} has context {c}, but {first_name} has {ctx_json}: shards of different runs"
            )));
        }
        match count {
            None => count = Some((shard.count, name.as_str())),
            Some((n, other)) if n != shard.count => {
                return Err(SweepError::Merge(format!(
                    "{name} is shard {shard} but {other} is one of {n} shards: shard counts differ"
                )))
            }
            _ => {}
        }
        if let Some(other) = seen_shards.insert(shard.index, name) {
            return Err(SweepError::Merge(format!(
                "shard {shard} is given twice: {other} and {name} (duplicate)"
            )));
        }
        for p in &f.points {
            if !shard.owns(p.index) {
                return Err(SweepError::Merge(format!(
                    "{name}: point index {} does not belong to shard {shard} (round-robin: index % {} == {})",
                    p.index, shard.count, shard.index
                )));
            }
            if let Some(other) = owner.insert(p.index, name) {
                return Err(SweepError::Merge(format!(
                    "point index {} appears twice: in {other} and in {name} (duplicate)",
                    p.index
                )));
            }
            points.push(p.clone());
        }
    }
    let n = count.map_or(1, |c| c.0);
    let missing: Vec<usize> = (0..first.spec.steps)
        .filter(|i| !owner.contains_key(i))
        .collect();
    if let Some(&m) = missing.first() {
        let shards_missing: Vec<String> = (0..n)
            .filter(|i| !seen_shards.contains_key(i))
            .map(|i| format!("{i}/{n}"))
            .collect();
        let list: Vec<String> = missing.iter().take(10).map(|i| i.to_string()).collect();
        return Err(SweepError::Merge(format!(
            "{} point(s) missing: index {}{} (first missing {m} belongs to shard {}/{n}); shard files not given: {}",
            missing.len(),
            list.join(", "),
            if missing.len() > 10 { ", ..." } else { "" },
            m % n,
            if shards_missing.is_empty() {
                "none (a shard file is incomplete)".to_string()
            } else {
                shards_missing.join(", ")
            }
        )));
    }
    Ok(SweepFile::new(
        first.spec.clone(),
        first.context.clone(),
        None,
        points,
    ))
}

/// Reads the shard files at `paths` and [`merge`]s them.
pub fn merge_files(paths: &[PathBuf]) -> Result<SweepFile, SweepError> {
    let files = paths
        .iter()
        .map(|p| SweepFile::read(p).map(|f| (p.display().to_string(), f)))
        .collect::<Result<Vec<_>, _>>()?;
    merge(&files)
}
