//! Cost of one monitor step with all shipped rules (configs/monitor_rules.yaml, 8 rules + the
//! per-feature drift rule for 7 features = 15 evaluated rules) and a 100-state background set,
//! on a 2,000-step synthetic route of 7 features. monitor_node keeps pace with 100× real time
//! (1,000 steps/s) when a step takes < 1 ms.
//!
//! `cargo bench -p rlshap-monitor --bench monitor`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rlshap_monitor::{Background, Monitor, Record, RuleSet};
use std::hint::black_box;

const FEATURES: [&str; 7] = [
    "velocity",
    "prev_acceleration",
    "current_speed_limit",
    "future_speed_limit_1",
    "future_speed_limit_2",
    "future_distance_1",
    "future_distance_2",
];

fn route(n: u32) -> Vec<Record> {
    (0..n)
        .map(|k| {
            let t = f64::from(k) * 0.1;
            let v = 12.0 + 8.0 * (t / 9.0).sin();
            let limit = if (k / 300) % 2 == 0 { 13.89 } else { 22.22 };
            let d1 = 150.0 - f64::from(k % 300) * 0.5;
            let features = vec![v, (t / 3.0).cos(), limit, 22.22, 13.89, d1, 150.0];
            let bounds = [37.0, 6.0, 37.0, 37.0, 37.0, 150.0, 150.0];
            let normalized = features.iter().zip(bounds).map(|(x, b)| x / b).collect();
            let shap: Vec<f64> = (0..7)
                .map(|i| 0.3 * ((t + f64::from(i)) / 4.0).sin() / f64::from(i + 1))
                .collect();
            let out = 0.1 + shap.iter().sum::<f64>();
            Record {
                episode: 0,
                step: k,
                time: t,
                features,
                normalized,
                shap,
                base_value: 0.1,
                model_output: out,
                action: out,
                residual: 0.0,
                ..Default::default()
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let names: Vec<String> = FEATURES.iter().map(|s| s.to_string()).collect();
    let rules = RuleSet::builtin(&names).expect("shipped rules");
    let bg_rows: Vec<f64> = (0..100 * 7)
        .map(|i| ((i * 37 % 101) as f64) / 101.0)
        .collect();
    let bg = Background::new(7, bg_rows).expect("background");
    let recs = route(2000);
    let mut g = c.benchmark_group("monitor");
    g.throughput(Throughput::Elements(recs.len() as u64));
    g.bench_function("shipped_rules_2000_steps", |b| {
        b.iter(|| {
            let mut m = Monitor::new(&rules, &names, Some(bg.clone())).expect("bind");
            let mut n = 0usize;
            for r in &recs {
                n += m.step(black_box(r)).expect("step").len();
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
