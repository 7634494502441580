//! ONNX actor files: export/import round trip of the shipped actor, the native explainers on
//! the extracted layers, and corrupt, truncated and wrong-shaped files refused with the file
//! named. (Files made by other tools: tests/python/test_onnx.py.)

use rlshap_nn::ActorModel;
use rlshap_onnx::pb;
use rlshap_shap::{BackgroundSet, Method, Options, Precision};
use std::path::{Path, PathBuf};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

fn shipped() -> ActorModel {
    ActorModel::load(&repo("models/ddpg_longicontrol.safetensors")).expect("shipped actor")
}

fn exported(dir: &Path) -> PathBuf {
    let out = dir.join("shipped.onnx");
    rlshap_onnx::export(&shipped(), &out).expect("export");
    out
}

fn background(model: &ActorModel) -> BackgroundSet {
    let b = model.background.as_ref().expect("background");
    let m = model.n_inputs();
    let mut x = vec![0.0; b.states.len()];
    for (r, o) in b.states.chunks_exact(m).zip(x.chunks_exact_mut(m)) {
        model.normalize(r, o);
    }
    BackgroundSet::new(m, x, b.weights.clone()).expect("bg")
}

#[test]
fn export_then_load_is_the_same_actor() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = exported(dir.path());
    let native = shipped();
    let onnx = rlshap_onnx::load_actor(&path).expect("load onnx");
    assert!(onnx.graph().is_none(), "a dense chain is extracted");
    assert_eq!(onnx.actor, native.actor, "weights bit for bit");
    assert!(!onnx.clip_appended, "tanh output needs no clip");
    assert_eq!(onnx.feature_names, native.feature_names);
    assert_eq!(onnx.input_min, native.input_min);
    assert_eq!(onnx.input_max, native.input_max);
    assert_eq!(onnx.background, native.background);
    assert_eq!(onnx.model_id(), native.model_id());
    assert_eq!(
        onnx.metadata.get("feature_units"),
        native.metadata.get("feature_units")
    );
    // import back to safetensors: the same actor again.
    let back = dir.path().join("back.safetensors");
    rlshap_onnx::import(&path, &back).expect("import");
    let again = ActorModel::load(&back).expect("load back");
    assert_eq!(again.actor, native.actor);
    assert_eq!(again.background, native.background);
    assert_eq!(again.model_id(), native.model_id());
    for k in ["config", "seed", "steps", "eval_mean_return"] {
        assert_eq!(again.metadata.get(k), native.metadata.get(k), "{k}");
    }
    // A second export of the import gives the same bytes.
    let out2 = dir.path().join("again.onnx");
    rlshap_onnx::export(&again, &out2).expect("export 2");
    assert!(
        std::fs::read(&path).expect("read") == std::fs::read(&out2).expect("read"),
        "re-export differs"
    );
}

#[test]
fn explanations_of_the_extracted_actor_equal_the_native_ones() {
    let dir = tempfile::tempdir().expect("tmp");
    let onnx = rlshap_onnx::load_actor(&exported(dir.path())).expect("load");
    let native = shipped();
    let bg = background(&native);
    let x: Vec<f64> = bg.row(3).to_vec();
    for method in Method::ALL {
        let o = Options::default();
        let a = rlshap_onnx::build_explainer(method, &native, Precision::F32, &bg, &o)
            .expect("native")
            .explain(&x)
            .expect("explain");
        let b = rlshap_onnx::build_explainer(method, &onnx, Precision::F32, &bg, &o)
            .expect("onnx")
            .explain(&x)
            .expect("explain");
        assert_eq!(a, b, "{method}");
    }
}

/// Builds an ONNX file by editing the exported one.
fn edited(dir: &Path, name: &str, f: impl FnOnce(&mut pb::ModelProto)) -> PathBuf {
    use prost::Message;
    let bytes = std::fs::read(exported(dir)).expect("read");
    let mut m = pb::ModelProto::decode(bytes.as_slice()).expect("decode");
    f(&mut m);
    let p = dir.join(name);
    std::fs::write(&p, m.encode_to_vec()).expect("write");
    p
}

fn err_of(p: &Path) -> String {
    let e = rlshap_onnx::load_actor(p).expect_err("must be refused");
    let s = e.to_string();
    assert!(
        s.starts_with(&p.display().to_string()),
        "names the file: {s}"
    );
    s
}

