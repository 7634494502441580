//! The DDPG agent: actor, critic, their targets and optimizers, and one gradient update.

use crate::config::AgentConfig;
use crate::replay::Batch;
use rand::Rng;
use rlshap_nn::{Activation, Adam, Grads, Mlp, Workspace};

/// Losses and statistics of one update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Mean squared TD error of the critic (before its step).
    pub critic_loss: f64,
    /// `−mean Q(s, μ(s))` (before the actor's step).
    pub actor_loss: f64,
}

/// Actor `μ(s)`, critic `Q(s, a)` and their soft targets, all f32.
#[derive(Debug, Clone)]
pub struct Agent {
    pub obs_dim: usize,
    pub gamma: f64,
    pub tau: f64,
    pub reward_scale: f64,
    pub actor: Mlp<f32>,
    pub critic: Mlp<f32>,
    pub actor_target: Mlp<f32>,
    pub critic_target: Mlp<f32>,
    pub actor_opt: Adam<f32>,
    pub critic_opt: Adam<f32>,
    scratch: Scratch,
}

/// Preallocated buffers for one update and for acting.
#[derive(Debug, Clone)]
struct Scratch {
    batch: usize,
    ws_actor: Workspace<f32>,
    ws_critic: Workspace<f32>,
    ws_actor_t: Workspace<f32>,
    ws_critic_t: Workspace<f32>,
    ws_act1: Workspace<f32>,
    g_actor: Grads<f32>,
    g_critic: Grads<f32>,
    /// `[batch, obs_dim + 1]` critic inputs.
    sa: Vec<f32>,
    y: Vec<f32>,
    d: Vec<f32>,
}

impl Agent {
    /// New networks with the fan-in initialisation (see [`Mlp::init`]); targets start as
    /// copies.
    pub fn new<R: Rng + ?Sized>(obs_dim: usize, cfg: &AgentConfig, rng: &mut R) -> Self {
        let mut a_sizes = vec![obs_dim];
        a_sizes.extend(&cfg.actor_hidden);
        a_sizes.push(1);
        let mut c_sizes = vec![obs_dim + 1];
        c_sizes.extend(&cfg.critic_hidden);
        c_sizes.push(1);
        let actor = Mlp::init(
            &a_sizes,
            Activation::Relu,
            Activation::Tanh,
            cfg.final_layer_init,
            rng,
        );
        let critic = Mlp::init(
            &c_sizes,
            Activation::Relu,
            Activation::Identity,
            cfg.final_layer_init,
            rng,
        );
        Self::from_parts(
            obs_dim,
            cfg,
            actor.clone(),
            critic.clone(),
            actor,
            critic,
            None,
        )
    }

    /// An agent from given networks (and optimizer states); used when resuming.
    pub fn from_parts(
        obs_dim: usize,
        cfg: &AgentConfig,
        actor: Mlp<f32>,
        critic: Mlp<f32>,
        actor_target: Mlp<f32>,
        critic_target: Mlp<f32>,
        opts: Option<(Adam<f32>, Adam<f32>)>,
    ) -> Self {
        let b = cfg.batch_size;
        let (actor_opt, critic_opt) = opts.unwrap_or_else(|| {
            (
                Adam::new(&actor, cfg.actor_lr),
                Adam::new(&critic, cfg.critic_lr),
            )
        });
        let scratch = Scratch {
            batch: b,
            ws_actor: Workspace::new(&actor, b),
            ws_critic: Workspace::new(&critic, 2 * b),
            ws_actor_t: Workspace::new(&actor, b),
            ws_critic_t: Workspace::new(&critic, b),
            ws_act1: Workspace::new(&actor, 1),
            g_actor: Grads::zeros_like(&actor),
            g_critic: Grads::zeros_like(&critic),
            sa: vec![0.0; 2 * b * (obs_dim + 1)],
            y: vec![0.0; b],
            d: vec![0.0; 2 * b],
        };
        Agent {
            obs_dim,
            gamma: cfg.gamma,
            tau: cfg.tau,
            reward_scale: cfg.reward_scale,
            actor,
            critic,
            actor_target,
            critic_target,
            actor_opt,
            critic_opt,
            scratch,
        }
    }

