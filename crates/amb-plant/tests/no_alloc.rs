//! `step` of the plant and of the controller never allocate: counted with a
//! wrapping global allocator over a closed-loop run.
use amb_control::{seed_controller, Controller};
use amb_plant::{seed_rig, PlantModel, RigidPlant};
use amb_signals::{command_flags, CurrentCommand, SensorSample, COILS};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
thread_local! {
    // Per thread: the harness and other tests allocate on other threads.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn allocs() -> u64 {
    ALLOCS.with(|a| a.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCS.with(|a| a.set(a.get() + 1));
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn plant_and_controller_steps_do_not_allocate() {
    let rig = seed_rig();
    let mut plant = RigidPlant::new(&rig).unwrap();
    let mut ctrl = Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap();
    let mut pending = CurrentCommand {
        answers_tick: u32::MAX,
        flags: command_flags::ENABLE,
        coil_counts: [1300; COILS],
    };
    COUNTING.with(|c| c.set(true));
    for k in 0..2000 {
        let s = SensorSample {
            tick: k,
            flags: 0,
            adc_counts: plant.read_sensors(),
        };
        let answer = ctrl.step(&s);
        plant.step(&pending);
        let _ = std::hint::black_box(plant.observe());
        pending = answer;
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(allocs(), 0);
}

#[test]
fn the_counter_sees_an_allocation() {
    let before = allocs();
    COUNTING.with(|c| c.set(true));
    let v: Vec<u8> = std::hint::black_box(Vec::with_capacity(16));
    COUNTING.with(|c| c.set(false));
    drop(v);
    assert!(allocs() > before);
}
