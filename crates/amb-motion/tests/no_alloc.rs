//! `Motion::state` must not allocate (the plant calls it every 100 us):
//! counted with a global allocator, for every motion file.
// Counted per thread: the test harness's own threads allocate too (a
// process-wide count saw 4 of theirs on a loaded machine).
#[global_allocator]
static A: amb_testkit::CountingAlloc = amb_testkit::CountingAlloc;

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
    let ((), allocated) = amb_testkit::count_allocations(|| {
        for m in &motions {
            for k in 0..10_000 {
                let s = m.state(k as f64 * 1e-3);
                sink += s.accel_b_m_s2[0];
            }
        }
    });
    assert!(sink.is_finite());
    assert_eq!(allocated, 0, "Motion::state allocated");
    amb_testkit::assert_counter_counts();
}
