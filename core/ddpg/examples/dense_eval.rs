//! Continues a run from a checkpoint (bit-exactly: evaluation does not touch the training RNG
//! or environment) and evaluates the online and target actors every `EVERY` steps with the
//! original protocol and on the `paper` route; writes the best actor whose paper-route
//! over-limit share is below 2 % as a model file.
//!
//! `cargo run --release -p rlshap-ddpg --example dense_eval -- CKPT UNTIL EVERY OUT.safetensors`
use rlshap_ddpg::trainer::Best;
use rlshap_ddpg::{actor_policy, evaluate_random, evaluate_track, Trainer};
use rlshap_nn::Mlp;
use rlshap_sim::Track;
use std::path::Path;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() != 5 {
        eprintln!("usage: dense_eval CKPT UNTIL EVERY OUT");
        return;
    }
    let (until, every): (u64, u64) = match (a[2].parse(), a[3].parse()) {
        (Ok(u), Ok(e)) => (u, e),
        _ => {
            eprintln!("UNTIL and EVERY must be integers");
            return;
        }
    };
    let mut t = match Trainer::load_checkpoint(Path::new(&a[1])) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let Ok(track) = Track::preset("paper") else {
        return;
    };
    let (seed, n) = (t.cfg.train.eval_seed, t.cfg.train.eval_episodes);
    let mut best: Option<(f64, u64, &'static str, Mlp<f32>)> = None;
    println!("step,actor,mean_return,over_limit,paper_return,paper_over_limit,paper_finished");
    while t.step < until {
        for _ in 0..every {
            if let Err(e) = t.step_once() {
                eprintln!("{e}");
                return;
            }
        }
        for (name, actor) in [
            ("online", &t.agent.actor),
            ("target", &t.agent.actor_target),
        ] {
            let r = evaluate_random(seed, n, &mut actor_policy(actor));
            let p = evaluate_track(track.clone(), &mut actor_policy(actor));
            let pe = p.episodes[0];
            println!(
                "{},{name},{:.3},{:.5},{:.3},{:.5},{}",
                t.step,
                r.mean_return,
                r.mean_over_limit_share,
                pe.ret,
                pe.over_limit_share,
                pe.finished
            );
            let ok = pe.finished && pe.over_limit_share < 0.02;
            if ok && best.as_ref().is_none_or(|b| r.mean_return > b.0) {
                best = Some((r.mean_return, t.step, name, actor.clone()));
            }
        }
    }
    let Some((ret, step, name, actor)) = best else {
        eprintln!("no actor met the paper-route condition");
        return;
    };
    eprintln!("best: {name} actor at step {step}: {ret:.3}");
    t.best = Some(Best {
        step,
        eval_mean_return: ret,
        actor,
    });
    let stem = Path::new(&a[4])
        .file_stem()
        .map_or("model".to_string(), |s| s.to_string_lossy().to_string());
    let mut m = t.export_model(&stem);
    m.metadata.insert(
        "selection".into(),
        format!(
            "{name} actor (target = Polyak average, tau {}) at step {step}, chosen as the best \
             original-protocol return among online and target actors evaluated every {every} steps \
             from the checkpoint at step {} to {until}, subject to finishing the paper route with \
             < 2 % of the time above the limit",
            t.cfg.agent.tau, a[1]
        ),
    );
    if let Err(e) = m.save(Path::new(&a[4])) {
        eprintln!("{e}");
    }
}
