//! Quick per-state timings that are robust to a busy machine: the minimum over repetitions.
//! `cargo run --release -p rlshap-shap --example timing`

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_msgs::{cdr, Explanation as ExplanationMsg, RosMsg};
use rlshap_nn::model::ActorModel;
use rlshap_nn::{Activation, Layer, Mlp};
use rlshap_shap::{
    BackgroundSet, DeepExplainer, DeepScratch, ExactExplainer, Explainer, KernelExplainer,
};
use std::path::Path;
use std::time::Instant;

const M: usize = 7;
const K: usize = 100;

fn actor(seed: u64) -> Mlp<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let widths = [M, 256, 256, 1];
    let layers = (0..3)
        .map(|l| {
            let (i, o) = (widths[l], widths[l + 1]);
            let s = 2.0 / (i as f64).sqrt();
            Layer {
                weight: DMatrix::from_fn(o, i, |_, _| rng.random_range(-s..s)),
                bias: DVector::from_fn(o, |_, _| rng.random_range(-0.1..0.1)),
                activation: if l == 2 {
                    Activation::Tanh
                } else {
                    Activation::Relu
                },
            }
        })
        .collect();
    Mlp { layers }
}

fn rows(seed: u64, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * M).map(|_| rng.random::<f64>()).collect()
}

/// Minimum and median seconds of `reps` runs of `f`.
fn time(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[0], t[reps / 2])
}

fn report(what: &str, reps: usize, f: impl FnMut()) {
    let (min, med) = time(reps, f);
    println!(
        "{what}: min {:.3} ms, median {:.3} ms",
        min * 1e3,
        med * 1e3
    );
}

/// The shipped actor, its stored background (normalized) and the normalized states of the
/// explanations in `bags/paper_route`.
fn driving_data() -> (Mlp<f32>, BackgroundSet, Vec<f64>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model =
        ActorModel::load(&root.join("models/ddpg_longicontrol.safetensors")).expect("model");
    let m = model.n_inputs();
    let stored = model.background.as_ref().expect("stored background");
    let mut rows = vec![0.0; stored.states.len()];
    for (r, o) in stored.states.chunks_exact(m).zip(rows.chunks_exact_mut(m)) {
        model.normalize(r, o);
    }
    let bg = BackgroundSet::new(m, rows, stored.weights.clone()).expect("bg");
    let bag = rlshap_bag::Bag::open(&root.join("bags/paper_route")).expect("bag");
    let mut states: Vec<(u32, Vec<f64>)> = bag
        .messages()
        .expect("messages")
        .iter()
        .filter(|m| m.type_name == ExplanationMsg::TYPE_NAME)
        .map(|m| {
            let e: ExplanationMsg = cdr::decode(&m.data).expect("explanation");
            (e.step, e.feature_values_normalized)
        })
        .collect();
    states.sort_by_key(|r| r.0);
    (
        model.actor,
        bg,
        states.into_iter().flat_map(|r| r.1).collect(),
    )
}

/// Seconds per state of explaining all `states` once, one thread.
fn per_state(e: &dyn Explainer, states: &[f64]) -> f64 {
    let n = states.len() / e.n_features();
    let t = Instant::now();
    std::hint::black_box(e.explain_many(states, false).expect("explain"));
    t.elapsed().as_secs_f64() / n as f64
}

/// CPU time of the calling thread in seconds (Linux `/proc/thread-self/schedstat`), robust to
/// a machine shared with other work; `None` elsewhere.
fn thread_cpu_secs() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Wall and CPU seconds per state of explaining all `states` once on this thread.
fn per_state_cpu(e: &dyn Explainer, states: &[f64]) -> (f64, f64) {
    let n = states.len() / e.n_features();
    let c = thread_cpu_secs();
    let t = Instant::now();
    std::hint::black_box(e.explain_many(states, false).expect("explain"));
    let wall = t.elapsed().as_secs_f64();
    let cpu = match (c, thread_cpu_secs()) {
        (Some(a), Some(b)) => b - a,
        _ => wall,
    };
    (wall / n as f64, cpu / n as f64)
}

/// Median of `reps` values of `f`.
fn median(reps: usize, mut f: impl FnMut() -> f64) -> f64 {
    let mut v: Vec<f64> = (0..reps).map(|_| f()).collect();
    v.sort_by(f64::total_cmp);
    v[reps / 2]
}

