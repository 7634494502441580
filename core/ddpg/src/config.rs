//! Training configuration (TOML). Every field has the paper's value as its default where the
//! paper gives one (Dohmen et al. 2021, §4: batch 64, buffer 10⁶, Adam, actor lr 1e-5, critic
//! lr 1e-3, soft replacement 0.001, γ = 0.995, 2 × 256 ReLU for actor and critic); the rest
//! are Lillicrap et al. (2015)'s DDPG values. Unknown keys are errors.

use serde::{Deserialize, Serialize};

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub agent: AgentConfig,
    pub noise: NoiseConfig,
    pub train: TrainConfig,
}

/// Networks and learning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// Hidden layer sizes of the actor (ReLU); output is one tanh unit. Paper: [256, 256].
    pub actor_hidden: Vec<usize>,
    /// Hidden layer sizes of the critic (ReLU); input is state and action concatenated (the
    /// action enters the first layer), output one linear unit. Paper: [256, 256].
    pub critic_hidden: Vec<usize>,
    /// Adam learning rate of the actor. Paper: 1e-5.
    pub actor_lr: f64,
    /// Adam learning rate of the critic. Paper: 1e-3.
    pub critic_lr: f64,
    /// Discount factor. Paper: 0.995.
    pub gamma: f64,
    /// Soft target update rate ("soft replacement"). Paper: 0.001.
    pub tau: f64,
    /// Minibatch size. Paper: 64.
    pub batch_size: usize,
    /// Replay buffer capacity (transitions). Paper: 1e6.
    pub buffer_size: usize,
    /// Last-layer weights and biases are drawn from U(−s, s) (Lillicrap et al.: 3e-3).
    pub final_layer_init: f64,
    /// Rewards are multiplied by this before they enter the critic's targets (1 = none).
    pub reward_scale: f64,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            actor_hidden: vec![256, 256],
            critic_hidden: vec![256, 256],
            actor_lr: 1e-5,
            critic_lr: 1e-3,
            gamma: 0.995,
            tau: 0.001,
            batch_size: 64,
            buffer_size: 1_000_000,
            final_layer_init: 3e-3,
            reward_scale: 1.0,
        }
    }
}

/// Kind of exploration noise added to the actor's action during training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    /// Ornstein–Uhlenbeck process (Lillicrap et al.), reset at every episode start.
    Ou,
    /// Independent Gaussian noise per step.
    Gaussian,
    /// No noise.
    None,
}

/// Exploration noise: `a = clip(μ(s) + n, −1, 1)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    pub kind: NoiseKind,
    /// Noise scale at the start (OU σ or Gaussian standard deviation). Lillicrap: 0.2.
    pub sigma: f64,
    /// Noise scale reached at `decay_steps` (linear decay, then constant). Default: = sigma.
    pub sigma_final: Option<f64>,
    /// Steps of the linear decay from `sigma` to `sigma_final` (0 = no decay).
    pub decay_steps: u64,
    /// OU mean-reversion rate θ (per step). Lillicrap: 0.15.
    pub theta: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            kind: NoiseKind::Ou,
            sigma: 0.2,
            sigma_final: None,
            decay_steps: 0,
            theta: 0.15,
        }
    }
}

/// The training loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Environment steps in all (`--steps` overrides).
    pub total_steps: u64,
    /// Steps at the start with uniform random actions in [−1, 1] and no updates (warm-up);
    /// the paper does not say. Default: 10,000.
    pub warmup_steps: u64,
    /// Gradient updates per environment step after the warm-up.
    pub updates_per_step: u32,
    /// Evaluate every this many steps (0 = only at the end).
    pub eval_every: u64,
    /// Episodes per evaluation (the original protocol: 10).
    pub eval_episodes: u32,
    /// Seed of the evaluation environment (the original protocol: 2).
    pub eval_seed: u64,
    /// Write a checkpoint every this many steps (0 = only at the end).
    pub checkpoint_every: u64,
    /// Which actor the exported model holds: the one with the best evaluation return so far
    /// (`best`) or the last one (`final`).
    pub export: ExportChoice,
    /// Background states stored in the model file for explanations.
    pub background_states: usize,
    /// Seed of the random tracks the background states are collected on.
    pub background_seed: u64,
}

