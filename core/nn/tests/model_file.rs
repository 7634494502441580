//! The actor model file: round trip, the paper's actor, and every kind of bad input.

#![allow(clippy::unwrap_used)]

use rlshap_nn::tensor_file::{TensorReader, TensorWriter};
use rlshap_nn::{Activation, ActorModel, Background, Mlp};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn paper_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/paper_ddpg_actor.safetensors")
}

fn small_model() -> ActorModel {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let actor: Mlp<f32> = Mlp::init(
        &[3, 5, 4, 1],
        Activation::Relu,
        Activation::Tanh,
        0.5,
        &mut rng,
    );
    let mut metadata = BTreeMap::new();
    metadata.insert("name".to_string(), "tiny".to_string());
    metadata.insert("seed".to_string(), "7".to_string());
    ActorModel {
        actor,
        feature_names: vec!["a".into(), "b".into(), "c".into()],
        input_min: vec![0.0, -3.0, 0.0],
        input_max: vec![37.0, 3.0, 150.0],
        background: Some(Background {
            n_features: 3,
            states: vec![1.0, 0.5, 10.0, 2.0, -0.5, 20.0],
            weights: Some(vec![0.25, 0.75]),
        }),
        metadata,
        clip_appended: false,
        onnx: None,
    }
}

fn err_of(bytes: &[u8], dir: &Path) -> String {
    let p = dir.join("bad.safetensors");
    std::fs::write(&p, bytes).unwrap();
    let e = ActorModel::load(&p).expect_err("must fail");
    let msg = e.to_string();
    assert!(
        msg.contains("bad.safetensors"),
        "message names the file: {msg}"
    );
    msg
}

#[test]
fn round_trip_keeps_everything() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.safetensors");
    let m = small_model();
    m.save(&p).unwrap();
    let back = ActorModel::load(&p).unwrap();
    assert_eq!(back.actor, m.actor);
    assert_eq!(back.feature_names, m.feature_names);
    assert_eq!(back.input_min, m.input_min);
    assert_eq!(back.input_max, m.input_max);
    assert_eq!(back.background, m.background);
    assert_eq!(back.metadata["seed"], "7");
    assert_eq!(back.metadata["format"], "rlshap-actor-v1");
    assert!(back.metadata["architecture"].starts_with("3 -> 5 -> 4 -> 1"));
    assert_eq!(back.model_id(), m.model_id());
    assert!(m.model_id().starts_with("tiny-") && m.model_id().len() == 13);
    let raw = [3.0, 0.1, 70.0];
    assert_eq!(back.act(&raw), m.act(&raw));
    // The stored tensors have the documented PyTorch layout: weight[out, in].
    let bytes = std::fs::read(&p).unwrap();
    let r = TensorReader::parse(&bytes).unwrap();
    let (s, w) = r.f32("actor.l1.weight", None).unwrap();
    assert_eq!(s, vec![5, 3]);
    assert_eq!(w[1], m.actor.layers[0].weight[(0, 1)]);
    assert_eq!(r.shape("background.states").unwrap(), vec![2, 3]);
}

#[test]
fn paper_actor_loads_and_matches_its_readme() {
    let m = ActorModel::load(&paper_file()).unwrap();
    assert_eq!(m.n_inputs(), 8);
    assert_eq!(m.feature_names[0], "velocity");
    assert_eq!(m.feature_names[7], "energy_factor");
    assert_eq!(
        m.input_max,
        vec![37.0, 3.0, 37.0, 37.0, 37.0, 150.0, 150.0, 5.0]
    );
    assert!(m.background.is_none());
    let a = m.act(&[
        11.392,
        -0.014077,
        50.0 / 3.6,
        50.0 / 3.6,
        50.0 / 3.6,
        150.0,
        150.0,
        1.0,
    ]);
    assert!((a - 0.054047).abs() < 5e-5, "{a}");
    let a = m.act(&[
        24.7883,
        -1.27806,
        120.0 / 3.6,
        40.0 / 3.6,
        40.0 / 3.6,
        117.798,
        150.0,
        1.0,
    ]);
    assert!((a - -0.72522).abs() < 5e-5, "{a}");
    let a = m.act(&[
        0.0,
        0.0,
        50.0 / 3.6,
        50.0 / 3.6,
        50.0 / 3.6,
        150.0,
        150.0,
        1.0,
    ]);
    assert!(a > 0.9999, "{a}");
    let mut x = [0.0; 8];
    m.normalize(&[37.0, 0.0, 0.0, 0.0, 0.0, 75.0, 300.0, 1.0], &mut x);
    assert_eq!(x, [1.0, 0.5, 0.0, 0.0, 0.0, 0.5, 2.0, 0.2]);
    // Save and reload keeps the numbers.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("paper.safetensors");
    m.save(&p).unwrap();
    let back = ActorModel::load(&p).unwrap();
    assert_eq!(back.actor, m.actor);
    assert_eq!(back.model_id(), m.model_id());
}

