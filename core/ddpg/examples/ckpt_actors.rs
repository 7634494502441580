//! Evaluates the actors stored in a training checkpoint (online, target = Polyak average,
//! best so far) with the original protocol:
//! `cargo run --release -p rlshap-ddpg --example ckpt_actors -- runs/NAME/checkpoint.safetensors`
use rlshap_ddpg::{actor_policy, evaluate_random, Trainer};

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: ckpt_actors CHECKPOINT");
        return;
    };
    let t = match Trainer::load_checkpoint(std::path::Path::new(&path)) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let (seed, n) = (t.cfg.train.eval_seed, t.cfg.train.eval_episodes);
    println!("checkpoint at step {}", t.step);
    for (name, actor) in [
        ("online", &t.agent.actor),
        ("target", &t.agent.actor_target),
    ] {
        let r = evaluate_random(seed, n, &mut actor_policy(actor));
        let r5 = evaluate_random(5, n, &mut actor_policy(actor));
        println!(
            "{name:>6}: seed {seed} mean {:.2} (over limit {:.2}%), seed 5 mean {:.2}",
            r.mean_return,
            100.0 * r.mean_over_limit_share,
            r5.mean_return
        );
    }
    if let Some(b) = &t.best {
        let r5 = evaluate_random(5, n, &mut actor_policy(&b.actor));
        println!(
            "  best: step {} seed {seed} mean {:.2}, seed 5 mean {:.2}",
            b.step, b.eval_mean_return, r5.mean_return
        );
    }
}
