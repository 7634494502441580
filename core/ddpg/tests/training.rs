//! Short training runs: bit-identical repetition, exact resume from a checkpoint, NaN stop,
//! bad checkpoints, and the model export.

#![allow(clippy::unwrap_used)]

use rlshap_ddpg::{Config, Event, TrainError, Trainer};
use rlshap_nn::ActorModel;

fn small_config() -> Config {
    let mut c = Config::from_toml(
        "[agent]\nactor_hidden = [32, 32]\ncritic_hidden = [32, 32]\nactor_lr = 1e-4\n\
         [train]\nwarmup_steps = 300\neval_every = 1000\neval_episodes = 2\ncheckpoint_every = 0\n\
         background_states = 20\n",
    )
    .unwrap();
    c.train.total_steps = 2000;
    c
}

fn weights(t: &Trainer) -> Vec<u32> {
    let mut v = Vec::new();
    for m in [
        &t.agent.actor,
        &t.agent.critic,
        &t.agent.actor_target,
        &t.agent.critic_target,
    ] {
        for l in &m.layers {
            v.extend(l.weight.iter().map(|x| x.to_bits()));
            v.extend(l.bias.iter().map(|x| x.to_bits()));
        }
    }
    v
}

fn no_events(_: &mut Trainer, _: Event<'_>) -> Result<(), rlshap_ddpg::HookError> {
    Ok(())
}

#[test]
fn same_seed_gives_bit_identical_weights_and_other_seeds_differ() {
    let run = |seed| {
        let mut t = Trainer::new(small_config(), seed);
        t.train(2000, None, &mut no_events).unwrap();
        t
    };
    let (a, b, c) = (run(5), run(5), run(6));
    assert_eq!(weights(&a), weights(&b));
    assert_eq!(a.curve, b.curve);
    assert_ne!(weights(&a), weights(&c));
    assert_eq!(a.curve.len(), 2);
    assert!(a.curve[1].critic_loss > 0.0);
}

#[test]
fn resume_continues_the_same_run_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("ck.safetensors");
    let mut full = Trainer::new(small_config(), 9);
    full.train(2000, None, &mut no_events).unwrap();

    // Stop at a step in the middle of an episode, save, reload, continue.
    let mut first = Trainer::new(small_config(), 9);
    first.train(1234, Some(&ck), &mut no_events).unwrap();
    let mut resumed = Trainer::load_checkpoint(&ck).unwrap();
    assert_eq!(resumed.step, 1234);
    assert_eq!(weights(&resumed), weights(&first));
    assert_eq!(resumed.buffer, first.buffer);
    resumed.train(2000, None, &mut no_events).unwrap();
    assert_eq!(weights(&resumed), weights(&full));
    assert_eq!(resumed.episodes, full.episodes);
    // The curve differs only by the extra evaluation at the stop (step 1234).
    let steps: Vec<u64> = resumed.curve.iter().map(|p| p.step).collect();
    assert_eq!(steps, vec![1000, 1234, 2000]);
    assert_eq!(
        resumed.curve[2].eval_mean_return,
        full.curve[1].eval_mean_return
    );
}

#[test]
fn nan_loss_stops_with_an_error_and_keeps_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("ck.safetensors");
    let mut t = Trainer::new(small_config(), 3);
    t.train(600, Some(&ck), &mut no_events).unwrap();
    let good = std::fs::read(&ck).unwrap();
    // Poison the critic's output: the next update's loss is NaN.
    t.agent.critic.layers[2].bias[0] = f32::NAN;
    let e = t.train(700, Some(&ck), &mut no_events).unwrap_err();
    assert!(matches!(e, TrainError::NonFinite { step: 601, .. }), "{e}");
    assert!(
        e.to_string().contains("non-finite critic loss at step 601"),
        "{e}"
    );
    assert_eq!(std::fs::read(&ck).unwrap(), good);
    // A checkpoint is never written from non-finite networks either.
    let e = t.save_checkpoint(&ck).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    assert_eq!(Trainer::load_checkpoint(&ck).unwrap().step, 600);
}

