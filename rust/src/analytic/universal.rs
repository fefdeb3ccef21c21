//! Exact two-body (Kepler) propagation by universal variables.
//!
//! The flow of `r'' = -gm r / |r|^3` over a time `t` is written with the
//! Lagrange coefficients `f, g, fdot, gdot` (Battin §4, Danby §6.9, Vallado
//! alg. 8), which this module evaluates through the Stiefel–Scheifele
//! "G-functions" of the universal anomaly `s` (Wisdom & Hernandez 2015):
//!
//! ```text
//!   beta = 2 gm / r0 - v0^2        eta = r0 . v0        zeta = gm - beta r0
//!   G_k(s) = s^k c_k(beta s^2)     (c_k: Stumpff functions)
//!   Kepler's equation:  t = r0 s + eta G2(s) + zeta G3(s)      (dt/ds = r)
//!   r(s)  = r0 + eta G1(s) + zeta G2(s)
//!   f - 1 = -gm G2 / r0            g     = r0 G1 + eta G2
//!   fdot  = -gm G1 / (r0 r)        gdot - 1 = -gm G2 / r
//! ```
//!
//! One formulation covers ellipses, parabolas and hyperbolas, with no
//! division by `1 - e` anywhere, so it stays well behaved as `e -> 1`.
//!
//! Numerical design:
//! * The increments `f - 1` and `gdot - 1` are formed directly from `G2`
//!   (never as `f - 1.0`), and `g = r0 G1 + eta G2` is bounded for bound
//!   orbits (the textbook `g = t - gm G3` would cancel for long times).
//! * Stumpff functions use a 12-term Taylor series for `|beta s^2| < 2.5`
//!   and half-angle trigonometric / hyperbolic forms beyond, so `G3` never
//!   loses more than a couple of bits to cancellation.
//! * Bound orbits: `t` is reduced to `[-P/2, P/2]` with the exact `%` before
//!   solving, so very long times cost the same as short ones.  (A relative
//!   error `eps` in the energy is a phase error `~3 pi eps` per period; this
//!   is the conditioning of the problem itself, not of the solver.)
//! * Negative times are mapped to positive ones by time reversal
//!   (`s -> -s`, `eta -> -eta`), so the solver only sees `t > 0`, `s > 0`;
//!   `propagate(r, v, -t)` is bit-for-bit the time-reverse of
//!   `propagate(r, -v, t)`.
//! * Kepler's equation `F(s) = 0` is monotone (`F' = r >= 0`).  It is solved
//!   by the Laguerre–Conway iteration (n = 5) from a regime-dependent starter
//!   (3rd-order series / parabolic cubic for short arcs, Danby's starters in
//!   eccentric or hyperbolic anomaly otherwise), inside a bracket
//!   `[lo, hi]` known a priori from the geometry and shrunk by every
//!   evaluation.  A step leaving the bracket is replaced by bisection, and
//!   the total work is capped (`MAX_ITER` evaluations), after which
//!   `Err(NoConvergence)` is returned.  Nothing loops unboundedly and no
//!   input panics.
//!
//! Input range: any finite `gm > 0`, `r0 != 0`, `v0`, `t`, as long as
//! `|v0|^2`, `gm / |r0|`, `|r0| |v0|^2` and the result are representable;
//! otherwise `Err(NonFinite)` is returned.

use std::f64::consts::{PI, TAU};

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
    /// An input is NaN or infinite, or an intermediate quantity overflowed.
    NonFinite,
    /// Kepler's equation was not solved within the iteration budget.
    NoConvergence,
    /// `r == 0` (at the start or at the end: a radial collision) or `gm <= 0`.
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
/// evaluation).  Laguerre–Conway needs 2–6; bisection from the worst a-priori
/// bracket needs < 120.
const MAX_ITER: u32 = 160;
/// After this many evaluations, only bisection is used.
const LAGUERRE_ITER: u32 = 30;
/// Series / closed-form switch for the Stumpff functions (|beta s^2|).
const Z_SERIES: f64 = 2.5;
/// Mean-anomaly travel below which the short-arc starter is used: the
/// eccentric-anomaly travel is then at most (24 * 0.04)^(1/3) ~ 1.
const MT_SMALL: f64 = 0.04;

