//! Kepler's equation for `L` orbits at once: the lane-parallel form of the universal-variable
//! solver of [`super::universal`], for the exact Kepler drift of the integrators and for
//! `propagate_kepler`.
//!
//! All lanes of a block iterate together. Every statement is a loop over the lanes of
//! correctly rounded IEEE operations (`+ - * /`, `sqrt`, selects; Rust never contracts
//! into FMA), so the compiler vectorises it and a lane's bits do not depend on the SIMD
//! level, its block, or its neighbours: a lane that has converged is frozen by its mask
//! while the others go on, and the block stops iterating once every lane is done.
//!
//! The formulation is `universal`'s (Stiefel–Scheifele G-functions, Wisdom & Hernandez
//! 2015), written in the physical units of the state, with `beta = 2 gm/r0 - v0²`,
//! `eta = r0·v0`, `zeta = gm - beta r0`:
//!
//! ```text
//!   F(s)  = r0 s + eta G2 + zeta G3 - h          F' = r = r0 + eta G1 + zeta G2
//!   f - 1 = -gm G2 / r0     g = r0 G1 + eta G2     fdot = -gm G1 / (r0 r)     gdot - 1 = -gm G2 / r
//! ```
//!
//! * G-functions without a branch: the Stumpff series (12 terms, Estrin) at `z/4^k`,
//!   `k = 1, 2` chosen per lane so the series argument stays within `|z| <= 2.5`, then
//!   `k` duplications `G1(2u) = 2 G0 G1`, `G2(2u) = 2 G1²`, `G3(2u) = 2 (G3 + G1 G2)`,
//!   each a product or a sum of like-signed terms, so nothing cancels; no libm call.
//!   This covers `|beta| s² <= 40`: every bound drift of at most half a period
//!   (`|E - E0| <= pi + 2e`) and hyperbolic arcs up to `|H - H0| ~ 6.3`.
//! * Guess: the 5th-order series reversion of Kepler's equation up to a mean-anomaly
//!   travel of a radian, else `universal`'s regime starters (Danby's in the eccentric or hyperbolic anomaly, the
//!   parabolic cubic). A warm start from the lane's previous solution was measured and
//!   dropped: the anomaly a drift spans changes at first order along an eccentric orbit,
//!   so the last solution is a worse guess than the starters, which use the whole state
//!   (mean Laguerre–Conway corrections at e in [0, 0.7], warm vs starters: 2.23 vs 2.08
//!   at dt = P/10, 4.50 vs 3.79 at P/2; 1 either way at P/137.3).
//! * Correction: Laguerre–Conway (n = 5) inside a bracket that every evaluation shrinks
//!   (bisection when a step leaves it), stopped when the error the last step leaves,
//!   `K ds³`, is below round-off; the G-functions are then evaluated at the root.
//! * `r` at the end is formed as `r0 + eta G1 + zeta G2` only when that sum does not
//!   cancel; towards a pericentre (`r` well below `r0`) it is the norm of the new position
//!   formed from the exact increments, which keeps its own rounding floor (see
//!   `accurate_radius`).
//! * The increments the integrators add, `(f-1) r0 + g v0` and `fdot r0 + (gdot-1) v0`,
//!   come from [`kepler_drift`] as double-double pairs formed from the compensated state:
//!   their rounding in plain doubles was the largest part of the drift's energy error
//!   (see there).
//! * A bound drift longer than half a period is first reduced modulo the period, exactly
//!   but for the period's own rounding (`reduce_bound_times`), so drifts and
//!   `propagate_kepler` over many periods stay in the lane form.
//! * A lane outside the range this form covers (a far hyperbolic arc, a hyperbolic arc
//!   that starts far out inbound, a scale that would under- or overflow, a radial plunge
//!   to `r = 0`), or one not converged within
//!   `MAX_ITER`, is handed to the scalar `universal` solver alone, with its time as
//!   given; it has a far-hyperbolic form and bisection, and reports the lane's own error.

#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::f64::consts::{PI, TAU};

use super::dd::{fast_two_sum, two_prod, two_sum, Dd};
use super::universal::{self, LagrangeCoefficients, SolverError};
use crate::lanes::Lanes;

/// Laguerre–Conway corrections a lane may take before it is handed to the scalar solver.
pub const MAX_ITER: u32 = 8;
/// The largest `|beta| s²` the duplications reach: the series at `z/16` stays in its range.
const Z_MAX: f64 = 40.0;
const Z_SERIES: f64 = 2.5;
/// The mean-anomaly travel up to which the series reversion is the guess of an ellipse
/// with e² below `SERIES_E2` (near-parabolic arcs of small travel can still be long).
const SERIES_TRAVEL: f64 = 1.0;
const SERIES_E2: f64 = 0.998;
/// The ratio of Kepler's equation's terms to the time beyond which a lane's increments
/// are formed in double-double throughout (`dd_increments`).
const CANCELLATION: f64 = 4.0;
/// The scale window in which no intermediate can under- or overflow (checked per lane).
const SCALE_MIN: f64 = 1e-100;
const SCALE_MAX: f64 = 1e100;

/// How the increments' error-free products `a b = p + e` (`p` the rounded product) are
/// formed. `e` is exact either way wherever the lane form runs (no product under- or
/// overflows there), so both give the same bits and the choice is one of speed.
pub trait ExactProduct {
    fn two_prod(a: f64, b: f64) -> (f64, f64);
}

/// Dekker's split product (`dd::two_prod`): correctly rounded `+ - *` only, about 17
/// operations; for every kernel.
pub struct SplitProduct;

/// `e = fma(a, b, -p)`: two operations, for kernels compiled with FMA (elsewhere a fused
/// multiply-add is a library call).
pub struct FusedProduct;

impl ExactProduct for SplitProduct {
    #[inline(always)]
    fn two_prod(a: f64, b: f64) -> (f64, f64) {
        two_prod(a, b)
    }
}

impl ExactProduct for FusedProduct {
    #[inline(always)]
    fn two_prod(a: f64, b: f64) -> (f64, f64) {
        let p = a * b;
        (p, a.mul_add(b, -p))
    }
}

/// `Dd::mul`, `Dd::mul_f` and `Dd::prod` with the products of `P`.
#[inline(always)]
fn dd_mul<P: ExactProduct>(a: Dd, b: Dd) -> Dd {
    let (p, e) = P::two_prod(a.hi, b.hi);
    let (hi, lo) = fast_two_sum(p, e + (a.hi * b.lo + a.lo * b.hi));
    Dd { hi, lo }
}

#[inline(always)]
fn dd_mul_f<P: ExactProduct>(a: Dd, b: f64) -> Dd {
    let (p, e) = P::two_prod(a.hi, b);
    let (hi, lo) = fast_two_sum(p, e + a.lo * b);
    Dd { hi, lo }
}

#[inline(always)]
fn dd_prod<P: ExactProduct>(a: f64, b: f64) -> Dd {
    let (hi, lo) = P::two_prod(a, b);
    Dd { hi, lo }
}

/// How a lane's drift was solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaneStatus {
    /// By the lane-parallel iteration, after `iterations` evaluations.
    Lanes { iterations: u32 },
    /// By the scalar solver (outside the lane form's range, or not converged in time).
    Scalar { iterations: u32 },
    /// Not at all: the scalar solver's error.
    Failed(SolverError),
}

/// The Kepler flow over `h` of every lane, as Lagrange coefficients and what the caller
/// needs around them.
#[derive(Clone, Copy, Debug)]
pub struct LaneFlow<const L: usize> {
    pub f_minus_1: Lanes<L>,
    pub g: Lanes<L>,
    pub fdot: Lanes<L>,
    pub gdot_minus_1: Lanes<L>,
    /// The squared pericentre distance if the drift passed a pericentre, else infinity.
    pub pericentre_r2: Lanes<L>,
    pub status: [LaneStatus; L],
}

#[inline(always)]
fn lanes<const L: usize>(f: impl FnMut(usize) -> f64) -> Lanes<L> {
    std::array::from_fn(f)
}

/// `c2(z)` and `c3(z)` by their Taylor series (Estrin, 12 terms), `|z| <= 2.5`.
#[inline(always)]
fn stumpff_series(z: f64) -> (f64, f64) {
    universal::stumpff_c2_c3_series(z)
}

