//! Dense feed-forward networks in f32 for the DDPG actor and critic, and the actor's forward
//! pass that the policy and explainer nodes run.
//!
//! Layout follows PyTorch: a layer holds `weight[out, in]` and `bias[out]` and computes
//! `y = act(x · weightᵀ + bias)`. Batches are row-major `[rows, features]` slices.

pub mod gemm;
mod mlp;

pub use mlp::{Activation, Layer, Mlp};
