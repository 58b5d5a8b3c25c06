//! Benchmarks of the loop's parts and of the loop over each link.
//!
//! `cargo bench -p amb-hil --bench hil` prints, for each case, the median
//! over repeated batches (and the spread as min..max of the batch medians),
//! and the ratios the README reports. Every figure is measured in this same
//! run, so ratios hold on a noisy shared machine where absolute numbers do not.
use std::hint::black_box;
use std::time::{Duration, Instant};

use amb_control::{seed_controller, Controller};
use amb_hil::ctrl_loop::{self, CtrlLoopConfig};
use amb_hil::plant_loop::{self, PlantLoopConfig};
use amb_hil::trace::{LevitationCheck, Recorder, TraceSink};
use amb_hil::Mode;
use amb_link::iox::{IoxCtrlEnd, IoxPlantEnd, IoxSettings};
use amb_link::Endpoint;
use amb_plant::{seed_rig, PlantModel, RigidPlant};
use amb_signals::{CurrentCommand, SensorSample};
use amb_testkit::OnePeriodDelay;

const REPS: usize = 15;

fn median(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

/// Runs `f(n)` REPS times; returns (median, min, max) of ns per iteration.
fn measure(n: u64, mut f: impl FnMut(u64)) -> (f64, f64, f64) {
    f(n / 10 + 1); // warm-up
    batches(REPS, |_| {
        let t = Instant::now();
        f(n);
        t.elapsed().as_nanos() as f64 / n as f64
    })
}

/// Median (and range) over `n` batches of `f(batch_index)`.
fn batches(n: usize, f: impl FnMut(usize) -> f64) -> (f64, f64, f64) {
    median((0..n).map(f).collect())
}

/// ns per `plant.step` with the controller closing the loop (one period
/// of command delay, as in every run), continuing `lp`: only the plant's
/// step is timed (two clock reads per step included), over `REPS` batches
/// of `n` steps. The rotor must stay off its touchdown bearings: a plant
/// stepped under a frozen command falls onto them within milliseconds and
/// then times its contact sub-steps instead (what this harness did before
/// 2026-12-25).
fn plant_step_ns<P: PlantModel>(
    lp: &mut OnePeriodDelay,
    plant: &mut P,
    ctrl: &mut Controller,
    n: u64,
    contacts: impl Fn(&P) -> u64,
) -> (f64, f64, f64) {
    let before = contacts(plant);
    let m = batches(REPS, |_| {
        let mut ns = 0u128;
        for _ in 0..n {
            let sample = SensorSample {
                tick: lp.tick,
                flags: 0,
                adc_counts: plant.read_sensors(),
            };
            let answer = ctrl.step(&sample);
            let t = Instant::now();
            plant.step(black_box(&lp.pending));
            ns += t.elapsed().as_nanos();
            lp.pending = answer;
            lp.tick += 1;
        }
        ns as f64 / n as f64
    });
    assert_eq!(
        contacts(plant),
        before,
        "the rotor touched down while its step was timed"
    );
    m
}

fn report(name: &str, m: (f64, f64, f64)) -> f64 {
    println!(
        "{name:<44} median {:>10.1} ns   (batch medians {:.1} .. {:.1})",
        m.0, m.1, m.2
    );
    m.0
}

fn controller() -> Controller {
    let rig = seed_rig();
    Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap()
}

fn check() -> LevitationCheck {
    LevitationCheck {
        settle_s: 0.2,
        band_m: [30e-6; 5],
    }
}

fn cfg(mode: Mode, steps: u64) -> PlantLoopConfig {
    PlantLoopConfig {
        mode,
        steps,
        command_timeout: Duration::from_secs(10),
        handshake_timeout: Duration::from_secs(10),
        busy_tail_ns: 0,
        answer_poll_ns: 50_000,
        min_answer_wait_ns: 20_000,
        overrun: amb_rt::OverrunPolicy::CatchUp,
        ..Default::default()
    }
}

/// Lockstep plant loop and controller loop, each on its own thread, over
/// the ends `mk_plant` and `mk_ctrl` open there (iceoryx2 ports are not
/// `Send`); returns wall ns per step.
fn lockstep_over<P, C>(
    steps: u64,
    mk_plant: impl FnOnce() -> P + Send,
    mk_ctrl: impl FnOnce() -> C + Send,
) -> f64
where
    P: amb_link::PlantEnd,
    C: amb_link::CtrlEnd,
{
    loop_over(Mode::Lockstep, steps, mk_plant, mk_ctrl).0
}

/// As [`lockstep_over`] in `mode`, both loops on fresh threads (so no
/// scheduling setup leaks from one batch to the next); returns (wall ns per
/// step, median sensor-to-command latency in ns as the plant loop measures it).
fn loop_over<P, C>(
    mode: Mode,
    steps: u64,
    mk_plant: impl FnOnce() -> P + Send,
    mk_ctrl: impl FnOnce() -> C + Send,
) -> (f64, f64)
where
    P: amb_link::PlantEnd,
    C: amb_link::CtrlEnd,
{
    // The same setup as `amb hil --mode realtime`: the pair on the last two
    // CPUs, SCHED_FIFO where permitted, 1 ns timer slack.
    let (pcpu, ccpu) = amb_rt::pair_cpus();
    let rt = move |cpu| amb_rt::RtSetup {
        lock_memory: false,
        fifo_priority: Some(80),
        cpu,
        timer_slack_ns: Some(1),
    };
    std::thread::scope(|s| {
        let ctrl = s.spawn(move || {
            if mode == Mode::Realtime {
                rt(ccpu).apply();
            }
            let mut ce = mk_ctrl();
            let mut c = controller();
            let ccfg = CtrlLoopConfig {
                expected_period: (mode == Mode::Realtime).then(|| Duration::from_micros(100)),
                ..Default::default()
            };
            ctrl_loop::run(&mut c, &mut ce, &ccfg).unwrap().samples
        });
        let plant = s.spawn(move || {
            let mut pe = mk_plant();
            let mut plant = RigidPlant::new(&seed_rig()).unwrap();
            let (tx, rec) =
                Recorder::start(TraceSink::new(check(), None).unwrap(), steps as usize + 16);
            if mode == Mode::Realtime {
                rt(pcpu).apply();
            }
            plant_loop::handshake(&mut pe, Duration::from_secs(10)).unwrap();
            let t = Instant::now();
            let rep = plant_loop::run(&mut plant, &mut pe, &cfg(mode, steps), &tx).unwrap();
            let ns = t.elapsed().as_nanos() as f64 / steps as f64;
            rec.finish().unwrap();
            (ns, rep)
        });
        let (ns, rep) = plant.join().unwrap();
        let answered = ctrl.join().unwrap();
        assert_eq!(rep.steps, steps);
        if mode == Mode::Lockstep {
            assert_eq!(answered, steps);
        } else if answered != steps {
            println!("  (real-time batch: {answered} of {steps} samples answered)");
        }
        (ns, rep.loop_latency.percentiles_us().p50 * 1000.0)
    })
}

fn iox_settings(tag: &str) -> IoxSettings {
    IoxSettings {
        instance: format!("bench-{tag}-{}", std::process::id()),
        buffer_size: 16,
    }
}

/// Bare iceoryx2 ping-pong of the same payloads: the floor for the loop.
fn iox_ping_pong(n: u64, tag: &str) -> f64 {
    let s = iox_settings(tag);
    let mut p = IoxPlantEnd::plant(&s).unwrap();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        let mut c = IoxCtrlEnd::ctrl(&s).unwrap();
        ready_tx.send(()).unwrap();
        let mut cmd = CurrentCommand::default();
        for _ in 0..n {
            loop {
                if let Some(s) = c.try_recv().unwrap() {
                    cmd.answers_tick = s.tick;
                    break;
                }
                std::hint::spin_loop();
            }
            c.send(&cmd).unwrap();
        }
    });
    ready_rx.recv().unwrap();
    let t = Instant::now();
    for k in 0..n {
        p.send(&SensorSample {
            tick: k as u32,
            ..Default::default()
        })
        .unwrap();
        loop {
            if p.try_recv().unwrap().is_some() {
                break;
            }
            std::hint::spin_loop();
        }
    }
    let ns = t.elapsed().as_nanos() as f64 / n as f64;
    h.join().unwrap();
    ns
}

