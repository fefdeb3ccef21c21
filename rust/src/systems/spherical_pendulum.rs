//! The spherical pendulum, L = ½ m l² (θ̇² + φ̇² sin²θ) + m g l cos θ, θ from the
//! downward vertical (z = −l cos θ).
//!
//! The spherical-coordinate equations are singular at the poles (φ̇ = p_φ/(m l² sin²θ)),
//! exactly where a planar swing passes. So the engine integrates on the constraint
//! sphere in Cartesian coordinates, internal state [x, y, z, vx, vy, vz, φ]:
//! - drift, the exact flow of T = ½ m |v|²: the geodesic flow, a rotation of r and v in
//!   their common plane by the angle α = |v| h / |r| (|r| = l up to round-off);
//! - kick, the exact flow of V = m g z with the position fixed: v += h a, where a is the
//!   gravity acceleration projected on the tangent plane at r.
//!
//! Both conserve p_φ = m (x vy − y vx) and both are exact flows, so every composition
//! applies. The last slot keeps the azimuth's branch, so that the public φ is continuous,
//! not confined to (−π, π]: each drift adds π/2 per quadrant boundary the position
//! crossed, which keeps the slot within π/2 of the true azimuth (plus its initial
//! offset) without an atan2 per step; the public φ is atan2(y, x) on the slot's branch.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::Vector2;

use super::{non_finite, Fault, SplitHamiltonian};
use crate::lane_math;
use crate::lanes::{Block, Lanes, Update};
use crate::registry::{Domain, KickDrift, Param, Registration};

/// Slot of the accumulated azimuth.
const PHI: usize = 6;

/// Below this rotation angle, sin α / α is its Taylor polynomial 1 − α²/6 (the next
/// term, α⁴/120, is under 1e-18), which also covers α = 0, a bob at rest.
const SMALL_ANGLE: f64 = 1e-4;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphericalPendulum {
    pub length: f64,
    /// Any finite value: zero is free motion on the sphere, negative an inverted gravity.
    pub g: f64,
    pub mass: f64,
}

impl SphericalPendulum {
    pub fn new(length: f64, g: f64, mass: f64) -> Self {
        SphericalPendulum { length, g, mass }
    }
}

/// An angle difference `d` in (−3π, 3π) reduced to [−π, π]. A difference of exactly
/// ±π (a planar swing crossing the pole) is kept as it comes, so that a crossing back,
/// whose raw difference has the opposite sign, undoes it rather than adding 2π.
#[inline(always)]
fn wrap(d: f64) -> f64 {
    if d > PI {
        d - TAU
    } else if d < -PI {
        d + TAU
    } else {
        d
    }
}

/// The quadrant of the azimuth of (x, y), 0 to 3 counter-clockwise from the +x axis,
/// each one half-open, [k π/2, (k + 1) π/2); written with selects, so it vectorises.
#[inline(always)]
fn quadrant(x: f64, y: f64) -> f64 {
    let lower = y < 0.0 || (y == 0.0 && x < 0.0);
    let upper_q = if x > 0.0 { 0.0 } else { 1.0 };
    let lower_q = if x < 0.0 { 2.0 } else { 3.0 };
    if lower {
        lower_q
    } else {
        upper_q
    }
}

/// The quarter turns from quadrant `before` to quadrant `after` of a drift, whose
/// azimuth turns by less than π one way, the sign of `direction`: −1, 0 or 1, or ±2 in
/// that direction (a zero direction, a planar swing through the pole, keeps the raw
/// difference, so that a crossing back undoes it).
#[inline(always)]
fn quarter_turns(before: f64, after: f64, direction: f64) -> f64 {
    let d = after - before;
    let d = if d > 2.0 {
        d - 4.0
    } else if d < -2.0 {
        d + 4.0
    } else {
        d
    };
    let half_turn = if direction > 0.0 {
        2.0
    } else if direction < 0.0 {
        -2.0
    } else {
        d
    };
    if d.abs() == 2.0 {
        half_turn
    } else {
        d
    }
}

