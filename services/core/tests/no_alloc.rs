//! The filter allocates nothing per update in steady state: all its memory is taken when an
//! episode starts. Counted with a global allocator that counts.
#![allow(unsafe_code)] // a counting allocator must implement GlobalAlloc
#![allow(clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::sim::simulate;
use aware_core::{SessionConfig, default_population};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn updates_and_predictions_do_not_allocate_once_warm() {
    // The default, a design of 128 profiles (its buffers sized by the design), the paper's.
    let mut dense = FilterConfig::default();
    dense.adaptive.profiles = 128;
    for config in [
        FilterConfig::default(),
        dense,
        FilterConfig::default().paper(),
    ] {
        no_allocation(config);
    }
}

fn no_allocation(filter_config: FilterConfig) {
    let config = SessionConfig {
        habituation_episodes: 0,
        episodes: 6,
        ..Default::default()
    };
    let episodes = simulate(&default_population(), &config, 9).expect("simulation runs");
    let mut filter = BeliefFilter::new(filter_config.clone());
    // Warm up: the buffers grow to what these episodes need.
    for ep in &episodes {
        filter.start_episode_of(ep.participant, &ep.task);
        for e in &ep.events {
            filter.update(e.t_ns, &e.event);
            std::hint::black_box(filter.predict());
        }
    }
    let mut updates = 0;
    let mut allocations = 0;
    for ep in &episodes {
        filter.start_episode_of(ep.participant, &ep.task);
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for e in &ep.events {
            filter.update(e.t_ns, &e.event);
            std::hint::black_box(filter.predict());
            updates += 1;
        }
        allocations += ALLOCATIONS.load(Ordering::Relaxed) - before;
    }
    assert!(updates > 500);
    assert_eq!(
        allocations, 0,
        "{:?} filter: {allocations} allocations in {updates} updates",
        filter_config.model
    );
}
