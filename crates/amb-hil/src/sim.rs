//! One-process runners.
//!
//! - [`run_direct`]: plant and controller interleaved in one thread with the
//!   same one-period command delay as the loops; no link. An independent
//!   check of the loops: its digest must equal theirs.
//!   [`run_direct_pipelined`] is the same with the recording on a second
//!   thread, the fastest way to produce a trace (`amb sim`).
//! - [`run_inproc`]: the real plant loop and controller loop on two threads
//!   over the crossbeam link (`amb hil --link inproc`).
use amb_control::{Controller, ControllerOf, Real};
use amb_plant::PlantModel;
use amb_signals::{sample_flags, CurrentCommand, SensorSample};

use crate::ctrl_loop::{self, CommandHook, CtrlLoopConfig, CtrlLoopReport};
use crate::plant_loop::{self, PlantLoopConfig, PlantLoopError, PlantLoopReport};
use crate::trace::{RecordTx, TraceRow, TraceSink};

/// Runs `steps` ticks of plant and controller in one thread, feeding every
/// row to `sink` (not real-time: nothing is ever dropped).
pub fn run_direct<P: PlantModel, R: Real>(
    plant: &mut P,
    ctrl: &mut ControllerOf<R>,
    steps: u64,
    sink: &mut TraceSink,
) -> std::io::Result<()> {
    run_direct_with(plant, ctrl, steps, sink, |_| {})
}

/// [`run_direct`], also handing every row to `on_row` (offline analysis).
pub fn run_direct_with<P: PlantModel, R: Real>(
    plant: &mut P,
    ctrl: &mut ControllerOf<R>,
    steps: u64,
    sink: &mut TraceSink,
    on_row: impl FnMut(&TraceRow),
) -> std::io::Result<()> {
    run_direct_scripted(plant, ctrl, steps, sink, on_row, |_, _| {})
}

/// [`run_direct_with`], calling `before(tick, ctrl)` before the controller
/// answers each sample: a scenario acts on the controller there (switch the
/// amplifiers off, levitate, land) at exact ticks. The controller may be
/// the `f64` one or the firmware's `f32` core (`Controller::<f32>`).
pub fn run_direct_scripted<P: PlantModel, R: Real>(
    plant: &mut P,
    ctrl: &mut ControllerOf<R>,
    steps: u64,
    sink: &mut TraceSink,
    mut on_row: impl FnMut(&TraceRow),
    before: impl FnMut(u64, &mut ControllerOf<R>),
) -> std::io::Result<()> {
    run_direct_rows(
        plant,
        ctrl,
        steps,
        |row| {
            on_row(row);
            sink.push(row)
        },
        before,
    )
}

/// Rows handed from the simulating thread to the recording thread at once.
const PIPELINE_BATCH_ROWS: usize = 256;

/// Batches in flight between the two threads (the simulating thread waits
/// when they are all full: nothing is dropped).
const PIPELINE_BATCHES: usize = 8;

/// [`run_direct_scripted`] on two threads: the plant and the controller on
/// the calling thread, the rows' consumers (`on_row`, then `sink`: the
/// digest, the checks, the CSV) on a second one, the rows handed over in
/// batches of 256 through a bounded channel. The same
/// rows in the same order, so the same trace, digest and CSV bytes; the
/// simulation does not wait for the formatting unless the recorder falls
/// 8 batches behind, and then it waits (an offline run
/// loses nothing; never use this in a real-time loop). `amb sim` runs this.
pub fn run_direct_pipelined<P: PlantModel, R: Real>(
    plant: &mut P,
    ctrl: &mut ControllerOf<R>,
    steps: u64,
    sink: &mut TraceSink,
    mut on_row: impl FnMut(&TraceRow) + Send,
    before: impl FnMut(u64, &mut ControllerOf<R>),
) -> std::io::Result<()> {
    use crossbeam::channel::bounded;
    let (full_tx, full_rx) = bounded::<Vec<TraceRow>>(PIPELINE_BATCHES);
    let (empty_tx, empty_rx) = bounded::<Vec<TraceRow>>(PIPELINE_BATCHES + 2);
    for _ in 0..PIPELINE_BATCHES + 2 {
        let _ = empty_tx.try_send(Vec::with_capacity(PIPELINE_BATCH_ROWS));
    }
    std::thread::scope(|s| {
        let recorder = s.spawn(move || -> std::io::Result<()> {
            for mut batch in full_rx {
                for row in &batch {
                    on_row(row);
                    sink.push(row)?;
                }
                batch.clear();
                let _ = empty_tx.try_send(batch);
            }
            Ok(())
        });
        let mut batch = empty_rx.recv().unwrap_or_default();
        let gone = || std::io::Error::other("the recording thread stopped");
        let ran = run_direct_rows(
            plant,
            ctrl,
            steps,
            |row| {
                batch.push(*row);
                if batch.len() == PIPELINE_BATCH_ROWS {
                    let next = empty_rx
                        .recv()
                        .unwrap_or_else(|_| Vec::with_capacity(PIPELINE_BATCH_ROWS));
                    full_tx
                        .send(std::mem::replace(&mut batch, next))
                        .map_err(|_| gone())?;
                }
                Ok(())
            },
            before,
        );
        if !batch.is_empty() && ran.is_ok() {
            let _ = full_tx.send(batch);
        }
        drop(full_tx);
        // The recorder's error (a CSV that cannot be written) is the cause
        // of a stopped hand-over: report it first.
        let recorded = recorder.join().unwrap_or_else(|_| Err(gone()));
        recorded.and(ran)
    })
}

