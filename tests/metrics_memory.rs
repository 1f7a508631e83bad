//! The metrics recorder must not keep every histogram sample when nobody scrapes
//! `/metrics` (issue 11: RSS grew by ~21 bytes a request). A counting allocator measures the
//! heap this process holds, so this is its own test binary with one test.

use std::alloc::System;
use std::time::{Duration, Instant};

use stats_alloc::{INSTRUMENTED_SYSTEM, StatsAlloc};

#[global_allocator]
static ALLOCATOR: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Heap bytes this process holds now, in MiB.
fn live_mib() -> f64 {
    let stats = ALLOCATOR.stats();
    let live = stats.bytes_allocated as f64 - stats.bytes_deallocated as f64
        + stats.bytes_reallocated as f64;
    live / (1024.0 * 1024.0)
}

#[test]
fn unscraped_request_histograms_give_their_memory_back() {
    // The service's recorder, and a histogram labelled as the request middleware labels one.
    let _handle = cpmem::startup::metrics_handle();
    let labels = [
        ("method", "POST".to_owned()),
        ("path", "/v1/match".to_owned()),
        ("status", "200".to_owned()),
    ];
    let histogram = metrics::histogram!("cpmem_http_request_duration_seconds", &labels);
    let record = |n: u32| {
        for i in 0..n {
            histogram.record(f64::from(i % 1000) * 1e-6);
        }
    };
    record(10_000);
    let before = live_mib();

    // Two million requests' worth of samples, never rendered: about 16 MiB if kept.
    record(2_000_000);
    let grown = live_mib() - before;

    // The upkeep runs every few seconds; give it two rounds. Requests go on meanwhile, at a
    // trickle: the drained sample blocks are freed by the epoch-based reclamation that
    // later recordings drive, as a serving process's requests do.
    let deadline = Instant::now() + cpmem::startup::METRICS_UPKEEP * 2 + Duration::from_secs(2);
    while live_mib() - before > 2.0 && Instant::now() < deadline {
        record(200);
        std::thread::sleep(Duration::from_millis(50));
    }
    let kept = live_mib() - before;
    assert!(
        kept < 2.0,
        "the recorder still holds {kept:.1} MiB of samples (grew by {grown:.1} MiB) although \
         its upkeep should have folded them into a summary"
    );
}
