//! DDPG (Lillicrap et al. 2015) for the LongiControl environment, with the hyperparameters of
//! Dohmen et al. (2021) as defaults: configuration, replay buffer, exploration noise, agent,
//! training loop with checkpoints, evaluation and the model export.
//!
//! No ROS types, no wall clock in the learning logic, all randomness from seeded ChaCha8.
//!
//! ```
//! use rlshap_ddpg::{Config, Trainer};
//! let mut cfg = Config::from_toml("[agent]\nactor_hidden = [8]\ncritic_hidden = [8]\n").unwrap();
//! cfg.train.warmup_steps = 100;
//! let mut t = Trainer::new(cfg, 0);
//! for _ in 0..200 {
//!     t.step_once().unwrap();
//! }
//! assert_eq!(t.step, 200);
//! let r = t.evaluate();
//! assert_eq!(r.episodes.len(), 10);
//! ```

pub mod agent;
pub mod config;
pub mod eval;
pub mod noise;
pub mod replay;
pub mod trainer;

pub use agent::{Agent, UpdateStats};
pub use config::{Config, ConfigError, ExportChoice, NoiseKind};
pub use eval::{evaluate_random, evaluate_track, run_episode, EpisodeMetrics, EvalReport};
pub use trainer::{
    actor_policy, curve_csv, CheckpointProblem, CurvePoint, Event, HookError, TrainError, Trainer,
    OBS_DIM,
};
