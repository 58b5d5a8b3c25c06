//! `sim::run_direct_pipelined` (what `amb sim` runs: the recording on a
//! second thread) against the one-thread `sim::run_direct_scripted`: the
//! same rows in the same order, so the same digest, summary and CSV bytes;
//! a recorder that cannot write ends the run with its error instead of
//! hanging or losing rows silently.
use amb_control::{seed_controller, Controller};
use amb_hil::sim::{run_direct_pipelined, run_direct_scripted};
use amb_hil::trace::{LevitationCheck, TraceRow, TraceSink, TraceSummary};
use amb_plant::{seed_rig, RigidPlant};

fn check() -> LevitationCheck {
    LevitationCheck {
        settle_s: 0.2,
        band_m: [30e-6, 30e-6, 30e-6, 30e-6, 40e-6],
    }
}

/// A run of `steps` ticks through one of the runners, the controller
/// disabled at tick 3000 (a drop: the rows change character mid-run).
fn run(
    pipelined: bool,
    steps: u64,
    csv: Option<&std::path::Path>,
) -> std::io::Result<(TraceSummary, Vec<u32>)> {
    let rig = seed_rig();
    let mut plant = RigidPlant::new(&rig).unwrap();
    let mut ctrl = Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap();
    let mut sink = TraceSink::new(check(), csv)?;
    let mut ticks = Vec::new();
    let on_row = |r: &TraceRow| ticks.push(r.tick);
    let before = |k: u64, c: &mut Controller| {
        if k == 3000 {
            c.disable();
        }
    };
    if pipelined {
        run_direct_pipelined(&mut plant, &mut ctrl, steps, &mut sink, on_row, before)?;
    } else {
        run_direct_scripted(&mut plant, &mut ctrl, steps, &mut sink, on_row, before)?;
    }
    Ok((sink.finish()?, ticks))
}

#[test]
fn the_pipelined_runner_gives_the_one_thread_runners_trace() {
    let dir = std::env::temp_dir().join(format!("amb-pipelined-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Not a multiple of the batch: the last, partial batch must arrive too.
    let steps = 5_000 + 77;
    let (a, ticks_a) = run(false, steps, Some(&dir.join("one.csv"))).unwrap();
    let (b, ticks_b) = run(true, steps, Some(&dir.join("two.csv"))).unwrap();
    assert_eq!(a.rows, steps);
    assert_eq!(a, b, "summaries (digest {} vs {})", a.digest, b.digest);
    assert_eq!(ticks_a, (0..steps as u32).collect::<Vec<_>>());
    assert_eq!(ticks_a, ticks_b, "on_row saw every row in order");
    let (csv_a, csv_b) = (
        std::fs::read(dir.join("one.csv")).unwrap(),
        std::fs::read(dir.join("two.csv")).unwrap(),
    );
    assert!(csv_a.len() > 1_000_000, "{} bytes of CSV", csv_a.len());
    assert!(csv_a == csv_b, "the CSV files differ");
    println!(
        "{steps} rows: digest {} both ways, CSV {} bytes equal",
        a.digest,
        csv_a.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recorder_that_cannot_write_ends_the_run_with_its_error() {
    // /dev/full takes the file but refuses every write (ENOSPC): the 1 MiB
    // buffer fills after about 3000 rows and the recorder fails.
    let e = run(true, 20_000, Some(std::path::Path::new("/dev/full")))
        .expect_err("a CSV on /dev/full cannot be written");
    assert_eq!(
        e.raw_os_error(),
        Some(28),
        "the recorder's own error (ENOSPC), not a hand-over error: {e}"
    );
    // The one-thread runner fails the same way.
    let e1 = run(false, 20_000, Some(std::path::Path::new("/dev/full"))).unwrap_err();
    assert_eq!(e1.raw_os_error(), Some(28), "{e1}");
}