/// `[G0, G1, G2, G3](s)` for every lane, `|beta s²| <= Z_MAX`: the series at `u = s/2`
/// (or `s/4`), then one (or two) duplications. Even a short arc is duplicated once: the
/// series' own `G1 = s (1 - z c3)`, `G2 = s² c2` carry a round-off whose effect on the
/// energy does not average away (measured: a per-step mean of 0.04 of its spread at
/// dt = P/10), while `G1 = 2 G0(u) G1(u)`, `G2 = 2 G1(u)²` do not (mean within noise).
#[inline(always)]
fn g_functions<const L: usize>(beta: &Lanes<L>, s: &Lanes<L>) -> [Lanes<L>; 4] {
    let mut g = [[0.0; L]; 4];
    for l in 0..L {
        let z = beta[l] * (s[l] * s[l]);
        // Two duplications beyond |z| = 10; the scalings by 1/4, 1/16, 1/2, 1/4 are exact.
        let twice = z.abs() > 4.0 * Z_SERIES;
        let (zk, u) = if twice {
            (z * (1.0 / 16.0), s[l] * 0.25)
        } else {
            (z * 0.25, s[l] * 0.5)
        };
        let (c2, c3) = stumpff_series(zk);
        let u2 = u * u;
        let (mut g0, mut g1, mut g2, mut g3) = duplicate(
            beta[l],
            1.0 - zk * c2,
            u * (1.0 - zk * c3),
            u2 * c2,
            u2 * u * c3,
        );
        let (e0, e1, e2, e3) = duplicate(beta[l], g0, g1, g2, g3);
        if twice {
            (g0, g1, g2, g3) = (e0, e1, e2, e3);
        }
        g[0][l] = g0;
        g[1][l] = g1;
        g[2][l] = g2;
        g[3][l] = g3;
    }
    g
}

/// The G-functions at `2u` from those at `u` (addition theorems of sin/cos of `x = sqrt(beta) u`).
#[inline(always)]
fn duplicate(beta: f64, g0: f64, g1: f64, g2: f64, g3: f64) -> (f64, f64, f64, f64) {
    let g2d = 2.0 * (g1 * g1);
    (1.0 - beta * g2d, 2.0 * (g0 * g1), g2d, 2.0 * (g3 + g1 * g2))
}

/// The 5th-order series reversion of Kepler's equation in `y = h / r0`, and whether the
/// arc is short enough for it (`universal::starter`'s test, in the state's units).
#[inline(always)]
fn series_guess(r0: f64, eta: f64, zeta: f64, beta: f64, y: f64) -> (f64, bool) {
    let t2 = 0.5 * eta * y / r0;
    let t3 = zeta * (1.0 / 6.0) * (y * y) / r0;
    let t4 = -beta * (y * y) * t2 * (1.0 / 12.0);
    let t5 = -beta * (y * y) * t3 * (1.0 / 20.0);
    let b2 = -t2;
    let b3 = 2.0 * t2 * t2 - t3;
    let b4 = -5.0 * t2 * t2 * t2 + 5.0 * t2 * t3 - t4;
    let b5 = 14.0 * t2 * t2 * t2 * t2 - 21.0 * t2 * t2 * t3 + 6.0 * t2 * t4 + 3.0 * t3 * t3 - t5;
    let short = b2.abs() < 0.15 && b3.abs() < 0.02 && b4.abs() < 3e-3 && b5.abs() < 5e-4;
    (y * (1.0 + (b2 + (b3 + (b4 + b5)))), short)
}

/// The guess beyond a short arc: `universal`'s regime starters in its units (`|r0| = 1`,
/// `gm = 1`), time reversed for `h < 0`. Scalar (it takes logarithms and an arctangent):
/// run only for the lanes that need it.
#[inline(never)]
fn regime_guess(gm: f64, r0: f64, eta: f64, vv: f64, h: f64) -> f64 {
    let vc2 = gm / r0;
    let time_unit = r0 / vc2.sqrt();
    let sgn = if h < 0.0 { -1.0 } else { 1.0 };
    let eta_u = sgn * eta / (r0 * vc2.sqrt());
    let vv_u = vv / vc2;
    let beta_u = 2.0 - vv_u;
    let tau = h.abs() / time_unit;
    let su = universal::cold_starter(eta_u, vv_u - 1.0, beta_u, tau);
    // s in the state's units: s_u * time_unit / r0.
    sgn * su * (time_unit / r0)
}

/// The Kepler flow over `h` (the same for every lane) of `L` states `(r0, v0)`.
#[inline(always)]
pub fn kepler_flow<const L: usize>(
    gm: f64,
    h: f64,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
) -> LaneFlow<L> {
    kepler_flow_times(gm, &[h; L], r, v)
}

/// As [`kepler_flow`], with a time per lane. Inlined, so that it is compiled with the
/// vector instructions of its caller's kernel.
#[inline(always)]
pub fn kepler_flow_times<const L: usize>(
    gm: f64,
    h: &Lanes<L>,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
) -> LaneFlow<L> {
    let (mut flow, roots) = solve(gm, h, r, v, true);
    for l in 0..L {
        if matches!(flow.status[l], LaneStatus::Lanes { .. }) {
            flow.fdot[l] = -gm * roots.g[1][l] / (roots.r0[l] * roots.r[l]);
        }
    }
    flow
}

/// What the lane iteration leaves for the increments: the root and the orbit's constants.
struct Roots<const L: usize> {
    s: Lanes<L>,
    r0: Lanes<L>,
    eta: Lanes<L>,
    beta: Lanes<L>,
    zeta: Lanes<L>,
    g: [Lanes<L>; 4],
    r_end: Lanes<L>,
    /// The radius the coefficients take: `r_end`, or the accurate one towards a pericentre.
    r: Lanes<L>,
    /// The time the root solves for: the given one less the whole periods removed.
    h: Lanes<L>,
}

