//! Fuzz tests of the sweep decoders: sweep files (`SweepFile::from_bytes`,
//! mutation-based from the files of a small Lorenz sweep: whole and a
//! shard) and shard strings (`Shard::parse`, the `--shard I/N` argument).
//!
//! Inputs per target: `AMB_FUZZ_CASES` (see
//! `crates/amb-signals/tests/fuzzkit/mod.rs`; `hil/fuzz` runs a million).
//! Properties: no input panics; every error names the file and says
//! something; a file that parses writes back (`to_bytes`) and reads back to
//! the same file, and writing that again gives the same bytes.
#[path = "../../amb-signals/tests/fuzzkit/mod.rs"]
mod fuzzkit;

mod lorenz;

use std::path::Path;

use amb_dynamics::{run_sweep, Shard, SweepError, SweepFile, SweepPoint, SweepSpec};
use fuzzkit::{fuzz_text, names_origin, Dialect, Seed, Verdict};
use serde_json::json;

fn lorenz_point(i: usize, v: f64) -> Result<SweepPoint, String> {
    lorenz::point(i, v, [50, 12, 100])
}

/// The files of a small sweep: whole, and shard 1/3.
fn sweep_seeds() -> Vec<Seed> {
    let spec = SweepSpec {
        param: "rho".into(),
        from: 24.0,
        to: 30.0,
        steps: 6,
    };
    let ctx = json!({"system": "lorenz", "coord": "x", "sigma": 10.0, "beta": 8.0 / 3.0});
    let whole = run_sweep(&spec, None, 1, false, lorenz_point).unwrap();
    let shard = Shard::new(1, 3).unwrap();
    let part = run_sweep(&spec, Some(shard), 1, false, lorenz_point).unwrap();
    let file = |shard, points| SweepFile::new(spec.clone(), ctx.clone(), shard, points);
    vec![
        Seed {
            origin: "sweep.json".into(),
            text: file(None, whole).to_bytes().unwrap(),
        },
        Seed {
            origin: "shards/sweep-1of3.json".into(),
            text: file(Some(shard), part).to_bytes().unwrap(),
        },
    ]
}

fn judge_sweep(b: &[u8], origin: &str) -> Verdict {
    match SweepFile::from_bytes(b, Path::new(origin)) {
        Ok(f) => {
            let bytes = f
                .to_bytes()
                .map_err(|e| format!("a file that parses does not write: {e}"))?;
            let again = SweepFile::from_bytes(&bytes, Path::new(origin))
                .map_err(|e| format!("a written file does not parse: {e}"))?;
            if again != f {
                return Err(format!("read back differs: {f:?} vs {again:?}"));
            }
            if again.to_bytes().ok().as_deref() != Some(&bytes[..]) {
                return Err("writing twice gives different bytes".into());
            }
            Ok(if bytes == b { "ok_canonical" } else { "ok" })
        }
        Err(e @ SweepError::Format { .. }) => {
            let SweepError::Format { path, message } = &e else {
                unreachable!()
            };
            if path != Path::new(origin) || message.trim().is_empty() {
                return Err(format!("bad error: {e:?}"));
            }
            names_origin(&e.to_string(), origin).map(|_| "err")
        }
        Err(e) => Err(format!("not a Format error: {e:?}")),
    }
}

#[test]
fn sweep_files() {
    fuzz_text("sweep_files", &sweep_seeds(), Dialect::Json, &judge_sweep);
}

#[test]
fn shard_strings() {
    let seeds: Vec<Seed> = ["0/1", "3/8", " 12 / 40 ", "0/4", "99/100"]
        .iter()
        .map(|s| Seed {
            origin: "--shard".into(),
            text: s.as_bytes().to_vec(),
        })
        .collect();
    fuzz_text("shard_strings", &seeds, Dialect::Plain, &|b, _| {
        let s = String::from_utf8_lossy(b);
        match Shard::parse(&s) {
            Ok(sh) if sh.index < sh.count => {
                // Round trip through its display form.
                match Shard::parse(&sh.to_string()) {
                    Ok(again) if again == sh => Ok("ok"),
                    other => Err(format!("{sh} does not read back: {other:?}")),
                }
            }
            Ok(sh) => Err(format!("accepted {sh:?}")),
            Err(e @ SweepError::Shard(_)) if !e.to_string().trim().is_empty() => Ok("err"),
            Err(e) => Err(format!("bad error: {e:?}")),
        }
    });
}
