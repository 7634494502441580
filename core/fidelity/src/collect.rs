//! States an actor visits when it drives: random tracks of the simulator's seeded stream or a
//! preset route, in the actor's input order, raw units.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_nn::ActorModel;
use rlshap_sim::{Env, EnvConfig, Feature, Track};

/// The actor's input features as simulator features (`None` names the first unknown input).
pub fn actor_features(model: &ActorModel) -> Result<Vec<Feature>, String> {
    model
        .feature_names
        .iter()
        .map(|n| Feature::from_name(n).ok_or_else(|| format!("unknown input feature '{n}'")))
        .collect()
}

/// Every state (raw, row-major `[N, M]`) the deterministic actor sees in `episodes` consecutive
/// episodes of the random-track environment seeded with `seed`, keeping every `every`-th step
/// of each episode (the first always). Terminal states are not included (nothing acts on them).
pub fn random_tracks(
    model: &ActorModel,
    seed: u64,
    episodes: u32,
    every: usize,
) -> Result<Vec<f64>, String> {
    let mut env = Env::random(seed, EnvConfig::default());
    let feats = actor_features(model)?;
    let mut out = Vec::new();
    for _ in 0..episodes {
        drive(model, &feats, &mut env, every.max(1), &mut out);
    }
    Ok(out)
}

/// The states of one episode on a fixed track (e.g. `Track::preset("paper")`).
pub fn fixed_track(model: &ActorModel, track: Track, every: usize) -> Result<Vec<f64>, String> {
    let mut env = Env::fixed(track, EnvConfig::default());
    let feats = actor_features(model)?;
    let mut out = Vec::new();
    drive(model, &feats, &mut env, every.max(1), &mut out);
    Ok(out)
}

fn drive(model: &ActorModel, feats: &[Feature], env: &mut Env, every: usize, out: &mut Vec<f64>) {
    let mut raw = vec![0.0; feats.len()];
    let mut obs = env.reset();
    let mut step = 0usize;
    loop {
        obs.select_raw(feats, &mut raw);
        if step % every == 0 {
            out.extend_from_slice(&raw);
        }
        let s = env.step(model.act(&raw));
        step += 1;
        obs = s.obs;
        if s.terminated || s.truncated {
            return;
        }
    }
}

/// Every state of `episodes` episodes on tracks drawn by [`wide_track`] from `seed`.
pub fn wide_tracks(
    model: &ActorModel,
    seed: u64,
    episodes: u32,
    every: usize,
) -> Result<Vec<f64>, String> {
    let feats = actor_features(model)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for _ in 0..episodes {
        let mut env = Env::fixed(wide_track(&mut rng), EnvConfig::default());
        drive(model, &feats, &mut env, every.max(1), &mut out);
    }
    Ok(out)
}

/// A random track wider than the simulator's own (whose limits are 20–100 km/h, changing by at
/// most 40 km/h): 1–9 signs at multiples of 100 m, limits 20–130 km/h in steps of 10, changes
/// of up to 80 km/h. It covers routes such as the paper's (120 km/h) for training sets.
pub fn wide_track(rng: &mut ChaCha8Rng) -> Track {
    let n = rng.random_range(1..=9usize);
    let mut slots: Vec<u32> = (1..10).collect();
    slots.shuffle(rng);
    let mut picked: Vec<f64> = slots[..n].iter().map(|&p| f64::from(p) * 100.0).collect();
    picked.sort_by(f64::total_cmp);
    let mut positions = vec![0.0];
    positions.extend(picked);
    let mut limits = Vec::with_capacity(positions.len());
    let mut v: i32 = rng.random_range(2..=13) * 10;
    for _ in 0..positions.len() {
        limits.push(v as u32);
        let lo = (v - 80).max(20) / 10;
        let hi = (v + 80).min(130) / 10;
        let mut next = v;
        while next == v {
            next = rng.random_range(lo..=hi) * 10;
        }
        v = next;
    }
    Track::from_drawn(positions, &limits)
}
