//! Fault injection: what `amb hil --fault SPEC` accepts, which process
//! applies it, and how each one is detected.
//!
//! | spec | what happens | applied by | detected by |
//! |---|---|---|---|
//! | `kill-ctrl@T` | SIGKILL to the controller process at plant time T | plant loop | the plant's command watchdog (amplifiers off) |
//! | `restart-ctrl@T` | a new controller process started at T | `amb hil`, asked by the plant | the plant: commands again, amplifiers on |
//! | `drop-frames=P` | each command frame not sent, probability P | controller's link | the plant's link (sequence, late or missing commands) |
//! | `corrupt-frames=P` | each command frame sent with one bit flipped, probability P | controller's link | the plant's link (CRC) |
//! | `delay-us=D` | every command handed to the plant D us after it arrived | plant's link | late commands, the watchdog if D is long |
//! | `mute-plant@T:D` | the plant sends no sample from T for D seconds | plant loop | the controller's plant watchdog (safe state) |
//! | `drop-samples=P` | each sample frame not sent, probability P | plant's link | the controller's link |
//! | `corrupt-samples=P` | each sample frame sent with one bit flipped, probability P | plant's link | the controller's link (CRC) |
//! | `delay-samples-us=D` | every sample handed to the controller D us late | controller's link | late commands at the plant |
//! | `nan@T` | the rotor state becomes NaN at T (a numerical blow-up) | plant loop | the plant's blow-up guard: the run stops |
use std::fmt;
use std::str::FromStr;

/// Kinds of injectable faults.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// SIGKILL the controller process.
    KillCtrl,
    /// Start a new controller process.
    RestartCtrl,
    /// Command frames lost at the controller's sender.
    DropFrames,
    /// Command frames corrupted (one bit) at the controller's sender.
    CorruptFrames,
    /// Commands delayed at the plant's receiver.
    DelayUs,
    /// The plant sends no samples for a while.
    MutePlant,
    /// Sample frames lost at the plant's sender.
    DropSamples,
    /// Sample frames corrupted (one bit) at the plant's sender.
    CorruptSamples,
    /// Samples delayed at the controller's receiver.
    DelaySamplesUs,
    /// A numerical blow-up (NaN in the rotor state).
    Nan,
}

impl FaultKind {
    /// Every kind, in the order of the table above.
    pub const ALL: [FaultKind; 10] = [
        FaultKind::KillCtrl,
        FaultKind::RestartCtrl,
        FaultKind::DropFrames,
        FaultKind::CorruptFrames,
        FaultKind::DelayUs,
        FaultKind::MutePlant,
        FaultKind::DropSamples,
        FaultKind::CorruptSamples,
        FaultKind::DelaySamplesUs,
        FaultKind::Nan,
    ];

    /// The name in a spec.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::KillCtrl => "kill-ctrl",
            FaultKind::RestartCtrl => "restart-ctrl",
            FaultKind::DropFrames => "drop-frames",
            FaultKind::CorruptFrames => "corrupt-frames",
            FaultKind::DelayUs => "delay-us",
            FaultKind::MutePlant => "mute-plant",
            FaultKind::DropSamples => "drop-samples",
            FaultKind::CorruptSamples => "corrupt-samples",
            FaultKind::DelaySamplesUs => "delay-samples-us",
            FaultKind::Nan => "nan",
        }
    }

    /// The spec's form.
    fn form(self) -> &'static str {
        match self {
            FaultKind::KillCtrl => "kill-ctrl@T",
            FaultKind::RestartCtrl => "restart-ctrl@T",
            FaultKind::DropFrames => "drop-frames=P",
            FaultKind::CorruptFrames => "corrupt-frames=P",
            FaultKind::DelayUs => "delay-us=D",
            FaultKind::MutePlant => "mute-plant@T:D",
            FaultKind::DropSamples => "drop-samples=P",
            FaultKind::CorruptSamples => "corrupt-samples=P",
            FaultKind::DelaySamplesUs => "delay-samples-us=D",
            FaultKind::Nan => "nan@T",
        }
    }

    /// True for faults at a time (`@T`), false for rates and delays (`=V`).
    pub fn timed(self) -> bool {
        matches!(
            self,
            FaultKind::KillCtrl | FaultKind::RestartCtrl | FaultKind::MutePlant | FaultKind::Nan
        )
    }

    /// True if it needs two processes.
    pub fn needs_processes(self) -> bool {
        matches!(self, FaultKind::KillCtrl | FaultKind::RestartCtrl)
    }

    /// True if it acts on a link between processes (a receiver's delay).
    pub fn needs_link(self) -> bool {
        matches!(self, FaultKind::DelayUs | FaultKind::DelaySamplesUs)
    }

    /// True if it needs a link with wire frames (iceoryx2, CAN).
    pub fn needs_wire(self) -> bool {
        matches!(
            self,
            FaultKind::DropFrames
                | FaultKind::CorruptFrames
                | FaultKind::DropSamples
                | FaultKind::CorruptSamples
        )
    }
}