/// The loop of the direct runners: every row to `push` (its error ends
/// the run).
fn run_direct_rows<P: PlantModel, R: Real>(
    plant: &mut P,
    ctrl: &mut ControllerOf<R>,
    steps: u64,
    mut push: impl FnMut(&TraceRow) -> std::io::Result<()>,
    mut before: impl FnMut(u64, &mut ControllerOf<R>),
) -> std::io::Result<()> {
    let mut applied = CurrentCommand {
        answers_tick: u32::MAX,
        ..Default::default()
    };
    for k in 0..steps {
        let sample = SensorSample {
            tick: k as u32,
            flags: if k + 1 == steps { sample_flags::END } else { 0 },
            adc_counts: plant.read_sensors(),
        };
        let row = TraceRow {
            tick: sample.tick,
            time_s: plant.time_s(),
            sensor_counts: sample.adc_counts,
            applied_answers_tick: applied.answers_tick,
            applied_flags: applied.flags,
            applied_coil_counts: applied.coil_counts,
            obs: plant.observe(),
            ..Default::default()
        };
        before(k, ctrl);
        // The answer to sample k is applied from tick k+1 on.
        let answer = ctrl.step(&sample);
        plant.step(&applied);
        applied = answer;
        push(&row)?;
    }
    Ok(())
}

/// Runs the plant loop (on the calling thread) and the controller loop (on a
/// new thread) over the in-process link. `ctrl_rt` is applied on the
/// controller's thread (its report is returned); the caller sets up its own.
pub fn run_inproc<P: PlantModel>(
    plant: &mut P,
    ctrl: Controller,
    pcfg: &PlantLoopConfig,
    ccfg: &CtrlLoopConfig,
    ctrl_rt: Option<amb_rt::RtSetup>,
    rec: &RecordTx,
) -> Result<(PlantLoopReport, CtrlLoopReport, Option<amb_rt::RtReport>), String> {
    run_inproc_with_hook(plant, ctrl, pcfg, ccfg, ctrl_rt, rec, &mut ())
}

/// [`run_inproc`], the controller loop handing every command to `hook`
/// before it is sent ([`ctrl_loop::run_with_hook`]).
pub fn run_inproc_with_hook<P: PlantModel, H: CommandHook + Send + ?Sized>(
    plant: &mut P,
    mut ctrl: Controller,
    pcfg: &PlantLoopConfig,
    ccfg: &CtrlLoopConfig,
    ctrl_rt: Option<amb_rt::RtSetup>,
    rec: &RecordTx,
    hook: &mut H,
) -> Result<(PlantLoopReport, CtrlLoopReport, Option<amb_rt::RtReport>), String> {
    let (mut pe, mut ce) = amb_link::inproc::pair(64);
    std::thread::scope(|s| {
        let ctrl_thread = s.spawn(move || {
            let rt = ctrl_rt.map(|r| r.apply());
            ctrl_loop::run_with_hook(&mut ctrl, &mut ce, ccfg, hook).map(|r| (r, rt))
        });
        let prep = plant_loop::handshake(&mut pe, pcfg.handshake_timeout)
            .and_then(|_| plant_loop::run(plant, &mut pe, pcfg, rec));
        let crep = ctrl_thread
            .join()
            .map_err(|_| "controller thread panicked".to_string())?;
        let prep = prep.map_err(|e: PlantLoopError| e.to_string())?;
        let (crep, crt) = crep.map_err(|e| e.to_string())?;
        Ok((prep, crep, crt))
    })
}
