//! The game of any [`Model`] ([`ModelGame`]): hybrid rows `(x_S, b_rest)` built explicitly and
//! evaluated in blocks.

use super::blocks::{accumulate, eval_blocks};
use super::check::check_background;
use super::{Game, Hybrid, Model, DEFAULT_BLOCK_ROWS};
use crate::{BackgroundSet, ShapError};

/// The game of any [`Model`]: builds the hybrid rows `(x_S, b_rest)` and evaluates them in
/// blocks.
pub struct ModelGame<M: Model> {
    model: M,
    bg: BackgroundSet,
    f_bg: Vec<f64>,
    v_empty: f64,
    block_rows: usize,
}

impl<M: Model> ModelGame<M> {
    pub fn new(model: M, bg: &BackgroundSet) -> Result<Self, ShapError> {
        if model.n_inputs() == 0 {
            return Err(ShapError::BadNetwork("takes no inputs".into()));
        }
        check_background(bg, model.n_inputs())?;
        let mut f_bg = vec![0.0; bg.len()];
        model.eval_batch(bg.rows(), bg.len(), &mut f_bg);
        let v_empty = f_bg.iter().zip(bg.weights()).map(|(f, w)| f * w).sum();
        Ok(ModelGame {
            model,
            bg: bg.clone(),
            f_bg,
            v_empty,
            block_rows: DEFAULT_BLOCK_ROWS,
        })
    }

    pub fn model(&self) -> &M {
        &self.model
    }
}

impl<M: Model> Game for ModelGame<M> {
    fn n_features(&self) -> usize {
        self.model.n_inputs()
    }
    fn background(&self) -> &BackgroundSet {
        &self.bg
    }
    fn value_full(&self, x: &[f64]) -> f64 {
        let mut out = [0.0];
        self.model.eval_batch(x, 1, &mut out);
        out[0]
    }
    fn value_empty(&self) -> f64 {
        self.v_empty
    }
    fn background_values(&self) -> &[f64] {
        &self.f_bg
    }
    fn eval_hybrids(
        &self,
        x: &[f64],
        features: &[usize],
        rows: &[Hybrid],
        parallel: bool,
    ) -> Vec<f64> {
        let m = self.model.n_inputs();
        let br = self.block_rows;
        eval_blocks(
            rows.len(),
            br,
            parallel,
            || vec![0.0; br * m],
            |buf, r0, r1, out| {
                for (h, row) in rows[r0..r1].iter().zip(buf.chunks_exact_mut(m)) {
                    fill_row(row, x, self.bg.row(h.k as usize), features, h.keep);
                }
                self.model.eval_batch(&buf[..(r1 - r0) * m], r1 - r0, out);
            },
        )
    }
    fn values(&self, x: &[f64], features: &[usize], masks: &[u64], parallel: bool) -> Vec<f64> {
        let m = self.model.n_inputs();
        let k = self.bg.len();
        let br = self.block_rows;
        accumulate(
            masks.len(),
            self.bg.weights(),
            br,
            parallel,
            || vec![0.0; br * m],
            |rows, r0, r1, out| {
                for (r, row) in (r0..r1).zip(rows.chunks_exact_mut(m)) {
                    let (mi, kb) = (r / k, r % k);
                    fill_row(row, self.bg.row(kb), x, features, masks[mi]);
                }
                self.model.eval_batch(&rows[..(r1 - r0) * m], r1 - r0, out);
            },
        )
    }
}

/// `row = base` with the features of `mask` (bit `j` = `features[j]`) taken from `other`.
fn fill_row(row: &mut [f64], base: &[f64], other: &[f64], features: &[usize], mask: u64) {
    row.copy_from_slice(base);
    let mut bits = mask;
    while bits != 0 {
        let i = features[bits.trailing_zeros() as usize];
        bits &= bits - 1;
        row[i] = other[i];
    }
}