#[test]
fn corrupt_truncated_and_wrong_shaped_files_are_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    let good = std::fs::read(exported(dir.path())).expect("read");
    let write = |name: &str, b: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, b).expect("write");
        p
    };
    let e = err_of(&write("empty.onnx", b""));
    assert!(e.contains("empty file"), "{e}");
    for cut in [1, 9, good.len() / 3, good.len() / 2, good.len() - 3] {
        let e = err_of(&write("cut.onnx", &good[..cut]));
        assert!(
            e.contains("not a valid ONNX file") || e.contains("no graph") || e.contains("metadata"),
            "cut at {cut}: {e}"
        );
    }
    let mut flipped = good.clone();
    for i in (0..flipped.len()).step_by(97) {
        flipped[i] ^= 0x5a;
    }
    let _ = err_of(&write("flipped.onnx", &flipped));
    let e = err_of(&write("text.onnx", b"{\"this\": \"is json\"}"));
    assert!(e.contains("not"), "{e}");
    // Wrong shapes: the input width, a weight that does not chain, two outputs.
    let p = edited(dir.path(), "narrow.onnx", |m| {
        let g = m.graph.as_mut().expect("graph");
        if let Some(pb::type_proto::Value::TensorType(t)) =
            g.input[0].r#type.as_mut().and_then(|t| t.value.as_mut())
        {
            if let Some(s) = t.shape.as_mut() {
                s.dim[1].value = Some(pb::tensor_shape_proto::dimension::Value::DimValue(6));
            }
        }
    });
    let e = err_of(&p);
    assert!(e.contains("[batch, 6]") && e.contains("7 features"), "{e}");
    let p = edited(dir.path(), "badweight.onnx", |m| {
        let g = m.graph.as_mut().expect("graph");
        let w = &mut g.initializer[2]; // l2.weight [256, 256] -> [256, 128]
        w.dims = vec![256, 128];
        w.raw_data.truncate(256 * 128 * 4);
    });
    let e = err_of(&p);
    assert!(!e.is_empty(), "{e}");
    let p = edited(dir.path(), "twoout.onnx", |m| {
        let g = m.graph.as_mut().expect("graph");
        let mut extra = g.output[0].clone();
        extra.name = "l1.a".into();
        g.output.push(extra);
    });
    let e = err_of(&p);
    assert!(e.contains("2 outputs"), "{e}");
    let p = edited(dir.path(), "external.onnx", |m| {
        let g = m.graph.as_mut().expect("graph");
        g.initializer[0].data_location = Some(1);
        g.initializer[0]
            .external_data
            .push(pb::StringStringEntryProto {
                key: "location".into(),
                value: "/etc/passwd".into(),
            });
    });
    let e = err_of(&p);
    assert!(e.contains("external file"), "{e}");
    let p = edited(dir.path(), "nometa.onnx", |m| {
        m.metadata_props
            .retain(|p| p.key != "rlshap.input_normalized");
    });
    let e = err_of(&p);
    assert!(
        e.contains("'rlshap.input_normalized' is missing") && e.contains("nometa.onnx.json"),
        "{e}"
    );
    // The regression inputs committed for the CLI and nodes load the same way.
    for entry in std::fs::read_dir(repo("tests/regressions/onnx")).expect("regressions") {
        let p = entry.expect("entry").path();
        if p.extension().is_some_and(|e| e == "onnx") {
            let _ = err_of(&p);
        }
    }
}

#[test]
fn a_graph_that_is_not_dense_runs_through_tract_and_refuses_deep() {
    let dir = tempfile::tempdir().expect("tmp");
    // Insert a Sigmoid gate in front of the output: not a dense chain any more.
    let p = edited(dir.path(), "gated.onnx", |m| {
        let g = m.graph.as_mut().expect("graph");
        let last = g.node.last_mut().expect("node");
        last.output[0] = "pre".into();
        g.node.push(pb::NodeProto {
            input: vec!["pre".into()],
            output: vec!["gate".into()],
            name: "gate".into(),
            op_type: "Sigmoid".into(),
            ..Default::default()
        });
        g.node.push(pb::NodeProto {
            input: vec!["gate".into(), "pre".into()],
            output: vec!["action".into()],
            name: "gated".into(),
            op_type: "Mul".into(),
            ..Default::default()
        });
    });
    let model = rlshap_onnx::load_actor(&p).expect("load graph");
    assert!(model.graph().is_some());
    assert!(model.actor.layers.is_empty());
    let native = shipped();
    let bg = background(&native);
    // f = tanh(..) * sigmoid(tanh(..)) on every state: checks tract against the native actor.
    let x: Vec<f64> = bg.row(5).to_vec();
    let raw: Vec<f64> = native.background.as_ref().expect("bg").states[5 * 7..6 * 7].to_vec();
    let a = native.act(&raw);
    let want = a / (1.0 + (-a).exp());
    assert!(
        (model.act(&raw) - want).abs() < 1e-5,
        "{} vs {want}",
        model.act(&raw)
    );
    let o = Options::default();
    let ex = rlshap_onnx::build_explainer(Method::Exact, &model, Precision::F32, &bg, &o)
        .expect("exact")
        .explain(&x)
        .expect("explain");
    assert!(ex.residual().abs() < 1e-9, "{}", ex.residual());
    assert!((ex.fx - want).abs() < 1e-5);
    let e = rlshap_onnx::build_explainer(Method::Deep, &model, Precision::F32, &bg, &o)
        .err()
        .expect("deep refused")
        .to_string();
    assert!(e.contains("node 'gate' (Sigmoid)"), "{e}");
    // Not writable as safetensors.
    let e = rlshap_onnx::import(&p, &dir.path().join("x.safetensors"))
        .expect_err("import refused")
        .to_string();
    assert!(e.contains("node 'gate' (Sigmoid)"), "{e}");
}