    /// The deterministic action `μ(s)` for one normalized state (no allocation).
    pub fn act(&mut self, obs: &[f32]) -> f32 {
        // The batch GEMM path (not `Mlp::forward_one`), as the run that wrote a checkpoint
        // used, so checkpoints resume bit-exactly on the same build and CPU. (Checkpoints from
        // builds before the AVX-512 kernel resume, but continue with other rounding.)
        let y = self.actor.forward_ws(&mut self.scratch.ws_act1, obs, 1);
        y[0]
    }

    /// One DDPG update on a minibatch: the critic on the TD target
    /// `y = scale·r + γ(1 − done)·Q'(s', μ'(s'))` (mean squared error), the actor on
    /// `−mean Q(s, μ(s))`, both through the critic as it is before this update (as the TF1
    /// implementation the paper used, which runs the actor step before the critic step), then
    /// soft target updates.
    ///
    /// The two critic passes share one forward and one backward pass on a stacked batch
    /// `[(s, a); (s, μ(s))]`: parameter gradients from the first half, the action gradient
    /// from the second.
    // Rows of the two stacked halves are addressed by index on purpose.
    #[allow(clippy::needless_range_loop)]
    pub fn update(&mut self, b: &Batch) -> UpdateStats {
        let sc = &mut self.scratch;
        let rows = b.rows;
        assert!(
            rows <= sc.batch,
            "minibatch larger than the configured batch size"
        );
        let d = self.obs_dim;
        let w = d + 1;
        let gamma = self.gamma as f32;
        let scale = self.reward_scale as f32;

        // --- Critic target.
        let a2 = self
            .actor_target
            .forward_ws(&mut sc.ws_actor_t, &b.next_obs, rows);
        fill_sa(&mut sc.sa, &b.next_obs, a2, d, rows);
        let q2 = self
            .critic_target
            .forward_ws(&mut sc.ws_critic_t, &sc.sa, rows);
        for r in 0..rows {
            sc.y[r] = scale * b.rew[r] + gamma * (1.0 - b.done[r]) * q2[r];
        }

        // --- Stacked critic pass: rows [0, B) = (s, a), rows [B, 2B) = (s, μ(s)).
        let a = self.actor.forward_ws(&mut sc.ws_actor, &b.obs, rows);
        fill_sa(&mut sc.sa, &b.obs, &b.act, d, rows);
        fill_sa(&mut sc.sa[rows * w..], &b.obs, a, d, rows);
        let q = self.critic.forward_ws(&mut sc.ws_critic, &sc.sa, 2 * rows);
        let inv = 1.0 / rows as f32;
        let mut closs = 0.0f64;
        let mut qpi = 0.0f64;
        for r in 0..rows {
            let e = q[r] - sc.y[r];
            closs += (e as f64) * (e as f64);
            sc.d[r] = 2.0 * e * inv;
            qpi += q[rows + r] as f64;
            sc.d[rows + r] = -inv;
        }
        self.critic.backward_partial(
            &mut sc.ws_critic,
            &sc.d[..2 * rows],
            Some((&mut sc.g_critic, rows)),
            false,
        );
        // ∂Q/∂a of the second half: only the action column of the input gradient.
        self.critic
            .input_grad_col(&sc.ws_critic, d, rows, &mut sc.y[..rows]);
        // --- Adam steps with the soft target updates fused in. The critic is not needed any
        // more (∂Q/∂a is taken), so its step runs now, while its gradients are still in cache.
        let tau = self.tau as f32;
        self.critic_opt.step_with_target(
            &mut self.critic,
            &sc.g_critic,
            &mut self.critic_target,
            tau,
        );
        self.actor.backward(
            &mut sc.ws_actor,
            &sc.y[..rows],
            Some(&mut sc.g_actor),
            false,
        );
        self.actor_opt
            .step_with_target(&mut self.actor, &sc.g_actor, &mut self.actor_target, tau);

        UpdateStats {
            critic_loss: closs / rows as f64,
            actor_loss: -qpi / rows as f64,
        }
    }

    /// `true` if every network is finite.
    pub fn is_finite(&self) -> bool {
        self.actor.is_finite()
            && self.critic.is_finite()
            && self.actor_target.is_finite()
            && self.critic_target.is_finite()
    }
}

/// Rows `[s_r, a_r]` of the critic input.
#[inline]
fn fill_sa(sa: &mut [f32], s: &[f32], a: &[f32], d: usize, rows: usize) {
    let w = d + 1;
    for r in 0..rows {
        sa[r * w..r * w + d].copy_from_slice(&s[r * d..(r + 1) * d]);
        sa[r * w + d] = a[r];
    }
}
