//! Exact two-body (Kepler) propagation by universal variables.
//!
//! The flow of `r'' = -gm r / |r|^3` over a time `t` is written with the
//! Lagrange coefficients `f, g, fdot, gdot` (Battin §4.5, Danby §6.9,
//! Vallado alg. 8), evaluated through the Stiefel–Scheifele "G-functions"
//! of the universal anomaly `s` (as in Wisdom & Hernandez 2015):
//!
//! ```text
//!   beta = 2 gm / r0 - v0^2        eta = r0 . v0        zeta = gm - beta r0
//!   G_k(s) = s^k c_k(beta s^2)     (c_k: Stumpff functions)
//!   Kepler's equation:  t = r0 s + eta G2(s) + zeta G3(s)      (dt/ds = r)
//!   r(s)  = r0 + eta G1(s) + zeta G2(s)
//!   f - 1 = -gm G2 / r0            g        = r0 G1 + eta G2
//!   fdot  = -gm G1 / (r0 r)        gdot - 1 = -gm G2 / r
//! ```
//!
//! One formulation covers ellipses, parabolas and hyperbolas; nothing
//! divides by `1 - e`, so it stays well behaved as `e -> 1`.
//!
//! Numerical design:
//! * Internally the problem is made dimensionless (`|r0| = 1`, `gm = 1`),
//!   so results do not depend on the units and no intermediate over- or
//!   underflows before the answer itself would.
//! * The increments `f - 1` and `gdot - 1` are formed directly from `G2`
//!   (never as `f - 1.0`), and `g = r0 G1 + eta G2` stays bounded for bound
//!   orbits (the textbook `g = t - gm G3` cancels badly for long times).
//! * Stumpff functions: 12-term Taylor series (Estrin) for `|beta s^2| < 2.5`,
//!   half-angle trigonometric / hyperbolic forms beyond, so `G3` never loses
//!   more than a couple of bits to cancellation.
//! * Bound orbits: `t` is reduced to `[-P/2, P/2]` with the exact `%` before
//!   solving, so very long times cost the same as short ones.  (The period
//!   itself is known only to a relative `~eps`, so after `N` periods the
//!   phase carries an error `~eps N`: this is the conditioning of the
//!   problem, shared by any double-precision method.)
//! * Negative times are mapped to positive ones by time reversal
//!   (`s -> -s`, `eta -> -eta`), so the solver only sees `t > 0`, `s > 0`;
//!   `propagate(r, v, -t)` is bit-for-bit the time reverse of
//!   `propagate(r, -v, t)`.
//! * Kepler's equation `F(s) = 0` is monotone (`F' = r >= 0`).  It is solved
//!   by the Laguerre–Conway iteration (n = 5) from a regime-dependent starter
//!   (5th-order series reversion for short arcs, the parabolic cubic of
//!   Barker's equation for near-parabolic arcs, Danby's starters in the
//!   eccentric / hyperbolic anomaly otherwise), inside a bracket `[lo, hi]`
//!   that is known a priori and shrunk by every evaluation.  A step that
//!   leaves the bracket is replaced by bisection.  The iteration stops as
//!   soon as the error left by the step just computed, estimated from the
//!   method's error constant (`K ds^3`), is below round-off; the
//!   G-functions are then carried to the root by a 4th-order Taylor shift
//!   instead of being evaluated again.  A typical integrator drift
//!   (`dt <~ P/20`, moderate `e`) costs a single Stumpff evaluation.
//! * Far-out hyperbolas: for `x = sqrt(-beta) s >~ 1.6` the terms
//!   `eta G2`, `zeta G3` (and `G1`, `eta G2` in `g`) grow like `e^(2|H0|)` and
//!   cancel when the orbit starts far out.  There `F`, `r` and `g` are
//!   evaluated from `e e^(+-H0)` (the small one obtained as `e^2` over the
//!   large one, `e^2 = 1 - beta h^2` from the cross product), i.e. as the
//!   hyperbolic Kepler equation, in which nothing large cancels.
//! * Work is capped (`MAX_ITER` evaluations, then `Err(NoConvergence)`):
//!   nothing loops unboundedly and no input panics.  In 3 million random
//!   orbits (`e` from 0 to 1e6, `1 - e` and `e - 1` down to 1e-16, times
//!   over 30 decades) the solver never needed more than 5 evaluations.
//!
//! Input range: any finite `gm > 0`, `r0 != 0`, `v0`, `t` such that
//! `|r0| / gm`, `gm / |r0|`, `|v0|^2 |r0| / gm` and the result are
//! representable; otherwise `Err(NonFinite)`.
//!
//! Accuracy, measured against a 60-digit mpmath reference (classical
//! Kepler / Barker equations, independent of this code) on random orbits,
//! as the relative position error (max over 300 orbits per row): it stays
//! within a few times (median 0.5x, worst ~15-30x) the problem's own
//! conditioning, i.e. the effect of 1-ulp perturbations of the inputs.
//!
//! ```text
//!   ellipse e <= 0.6,  |t| <= P          <= 1.1e-14 (typically 1e-16)
//!   ellipse e = 0.9,   |t| <= P             1.9e-14
//!   ellipse e <= 0.6,  P < |t| <= 1e4 P   ~2e-15 per period (eps*N conditioning)
//!   ellipse e = 0.9,   P < |t| <= 1e4 P   ~1e-13 per period
//!   ellipse e = 0.99 / 0.999 / 0.9999 / 0.99999 / 1-1e-7, |t| <= P:
//!       99th percentile 2e-13 / 3e-12 / 2e-11 / 2e-10 / 2e-8
//!       (the conditioning grows like (1-e)^-1.5 near pericentre)
//!   parabola (exact), |t| <= 1e4 q^1.5/sqrt(gm)   5e-15
//!   hyperbola e >= 1.1, |t| <= 1e6/n      <= 6e-15 (one 4e-14 at e = 2)
//!   hyperbola e = 1.001 / 1+1e-5 / 1+1e-7, |t| <= 1e6/n: 2e-13 / 3e-11 / 2e-9
//!   hyperbola from far in to far out     <= 4e-13 (conditioning ~3e-14)
//! ```
//!
//! Conservation: energy to ~4e-15 and angular momentum to ~1e-13 of the
//! scale of their terms.

//! Speed (release build, 2.6 GHz Xeon, one call, latency-bound):
//! ~90 ns for an integrator drift (`dt = P/100`, `e < 0.1`), ~110 ns for
//! `e < 0.9`; ~200 ns for arbitrary times (2 evaluations on average),
//! ~235 ns for `0.99 < e < 0.9999`, ~190 ns for hyperbolas.

// `!(x > y)` is used on purpose throughout: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::f64::consts::{PI, TAU};

use nalgebra::Vector3;

use super::dd::Dd;

/// Lagrange coefficients of the Kepler flow over time t, written so that the
/// increments are accurate (f-1 and gdot-1 are computed directly, never as f - 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagrangeCoefficients {
    pub f_minus_1: f64,
    pub g: f64,
    pub fdot: f64,
    pub gdot_minus_1: f64,
}

/// Why a propagation could not be carried out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverError {
    /// An input is NaN or infinite, or a quantity (or the result) overflows.
    NonFinite,
    /// Kepler's equation was not solved within the iteration budget.
    NoConvergence,
    /// `r == 0` (initially, or finally: a radial collision) or `gm <= 0`.
    Singular,
}

impl core::fmt::Display for SolverError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SolverError::NonFinite => "non-finite input or overflow in the Kepler solver",
            SolverError::NoConvergence => "Kepler's equation did not converge",
            SolverError::Singular => "singular two-body state (r = 0 or gm <= 0)",
        })
    }
}

impl std::error::Error for SolverError {}

/// Hard cap on evaluations of Kepler's equation (each costs one Stumpff
/// evaluation).  Laguerre–Conway needs 1–5; bisection from the a-priori
/// bracket needs fewer than ~130.
const MAX_ITER: u32 = 200;
/// After this many evaluations only bisection is used.
const LAGUERRE_ITER: u32 = 40;
/// Series / closed-form switch for the Stumpff functions (`|beta s^2|`).
const Z_SERIES: f64 = 2.5;
/// Mean-anomaly travel below which the parabolic starter is used: the
/// eccentric-anomaly travel is then at most `(24 * 0.04)^(1/3) ~ 1`.
const MT_SMALL: f64 = 0.04;

#[inline]
fn all_finite(a: [f64; 3]) -> bool {
    a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
}

/// Euclidean norm; rescales when the plain sum of squares would under- or overflow.
#[inline]
fn scaled_norm(a: &Vector3<f64>) -> f64 {
    let s = a.norm_squared();
    if s > 1e-290 && s < 1e290 {
        return s.sqrt();
    }
    let m = a.amax();
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * a.unscale(m).norm()
}

