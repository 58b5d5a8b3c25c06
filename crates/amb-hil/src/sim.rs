//! One-process runners.
//!
//! - [`run_direct`]: plant and controller interleaved in one thread with the
//!   same one-period command delay as the loops; no link. The fastest way to
//!   produce a trace (`amb sim`) and an independent check of the loops: its
//!   digest must equal theirs.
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
        on_row(&row);
        sink.push(&row)?;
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
