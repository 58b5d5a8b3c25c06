//! Fuzz tests of the CAN link file decoders (`amb_config::can_link`:
//! `parse_timing`, `parse_layout` for classic and FD), mutation-based from
//! `configs/links/can.toml`. Each input goes through all three.
//!
//! Inputs per target: `AMB_FUZZ_CASES` (see
//! `crates/amb-signals/tests/fuzzkit/mod.rs`; `hil/fuzz` runs a million).
//! Properties: no input panics; every error names the file and says
//! something; an accepted layout validates, is of the kind asked for and
//! carries a message through its encoder and decoder; an accepted timing
//! is in range and gives a finite bus load.
#[path = "../../amb-signals/tests/fuzzkit/mod.rs"]
mod fuzzkit;

use std::path::Path;

use amb_config::can_link::{parse_layout, parse_timing, MAX_DATA_BITRATE, NOMINAL_BITRATE_RANGE};
use amb_signals::can::{CanLayout, Decoder, Encoder};
use amb_signals::can_timing::{bus_load, StatusIntervals};
use amb_signals::{CurrentCommand, SensorSample};
use fuzzkit::{fuzz_text, names_origin, seeds_in, Dialect, Seed, Verdict};

fn judge_err(e: &amb_config::ConfigError, origin: &str) -> Result<(), String> {
    names_origin(&format!("{e:#}"), origin)
}

fn judge_layout(l: &CanLayout, fd: bool) -> Result<(), String> {
    if l.validate().is_err() || l.fd != fd {
        return Err(format!("accepted an invalid layout (fd {fd}): {l:?}"));
    }
    let s = SensorSample {
        tick: 7,
        flags: 0,
        adc_counts: [1, -2, 3, -4, 5],
    };
    let c = CurrentCommand {
        answers_tick: 7,
        flags: 0,
        coil_counts: [9; 10],
    };
    let mut ds = Decoder::<SensorSample>::new(l).map_err(|e| e.to_string())?;
    let mut dc = Decoder::<CurrentCommand>::new(l).map_err(|e| e.to_string())?;
    let gs = Encoder::<SensorSample>::new(l).unwrap().encode(&s);
    let gc = Encoder::<CurrentCommand>::new(l).unwrap().encode(&c);
    let got_s = gs
        .as_slice()
        .iter()
        .filter_map(|f| ds.feed_frame(f).message())
        .last();
    let got_c = gc
        .as_slice()
        .iter()
        .filter_map(|f| dc.feed_frame(f).message())
        .last();
    if got_s != Some(s) || got_c != Some(c) {
        return Err(format!("accepted layout {l:?} does not carry messages"));
    }
    Ok(())
}

fn check(b: &[u8], origin: &str) -> Verdict {
    let text = String::from_utf8_lossy(b);
    let timing = match parse_timing(&text, origin) {
        Ok(t) => {
            let r = t.bitrates;
            let load = bus_load(
                &CanLayout::preset(true),
                r,
                1000.0,
                StatusIntervals::DEFAULT,
            )
            .load();
            if !(NOMINAL_BITRATE_RANGE.contains(&r.nominal_bps)
                && (r.nominal_bps..=MAX_DATA_BITRATE).contains(&r.data_bps)
                && t.max_bus_load_percent > 0.0
                && t.max_bus_load_percent <= 100.0
                && load.is_finite()
                && load > 0.0)
            {
                return Err(format!("accepted timing {t:?} (load {load})"));
            }
            true
        }
        Err(e) => {
            judge_err(&e, origin)?;
            false
        }
    };
    let mut layouts = [false; 2];
    for (fd, ok) in [false, true].into_iter().zip(&mut layouts) {
        match parse_layout(&text, origin, fd) {
            Ok(l) => {
                judge_layout(&l, fd)?;
                *ok = true;
            }
            Err(e) => judge_err(&e, origin)?,
        }
    }
    Ok(match (timing, layouts) {
        (true, [true, true]) => "ok_all",
        (true, [false, false]) => "ok_timing_only",
        (false, [false, false]) => "err_all",
        (false, _) => "ok_layout_only",
        (true, _) => "ok_timing_and_one_layout",
    })
}

#[test]
fn can_link_files() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/links");
    let mut seeds = seeds_in(&dir, ".toml", "configs/links/");
    // And a variant with extended ids, a max delta above 1 and no timing
    // keys (the defaults), so mutations start from those paths too.
    seeds.push(Seed {
        origin: "configs/links/can-extended.toml".into(),
        text: b"max_delta_counter = 3\nextended_ids = true\n\n[classic]\nsensor_base_id = 0x18FF0000\ncommand_base_id = 0x18FF0100\n\n[fd]\nsensor_base_id = 0x1FFFFFFE\ncommand_base_id = 0x1FFFFFFF\nbit_rate_switch = false\n".to_vec(),
    });
    fuzz_text("can_link_files", &seeds, Dialect::Toml, &check);
}