/// `c2(z) = (1 - cos sqrt z) / z` and `c3(z) = (sqrt z - sin sqrt z) / z^(3/2)`
/// by their Taylor series (Estrin's scheme, 12 terms); accurate to an ulp or
/// two for `|z| <= 2.5`.
#[inline(always)]
pub(crate) fn stumpff_c2_c3_series(z: f64) -> (f64, f64) {
    // 1/(2k+2)! and 1/(2k+3)!, k = 0..11
    const C2: [f64; 12] = [
        1.0 / 2.0,
        1.0 / 24.0,
        1.0 / 720.0,
        1.0 / 40320.0,
        1.0 / 3628800.0,
        1.0 / 479001600.0,
        1.0 / 87178291200.0,
        1.0 / 20922789888000.0,
        1.0 / 6402373705728000.0,
        1.0 / 2432902008176640000.0,
        1.0 / 1.1240007277776077e21,
        1.0 / 6.204484017332394e23,
    ];
    const C3: [f64; 12] = [
        1.0 / 6.0,
        1.0 / 120.0,
        1.0 / 5040.0,
        1.0 / 362880.0,
        1.0 / 39916800.0,
        1.0 / 6227020800.0,
        1.0 / 1307674368000.0,
        1.0 / 355687428096000.0,
        1.0 / 121645100408832000.0,
        1.0 / 51090942171709440000.0,
        1.0 / 2.585201673888498e22,
        1.0 / 1.5511210043330986e25,
    ];
    #[inline(always)]
    fn estrin(c: &[f64; 12], y: f64, y2: f64, y4: f64) -> f64 {
        let p0 = (c[0] + c[1] * y) + y2 * (c[2] + c[3] * y);
        let p1 = (c[4] + c[5] * y) + y2 * (c[6] + c[7] * y);
        let p2 = (c[8] + c[9] * y) + y2 * (c[10] + c[11] * y);
        p0 + y4 * (p1 + y4 * p2)
    }
    let y = -z;
    let y2 = y * y;
    let y4 = y2 * y2;
    (estrin(&C2, y, y2, y4), estrin(&C3, y, y2, y4))
}

/// `[G0, G1, G2, G3](s)` for energy parameter `beta`, with
/// `sb = sqrt(|beta|)` and `ib = 1/|beta|` (unused when beta == 0).
#[inline]
fn g_functions(beta: f64, sb: f64, ib: f64, s: f64) -> [f64; 4] {
    let s2 = s * s;
    let z = beta * s2;
    if z.abs() < Z_SERIES {
        let (c2, c3) = stumpff_c2_c3_series(z);
        [1.0 - z * c2, s * (1.0 - z * c3), s2 * c2, s2 * s * c3]
    } else if z > 0.0 {
        // ellipse: x = sqrt(beta) s; half-angle forms keep 1 - cos x exact
        let (sh, ch) = (0.5 * sb * s).sin_cos();
        let g1 = 2.0 * sh * ch / sb;
        let g2 = 2.0 * sh * sh * ib;
        [1.0 - 2.0 * sh * sh, g1, g2, (s - g1) * ib]
    } else {
        // hyperbola: x = sqrt(-beta) s
        let ex = (0.5 * sb * s).exp();
        let ei = 1.0 / ex;
        let sh = 0.5 * (ex - ei);
        let ch = 0.5 * (ex + ei);
        let g1 = 2.0 * sh * ch / sb;
        let g2 = 2.0 * sh * sh * ib;
        [1.0 + 2.0 * sh * sh, g1, g2, (g1 - s) * ib]
    }
}

/// `G(s + d)` from `G(s)` by the 4th-order Taylor expansion
/// (`G_k' = G_{k-1}`, `G_0' = -beta G_1`); remainder `O(d^5)`.  Written with
/// `q = beta d^2` so that no power of `d` beyond the natural size of `G_k`
/// is formed.
#[inline(always)]
pub(crate) fn g_shift(g: [f64; 4], beta: f64, d: f64) -> [f64; 4] {
    let q = beta * d * d;
    let q6 = 1.0 - q * (1.0 / 6.0);
    let q12 = 1.0 - q * (1.0 / 12.0);
    let q24 = q * (0.5 - q * (1.0 / 24.0));
    let hd2 = 0.5 * d * d;
    [
        g[0] - (beta * g[1] * d * q6 + g[0] * q24),
        g[1] + (d * g[0] * q6 - g[1] * q24),
        g[2] + (d * g[1] * q6 + hd2 * g[0] * q12),
        g[3] + (d * g[2] + hd2 * g[1] * q12 + hd2 * d * (1.0 / 3.0) * g[0]),
    ]
}

/// The orbit in the solver's units (`|r0| = 1`, `gm = 1`), after time
/// reversal (`eta` is `sign(t) r0.v0`).
#[derive(Clone, Copy)]
struct Orbit {
    eta: f64,
    /// `|v0|^2 - 1` (= `1 - beta`; `e cos E0` or `e cosh H0`)
    zeta: f64,
    /// `2 - |v0|^2`
    beta: f64,
    /// `sqrt(|beta|)`
    sb: f64,
    /// `1/|beta|` (0 if beta == 0)
    ib: f64,
    /// Hyperbolas only: `A = e e^{+H0} = zeta + eta sb` and
    /// `B = e e^{-H0} = zeta - eta sb`, each without cancellation (the small
    /// one as `e^2` over the large one, with `e^2 = 1 - beta h^2` from the
    /// cross product).
    hyp_a: f64,
    hyp_b: f64,
    /// `A - 1` and `B - 1` (for `g`), the large one's as `|beta| +- eta sb`, a sum of
    /// like-signed terms.
    hyp_a_m1: f64,
    hyp_b_m1: f64,
}

/// Everything the solver needs at one value of `s`.
#[derive(Clone, Copy)]
struct Eval {
    /// `[G0, G1, G2, G3](s)`
    g: [f64; 4],
    /// `G1 + eta G2` (= `g` in solver units)
    gg: f64,
    /// Kepler's equation `F = s + eta G2 + zeta G3 - tau`
    f: f64,
    /// `F' = r`
    fp: f64,
    /// `F'' = dr/ds`
    fpp: f64,
}

/// Whether `evaluate` uses its far-hyperbolic form at `s`.
#[inline]
fn far_hyperbolic(beta: f64, s: f64) -> bool {
    beta < 0.0 && beta * s * s <= -Z_SERIES
}

/// Kepler's equation, its derivatives and the G-functions at `s`.
#[inline]
fn evaluate(o: &Orbit, s: f64, tau: f64) -> Eval {
    let Orbit {
        eta,
        zeta,
        beta,
        sb,
        ib,
        ..
    } = *o;
    if far_hyperbolic(beta, s) {
        return far_evaluate(o, s, (0.5 * (sb * s)).exp(), tau);
    }
    let g = g_functions(beta, sb, ib, s);
    Eval {
        g,
        gg: g[1] + eta * g[2],
        f: s + eta * g[2] + zeta * g[3] - tau,
        fp: 1.0 + eta * g[1] + zeta * g[2],
        fpp: eta * g[0] + zeta * g[1],
    }
}

/// `evaluate`'s far-hyperbolic form at `s`, given `ex = e^(x/2)`, `x = sqrt(-beta) s >~ 1.6`.
///
/// When the orbit starts far out, eta G2 and zeta G3 (and G1 and eta G2) grow like
/// e^(2|H0|) and cancel.  With e sinh(H0 + x) = (A e^x - B e^-x)/2,
/// e cosh(H0 + x) = (A e^x + B e^-x)/2 and zeta = |beta| + 1 this is hyperbolic
/// Kepler's equation, in which nothing large cancels:
///   F |beta|^(3/2) = e sinh(H0 + x) - e sinh H0 - x - n tau
///   r |beta|       = e cosh(H0 + x) - 1
///   g |beta|^(3/2) = e sinh(H0 + x) - e sinh H0 - sinh x
///                  = sinh(x/2) ((A - 1) e^(x/2) + (B - 1) e^(-x/2))
/// The last form of `g`: the first one cancels by e/(e - 1) from near the pericentre
/// (measured: 7.6 eps |r| at e < 1.5, 2.8 in the product form).
#[inline]
fn far_evaluate(o: &Orbit, s: f64, ex: f64, tau: f64) -> Eval {
    let Orbit {
        eta,
        sb,
        ib,
        hyp_a,
        hyp_b,
        hyp_a_m1,
        hyp_b_m1,
        ..
    } = *o;
    let x = sb * s;
    let ei = 1.0 / ex;
    let sh = 0.5 * (ex - ei);
    let ch = 0.5 * (ex + ei);
    let sinhx = 2.0 * sh * ch;
    let g1 = sinhx / sb;
    let g = [1.0 + 2.0 * sh * sh, g1, 2.0 * sh * sh * ib, (g1 - s) * ib];
    let ap = 0.5 * hyp_a * (ex * ex);
    let bm = 0.5 * hyp_b * (ei * ei);
    let d = (ap - bm) - eta * sb;
    let ib3 = ib / sb;
    Eval {
        g,
        gg: sh * (hyp_a_m1 * ex + hyp_b_m1 * ei) * ib3,
        f: (d - x) * ib3 - tau,
        fp: ((ap + bm) - 1.0) * ib,
        fpp: (ap - bm) / sb,
    }
}

/// What the Lagrange coefficients need at the root `s` (to round-off).
///
/// In the far-hyperbolic form everything is a function of `e^(x/2)`, which a double `s`
/// fixes only to `x` ulp (x up to ~10 for drifts of hundreds of periods' worth of mean
/// anomaly: measured 11.7 eps |r| at e > 3): one more Newton step, below an ulp of `s`,
/// moves `e^(x/2)` to the root to first order.
#[inline]
fn root_at(o: &Orbit, s: f64, tau: f64) -> Result<Root, SolverError> {
    let ev = evaluate(o, s, tau);
    if !far_hyperbolic(o.beta, s) {
        return root_of(&ev);
    }
    let ds = -ev.f / ev.fp;
    let ex = (0.5 * (o.sb * s)).exp();
    root_of(&far_evaluate(o, s + ds, ex + ex * (0.5 * o.sb * ds), tau))
}

/// Result of the solver: `G1, G2, G1 + eta G2, r` at the root.
#[derive(Clone, Copy)]
struct Root {
    g1: f64,
    g2: f64,
    gg: f64,
    r: f64,
}

