//! The fuzz kit shared by every crate's `tests/fuzz.rs` (each includes this
//! file with `#[path]`; it needs nothing but `std`).
//!
//! - [`cases`]: inputs per target, from `AMB_FUZZ_CASES` (default
//!   [`DEFAULT_CASES`], small enough for every `cargo test`; `hil/fuzz` runs
//!   a million per target).
//! - [`Rng`]: a deterministic splitmix64 generator; every case has its own
//!   stream ([`Rng::for_case`]) derived from the target's seed
//!   (`AMB_FUZZ_SEED` XOR a hash of the target name), so a reported case is
//!   reproduced by its seed and number alone.
//! - [`Tally`]: counts inputs and outcomes and prints the one summary line
//!   per target (`fuzz <target>: inputs=N time=T s ...`) that `hil/fuzz`
//!   collects.
//! - [`catch`]: runs a closure under `catch_unwind` and returns its panic
//!   message, without the default hook's noise on stderr.
//! - [`fuzz_text`]: the mutation-based driver for file decoders: mutates
//!   shipped files ([`mutate`]: bit flips, byte insertions and deletions,
//!   truncation, line deletion/duplication/swap, numbers replaced by
//!   extreme values, values replaced by other types, keys renamed, tables
//!   for values, splices of other files), runs the decoder on each input,
//!   and on a panic or a violated property minimises the input
//!   ([`minimise`]), writes it to `$TMPDIR/amb-fuzz-failures/` and fails
//!   the test naming it.
//!
//! Environment: `AMB_FUZZ_CASES`, `AMB_FUZZ_SEED`, and `AMB_FUZZ_SHOW`
//! (`fuzz_text` only): `=<outcome>` prints one minimised input per seed
//! file that gave that outcome, `=slowest` the new lines of the slowest
//! input.
//!
//! # Adding a target
//!
//! A file decoder: one `#[test]` calling [`fuzz_text`] with the shipped
//! files ([`seeds_in`]) and a check that runs the decoder and judges its
//! result (see `crates/amb-config/tests/fuzz.rs`). A binary payload (a
//! shared-memory sample, a frame): a loop over [`cases`] that draws inputs
//! from a [`Rng`], feeds them, asserts the properties and counts outcomes
//! in a [`Tally`] (see `crates/amb-signals/tests/fuzz.rs`):
//!
//! ```ignore
//! #[test]
//! fn shm_payloads() {
//!     let target = "shm_payloads";
//!     let seed = seed(target);
//!     let mut tally = Tally::new(target, seed);
//!     for case in 0..cases() {
//!         let mut rng = Rng::for_case(seed, case);
//!         let mut bytes = valid_payload(&mut rng);          // encode one
//!         bytes[rng.below(bytes.len())] ^= 1 << rng.below(8); // corrupt it
//!         let r = catch(|| check_payload(&bytes))
//!             .unwrap_or_else(|p| panic!("case {case} (seed {seed:#x}): {p}"));
//!         assert!(r.is_err(), "a flipped bit was accepted");
//!         tally.input();
//!         tally.add("rejected");
//!     }
//!     tally.report();
//! }
//! ```
//!
//! and, for `hil/fuzz` to run it, the file must be a `tests/fuzz.rs` of a
//! crate listed in that script.
#![allow(dead_code)]

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;
use std::time::{Duration, Instant};

/// Inputs per target when `AMB_FUZZ_CASES` is not set.
pub const DEFAULT_CASES: u64 = 20_000;

/// Inputs per target: `AMB_FUZZ_CASES` (underscores allowed, e.g.
/// `1_000_000`) or [`DEFAULT_CASES`].
pub fn cases() -> u64 {
    match std::env::var("AMB_FUZZ_CASES") {
        Ok(v) => v
            .trim()
            .replace('_', "")
            .parse()
            .unwrap_or_else(|_| panic!("AMB_FUZZ_CASES={v:?} is not a whole number")),
        Err(_) => DEFAULT_CASES,
    }
}

fn fnv1a(s: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01B3);
    }
    h
}

/// The seed of `target`: `AMB_FUZZ_SEED` (decimal or 0x-hex; default a
/// fixed value, so CI runs are repeatable) XOR a hash of the name.
pub fn seed(target: &str) -> u64 {
    let base = match std::env::var("AMB_FUZZ_SEED") {
        Ok(v) => {
            let v = v.trim();
            let r = match v.strip_prefix("0x") {
                Some(h) => u64::from_str_radix(h, 16),
                None => v.parse(),
            };
            r.unwrap_or_else(|_| panic!("AMB_FUZZ_SEED={v:?} is not a number"))
        }
        Err(_) => 0xA3B_F022,
    };
    base ^ fnv1a(target)
}