/// Which actor the model file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExportChoice {
    Best,
    Final,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            total_steps: 1_000_000,
            warmup_steps: 10_000,
            updates_per_step: 1,
            eval_every: 20_000,
            eval_episodes: 10,
            eval_seed: 2,
            checkpoint_every: 100_000,
            export: ExportChoice::Best,
            background_states: 100,
            background_seed: 1_000,
        }
    }
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{0}")]
    Parse(#[source] toml::de::Error),
    #[error("invalid value: {0}")]
    Invalid(String),
}

impl Config {
    /// Parses TOML text (unknown keys are errors) and checks the values.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: Config = toml::from_str(text).map_err(ConfigError::Parse)?;
        c.validate()?;
        Ok(c)
    }

    /// The configuration as TOML (what model files and checkpoints record).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# not serializable: {e}"))
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let a = &self.agent;
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if a.actor_hidden.is_empty() || a.actor_hidden.contains(&0) {
            return bad("agent.actor_hidden must be non-empty sizes > 0".into());
        }
        if a.critic_hidden.is_empty() || a.critic_hidden.contains(&0) {
            return bad("agent.critic_hidden must be non-empty sizes > 0".into());
        }
        for (k, v) in [
            ("agent.actor_lr", a.actor_lr),
            ("agent.critic_lr", a.critic_lr),
            ("agent.final_layer_init", a.final_layer_init),
            ("agent.reward_scale", a.reward_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{k} = {v} must be finite and > 0"));
            }
        }
        if !(0.0..=1.0).contains(&a.gamma) {
            return bad(format!("agent.gamma = {} must be in [0, 1]", a.gamma));
        }
        if !(a.tau > 0.0 && a.tau <= 1.0) {
            return bad(format!("agent.tau = {} must be in (0, 1]", a.tau));
        }
        if a.batch_size == 0 || a.buffer_size < a.batch_size {
            return bad("agent.batch_size must be > 0 and <= agent.buffer_size".into());
        }
        let n = &self.noise;
        for (k, v) in [
            ("noise.sigma", Some(n.sigma)),
            ("noise.sigma_final", n.sigma_final),
            ("noise.theta", Some(n.theta)),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return bad(format!("{k} = {v} must be finite and >= 0"));
                }
            }
        }
        let t = &self.train;
        if t.updates_per_step == 0 {
            return bad("train.updates_per_step must be >= 1".into());
        }
        if t.eval_episodes == 0 {
            return bad("train.eval_episodes must be >= 1".into());
        }
        Ok(())
    }

    /// Noise scale at step `t`.
    pub fn sigma_at(&self, t: u64) -> f64 {
        let n = &self.noise;
        match n.sigma_final {
            Some(f) if n.decay_steps > 0 => {
                let frac = (t as f64 / n.decay_steps as f64).min(1.0);
                n.sigma + (f - n.sigma) * frac
            }
            Some(f) => f,
            None => n.sigma,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::from_toml("").unwrap();
        assert_eq!(c.agent.actor_hidden, vec![256, 256]);
        assert_eq!(c.agent.batch_size, 64);
        assert_eq!(c.agent.buffer_size, 1_000_000);
        assert_eq!(c.agent.actor_lr, 1e-5);
        assert_eq!(c.agent.critic_lr, 1e-3);
        assert_eq!(c.agent.tau, 0.001);
        assert_eq!(c.agent.gamma, 0.995);
        // Round trip through TOML.
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors() {
        let e = Config::from_toml("[agent]\nactor_rate = 1e-4\n").unwrap_err();
        assert!(e.to_string().contains("actor_rate"), "{e}");
        let e = Config::from_toml("[trian]\n").unwrap_err();
        assert!(e.to_string().contains("trian"), "{e}");
        let e = Config::from_toml("[agent]\ngamma = 1.5\n").unwrap_err();
        assert!(e.to_string().contains("agent.gamma"), "{e}");
        let e = Config::from_toml("[noise]\nkind = \"pink\"\n").unwrap_err();
        assert!(e.to_string().contains("pink"), "{e}");
    }

    #[test]
    fn noise_decays_linearly() {
        let c = Config::from_toml("[noise]\nsigma = 0.4\nsigma_final = 0.1\ndecay_steps = 100\n")
            .unwrap();
        assert!((c.sigma_at(0) - 0.4).abs() < 1e-12);
        assert!((c.sigma_at(50) - 0.25).abs() < 1e-12);
        assert!((c.sigma_at(1000) - 0.1).abs() < 1e-12);
    }
}