#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn all_finite(a: [f64; 3]) -> bool {
    a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
}

/// Euclidean norm; rescales when the plain sum of squares would under- or
/// overflow.
#[inline]
fn norm3(a: [f64; 3]) -> f64 {
    let s = dot(a, a);
    if s > 1e-290 && s < 1e290 {
        return s.sqrt();
    }
    let m = a[0].abs().max(a[1].abs()).max(a[2].abs());
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    let b = [a[0] / m, a[1] / m, a[2] / m];
    m * dot(b, b).sqrt()
}

/// `c2(z) = (1 - cos sqrt z) / z` and `c3(z) = (sqrt z - sin sqrt z) / z^(3/2)`
/// by their Taylor series (Estrin's scheme, 12 terms); accurate to an ulp or
/// two for `|z| <= 2.5`.
#[inline]
fn stumpff_c2_c3_series(z: f64) -> (f64, f64) {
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
        // ellipse: x = sqrt(beta) s, half-angle forms keep 1 - cos x exact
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
/// (`G_k' = G_{k-1}`, `G_0' = -beta G_1`); remainder `O(d^5)`.
#[inline]
fn g_shift(g: [f64; 4], beta: f64, d: f64) -> [f64; 4] {
    let d2 = 0.5 * d * d;
    let d3 = d2 * d * (1.0 / 3.0);
    let d4 = d3 * d * 0.25;
    let a = d * g[1] + d2 * g[0];
    let b = d3 * g[1] + d4 * g[0];
    let c = d2 * g[1] + d3 * g[0] - beta * d4 * g[1];
    [
        g[0] - beta * (a - beta * b),
        g[1] + (d * g[0] - beta * c),
        g[2] + (a - beta * b),
        g[3] + (d * g[2] + c),
    ]
}

/// Root of the monotone cubic `(c/6) s^3 + (eta/2) s^2 + r0 s = tau`
/// (Cardano), used as a starter; `c >= gm` makes it monotone.
#[inline]
fn cubic_starter(c: f64, eta: f64, r0: f64, tau: f64) -> f64 {
    let b = 3.0 * eta / c;
    let cc = 6.0 * r0 / c;
    let d = -6.0 * tau / c;
    let p = (cc - b * b / 3.0).max(0.0);
    let q = 2.0 * b * b * b / 27.0 - b * cc / 3.0 + d;
    let sq = (0.25 * q * q + p * p * p / 27.0).sqrt();
    let a1 = -(0.5 * q.abs() + sq).cbrt().copysign(q);
    let w = if a1 != 0.0 { a1 - p / (3.0 * a1) } else { 0.0 };
    w - b / 3.0
}

/// Constants of the orbit shared by the solver's pieces.
#[derive(Clone, Copy)]
struct Orbit {
    gm: f64,
    igm: f64,
    r0: f64,
    ir0: f64,
    zeta: f64,
    beta: f64,
    /// sqrt(|beta|)
    sb: f64,
    /// 1/|beta| (0 if beta == 0)
    ib: f64,
}

/// Upper bound on the root for `beta <= 0`: there `d2r/ds2 = gm - beta r >= gm`,
/// so `t >= r0 s + eta s^2/2 + gm s^3/6`; and `r >= r0` when `eta >= 0`.
#[inline(never)]
fn apriori_hi(igm: f64, ir0: f64, eta: f64, tau: f64) -> f64 {
    1.001
        * if eta >= 0.0 {
            (tau * ir0).min((6.0 * tau * igm).cbrt())
        } else {
            (-6.0 * eta * igm).max((12.0 * tau * igm).cbrt())
        }
}

/// Starting value for `s` (tau > 0, eta already time-reversed if needed).
#[inline]
fn starter(k: &Orbit, eta: f64, mt: f64, tau: f64) -> f64 {
    let Orbit { gm, igm, r0, ir0, zeta, beta, sb, .. } = *k;
    // Short arcs: reversion of the 5th-order series
    // t = r0 s + eta s^2/2 + zeta s^3/6 - beta eta s^4/24 - beta zeta s^5/120.
    let y = tau * ir0;
    let t2 = 0.5 * eta * ir0 * y;
    let t3 = zeta * ir0 * (1.0 / 6.0) * y * y;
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
        // |beta| s^2 <~ 1: parabolic (Barker) cubic
        cubic_starter(zeta.max(gm), eta, r0, tau)
    } else if beta > 0.0 {
        // Danby's starter E = M + 0.85 e sign(sin M), in x = E - E0
        let ec = zeta * igm; // e cos E0
        let es = eta * sb * igm; // e sin E0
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
        let ec = zeta * igm; // e cosh H0
        let es = eta * sb * igm; // e sinh H0
        let e = (ec * ec - es * es).max(1.0).sqrt();
        let h0 = ((ec + es).max(f64::MIN_POSITIVE) / e).ln();
        let m = es - h0 + mt;
        let h = (2.0 * m.abs() / e + 1.8).ln().copysign(m);
        (h - h0) / sb
    }
}