/// splitmix64: tiny, fast, good enough to drive mutations.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    /// The generator of case `case` of a target seeded with `seed`.
    pub fn for_case(seed: u64, case: u64) -> Self {
        let mut r = Rng(seed ^ case.wrapping_mul(0xD1B5_4A32_D192_ED03));
        r.next_u64();
        r
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    pub fn u16(&mut self) -> u16 {
        (self.next_u64() >> 48) as u16
    }
    pub fn u8(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }
    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "Rng::below(0)");
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }
    /// Uniform in `lo..=hi`.
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        lo + self.below(hi - lo + 1)
    }
    /// True with probability `num / den`.
    pub fn chance(&mut self, num: usize, den: usize) -> bool {
        self.below(den) < num
    }
    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }
    pub fn fill(&mut self, out: &mut [u8]) {
        for b in out {
            *b = self.u8();
        }
    }
    /// Index into `weights`, chosen with probability proportional to its
    /// weight.
    pub fn weighted(&mut self, weights: &[usize]) -> usize {
        let total: usize = weights.iter().sum();
        let mut x = self.below(total);
        for (i, w) in weights.iter().enumerate() {
            if x < *w {
                return i;
            }
            x -= w;
        }
        unreachable!()
    }
}

/// Inputs and outcome counts of one target, and its summary line.
pub struct Tally {
    target: String,
    seed: u64,
    start: Instant,
    inputs: u64,
    counts: BTreeMap<String, u64>,
    slowest: Duration,
}

impl Tally {
    pub fn new(target: &str, seed: u64) -> Self {
        Tally {
            target: target.into(),
            seed,
            start: Instant::now(),
            inputs: 0,
            counts: BTreeMap::new(),
            slowest: Duration::ZERO,
        }
    }
    /// One more input.
    pub fn input(&mut self) {
        self.inputs += 1;
    }
    pub fn inputs(&self) -> u64 {
        self.inputs
    }
    /// Counts one outcome.
    pub fn add(&mut self, label: &str) {
        self.add_n(label, 1);
    }
    pub fn add_n(&mut self, label: &str, n: u64) {
        if let Some(c) = self.counts.get_mut(label) {
            *c += n;
        } else {
            self.counts.insert(label.to_string(), n);
        }
    }
    pub fn count(&self, label: &str) -> u64 {
        self.counts.get(label).copied().unwrap_or(0)
    }
    /// Notes how long one input took (the slowest is reported).
    pub fn time(&mut self, d: Duration) {
        self.slowest = self.slowest.max(d);
    }
    /// The summary line (also printed by [`Tally::report`]).
    pub fn line(&self) -> String {
        let mut s = format!(
            "fuzz {}: inputs={} time={:.1}s slowest={:.1}ms seed={:#x} |",
            self.target,
            self.inputs,
            self.start.elapsed().as_secs_f64(),
            self.slowest.as_secs_f64() * 1e3,
            self.seed
        );
        for (k, v) in &self.counts {
            let _ = write!(s, " {k}={v}");
        }
        s
    }
    /// Prints the summary line on stderr.
    pub fn report(&self) {
        eprintln!("{}", self.line());
    }
}

/// Runs the cases of fuzz target `target`, case `k` with
/// `Rng::for_case(seed(target), k)`, until the tally holds [`cases()`]
/// inputs; the tally, to report.
pub fn run_cases(target: &str, mut case: impl FnMut(Rng, u64, &mut Tally)) -> Tally {
    let seed = seed(target);
    let mut tally = Tally::new(target, seed);
    let n = cases();
    let mut k = 0;
    while tally.inputs() < n {
        case(Rng::for_case(seed, k), k, &mut tally);
        k += 1;
    }
    tally
}

thread_local! {
    static CATCHING: Cell<bool> = const { Cell::new(false) };
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}
static HOOK: Once = Once::new();

