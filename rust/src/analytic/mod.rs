//! Exact solutions the integrators are checked against and build on.

pub mod lanes;
pub mod universal;

use rayon::prelude::*;

/// Propagates `n` states `(n, 6)` to each of `k` times, writing `(n, k, 6)` into `out`;
/// a state the solver fails on gets NaN rows. Returns how many states failed.
pub fn propagate_batch(gm: f64, y0: &[f64], t: &[f64], out: &mut [f64]) -> usize {
    let k = t.len();
    if k == 0 {
        return 0;
    }
    let solve = |(rows, y): (&mut [f64], &[f64])| -> usize {
        let r0 = [y[0], y[1], y[2]];
        let v0 = [y[3], y[4], y[5]];
        let mut failed = false;
        for (row, &ti) in rows.chunks_exact_mut(6).zip(t) {
            match universal::propagate(gm, r0, v0, ti) {
                Ok((r, v)) => {
                    row[..3].copy_from_slice(&r);
                    row[3..].copy_from_slice(&v);
                }
                Err(_) => {
                    row.fill(f64::NAN);
                    failed = true;
                }
            }
        }
        usize::from(failed)
    };
    // Our own pool, not rayon's global one: it survives a fork (see engine::pool).
    match crate::engine::pool::pool(None) {
        Ok(pool) => pool.install(|| {
            out.par_chunks_mut(6 * k)
                .zip(y0.par_chunks_exact(6))
                .map(solve)
                .sum()
        }),
        Err(_) => out
            .chunks_mut(6 * k)
            .zip(y0.chunks_exact(6))
            .map(solve)
            .sum(),
    }
}