#[test]
fn missing_file_is_an_error_naming_it() {
    let e = ActorModel::load(Path::new("/nonexistent/dir/model.safetensors")).unwrap_err();
    assert!(
        e.to_string().contains("/nonexistent/dir/model.safetensors"),
        "{e}"
    );
}

#[test]
fn truncated_and_garbage_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(paper_file()).unwrap();
    for cut in [0, 5, 100, bytes.len() / 2, bytes.len() - 1] {
        let msg = err_of(&bytes[..cut], dir.path());
        assert!(msg.contains("not a valid safetensors file"), "{msg}");
    }
    let msg = err_of(b"this is not a model at all, just some text", dir.path());
    assert!(msg.contains("not a valid safetensors"), "{msg}");
}

/// Rewrites the paper file's tensors with one change.
fn rebuilt(
    change: impl Fn(&str, Vec<usize>, Vec<f32>) -> Option<(String, Vec<usize>, Vec<f32>)>,
) -> Vec<u8> {
    let bytes = std::fs::read(paper_file()).unwrap();
    let r = TensorReader::parse(&bytes).unwrap();
    let mut w = TensorWriter::new();
    w.metadata = r.metadata.clone();
    for name in r.names() {
        let (s, d) = r.f32(&name, None).unwrap();
        if let Some((n, s, d)) = change(&name, s, d) {
            w.f32(&n, &s, &d);
        }
    }
    w.serialize().unwrap()
}

#[test]
fn wrong_shapes_names_and_values_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    // Wrong shape: l2 takes 255 inputs.
    let b = rebuilt(|n, s, d| {
        if n == "actor.l2.weight" {
            Some((n.into(), vec![256, 255], d[..256 * 255].to_vec()))
        } else {
            Some((n.into(), s, d))
        }
    });
    let msg = err_of(&b, dir.path());
    assert!(
        msg.contains("actor.l2.weight") && msg.contains("[256, 255]"),
        "{msg}"
    );
    // Wrong bias length.
    let b = rebuilt(|n, s, d| {
        if n == "actor.l1.bias" {
            Some((n.into(), vec![128], d[..128].to_vec()))
        } else {
            Some((n.into(), s, d))
        }
    });
    let msg = err_of(&b, dir.path());
    assert!(msg.contains("actor.l1.bias"), "{msg}");
    // Missing tensor.
    let b = rebuilt(|n, s, d| (n != "actor.out.bias").then(|| (n.into(), s, d)));
    let msg = err_of(&b, dir.path());
    assert!(msg.contains("'actor.out.bias' is missing"), "{msg}");
    // Misnamed tensor.
    let b = rebuilt(|n, s, d| {
        let n = if n == "actor.l1.weight" {
            "actor.fc1.weight"
        } else {
            n
        };
        Some((n.into(), s, d))
    });
    let msg = err_of(&b, dir.path());
    assert!(
        msg.contains("unexpected tensor 'actor.fc1.weight'"),
        "{msg}"
    );
    // NaN weight.
    let b = rebuilt(|n, s, mut d| {
        if n == "actor.l2.weight" {
            d[1000] = f32::NAN;
        }
        Some((n.into(), s, d))
    });
    let msg = err_of(&b, dir.path());
    assert!(
        msg.contains("actor.l2.weight") && msg.contains("non-finite"),
        "{msg}"
    );
}

#[test]
fn bad_metadata_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = small_model();
    let good = m.to_bytes().unwrap();
    let r = TensorReader::parse(&good).unwrap();
    let with_meta = |key: &str, val: Option<&str>| {
        let mut w = TensorWriter::new();
        w.metadata = r.metadata.clone();
        match val {
            Some(v) => w.metadata.insert(key.into(), v.into()),
            None => w.metadata.remove(key),
        };
        for name in r.names() {
            if name.starts_with("background") {
                let (s, d) = r.f64(&name, None).unwrap();
                w.f64(&name, &s, &d);
            } else {
                let (s, d) = r.f32(&name, None).unwrap();
                w.f32(&name, &s, &d);
            }
        }
        w.serialize().unwrap()
    };
    let msg = err_of(&with_meta("feature_names", None), dir.path());
    assert!(msg.contains("'feature_names' is missing"), "{msg}");
    let msg = err_of(
        &with_meta("feature_names", Some("[\"a\", \"b\"]")),
        dir.path(),
    );
    assert!(msg.contains("feature_names has 2 names"), "{msg}");
    let msg = err_of(&with_meta("input_min", Some("[0, 5, 0]")), dir.path());
    assert!(msg.contains("min < max"), "{msg}");
    let msg = err_of(&with_meta("input_max", Some("not json")), dir.path());
    assert!(msg.contains("input_max"), "{msg}");
    let msg = err_of(&with_meta("format", Some("rlshap-actor-v9")), dir.path());
    assert!(msg.contains("unsupported format"), "{msg}");
    // Saving an invalid model fails too and names the file.
    m.input_min[0] = f64::NAN;
    let p = dir.path().join("out.safetensors");
    let e = m.save(&p).unwrap_err().to_string();
    assert!(
        e.contains("out.safetensors") && e.contains("min < max"),
        "{e}"
    );
    assert!(!p.exists());
}
