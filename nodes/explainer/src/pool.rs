//! The explanation workers: one per core, each taking the next queued step, so that a backlog
//! (lockstep runs, replays) is explained on every core at once, one state per core. A worker
//! that finds nothing else queued and every other worker idle (the realtime case) explains its
//! step with the coalitions spread over all cores instead, which gives the lowest latency for a
//! single step. Explanations are published in queue order whatever worker finishes first, and
//! both paths give bit-identical values, so a lockstep run stays deterministic.

use crate::core::{explain, Job};
use crate::fidelity::FidelityChecks;
use rlshap_msgs::Explanation;
use rlshap_nn::model::ActorModel;
use rlshap_node::shutdown::Shutdown;
use rlshap_shap::Explainer;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the workers share.
pub struct PoolConfig<P> {
    /// Worker threads (≥ 1).
    pub workers: usize,
    /// Explains one state on the calling thread.
    pub serial: Box<dyn Explainer + Send>,
    /// Explains one state on all cores (the rayon pool), for a lone step; `None`: never.
    pub parallel: Option<Box<dyn Explainer + Send>>,
    pub model: ActorModel,
    pub method: &'static str,
    pub model_id: String,
    pub background_size: usize,
    /// Publishes one explanation; called in queue order, one call at a time.
    pub publish: P,
    /// Counters of published and failed explanations.
    pub published: Arc<AtomicU64>,
    pub failed: Arc<AtomicU64>,
    /// After shutdown is requested, queued steps are still explained for this long.
    pub drain: Duration,
    pub shutdown: Shutdown,
    /// Fidelity checks applied to every explanation before it is published.
    pub checks: Option<Arc<FidelityChecks>>,
}

/// The queue end and its sequence numbers (the order of taking is the queue order).
struct Queue {
    rx: Receiver<Job>,
    /// A job already taken off the channel to see whether the queue was empty.
    pending: Option<Job>,
    next_seq: u64,
    closed: bool,
}

/// Finished explanations waiting for their predecessors.
struct Reorder<P> {
    next: u64,
    ready: BTreeMap<u64, Option<Explanation>>,
    publish: P,
}

/// Starts the workers; they stop when the sending side of `rx` is dropped and the queue is
/// empty, or when the drain time after a shutdown request has passed. Join the handles.
pub fn spawn<P>(cfg: PoolConfig<P>, rx: Receiver<Job>) -> std::io::Result<Vec<JoinHandle<()>>>
where
    P: FnMut(Explanation) -> Result<(), String> + Send + 'static,
{
    let workers = cfg.workers.max(1);
    let queue = Arc::new(Mutex::new(Queue {
        rx,
        pending: None,
        next_seq: 0,
        closed: false,
    }));
    let reorder = Arc::new(Mutex::new(Reorder {
        next: 0,
        ready: BTreeMap::new(),
        publish: cfg.publish,
    }));
    let shared = Arc::new(Shared {
        serial: cfg.serial,
        parallel: cfg.parallel,
        model: cfg.model,
        method: cfg.method,
        model_id: cfg.model_id,
        background_size: cfg.background_size,
        published: cfg.published,
        failed: cfg.failed,
        busy: AtomicUsize::new(0),
        alive: AtomicUsize::new(workers),
        drain: cfg.drain,
        shutdown: cfg.shutdown,
        checks: cfg.checks,
        stop_at: Mutex::new(None),
    });
    (0..workers)
        .map(|i| {
            let (queue, reorder, shared) = (queue.clone(), reorder.clone(), shared.clone());
            std::thread::Builder::new()
                .name(format!("explain-{i}"))
                .spawn(move || {
                    worker(&queue, &reorder, &shared, workers);
                    if shared.alive.fetch_sub(1, Ordering::SeqCst) == 1 {
                        // The last worker: let reliable samples reach their readers before
                        // the publisher goes away.
                        std::thread::sleep(Duration::from_millis(300));
                        drop(reorder);
                    }
                })
        })
        .collect()
}

struct Shared {
    serial: Box<dyn Explainer + Send>,
    parallel: Option<Box<dyn Explainer + Send>>,
    model: ActorModel,
    method: &'static str,
    model_id: String,
    background_size: usize,
    published: Arc<AtomicU64>,
    failed: Arc<AtomicU64>,
    /// Workers explaining right now.
    busy: AtomicUsize,
    /// Workers not finished yet.
    alive: AtomicUsize,
    drain: Duration,
    shutdown: Shutdown,
    checks: Option<Arc<FidelityChecks>>,
    stop_at: Mutex<Option<Instant>>,
}

impl Shared {
    /// `true` once the drain time after a shutdown request is over.
    fn past_drain(&self) -> bool {
        if !self.shutdown.requested() {
            return false;
        }
        let mut stop = self.stop_at.lock().unwrap_or_else(|p| p.into_inner());
        Instant::now() > *stop.get_or_insert_with(|| Instant::now() + self.drain)
    }
}