pub const REGISTRATION: Registration = Registration {
    name: "SphericalPendulum",
    params: &[
        Param::required("length", Domain::Positive),
        Param::required("g", Domain::Finite),
        Param::required("mass", Domain::Positive),
    ],
    dim: <SphericalPendulum as SplitHamiltonian<7>>::PUBLIC_DIM,
    conserved: &["energy", "p_phi"],
    centre: <SphericalPendulum as SplitHamiltonian<7>>::HAS_CENTRE,
    configure: |v| {
        Box::new(KickDrift(SphericalPendulum::new(
            v.get(0),
            v.get(1),
            v.get(2),
        )))
    },
};

impl SplitHamiltonian<7> for SphericalPendulum {
    const PUBLIC_DIM: usize = 4;
    const KICKED: &'static [usize] = &[3, 4, 5];
    const HAS_ANGULAR_MOMENTUM: bool = true;

    fn from_public(&self, y: &[f64]) -> [f64; 7] {
        let (theta, phi, theta_dot, phi_dot) = (y[0], y[1], y[2], y[3]);
        let l = self.length;
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        [
            l * st * cp,
            l * st * sp,
            -l * ct,
            l * (theta_dot * ct * cp - phi_dot * st * sp),
            l * (theta_dot * ct * sp + phi_dot * st * cp),
            l * theta_dot * st,
            phi,
        ]
    }

    fn to_public(&self, s: &[f64; 7], y: &mut [f64]) {
        let (x, yy, z, vz, phi_acc) = (s[0], s[1], s[2], s[5], s[6]);
        let (horizontal, horizontal_v) = (Vector2::new(x, yy), Vector2::new(s[3], s[4]));
        // hypot, not the norm: no overflow or underflow in the squares.
        let rho = x.hypot(yy);
        // The position in its meridian plane, (ρ, z); atan2(ρ, −z) = acos(−z/l) on the
        // sphere, but stays accurate near the poles, where acos loses half the digits.
        let meridian = Vector2::new(rho, z);
        let theta = rho.atan2(-z);
        let r2 = meridian.norm_squared();
        let (phi, rho_dot, phi_dot) = if rho > 0.0 {
            let outward = horizontal / rho;
            // The azimuth of the position, on the branch the slot tracks (the splittings
            // keep the slot within π/2 of it; rk4 integrates the slot through the
            // singular φ̇ = p_φ/(m ρ²)), so the position has the last word.
            let phi = phi_acc + wrap((yy.atan2(x) - phi_acc).rem_euclid(TAU));
            (
                phi,
                outward.dot(&horizontal_v),
                outward.perp(&horizontal_v) / rho,
            )
        } else {
            // At the pole the azimuth is the accumulated one; p_φ = 0 there, so φ̇ = 0,
            // and θ̇ is the horizontal velocity along that azimuth.
            let (sp, cp) = phi_acc.sin_cos();
            (phi_acc, Vector2::new(cp, sp).dot(&horizontal_v), 0.0)
        };
        // θ̇ = (q × q̇)/|q|² of the meridian position q = (ρ, z).
        let theta_dot = if r2 > 0.0 {
            meridian.perp(&Vector2::new(rho_dot, vz)) / r2
        } else {
            0.0
        };
        y[0] = theta;
        y[1] = phi;
        y[2] = theta_dot;
        y[3] = phi_dot;
    }

    #[inline(always)]
    fn kick_rate<const L: usize>(&self, b: &mut Block<7, L>, rate: &mut [Lanes<L>; 7]) {
        let s = &b.s;
        for l in 0..L {
            let (x, y, z) = (s[0][l], s[1][l], s[2][l]);
            let rho2 = x * x + y * y;
            let inv_r2 = 1.0 / (rho2 + z * z);
            // a = (0, 0, −g) − ((0, 0, −g)·r) r/|r|², with a_z = −g ρ²/|r|² written
            // without the cancellation of −g + g z²/|r|² near the poles.
            let k = self.g * z * inv_r2;
            rate[3][l] = k * x;
            rate[4][l] = k * y;
            rate[5][l] = -self.g * rho2 * inv_r2;
        }
    }

