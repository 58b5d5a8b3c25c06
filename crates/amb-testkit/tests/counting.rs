//! The counting allocator counts this thread's allocations inside
//! `count_allocations` (alloc and realloc), and nothing outside it.
use amb_testkit::{assert_counter_counts, count_allocations, CountingAlloc};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn counts_inside_the_region_only() {
    assert_counter_counts();
    let (x, n) = count_allocations(|| std::hint::black_box(2.0f64).sqrt());
    assert_eq!(n, 0, "arithmetic allocates nothing");
    assert!(x > 1.4);
    let (v, n) = count_allocations(|| {
        let mut v: Vec<u8> = Vec::with_capacity(1);
        v.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]); // grows: a realloc
        std::hint::black_box(v)
    });
    assert!(n >= 2, "{n}: the allocation and the growth");
    let outside = std::hint::black_box(vec![0u8; 64]);
    let ((), n) = count_allocations(|| ());
    assert_eq!(n, 0, "allocations outside the region are not counted");
    drop((v, outside));
}

#[test]
fn other_threads_are_not_counted() {
    let ((), n) = count_allocations(|| {
        std::thread::scope(|s| {
            s.spawn(|| {
                for _ in 0..100 {
                    std::hint::black_box(vec![1u8; 16]);
                }
            });
        })
    });
    // Spawning allocates a little on this thread (the thread's handle);
    // the 100 vectors of the other thread are not counted.
    assert!(n < 50, "{n}");
}