/// The lane iteration and the coefficients but `fdot` of lanes it solved (zero there;
/// the scalar solver's lanes have theirs): each caller forms it as it needs it.
#[inline(always)]
fn solve<const L: usize>(
    gm: f64,
    h: &Lanes<L>,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
    pericentre: bool,
) -> (LaneFlow<L>, Roots<L>) {
    let r0: Lanes<L> =
        lanes(|l| (r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l]).sqrt());
    let eta: Lanes<L> = lanes(|l| r[0][l] * v[0][l] + r[1][l] * v[1][l] + r[2][l] * v[2][l]);
    let vv: Lanes<L> = lanes(|l| v[0][l] * v[0][l] + v[1][l] * v[1][l] + v[2][l] * v[2][l]);
    let beta: Lanes<L> = lanes(|l| 2.0 * gm / r0[l] - vv[l]);
    let zeta: Lanes<L> = lanes(|l| gm - beta[l] * r0[l]);
    // A bound lane's time modulo its period: the lane form covers half a period. The
    // scalar solver, should a lane need it, takes the time as given.
    let h_given = h;
    let sqrt_abs_beta: Lanes<L> = lanes(|l| beta[l].abs().sqrt());
    // Mean motion (its hyperbolic analogue when beta < 0), |beta|^(3/2) / gm, times |h|:
    // only compared with bounds, so a reciprocal of gm does instead of a division per lane.
    let inv_gm = 1.0 / gm;
    let travel_over = |h: &Lanes<L>| -> Lanes<L> {
        lanes(|l| beta[l].abs() * sqrt_abs_beta[l] * inv_gm * h[l].abs())
    };
    let travel_given = travel_over(h);
    // travel = 2π |h| / P on an ellipse: below 0.99 π (a rounding margin) no lane has a
    // whole period to remove, and the block skips the period's square root and divisions.
    let (h_reduced, periods, travel) = if travel_given.iter().any(|&t| t > 0.99 * PI) {
        let (h_reduced, periods) = reduce_bound_times(gm, h, &beta);
        let travel = travel_over(&h_reduced);
        (h_reduced, periods, travel)
    } else {
        (*h, [0.0; L], travel_given)
    };
    let h = &h_reduced;
    let y: Lanes<L> = lanes(|l| h[l] / r0[l]);

    // Lanes the lane form covers: finite, in the scale window, about half a period at most
    // (then |E - E0| <= 1.01 pi + 2e, and |beta| s² <= Z_MAX).
    let mut active = [false; L];
    for l in 0..L {
        // v² r0 / gm and h / (r0 / sqrt(gm / r0)) (squared: h y gm / r0²) in the window,
        // without a division or a square root; an underflow only makes a lane inactive.
        let vr = vv[l] * r0[l];
        // `&`, not `&&`: every test is evaluated, so the loop runs on whole vectors.
        active[l] = (r0[l] >= SCALE_MIN)
            & (r0[l] <= SCALE_MAX)
            & (vr <= SCALE_MAX * gm)
            & ((vr >= SCALE_MIN * gm) | (vv[l] == 0.0))
            & (gm >= SCALE_MIN)
            & (gm <= SCALE_MAX)
            & (h[l] * y[l] * (gm * (SCALE_MAX * SCALE_MAX)) >= r0[l] * r0[l])
            & (h[l].abs() <= SCALE_MAX)
            & eta[l].is_finite()
            & ((beta[l] <= 0.0) | (travel[l] <= 1.01 * PI));
    }

    // Guesses: the series, up to a mean-anomaly travel of a radian on an ellipse not
    // near-parabolic, else the regime starters. Beyond its range of accuracy the series (clamped into the bracket) still
    // leaves fewer corrections than the starters up to about a radian (measured, mean
    // corrections at e in [0, 0.7], dt = P/10: 1.86 vs 2.08; at e in [0.9, 0.99]: 2.32 vs
    // 2.53), and needs no scalar arctangent and logarithm per lane; at P/2 it does not
    // (2.89 vs 2.52).
    let mut s = [0.0; L];
    let mut long = [false; L];
    for l in 0..L {
        let (series, short) = series_guess(r0[l], eta[l], zeta[l], beta[l], y[l]);
        s[l] = series;
        // e² gm² = (gm e cos E0)² + (gm e sin E0)² = zeta² + beta eta²
        let e2_gm2 = zeta[l] * zeta[l] + beta[l] * (eta[l] * eta[l]);
        let series_will_do =
            beta[l] > 0.0 && travel[l] <= SERIES_TRAVEL && e2_gm2 < SERIES_E2 * (gm * gm);
        long[l] = active[l] && !short && !series_will_do;
    }
    if long.iter().any(|&c| c) {
        for l in 0..L {
            if long[l] {
                s[l] = regime_guess(gm, r0[l], eta[l], vv[l], h[l]);
            }
        }
    }

    // The bracket: s has the sign of h; |beta| s² <= Z_MAX is the lane form's reach.
    let mut lo = [0.0; L];
    let mut hi = [0.0; L];
    for l in 0..L {
        let reach_bound = Z_MAX.sqrt() / sqrt_abs_beta[l];
        let reach = if beta[l] != 0.0 {
            reach_bound
        } else {
            f64::MAX
        };
        // Also s <= |h| / r_min with r >= r0 (1 - e)... not known cheaply; the reach will do.
        let reach = reach.min(f64::MAX);
        let forward = h[l] > 0.0;
        lo[l] = if forward { 0.0 } else { -reach };
        hi[l] = if forward { reach } else { 0.0 };
        let inside = (s[l] > lo[l]) & (s[l] < hi[l]);
        s[l] = if inside {
            s[l]
        } else {
            0.5 * lo[l] + 0.5 * hi[l]
        };
    }

    let mut root_s = [0.0; L];
    let mut iterations = [0u32; L];
    let mut done = [false; L];
    let mut finish = [false; L];
    let mut it = 0;
    while it < MAX_ITER && (0..L).any(|l| active[l] && !done[l]) {
        it += 1;
        let g = g_functions(&beta, &s);
        // The correction of every lane, as pure arithmetic (so the loop runs on whole
        // vectors); the bracket and the iterate are updated by selects after it.
        let mut ds = [0.0; L];
        let mut f_neg = [false; L];
        let mut f_finite = [false; L];
        let mut converged = [false; L];
        for l in 0..L {
            let (g0, g1, g2, g3) = (g[0][l], g[1][l], g[2][l], g[3][l]);
            let f = r0[l] * s[l] + eta[l] * g2 + zeta[l] * g3 - h[l];
            let fp = r0[l] + eta[l] * g1 + zeta[l] * g2;
            let fpp = eta[l] * g0 + zeta[l] * g1;
            // Laguerre–Conway (n = 5), F' = r > 0.
            let disc = (16.0 * fp * fp - 20.0 * f * fpp).abs().sqrt();
            ds[l] = -5.0 * f / (fp + disc);
            // The error this step leaves: K ds³, K = (3/32)(F''/F')² + |F'''|/(6 F'),
            // compared times F'² (no division).
            let fppp = gm - beta[l] * fp;
            let kk_fp2 = 0.09375 * (fpp * fpp) + fppp.abs() * fp * (1.0 / 6.0);
            let ads = ds[l].abs();
            converged[l] = (ads <= 1e-3 * s[l].abs())
                & (ads * ads * beta[l].abs() <= 1e-6)
                & (4.0 * kk_fp2 * (ads * ads * ads) <= 1e-17 * s[l].abs() * (fp * fp))
                & (fp > 0.0);
            f_neg[l] = f < 0.0;
            f_finite[l] = f.is_finite();
        }
        for l in 0..L {
            let running = active[l] & !done[l];
            // The bracket shrinks with every evaluation (F is increasing).
            let shrink = running & f_finite[l];
            lo[l] = if shrink & f_neg[l] { s[l] } else { lo[l] };
            hi[l] = if shrink & !f_neg[l] { s[l] } else { hi[l] };
            let cand = s[l] + ds[l];
            finish[l] = running & converged[l];
            root_s[l] = if finish[l] { cand } else { root_s[l] };
            let next = if (cand > lo[l]) & (cand < hi[l]) {
                cand
            } else {
                lo[l] + 0.5 * (hi[l] - lo[l])
            };
            s[l] = if running & !finish[l] { next } else { s[l] };
        }
        for l in 0..L {
            iterations[l] = if finish[l] { it } else { iterations[l] };
            done[l] |= finish[l];
        }
    }

    // The G-functions at the root, evaluated afresh: carrying them there by a Taylor
    // shift from the last iterate is cheaper, but its round-off biases the energy (per
    // step, measured: mean 0.14 of the spread at P/137.3; none left when evaluated).
    let root_g = g_functions(&beta, &root_s);
    let mut out = LaneFlow {
        f_minus_1: [0.0; L],
        g: [0.0; L],
        fdot: [0.0; L],
        gdot_minus_1: [0.0; L],
        pericentre_r2: [f64::INFINITY; L],
        status: [LaneStatus::Lanes { iterations: 0 }; L],
    };
    let mut r_ends = [0.0; L];
    for l in 0..L {
        let (g1, g2) = (root_g[1][l], root_g[2][l]);
        r_ends[l] = r0[l] + eta[l] * g1 + zeta[l] * g2;
        out.f_minus_1[l] = -gm * g2 / r0[l];
        out.g[l] = r0[l] * g1 + eta[l] * g2;
    }
    // |r| for fdot and gdot - 1: the solver's, but towards a pericentre (see
    // `accurate_radius`), computed only for the lanes that need it.
    let mut rrs = r_ends;
    let inward: [bool; L] = std::array::from_fn(|l| r_ends[l] < 0.5 * r0[l]);
    if inward.iter().any(|&c| c) {
        for l in 0..L {
            if inward[l] {
                rrs[l] = accurate_radius(r, v, l, out.f_minus_1[l], out.g[l]);
            }
        }
    }
    let mut solved = [false; L];
    for l in 0..L {
        let (g0, g1, g2) = (root_g[0][l], root_g[1][l], root_g[2][l]);
        let rr = rrs[l];
        // fdot = -gm G1 / (r0 r) is left to the caller: `kepler_drift` forms its own. Here
        // only whether that quotient is finite (to the rounding at the overflow threshold).
        let fdot_finite = (gm * g1).abs() <= f64::MAX * (r0[l] * rr);
        out.gdot_minus_1[l] = -gm * g2 / rr;
        if pericentre {
            // A drift of at most half a period passes at most one pericentre, where r·v
            // turns from negative to positive (in the direction of time).
            let sigma_end = eta[l] * g0 + zeta[l] * g1;
            let passed_reduced = h[l] * eta[l] < 0.0 && h[l] * sigma_end >= 0.0;
            let passed = passed_after_periods(periods[l], h[l], passed_reduced);
            let hx = r[1][l] * v[2][l] - r[2][l] * v[1][l];
            let hy = r[2][l] * v[0][l] - r[0][l] * v[2][l];
            let hz = r[0][l] * v[1][l] - r[1][l] * v[0][l];
            let h2 = hx * hx + hy * hy + hz * hz;
            // q = h²/(gm (1 + e)), e² = 1 - beta h²/gm².
            let e = (1.0 - beta[l] * h2 / (gm * gm)).max(0.0).sqrt();
            let q = h2 / (gm * (1.0 + e));
            out.pericentre_r2[l] = if passed { q * q } else { f64::INFINITY };
        }
        let finite = out.f_minus_1[l].is_finite()
            & out.g[l].is_finite()
            & fdot_finite
            & out.gdot_minus_1[l].is_finite();
        // A hyperbolic arc that starts inbound with |H0| > 0.35 (tanh |H0| = |e sinh H0| /
        // e cosh H0 > 1/3) and reaches |beta| s² > 2.5: there eta G2 and zeta G3 grow like
        // e^(2|H0|) and cancel in Kepler's equation and in g (measured: 162 eps |r| at a
        // conditioning of 2); the scalar solver's hyperbolic-anomaly form has no such sum.
        // Compared times gm: gm e sinh H0 = eta sqrt(-beta), gm e cosh H0 = zeta.
        let far_inbound = (beta[l] < 0.0)
            & (h[l] * eta[l] < 0.0)
            & (3.0 * (eta[l] * sqrt_abs_beta[l]).abs() > zeta[l])
            & (beta[l] * (root_s[l] * root_s[l]) < -Z_SERIES);
        solved[l] = active[l] & done[l] & (rr > 0.0) & finite & !far_inbound;
    }
    // Apart from the loop above, so that it runs on whole vectors.
    for l in 0..L {
        if solved[l] {
            out.status[l] = LaneStatus::Lanes {
                iterations: iterations[l],
            };
        } else {
            scalar_lane(gm, h_given[l], r, v, l, it, &mut out);
        }
    }
    let roots = Roots {
        s: root_s,
        r0,
        eta,
        beta,
        zeta,
        g: root_g,
        r_end: r_ends,
        r: rrs,
        h: *h,
    };
    (out, roots)
}