/// The next job, its sequence number and whether another job was waiting behind it; `None`
/// when the queue is closed and empty or the drain time is over.
fn take(queue: &Mutex<Queue>, shared: &Shared) -> Option<(u64, Job, bool)> {
    let mut q = queue.lock().unwrap_or_else(|p| p.into_inner());
    let job = loop {
        if shared.past_drain() {
            return None;
        }
        if let Some(job) = q.pending.take() {
            break job;
        }
        if q.closed {
            return None;
        }
        match q.rx.recv_timeout(Duration::from_millis(100)) {
            Ok(job) => break job,
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => q.closed = true,
        }
    };
    if q.pending.is_none() && !q.closed {
        q.pending = q.rx.try_recv().ok();
    }
    let seq = q.next_seq;
    q.next_seq += 1;
    Some((seq, job, q.pending.is_some()))
}

fn worker<P>(queue: &Mutex<Queue>, reorder: &Mutex<Reorder<P>>, shared: &Shared, workers: usize)
where
    P: FnMut(Explanation) -> Result<(), String>,
{
    while let Some((seq, job, more)) = take(queue, shared) {
        let others_busy = shared.busy.fetch_add(1, Ordering::SeqCst) > 0;
        let explainer = match &shared.parallel {
            // A lone step with every other worker idle: all cores on this one.
            Some(p) if !more && (!others_busy || workers == 1) => p.as_ref(),
            _ => shared.serial.as_ref(),
        };
        let result = explain(
            explainer,
            &shared.model,
            shared.method,
            &shared.model_id,
            shared.background_size,
            &job,
        );
        shared.busy.fetch_sub(1, Ordering::SeqCst);
        let msg = match result {
            Ok(mut m) => {
                if let Some(c) = &shared.checks {
                    c.apply(&mut m);
                }
                Some(m)
            }
            Err(e) => {
                shared.failed.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("{e}");
                None
            }
        };
        let mut r = reorder.lock().unwrap_or_else(|p| p.into_inner());
        r.ready.insert(seq, msg);
        loop {
            let next = r.next;
            let Some(m) = r.ready.remove(&next) else {
                break;
            };
            r.next += 1;
            if let Some(m) = m {
                match (r.publish)(m) {
                    Ok(()) => {
                        shared.published.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => tracing::warn!("explanation publish failed: {e}"),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlshap_msgs::{AccelerationCommand, VehicleState};
    use rlshap_node::explain::{background, build, Method, Precision};
    use std::sync::mpsc::sync_channel;

    /// A backlog of steps explained by two workers is published in queue order, with the
    /// values one worker gives, and every step exactly once.
    #[test]
    fn two_workers_publish_in_queue_order_with_serial_values() {
        let model = rlshap_node::model::load(None).unwrap();
        let bg = background(&model, None).unwrap();
        let make = |parallel| build(Method::Exact, &model, &bg, Precision::F32, 0, parallel);
        let m = model.n_inputs();
        let jobs: Vec<Job> = (0..24u32)
            .map(|step| {
                let b = bg.row(step as usize % bg.len());
                // Normalized background rows, slightly moved, back in raw units.
                let raw: Vec<f64> = (0..m)
                    .map(|i| {
                        let (lo, hi) = (model.input_min[i], model.input_max[i]);
                        lo + (b[i] * 0.9 + 0.05 * (step % 3) as f64) * (hi - lo)
                    })
                    .collect();
                Job {
                    state: VehicleState {
                        step,
                        ..Default::default()
                    },
                    command: AccelerationCommand {
                        step,
                        ..Default::default()
                    },
                    raw,
                    status: 0,
                    status_detail: String::new(),
                    ready_at: Instant::now(),
                }
            })
            .collect();
        let (tx, rx) = sync_channel(64);
        for j in &jobs {
            tx.send(j.clone()).unwrap();
        }
        drop(tx);
        let got = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&got);
        let handles = spawn(
            PoolConfig {
                workers: 2,
                serial: make(false).unwrap(),
                parallel: Some(make(true).unwrap()),
                model: model.clone(),
                method: "exact",
                model_id: "id".into(),
                background_size: bg.len(),
                publish: move |e: Explanation| {
                    sink.lock().unwrap().push(e);
                    Ok(())
                },
                published: Arc::new(AtomicU64::new(0)),
                failed: Arc::new(AtomicU64::new(0)),
                drain: Duration::from_secs(60),
                shutdown: Shutdown::manual(),
                checks: None,
            },
            rx,
        )
        .unwrap();
        for h in handles {
            h.join().unwrap();
        }
        let got = got.lock().unwrap();
        let steps: Vec<u32> = got.iter().map(|e| e.step).collect();
        assert_eq!(steps, (0..24).collect::<Vec<_>>());
        let one = make(false).unwrap();
        for (e, j) in got.iter().zip(&jobs) {
            let want = explain(one.as_ref(), &model, "exact", "id", bg.len(), j).unwrap();
            assert_eq!(e.shap_values, want.shap_values, "step {}", j.state.step);
            assert_eq!(e.base_value, want.base_value);
        }
    }
}