#[inline]
fn root_of(e: &Eval) -> Result<Root, SolverError> {
    let r = Root {
        g1: e.g[1],
        g2: e.g[2],
        gg: e.gg,
        r: e.fp,
    };
    if r.g1.is_finite() && r.g2.is_finite() && r.gg.is_finite() && r.r.is_finite() {
        Ok(r)
    } else {
        Err(SolverError::NonFinite)
    }
}

/// Root of the monotone cubic `(c/6) s^3 + (eta/2) s^2 + s = tau`
/// (Cardano), used as a starter; `c >= 1` makes it monotone.
#[inline]
fn cubic_starter(c: f64, eta: f64, tau: f64) -> f64 {
    let b = 3.0 * eta / c;
    let cc = 6.0 / c;
    let d = -6.0 * tau / c;
    let p = (cc - b * b * (1.0 / 3.0)).max(0.0);
    let q = b * b * b * (2.0 / 27.0) - b * cc * (1.0 / 3.0) + d;
    let sq = (0.25 * q * q + p * p * p * (1.0 / 27.0)).sqrt();
    let a1 = -(0.5 * q.abs() + sq).cbrt().copysign(q);
    let w = if a1 != 0.0 { a1 - p / (3.0 * a1) } else { 0.0 };
    w - b * (1.0 / 3.0)
}

/// Starting value for `s` (`tau > 0`; `mt` = mean-anomaly travel).
#[inline]
fn starter(o: &Orbit, mt: f64, tau: f64) -> f64 {
    let Orbit {
        eta,
        zeta,
        beta,
        sb,
        ..
    } = *o;
    // Short arcs: reversion of the 5th-order series
    // t = s + eta s^2/2 + zeta s^3/6 - beta eta s^4/24 - beta zeta s^5/120.
    let y = tau;
    let t2 = 0.5 * eta * y;
    let t3 = zeta * (1.0 / 6.0) * y * y;
    let t4 = -beta * y * y * t2 * (1.0 / 12.0);
    let t5 = -beta * y * y * t3 * (1.0 / 20.0);
    let b2 = -t2;
    let b3 = 2.0 * t2 * t2 - t3;
    let b4 = -5.0 * t2 * t2 * t2 + 5.0 * t2 * t3 - t4;
    let b5 = 14.0 * t2 * t2 * t2 * t2 - 21.0 * t2 * t2 * t3 + 6.0 * t2 * t4 + 3.0 * t3 * t3 - t5;
    if b2.abs() < 0.15 && b3.abs() < 0.02 && b4.abs() < 3e-3 && b5.abs() < 5e-4 {
        return y * (1.0 + (b2 + (b3 + (b4 + b5))));
    }
    if !(mt >= MT_SMALL) {
        // |beta| s^2 <~ 1: the parabolic cubic (Barker's equation)
        cubic_starter(zeta.max(1.0), eta, tau)
    } else if beta > 0.0 {
        // Danby's starter E = M + 0.85 e sign(sin M), in x = E - E0
        let ec = zeta; // e cos E0
        let es = eta * sb; // e sin E0
        let e = (ec * ec + es * es).sqrt();
        let e0 = es.atan2(ec);
        let mut m = e0 - es + mt;
        if m > PI {
            m -= TAU;
        } else if m < -PI {
            m += TAU;
        }
        (mt - es + 0.85 * e * m.signum()) / sb
    } else {
        // Danby's hyperbolic starter H = sign(M) ln(2|M|/e + 1.8), x = H - H0
        let ec = zeta; // e cosh H0
        let es = eta * sb; // e sinh H0
        let e = (ec * ec - es * es).max(1.0).sqrt();
        let h0 = ((ec + es).max(f64::MIN_POSITIVE) / e).ln();
        let m = es - h0 + mt;
        let h = (2.0 * m.abs() / e + 1.8).ln().copysign(m);
        (h - h0) / sb
    }
}

/// `starter` for an orbit given in the solver's units (`tau > 0`), for the lane solver's
/// cold lanes.
pub(crate) fn cold_starter(eta: f64, zeta: f64, beta: f64, tau: f64) -> f64 {
    let sb = beta.abs().sqrt();
    let ib = if beta != 0.0 { 1.0 / beta.abs() } else { 0.0 };
    let orbit = Orbit {
        eta,
        zeta,
        beta,
        sb,
        ib,
        hyp_a: 0.0,
        hyp_b: 0.0,
        hyp_a_m1: 0.0,
        hyp_b_m1: 0.0,
    };
    starter(&orbit, beta.abs() * sb * tau, tau)
}

/// Upper bound on the root for `beta <= 0`: there `d2r/ds2 = 1 - beta r >= 1`,
/// so `t >= s + eta s^2/2 + s^3/6`; and `r >= 1` when `eta >= 0`.
#[cold]
#[inline(never)]
fn apriori_hi(eta: f64, tau: f64) -> f64 {
    1.001
        * if eta >= 0.0 {
            tau.min((6.0 * tau).cbrt())
        } else {
            (-6.0 * eta).max((12.0 * tau).cbrt())
        }
}

/// Solves `s + eta G2(s) + zeta G3(s) = tau` for `s > 0` (`tau > 0`).
/// `mt = n tau` is the mean-anomaly travel (`<= pi` for ellipses after the
/// period reduction).  Returns what the Lagrange coefficients need at the
/// root, and the number of evaluations.
fn solve(o: &Orbit, tau: f64, mt: f64) -> Result<(Root, u32), SolverError> {
    let Orbit { eta, beta, sb, .. } = *o;

    // Bracket of the root.  Ellipses: x = E - E0 satisfies
    // Mt/(1+e) <= x <= Mt + 2e.  Otherwise the upper end is only worked out
    // if bisection is ever needed.
    let mut lo: f64 = 0.0;
    let mut hi: f64 = f64::INFINITY;
    if beta > 0.0 {
        lo = 0.4999 * mt / sb;
        hi = (mt + 2.001) / sb;
        if !(lo >= 0.0 && lo.is_finite()) {
            lo = 0.0;
        }
        if !(hi < f64::MAX) {
            hi = f64::MAX;
        }
    }
    // whether F(hi) > 0 is known (a priori, or from a finite evaluation)
    let mut hi_verified = true;

    let mut s = starter(o, mt, tau);
    if !(s > lo && s < hi) {
        s = if s <= lo {
            lo
        } else if s >= hi {
            hi
        } else {
            0.5 * lo + 0.5 * hi
        };
    }

    let mut it: u32 = 0;
    while it < MAX_ITER {
        it += 1;
        let ev = evaluate(o, s, tau);
        let Eval { g, f, fp, fpp, .. } = ev;
        if !f.is_finite() {
            // overflow of the G-functions: only happens beyond the root
            hi = s;
            hi_verified = false;
        } else {
            if f < 0.0 {
                lo = s;
            } else {
                hi = s;
                hi_verified = true;
            }
            // Laguerre–Conway step (n = 5); F' = r >= 0, F'' = dr/ds
            let disc = (16.0 * fp * fp - 20.0 * f * fpp).abs().sqrt();
            let den = if fp >= 0.0 { fp + disc } else { fp - disc };
            let ds = -5.0 * f / den;
            // Error left by this Laguerre step, asymptotically K ds^3 with
            // K = (3/32) (F''/F')^2 - F'''/(6 F'), F''' = 1 - beta r.
            let ifp = 1.0 / fp;
            let kk =
                0.09375 * (fpp * ifp) * (fpp * ifp) + (1.0 - beta * fp).abs() * ifp * (1.0 / 6.0);
            let ads = ds.abs();
            if it <= LAGUERRE_ITER
                && ads <= 1e-3 * s
                && ads * sb <= 1e-3
                && 4.0 * kk * ads * ads * ads <= 1e-17 * s
            {
                // Converged: s + ds is the root to round-off.
                let sn = s + ds;
                if far_hyperbolic(beta, s) || far_hyperbolic(beta, sn) {
                    return root_at(o, sn, tau).map(|r| (r, it + 1));
                }
                // Carry G and r there by Taylor expansion instead of a new
                // evaluation (remainder <= (1e-3)^5 / 120; d2r/ds2 = 1 - beta r).
                let q = beta * ds * ds;
                let r = fp
                    + (ds * fpp * (1.0 - q * (1.0 / 6.0))
                        + 0.5 * ds * ds * (1.0 - beta * fp) * (1.0 - q * (1.0 / 12.0)));
                let gn = g_shift(g, beta, ds);
                return root_of(&Eval {
                    g: gn,
                    gg: gn[1] + eta * gn[2],
                    f: 0.0,
                    fp: r,
                    fpp: 0.0,
                })
                .map(|r| (r, it));
            }
            let cand = s + ds;
            if it <= LAGUERRE_ITER && cand > lo && cand < hi {
                s = cand;
                continue;
            }
        }
        // bisection (geometric while the bracket spans decades)
        if !(hi < f64::INFINITY) {
            hi = apriori_hi(eta, tau).max(2.0 * lo).min(f64::MAX);
        }
        let mid = if lo > 0.0 && hi > 16.0 * lo {
            lo.sqrt() * hi.sqrt()
        } else {
            lo + 0.5 * (hi - lo)
        };
        if hi - lo <= 4.5e-16 * hi || !(mid > lo && mid < hi) {
            if !hi_verified {
                // the root lies where the G-functions overflow
                return Err(SolverError::NonFinite);
            }
            return root_at(o, hi, tau).map(|r| (r, it + 1));
        }
        s = mid;
    }
    Err(SolverError::NoConvergence)
}

