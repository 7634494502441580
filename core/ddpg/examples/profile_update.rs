//! Times the parts of one DDPG update: `cargo run --release -p rlshap-ddpg --example profile_update`.
use rlshap_ddpg::{Config, Trainer};
use std::time::Instant;
fn main() {
    let mut cfg = Config::default();
    cfg.train.warmup_steps = 1000;
    let mut t = Trainer::new(cfg, 0);
    for _ in 0..1000 {
        t.step_once().expect("finite");
    }
    let n = 2000;
    let s = Instant::now();
    for _ in 0..n {
        t.step_once().expect("finite");
    }
    let dt = s.elapsed().as_secs_f64();
    println!("train steps: {:.0} steps/s", n as f64 / dt);
    println!("subnormal moments: {:?}", denormals(&t));
    let mut a = t.agent.actor.clone();
    let b = t.agent.actor.clone();
    let s = Instant::now();
    for _ in 0..n {
        a.soft_update(&b, 0.001);
    }
    println!(
        "soft update actor: {:.1} us",
        s.elapsed().as_secs_f64() / n as f64 * 1e6
    );
    let g = rlshap_nn::Grads::zeros_like(&a);
    let mut adam = rlshap_nn::Adam::new(&a, 1e-3);
    let s = Instant::now();
    for _ in 0..n {
        adam.step(&mut a, &g);
    }
    println!(
        "adam actor: {:.1} us",
        s.elapsed().as_secs_f64() / n as f64 * 1e6
    );
}

#[allow(dead_code)]
fn denormals(t: &Trainer) -> (usize, usize) {
    let mut sub = 0;
    let mut all = 0;
    for g in [
        &t.agent.critic_opt.v,
        &t.agent.critic_opt.m,
        &t.agent.actor_opt.v,
        &t.agent.actor_opt.m,
    ] {
        for w in &g.weight {
            for x in w {
                all += 1;
                if x.is_subnormal() {
                    sub += 1;
                }
            }
        }
    }
    (sub, all)
}