/// `timing [exact] [plain] [driving] [peers] [cores] [kernel] [deep] [route]` (default: all);
/// `RLSHAP_SIMD=off` switches the AVX-512 kernels off (the path of CPUs without AVX-512).
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if std::env::var("RLSHAP_SIMD").is_ok_and(|v| v == "off") {
        rlshap_nn::gemm::set_simd_kernels(false);
    }
    let want = |w: &str| args.is_empty() || args.iter().any(|a| a == w);
    let net = actor(1);
    let net32 = net.cast::<f32>();
    let bg = BackgroundSet::new(M, rows(2, K), None).expect("bg");
    let x = rows(3, 1);
    if want("exact") {
        for block in [64, 128, 256, 512] {
            let e = ExactExplainer::new(&net32, &bg)
                .expect("e")
                .with_block_rows(block);
            report(&format!("exact f32 1core block {block}"), 40, || {
                std::hint::black_box(e.explain(&x).expect("x"));
            });
        }
        for block in [128, 256, 512] {
            let e = ExactExplainer::new(&net, &bg)
                .expect("e")
                .with_block_rows(block);
            report(&format!("exact f64 1core block {block}"), 20, || {
                std::hint::black_box(e.explain(&x).expect("x"));
            });
        }
        let e = ExactExplainer::new(&net32, &bg)
            .expect("e")
            .with_parallel(true);
        report("exact f32 all cores (coalitions)", 40, || {
            std::hint::black_box(e.explain(&x).expect("x"));
        });
        let e = ExactExplainer::new(&net, &bg)
            .expect("e")
            .with_parallel(true);
        report("exact f64 all cores (coalitions)", 20, || {
            std::hint::black_box(e.explain(&x).expect("x"));
        });
    }
    if want("plain") {
        // The reduced and the plain enumeration, interleaved, on uniform states.
        let states = rows(5, 20);
        let red = ExactExplainer::new(&net32, &bg).expect("e");
        let plain = ExactExplainer::new(&net32, &bg)
            .expect("e")
            .with_reduction(false);
        let nostable = ExactExplainer::new(&net32, &bg)
            .expect("e")
            .with_stable_units(false);
        if let Ok(v) = std::env::var("TIMING_VARIANT") {
            // One variant only (for `perf stat`): reduced | nostable | plain.
            let e = match v.as_str() {
                "plain" => &plain,
                "nostable" => &nostable,
                _ => &red,
            };
            let t = median(7, || per_state(e, &states));
            println!("uniform {v}: {:.3} ms/state", t * 1e3);
            return;
        }
        let r = median(7, || per_state(&red, &states));
        let p = median(7, || per_state(&plain, &states));
        let q = median(7, || per_state(&nostable, &states));
        println!(
            "uniform, 20 states, f32 1core ({}): reduced {:.3} ms/state, without stable units \
             {:.3}, plain {:.3} ms/state; reduced/plain {:.3}",
            rlshap_nn::gemm::kernel_name(),
            r * 1e3,
            q * 1e3,
            p * 1e3,
            r / p
        );
    }
    if want("driving") {
        let (actor, bg, states) = driving_data();
        let n = states.len() / actor.n_inputs();
        let red = ExactExplainer::new(&actor, &bg).expect("e");
        let plain = ExactExplainer::new(&actor, &bg)
            .expect("e")
            .with_reduction(false);
        let nostable = ExactExplainer::new(&actor, &bg)
            .expect("e")
            .with_stable_units(false);
        let r = median(5, || per_state(&red, &states));
        let p = median(3, || per_state(&plain, &states));
        let q = median(3, || per_state(&nostable, &states));
        println!(
            "driving data (bags/paper_route, {n} states, shipped background K = {}), f32 1core \
             ({}): reduced {:.3} ms/state, without stable units {:.3}, plain {:.3} ms/state; \
             reduced/plain {:.3}",
            bg.len(),
            rlshap_nn::gemm::kernel_name(),
            r * 1e3,
            q * 1e3,
            p * 1e3,
            r / p
        );
    }
    if want("peers") {
        // The workload of bench/peers/peers.py: the shipped actor, 20 uniform states against a
        // uniform K = 100 background, and every 5th driving state against the stored one.
        let (actor, stored, driving) = driving_data();
        let m = actor.n_inputs();
        let uni_bg = BackgroundSet::new(m, rows(12, K), None).expect("bg");
        let uni_states = rows(13, 20);
        let driving: Vec<f64> = driving
            .chunks_exact(m)
            .step_by(5)
            .flatten()
            .copied()
            .collect();
        for (name, states, bg) in [
            ("uniform", &uni_states, &uni_bg),
            ("driving", &driving, &stored),
        ] {
            let e = ExactExplainer::new(&actor, bg).expect("e");
            let plain = ExactExplainer::new(&actor, bg)
                .expect("e")
                .with_reduction(false);
            let (mut wall, mut cpu, mut plain_wall, mut plain_cpu) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for _ in 0..5 {
                let (w, c) = per_state_cpu(&e, states);
                wall.push(w * 1e3);
                cpu.push(c * 1e3);
                let (w, c) = per_state_cpu(&plain, states);
                plain_wall.push(w * 1e3);
                plain_cpu.push(c * 1e3);
            }
            let med = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            println!(
                "peers {name}: {} states, K = {}, f32 1core ({}): exact {:.2} ms/state CPU \
                 ({:.2} wall); plain enumeration {:.2} CPU ({:.2} wall)",
                states.len() / m,
                bg.len(),
                rlshap_nn::gemm::kernel_name(),
                med(&mut cpu),
                med(&mut wall),
                med(&mut plain_cpu),
                med(&mut plain_wall)
            );
        }
    }
    if want("cores") {
        // What explainer_node's worker pool chooses between, on the driving data: a backlog
        // explained one state per core (states in parallel, serial explainers) or one state at
        // a time with its coalitions on all cores; and the latency of a lone state both ways.
        let (actor, bg, states) = driving_data();
        let m = actor.n_inputs();
        let serial = ExactExplainer::new(&actor, &bg).expect("e");
        let par = ExactExplainer::new(&actor, &bg)
            .expect("e")
            .with_parallel(true);
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let n = states.len() / m;
        let t = median(3, || {
            let t = Instant::now();
            std::hint::black_box(serial.explain_many(&states, true).expect("x"));
            t.elapsed().as_secs_f64()
        });
        let u = median(3, || {
            let t = Instant::now();
            std::hint::black_box(par.explain_many(&states, false).expect("x"));
            t.elapsed().as_secs_f64()
        });
        println!(
            "backlog of {n} driving states on {cores} cores: one state per core {:.2} s, \
             coalitions on all cores {:.2} s",
            t, u
        );
        let few: Vec<f64> = states
            .chunks_exact(m)
            .step_by(10)
            .flatten()
            .copied()
            .collect();
        let a = median(5, || per_state(&serial, &few));
        let b = median(5, || per_state(&par, &few));
        println!(
            "lone state latency: one core {:.2} ms, coalitions on {cores} cores {:.2} ms",
            a * 1e3,
            b * 1e3
        );
    }
    if want("kernel") {
        let e = ExactExplainer::new(&net32, &bg).expect("e");
        let k_all = KernelExplainer::new(&net32, &bg, 2062).expect("k");
        let k_64 = KernelExplainer::new(&net32, &bg, 64).expect("k");
        for _ in 0..2 {
            report("exact f32 1core", 20, || {
                std::hint::black_box(e.explain(&x).expect("x"));
            });
            report("kernel f32 1core, all 126 coalitions", 20, || {
                std::hint::black_box(k_all.explain(&x).expect("x"));
            });
            report("kernel f32 1core, 64 coalitions", 20, || {
                std::hint::black_box(k_64.explain(&x).expect("x"));
            });
        }
    }
    if want("deep") {
        let d = DeepExplainer::new(&net32, &bg).expect("d");
        let mut s = DeepScratch::default();
        report("deep f32 1core", 3000, || {
            std::hint::black_box(d.explain_with(&x, &mut s).expect("x"));
        });
        let d = DeepExplainer::new(&net, &bg).expect("d");
        let mut s = DeepScratch::default();
        report("deep f64 1core", 3000, || {
            std::hint::black_box(d.explain_with(&x, &mut s).expect("x"));
        });
    }
    if want("route") {
        let route = rows(4, 500);
        for (name, e) in [
            (
                "f32",
                Box::new(ExactExplainer::new(&net32, &bg).expect("e")) as Box<dyn Explainer>,
            ),
            ("f64", Box::new(ExactExplainer::new(&net, &bg).expect("e"))),
        ] {
            let (min, _) = time(3, || {
                std::hint::black_box(e.explain_many(&route, true).expect("x"));
            });
            println!(
                "route 500 exact {name} all cores (states): {:.1} states/s",
                500.0 / min
            );
        }
    }
}
