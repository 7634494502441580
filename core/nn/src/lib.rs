//! Dense feed-forward networks for the DDPG actor and critic, and the actor's forward pass
//! that the policy and explainer nodes run; generic over f32 and f64.
//!
//! Layout follows PyTorch: a layer holds `weight[out, in]` and `bias[out]` and computes
//! `y = act(x · weightᵀ + bias)`. Batches are row-major `[rows, features]` slices.

pub mod gemm;
mod mlp;
pub mod model;
mod scalar;
pub mod tensor_file;
mod train;

pub use mlp::{Activation, Layer, Mlp};
pub use model::{
    ActorModel, Background, ExternalNet, ModelError, ModelProblem, OnnxSource, WriteError,
};
pub use scalar::Scalar;
pub use tensor_file::TensorError;
pub use train::{Adam, Grads, Workspace};
