//! Fuzz tests of the rig and controller file decoders (`parse_rig`,
//! `parse_controller`), mutation-based from the shipped files
//! (`configs/rigs/*.toml`, `configs/controllers/*.toml`).
//!
//! Inputs per target: `AMB_FUZZ_CASES` (see
//! `crates/amb-signals/tests/fuzzkit/mod.rs`; `hil/fuzz` runs a million).
//! Properties: no input panics; every error names the file it was given
//! (`ConfigError::file` is the origin and the message starts with it) and
//! says something (a non-empty message).
#[path = "../../amb-signals/tests/fuzzkit/mod.rs"]
mod fuzzkit;

use std::path::{Path, PathBuf};

use amb_config::{parse_controller, parse_rig, ConfigError};
use fuzzkit::{dangling, fuzz_text, names_origin, seeds_in, Dialect, Verdict};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// The properties every error must have.
fn judge_error(e: &ConfigError, origin: &str) -> Verdict {
    if e.file != origin {
        return Err(format!(
            "error names file {:?}, not {origin:?}: {e}",
            e.file
        ));
    }
    if e.message.trim().is_empty() {
        return Err(format!("empty error message (key {:?})", e.key));
    }
    if dangling(&e.message) {
        return Err(format!("the message ends in a colon: {e}"));
    }
    names_origin(&e.to_string(), origin)?;
    Ok(if e.key.is_empty() {
        "err_no_key"
    } else {
        "err_key"
    })
}

#[test]
fn rig_files() {
    let seeds = seeds_in(&configs().join("rigs"), ".toml", "configs/rigs/");
    fuzz_text("rig_files", &seeds, Dialect::Toml, &|b, origin| {
        let text = String::from_utf8_lossy(b);
        match parse_rig(&text, origin) {
            Ok(_) => Ok("ok"),
            Err(e) => judge_error(&e, origin),
        }
    });
}

#[test]
fn controller_files() {
    // Each controller pairs with the rig file of the same name, or else
    // with the one its `rig_name` names (zhang2023-rigid-cog.toml).
    let seeds = seeds_in(
        &configs().join("controllers"),
        ".toml",
        "configs/controllers/",
    );
    let rigs: Vec<(String, amb_plant::RigParams)> = seeds
        .iter()
        .map(|s| {
            let name = s.origin.rsplit('/').next().unwrap();
            let mut p = configs().join("rigs").join(name);
            if !p.exists() {
                let text =
                    std::fs::read_to_string(configs().join("controllers").join(name)).unwrap();
                let rig_name = text
                    .lines()
                    .find_map(|l| l.strip_prefix("rig_name = \""))
                    .and_then(|l| l.split('"').next())
                    .unwrap_or_else(|| panic!("{name}: no rig file and no rig_name"));
                p = configs().join("rigs").join(format!("{rig_name}.toml"));
            }
            let rig = amb_config::load_rig(&p).unwrap_or_else(|e| panic!("{e}"));
            (s.origin.clone(), rig)
        })
        .collect();
    fuzz_text("controller_files", &seeds, Dialect::Toml, &|b, origin| {
        let text = String::from_utf8_lossy(b);
        let rig = &rigs.iter().find(|(o, _)| o == origin).unwrap().1;
        match parse_controller(&text, origin, rig) {
            Ok(_) => Ok("ok"),
            Err(e) => judge_error(&e, origin),
        }
    });
}