/// One `--fault` argument.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultSpec {
    /// Which fault.
    pub kind: FaultKind,
    /// Plant time it happens at, s (timed faults; 0 for the others, which
    /// act for the whole run).
    pub at_s: f64,
    /// Probability (rates), delay in us (delays), duration in s
    /// (`mute-plant`); 0 for the others.
    pub value: f64,
}

/// A `--fault` argument that could not be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct FaultSpecError(pub String);

fn allowed() -> String {
    FaultKind::ALL
        .iter()
        .map(|k| k.form())
        .collect::<Vec<_>>()
        .join(", ")
}

impl FromStr for FaultSpec {
    type Err = FaultSpecError;
    fn from_str(s: &str) -> Result<Self, FaultSpecError> {
        let bad = |why: String| FaultSpecError(format!("--fault {s:?}: {why}"));
        let (name, rest, sep) = match s.find(['@', '=']) {
            Some(i) => (&s[..i], &s[i + 1..], &s[i..i + 1]),
            None => (s, "", ""),
        };
        let kind = FaultKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| bad(format!("unknown fault {name:?} (allowed: {})", allowed())))?;
        let num = |text: &str, what: &str, lo: f64, hi: f64| -> Result<f64, FaultSpecError> {
            let v: f64 = text.trim().parse().map_err(|_| {
                bad(format!(
                    "{what} {text:?} is not a number (form {})",
                    kind.form()
                ))
            })?;
            if !(lo..=hi).contains(&v) {
                return Err(bad(format!(
                    "{what} = {v} is out of range (allowed {lo} ..= {hi})"
                )));
            }
            Ok(v)
        };
        let want_sep = if kind.timed() { "@" } else { "=" };
        if sep != want_sep {
            return Err(bad(format!("the form is {}", kind.form())));
        }
        let (at_s, value) = match kind {
            FaultKind::MutePlant => {
                let (t, d) = rest
                    .split_once(':')
                    .ok_or_else(|| bad(format!("the form is {}", kind.form())))?;
                (
                    num(t, "time T", 0.0, 86_400.0)?,
                    num(d, "duration D", 1e-6, 4.0)?,
                )
            }
            k if k.timed() => (num(rest, "time T", 0.0, 86_400.0)?, 0.0),
            FaultKind::DelayUs | FaultKind::DelaySamplesUs => {
                (0.0, num(rest, "delay D (us)", 0.0, 1e6)?)
            }
            _ => (0.0, num(rest, "probability P", 0.0, 1.0)?),
        };
        Ok(FaultSpec { kind, at_s, value })
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            FaultKind::MutePlant => write!(f, "{}@{}:{}", self.kind.name(), self.at_s, self.value),
            k if k.timed() => write!(f, "{}@{}", k.name(), self.at_s),
            k => write!(f, "{}={}", k.name(), self.value),
        }
    }
}

