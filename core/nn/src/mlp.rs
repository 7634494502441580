use crate::gemm::sgemm;
use nalgebra::{DMatrix, DVector};

/// Element-wise activation after a dense layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Relu,
    Tanh,
}

impl Activation {
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::Relu => x.max(0.0),
            Activation::Tanh => x.tanh(),
        }
    }
}

/// One dense layer: `y = act(x · weightᵀ + bias)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// `[out, in]` (PyTorch layout).
    pub weight: DMatrix<f32>,
    /// `[out]`.
    pub bias: DVector<f32>,
    pub activation: Activation,
}

impl Layer {
    pub fn n_in(&self) -> usize {
        self.weight.ncols()
    }
    pub fn n_out(&self) -> usize {
        self.weight.nrows()
    }
}

/// A multi-layer perceptron.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    pub layers: Vec<Layer>,
}

impl Mlp {
    pub fn n_inputs(&self) -> usize {
        self.layers.first().map_or(0, Layer::n_in)
    }

    pub fn n_outputs(&self) -> usize {
        self.layers.last().map_or(0, Layer::n_out)
    }

    /// Forward pass of a batch: `x` is row-major `[rows, n_inputs]`, returns row-major
    /// `[rows, n_outputs]`.
    pub fn forward_batch(&self, x: &[f32], rows: usize) -> Vec<f32> {
        debug_assert_eq!(x.len(), rows * self.n_inputs());
        let mut cur = x.to_vec();
        for layer in &self.layers {
            let (n_in, n_out) = (layer.n_in(), layer.n_out());
            let mut next = vec![0.0f32; rows * n_out];
            for r in 0..rows {
                next[r * n_out..(r + 1) * n_out].copy_from_slice(layer.bias.as_slice());
            }
            // next[rows, out] += cur[rows, in] · Wᵀ. `weight` is column-major [out, in], so its
            // storage is Wᵀ in row-major order.
            sgemm(rows, n_out, n_in, 1.0, &cur, false, layer.weight.as_slice(), false, 1.0, &mut next);
            if layer.activation != Activation::Identity {
                for v in next.iter_mut() {
                    *v = layer.activation.apply(*v);
                }
            }
            cur = next;
        }
        cur
    }

    /// Forward pass of one input.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        self.forward_batch(x, 1)
    }
}