/// The drift's increments of position (`0..3`) and velocity (`3..6`) per lane, to about
/// twice double precision: the increment is `hi + lo`.
#[derive(Clone, Copy, Debug)]
pub struct LaneIncrements<const L: usize> {
    pub hi: [Lanes<L>; 6],
    pub lo: [Lanes<L>; 6],
}

/// The Kepler flow over `h` of the states `(r + cr, v + cv)` (`cr`, `cv`: the
/// compensation terms of compensated summation, zero otherwise), as its coefficients and
/// as increments `Δr = (f-1) r + g v`, `Δv = fdot r + (gdot-1) v` accurate beyond double.
///
/// Why beyond double: a drift's increment carries its own rounding, a fraction of an ulp
/// of every term, and that reaches the energy at first order; compensated summation cannot
/// remove it. Formed in plain doubles it is (measured) the largest part of the energy
/// error of the exact drift, and at a step ending at a pericentre of an eccentric orbit
/// the terms of `f r0 + g v0` are `r0/r` times the result, so their rounding is `r0/r`
/// times the floor of the end point (there `gm/r²` makes a radial error costly).
/// Two forms, both evaluated at the root `s` of the double iteration (an error of `s` is a
/// shift along the orbit, which keeps the energy as long as every coefficient is the
/// one of that same `s`):
/// * a drift whose radius changes by less than 4×: only the first-order parts in
///   double-double, `|r0|` (of the compensated state), `G1 = s - beta G3` (for
///   `|beta s²| <= 2.5`; exact identity, the small `beta G3` in double), `g = r0 G1 + ...`
///   and `fdot = -gm G1 / (r0 r)`; `f - 1` and `gdot - 1` are second order in the step;
/// * a drift that ends (or starts) much closer in, or whose Kepler equation's terms
///   exceed the time `CANCELLATION` times over (an arc through the pericentre from far
///   out): everything from the compensated state in double-double (`dd_increments`), so
///   the cancellation in `f r0 + g v0`, in `g` and in the root costs nothing. Scalar, and
///   only for such lanes.
///
/// The flow returned carries `fdot` only for the scalar solver's lanes (the increments
/// carry every lane's).
///
/// `pericentre`: whether to find the pericentre each lane passes (`pericentre_r2`, the
/// integrators' collision check; else it stays infinite but for lanes the scalar solver
/// took): `propagate_kepler` has no use for it, and it costs a square root and two
/// divisions per lane.
#[inline(always)]
pub fn kepler_drift<const L: usize>(
    gm: f64,
    h: &Lanes<L>,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
    cr: &[Lanes<L>; 3],
    cv: &[Lanes<L>; 3],
    pericentre: bool,
) -> (LaneFlow<L>, LaneIncrements<L>) {
    let mut inc = LaneIncrements {
        hi: [[0.0; L]; 6],
        lo: [[0.0; L]; 6],
    };
    let flow = kepler_drift_into::<SplitProduct, L>(gm, h, r, v, cr, cv, pericentre, &mut inc);
    (flow, inc)
}

/// [`kepler_drift`] with the exact products of `P` (the same bits whichever), writing
/// every value of `inc` (a caller's buffer, reused: neither zeroed nor copied per call).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn kepler_drift_into<P: ExactProduct, const L: usize>(
    gm: f64,
    h: &Lanes<L>,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
    cr: &[Lanes<L>; 3],
    cv: &[Lanes<L>; 3],
    pericentre: bool,
    inc: &mut LaneIncrements<L>,
) -> LaneFlow<L> {
    let (flow, roots) = solve(gm, h, r, v, pericentre);
    let lanes_form: [bool; L] =
        std::array::from_fn(|l| matches!(flow.status[l], LaneStatus::Lanes { .. }));
    let wide: [bool; L] = std::array::from_fn(|l| {
        let (r0, r_end) = (roots.r0[l], roots.r_end[l]);
        // Kepler's equation's terms against their sum, the time: an arc through the
        // pericentre from far out (near-parabolic or hyperbolic) cancels them many times
        // over, and its root and `g` with them (measured: up to 50 eps |r| at a
        // conditioning of 7); in double-double that costs nothing.
        let terms = (r0 * roots.s[l]).abs()
            + (roots.eta[l] * roots.g[2][l]).abs()
            + (roots.zeta[l] * roots.g[3][l]).abs();
        let cancels = terms > CANCELLATION * roots.h[l].abs();
        lanes_form[l] && (!(r_end >= 0.25 * r0 && r_end <= 4.0 * r0) || cancels)
    });
    // Selects, not branches, below: this loop is vectorised. No square root and one
    // division per lane: the double-double |r0| and fdot are the solver's doubles plus a
    // first-order correction (Newton's for the root, the residual's for the quotient),
    // which leaves an error of order eps² of the result.
    for l in 0..L {
        let (r0, r_end) = (roots.r0[l], roots.r_end[l]);
        // One reciprocal serves both corrections: 1/(r0 r) and, times r, 1/r0.
        let inv_r0_r = 1.0 / (r0 * r_end);
        // |r0| of the compensated state: r0² = Σ (x + c)² to first order in c. `sum` is
        // the double sum whose square root is the solver's r0, so `sum - r0²` is exact.
        let (p0, e0) = P::two_prod(r[0][l], r[0][l]);
        let (p1, e1) = P::two_prod(r[1][l], r[1][l]);
        let (p2, e2) = P::two_prod(r[2][l], r[2][l]);
        let (s01, t01) = two_sum(p0, p1);
        let (sum, t) = two_sum(s01, p2);
        let rc = 2.0 * (r[0][l] * cr[0][l] + r[1][l] * cr[1][l] + r[2][l] * cr[2][l]);
        let (q, qe) = P::two_prod(r0, r0);
        let excess = ((sum - q) - qe) + ((t01 + t) + ((e0 + e1) + e2) + rc);
        let r0d = Dd::sum(r0, excess * (0.5 * (r_end * inv_r0_r)));
        let (s, beta, eta, zeta) = (roots.s[l], roots.beta[l], roots.eta[l], roots.zeta[l]);
        let (g1, g2, g3) = (roots.g[1][l], roots.g[2][l], roots.g[3][l]);
        let identity = Dd::sum(s, -(beta * g3));
        let small = (beta * (s * s)).abs() <= Z_SERIES;
        let g1d = Dd {
            hi: if small { identity.hi } else { g1 },
            lo: if small { identity.lo } else { 0.0 },
        };
        let gd = dd_mul::<P>(r0d, g1d).add_f(eta * g2);
        let rd = r0d.add_f(eta * g1 + zeta * g2);
        // fdot = -gm G1 / (r0 r): the rounded quotient, then the residual's share.
        let num = dd_mul_f::<P>(g1d, -gm);
        let den = dd_mul::<P>(r0d, rd);
        let quotient = num.hi * inv_r0_r;
        let (p, pe) = P::two_prod(quotient, den.hi);
        let residual = ((num.hi - p) - pe) + (num.lo - quotient * den.lo);
        let fdot = Dd::sum(quotient, residual * inv_r0_r);
        // Scalar-solver lanes: its coefficients, in double.
        let (fm1, gdm1) = (flow.f_minus_1[l], flow.gdot_minus_1[l]);
        let lf = lanes_form[l];
        let gd = Dd {
            hi: if lf { gd.hi } else { flow.g[l] },
            lo: if lf { gd.lo } else { 0.0 },
        };
        let fdot = Dd {
            hi: if lf { fdot.hi } else { flow.fdot[l] },
            lo: if lf { fdot.lo } else { 0.0 },
        };
        for i in 0..3 {
            let (x, cx, u, cu) = (r[i][l], cr[i][l], v[i][l], cv[i][l]);
            let dr = dd_prod::<P>(gd.hi, u).add_f(gd.lo * u + gd.hi * cu + fm1 * (x + cx));
            let dv = dd_prod::<P>(fdot.hi, x).add_f(fdot.lo * x + fdot.hi * cx + gdm1 * (u + cu));
            inc.hi[i][l] = dr.hi;
            inc.lo[i][l] = dr.lo;
            inc.hi[3 + i][l] = dv.hi;
            inc.lo[3 + i][l] = dv.lo;
        }
    }
    if wide.iter().any(|&w| w) {
        for l in 0..L {
            if wide[l] {
                dd_increments(gm, roots.h[l], roots.s[l], r, v, cr, cv, l, inc);
            }
        }
    }
    flow
}

