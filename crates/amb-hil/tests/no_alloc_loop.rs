//! The plant loop and the controller loop allocate nothing per tick with
//! the live side channel on: the loop's counters for the tap, the
//! recorder forwarding every row to the live thread (which publishes
//! telemetry and events on iceoryx2), the controller's tuning queue and
//! snapshots. Counted with a counting global allocator on each loop's own
//! thread: a run of 8000 ticks allocates exactly as much as a run of 2000
//! (what is allocated once, at the start, is the same; anything per tick
//! would grow by 6000).
use std::sync::Arc;

use amb_hil::live::{PlantLive, PlantLiveConfig, PlantLiveCounters};
use amb_hil::plant_loop::{self, PlantLoopConfig};
use amb_hil::trace::{LevitationCheck, Recorder, TraceSink};
use amb_hil::tuning::CtrlLiveShared;
use amb_hil::{ctrl_loop, Mode};
use amb_testkit::{assert_counter_counts, count_allocations, CountingAlloc};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

fn rig() -> amb_plant::RigParams {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    amb_config::load_rig(&root.join("configs/rigs/zhang2023-rigid.toml")).unwrap()
}

/// (plant loop allocations, controller loop allocations, rows the live
/// thread took, telemetry messages it published) for a run of `steps`.
fn run(steps: u64, mode: Mode, instance: &str) -> (u64, u64, u64, u64) {
    let rig = rig();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let params =
        amb_config::load_controller(&root.join("configs/controllers/zhang2023-rigid.toml"), &rig)
            .unwrap();
    let mut ctrl = amb_control::Controller::new(&params).unwrap();
    let mut plant = amb_plant::Plant::new(&rig).unwrap();
    let counters = Arc::new(PlantLiveCounters::default());
    let check = LevitationCheck {
        settle_s: 0.2,
        band_m: [60e-6; 5],
    };
    let live = PlantLive::start(
        PlantLiveConfig {
            instance: instance.into(),
            decimation: 10,
            record: None,
            drop_log: None,
            rate_hz: rig.exchange_rate_hz,
            clearance_m: [1.25e-4, 2e-4],
            check,
            realtime: mode == Mode::Realtime,
            capacity: 1 << 14,
            header: String::new(),
        },
        counters.clone(),
    )
    .unwrap();
    let sink = TraceSink::new(check, None).unwrap();
    let (tx, rec) = Recorder::start_forwarding(sink, 1 << 14, Some(live.queue()));
    let pcfg = PlantLoopConfig {
        mode,
        steps,
        live: Some(counters),
        answer_poll_ns: 20_000,
        min_answer_wait_ns: 10_000,
        ..Default::default()
    }
    .with_rig_limits(&rig);
    // With XCP on: the loop also leaves a record of every sample.
    let shared = CtrlLiveShared::with_xcp(10, true);
    let ccfg = ctrl_loop::CtrlLoopConfig {
        live: Some(shared.clone()),
        expected_period: (mode == Mode::Realtime)
            .then(|| std::time::Duration::from_secs_f64(rig.period_s())),
        ..Default::default()
    };
    let (mut pe, mut ce) = amb_link::inproc::pair(64);
    let (pa, ca) = std::thread::scope(|s| {
        let c = s.spawn(|| {
            let (r, n) = count_allocations(|| ctrl_loop::run(&mut ctrl, &mut ce, &ccfg));
            r.unwrap();
            n
        });
        plant_loop::handshake(&mut pe, pcfg.handshake_timeout).unwrap();
        let (r, n) = count_allocations(|| plant_loop::run(&mut plant, &mut pe, &pcfg, &tx));
        r.unwrap();
        (n, c.join().unwrap())
    });
    rec.finish().unwrap();
    let rep = live.finish(None).unwrap();
    assert!(rep.tap_error.is_none(), "{:?}", rep.tap_error);
    (pa, ca, rep.rows, rep.telemetry_published)
}

#[test]
fn the_loops_allocate_nothing_per_tick_with_the_tap_on() {
    assert_counter_counts();
    let inst = format!("noalloc-{}", std::process::id());
    for mode in [Mode::Lockstep, Mode::Realtime] {
        let short = run(2000, mode, &inst);
        let long = run(8000, mode, &inst);
        assert_eq!(short.2, 2000, "the live thread took every row");
        assert_eq!(long.2, 8000, "the live thread took every row");
        assert!(long.3 >= 800, "telemetry was published: {long:?}");
        assert_eq!(
            (short.0, short.1),
            (long.0, long.1),
            "{mode:?}: allocations of the plant and the controller loop must not grow with the ticks (2000 vs 8000 ticks)"
        );
    }
}
