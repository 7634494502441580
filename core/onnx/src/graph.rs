//! Evaluation of an ONNX graph with tract (pure Rust), batched: a graph input `[N, M]` with a
//! free batch axis takes whole blocks of rows at once, a fixed `[B, M]` takes blocks of B rows
//! (the last one padded), `[M]` one row per run. tract's own failures, panics included, become
//! errors at load time and NaN outputs afterwards (the callers check every output).

use crate::proto::Dim;
use rlshap_nn::ExternalNet;
use std::panic::{catch_unwind, AssertUnwindSafe};
use tract_onnx::pb;
use tract_onnx::prelude::*;

/// How the graph's input takes a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Batch {
    /// `[N, M]`, N free.
    Free,
    /// `[B, M]`.
    Fixed(usize),
    /// `[M]`.
    Single,
}

/// The graph's input space relative to the actor's normalized input.
#[derive(Debug, Clone, PartialEq)]
pub enum InputSpace {
    Normalized,
    /// Raw values `min + x · (max − min)`.
    Raw {
        min: Vec<f64>,
        span: Vec<f64>,
    },
}

/// A runnable ONNX graph of one input `[.., M]` and one output (one value per row).
pub struct TractNet {
    plan: TypedRunnableModel<TypedModel>,
    n_in: usize,
    batch: Batch,
    space: InputSpace,
    not_dense: String,
    digest: String,
}

impl std::fmt::Debug for TractNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TractNet")
            .field("n_in", &self.n_in)
            .field("batch", &self.batch)
            .field("not_dense", &self.not_dense)
            .field("digest", &self.digest)
            .finish()
    }
}

/// Rows per run for a free batch axis.
const BLOCK: usize = 256;

fn guarded<T>(what: &str, f: impl FnOnce() -> TractResult<T>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(format!("{what}: {}", chain_text(&e))),
        Err(_) => Err(format!(
            "{what}: the ONNX runtime (tract) failed on this graph"
        )),
    }
}

fn chain_text(e: &TractError) -> String {
    let parts: Vec<String> = e.chain().map(|c| c.to_string()).collect();
    parts.join(": ")
}

impl TractNet {
    /// Builds the runnable graph. `dims` is the input's declared shape (rank 1 or 2).
    pub fn new(
        proto: &pb::ModelProto,
        dims: &[Dim],
        n_in: usize,
        space: InputSpace,
        not_dense: String,
        digest: String,
    ) -> Result<TractNet, String> {
        let batch = match dims {
            [Dim::Fixed(_)] => Batch::Single,
            [Dim::Free(_), _] => Batch::Free,
            [Dim::Fixed(b), _] if *b > 0 => Batch::Fixed(*b),
            _ => {
                return Err(format!(
                    "the graph input has shape {}; expected [N, {n_in}] or [{n_in}]",
                    crate::proto::shape_text(dims)
                ))
            }
        };
        let plan = guarded("the ONNX runtime could not load the graph", || {
            let mut model = tract_onnx::onnx().model_for_proto_model(proto)?;
            let fact = match batch {
                Batch::Single => f32::fact([n_in]).into(),
                Batch::Fixed(b) => f32::fact([b, n_in]).into(),
                Batch::Free => {
                    let n = model.symbols.sym("N");
                    f32::fact(&[n.to_dim(), n_in.to_dim()]).into()
                }
            };
            model.set_input_fact(0, fact)?;
            model.into_optimized()?.into_runnable()
        })?;
        Ok(TractNet {
            plan,
            n_in,
            batch,
            space,
            not_dense,
            digest,
        })
    }

    /// Evaluates `rows` normalized inputs; `Err` on any failure or an output that is not one
    /// value per row.
    pub fn try_eval(&self, x: &[f64], rows: usize, out: &mut [f64]) -> Result<(), String> {
        let m = self.n_in;
        if x.len() < rows * m || out.len() < rows {
            return Err("batch buffers too small".into());
        }
        let block = match self.batch {
            Batch::Free => BLOCK,
            Batch::Fixed(b) => b,
            Batch::Single => 1,
        };
        let mut buf = vec![0.0f32; block * m];
        let mut r0 = 0;
        while r0 < rows {
            let r1 = (r0 + block).min(rows);
            let n = r1 - r0;
            let take = if self.batch == Batch::Free { n } else { block };
            buf[..take * m].fill(0.0);
            for (j, (b, v)) in buf.iter_mut().zip(&x[r0 * m..r1 * m]).enumerate() {
                *b = match &self.space {
                    InputSpace::Normalized => *v as f32,
                    InputSpace::Raw { min, span } => (min[j % m] + v * span[j % m]) as f32,
                };
            }
            let y = guarded("the ONNX runtime failed to evaluate the graph", || {
                let input = match self.batch {
                    Batch::Single => Tensor::from_shape(&[m], &buf[..m])?,
                    _ => Tensor::from_shape(&[take, m], &buf[..take * m])?,
                };
                let res = self.plan.run(tvec!(input.into()))?;
                let t = res.first().ok_or_else(|| {
                    tract_onnx::tract_core::internal::format_err!("the graph returned no output")
                })?;
                let t = t.cast_to::<f32>()?;
                Ok((t.shape().to_vec(), t.as_slice::<f32>()?.to_vec()))
            })?;
            let (shape, vals) = y;
            if vals.len() != take {
                return Err(format!(
                    "the graph output has shape {shape:?} for a batch of {take} states; expected one action per state ([{take}, 1] or [{take}])"
                ));
            }
            for (o, v) in out[r0..r1].iter_mut().zip(&vals) {
                *o = *v as f64;
            }
            r0 = r1;
        }
        Ok(())
    }
}

impl ExternalNet for TractNet {
    fn n_inputs(&self) -> usize {
        self.n_in
    }
    fn eval(&self, x: &[f64], rows: usize, out: &mut [f64]) {
        if self.try_eval(x, rows, out).is_err() {
            for o in out.iter_mut().take(rows) {
                *o = f64::NAN;
            }
        }
    }
    fn not_dense(&self) -> &str {
        &self.not_dense
    }
    fn digest(&self) -> &str {
        &self.digest
    }
}
