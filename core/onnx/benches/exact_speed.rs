//! Per-state exact SHAP of the shipped actor through ONNX against the native path, in the same
//! process: the safetensors actor, the same actor exported to ONNX and loaded (dense chain,
//! extracted into the native MLP), and the same graph forced through tract (what a graph that
//! is not a dense chain costs). Prints ms/state (best of the rounds) and the ratios.
//!
//!     cargo bench -p rlshap-onnx --bench exact_speed [-- ROUNDS]

use prost::Message;
use rlshap_nn::ActorModel;
use rlshap_onnx::graph::{InputSpace, TractNet};
use rlshap_onnx::{pb, GraphModel};
use rlshap_shap::{BackgroundSet, ExactExplainer, Explainer, Method, Options, Precision};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

fn cpu() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

fn ms_per_state(ex: &dyn Explainer, xs: &[Vec<f64>]) -> f64 {
    let t = Instant::now();
    for x in xs {
        std::hint::black_box(ex.explain(x).expect("explain"));
    }
    t.elapsed().as_secs_f64() * 1e3 / xs.len() as f64
}

fn main() {
    let rounds: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(5);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let native =
        ActorModel::load(&root.join("models/ddpg_longicontrol.safetensors")).expect("actor");
    let dir = std::env::temp_dir().join(format!("rlshap-onnx-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let path = dir.join("shipped.onnx");
    rlshap_onnx::export(&native, &path).expect("export");
    let onnx = rlshap_onnx::load_actor(&path).expect("load");
    let b = native.background.as_ref().expect("background");
    let m = native.n_inputs();
    let mut xs = vec![0.0; b.states.len()];
    for (r, o) in b.states.chunks_exact(m).zip(xs.chunks_exact_mut(m)) {
        native.normalize(r, o);
    }
    let bg = BackgroundSet::new(m, xs.clone(), b.weights.clone()).expect("bg");
    let states: Vec<Vec<f64>> = xs.chunks_exact(m).step_by(5).map(<[f64]>::to_vec).collect();
    let o = Options::default();
    let ex_native = rlshap_onnx::build_explainer(Method::Exact, &native, Precision::F32, &bg, &o)
        .expect("native");
    let ex_onnx =
        rlshap_onnx::build_explainer(Method::Exact, &onnx, Precision::F32, &bg, &o).expect("onnx");
    let bytes = std::fs::read(&path).expect("read");
    let proto = pb::ModelProto::decode(bytes.as_slice()).expect("decode");
    let dims = [
        rlshap_onnx::proto::Dim::Free("batch".into()),
        rlshap_onnx::proto::Dim::Fixed(m),
    ];
    let net = TractNet::new(
        &proto,
        &dims,
        m,
        InputSpace::Normalized,
        String::new(),
        String::new(),
    )
    .expect("tract");
    let ex_tract = ExactExplainer::for_model(GraphModel(Arc::new(net)), &bg).expect("tract exact");
    let (mut best_n, mut best_o, mut best_t) = (f64::MAX, f64::MAX, f64::MAX);
    for _ in 0..rounds {
        best_n = best_n.min(ms_per_state(ex_native.as_ref(), &states));
        best_o = best_o.min(ms_per_state(ex_onnx.as_ref(), &states));
        best_t = best_t.min(ms_per_state(&ex_tract, &states[..2]));
    }
    println!(
        "exact SHAP per state, shipped actor 7-256-256-1, K = {} background rows, one thread, {}",
        bg.len(),
        cpu()
    );
    println!("  native (safetensors)        {best_n:8.3} ms/state");
    println!(
        "  ONNX dense chain, extracted {best_o:8.3} ms/state  ({:.3}x native; bar 1.5x)",
        best_o / best_n
    );
    println!(
        "  same graph through tract    {best_t:8.3} ms/state  ({:.1}x native)",
        best_t / best_n
    );
    let _ = std::fs::remove_dir_all(&dir);
}