/// Checks a set of faults for a run of `duration_s` over link `link`
/// (`inproc`, `iceoryx2`, `can`): every time within the run, at most one
/// of each rate, process faults only between processes, wire faults only on
/// a link with frames. A restart needs an earlier kill.
pub fn check(faults: &[FaultSpec], duration_s: f64, link: &str) -> Result<(), FaultSpecError> {
    for (i, f) in faults.iter().enumerate() {
        if f.kind.timed() && f.at_s >= duration_s {
            return Err(FaultSpecError(format!(
                "--fault {f}: time {} s is not within the run (allowed 0 ..< {duration_s} s, the --duration)",
                f.at_s
            )));
        }
        if !f.kind.timed() && faults[..i].iter().any(|g| g.kind == f.kind) {
            return Err(FaultSpecError(format!(
                "--fault {f}: {} is given twice (allowed once)",
                f.kind.name()
            )));
        }
        if f.kind.needs_processes() && link == "inproc" {
            return Err(FaultSpecError(format!(
                "--fault {f}: needs the controller as its own process (--link iceoryx2 or can)"
            )));
        }
        if f.kind.needs_link() && link == "inproc" {
            return Err(FaultSpecError(format!(
                "--fault {f}: delays act on a link between processes (use --link iceoryx2 or can)"
            )));
        }
        if f.kind.needs_wire() && link == "inproc" {
            return Err(FaultSpecError(format!(
                "--fault {f}: the inproc link has no wire frames to drop or corrupt (use --link iceoryx2 or can)"
            )));
        }
    }
    let mut timeline: Vec<&FaultSpec> =
        faults.iter().filter(|f| f.kind.needs_processes()).collect();
    timeline.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut alive = true;
    for f in timeline {
        match (f.kind, alive) {
            (FaultKind::KillCtrl, true) => alive = false,
            (FaultKind::RestartCtrl, false) => alive = true,
            (FaultKind::KillCtrl, false) => {
                return Err(FaultSpecError(format!(
                    "--fault {f}: the controller is already dead then (restart it first)"
                )))
            }
            _ => {
                return Err(FaultSpecError(format!(
                    "--fault {f}: the controller is alive then (kill it first with kill-ctrl@T)"
                )))
            }
        }
    }
    Ok(())
}

/// Seed of the sender-side fault stream of the plant (samples) and of the
/// controller (commands): fixed, so a run's dropped and corrupted frames
/// are the same every time.
pub const PLANT_TX_SEED: u64 = 0x0A3B_5EED_0001;
/// See [`PLANT_TX_SEED`].
pub const CTRL_TX_SEED: u64 = 0x0A3B_5EED_0002;

/// A timed fault as the plant loop runs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TimedFault {
    /// Which.
    pub kind: FaultKind,
    /// Plant tick it happens at.
    pub tick: u64,
    /// Ticks it lasts (`mute-plant`), else 0.
    pub ticks: u64,
}

/// What the plant loop observed of one timed fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultRecord {
    /// Which.
    pub kind: FaultKind,
    /// Tick it was injected at.
    pub at_tick: u64,
    /// Tick the plant detected it (kill: the watchdog tripped; restart:
    /// the amplifiers were on again; nan: the guard stopped the run);
    /// `None` if it never did, or if the controller is the detector
    /// (`mute-plant`).
    pub detected_tick: Option<u64>,
}

/// The plant loop's timed faults for a rig of period `period_s`, in tick
/// order.
pub fn plant_schedule(faults: &[FaultSpec], period_s: f64) -> Vec<TimedFault> {
    let mut v: Vec<TimedFault> = faults
        .iter()
        .filter(|f| f.kind.timed())
        .map(|f| TimedFault {
            kind: f.kind,
            tick: (f.at_s / period_s).round() as u64,
            ticks: (f.value / period_s).round() as u64,
        })
        .collect();
    v.sort_by_key(|f| f.tick);
    v
}