/// `beta`, `zeta`, `eta`, the time unit and its inverse in the solver's units, each
/// correctly rounded from the state (formed in double-double), when every magnitude lies
/// well inside the range where double-double products cannot overflow.
///
/// Why: in plain doubles each of them carries the roundings of the unit changes (`|r0|`,
/// its square root, their products), which act like perturbations of the input several
/// ulp in size, and near `e = 1` the plain `2 - |v0|²` keeps only an absolute eps of
/// `beta`. (Measured on far hyperbolas, 10^4 drifts of up to 1000 sqrt(q³/GM): worst
/// 13.5 -> 12.6 eps |r|; the rest of that error is still to be found.)
fn units_dd(gm: f64, r0: &Vector3<f64>, v0: &Vector3<f64>) -> Option<(f64, f64, f64, f64, f64)> {
    let within = |x: f64| (1e-100..=1e100).contains(&x);
    let (rr, vv) = (r0.norm_squared(), v0.norm_squared());
    if !(within(gm) && within(rr) && (within(vv) || vv == 0.0)) {
        return None;
    }
    let dot = |a: &Vector3<f64>, b: &Vector3<f64>| {
        Dd::prod(a[0], b[0])
            .add(Dd::prod(a[1], b[1]))
            .add(Dd::prod(a[2], b[2]))
    };
    let r0n = dot(r0, r0).sqrt();
    // |v0|² / vc², vc² = gm / |r0|
    let vv = dot(v0, v0).mul(r0n).div_f(gm);
    let eta = dot(r0, v0).div(r0n.mul_f(gm).sqrt());
    let time_unit = r0n.mul(r0n.div_f(gm).sqrt());
    let itime_unit = Dd::new(1.0).div(time_unit);
    Some((
        Dd::new(2.0).sub(vv).hi,
        vv.add_f(-1.0).hi,
        eta.hi,
        time_unit.hi,
        itime_unit.hi,
    ))
}

/// r(t) = r0 + f_minus_1*r0 + g*v0 ; v(t) = v0 + fdot*r0 + gdot_minus_1*v0
pub fn lagrange_coefficients(
    gm: f64,
    r0: [f64; 3],
    v0: [f64; 3],
    t: f64,
) -> Result<LagrangeCoefficients, SolverError> {
    lagrange_with_iterations(gm, r0, v0, t).map(|(c, _)| c)
}

/// As [`lagrange_coefficients`], also returning how many evaluations of
/// Kepler's equation were made (diagnostics; 0 when `t` reduces to 0).
#[inline]
pub(crate) fn lagrange_with_iterations(
    gm: f64,
    r0: [f64; 3],
    v0: [f64; 3],
    t: f64,
) -> Result<(LagrangeCoefficients, u32), SolverError> {
    const ZERO: LagrangeCoefficients = LagrangeCoefficients {
        f_minus_1: 0.0,
        g: 0.0,
        fdot: 0.0,
        gdot_minus_1: 0.0,
    };
    if !(gm.is_finite() && t.is_finite() && all_finite(r0) && all_finite(v0)) {
        return Err(SolverError::NonFinite);
    }
    if !(gm > 0.0) {
        return Err(SolverError::Singular);
    }
    let (r0v, v0v) = (Vector3::from(r0), Vector3::from(v0));
    let r0n = scaled_norm(&r0v);
    if r0n == 0.0 {
        return Err(SolverError::Singular);
    }
    if t == 0.0 {
        return Ok((ZERO, 0));
    }

    // Units: length |r0|, velocity vc = sqrt(gm/|r0|), time T = |r0|/vc.
    let igm = 1.0 / gm;
    let ir0 = 1.0 / r0n;
    let ivc = (r0n * igm).sqrt(); // 1/vc
    let vc = (gm * ir0).sqrt();
    let mut vv = v0v.norm_squared() * (r0n * igm); // |v0|^2 / vc^2
    let mut eta = r0v.dot(&v0v) * ir0 * ivc; // r0.v0 / (|r0| vc)
    if !(vv.is_finite() && eta.is_finite()) {
        // |v0|^2 or r0.v0 overflowed: scale before squaring
        let vs = v0v * ivc;
        vv = vs.norm_squared();
        eta = (r0v * ir0).dot(&vs);
    }
    let mut beta = 2.0 - vv;
    let mut zeta = vv - 1.0; // = 1 - beta
    let mut time_unit = r0n * ivc;
    let mut itime_unit = vc * ir0;
    if let Some(u) = units_dd(gm, &r0v, &v0v) {
        (beta, zeta, eta, time_unit, itime_unit) = u;
    }
    if !(vv.is_finite()
        && eta.is_finite()
        && time_unit.is_finite()
        && itime_unit.is_finite()
        && time_unit > 0.0
        && itime_unit > 0.0)
    {
        return Err(SolverError::NonFinite);
    }
    let sb = beta.abs().sqrt();
    let ib = if beta != 0.0 { 1.0 / beta.abs() } else { 0.0 };
    // mean motion (its hyperbolic analogue for beta < 0), solver units
    let n = beta.abs() * sb;

    // Bound orbit: reduce t to [-P/2, P/2] (the % is exact).
    let mut tr = t;
    if beta > 0.0 && tr.abs() * (n * itime_unit) > PI {
        let period = (TAU / n) * time_unit;
        if period.is_finite() && period > 0.0 {
            tr %= period;
            if tr > 0.5 * period {
                tr -= period;
            } else if tr < -0.5 * period {
                tr += period;
            }
        } else if period == 0.0 {
            return Err(SolverError::NonFinite);
        }
    }
    if tr == 0.0 {
        return Ok((ZERO, 0));
    }

    // Time reversal: solve for tau = |t| > 0 with eta -> sign(t) eta.
    let (sgn, tau_phys, eta_s) = if tr < 0.0 {
        (-1.0, -tr, -eta)
    } else {
        (1.0, tr, eta)
    };
    let tau = tau_phys * itime_unit;
    if !(tau.is_finite()) {
        return Err(SolverError::NonFinite);
    }
    if tau == 0.0 {
        // below the resolution of the solver's unit: first order is exact
        return Ok((LagrangeCoefficients { g: tr, ..ZERO }, 0));
    }
    let (mut hyp_a, mut hyp_b, mut hyp_a_m1, mut hyp_b_m1) = (0.0, 0.0, 0.0, 0.0);
    if beta < 0.0 {
        let h = (r0v * ir0).cross(&(v0v * ivc)); // solver units
        let e2 = 1.0 - beta * h.norm_squared(); // 1 + |beta| h^2
        let es = eta_s * sb;
        // zeta - 1 = -beta
        if es < 0.0 {
            hyp_b = zeta - es;
            hyp_b_m1 = -beta - es;
            hyp_a = e2 / hyp_b;
            hyp_a_m1 = hyp_a - 1.0;
        } else {
            hyp_a = zeta + es;
            hyp_a_m1 = -beta + es;
            hyp_b = e2 / hyp_a;
            hyp_b_m1 = hyp_b - 1.0;
        }
    }
    let orbit = Orbit {
        eta: eta_s,
        zeta,
        beta,
        sb,
        ib,
        hyp_a,
        hyp_b,
        hyp_a_m1,
        hyp_b_m1,
    };
    let (root, iters) = solve(&orbit, tau, n * tau)?;
    let r = root.r; // |r(t)| / |r0|
    if !(r > 0.0) {
        return Err(SolverError::Singular);
    }
    let ir = 1.0 / r;
    let c = LagrangeCoefficients {
        f_minus_1: -root.g2,
        g: sgn * root.gg * time_unit,
        fdot: -sgn * root.g1 * ir * itime_unit,
        gdot_minus_1: -root.g2 * ir,
    };
    if c.f_minus_1.is_finite()
        && c.g.is_finite()
        && c.fdot.is_finite()
        && c.gdot_minus_1.is_finite()
    {
        Ok((c, iters))
    } else {
        Err(SolverError::NonFinite)
    }
}