/// Runs `f`, returning its result or, if it panicked, the panic message
/// with its location. Panics outside `catch` (in other tests of the same
/// binary) still go to the default hook.
pub fn catch<R>(f: impl FnOnce() -> R) -> Result<R, String> {
    HOOK.call_once(|| {
        let prev = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            if CATCHING.with(|c| c.get()) {
                LAST_PANIC.with(|l| *l.borrow_mut() = Some(info.to_string()));
            } else {
                prev(info)
            }
        }));
    });
    let was = CATCHING.with(|c| c.replace(true));
    let r = panic::catch_unwind(AssertUnwindSafe(f));
    CATCHING.with(|c| c.set(was));
    r.map_err(|_| {
        LAST_PANIC
            .with(|l| l.borrow_mut().take())
            .unwrap_or_else(|| "panic without a message".into())
    })
}

/// The location part of a panic message (`panicked at file:line:col`),
/// used to tell distinct panics apart.
fn panic_site(msg: &str) -> String {
    msg.lines().next().unwrap_or(msg).to_string()
}

// ------------------------------------------------------------- minimising

/// Shrinks `input` while `fails` stays true: removes chunks of lines, then
/// chunks of bytes (halving the chunk size down to one), within a budget of
/// predicate calls and of time (a minute). `fails(input)` must be true.
pub fn minimise(input: &[u8], fails: &dyn Fn(&[u8]) -> bool) -> Vec<u8> {
    let deadline = Instant::now() + Duration::from_secs(60);
    let fails = &|b: &[u8]| Instant::now() < deadline && fails(b);
    let mut budget = 20_000usize;
    let mut cur = input.to_vec();
    // Lines (each with its '\n').
    let split = |b: &[u8]| -> Vec<Vec<u8>> {
        b.split_inclusive(|&c| c == b'\n')
            .map(|l| l.to_vec())
            .collect()
    };
    let mut units = split(&cur);
    shrink_units(&mut units, fails, &mut budget);
    cur = units.concat();
    let mut bytes: Vec<Vec<u8>> = cur.iter().map(|&b| vec![b]).collect();
    shrink_units(&mut bytes, fails, &mut budget);
    bytes.concat()
}

fn shrink_units(units: &mut Vec<Vec<u8>>, fails: &dyn Fn(&[u8]) -> bool, budget: &mut usize) {
    let mut chunk = units.len().div_ceil(2).max(1);
    loop {
        let mut i = 0;
        while i < units.len() && *budget > 0 {
            let end = (i + chunk).min(units.len());
            let trial: Vec<u8> = units[..i]
                .iter()
                .chain(&units[end..])
                .flatten()
                .copied()
                .collect();
            *budget -= 1;
            if fails(&trial) {
                units.drain(i..end);
            } else {
                i += chunk;
            }
        }
        if chunk == 1 || *budget == 0 {
            break;
        }
        chunk = chunk.div_ceil(2);
    }
}

// --------------------------------------------------------------- mutating

/// The syntax of a file, for the structure-aware mutations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dialect {
    Toml,
    Json,
    /// Comma-separated values.
    Csv,
    /// A short free-form string.
    Plain,
}

/// Extreme and edge numbers a number in a file is replaced by.
const EXTREME_NUMBERS: &[&str] = &[
    "nan",
    "+nan",
    "-nan",
    "inf",
    "+inf",
    "-inf",
    "NaN",
    "Infinity",
    "-Infinity",
    "-0",
    "-0.0",
    "0",
    "0.0",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e309",
    "-1e400",
    "5e-324",
    "1e-320",
    "1e-300",
    "-1",
    "-1.5",
    "1",
    "2",
    "3",
    "14",
    "15",
    "16",
    "127",
    "128",
    "255",
    "256",
    "-128",
    "-129",
    "65535",
    "65536",
    "2047",
    "2048",
    "4294967295",
    "4294967296",
    "-2147483649",
    "9007199254740993",
    "9223372036854775807",
    "-9223372036854775808",
    "9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999999999",
    "0x7FF",
    "0x800",
    "0x1FFFFFFF",
    "0x20000000",
    "0xFFFFFFFF",
    "0x",
    "0o777",
    "0b101",
    "1_000",
    "1__0",
    "1e",
    "1.",
    ".5",
    "00",
    "0.1",
    "1e-7",
    "3.0e+10",
    "1E2",
    "123456789.123456789",
];

/// Values of other types a value is replaced by.
const TOML_VALUES: &[&str] = &[
    "\"x\"",
    "\"\"",
    "\"1.5\"",
    "'literal'",
    "\"\"\"multi\nline\"\"\"",
    "true",
    "false",
    "[]",
    "[1, 2, 3]",
    "[1.5, \"a\"]",
    "[\"a\"]",
    "[[]]",
    "[[1, 2], [3]]",
    "{}",
    "{ a = 1 }",
    "{ kind = \"rotation\" }",
    "1979-05-27T07:32:00Z",
    "1979-05-27",
    "07:32:00",
    "1",
    "1.5",
    "-1",
];

