//! The step path must be cheap: no heap allocation per step through the host.
//! A counting global allocator counts allocations made by this thread while
//! it steps a plugin env (the plugin shares the process allocator only if it
//! is Rust-in-process; the toy cdylib has its own, so this measures the host).

use maple_env_host::Registry;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards every call to the system allocator unchanged; the counter
// and the const thread-local never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as our caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as our caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_through_the_host_does_not_allocate() {
    let exe = std::env::current_exe().unwrap();
    let lib = exe
        .ancestors()
        .skip(1)
        .take(2)
        .flat_map(|d| {
            [
                d.join("libmaple_env_toy.so"),
                d.join("deps/libmaple_env_toy.so"),
            ]
        })
        .find(|p| p.is_file())
        .expect("libmaple_env_toy.so next to the test (a dev-dependency)");
    let mut reg = Registry::new();
    reg.add_path(&lib).unwrap();
    let factory = reg.factory("PointGoal-v0").unwrap();
    let mut env = factory.make(&[1.0]).unwrap();
    let (mut obs, mut terms) = ([0.0; 2], [0.0; 2]);
    env.reset(1, &mut obs).unwrap();
    // The counter works: a deliberate allocation is seen.
    COUNTING.with(|c| c.set(true));
    drop(std::hint::black_box(vec![0u8; 16]));
    assert!(
        ALLOCS.swap(0, Ordering::Relaxed) >= 1,
        "the counting allocator counts"
    );
    for t in 0..25 {
        let a = [f64::from(t % 3) - 1.0, 5.0]; // the second value is clipped
        env.step(&a, &mut obs, &mut terms).unwrap();
        env.step(&a, &mut obs, &mut []).unwrap();
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(
        ALLOCS.load(Ordering::Relaxed),
        0,
        "the host allocated while stepping"
    );
}
