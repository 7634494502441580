//! Training throughput at the paper's sizes (actor 7-256-256-1, critic 8-256-256-1, batch 64,
//! one update per environment step, one thread), reported per wall-clock second and per
//! on-CPU second of this thread (Linux `/proc/thread-self/schedstat`), so that a figure taken
//! on a shared machine can be read apart from the time the thread spent waiting for a core.
//!
//! `cargo run --release -p rlshap-ddpg --example throughput [-- STEPS]`

use rlshap_ddpg::{Config, Trainer};
use std::time::Instant;

/// Nanoseconds this thread has run on a CPU, if the kernel reports it.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn main() {
    let steps: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    let mut cfg = Config::default();
    cfg.train.warmup_steps = 1000;
    let mut t = Trainer::new(cfg, 0);
    // Warm-up, then a few thousand updates so the networks are past their initial state.
    for _ in 0..5000 {
        if let Err(e) = t.step_once() {
            eprintln!("{e}");
            return;
        }
    }
    let c0 = cpu_ns();
    let w0 = Instant::now();
    for _ in 0..steps {
        if let Err(e) = t.step_once() {
            eprintln!("{e}");
            return;
        }
    }
    let wall = w0.elapsed().as_secs_f64();
    println!(
        "{steps} env steps with one update each (batch 64): {:.0} steps/s wall",
        steps as f64 / wall
    );
    if let (Some(a), Some(b)) = (c0, cpu_ns()) {
        let cpu = (b - a) as f64 * 1e-9;
        println!(
            "  on-CPU time {cpu:.2} s of {wall:.2} s wall: {:.0} steps per CPU-second",
            steps as f64 / cpu
        );
    }
}