/// The state after time t.
pub fn propagate(
    gm: f64,
    r0: [f64; 3],
    v0: [f64; 3],
    t: f64,
) -> Result<([f64; 3], [f64; 3]), SolverError> {
    let c = lagrange_coefficients(gm, r0, v0, t)?;
    let mut r = [0.0; 3];
    let mut v = [0.0; 3];
    for k in 0..3 {
        r[k] = r0[k] + (c.f_minus_1 * r0[k] + c.g * v0[k]);
        v[k] = v0[k] + (c.fdot * r0[k] + c.gdot_minus_1 * v0[k]);
    }
    if all_finite(r) && all_finite(v) {
        Ok((r, v))
    } else {
        Err(SolverError::NonFinite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // ---------------------------------------------------------------- utils

    /// xorshift64* — small, deterministic, no dependencies.
    struct Rng(u64);
    impl Rng {
        fn new(seed: u64) -> Self {
            Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
        }
        fn u64(&mut self) -> u64 {
            let mut x = self.0;
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            self.0 = x;
            x.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// uniform in [0, 1)
        fn uni(&mut self) -> f64 {
            (self.u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.uni()
        }
        /// 10^U(a, b)
        fn log(&mut self, a: f64, b: f64) -> f64 {
            10f64.powf(self.range(a, b))
        }
        fn sign(&mut self) -> f64 {
            if self.u64() & 1 == 0 {
                1.0
            } else {
                -1.0
            }
        }
    }

    fn v(a: [f64; 3]) -> Vector3<f64> {
        Vector3::from(a)
    }
    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        v(a).dot(&v(b))
    }
    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        v(a).cross(&v(b)).into()
    }
    fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        (v(a) + v(b)).into()
    }
    fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        (v(a) - v(b)).into()
    }
    fn scale(k: f64, a: [f64; 3]) -> [f64; 3] {
        (v(a) * k).into()
    }
    fn neg(a: [f64; 3]) -> [f64; 3] {
        (-v(a)).into()
    }
    fn norm(a: [f64; 3]) -> f64 {
        v(a).norm()
    }
    fn rel(a: [f64; 3], b: [f64; 3]) -> f64 {
        (v(a) - v(b)).norm() / v(b).norm()
    }

    /// Orthonormal perifocal basis (P, Q) of a random orientation.
    fn random_basis(rng: &mut Rng) -> ([f64; 3], [f64; 3]) {
        let (inc, node, argp) = (rng.range(0.0, PI), rng.range(0.0, TAU), rng.range(0.0, TAU));
        let (ci, si, cn, sn, cw, sw) = (
            inc.cos(),
            inc.sin(),
            node.cos(),
            node.sin(),
            argp.cos(),
            argp.sin(),
        );
        let p = [cn * cw - sn * sw * ci, sn * cw + cn * sw * ci, sw * si];
        let q = [-cn * sw - sn * cw * ci, -sn * sw + cn * cw * ci, cw * si];
        (p, q)
    }

    /// State on a conic of pericentre distance q and eccentricity e at true anomaly nu.
    fn state_from_elements(
        gm: f64,
        q: f64,
        e: f64,
        nu: f64,
        basis: ([f64; 3], [f64; 3]),
    ) -> ([f64; 3], [f64; 3]) {
        let p = q * (1.0 + e);
        let r = p / (1.0 + e * nu.cos());
        let k = (gm / p).sqrt();
        let (pp, qq) = basis;
        let pos = add(scale(r * nu.cos(), pp), scale(r * nu.sin(), qq));
        let vel = add(scale(-k * nu.sin(), pp), scale(k * (e + nu.cos()), qq));
        (pos, vel)
    }

    fn energy(gm: f64, r: [f64; 3], v: [f64; 3]) -> f64 {
        0.5 * dot(v, v) - gm / norm(r)
    }

    /// Eccentricity vector and the perifocal basis of a state.
    fn perifocal(gm: f64, r: [f64; 3], v: [f64; 3]) -> (f64, [f64; 3], [f64; 3]) {
        let rn = norm(r);
        let h = cross(r, v);
        let ev = scale(
            1.0 / gm,
            sub(scale(dot(v, v) - gm / rn, r), scale(dot(r, v), v)),
        );
        let e = norm(ev);
        let p = scale(1.0 / e, ev);
        let q = scale(1.0 / norm(h), cross(h, p));
        (e, p, q)
    }

    /// Independent reference for ellipses: classical elements, mean anomaly,
    /// Kepler's equation E - e sin E = M by safeguarded Newton.
    fn kepler_ellipse_ref(gm: f64, r0: [f64; 3], v0: [f64; 3], t: f64) -> ([f64; 3], [f64; 3]) {
        let rn = norm(r0);
        let a = 1.0 / (2.0 / rn - dot(v0, v0) / gm);
        let (e, p, q) = perifocal(gm, r0, v0);
        let ecos = 1.0 - rn / a;
        let esin = dot(r0, v0) / (gm * a).sqrt();
        let e0 = esin.atan2(ecos);
        let n = (gm / (a * a * a)).sqrt();
        let m = (e0 - esin + n * t).rem_euclid(TAU);
        // |E - M| <= e
        let (mut lo, mut hi) = (m - e, m + e);
        let mut ea = if e < 0.8 { m + e * m.sin() } else { PI };
        for _ in 0..200 {
            let f = ea - e * ea.sin() - m;
            if f < 0.0 {
                lo = ea;
            } else {
                hi = ea;
            }
            let mut next = ea - f / (1.0 - e * ea.cos());
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - ea).abs() <= 1e-17 * (1.0 + ea.abs()) || next == ea {
                ea = next;
                break;
            }
            ea = next;
        }
        let b = a * (1.0 - e * e).sqrt();
        let r = a * (1.0 - e * ea.cos());
        let edot = n * a / r;
        let pos = add(scale(a * (ea.cos() - e), p), scale(b * ea.sin(), q));
        let vel = add(
            scale(-a * ea.sin() * edot, p),
            scale(b * ea.cos() * edot, q),
        );
        (pos, vel)
    }

    /// Independent reference for hyperbolas: e sinh H - H = M.
    fn kepler_hyperbola_ref(gm: f64, r0: [f64; 3], v0: [f64; 3], t: f64) -> ([f64; 3], [f64; 3]) {
        let rn = norm(r0);
        let a = -1.0 / (2.0 / rn - dot(v0, v0) / gm); // |a|
        let (e, p, q) = perifocal(gm, r0, v0);
        let esinh = dot(r0, v0) / (gm * a).sqrt();
        let h0 = (esinh / e).asinh();
        let n = (gm / (a * a * a)).sqrt();
        let m = esinh - h0 + n * t;
        let f = |h: f64| e * h.sinh() - h - m;
        let (mut lo, mut hi) = (-1.0f64, 1.0f64);
        while f(lo) > 0.0 {
            lo *= 2.0;
        }
        while f(hi) < 0.0 {
            hi *= 2.0;
        }
        let mut h = 0.5 * (lo + hi);
        for _ in 0..300 {
            let fh = f(h);
            if fh < 0.0 {
                lo = h;
            } else {
                hi = h;
            }
            let mut next = h - fh / (e * h.cosh() - 1.0);
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - h).abs() <= 1e-17 * (1.0 + h.abs()) || next == h {
                h = next;
                break;
            }
            h = next;
        }
        let b = a * (e * e - 1.0).sqrt();
        let hdot = n / (e * h.cosh() - 1.0);
        let pos = add(scale(a * (e - h.cosh()), p), scale(b * h.sinh(), q));
        let vel = add(
            scale(-a * h.sinh() * hdot, p),
            scale(b * h.cosh() * hdot, q),
        );
        (pos, vel)
    }

    /// Independent reference for exact parabolas: Barker's equation
    /// D + D^3/3 = sqrt(gm / (2 q^3)) (t - T), D = tan(nu/2), solved by Cardano.
    fn barker_ref(gm: f64, r0: [f64; 3], v0: [f64; 3], t: f64) -> ([f64; 3], [f64; 3]) {
        let h = cross(r0, v0);
        let qp = dot(h, h) / (2.0 * gm);
        let (_, p, q) = perifocal(gm, r0, v0);
        let d0 = dot(r0, v0) / (2.0 * gm * qp).sqrt();
        let k = (gm / (2.0 * qp * qp * qp)).sqrt();
        let mm = d0 + d0 * d0 * d0 / 3.0 + k * t;
        let w = 1.5 * mm.abs();
        let aa = (w + (w * w + 1.0).sqrt()).cbrt();
        let mut d = (aa - 1.0 / aa).copysign(mm);
        for _ in 0..3 {
            d -= (d + d * d * d / 3.0 - mm) / (1.0 + d * d);
        }
        let ddot = k / (1.0 + d * d);
        let pos = add(scale(qp * (1.0 - d * d), p), scale(2.0 * qp * d, q));
        let vel = add(scale(-2.0 * qp * d * ddot, p), scale(2.0 * qp * ddot, q));
        (pos, vel)
    }

    fn prop(gm: f64, r0: [f64; 3], v0: [f64; 3], t: f64) -> ([f64; 3], [f64; 3]) {
        match propagate(gm, r0, v0, t) {
            Ok(x) => x,
            Err(e) => panic!("propagate({gm:e}, {r0:?}, {v0:?}, {t:e}) failed: {e:?}"),
        }
    }

    // ---------------------------------------------------------------- tests

    #[test]
    fn t_zero_is_exact_identity() {
        let mut rng = Rng::new(1);
        for _ in 0..2000 {
            let gm = rng.log(-5.0, 5.0);
            let r0 = [
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            ];
            let v0 = [
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            ];
            for t in [0.0, -0.0] {
                let c = lagrange_coefficients(gm, r0, v0, t).unwrap();
                assert_eq!(
                    c,
                    LagrangeCoefficients {
                        f_minus_1: 0.0,
                        g: 0.0,
                        fdot: 0.0,
                        gdot_minus_1: 0.0
                    }
                );
                let (r, v) = propagate(gm, r0, v0, t).unwrap();
                assert_eq!((r, v), (r0, v0));
            }
        }
    }

    #[test]
    fn ellipses_match_keplers_equation() {
        let mut rng = Rng::new(2);
        let mut worst_long = 0.0f64;
        for &e in &[0.02, 0.1, 0.3, 0.6, 0.8, 0.9] {
            let mut worst_short = 0.0f64;
            for _ in 0..400 {
                let gm = rng.log(-2.0, 2.0);
                let q = rng.log(-1.0, 1.0);
                let (r0, v0) =
                    state_from_elements(gm, q, e, rng.range(-PI, PI), random_basis(&mut rng));
                let a = q / (1.0 - e);
                let period = TAU * (a * a * a / gm).sqrt();
                // short: 1e-6 .. 1 periods; long: 1 .. 1e4 periods
                for (periods, long) in [(rng.log(-6.0, 0.0), false), (rng.log(0.0, 4.0), true)] {
                    let t = rng.sign() * periods * period;
                    let (r, v) = prop(gm, r0, v0, t);
                    let (rr, vr) = kepler_ellipse_ref(gm, r0, v0, t);
                    // Beyond one period both sides carry the inherent phase
                    // error ~ eps * n t (the period itself is only known to eps).
                    let tol = 1.5e-13 * (1.0 + periods) / (1.0 - e);
                    let er = rel(r, rr) / tol;
                    let ev = rel(v, vr) / tol;
                    assert!(
                        er < 1.0 && ev < 1.0,
                        "e={e} t/P={} err r {:e} v {:e}",
                        t / period,
                        er * tol,
                        ev * tol
                    );
                    if long {
                        worst_long = worst_long.max(rel(r, rr) / (1.0 + periods));
                    } else {
                        worst_short = worst_short.max(rel(r, rr));
                    }
                }
            }
            // The problem's conditioning (and the double-precision reference's
            // error) grows like (1-e)^-1.5 near pericentre.
            eprintln!(
                "ellipse e={e} vs Kepler: worst rel. position error {worst_short:.2e} (t <= P)"
            );
            assert!(worst_short < 5e-14 / (1.0 - e).powf(1.5));
        }
        eprintln!(
            "ellipse vs Kepler: worst rel. position error {worst_long:.2e} per period (t <= 1e4 P)"
        );
    }

    #[test]
    fn circular_orbit_is_a_rotation() {
        // r0 = (1,0,0), v0 = (0,1,0), gm = 1: r(t) = (cos t, sin t, 0).
        let mut rng = Rng::new(3);
        for _ in 0..2000 {
            let t = rng.sign() * rng.log(-8.0, 3.0);
            let (r, v) = prop(1.0, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], t);
            let (s, c) = t.sin_cos();
            let tol = 1e-15 * (4.0 + t.abs());
            assert!(rel(r, [c, s, 0.0]) < tol, "t={t} {r:?}");
            assert!(rel(v, [-s, c, 0.0]) < tol, "t={t} {v:?}");
        }
    }

    #[test]
    fn hyperbolas_match_keplers_equation() {
        let mut rng = Rng::new(4);
        let mut worst = 0.0f64;
        for &e in &[1.05f64, 1.5, 3.0, 10.0, 100.0] {
            for _ in 0..400 {
                let gm = rng.log(-2.0, 2.0);
                let q = rng.log(-1.0, 1.0);
                let numax = (-1.0 / e).acos();
                let nu = rng.range(-0.9, 0.9) * numax;
                let (r0, v0) = state_from_elements(gm, q, e, nu, random_basis(&mut rng));
                let a = q / (e - 1.0);
                let tn = (a * a * a / gm).sqrt(); // 1/n
                let t = rng.sign() * rng.log(-6.0, 3.0) * tn;
                let (r, v) = prop(gm, r0, v0, t);
                let (rr, vr) = kepler_hyperbola_ref(gm, r0, v0, t);
                let er = rel(r, rr);
                let ev = rel(v, vr);
                assert!(
                    er < 1e-12 && ev < 1e-12,
                    "e={e} nu={nu} t n={} err r {er:e} v {ev:e}",
                    t / tn
                );
                worst = worst.max(er);
            }
        }
        eprintln!("hyperbola vs Kepler: worst rel. position error {worst:.2e}");
    }

    #[test]
    fn hyperbolic_flyby_from_far_in_to_far_out() {
        // Starting far out on the incoming branch, eta G2 and zeta G3 cancel
        // like (r0/q)^2; the solver's far-hyperbolic form must avoid that.
        let mut rng = Rng::new(14);
        let mut worst = 0.0f64;
        for &e in &[1.2f64, 2.0, 5.0, 30.0] {
            for _ in 0..200 {
                let numax = (-1.0 / e).acos();
                let far = rng.log(-4.0, -1.0);
                let nu = -(1.0 - far) * numax;
                let (r0, v0) = state_from_elements(1.0, 1.0, e, nu, random_basis(&mut rng));
                let a = 1.0 / (e - 1.0);
                let tn = (a * a * a).sqrt();
                let t = rng.log(0.0, 1.0) * 2.0 * {
                    // time to pericentre, from Kepler's equation
                    let (ee, _, _) = perifocal(1.0, r0, v0);
                    let hh = (dot(r0, v0) / a.sqrt() / ee).asinh();
                    (hh - ee * hh.sinh()) * tn
                };
                let (r, v) = prop(1.0, r0, v0, t);
                let (rr, vr) = kepler_hyperbola_ref(1.0, r0, v0, t);
                // conditioning (and the double reference's own error) ~ eps r0/q
                let k = norm(r0);
                let er = rel(r, rr) / k;
                let ev = rel(v, vr) / k;
                assert!(
                    er < 1e-15 && ev < 1e-15,
                    "e={e} r0={k:e} t={t:e}: {er:e} {ev:e}"
                );
                worst = worst.max(er.max(ev));
            }
        }
        eprintln!("flyby far in -> far out: worst rel. error {worst:.2e} x r0/q");
    }

    #[test]
    fn parabolas_match_barkers_equation() {
        // Exactly parabolic states: 2 gm / |r0| == |v0|^2 in floating point.
        let cases: [(f64, [f64; 3], [f64; 3]); 6] = [
            (2.0, [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]),
            (10.0, [3.0, 4.0, 0.0], [2.0, 0.0, 0.0]),
            (10.0, [3.0, 4.0, 0.0], [0.0, -2.0, 0.0]),
            (10.0, [0.0, 3.0, 4.0], [0.0, 0.0, 2.0]),
            (10.0, [0.0, 3.0, 4.0], [0.0, -2.0, 0.0]),
            (0.5, [0.0, 0.0, 4.0], [-0.5, 0.0, 0.0]),
        ];
        let mut rng = Rng::new(5);
        let mut worst = 0.0f64;
        for &(gm, r0, v0) in &cases {
            assert_eq!(2.0 * gm / norm(r0) - dot(v0, v0), 0.0);
            let h = cross(r0, v0);
            let qp = dot(h, h) / (2.0 * gm);
            let tq = (qp * qp * qp / gm).sqrt();
            for _ in 0..300 {
                let t = rng.sign() * rng.log(-6.0, 4.0) * tq;
                let (r, v) = prop(gm, r0, v0, t);
                let (rr, vr) = barker_ref(gm, r0, v0, t);
                let er = rel(r, rr);
                let ev = rel(v, vr);
                assert!(
                    er < 1e-13 && ev < 1e-13,
                    "{r0:?} {v0:?} t={t}: {er:e} {ev:e}"
                );
                worst = worst.max(er.max(ev));
            }
        }
        eprintln!("parabola vs Barker: worst rel. error {worst:.2e}");
    }

    #[test]
    fn continuous_across_the_parabola() {
        // From pericentre r0 = (1,0,0), gm = 2: |v0| = sqrt(2 (1+e)).
        // The state at fixed t must move smoothly, O(e - 1), through e = 1.
        let gm = 2.0;
        let r0 = [1.0, 0.0, 0.0];
        for &t in &[1e-3, 0.3, 3.0, 30.0, 3e3, -7.0] {
            let (rp, vp) = prop(gm, r0, [0.0, 2.0, 0.0], t);
            let (rb, vb) = barker_ref(gm, r0, [0.0, 2.0, 0.0], t);
            assert!(rel(rp, rb) < 1e-13 && rel(vp, vb) < 1e-13);
            for k in 4..=15 {
                let de = 10f64.powi(-k);
                for sgn in [-1.0, 1.0] {
                    let e = 1.0 + sgn * de;
                    let v0 = [0.0, (2.0 * (1.0 + e)).sqrt(), 0.0];
                    let (r, v) = prop(gm, r0, v0, t);
                    // d(state)/de is O(t^(2/3)) relative here; allow that with slack
                    let tol = 10.0 * de * (1.0 + t.abs()) + 1e-13;
                    assert!(
                        rel(r, rb) < tol && rel(v, vb) < tol,
                        "e=1{sgn:+}{de:e} t={t}: {:e} {:e}",
                        rel(r, rb),
                        rel(v, vb)
                    );
                }
            }
        }
    }

    #[test]
    fn near_parabolic_ellipses_conserve_and_compose() {
        let mut rng = Rng::new(6);
        for &e in &[0.99, 0.999, 0.9999, 0.99999, 1.0 - 1e-8] {
            for _ in 0..300 {
                let (r0, v0) =
                    state_from_elements(1.0, 1.0, e, rng.range(-3.0, 3.0), random_basis(&mut rng));
                let a = 1.0 / (1.0 - e);
                let period = TAU * a.powf(1.5);
                let t1 = rng.sign() * rng.log(-6.0, 1.0) * period;
                let t2 = rng.sign() * rng.log(-6.0, 1.0) * period;
                let (r1, v1) = prop(1.0, r0, v0, t1);
                let (r12, v12) = prop(1.0, r1, v1, t2);
                let (r3, v3) = prop(1.0, r0, v0, t1 + t2);
                // conservation, on the scale of the terms that cancel
                let escale = dot(v0, v0) + 1.0 / norm(r0) + dot(v1, v1) + 1.0 / norm(r1);
                let ctol = 2e-15 / (1.0 - e);
                let de = (energy(1.0, r1, v1) - energy(1.0, r0, v0)).abs() / escale;
                assert!(de < ctol, "e={e}: dE {de:e}");
                let dh = norm(sub(cross(r1, v1), cross(r0, v0)))
                    / (norm(r0) * norm(v0) + norm(r1) * norm(v1));
                assert!(dh < ctol, "e={e}: dh {dh:e}");
                // composition: ill-conditioned near pericentre, scale by 1/(1-e)^1.5
                let tol = 1e-14 / (1.0 - e).powf(1.5);
                assert!(
                    rel(r12, r3) < tol && rel(v12, v3) < tol,
                    "e={e}: {:e} {:e}",
                    rel(r12, r3),
                    rel(v12, v3)
                );
            }
        }
    }

    #[test]
    fn energy_and_angular_momentum_are_conserved() {
        let mut rng = Rng::new(7);
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..20000 {
            let e = match i % 4 {
                0 => rng.range(0.0, 0.9),
                1 => 1.0 - rng.log(-8.0, -1.0),
                2 => 1.0 + rng.log(-8.0, 1.0),
                _ => rng.range(0.0, 0.99),
            };
            let gm = rng.log(-3.0, 3.0);
            let q = rng.log(-2.0, 2.0);
            let nu = if e < 1.0 {
                rng.range(-PI, PI)
            } else {
                rng.range(-0.9, 0.9) * (-1.0 / e).acos()
            };
            let (r0, v0) = state_from_elements(gm, q, e, nu, random_basis(&mut rng));
            let tq = (q * q * q / gm).sqrt();
            let t = rng.sign() * rng.log(-6.0, 6.0) * tq;
            let (r, v) = prop(gm, r0, v0, t);
            // measured on the scale of the terms that cancel in E and h
            let escale = 0.5 * dot(v0, v0) + gm / norm(r0) + 0.5 * dot(v, v) + gm / norm(r);
            let de = (energy(gm, r, v) - energy(gm, r0, v0)).abs() / escale;
            let dh =
                norm(sub(cross(r, v), cross(r0, v0))) / (norm(r0) * norm(v0) + norm(r) * norm(v));
            worst = (worst.0.max(de), worst.1.max(dh));
            assert!(de < 1e-13 && dh < 1e-13, "e={e} t={t}: dE {de:e} dh {dh:e}");
        }
        eprintln!(
            "conservation: worst dE/E {:.2e}, dh/h {:.2e}",
            worst.0, worst.1
        );
    }

    #[test]
    fn composition_matches_single_step() {
        let mut rng = Rng::new(8);
        let mut worst = 0.0f64;
        for i in 0..6000 {
            let e = match i % 3 {
                0 => rng.range(0.0, 0.9),
                1 => rng.range(1.01, 5.0),
                _ => rng.range(0.0, 0.5),
            };
            let (r0, v0) =
                state_from_elements(1.0, 1.0, e, rng.range(-1.5, 1.5), random_basis(&mut rng));
            let t1 = rng.sign() * rng.log(-4.0, 1.3);
            let t2 = rng.sign() * rng.log(-4.0, 1.3);
            let (r1, v1) = prop(1.0, r0, v0, t1);
            let (r12, v12) = prop(1.0, r1, v1, t2);
            let (r3, v3) = prop(1.0, r0, v0, t1 + t2);
            let err = rel(r12, r3).max(rel(v12, v3));
            worst = worst.max(err);
            assert!(err < 5e-14, "e={e} t1={t1} t2={t2}: {err:e}");
        }
        eprintln!("composition: worst {worst:.2e}");
    }

    #[test]
    fn many_small_steps_equal_one_big_step() {
        // A drift loop like an integrator's: 1000 steps of P/100 (10 periods).
        let gm = 1.0;
        let (r0, v0) = state_from_elements(gm, 0.7, 0.3, 0.4, ([1.0, 0.0, 0.0], [0.0, 0.6, 0.8]));
        let a = 1.0f64;
        let period = TAU * (a * a * a / gm).sqrt();
        let dt = period / 100.0;
        let (mut r, mut v) = (r0, v0);
        for _ in 0..1000 {
            let (rn, vn) = prop(gm, r, v, dt);
            r = rn;
            v = vn;
        }
        let (rb, vb) = prop(gm, r0, v0, 1000.0 * dt);
        assert!(
            rel(r, rb) < 1e-12 && rel(v, vb) < 1e-12,
            "{:e} {:e}",
            rel(r, rb),
            rel(v, vb)
        );
    }

    #[test]
    fn negative_time_reverses() {
        let mut rng = Rng::new(9);
        for i in 0..6000 {
            let e = if i % 2 == 0 {
                rng.range(0.0, 0.95)
            } else {
                rng.range(1.0001, 5.0)
            };
            let (r0, v0) =
                state_from_elements(1.0, 1.0, e, rng.range(-1.5, 1.5), random_basis(&mut rng));
            let t = rng.log(-6.0, 4.0);
            // exact time-reversal symmetry: flow(r, v, -t) = R flow(r, -v, t)
            let (rb, vb) = prop(1.0, r0, v0, -t);
            let (rf, vf) = prop(1.0, r0, neg(v0), t);
            assert_eq!((rb, vb), (rf, neg(vf)));
            // there and back again
            let (r1, v1) = prop(1.0, r0, v0, t);
            let (r2, v2) = prop(1.0, r1, v1, -t);
            // hyperbolas: coming back from far out is conditioned like |r1|/|r0|
            let tol = if e < 1.0 {
                1e-13 * (1.0 + t)
            } else {
                2e-13 + 2e-14 * norm(r1) / norm(r0)
            };
            assert!(
                rel(r2, r0) < tol && rel(v2, v0) < tol,
                "e={e} t={t}: {:e} {:e}",
                rel(r2, r0),
                rel(v2, v0)
            );
        }
    }

    #[test]
    fn tiny_times() {
        let gm = 1.3;
        let r0 = [0.3, -1.1, 0.4];
        let v0 = [0.9, 0.2, -0.35];
        let r0n = norm(r0);
        for &t in &[
            1e-3, 1e-8, 1e-20, 1e-150, 1e-300, 1e-310, 5e-324, -5e-324, -1e-12,
        ] {
            let c = lagrange_coefficients(gm, r0, v0, t).unwrap();
            // f - 1 = -u t^2/2 + u w t^3/2 + ..., g = t - u t^3/6 + u w t^4/4 + ...
            // with u = gm/r0^3, w = r0.v0/r0^2
            let u = gm / r0n.powi(3);
            let w = dot(r0, v0) / (r0n * r0n);
            let g_ser = t - u * t * t * t / 6.0 + u * w * t.powi(4) / 4.0;
            let f_ser = -u * t * t / 2.0 + u * w * t * t * t / 2.0;
            assert!(
                (c.g - g_ser).abs() <= 4e-16 * t.abs() + t.abs().powi(5),
                "t={t:e}: g {:e}",
                c.g
            );
            assert!(
                (c.f_minus_1 - f_ser).abs() <= 4e-16 * f_ser.abs() + t.abs().powi(4) + 1e-320,
                "t={t:e}: f-1 {:e} vs {:e}",
                c.f_minus_1,
                f_ser
            );
            assert!(c.fdot.abs() <= 2.0 * gm * t.abs() / r0n.powi(3) + 1e-320);
            let (r, v) = prop(gm, r0, v0, t);
            assert!(rel(r, r0) <= 2.0 * t.abs() * norm(v0) / r0n + 1e-16);
            assert!(rel(v, v0) <= 2.0 * t.abs() * gm / (r0n * r0n * norm(v0)) + 1e-16);
        }
    }

    #[test]
    fn long_times_are_reduced_modulo_the_period() {
        let gm = 1.0;
        let (r0, v0) = state_from_elements(gm, 0.5, 0.5, 1.0, ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]));
        let period = TAU; // a = 1
        let tau = 0.37;
        let (rt, vt) = prop(gm, r0, v0, tau);
        for &k in &[1.0, 10.0, 1e3, 1e6, 1e9, -1e9] {
            let (r, v) = prop(gm, r0, v0, tau + k * period);
            // inherent: t and P carry relative error eps, so the phase ~ eps k
            let tol = 1e-14 * (10.0 + 3.0 * k.abs());
            assert!(
                rel(r, rt) < tol && rel(v, vt) < tol,
                "k={k}: {:e}",
                rel(r, rt)
            );
        }
        // absurdly long times still return a point on the orbit
        for &t in &[1e100, -1e200, 1e300, f64::MAX, -f64::MAX] {
            let (r, v) = prop(gm, r0, v0, t);
            assert!((energy(gm, r, v) - energy(gm, r0, v0)).abs() < 1e-14);
            assert!(rel(cross(r, v), cross(r0, v0)) < 1e-14);
        }
        // hyperbolic: very long times are fine until the result overflows
        let (r, v) = prop(1.0, [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], 1e12);
        assert!((energy(1.0, r, v) - 1.0).abs() < 1e-12 && norm(r) > 1e12);
        let _ = propagate(1.0, [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], f64::MAX);
    }

    #[test]
    fn radial_orbits() {
        // Rectilinear motion (h = 0) is handled while r > 0.
        let gm = 1.0;
        // outward escape: energy conserved, stays on the line
        let (r, v) = prop(gm, [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], 10.0);
        assert!(r[1] == 0.0 && r[2] == 0.0 && r[0] > 1.0 && v[1] == 0.0);
        assert!((energy(gm, r, v) - 1.0).abs() < 1e-13);
        // fall from rest: r(t) from the degenerate Kepler equation
        // r = (1 - cos E)/2 * 2a... with r0 = 1 at apocentre, a = 1/2:
        // t = sqrt(a^3/gm) (E - sin E) measured from collision, E = pi at t=0.
        let a = 0.5f64;
        let k = (a * a * a / gm).sqrt();
        for &t in &[1e-3, 0.1, 0.5, 1.0, 1.1] {
            // solve k (pi - (E - sin E)) = t
            let mut ea = PI;
            for _ in 0..100 {
                let f = k * (PI - (ea - ea.sin())) - t;
                ea += f / (k * (1.0 - ea.cos()));
            }
            let r_ref = a * (1.0 - ea.cos());
            let (r, _) = prop(gm, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], t);
            assert!((r[0] - r_ref).abs() < 1e-12, "t={t}: {} vs {r_ref}", r[0]);
        }
        // through the collision: never a panic
        for i in 0..2000 {
            let t = 1.0 + i as f64 * 1e-3;
            match propagate(gm, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], t) {
                Ok((r, v)) => assert!(all_finite(r) && all_finite(v)),
                Err(e) => assert!(matches!(e, SolverError::Singular | SolverError::NonFinite)),
            }
        }
    }

    #[test]
    fn error_cases() {
        let r0 = [1.0, 0.0, 0.0];
        let v0 = [0.0, 1.0, 0.0];
        assert_eq!(propagate(0.0, r0, v0, 1.0), Err(SolverError::Singular));
        assert_eq!(propagate(-1.0, r0, v0, 1.0), Err(SolverError::Singular));
        assert_eq!(
            propagate(1.0, [0.0; 3], v0, 1.0),
            Err(SolverError::Singular)
        );
        assert_eq!(
            propagate(1.0, [0.0; 3], v0, 0.0),
            Err(SolverError::Singular)
        );
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(propagate(bad, r0, v0, 1.0), Err(SolverError::NonFinite));
            assert_eq!(
                propagate(1.0, [bad, 0.0, 0.0], v0, 1.0),
                Err(SolverError::NonFinite)
            );
            assert_eq!(
                propagate(1.0, r0, [0.0, 0.0, bad], 1.0),
                Err(SolverError::NonFinite)
            );
            assert_eq!(propagate(1.0, r0, v0, bad), Err(SolverError::NonFinite));
            assert_eq!(
                lagrange_coefficients(1.0, r0, v0, bad),
                Err(SolverError::NonFinite)
            );
        }
        // overflow of |v|^2 is reported, not propagated
        assert_eq!(
            propagate(1.0, r0, [1e200, 0.0, 0.0], 1.0),
            Err(SolverError::NonFinite)
        );
        assert!(SolverError::NoConvergence.to_string().contains("converge"));
    }

    #[test]
    fn extreme_but_valid_scales() {
        // The flow is scale-covariant; extreme units must still work.
        let mut rng = Rng::new(10);
        for _ in 0..500 {
            let (r1, v1) = state_from_elements(
                1.0,
                1.0,
                rng.range(0.0, 0.9),
                rng.range(-3.0, 3.0),
                random_basis(&mut rng),
            );
            let t1 = rng.range(-20.0, 20.0);
            let (rr, vr) = prop(1.0, r1, v1, t1);
            // lengths L, times T: gm -> gm L^3/T^2
            let l = rng.log(-80.0, 80.0);
            let tt = rng.log(-80.0, 80.0);
            let gm = l * l * l / (tt * tt);
            if !(gm > 1e-250 && gm < 1e250) {
                continue;
            }
            let (r, v) = prop(gm, scale(l, r1), scale(l / tt, v1), t1 * tt);
            assert!(rel(scale(1.0 / l, r), rr) < 1e-13, "L={l:e} T={tt:e}");
            assert!(rel(scale(tt / l, v), vr) < 1e-13, "L={l:e} T={tt:e}");
        }
        // |r0|^2 underflows (rescaled norm): gm = 1e-300, |r0| = 1e-160,
        // so v_c = 1e-70 and the time unit is 1e-90
        let (rr, vr) = prop(1.0, [0.6, 0.8, 0.0], [-0.8, 0.6, 0.1], 1.7);
        let (r, v) = prop(
            1e-300,
            [0.6e-160, 0.8e-160, 0.0],
            [-0.8e-70, 0.6e-70, 0.1e-70],
            1.7e-90,
        );
        assert!(rel(scale(1e160, r), rr) < 1e-14 && rel(scale(1e70, v), vr) < 1e-14);
    }

    #[test]
    fn garbage_never_panics_or_hangs() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            -f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            1e-310,
            1e308,
            -1e308,
            1e-300,
            1e300,
            1e150,
            1e-150,
            2.0,
            PI,
        ];
        let mut rng = Rng::new(11);
        let pick = |rng: &mut Rng| -> f64 {
            match rng.u64() % 4 {
                0 => specials[(rng.u64() % specials.len() as u64) as usize],
                1 => f64::from_bits(rng.u64()),
                2 => rng.sign() * rng.log(-320.0, 308.0),
                _ => rng.range(-3.0, 3.0),
            }
        };
        let mut ok = 0u32;
        let start = std::time::Instant::now();
        for _ in 0..300_000 {
            let gm = pick(&mut rng);
            let r0 = [pick(&mut rng), pick(&mut rng), pick(&mut rng)];
            let v0 = [pick(&mut rng), pick(&mut rng), pick(&mut rng)];
            let t = pick(&mut rng);
            if let Ok((c, it)) = lagrange_with_iterations(gm, r0, v0, t) {
                assert!(it <= MAX_ITER + 1);
                assert!(
                    c.f_minus_1.is_finite()
                        && c.g.is_finite()
                        && c.fdot.is_finite()
                        && c.gdot_minus_1.is_finite()
                );
                ok += 1;
            }
            if let Ok((r, v)) = propagate(gm, r0, v0, t) {
                assert!(all_finite(r) && all_finite(v));
            }
        }
        // plausible-but-wild orbits: every one must succeed or fail cleanly
        for _ in 0..100_000 {
            let gm = rng.log(-10.0, 10.0);
            let r0 = [
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ];
            let vs = rng.log(-6.0, 6.0);
            let v0 = [
                vs * rng.range(-1.0, 1.0),
                vs * rng.range(-1.0, 1.0),
                vs * rng.range(-1.0, 1.0),
            ];
            let t = rng.sign() * rng.log(-30.0, 30.0);
            match lagrange_with_iterations(gm, r0, v0, t) {
                Ok((_, it)) => assert!(it <= MAX_ITER + 1),
                Err(e) => assert_ne!(e, SolverError::NoConvergence, "{gm:e} {r0:?} {v0:?} {t:e}"),
            }
        }
        assert!(ok > 1000);
        assert!(start.elapsed().as_secs() < 60);
    }

    #[test]
    fn stumpff_series_matches_closed_forms() {
        let mut rng = Rng::new(12);
        for _ in 0..20000 {
            let beta = rng.sign() * rng.log(-3.0, 3.0);
            let sb = beta.abs().sqrt();
            let ib = 1.0 / beta.abs();
            // s around the series/closed-form switch |beta s^2| = 2.5 (the
            // closed forms used as reference cancel badly below x ~ 1)
            let s = rng.range(1.0, 3.0) / sb;
            let g = g_functions(beta, sb, ib, s);
            let x = sb * s;
            let exact = if beta > 0.0 {
                [
                    x.cos(),
                    x.sin() / sb,
                    (1.0 - x.cos()) * ib,
                    (x - x.sin()) * ib / sb,
                ]
            } else {
                [
                    x.cosh(),
                    x.sinh() / sb,
                    (x.cosh() - 1.0) * ib,
                    (x.sinh() - x) * ib / sb,
                ]
            };
            // G0 = cos x may be ~0: compare it on the scale of its terms
            let scales = [
                exact[0].abs().max(1.0),
                exact[1].abs(),
                exact[2].abs(),
                exact[3].abs(),
            ];
            for k in 0..4 {
                assert!(
                    (g[k] - exact[k]).abs() <= 4e-15 * scales[k],
                    "beta={beta} s={s} k={k}: {} vs {}",
                    g[k],
                    exact[k]
                );
            }
            // identity G_k + beta G_{k+2} = s^k / k!
            assert!((g[0] + beta * g[2] - 1.0).abs() < 1e-14 * (1.0 + (beta * g[2]).abs()));
            assert!((g[1] + beta * g[3] - s).abs() < 1e-14 * (s + (beta * g[3]).abs()));
            // Taylor shift agrees with direct evaluation (within the
            // solver's limits |d| <= 1e-3 min(s, 1/sqrt|beta|))
            let d = s.min(1.0 / sb) * rng.range(-1e-3, 1e-3);
            let gs = g_shift(g, beta, d);
            let gd = g_functions(beta, sb, ib, s + d);
            for k in 0..4 {
                // on the scale of G_k and of its increment
                let sc = if k == 0 {
                    gd[0].abs().max(1.0)
                } else {
                    gd[k].abs() + (d * gd[k - 1]).abs()
                };
                assert!(
                    (gs[k] - gd[k]).abs() <= 1e-14 * sc,
                    "shift k={k}: {} vs {}",
                    gs[k],
                    gd[k]
                );
            }
        }
    }

    #[test]
    fn laguerre_usually_needs_one_or_two_evaluations() {
        // Typical integrator drift: dt = P/50, e <= 0.3.
        let mut rng = Rng::new(13);
        let mut total = 0u32;
        let n = 5000;
        for _ in 0..n {
            let e = rng.range(0.0, 0.3);
            let (r0, v0) =
                state_from_elements(1.0, 1.0 - e, e, rng.range(-PI, PI), random_basis(&mut rng));
            let (_, it) = lagrange_with_iterations(1.0, r0, v0, TAU / 50.0).unwrap();
            total += it;
        }
        let mean = total as f64 / n as f64;
        assert!(mean < 1.5, "mean evaluations {mean}");
    }
}
