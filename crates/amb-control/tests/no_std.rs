//! The crate graph of amb-control pulls in no `std`: the library is
//! `#![no_std]` with no `extern crate std` anywhere, and its one workspace
//! dependency, amb-signals, is used with its `std` feature off (which makes
//! it `no_std`). The proof on a target without `std`:
//! `cargo build -p amb-control --target thumbv7em-none-eabihf` (README,
//! "Controller core and features"); this test keeps the property where that
//! target is not installed.
use std::path::Path;

fn read(rel: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap()
}

#[test]
fn library_sources_are_no_std_and_amb_signals_is_used_without_std() {
    let lib = read("src/lib.rs");
    assert!(
        lib.lines().any(|l| l.trim() == "#![no_std]"),
        "lib.rs lost #![no_std]"
    );
    for f in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("src")).unwrap() {
        let p = f.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if name == "tests.rs" {
            continue; // #[cfg(test)] only
        }
        let text = std::fs::read_to_string(&p).unwrap();
        for (i, l) in text.lines().enumerate() {
            let code = l.split("//").next().unwrap();
            assert!(
                !code.contains("extern crate std") && !code.contains("std::"),
                "{name}:{}: uses std: {l}",
                i + 1
            );
        }
    }
    let manifest = read("Cargo.toml");
    let dep = manifest
        .lines()
        .find(|l| l.starts_with("amb-signals"))
        .expect("amb-signals dependency");
    assert!(
        !dep.contains("std"),
        "amb-signals with a std feature: {dep}"
    );
    let ws = read("../../Cargo.toml");
    let wdep = ws
        .lines()
        .find(|l| l.starts_with("amb-signals"))
        .expect("workspace amb-signals");
    assert!(!wdep.contains("features"), "{wdep}");
    let signals = read("../amb-signals/src/lib.rs");
    assert!(signals.contains("#![cfg_attr(not(feature = \"std\"), no_std)]"));
    let sig_manifest = read("../amb-signals/Cargo.toml");
    assert!(
        sig_manifest.contains("default = []"),
        "amb-signals' std became a default feature"
    );
}
