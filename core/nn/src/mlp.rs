//! Dense networks: [`Layer`], [`Activation`] and [`Mlp`] with single and batched forward passes.

use crate::Scalar;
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
    pub fn apply<T: Scalar>(self, x: T) -> T {
        match self {
            Activation::Identity => x,
            Activation::Relu => {
                if x > T::zero() {
                    x
                } else {
                    T::zero()
                }
            }
            Activation::Tanh => x.tanh(),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
        }
    }

    /// The activation of a [`Activation::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        [Activation::Identity, Activation::Relu, Activation::Tanh]
            .into_iter()
            .find(|a| a.name() == name)
    }
}

/// One dense layer: `y = act(x · weightᵀ + bias)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer<T: Scalar = f32> {
    /// `[out, in]` (PyTorch layout). nalgebra stores it column-major, so the raw storage is
    /// `weightᵀ` in row-major order, which is what a row-major batch product needs.
    pub weight: DMatrix<T>,
    /// `[out]`.
    pub bias: DVector<T>,
    pub activation: Activation,
}

impl<T: Scalar> Layer<T> {
    pub fn n_in(&self) -> usize {
        self.weight.ncols()
    }
    pub fn n_out(&self) -> usize {
        self.weight.nrows()
    }

    /// `out[rows, n_out] = act(x[rows, n_in] · weightᵀ + bias)`.
    pub fn forward_into(&self, x: &[T], rows: usize, out: &mut [T]) {
        let n_out = self.n_out();
        T::gemm_bias(
            rows,
            n_out,
            self.n_in(),
            x,
            self.weight.as_slice(),
            self.bias.as_slice(),
            self.activation == Activation::Relu,
            out,
        );
        if self.activation == Activation::Tanh {
            for v in out[..rows * n_out].iter_mut() {
                *v = v.tanh();
            }
        }
    }

    /// The same layer in another precision.
    pub fn cast<U: Scalar>(&self) -> Layer<U> {
        Layer {
            weight: self.weight.map(|x| U::from_f64_lossy(x.to_f64())),
            bias: self.bias.map(|x| U::from_f64_lossy(x.to_f64())),
            activation: self.activation,
        }
    }
}

/// A multi-layer perceptron.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp<T: Scalar = f32> {
    pub layers: Vec<Layer<T>>,
}

impl<T: Scalar> Mlp<T> {
    pub fn n_inputs(&self) -> usize {
        self.layers.first().map_or(0, Layer::n_in)
    }

    pub fn n_outputs(&self) -> usize {
        self.layers.last().map_or(0, Layer::n_out)
    }

    /// Forward pass of a batch: `x` is row-major `[rows, n_inputs]`, returns row-major
    /// `[rows, n_outputs]`. Allocates; hot loops should keep their own buffers and call
    /// [`Layer::forward_into`].
    pub fn forward_batch(&self, x: &[T], rows: usize) -> Vec<T> {
        assert_eq!(x.len(), rows * self.n_inputs(), "input batch size");
        let mut cur = x.to_vec();
        for layer in &self.layers {
            let mut next = vec![T::zero(); rows * layer.n_out()];
            layer.forward_into(&cur, rows, &mut next);
            cur = next;
        }
        cur
    }

    /// Forward pass of one input.
    pub fn forward(&self, x: &[T]) -> Vec<T> {
        self.forward_batch(x, 1)
    }

    /// The same network in another precision.
    pub fn cast<U: Scalar>(&self) -> Mlp<U> {
        Mlp {
            layers: self.layers.iter().map(Layer::cast).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_matches_hand_computation() {
        // 2 -> 2 (relu) -> 1 (tanh)
        let l1 = Layer {
            weight: DMatrix::from_row_slice(2, 2, &[1.0, -1.0, 0.5, 2.0]),
            bias: DVector::from_vec(vec![0.0, -1.0]),
            activation: Activation::Relu,
        };
        let l2 = Layer {
            weight: DMatrix::from_row_slice(1, 2, &[1.0, 0.25]),
            bias: DVector::from_vec(vec![0.1]),
            activation: Activation::Tanh,
        };
        let net: Mlp<f64> = Mlp {
            layers: vec![l1, l2],
        };
        let x = [2.0, 1.0, 0.0, 3.0];
        let y = net.forward_batch(&x, 2);
        // row 0: h = relu([1, 2]) = [1, 2]; y = tanh(1 + 0.5 + 0.1)
        assert!((y[0] - 1.6f64.tanh()).abs() < 1e-15);
        // row 1: h = relu([-3, 5]) = [0, 5]; y = tanh(1.25 + 0.1)
        assert!((y[1] - 1.35f64.tanh()).abs() < 1e-15);
        let yf = net.cast::<f32>().forward_batch(&[2.0, 1.0, 0.0, 3.0], 2);
        assert!((yf[1] as f64 - y[1]).abs() < 1e-6);
    }
}