/// The Stumpff functions `c2`, `c3` at `z` (`|z| <= 2.5`) in double-double: nested as
/// `c2 = 1/2 (1 - z/12 (1 - z/30 (1 - ...)))`, `c3 = 1/6 (1 - z/20 (1 - z/42 (...)))`, the
/// three outer levels in double-double and the rest (relative weight `|z|³/20160` and
/// below) in double.
fn stumpff_dd(z: Dd) -> (Dd, Dd) {
    fn nested(z: Dd, first: u32) -> Dd {
        // levels k = first, first + 2, ...: t_k = 1 - z t_{k+2} / (k (k + 1))
        let denominators: [f64; 11] =
            std::array::from_fn(|j| ((first + 2 * j as u32) * (first + 2 * j as u32 + 1)) as f64);
        let mut t = 1.0;
        for &d in denominators[3..].iter().rev() {
            t = 1.0 - z.hi * t / d;
        }
        let mut td = Dd::new(t);
        for &d in denominators[..3].iter().rev() {
            td = Dd::new(1.0).sub(z.mul(td).div_f(d));
        }
        td
    }
    (nested(z, 3).scale(0.5), nested(z, 4).div_f(6.0))
}

/// The increments of lane `l` with every quantity in double-double, from the compensated
/// state, at the root `s`: for drifts whose radius changes by more than 4×, or whose
/// Kepler equation cancels (see [`kepler_drift`]).
#[cold]
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn dd_increments<const L: usize>(
    gm: f64,
    h: f64,
    s: f64,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
    cr: &[Lanes<L>; 3],
    cv: &[Lanes<L>; 3],
    l: usize,
    inc: &mut LaneIncrements<L>,
) {
    let x: [Dd; 3] = std::array::from_fn(|i| Dd::sum(r[i][l], cr[i][l]));
    let u: [Dd; 3] = std::array::from_fn(|i| Dd::sum(v[i][l], cv[i][l]));
    let dot = |a: &[Dd; 3], b: &[Dd; 3]| a[0].mul(b[0]).add(a[1].mul(b[1])).add(a[2].mul(b[2]));
    let r0 = dot(&x, &x).sqrt();
    let eta = dot(&x, &u);
    let beta = Dd::new(2.0 * gm).div(r0).sub(dot(&u, &u));
    let zeta = Dd::new(gm).sub(beta.mul(r0));
    // The G-functions at s: the series at s/2 (s/4 beyond |z| = 10), then duplications,
    // as `g_functions` does in double.
    let z = beta.mul(Dd::prod(s, s));
    let twice = z.hi.abs() > 4.0 * Z_SERIES;
    let (zk, uu) = if twice {
        (z.scale(1.0 / 16.0), s * 0.25)
    } else {
        (z.scale(0.25), s * 0.5)
    };
    let (c2, c3) = stumpff_dd(zk);
    let u2 = Dd::prod(uu, uu);
    let mut g = [
        Dd::new(1.0).sub(zk.mul(c2)),
        Dd::new(1.0).sub(zk.mul(c3)).mul_f(uu),
        u2.mul(c2),
        u2.mul_f(uu).mul(c3),
    ];
    for _ in 0..(if twice { 2 } else { 1 }) {
        let g2d = g[1].mul(g[1]).scale(2.0);
        g = [
            Dd::new(1.0).sub(beta.mul(g2d)),
            g[0].mul(g[1]).scale(2.0),
            g2d,
            g[3].add(g[1].mul(g[2])).scale(2.0),
        ];
    }
    let [g0, g1, g2, g3] = g;
    // The root to double-double: one Newton step, the G-functions moved along.
    let r_at = |g1: Dd, g2: Dd| r0.add(eta.mul(g1)).add(zeta.mul(g2));
    let residual = r0.mul_f(s).add_f(-h).add(eta.mul(g2)).add(zeta.mul(g3));
    let ds = -residual.hi / r_at(g1, g2).hi;
    let (g1, g2) = (g1.add_f(g0.hi * ds), g2.add_f(g1.hi * ds));
    let fm1 = g2.mul_f(-gm).div(r0);
    let gg = r0.mul(g1).add(eta.mul(g2));
    let rr = r_at(g1, g2);
    let fdot = g1.mul_f(-gm).div(r0.mul(rr));
    let gdm1 = g2.mul_f(-gm).div(rr);
    for i in 0..3 {
        let dr = fm1.mul(x[i]).add(gg.mul(u[i]));
        let dv = fdot.mul(x[i]).add(gdm1.mul(u[i]));
        inc.hi[i][l] = dr.hi;
        inc.lo[i][l] = dr.lo;
        inc.hi[3 + i][l] = dv.hi;
        inc.lo[3 + i][l] = dv.lo;
    }
}

/// Each lane's time `h` as `k P + h_r`, `|h_r| <= P/2` (to rounding), for bound lanes
/// (`beta > 0`, period `P = 2π gm / beta^(3/2)`) whose time exceeds half a period: returns
/// the times `h_r` (the others' `h` unchanged) and `k` (zero for those).
///
/// `h - k P` is formed exactly (`k P` as an exact product, then Sterbenz's exact
/// subtraction), so the one error the reduction adds is that of the rounded period
/// carried `k` times: a phase error of about `k` ulp of `P`, the same as the scalar
/// solver's exact `%`, and of the order of the input's own conditioning (`beta`
/// rounded to an ulp shifts the mean motion by 1.5 ulp, i.e. the phase by ~1.5 `k` ulp
/// of a revolution).
#[inline(always)]
fn reduce_bound_times<const L: usize>(
    gm: f64,
    h: &Lanes<L>,
    beta: &Lanes<L>,
) -> (Lanes<L>, Lanes<L>) {
    let mut reduced = *h;
    let mut periods = [0.0; L];
    for l in 0..L {
        let b = beta[l];
        let period = TAU * gm / (b * b.sqrt());
        let k = (h[l] / period).round_ties_even();
        let (p, p_err) = two_prod(k, period);
        let h_r = (h[l] - p) - p_err;
        if b > 0.0 && k != 0.0 && h_r.is_finite() {
            reduced[l] = h_r;
            periods[l] = k;
        }
    }
    (reduced, periods)
}

