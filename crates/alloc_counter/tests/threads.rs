//! The count is the calling thread's: its own allocations, not another thread's.

#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

#[test]
fn counts_this_threads_allocations_and_not_another_threads() {
    let (v, n) = alloc_counter::count(|| std::hint::black_box(vec![1u8; 64]));
    assert_eq!(v.len(), 64);
    assert_eq!(n, 1, "one Vec is one allocation");
    let other = std::thread::spawn(|| {
        for _ in 0..1000 {
            std::hint::black_box(vec![0u8; 32]);
        }
    });
    let ((), n) = alloc_counter::count(|| {
        while !other.is_finished() {
            std::hint::spin_loop();
        }
    });
    other.join().unwrap();
    assert_eq!(n, 0, "the other thread's 1000 allocations are not ours");
}