/// The value of the rate or delay fault `kind`, if given.
pub fn value_of(faults: &[FaultSpec], kind: FaultKind) -> Option<f64> {
    faults.iter().find(|f| f.kind == kind).map(|f| f.value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> Result<FaultSpec, String> {
        s.parse::<FaultSpec>().map_err(|e| e.0)
    }

    #[test]
    fn specs_parse_and_print_back() {
        for s in [
            "kill-ctrl@1",
            "restart-ctrl@2.5",
            "drop-frames=0.01",
            "corrupt-frames=0.01",
            "delay-us=150",
            "mute-plant@1:0.25",
            "drop-samples=0.5",
            "corrupt-samples=1",
            "delay-samples-us=30",
            "nan@0.3",
        ] {
            let f = p(s).unwrap();
            assert_eq!(f.to_string(), s);
            assert_eq!(p(&f.to_string()).unwrap(), f);
        }
        assert_eq!(
            p("mute-plant@1:0.25").unwrap(),
            FaultSpec {
                kind: FaultKind::MutePlant,
                at_s: 1.0,
                value: 0.25
            }
        );
    }

    #[test]
    fn bad_specs_say_what_is_allowed() {
        let e = p("kill-plant@1").unwrap_err();
        assert!(
            e.contains("unknown fault \"kill-plant\"") && e.contains("kill-ctrl@T"),
            "{e}"
        );
        assert_eq!(
            p("corrupt-frames=1.5").unwrap_err(),
            "--fault \"corrupt-frames=1.5\": probability P = 1.5 is out of range (allowed 0 ..= 1)"
        );
        assert_eq!(
            p("kill-ctrl=1").unwrap_err(),
            "--fault \"kill-ctrl=1\": the form is kill-ctrl@T"
        );
        assert!(p("mute-plant@1").unwrap_err().contains("mute-plant@T:D"));
        assert!(p("delay-us=x").unwrap_err().contains("not a number"));
    }

    #[test]
    fn run_checks() {
        let f = |s: &str| p(s).unwrap();
        assert!(check(&[f("kill-ctrl@1"), f("restart-ctrl@2")], 4.0, "iceoryx2").is_ok());
        let e = check(&[f("restart-ctrl@2")], 4.0, "iceoryx2")
            .unwrap_err()
            .0;
        assert!(e.contains("alive"), "{e}");
        let e = check(&[f("kill-ctrl@5")], 4.0, "can").unwrap_err().0;
        assert!(e.contains("not within the run"), "{e}");
        let e = check(&[f("kill-ctrl@1")], 4.0, "inproc").unwrap_err().0;
        assert!(e.contains("own process"), "{e}");
        let e = check(&[f("corrupt-frames=0.1")], 4.0, "inproc")
            .unwrap_err()
            .0;
        assert!(e.contains("no wire frames"), "{e}");
        let e = check(&[f("delay-us=5"), f("delay-us=6")], 4.0, "can")
            .unwrap_err()
            .0;
        assert!(e.contains("twice"), "{e}");
        assert!(check(&[f("mute-plant@1:0.5"), f("nan@2")], 4.0, "inproc").is_ok());
        let e = check(&[f("delay-us=5")], 4.0, "inproc").unwrap_err().0;
        assert!(e.contains("between processes"), "{e}");
    }

    #[test]
    fn schedule_is_in_ticks_and_sorted() {
        let f = |s: &str| p(s).unwrap();
        let s = plant_schedule(
            &[f("restart-ctrl@2"), f("kill-ctrl@1"), f("mute-plant@3:0.5")],
            1e-4,
        );
        assert_eq!(
            s.iter()
                .map(|t| (t.kind, t.tick, t.ticks))
                .collect::<Vec<_>>(),
            [
                (FaultKind::KillCtrl, 10_000, 0),
                (FaultKind::RestartCtrl, 20_000, 0),
                (FaultKind::MutePlant, 30_000, 5_000)
            ]
        );
    }
}