/// Whether a drift of `k` whole periods plus `h_r` (`|h_r| <= P/2`) passes a pericentre,
/// given whether the drift over `h_r` alone does: `|k| >= 2`, or `h_r` of the sign of `k`
/// (or zero), spans a period; `k = ±1` with `h_r` of the other sign spans less, and
/// passes one unless it lies in the `|h_r|` before the start a period on, where the
/// drift back over `|h_r|` would have passed it.
#[inline(always)]
fn passed_after_periods(k: f64, h_r: f64, passed_reduced: bool) -> bool {
    if k == 0.0 {
        passed_reduced
    } else if k.abs() >= 2.0 || h_r * k >= 0.0 {
        true
    } else {
        !passed_reduced
    }
}

/// `|r(h)|` for `fdot` and `gdot - 1` when the drift ends much closer in than it started
/// (`r < r0 / 2`, towards a pericentre). The solver's `r0 + eta G1 + zeta G2` cancels
/// there: its error is ~eps r0, many times the rounding floor eps r of the end point, and
/// it would enter the velocity through `1/r`. The norm of the new position
/// `r0 + ((f-1) r0 + g v0)` keeps that floor.
#[inline(always)]
fn accurate_radius<const L: usize>(
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
    l: usize,
    f_minus_1: f64,
    g: f64,
) -> f64 {
    let x = r[0][l] + (f_minus_1 * r[0][l] + g * v[0][l]);
    let y = r[1][l] + (f_minus_1 * r[1][l] + g * v[1][l]);
    let z = r[2][l] + (f_minus_1 * r[2][l] + g * v[2][l]);
    (x * x + y * y + z * z).sqrt()
}

/// Solves lane `l` by the scalar solver: outside the lane form's range, or not converged.
#[cold]
#[inline(never)]
fn scalar_lane<const L: usize>(
    gm: f64,
    h: f64,
    r: &[Lanes<L>; 3],
    v: &[Lanes<L>; 3],
    l: usize,
    lane_iterations: u32,
    out: &mut LaneFlow<L>,
) {
    let r0 = [r[0][l], r[1][l], r[2][l]];
    let v0 = [v[0][l], v[1][l], v[2][l]];
    match universal::lagrange_with_iterations(gm, r0, v0, h) {
        Ok((c, iterations)) => {
            let LagrangeCoefficients {
                f_minus_1,
                g,
                fdot,
                gdot_minus_1,
            } = c;
            out.f_minus_1[l] = f_minus_1;
            out.g[l] = g;
            out.fdot[l] = fdot;
            out.gdot_minus_1[l] = gdot_minus_1;
            out.status[l] = LaneStatus::Scalar {
                iterations: iterations + lane_iterations,
            };
            let r1: [f64; 3] = std::array::from_fn(|i| r0[i] + (f_minus_1 * r0[i] + g * v0[i]));
            let v1: [f64; 3] =
                std::array::from_fn(|i| v0[i] + (fdot * r0[i] + gdot_minus_1 * v0[i]));
            out.pericentre_r2[l] = pericentre_r2_passed(gm, r0, v0, r1, v1, h);
        }
        Err(e) => {
            out.status[l] = LaneStatus::Failed(e);
            out.f_minus_1[l] = f64::NAN;
            out.g[l] = f64::NAN;
            out.fdot[l] = f64::NAN;
            out.gdot_minus_1[l] = f64::NAN;
            out.pericentre_r2[l] = if e == SolverError::Singular {
                0.0
            } else {
                f64::INFINITY
            };
        }
    }
}