#[test]
fn bad_checkpoints_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.safetensors");
    let e = Trainer::load_checkpoint(&missing).unwrap_err().to_string();
    assert!(e.contains("nope.safetensors"), "{e}");
    let ck = dir.path().join("ck.safetensors");
    let mut t = Trainer::new(small_config(), 3);
    t.train(400, Some(&ck), &mut no_events).unwrap();
    let bytes = std::fs::read(&ck).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Trainer::load_checkpoint(&cut).unwrap_err().to_string();
    assert!(
        e.contains("cut.safetensors") && e.contains("not a valid safetensors"),
        "{e}"
    );
    // A model file is not a checkpoint.
    let model = dir.path().join("m.safetensors");
    t.export_model("m").save(&model).unwrap();
    let e = Trainer::load_checkpoint(&model).unwrap_err().to_string();
    assert!(e.contains("not a training checkpoint"), "{e}");
    // A checkpoint of the positional format before the state became one serde struct.
    let mut w = rlshap_nn::tensor_file::TensorWriter::new();
    w.f64("train.scalars", &[1], &[0.0]);
    w.metadata
        .insert("format".into(), "rlshap-ddpg-checkpoint-v1".into());
    let old = dir.path().join("v1.safetensors");
    std::fs::write(&old, w.serialize().unwrap()).unwrap();
    let e = Trainer::load_checkpoint(&old).unwrap_err().to_string();
    assert!(
        e.contains("v1.safetensors") && e.contains("older version"),
        "{e}"
    );
    // A state that does not parse names the key.
    let mut w = rlshap_nn::tensor_file::TensorWriter::new();
    w.f64("x", &[1], &[0.0]);
    w.metadata.insert(
        "format".into(),
        rlshap_ddpg::trainer::CHECKPOINT_FORMAT.into(),
    );
    w.metadata.insert("config".into(), small_config().to_toml());
    w.metadata.insert("state".into(), "{\"seed\": 1}".into());
    let bad = dir.path().join("state.safetensors");
    std::fs::write(&bad, w.serialize().unwrap()).unwrap();
    let e = Trainer::load_checkpoint(&bad).unwrap_err().to_string();
    assert!(e.contains("state: missing field"), "{e}");
}

#[test]
fn exported_model_has_metadata_and_background() {
    let dir = tempfile::tempdir().unwrap();
    let mut t = Trainer::new(small_config(), 4);
    t.train(1000, None, &mut no_events).unwrap();
    let m = t.export_model("tiny");
    let p = dir.path().join("tiny.safetensors");
    m.save(&p).unwrap();
    let back = ActorModel::load(&p).unwrap();
    assert_eq!(back.feature_names.len(), 7);
    assert_eq!(back.feature_names[6], "future_distance_2");
    let bg = back.background.as_ref().unwrap();
    assert_eq!((bg.len(), bg.n_features), (20, 7));
    for k in [
        "config",
        "seed",
        "steps",
        "eval_mean_return",
        "rlshap_version",
        "architecture",
    ] {
        assert!(back.metadata.contains_key(k), "{k}");
    }
    assert_eq!(back.metadata["seed"], "4");
    assert!(back.metadata["architecture"].starts_with("7 -> 32 -> 32 -> 1"));
    assert!(Config::from_toml(&back.metadata["config"]).is_ok());
    let ret: f64 = back.metadata["eval_mean_return"].parse().unwrap();
    assert_eq!(ret, t.best.as_ref().unwrap().eval_mean_return);
    // The file's actor acts like the trainer's exported actor.
    let raw = bg.states[..7].to_vec();
    let mut pol = rlshap_ddpg::actor_policy(&t.best.as_ref().unwrap().actor);
    let mut full = [0.0; 8];
    full[..7].copy_from_slice(&raw);
    let a = pol(&rlshap_sim::Observation { raw: full });
    assert!((back.act(&raw) - a).abs() < 1e-6);
}