    #[inline(always)]
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<7, L>, h: f64) {
        // The rotation angles first, so that their sines are taken over whole lanes.
        let mut omega2 = [0.0; L];
        let mut alpha = [0.0; L];
        let mut half_alpha = [0.0; L];
        for l in 0..L {
            let s = &b.s;
            let v2 = s[3][l] * s[3][l] + s[4][l] * s[4][l] + s[5][l] * s[5][l];
            // The angular rate at the bob's actual radius, not at l: then the drift is an
            // exact rotation, which keeps |r| where round-off left it. With l, a radius
            // off by ε would be mixed into the velocity and grow step by step.
            omega2[l] = v2 / (s[0][l] * s[0][l] + s[1][l] * s[1][l] + s[2][l] * s[2][l]);
            alpha[l] = omega2[l].sqrt() * h;
            half_alpha[l] = 0.5 * alpha[l];
        }
        let (sin_half, cos_half) = lane_math::sin_cos(&half_alpha);
        for l in 0..L {
            let r: [f64; 3] = std::array::from_fn(|i| b.s[i][l]);
            let v: [f64; 3] = std::array::from_fn(|i| b.s[3 + i][l]);
            // r' = r cos α + v sin α/ω, v' = v cos α − r ω sin α, as increments:
            // cos α − 1 = −2 sin²(α/2) keeps the small rotations of small steps exact.
            let (sh, ch, a) = (sin_half[l], cos_half[l], alpha[l]);
            let cos_m1 = -2.0 * sh * sh;
            // A select, not a branch, so that the loop vectorises (the quotient of a
            // lane at rest, 0/0, is computed and dropped).
            let taylor = h * (1.0 - a * a / 6.0);
            let quotient = h * (2.0 * sh * ch / a);
            let sin_over_omega = if a.abs() < SMALL_ANGLE {
                taylor
            } else {
                quotient
            };
            let omega_sin = omega2[l] * sin_over_omega;
            let quadrant_before = quadrant(r[0], r[1]);
            // The drift keeps p_φ, so the azimuth turns one way all through it: that of
            // p_φ, or the other for a step backwards (the negative drifts of a
            // composition).
            let direction = (r[0] * v[1] - r[1] * v[0]) * h;
            for i in 0..3 {
                let (sr, cr) = (&mut b.s[i][l], &mut b.comp[i][l]);
                U::add(sr, cr, r[i] * cos_m1 + v[i] * sin_over_omega);
                let (sv, cv) = (&mut b.s[3 + i][l], &mut b.comp[3 + i][l]);
                U::add(sv, cv, v[i] * cos_m1 - r[i] * omega_sin);
            }
            let turned = quarter_turns(quadrant_before, quadrant(b.s[0][l], b.s[1][l]), direction);
            U::add(&mut b.s[PHI][l], &mut b.comp[PHI][l], FRAC_PI_2 * turned);
        }
    }

    const FORCE_GRADIENT: bool = true;

    /// On the sphere |F|² = g² ρ²/|r|² = g² (1 − z²/|r|²), whose gradient is tangent
    /// already: G = ∇|F|² = 2g z/|r|² F. It is parallel to F, so it keeps p_φ.
    #[inline(always)]
    fn force_gradient<const L: usize>(
        &self,
        b: &Block<7, L>,
        rate: &[Lanes<L>; 7],
        grad: &mut [Lanes<L>; 7],
    ) {
        let s = &b.s;
        for l in 0..L {
            let (x, y, z) = (s[0][l], s[1][l], s[2][l]);
            let factor = 2.0 * self.g * z / (x * x + y * y + z * z);
            for i in 3..6 {
                grad[i][l] = factor * rate[i][l];
            }
        }
    }

    #[inline(always)]
    fn derivative<const L: usize>(&self, s: &[Lanes<L>; 7], ds: &mut [Lanes<L>; 7]) {
        for l in 0..L {
            let (x, y, z) = (s[0][l], s[1][l], s[2][l]);
            let (vx, vy, vz) = (s[3][l], s[4][l], s[5][l]);
            let rho2 = x * x + y * y;
            let inv_r2 = 1.0 / (rho2 + z * z);
            let v2 = vx * vx + vy * vy + vz * vz;
            // The constrained acceleration: tangential gravity minus the centripetal
            // v²/|r|² r that keeps the bob on the sphere.
            let k = (self.g * z - v2) * inv_r2;
            ds[0][l] = vx;
            ds[1][l] = vy;
            ds[2][l] = vz;
            ds[3][l] = k * x;
            ds[4][l] = k * y;
            ds[5][l] = -self.g * rho2 * inv_r2 - v2 * z * inv_r2;
            ds[PHI][l] = if rho2 > 0.0 {
                (x * vy - y * vx) / rho2
            } else {
                0.0
            };
        }
    }

    #[inline(always)]
    fn energy<const L: usize>(&self, s: &[Lanes<L>; 7]) -> Lanes<L> {
        std::array::from_fn(|l| {
            let v2 = s[3][l] * s[3][l] + s[4][l] * s[4][l] + s[5][l] * s[5][l];
            self.mass * (0.5 * v2 + self.g * s[2][l])
        })
    }

    #[inline(always)]
    fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; 7]) -> [Lanes<L>; 3] {
        let p_phi = std::array::from_fn(|l| self.mass * (s[0][l] * s[4][l] - s[1][l] * s[3][l]));
        [[0.0; L], [0.0; L], p_phi]
    }

    fn fault(&self, s: &[f64; 7], _closest: f64) -> Option<Fault> {
        non_finite(s).then_some(Fault::NonFinite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::compositions::splittings;
    use crate::integrators::stepper::{splitting_step, ScaledSplitting};
    use crate::lanes::Compensated;

    fn run(p: &SphericalPendulum, y0: [f64; 4], h: f64, steps: usize) -> (Vec<[f64; 7]>, [f64; 7]) {
        let c = ScaledSplitting::new(&splittings()[1], h);
        let mut b = Block::<7, 1>::from_states(&[p.from_public(&y0)]);
        let mut rate = [[0.0; 1]; 7];
        p.kick_rate(&mut b, &mut rate);
        let mut states = Vec::with_capacity(steps);
        for _ in 0..steps {
            splitting_step::<SphericalPendulum, Compensated, 7, 1>(p, &c, &mut b, &mut rate);
            states.push(b.lane(0));
        }
        (states, p.from_public(&y0))
    }

    #[test]
    fn public_state_round_trips() {
        let p = SphericalPendulum::new(1.3, 9.81, 2.0);
        for y in [
            [0.7, -2.0, 0.3, 1.1],
            [2.9, 5.0, -1.0, 0.2],
            [0.0, 1.0, 0.8, 0.0],
        ] {
            let mut back = [0.0; 4];
            p.to_public(&p.from_public(&y), &mut back);
            for k in 0..4 {
                assert!((back[k] - y[k]).abs() < 1e-12, "{y:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn near_polar_motion_stays_on_the_sphere() {
        // Tiny p_φ: the bob passes within ~1e-9 l of the pole twice a period. The drift
        // must not feed a radius error back into the velocity (it once grew tenfold per
        // few thousand steps).
        let p = SphericalPendulum::new(1.5, 9.81, 2.0);
        let (states, _) = run(&p, [1.0, 0.0, 0.0, 1e-9], 1e-3, 100_000);
        let worst = states
            .iter()
            .map(|s| ((s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt() - 1.5).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-13, "|r| strayed from l by {worst}");
    }

    #[test]
    fn a_planar_swing_through_the_bottom_keeps_p_phi_zero_and_the_energy() {
        let p = SphericalPendulum::new(1.0, 9.81, 1.0);
        let (states, s0) = run(&p, [1.0, 0.3, 0.0, 0.0], 1e-3, 5_000);
        let e0 = p.energy(&Block::<7, 1>::from_states(&[s0]).s)[0];
        for s in &states {
            let b = Block::<7, 1>::from_states(&[*s]);
            assert!(!non_finite(s));
            assert!(p.angular_momentum(&b.s)[2][0].abs() < 1e-14);
            assert!(((p.energy(&b.s)[0] - e0) / e0).abs() < 1e-9);
        }
    }
}