/// The squared pericentre distance of the Kepler orbit through (r0, v0) if the drift over
/// a time `h` (either sign, any length) to (r1, v1) passes its pericentre, else infinity.
pub fn pericentre_r2_passed(
    gm: f64,
    r0: [f64; 3],
    v0: [f64; 3],
    r1: [f64; 3],
    v1: [f64; 3],
    h: f64,
) -> f64 {
    use nalgebra::Vector3;
    let (r0, v0, r1, v1) = (
        Vector3::from(r0),
        Vector3::from(v0),
        Vector3::from(r1),
        Vector3::from(v1),
    );
    let r = r0.norm();
    let (sigma0, sigma1) = (r0.dot(&v0), r1.dot(&v1));
    let h2 = r0.cross(&v0).norm_squared();
    let inv_a = 2.0 / r - v0.norm_squared() / gm;
    let passed = if inv_a > 0.0 {
        // Bound: the drift passes a pericentre when its span of mean anomaly holds a
        // multiple of 2π. e cos E = 1 − r/a, e sin E = r·v/√(GM a), M = E − e sin E.
        let e_sin = sigma0 * (inv_a / gm).sqrt();
        let m0 = e_sin.atan2(1.0 - r * inv_a) - e_sin;
        let m1 = m0 + (gm * inv_a).sqrt() * inv_a * h;
        let (lo, hi) = if h > 0.0 { (m0, m1) } else { (m1, m0) };
        (lo / TAU).ceil() <= (hi / TAU).floor()
    } else {
        // Unbound: r·v changes sign once, at the pericentre.
        (sigma0 < 0.0) != (sigma1 < 0.0)
    };
    if passed {
        // q = ℓ/(1 + e), with e² = 1 − h²/(GM a).
        let e = (1.0 - h2 * inv_a / gm).max(0.0).sqrt();
        let q = h2 / (gm * (1.0 + e));
        q * q
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// xorshift64*: small and deterministic.
    struct Rng(u64);
    impl Rng {
        fn uni(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.uni()
        }
    }

    /// A state of pericentre distance q, eccentricity e, true anomaly nu, random plane.
    fn state(rng: &mut Rng, gm: f64, q: f64, e: f64, nu: f64) -> ([f64; 3], [f64; 3]) {
        let (i, w) = (rng.range(0.0, PI), rng.range(0.0, TAU));
        let p = Vector3::new(w.cos(), w.sin() * i.cos(), w.sin() * i.sin());
        let n = Vector3::new(0.0, -i.sin(), i.cos());
        let qv = n.cross(&p);
        let ell = q * (1.0 + e);
        let r = ell / (1.0 + e * nu.cos());
        let k = (gm / ell).sqrt();
        let pos = p * (r * nu.cos()) + qv * (r * nu.sin());
        let vel = p * (-k * nu.sin()) + qv * (k * (e + nu.cos()));
        (pos.into(), vel.into())
    }

    /// A true anomaly inside the orbit's range (hyperbolas: within the asymptotes).
    fn anomaly(rng: &mut Rng, e: f64) -> f64 {
        if e < 1.0 {
            rng.range(-PI, PI)
        } else {
            0.95 * rng.range(-1.0, 1.0) * (-1.0 / e).acos()
        }
    }

    fn block<const L: usize>(states: &[([f64; 3], [f64; 3])]) -> ([Lanes<L>; 3], [Lanes<L>; 3]) {
        let mut r = [[0.0; L]; 3];
        let mut v = [[0.0; L]; 3];
        for l in 0..L {
            let (a, b) = states[l % states.len()];
            for i in 0..3 {
                r[i][l] = a[i];
                v[i][l] = b[i];
            }
        }
        (r, v)
    }

    fn end_state<const L: usize>(
        f: &LaneFlow<L>,
        r: &[Lanes<L>; 3],
        v: &[Lanes<L>; 3],
        l: usize,
    ) -> ([f64; 3], [f64; 3]) {
        (
            std::array::from_fn(|i| r[i][l] + (f.f_minus_1[l] * r[i][l] + f.g[l] * v[i][l])),
            std::array::from_fn(|i| v[i][l] + (f.fdot[l] * r[i][l] + f.gdot_minus_1[l] * v[i][l])),
        )
    }

    fn rel(a: [f64; 3], b: [f64; 3]) -> f64 {
        (Vector3::from(a) - Vector3::from(b)).norm() / Vector3::from(b).norm()
    }

    #[test]
    fn lanes_agree_with_the_scalar_solver_in_every_regime() {
        let mut rng = Rng(0x5eed);
        // (e range, time range in units of the pericentre time scale sqrt(q³/gm))
        let regimes: [(f64, f64, f64); 6] = [
            (0.0, 0.7, 3.0),
            (0.9, 0.999, 30.0),
            (1.0 - 1e-6, 1.0 + 1e-6, 30.0),
            (1.1, 5.0, 30.0),
            (0.3, 0.6, 3000.0),
            (2.0, 30.0, 1e4),
        ];
        for (e_lo, e_hi, t_max) in regimes {
            for _ in 0..400 {
                let gm = 10f64.powf(rng.range(-3.0, 3.0));
                let q = 10f64.powf(rng.range(-3.0, 3.0));
                let e = rng.range(e_lo, e_hi);
                let nu = anomaly(&mut rng, e);
                let states: Vec<_> = (0..8).map(|_| state(&mut rng, gm, q, e, nu)).collect();
                let (r, v) = block::<8>(&states);
                let unit = (q * q * q / gm).sqrt();
                let h: Lanes<8> = std::array::from_fn(|_| unit * rng.range(-t_max, t_max));
                let flow = kepler_flow_times(gm, &h, &r, &v);
                for l in 0..8 {
                    let (r1, v1) = end_state(&flow, &r, &v, l);
                    let (rs, vs) =
                        universal::propagate(gm, states[l].0, states[l].1, h[l]).unwrap();
                    let tol = if (e - 1.0).abs() < 1e-3 { 1e-9 } else { 1e-11 };
                    assert!(
                        rel(r1, rs) < tol && rel(v1, vs) < tol,
                        "e = {e}, h = {}, {:?}: {} {}",
                        h[l],
                        flow.status[l],
                        rel(r1, rs),
                        rel(v1, vs)
                    );
                }
            }
        }
    }

    /// The energy of `x + dx` (`dx` as hi + lo) in double-double.
    fn energy_after(gm: f64, x: [f64; 6], hi: [f64; 6], lo: [f64; 6]) -> Dd {
        let y: [Dd; 6] = std::array::from_fn(|k| Dd::sum(x[k], hi[k]).add_f(lo[k]));
        let sq = |a: Dd, b: Dd, c: Dd| a.mul(a).add(b.mul(b)).add(c.mul(c));
        let r = sq(y[0], y[1], y[2]).sqrt();
        sq(y[3], y[4], y[5]).scale(0.5).sub(Dd::new(gm).div(r))
    }

    /// Relative energy change of drifts of `h` from `states`, in units of eps, worst case.
    fn worst_energy_change(gm: f64, h: f64, states: &[([f64; 3], [f64; 3])]) -> f64 {
        let mut worst: f64 = 0.0;
        for chunk in states.chunks(8) {
            let (r, v) = block::<8>(chunk);
            let zero = [[0.0; 8]; 3];
            let (flow, inc) = kepler_drift(gm, &[h; 8], &r, &v, &zero, &zero, true);
            for l in 0..chunk.len() {
                assert!(matches!(flow.status[l], LaneStatus::Lanes { .. }));
                let x: [f64; 6] =
                    std::array::from_fn(|k| if k < 3 { r[k][l] } else { v[k - 3][l] });
                let hi: [f64; 6] = std::array::from_fn(|k| inc.hi[k][l]);
                let lo: [f64; 6] = std::array::from_fn(|k| inc.lo[k][l]);
                let e0 = energy_after(gm, x, [0.0; 6], [0.0; 6]);
                let e1 = energy_after(gm, x, hi, lo);
                worst = worst.max((e1.sub(e0).hi / e0.hi).abs() / f64::EPSILON);
            }
        }
        worst
    }

    #[test]
    fn a_drift_ending_at_the_pericentre_keeps_the_energy_beyond_double_precision() {
        // e = 0.9 and 0.99, a = 1: start P/10 (P/50) before the pericentre, so the drift's
        // terms f r0 and g v0 are ~r0/q times the end point. In plain doubles the energy of
        // the end point was off by tens of eps (the rounding of those terms times gm/q²).
        let mut rng = Rng(17);
        for (e, frac) in [(0.9, 0.1), (0.99, 0.02), (0.9, 0.3)] {
            let h = TAU * frac;
            let states: Vec<_> = (0..32)
                .map(|_| {
                    let (r, v) = state(&mut rng, 1.0, 1.0 - e, e, 0.0);
                    let (rb, vb) = universal::propagate(1.0, r, v, -h).unwrap();
                    (rb, vb)
                })
                .collect();
            let worst = worst_energy_change(1.0, h, &states);
            eprintln!("e = {e}, dt = {frac} P ending at the pericentre: |dE/E| <= {worst:.2e} eps");
            assert!(worst <= 0.05, "e = {e}: {worst} eps");
        }
    }

    #[test]
    fn short_drifts_keep_the_energy_beyond_double_precision() {
        // Integrator steps (P/137.3, P/10) at e < 0.7: with the first-order parts of the
        // increments in double-double what is left is the rounding of the second-order
        // ones ((f-1) r0, ~0.04 r0 near an e = 0.7 pericentre at P/137.3), and at P/10 the
        // G-functions' own rounding on drifts whose radius changes by 2-4x: measured worst
        // 0.82 eps at P/137.3, 4.5 eps at P/10.
        let mut rng = Rng(19);
        for (frac, bound) in [(1.0 / 137.3, 1.25), (0.1, 7.0)] {
            let states: Vec<_> = (0..64)
                .map(|_| {
                    let e = rng.range(0.0, 0.7);
                    let nu = rng.range(-PI, PI);
                    state(&mut rng, 1.0, 1.0 - e, e, nu)
                })
                .collect();
            let worst = worst_energy_change(1.0, TAU * frac, &states);
            eprintln!("e < 0.7, dt = {frac:.4} P: |dE/E| <= {worst:.2e} eps");
            assert!(worst <= bound, "dt = {frac} P: {worst} eps");
        }
    }

    #[test]
    fn a_lane_does_not_depend_on_its_neighbours_or_the_block_width() {
        let mut rng = Rng(7);
        for _ in 0..300 {
            let e = rng.range(0.0, 3.0);
            let nu = anomaly(&mut rng, e);
            let states: Vec<_> = (0..8)
                .map(|_| {
                    let q = rng.range(0.3, 2.0);
                    state(&mut rng, 1.0, q, e, nu)
                })
                .collect();
            let h = rng.range(-10.0, 10.0);
            let alone = {
                let (r, v) = block::<1>(&states[..1]);
                kepler_flow(1.0, h, &r, &v)
            };
            let (r, v) = block::<8>(&states);
            let wide = kepler_flow(1.0, h, &r, &v);
            assert_eq!(
                [
                    alone.f_minus_1[0],
                    alone.g[0],
                    alone.fdot[0],
                    alone.gdot_minus_1[0]
                ]
                .map(f64::to_bits),
                [
                    wide.f_minus_1[0],
                    wide.g[0],
                    wide.fdot[0],
                    wide.gdot_minus_1[0]
                ]
                .map(f64::to_bits)
            );
        }
    }

    #[test]
    fn negative_time_is_the_time_reverse_bit_for_bit() {
        let mut rng = Rng(11);
        for _ in 0..300 {
            let e = rng.range(0.0, 3.0);
            let (q, nu) = (rng.range(0.3, 2.0), anomaly(&mut rng, e));
            let (r0, v0) = state(&mut rng, 1.0, q, e, nu);
            let h = rng.range(0.01, 5.0);
            let minus_v = [-v0[0], -v0[1], -v0[2]];
            let (ra, va) = block::<1>(&[(r0, v0)]);
            let (rb, vb) = block::<1>(&[(r0, minus_v)]);
            let back = kepler_flow(1.0, -h, &ra, &va);
            let fwd = kepler_flow(1.0, h, &rb, &vb);
            assert_eq!(back.f_minus_1[0].to_bits(), fwd.f_minus_1[0].to_bits());
            assert_eq!(back.g[0].to_bits(), (-fwd.g[0]).to_bits());
            assert_eq!(back.fdot[0].to_bits(), (-fwd.fdot[0]).to_bits());
            assert_eq!(
                back.gdot_minus_1[0].to_bits(),
                fwd.gdot_minus_1[0].to_bits()
            );
        }
    }

    #[test]
    fn the_pericentre_passed_comes_from_the_drift() {
        // e = 0.9, a = 1 (q = 0.1, P = 2π) at true anomaly ∓90°: the pericentre is
        // 0.0093 P ahead (behind).
        let mut rng = Rng(5);
        let before = state(&mut rng, 1.0, 0.1, 0.9, -0.5 * PI);
        let after = state(&mut rng, 1.0, 0.1, 0.9, 0.5 * PI);
        for (start, h, passes) in [
            (before, 0.005 * TAU, false),
            (before, 0.02 * TAU, true),
            (before, 0.45 * TAU, true),
            (before, -0.02 * TAU, false),
            (after, -0.02 * TAU, true),
            (after, 0.02 * TAU, false),
        ] {
            let (r, v) = block::<1>(&[start]);
            let flow = kepler_flow(1.0, h, &r, &v);
            assert!(matches!(flow.status[0], LaneStatus::Lanes { .. }));
            if passes {
                assert!((flow.pericentre_r2[0].sqrt() - 0.1).abs() < 1e-15, "{h}");
            } else {
                assert_eq!(flow.pericentre_r2[0], f64::INFINITY, "{h}");
            }
        }
    }

    #[test]
    fn long_bound_drifts_stay_in_the_lanes_and_out_of_range_lanes_go_alone() {
        let circ = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let bad = ([1.0, 0.0, 0.0], [0.0, 1e300, 0.0]);
        let (r, v) = block::<4>(&[circ, bad, circ, circ]);
        // 10 periods: reduced modulo the period in the lanes.
        let flow = kepler_flow(1.0, 10.0 * TAU + 0.5, &r, &v);
        assert!(matches!(flow.status[0], LaneStatus::Lanes { .. }));
        assert_eq!(flow.status[1], LaneStatus::Failed(SolverError::NonFinite));
        let (r1, _) = end_state(&flow, &r, &v, 0);
        assert!(rel(r1, [0.5f64.cos(), 0.5f64.sin(), 0.0]) < 1e-13);
        // Ten periods pass pericentres.
        assert!(flow.pericentre_r2[0].is_finite());
    }

    #[test]
    fn the_pericentre_is_passed_or_not_after_whole_periods() {
        // e = 0.5, a = 1 (P = 2π), true anomaly -90° (pericentre a little ahead) and +90°.
        let mut rng = Rng(17);
        let before = state(&mut rng, 1.0, 0.5, 0.5, -0.5 * PI);
        let after = state(&mut rng, 1.0, 0.5, 0.5, 0.5 * PI);
        for (start, periods, passes) in [
            (after, 0.6, false),
            (after, 0.95, true),
            (after, 1.0, true),
            (after, 2.3, true),
            (before, 0.6, true),
            (before, -0.6, false),
            (after, -0.6, true),
            (before, -0.95, true),
        ] {
            let (r, v) = block::<1>(&[start]);
            let flow = kepler_flow(1.0, periods * TAU, &r, &v);
            assert!(
                matches!(flow.status[0], LaneStatus::Lanes { .. }),
                "{periods}"
            );
            assert_eq!(flow.pericentre_r2[0].is_finite(), passes, "{periods}");
        }
    }

    /// Laguerre–Conway corrections per drift along runs of 200 drifts of `P/per_period`,
    /// 256 orbits with e uniform in [e_lo, e_hi] (sorted).
    fn counts(e_lo: f64, e_hi: f64, per_period: f64) -> Vec<u32> {
        let mut rng = Rng(3);
        let mut out = Vec::new();
        for _ in 0..32 {
            let states: Vec<_> = (0..8)
                .map(|_| {
                    let e = rng.range(e_lo, e_hi);
                    let nu = rng.range(-PI, PI);
                    state(&mut rng, 1.0, 1.0 - e, e, nu)
                })
                .collect();
            let (mut r, mut v) = block::<8>(&states);
            for _ in 0..200 {
                let flow = kepler_flow(1.0, TAU / per_period, &r, &v);
                for l in 0..8 {
                    match flow.status[l] {
                        LaneStatus::Lanes { iterations } => out.push(iterations),
                        other => panic!("{other:?}"),
                    }
                    let (r1, v1) = end_state(&flow, &r, &v, l);
                    for i in 0..3 {
                        r[i][l] = r1[i];
                        v[i][l] = v1[i];
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    #[test]
    fn drifts_converge_within_a_few_corrections() {
        // The measured counts of the integrators' drifts (shown with -- --nocapture);
        // every drift converges in the lane form, none is handed to the scalar solver.
        for (e_lo, e_hi, per, median_max) in [
            (0.0, 0.7, 137.3, 1),
            (0.0, 0.7, 10.0, 2),
            (0.0, 0.7, 2.0, 4),
            (0.9, 0.99, 10.0, 4),
        ] {
            let c = counts(e_lo, e_hi, per);
            let (median, p99, max) = (c[c.len() / 2], c[c.len() * 99 / 100], c[c.len() - 1]);
            let mean = c.iter().sum::<u32>() as f64 / c.len() as f64;
            eprintln!("e in [{e_lo}, {e_hi}], dt = P/{per}: median {median}, p99 {p99}, max {max}, mean {mean:.2}");
            assert!(median <= median_max, "P/{per}: median {median}");
        }
    }

    #[test]
    fn iteration_counts_for_arbitrary_times_per_regime() {
        // One time per state (as propagate_kepler): counts, and the share of lanes the
        // lane form hands to the scalar solver (shown with -- --nocapture).
        let mut rng = Rng(21);
        let regimes: [(&str, f64, f64, f64); 6] = [
            ("ellipse e < 0.7, |t| <= P/2", 0.0, 0.7, 0.5),
            ("ellipse e in [0.9, 0.999], |t| <= P/2", 0.9, 0.999, 0.5),
            ("ellipse e < 0.7, |t| <= 100 P", 0.0, 0.7, 100.0),
            (
                "near-parabolic |e - 1| <= 1e-6",
                1.0 - 1e-6,
                1.0 + 1e-6,
                0.0,
            ),
            ("hyperbola e in [1.1, 5]", 1.1, 5.0, 0.0),
            ("radial (h = 0)", 0.0, 0.0, 0.0),
        ];
        for (name, e_lo, e_hi, periods) in regimes {
            let mut counts = Vec::new();
            let mut scalar = 0;
            for _ in 0..250 {
                let (states, h): (Vec<_>, Vec<f64>) = (0..8)
                    .map(|_| {
                        let e = rng.range(e_lo, e_hi);
                        if name.starts_with("radial") {
                            // falling in or flying out along a line, bound or not
                            let (r, v) = (rng.range(0.5, 2.0), rng.range(-1.5, 1.5));
                            return (([r, 0.0, 0.0], [v, 0.0, 0.0]), rng.range(-0.3, 0.3));
                        }
                        // a = 1 (P = 2π) for ellipses, q = 1 otherwise
                        let nu = anomaly(&mut rng, e);
                        let q = if periods > 0.0 { 1.0 - e } else { 1.0 };
                        let st = state(&mut rng, 1.0, q, e, nu);
                        let t = if periods > 0.0 {
                            TAU * rng.range(-periods, periods)
                        } else {
                            rng.range(-20.0, 20.0)
                        };
                        (st, t)
                    })
                    .unzip();
                let (r, v) = block::<8>(&states);
                let h: Lanes<8> = std::array::from_fn(|l| h[l]);
                let flow = kepler_flow_times(1.0, &h, &r, &v);
                for l in 0..8 {
                    match flow.status[l] {
                        LaneStatus::Lanes { iterations } => counts.push(iterations),
                        LaneStatus::Scalar { iterations } => {
                            counts.push(iterations);
                            scalar += 1
                        }
                        LaneStatus::Failed(e) => assert_eq!(e, SolverError::Singular, "{name}"),
                    }
                }
            }
            counts.sort_unstable();
            let (median, p99) = (counts[counts.len() / 2], counts[counts.len() * 99 / 100]);
            eprintln!(
                "{name}: median {median}, p99 {p99}, max {}, scalar solver {:.1} %",
                counts[counts.len() - 1],
                100.0 * scalar as f64 / counts.len() as f64
            );
            assert!(p99 <= MAX_ITER + 8, "{name}");
        }
    }
}
