//! Exact solutions the integrators are checked against and build on.

pub mod dd;
pub mod lanes;
pub mod universal;

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::engine::{simd_level, SimdLevel};
use crate::lanes::{add_pair_rounded, Lanes};
use lanes::{
    kepler_drift_into, ExactProduct, FusedProduct, LaneIncrements, LaneStatus, SplitProduct,
};

/// (state, time) pairs solved side by side: one block of the lane solver. Measured at
/// P/10 (ns per pair, one thread, AVX-512 / AVX2): 4 lanes 97 / 81, 8 lanes 67 / 64,
/// 16 lanes 61 / 60; wider blocks wait longer for their slowest lane.
const BLOCK: usize = 16;
/// Pairs below which a call runs on the calling thread: handing work to the pool costs a
/// thread wake-up (measured up to milliseconds on a loaded machine), worth it only when
/// the other threads have that much work to share.
const PARALLEL_PAIRS: usize = 16 * 1024;

/// What [`propagate_batch`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Propagated {
    /// Every row written; the rows where a state failed (r = 0 on the way, or the
    /// solver's failure; `failed` states) are NaN, as are those of the states holding a
    /// NaN (a stopped orbit's).
    Done { failed: usize },
    /// Nothing written: the flat index (into `y0`) of the first infinite value of a state
    /// that holds no NaN.
    Infinite { index: usize },
}

/// Propagates `n` states `(n, 6)` to each of `k` times, writing `(n, k, 6)` into `out`:
/// every value of it when `Done`, so it need not be initialised.
///
/// NaN in, NaN out: a state holding a NaN gets NaN rows and is not a failure. Infinite
/// values are refused before any work. Otherwise each (state, time) pair is one lane of
/// the lane solver, so one state at many times fills the lanes as well as many states at
/// one time, and a pair's row is one plain drift step of the `kepler` method over that
/// time, bit for bit, whatever its block, neighbours, SIMD level or thread count.
/// Runs on `threads` threads (None: the default count).
pub fn propagate_batch(
    gm: f64,
    y0: &[f64],
    t: &[f64],
    out: &mut [MaybeUninit<f64>],
    threads: Option<usize>,
) -> Propagated {
    if let Some(index) = first_infinite(y0) {
        return Propagated::Infinite { index };
    }
    let k = t.len();
    let pairs = out.len() / 6;
    if k == 0 || pairs == 0 {
        return Propagated::Done { failed: 0 };
    }
    let level = simd_level();
    // One buffer of increments per thread, written whole by every block.
    let buffer = || LaneIncrements {
        hi: [[0.0; BLOCK]; 6],
        lo: [[0.0; BLOCK]; 6],
    };
    let solve = |inc: &mut LaneIncrements<BLOCK>, (b, rows): (usize, &mut [MaybeUninit<f64>])| {
        solve_block(level, gm, y0, t, b * BLOCK, rows, inc)
    };
    let parallel =
        pairs >= PARALLEL_PAIRS && threads.unwrap_or_else(crate::engine::pool::default_threads) > 1;
    // Our own pool, not rayon's global one: it survives a fork (see engine::pool).
    let pool = if parallel {
        crate::engine::pool::pool(threads).ok()
    } else {
        None
    };
    let mut failed_states: Vec<usize> = match pool {
        Some(pool) => pool.install(|| {
            out.par_chunks_mut(6 * BLOCK)
                .enumerate()
                .map_init(buffer, solve)
                .flat_map_iter(|failed| failed)
                .collect()
        }),
        None => {
            let mut inc = buffer();
            out.chunks_mut(6 * BLOCK)
                .enumerate()
                .flat_map(|block| solve(&mut inc, block))
                .collect()
        }
    };
    // A state may fail at several of its times: count it once.
    failed_states.dedup();
    Propagated::Done {
        failed: failed_states.len(),
    }
}

/// The flat index of the first infinite value in a row of six that holds no NaN.
fn first_infinite(y0: &[f64]) -> Option<usize> {
    // Almost always every value is finite: one branch-free pass over all of them (it
    // runs on whole vectors) before the row-by-row search.
    if y0.iter().fold(true, |all, x| all & x.is_finite()) {
        return None;
    }
    y0.chunks(6).enumerate().find_map(|(i, row)| {
        if row.iter().any(|x| x.is_nan()) {
            return None;
        }
        row.iter().position(|x| x.is_infinite()).map(|j| 6 * i + j)
    })
}