#[inline]
fn g_ok(g: [f64; 4]) -> Result<[f64; 4], SolverError> {
    if g[0].is_finite() && g[1].is_finite() && g[2].is_finite() && g[3].is_finite() {
        Ok(g)
    } else {
        Err(SolverError::NonFinite)
    }
}

/// Solves `r0 s + eta G2(s) + zeta G3(s) = tau` for `s > 0` (tau > 0).
/// Returns the G-functions at the root and the number of evaluations.
///
/// `k` holds the orbit constants; `mt = n tau` is the mean-anomaly travel
/// (`<= pi` for ellipses after the period reduction).
fn solve(k: &Orbit, eta: f64, tau: f64, mt: f64) -> Result<([f64; 4], u32), SolverError> {
    let Orbit { gm, igm, r0, ir0, zeta, beta, sb, ib } = *k;

    // Bracket of the root.  Ellipses: x = E - E0 satisfies
    // Mt/(1+e) <= x <= Mt + 2e.  Otherwise the upper end is found only if
    // bisection is ever needed (see `apriori_hi`).
    let mut lo: f64;
    let mut hi: f64;
    if beta > 0.0 {
        lo = 0.4999 * mt / sb;
        hi = (mt + 2.001) / sb;
        if !(lo >= 0.0 && lo.is_finite()) {
            lo = 0.0;
        }
        if !(hi < f64::MAX) {
            hi = f64::MAX;
        }
    } else {
        lo = 0.0;
        hi = f64::INFINITY;
    }
    // whether F(hi) > 0 is known (a priori, or by a finite evaluation)
    let mut hi_verified = true;

    let mut s = starter(k, eta, mt, tau);
    if !(s > lo && s < hi) {
        s = if s <= lo { lo } else if s >= hi { hi } else { 0.5 * lo + 0.5 * hi };
    }

    let mut it: u32 = 0;
    while it < MAX_ITER {
        it += 1;
        let g = g_functions(beta, sb, ib, s);
        let f = r0 * s + eta * g[2] + zeta * g[3] - tau;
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
            let fp = r0 + eta * g[1] + zeta * g[2]; // F' = r >= 0
            let fpp = eta * g[0] + zeta * g[1]; // F'' = dr/ds
            let disc = (16.0 * fp * fp - 20.0 * f * fpp).abs().sqrt();
            let den = if fp >= 0.0 { fp + disc } else { fp - disc };
            let ds = -5.0 * f / den;
            // Asymptotic error left by this Laguerre step: K ds^3, with
            // K = (3/32) (F''/F')^2 - F'''/(6 F') and F''' = gm - beta r.
            let ifp = 1.0 / fp;
            let kk = 0.09375 * (fpp * ifp) * (fpp * ifp) + (gm - beta * fp).abs() * ifp * (1.0 / 6.0);
            let ads = ds.abs();
            if it <= LAGUERRE_ITER
                && ads <= 1e-3 * s.abs()
                && ads * sb <= 1e-3
                && 4.0 * kk * ads * ads * ads <= 1e-17 * s.abs()
            {
                // Converged: s + ds is the root to round-off.  Move the
                // G-functions there by Taylor expansion (remainder w^5/120).
                return g_ok(g_shift(g, beta, ds)).map(|g| (g, it));
            }
            let cand = s + ds;
            if it <= LAGUERRE_ITER && cand > lo && cand < hi {
                s = cand;
                continue;
            }
        }
        // bisection (geometric while the bracket spans decades)
        if !(hi < f64::INFINITY) {
            hi = apriori_hi(igm, ir0, eta, tau).max(2.0 * lo).min(f64::MAX);
        }
        let mid = if lo > 0.0 && hi > 16.0 * lo { lo.sqrt() * hi.sqrt() } else { lo + 0.5 * (hi - lo) };
        if hi - lo <= 4.5e-16 * hi || !(mid > lo && mid < hi) {
            if !hi_verified {
                // the root lies where the G-functions overflow
                return Err(SolverError::NonFinite);
            }
            return g_ok(g_functions(beta, sb, ib, hi)).map(|g| (g, it + 1));
        }
        s = mid;
    }
    Err(SolverError::NoConvergence)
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
/// Kepler's equation were made (diagnostics).
#[inline]
pub(crate) fn lagrange_with_iterations(
    gm: f64,
    r0: [f64; 3],
    v0: [f64; 3],
    t: f64,
) -> Result<(LagrangeCoefficients, u32), SolverError> {
    if !(gm.is_finite() && t.is_finite() && all_finite(r0) && all_finite(v0)) {
        return Err(SolverError::NonFinite);
    }
    if !(gm > 0.0) {
        return Err(SolverError::Singular);
    }
    let r0n = norm3(r0);
    if r0n == 0.0 {
        return Err(SolverError::Singular);
    }
    const ZERO: LagrangeCoefficients = LagrangeCoefficients {
        f_minus_1: 0.0,
        g: 0.0,
        fdot: 0.0,
        gdot_minus_1: 0.0,
    };
    if t == 0.0 {
        return Ok((ZERO, 0));
    }
    let vv = dot(v0, v0);
    let eta = dot(r0, v0);
    let ir0 = 1.0 / r0n;
    let igm = 1.0 / gm;
    let beta = 2.0 * gm * ir0 - vv;
    let zeta = r0n * vv - gm; // = gm - beta r0
    if !(r0n.is_finite() && vv.is_finite() && eta.is_finite() && beta.is_finite() && zeta.is_finite() && igm.is_finite()) {
        return Err(SolverError::NonFinite);
    }
    let sb = beta.abs().sqrt();
    let ib = if beta != 0.0 { 1.0 / beta.abs() } else { 0.0 };
    // mean motion (its hyperbolic analogue when beta < 0)
    let n = beta.abs() * sb * igm;

    // Bound orbit: reduce t to [-P/2, P/2] (the % is exact).
    let mut tr = t;
    if beta > 0.0 && tr.abs() * n > PI {
        let period = TAU / n;
        if period.is_finite() && period > 0.0 {
            tr %= period;
            if tr > 0.5 * period {
                tr -= period;
            } else if tr < -0.5 * period {
                tr += period;
            }
        }
    }
    if tr == 0.0 {
        return Ok((ZERO, 0));
    }

    // Time reversal: solve for tau = |t| > 0 with eta -> sign(t) eta.
    let (sgn, tau, eta_s) = if tr < 0.0 { (-1.0, -tr, -eta) } else { (1.0, tr, eta) };
    let orbit = Orbit { gm, igm, r0: r0n, ir0, zeta, beta, sb, ib };
    let (g, iters) = solve(&orbit, eta_s, tau, n * tau)?;
    let r = r0n + eta_s * g[1] + zeta * g[2];
    if !r.is_finite() {
        return Err(SolverError::NonFinite);
    }
    if !(r > 0.0) {
        return Err(SolverError::Singular);
    }
    let ir = 1.0 / r;
    let gmg2 = gm * g[2];
    let c = LagrangeCoefficients {
        f_minus_1: -gmg2 * ir0,
        g: sgn * (r0n * g[1] + eta_s * g[2]),
        fdot: -sgn * gm * g[1] * (ir0 * ir),
        gdot_minus_1: -gmg2 * ir,
    };
    if c.f_minus_1.is_finite() && c.g.is_finite() && c.fdot.is_finite() && c.gdot_minus_1.is_finite() {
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
