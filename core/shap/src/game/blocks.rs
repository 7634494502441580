//! Block drivers shared by the games: rows evaluated in cache-sized blocks, serially or over
//! the rayon pool, with results identical either way.

use rayon::prelude::*;

/// Runs `eval` over the rows `(mask m, background row k)`, index `m·K + k`, in blocks of
/// `block_rows`, and returns `v[m] = Σ_k w_k out(m, k)`. The per-block partial sums are added in
/// block order, so the serial and the parallel result are bit-identical.
pub(crate) fn accumulate<S, I, E>(
    n_masks: usize,
    weights: &[f64],
    block_rows: usize,
    parallel: bool,
    init: I,
    eval: E,
) -> Vec<f64>
where
    S: Send,
    I: Fn() -> S + Sync,
    E: Fn(&mut S, usize, usize, &mut [f64]) + Sync,
{
    let k = weights.len();
    let total = n_masks * k;
    let block_rows = block_rows.max(1);
    let n_blocks = total.div_ceil(block_rows);
    let block = |scratch: &mut (S, Vec<f64>), b: usize| -> (usize, Vec<f64>) {
        let r0 = b * block_rows;
        let r1 = total.min(r0 + block_rows);
        let (s, out) = scratch;
        out.resize(block_rows, 0.0);
        eval(s, r0, r1, &mut out[..r1 - r0]);
        let m0 = r0 / k;
        let mut part = vec![0.0; (r1 - 1) / k - m0 + 1];
        for (r, o) in (r0..r1).zip(out.iter()) {
            part[r / k - m0] += weights[r % k] * o;
        }
        (m0, part)
    };
    let parts: Vec<(usize, Vec<f64>)> = if parallel {
        (0..n_blocks)
            .into_par_iter()
            .map_init(|| (init(), Vec::new()), block)
            .collect()
    } else {
        let mut scratch = (init(), Vec::new());
        (0..n_blocks).map(|b| block(&mut scratch, b)).collect()
    };
    let mut v = vec![0.0; n_masks];
    for (m0, part) in parts {
        for (j, p) in part.into_iter().enumerate() {
            v[m0 + j] += p;
        }
    }
    v
}

/// Runs `eval` over rows `0..n` in blocks of `block_rows` (`eval(scratch, r0, r1, out)`) and
/// returns every row's output in order; the parallel and the serial result are identical.
pub(crate) fn eval_blocks<S, I, E>(
    n: usize,
    block_rows: usize,
    parallel: bool,
    init: I,
    eval: E,
) -> Vec<f64>
where
    S: Send,
    I: Fn() -> S + Sync,
    E: Fn(&mut S, usize, usize, &mut [f64]) + Sync,
{
    let block_rows = block_rows.max(1);
    let mut out = vec![0.0; n];
    if parallel {
        out.par_chunks_mut(block_rows)
            .enumerate()
            .for_each_init(&init, |s, (b, o)| {
                let r0 = b * block_rows;
                eval(s, r0, r0 + o.len(), o);
            });
    } else {
        let mut s = init();
        for (b, o) in out.chunks_mut(block_rows).enumerate() {
            let r0 = b * block_rows;
            eval(&mut s, r0, r0 + o.len(), o);
        }
    }
    out
}