fn solve_block(
    level: SimdLevel,
    gm: f64,
    y: &[f64],
    t: &[f64],
    first: usize,
    rows: &mut [MaybeUninit<f64>],
    inc: &mut LaneIncrements<BLOCK>,
) -> Vec<usize> {
    // The increments' exact products by fused multiply-adds where the CPU has them: the
    // same bits as Dekker's split, in 2 operations instead of 17 (14 products a lane).
    #[cfg(target_arch = "x86_64")]
    match level {
        // SAFETY: the CPU was checked for the instructions each variant enables.
        SimdLevel::Avx512 => return unsafe { solve_block_avx512(gm, y, t, first, rows, inc) },
        SimdLevel::Avx2 if std::arch::is_x86_feature_detected!("fma") => {
            return unsafe { solve_block_avx2_fma(gm, y, t, first, rows, inc) }
        }
        SimdLevel::Avx2 => return unsafe { solve_block_avx2(gm, y, t, first, rows, inc) },
        SimdLevel::Baseline => {}
    }
    let _ = level;
    solve_block_generic::<SplitProduct>(gm, y, t, first, rows, inc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn solve_block_avx512(
    gm: f64,
    y: &[f64],
    t: &[f64],
    first: usize,
    rows: &mut [MaybeUninit<f64>],
    inc: &mut LaneIncrements<BLOCK>,
) -> Vec<usize> {
    solve_block_generic::<FusedProduct>(gm, y, t, first, rows, inc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn solve_block_avx2_fma(
    gm: f64,
    y: &[f64],
    t: &[f64],
    first: usize,
    rows: &mut [MaybeUninit<f64>],
    inc: &mut LaneIncrements<BLOCK>,
) -> Vec<usize> {
    solve_block_generic::<FusedProduct>(gm, y, t, first, rows, inc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_block_avx2(
    gm: f64,
    y: &[f64],
    t: &[f64],
    first: usize,
    rows: &mut [MaybeUninit<f64>],
    inc: &mut LaneIncrements<BLOCK>,
) -> Vec<usize> {
    solve_block_generic::<SplitProduct>(gm, y, t, first, rows, inc)
}

/// The pairs `first..first + rows.len() / 6` (pair `p` is state `p / k` at time `p % k`)
/// into `rows`; returns the states that failed (ascending, possibly repeated).
#[inline(always)]
fn solve_block_generic<P: ExactProduct>(
    gm: f64,
    y: &[f64],
    t: &[f64],
    first: usize,
    rows: &mut [MaybeUninit<f64>],
    inc: &mut LaneIncrements<BLOCK>,
) -> Vec<usize> {
    let k = t.len();
    let n = rows.len() / 6;
    let mut r = [[0.0; BLOCK]; 3];
    let mut v = [[0.0; BLOCK]; 3];
    let mut h: Lanes<BLOCK> = [0.0; BLOCK];
    let mut nan_state = [false; BLOCK];
    let mut pair_state = [0; BLOCK];
    let (mut state, mut time) = (first / k, first % k);
    for l in 0..BLOCK {
        pair_state[l] = state;
        let row = &y[6 * state..6 * state + 6];
        nan_state[l] = row.iter().any(|x| x.is_nan());
        if nan_state[l] {
            // A circular orbit for a tenth of its period: regular for any gm.
            (r[0][l], v[1][l], h[l]) = (1.0, gm.sqrt(), 0.6 / gm.sqrt());
        } else {
            for i in 0..3 {
                r[i][l] = row[i];
                v[i][l] = row[3 + i];
            }
            h[l] = t[time];
        }
        // Padding lanes repeat the last pair: as regular as it is.
        if l + 1 < n {
            time += 1;
            if time == k {
                (state, time) = (state + 1, 0);
            }
        }
    }
    let zero = [[0.0; BLOCK]; 3];
    // No pericentre test: propagation has no collision to check.
    let flow = kepler_drift_into::<P, BLOCK>(gm, &h, &r, &v, &zero, &zero, false, inc);
    // The sums of a plain drift step of the integrators, lane by lane on whole vectors.
    let mut sums = [[0.0; BLOCK]; 6];
    for (k, sum) in sums.iter_mut().enumerate() {
        let x = if k < 3 { &r[k] } else { &v[k - 3] };
        for l in 0..BLOCK {
            sum[l] = add_pair_rounded(x[l], inc.hi[k][l], inc.lo[k][l]);
        }
    }
    let mut failed = Vec::new();
    for l in 0..n {
        let mut row: [f64; 6] = std::array::from_fn(|k| sums[k][l]);
        if nan_state[l] {
            row = [f64::NAN; 6];
        } else if matches!(flow.status[l], LaneStatus::Failed(_))
            || !row.iter().all(|x| x.is_finite())
        {
            row = [f64::NAN; 6];
            failed.push(pair_state[l]);
        }
        for (out, x) in rows[6 * l..6 * l + 6].iter_mut().zip(row) {
            out.write(x);
        }
    }
    failed
}

/// How the lane solver solved state `i` of `y` `(n, 6)` over its own time `t[i]`: its
/// Laguerre–Conway corrections, and whether the lane was handed to the scalar solver
/// (its corrections are then added; a failed lane counts `u32::MAX`). For the drift
/// workload's counts per regime; no state is written.
pub fn solver_iterations(gm: f64, y: &[f64], t: &[f64]) -> Vec<(u32, bool)> {
    let n = t.len().min(y.len() / 6);
    let mut out = Vec::with_capacity(n);
    for first in (0..n).step_by(BLOCK) {
        let mut r = [[0.0; BLOCK]; 3];
        let mut v = [[0.0; BLOCK]; 3];
        let mut h: Lanes<BLOCK> = [0.0; BLOCK];
        for l in 0..BLOCK {
            // Padding lanes repeat the last pair.
            let p = (first + l).min(n - 1);
            for i in 0..3 {
                r[i][l] = y[6 * p + i];
                v[i][l] = y[6 * p + 3 + i];
            }
            h[l] = t[p];
        }
        let flow = lanes::kepler_flow_times(gm, &h, &r, &v);
        for status in flow.status.iter().take(n - first) {
            out.push(match *status {
                LaneStatus::Lanes { iterations } => (iterations, false),
                LaneStatus::Scalar { iterations } => (iterations, true),
                LaneStatus::Failed(_) => (u32::MAX, true),
            });
        }
    }
    out
}