const JSON_VALUES: &[&str] = &[
    "\"x\"",
    "\"\"",
    "\"1.5\"",
    "true",
    "false",
    "null",
    "[]",
    "{}",
    "[1,2,3]",
    "[null]",
    "{\"a\":1}",
    "{\"kind\":\"chaotic\"}",
    "1",
    "-1",
    "0.5",
];

const CSV_VALUES: &[&str] = &["", " ", "x", "\"1\"", "1,2", "#", "t_s", "1;2", "\u{feff}1"];

/// Bytes and tokens inserted at random places.
const TOKENS: &[&str] = &[
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    "=",
    "\"",
    "'",
    "'''",
    "\"\"\"",
    ",",
    ":",
    "#",
    "\n",
    "\r\n",
    "\t",
    " ",
    ".",
    "-",
    "+",
    "e",
    "E",
    "_",
    "0x",
    "\\",
    "\\u0000",
    "\\uD800",
    "\u{0}",
    "\u{7f}",
    "ü",
    "\u{feff}",
    "\u{1F600}",
    "true",
    "null",
    "inf",
    "nan",
    "[a]",
    "[[a]]",
    "a = 1",
    "/",
];

fn is_ident(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Spans of number-like tokens: a digit (or sign / point then a digit) not
/// preceded by an identifier character, through `[0-9a-zA-Z_.+-]`.
fn number_spans(t: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < t.len() {
        let starts = |j: usize| -> bool {
            let c = t[j];
            let next_digit = t.get(j + 1).is_some_and(|d| d.is_ascii_digit());
            (c.is_ascii_digit() || ((c == b'-' || c == b'+' || c == b'.') && next_digit))
                && (j == 0 || !(is_ident(t[j - 1]) || t[j - 1] == b'.'))
        };
        if starts(i) {
            let s = i;
            i += 1;
            while i < t.len()
                && (is_ident(t[i])
                    || t[i] == b'.'
                    || ((t[i] == b'-' || t[i] == b'+') && matches!(t[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// Spans of double-quoted string literals, quotes included.
fn string_spans(t: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < t.len() {
        if t[i] == b'"' {
            let s = i;
            i += 1;
            while i < t.len() && t[i] != b'"' && t[i] != b'\n' {
                if t[i] == b'\\' {
                    i += 1;
                }
                i += 1;
            }
            if i < t.len() && t[i] == b'"' {
                out.push((s, i + 1));
            }
        }
        i += 1;
    }
    out
}

/// Spans of values: TOML: after `key =` up to a comment or the line end;
/// JSON: numbers, strings and keywords; CSV: fields.
fn value_spans(t: &[u8], d: Dialect) -> Vec<(usize, usize)> {
    match d {
        Dialect::Toml => {
            let mut out = Vec::new();
            let mut at = 0;
            for line in t.split_inclusive(|&c| c == b'\n') {
                if let Some(eq) = line.iter().position(|&c| c == b'=') {
                    if !line.trim_ascii_start().starts_with(b"#") {
                        let mut s = eq + 1;
                        while s < line.len() && line[s] == b' ' {
                            s += 1;
                        }
                        let mut e = s;
                        let mut quoted = false;
                        while e < line.len() && line[e] != b'\n' && (quoted || line[e] != b'#') {
                            if line[e] == b'"' {
                                quoted = !quoted;
                            }
                            e += 1;
                        }
                        while e > s && line[e - 1] == b' ' {
                            e -= 1;
                        }
                        if e > s {
                            out.push((at + s, at + e));
                        }
                    }
                }
                at += line.len();
            }
            out
        }
        Dialect::Json => {
            let mut out = number_spans(t);
            out.extend(string_spans(t));
            for kw in [&b"true"[..], b"false", b"null"] {
                let mut i = 0;
                while i + kw.len() <= t.len() {
                    if &t[i..i + kw.len()] == kw {
                        out.push((i, i + kw.len()));
                    }
                    i += 1;
                }
            }
            out
        }
        Dialect::Csv | Dialect::Plain => {
            let mut out = Vec::new();
            let mut s = 0;
            for (i, &c) in t.iter().enumerate() {
                if c == b',' || c == b'\n' || c == b'/' {
                    out.push((s, i));
                    s = i + 1;
                }
            }
            out.push((s, t.len()));
            out
        }
    }
}

/// Spans of keys: TOML `key` before `=` and names in `[table]` headers;
/// JSON `"key"` before `:`.
fn key_spans(t: &[u8], d: Dialect) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    match d {
        Dialect::Toml => {
            let mut at = 0;
            for line in t.split_inclusive(|&c| c == b'\n') {
                let lead = line.len() - line.trim_ascii_start().len();
                let body = &line[lead..];
                if body.first() == Some(&b'[') {
                    let s = lead + body.iter().take_while(|&&c| c == b'[').count();
                    let e = s + line[s..].iter().take_while(|&&c| c != b']').count();
                    if e > s && e < line.len() {
                        out.push((at + s, at + e));
                    }
                } else if let Some(eq) = line.iter().position(|&c| c == b'=') {
                    let mut e = eq;
                    while e > lead && line[e - 1] == b' ' {
                        e -= 1;
                    }
                    if e > lead && !body.starts_with(b"#") {
                        out.push((at + lead, at + e));
                    }
                }
                at += line.len();
            }
        }
        Dialect::Json => {
            for (s, e) in string_spans(t) {
                let mut j = e;
                while j < t.len() && t[j] == b' ' {
                    j += 1;
                }
                if t.get(j) == Some(&b':') {
                    out.push((s, e));
                }
            }
        }
        Dialect::Csv | Dialect::Plain => {}
    }
    out
}

fn line_spans(t: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    for line in t.split_inclusive(|&c| c == b'\n') {
        out.push((s, s + line.len()));
        s += line.len();
    }
    out
}

fn replace(t: &mut Vec<u8>, (s, e): (usize, usize), with: &[u8]) {
    t.splice(s..e, with.iter().copied());
}

/// The kinds of mutation, in the order of [`MUTATION_WEIGHTS`].
pub const MUTATIONS: &[&str] = &[
    "bit_flip",
    "byte_set",
    "insert",
    "delete",
    "truncate",
    "line_delete",
    "line_duplicate",
    "line_swap",
    "number_extreme",
    "type_swap",
    "string_swap",
    "key_rename",
    "table_for_value",
    "splice",
];
const MUTATION_WEIGHTS: &[usize] = &[8, 5, 8, 6, 3, 6, 5, 3, 20, 12, 5, 6, 4, 4];

/// Applies one mutation of kind `k` (an index into [`MUTATIONS`]) to `t`;
/// `corpus` gives keys, strings and lines of the other files. Returns false
/// if the kind did not apply (nothing to mutate).
fn mutate_once(rng: &mut Rng, t: &mut Vec<u8>, k: usize, corpus: &[Vec<u8>], d: Dialect) -> bool {
    let other = rng.pick(corpus).clone();
    match MUTATIONS[k] {
        "bit_flip" => {
            if t.is_empty() {
                return false;
            }
            let i = rng.below(t.len());
            t[i] ^= 1 << rng.below(8);
        }
        "byte_set" => {
            if t.is_empty() {
                return false;
            }
            let i = rng.below(t.len());
            t[i] = if rng.chance(1, 2) {
                rng.u8()
            } else {
                *rng.pick(b"[]{}=\"',.:#\n\t 0123456789-+eE_xX\\/")
            };
        }
        "insert" => {
            let at = rng.below(t.len() + 1);
            let ins: Vec<u8> = if rng.chance(1, 3) {
                (0..rng.range(1, 8)).map(|_| rng.u8()).collect()
            } else {
                rng.pick(TOKENS).as_bytes().to_vec()
            };
            replace(t, (at, at), &ins);
        }
        "delete" => {
            if t.is_empty() {
                return false;
            }
            let s = rng.below(t.len());
            let e = (s + rng.range(1, 32)).min(t.len());
            replace(t, (s, e), b"");
        }
        "truncate" => {
            let at = rng.below(t.len() + 1);
            t.truncate(at);
        }
        "line_delete" | "line_duplicate" | "line_swap" => {
            let lines = line_spans(t);
            if lines.is_empty() {
                return false;
            }
            let a = *rng.pick(&lines);
            let b = *rng.pick(&lines);
            match MUTATIONS[k] {
                "line_delete" => replace(t, a, b""),
                "line_duplicate" => {
                    let mut line = t[a.0..a.1].to_vec();
                    if line.last() != Some(&b'\n') {
                        line.push(b'\n');
                    }
                    let at = if rng.chance(1, 2) { a.1 } else { b.0 };
                    replace(t, (at, at), &line);
                }
                _ => {
                    let (x, y) = if a.0 <= b.0 { (a, b) } else { (b, a) };
                    if x == y {
                        return false;
                    }
                    let lx = t[x.0..x.1].to_vec();
                    let ly = t[y.0..y.1].to_vec();
                    replace(t, y, &lx);
                    replace(t, x, &ly);
                }
            }
        }
        "number_extreme" => {
            let spans = number_spans(t);
            if spans.is_empty() {
                return false;
            }
            let s = *rng.pick(&spans);
            let v = rng.pick(EXTREME_NUMBERS).as_bytes().to_vec();
            replace(t, s, &v);
        }
        "type_swap" => {
            let spans = value_spans(t, d);
            if spans.is_empty() {
                return false;
            }
            let s = *rng.pick(&spans);
            let v = match d {
                Dialect::Toml => rng.pick(TOML_VALUES),
                Dialect::Json => rng.pick(JSON_VALUES),
                Dialect::Csv | Dialect::Plain => rng.pick(CSV_VALUES),
            };
            replace(t, s, v.as_bytes());
        }
        "string_swap" => {
            let spans = string_spans(t);
            let theirs = string_spans(&other);
            if spans.is_empty() {
                return false;
            }
            let s = *rng.pick(&spans);
            let v: Vec<u8> = match rng.below(4) {
                0 if !theirs.is_empty() => {
                    let o = *rng.pick(&theirs);
                    other[o.0..o.1].to_vec()
                }
                1 => {
                    let mut v = b"\"".to_vec();
                    v.extend(std::iter::repeat_n(b'a', rng.range(100, 5000)));
                    v.push(b'"');
                    v
                }
                2 => rng
                    .pick(&[
                        "\"\"",
                        "\" \"",
                        "\"\\u00fc\"",
                        "\"\\n\"",
                        "\"/\"",
                        "\"..\"",
                        "\"/dev/null\"",
                        "\"\\u0000\"",
                    ])
                    .as_bytes()
                    .to_vec(),
                _ => {
                    let mut v = t[s.0..s.1].to_vec();
                    let i = rng.range(1, v.len().saturating_sub(1).max(1));
                    v.insert(i.min(v.len()), rng.u8() & 0x7F);
                    v
                }
            };
            replace(t, s, &v);
        }
        "key_rename" => {
            let spans = key_spans(t, d);
            let theirs = key_spans(&other, d);
            if spans.is_empty() {
                return false;
            }
            let s = *rng.pick(&spans);
            let v: Vec<u8> = if !theirs.is_empty() && rng.chance(3, 4) {
                let o = *rng.pick(&theirs);
                other[o.0..o.1].to_vec()
            } else {
                let mut v = t[s.0..s.1].to_vec();
                v.push(*rng.pick(b"x_.1"));
                v
            };
            replace(t, s, &v);
        }
        "table_for_value" => {
            if d != Dialect::Toml {
                // A scalar for an object or array, or the reverse.
                let spans = value_spans(t, d);
                if spans.is_empty() {
                    return false;
                }
                let s = *rng.pick(&spans);
                let inner = t[s.0..s.1].to_vec();
                let mut v = b"{\"v\":".to_vec();
                v.extend(inner);
                v.push(b'}');
                replace(t, s, &v);
                return true;
            }
            let lines = line_spans(t);
            if lines.is_empty() {
                return false;
            }
            let l = *rng.pick(&lines);
            let line = t[l.0..l.1].to_vec();
            let body = line.trim_ascii();
            if body.starts_with(b"[") {
                // A table header becomes a key with a value.
                let name: Vec<u8> = body
                    .iter()
                    .copied()
                    .filter(|c| *c != b'[' && *c != b']')
                    .collect();
                let mut v = name;
                v.extend_from_slice(b" = 1\n");
                replace(t, l, &v);
            } else if let Some(eq) = line.iter().position(|&c| c == b'=') {
                // A key = value line becomes a table, or an inline table.
                let key = line[..eq].trim_ascii().to_vec();
                let mut v = Vec::new();
                if rng.chance(1, 2) {
                    v.push(b'[');
                    v.extend(&key);
                    v.extend_from_slice(b"]\n");
                } else {
                    v.extend(&key);
                    v.extend_from_slice(b" = { value = ");
                    v.extend(line[eq + 1..].trim_ascii());
                    v.extend_from_slice(b" }\n");
                }
                replace(t, l, &v);
            } else {
                return false;
            }
        }
        "splice" => {
            let lines = line_spans(&other);
            if lines.is_empty() {
                return false;
            }
            let a = rng.below(lines.len());
            let b = (a + rng.range(1, 12)).min(lines.len());
            let chunk = other[lines[a].0..lines[b - 1].1].to_vec();
            let mine = line_spans(t);
            let at = if mine.is_empty() {
                0
            } else {
                rng.pick(&mine).0
            };
            replace(t, (at, at), &chunk);
        }
        _ => unreachable!(),
    }
    true
}

/// A mutant of `text`: 1 mutation (half the time) to 8 stacked. Returns
/// the bytes and the kind of the first mutation.
pub fn mutate(
    rng: &mut Rng,
    text: &[u8],
    corpus: &[Vec<u8>],
    d: Dialect,
) -> (Vec<u8>, &'static str) {
    let mut t = text.to_vec();
    let n = match rng.below(10) {
        0..=4 => 1,
        5..=6 => 2,
        _ => rng.range(3, 8),
    };
    let mut first = "";
    let mut applied = 0;
    let mut tries = 0;
    while applied < n && tries < 4 * n {
        tries += 1;
        let k = rng.weighted(MUTATION_WEIGHTS);
        if mutate_once(rng, &mut t, k, corpus, d) {
            if applied == 0 {
                first = MUTATIONS[k];
            }
            applied += 1;
        }
    }
    (t, if applied == 0 { "none_applied" } else { first })
}

// ------------------------------------------------------------ text driver

/// One shipped file: what errors must name it by, and its bytes.
#[derive(Clone, Debug)]
pub struct Seed {
    pub origin: String,
    pub text: Vec<u8>,
}

/// Every file of `dir` whose name ends with `ext`, sorted; `origin` of each
/// is `origin_prefix` + file name.
pub fn seeds_in(dir: &std::path::Path, ext: &str, origin_prefix: &str) -> Vec<Seed> {
    let mut out: Vec<Seed> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(ext))
        .map(|p| Seed {
            origin: format!(
                "{origin_prefix}{}",
                p.file_name().unwrap().to_string_lossy()
            ),
            text: std::fs::read(&p).unwrap(),
        })
        .collect();
    out.sort_by(|a, b| a.origin.cmp(&b.origin));
    assert!(!out.is_empty(), "no *{ext} files in {}", dir.display());
    out
}

/// What the decoder under test did with one input: `Ok(label)` counts an
/// outcome (labels starting with `ok` are successful decodes), `Err(text)`
/// is a violated property (a bad error message, a failed round trip).
pub type Verdict = Result<&'static str, String>;

struct Failure {
    kind: &'static str,
    what: String,
    case: u64,
    input: Vec<u8>,
    minimised: Vec<u8>,
    origin: String,
}

fn show(b: &[u8]) -> String {
    if b.len() > 4000 {
        format!(
            "{:?} ... ({} bytes)",
            String::from_utf8_lossy(&b[..4000]),
            b.len()
        )
    } else {
        format!("{:?}", String::from_utf8_lossy(b))
    }
}

fn save_failure(target: &str, n: usize, f: &Failure) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join("amb-fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join(format!("{target}-{n}.txt"));
    let _ = std::fs::write(&p, &f.minimised);
    let _ = std::fs::write(dir.join(format!("{target}-{n}.full.txt")), &f.input);
    p
}

/// Fuzzes a file decoder: [`cases`] mutants of the `seeds` (each decoded
/// with its seed's origin). `check(bytes, origin)` runs the decoder and
/// judges the result. Every unmutated seed must decode (`ok...`). Panics
/// and violations are collected (one per distinct panic site or violation
/// text), minimised, saved, and fail the test at the end.
pub fn fuzz_text(
    target: &str,
    seeds: &[Seed],
    dialect: Dialect,
    check: &dyn Fn(&[u8], &str) -> Verdict,
) -> Tally {
    let seed = seed(target);
    let mut tally = Tally::new(target, seed);
    for s in seeds {
        match catch(|| check(&s.text, &s.origin)) {
            Ok(Ok(label)) if label.starts_with("ok") => {}
            other => panic!(
                "{target}: the unmutated seed {} does not decode: {other:?}",
                s.origin
            ),
        }
    }
    let corpus: Vec<Vec<u8>> = seeds.iter().map(|s| s.text.clone()).collect();
    let mut failures: Vec<Failure> = Vec::new();
    let show_label = std::env::var("AMB_FUZZ_SHOW").ok();
    let mut slowest: Option<(u64, String, Vec<u8>)> = None;
    let mut shown: Vec<String> = Vec::new();
    let n = cases();
    for case in 0..n {
        let mut rng = Rng::for_case(seed, case);
        let s = rng.pick(seeds);
        let (input, first) = if rng.chance(1, 100) {
            (s.text.clone(), "none")
        } else {
            mutate(&mut rng, &s.text, &corpus, dialect)
        };
        tally.input();
        tally.add(&format!("mut_{first}"));
        let t0 = Instant::now();
        let r = catch(|| check(&input, &s.origin));
        let dt = t0.elapsed();
        if dt > tally.slowest {
            slowest = Some((case, s.origin.clone(), input.clone()));
        }
        tally.time(dt);
        let (kind, what) = match r {
            Ok(Ok(label)) => {
                tally.add(label);
                if show_label.as_deref() == Some(label) && !shown.contains(&s.origin) {
                    // AMB_FUZZ_SHOW=<outcome>: print one minimised input of
                    // that outcome per seed file.
                    let same =
                        |b: &[u8]| matches!(catch(|| check(b, &s.origin)), Ok(Ok(l)) if l == label);
                    let m = minimise(&input, &same);
                    eprintln!(
                        "{target}: {label} from {} (case {case}): {}",
                        s.origin,
                        show(&m)
                    );
                    shown.push(s.origin.clone());
                }
                continue;
            }
            Ok(Err(v)) => {
                tally.add("VIOLATION");
                ("violation", v)
            }
            Err(p) => {
                tally.add("PANIC");
                ("panic", p)
            }
        };
        let key = if kind == "panic" {
            panic_site(&what)
        } else {
            what.clone()
        };
        let dup = failures.iter().any(|f| {
            f.kind == kind
                && (if kind == "panic" {
                    panic_site(&f.what) == key
                } else {
                    f.what == key
                })
        });
        if dup || failures.len() >= 8 {
            continue;
        }
        let origin = s.origin.clone();
        let still = |b: &[u8]| -> bool {
            match catch(|| check(b, &origin)) {
                Err(p) => kind == "panic" && panic_site(&p) == key,
                Ok(Err(_)) => kind == "violation",
                Ok(Ok(_)) => false,
            }
        };
        let minimised = minimise(&input, &still);
        failures.push(Failure {
            kind,
            what,
            case,
            input,
            minimised,
            origin,
        });
    }
    tally.report();
    if let (Some("slowest"), Some((case, origin, input))) = (show_label.as_deref(), &slowest) {
        // AMB_FUZZ_SHOW=slowest: the lines of the slowest input that are
        // not in its seed file.
        let seed_text = &seeds.iter().find(|s| &s.origin == origin).unwrap().text;
        let known: Vec<&[u8]> = seed_text.split(|&c| c == b'\n').collect();
        let new: Vec<String> = input
            .split(|&c| c == b'\n')
            .filter(|l| !known.contains(l))
            .map(|l| String::from_utf8_lossy(l).into_owned())
            .collect();
        eprintln!("{target}: slowest input: case {case}, from {origin}, new lines {new:?}");
    }
    if !failures.is_empty() {
        let mut msg = format!(
            "{target}: {} distinct failure(s) (seed {seed:#x}; AMB_FUZZ_CASES={n}):\n",
            failures.len()
        );
        for (i, f) in failures.iter().enumerate() {
            let p = save_failure(target, i, f);
            let _ = writeln!(
                msg,
                "--- {} in case {} (origin {}): {}\n    minimised input ({}): {}\n",
                f.kind,
                f.case,
                f.origin,
                f.what.trim_end(),
                p.display(),
                show(&f.minimised)
            );
        }
        panic!("{msg}");
    }
    tally
}

/// For checks: the error text `e` names `origin` and says something (not
/// only the file name, and not a sentence that stops at a colon).
pub fn names_origin(e: &str, origin: &str) -> Result<(), String> {
    if !e.contains(origin) {
        return Err(format!("error does not name the file {origin:?}: {e:?}"));
    }
    let rest = e.replacen(origin, "", 1);
    if rest
        .trim_matches(|c: char| c == ':' || c.is_whitespace())
        .is_empty()
    {
        return Err(format!("error has no message: {e:?}"));
    }
    if dangling(e) {
        return Err(format!("error message stops at a colon: {e:?}"));
    }
    Ok(())
}

/// True if `e` ends with a colon: the detail after it is missing.
pub fn dangling(e: &str) -> bool {
    e.trim_end().ends_with(':')
}
