//! The counting global allocator.
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// A global allocator over [`System`] that counts `alloc`, `alloc_zeroed`
/// and `realloc` calls made by a thread inside [`count_allocations`]
/// (per thread: the test harness and other tests allocate on theirs).
/// Install it in a test file with
/// `#[global_allocator] static A: amb_testkit::CountingAlloc = amb_testkit::CountingAlloc;`.
pub struct CountingAlloc;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: a thread being torn down has no locals left to count in.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = ALLOCS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: every call is delegated to the system allocator unchanged; the
// count touches only const-initialised thread locals (no allocation).
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

/// Runs `f` and returns its result with the allocations this thread made
/// meanwhile (0 unless [`CountingAlloc`] is the global allocator). Not
/// reentrant: a nested call ends the count of the outer one.
pub fn count_allocations<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = ALLOCS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    let out = f();
    COUNTING.with(|c| c.set(false));
    (out, ALLOCS.with(Cell::get) - before)
}

/// Panics unless the counter sees a `Vec` allocated inside
/// [`count_allocations`]: a test that asserts zero allocations calls this,
/// so it fails when [`CountingAlloc`] is not installed or does not count.
pub fn assert_counter_counts() {
    let (v, n) = count_allocations(|| std::hint::black_box(Vec::<u8>::with_capacity(16)));
    drop(v);
    assert!(
        n > 0,
        "the counting allocator saw no allocation: is it installed?"
    );
}