fn main() {
    // `cargo bench` passes --bench; a filter argument is accepted and ignored.
    println!("amb-hil benchmarks: {REPS} batches per case, figures are medians");
    let rig = seed_rig();
    let mut plant = RigidPlant::new(&rig).unwrap();
    let mut ctrl = controller();
    // A representative operating point: levitated, currents flowing.
    let mut lp = OnePeriodDelay::new(CurrentCommand::default());
    lp.run(&mut plant, &mut ctrl, 2000, |_, _, _| {});
    let plant_ns = report(
        &format!("plant step ({} RK4 sub-steps, closed loop)", rig.substeps),
        plant_step_ns(&mut lp, &mut plant, &mut ctrl, 20_000, |p| {
            p.touchdown().total_contacts()
        }),
    );
    // The seed rig as a finite-element rotor (configs/rigs/zhang2023.toml),
    // levitated by its controller, base still and then in case-2 motion.
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let frig = amb_config::load_rig(&cfg.join("rigs/zhang2023.toml")).unwrap();
    let fctrl_p =
        amb_config::load_controller(&cfg.join("controllers/zhang2023.toml"), &frig).unwrap();
    let motion =
        amb_config::load_motion(&cfg.join("motion/zhang2023-case2-15deg-5s.toml")).unwrap();
    let mut fe = amb_plant::FlexPlant::new(&frig).unwrap();
    let mut fctrl = Controller::new(&fctrl_p).unwrap();
    let mut lp = OnePeriodDelay::new(CurrentCommand::default());
    lp.run(&mut fe, &mut fctrl, 20_000, |_, _, _| {});
    let fe_contacts = |p: &amb_plant::FlexPlant| p.touchdown().total_contacts();
    let fe_ns = report(
        &format!(
            "FE plant step, base still ({} modes/plane, {} sub-steps)",
            fe.modal_dofs(),
            frig.substeps
        ),
        plant_step_ns(&mut lp, &mut fe, &mut fctrl, 20_000, fe_contacts),
    );
    fe.set_motion(Some(motion.clone()));
    let fe_moving_ns = report(
        "FE plant step, case-2 base motion",
        plant_step_ns(&mut lp, &mut fe, &mut fctrl, 20_000, fe_contacts),
    );
    let clock_ns = report(
        "two clock reads (in each plant step above)",
        measure(200_000, |n| {
            for _ in 0..n {
                let t = Instant::now();
                black_box(t.elapsed());
            }
        }),
    );
    // What `amb sim` does per tick (plant, controller, observation, digest,
    // levitation check; no CSV), for the real-time factor: on one thread,
    // and with the recording on a second one, as `amb sim` runs it.
    let sim_tick_ns = |pipelined: bool| {
        batches(REPS, |_| {
            let mut p = amb_plant::FlexPlant::new(&frig).unwrap();
            p.set_motion(Some(motion.clone()));
            let mut c = Controller::new(&fctrl_p).unwrap();
            let mut sink = TraceSink::new(check(), None).unwrap();
            let t = Instant::now();
            if pipelined {
                amb_hil::sim::run_direct_pipelined(
                    &mut p,
                    &mut c,
                    20_000,
                    &mut sink,
                    |_| {},
                    |_, _| {},
                )
            } else {
                amb_hil::sim::run_direct(&mut p, &mut c, 20_000, &mut sink)
            }
            .unwrap();
            t.elapsed().as_nanos() as f64 / 20_000.0
        })
    };
    let sim_ns = report(
        "amb sim tick, FE rig in case-2 motion (no CSV)",
        sim_tick_ns(false),
    );
    let sim_piped_ns = report("amb sim tick, recording on a 2nd thread", sim_tick_ns(true));
    let sample = SensorSample {
        tick: 1,
        flags: 0,
        adc_counts: plant.read_sensors(),
    };
    let ctrl_ns = report(
        "controller step (5 PID axes)",
        measure(200_000, |n| {
            for _ in 0..n {
                black_box(ctrl.step(black_box(&sample)));
            }
        }),
    );
    // The same controller in single precision, the firmware path.
    let mut ctrl32 =
        amb_control::Controller::<f32>::build(&seed_controller(rig.period_s(), rig.scaling))
            .unwrap();
    let ctrl32_ns = report(
        "controller step, f32 core (5 PID axes)",
        measure(200_000, |n| {
            for _ in 0..n {
                black_box(ctrl32.step(black_box(&sample)));
            }
        }),
    );
    // The FE rig's controller: 4 notches per radial axis.
    let mut fc64 = Controller::new(&fctrl_p).unwrap();
    let fc64_ns = report(
        "controller step, 4 notches/axis (f64)",
        measure(200_000, |n| {
            for _ in 0..n {
                black_box(fc64.step(black_box(&sample)));
            }
        }),
    );
    let mut fc32 = amb_control::Controller::<f32>::build(&fctrl_p).unwrap();
    let fc32_ns = report(
        "controller step, 4 notches/axis (f32)",
        measure(200_000, |n| {
            for _ in 0..n {
                black_box(fc32.step(black_box(&sample)));
            }
        }),
    );
    println!(
        "ratio f32/f64 controller step: {:.2} (PID), {:.2} (4 notches); 4 notches/PID only (f64): {:.2}",
        ctrl32_ns / ctrl_ns,
        fc32_ns / fc64_ns,
        fc64_ns / ctrl_ns
    );
    let steps = 20_000;
    let lock_inproc = batches(REPS, |_| {
        let (p, c) = amb_link::inproc::pair(64);
        lockstep_over(steps, move || p, move || c)
    });
    let inproc_ns = report("lockstep step over inproc (2 threads)", lock_inproc);
    let lock_iox = batches(REPS, |r| {
        let s = iox_settings(&format!("loop{r}"));
        lockstep_over(
            steps,
            || IoxPlantEnd::plant(&s).unwrap(),
            || IoxCtrlEnd::ctrl(&s).unwrap(),
        )
    });
    let iox_ns = report("lockstep step over iceoryx2 (2 threads)", lock_iox);
    let pp = batches(REPS, |r| iox_ping_pong(steps, &format!("pp{r}")));
    let pp_ns = report("bare iceoryx2 ping-pong round trip", pp);
    // The round trip inside the loop, timed by the real-time plant loop
    // itself (sample k published -> its answer received), 1 s per batch.
    let in_loop = batches(5, |r| {
        let s = iox_settings(&format!("rt{r}"));
        loop_over(
            Mode::Realtime,
            10_000,
            || IoxPlantEnd::plant(&s).unwrap(),
            || IoxCtrlEnd::ctrl(&s).unwrap(),
        )
        .1
    });
    let in_loop_rt = report("iceoryx2 sensor-to-command in the RT loop (p50)", in_loop);
    println!();
    println!("lockstep steps/s over inproc:    {:>10.0}", 1e9 / inproc_ns);
    println!("lockstep steps/s over iceoryx2:  {:>10.0}", 1e9 / iox_ns);
    println!(
        "real-time factor at 10 kHz over iceoryx2: {:.2}",
        1e9 / iox_ns / 10_000.0
    );
    println!(
        "ratio in-loop sensor-to-command / bare ping-pong round trip: {:.2}",
        in_loop_rt / pp_ns
    );
    println!(
        "ratio lockstep step over inproc / plant step: {:.2}",
        inproc_ns / plant_ns
    );
    println!(
        "ratio FE plant step / rigid plant step: still {:.2}, moving {:.2} (each step's {:.0} ns of clock reads included)",
        fe_ns / plant_ns,
        fe_moving_ns / plant_ns,
        clock_ns
    );
    println!(
        "amb sim real-time factor, FE rig in case-2 motion at 10 kHz: {:.0} (one thread), {:.0} (recording on a 2nd thread; ratio {:.2})",
        1e5 / sim_ns,
        1e5 / sim_piped_ns,
        sim_piped_ns / sim_ns
    );
    println!(
        "ratio lockstep step over iceoryx2 / bare ping-pong: {:.2}",
        iox_ns / pp_ns
    );
}
