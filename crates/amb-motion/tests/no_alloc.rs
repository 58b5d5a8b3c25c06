//! `Motion::state` must not allocate (the plant calls it every 100 us):
//! counted with a global allocator, for every motion file.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
thread_local! {
    // Per thread: the test harness's own threads allocate too (a
    // process-wide count saw 4 of theirs on a loaded machine).
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn allocs() -> usize {
    ALLOCS.with(|a| a.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn state_does_not_allocate_for_any_motion_file() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/motion");
    let mut motions = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            motions.push(amb_config::load_motion(&p).unwrap());
        }
    }
    let mut sink = 0.0;
    let before = allocs();
    for m in &motions {
        for k in 0..10_000 {
            let s = m.state(k as f64 * 1e-3);
            sink += s.accel_b_m_s2[0];
        }
    }
    let after = allocs();
    assert!(sink.is_finite());
    assert_eq!(after - before, 0, "Motion::state allocated");
}
