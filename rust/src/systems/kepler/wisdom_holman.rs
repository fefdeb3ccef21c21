//! The Kepler problem split as H = H_Kepler + H_perturbation (Wisdom & Holman 1991), for
//! the methods "kepler", "wh", "wh4" and "wh6".
//!
//! * Drift: the exact Kepler flow of H_Kepler = ½|v|² − GM/r over the drift's time, all
//!   lanes of the block at once by universal variables (`analytic::lanes::kepler_drift`). The
//!   new state is written as increments, r += (f−1) r + g v and v += ḟ r + (ġ−1) v, formed
//!   beyond double precision (hi + lo) from the compensated state and added through the
//!   update policy's `add_pair`, so compensated summation covers the drift as it covers
//!   every other sub-flow and the increment's own rounding does not reach the energy.
//! * Kick: the flow of the relativistic term, H_perturbation = −GM h²/(c² r³),
//!   h² the orbit's squared angular momentum from its initial state (a parameter of the
//!   orbit, riding along in a slot as in `kepler_relativistic`): v += −3GM h²/(c² r⁵) r h.
//!   Newtonian (`c` = None), the kick is zero and a step is the exact Kepler flow: the
//!   only error left is round-off.
//! * The energy is `KeplerRelativistic`'s (and `Kepler`'s when Newtonian), formula for
//!   formula, so the monitor reports the same numbers as the Python layer computes.
//!
//! Faults: a lane whose Kepler solve fails (non-finite input or overflow, no
//! convergence) turns NaN, so the engine's fault check stops that orbit alone as
//! "non-finite"; a radial plunge into r = 0 (the solver's `Singular`) is a collision.
//! A long exact drift can pass a pericentre that neither endpoint is near, so the drift
//! also records in `closest` the distance of a pericentre it passes (from its own
//! solution: r·v turning from negative to positive).
//!
//! Bit-identity: a lane's arithmetic does not depend on its block's other lanes (masked
//! iteration) nor on the SIMD level, so a state's trajectory does not depend on its batch.

use super::{lane_r2, relativistic_kepler_items, KeplerWisdomHolman};
use crate::analytic::lanes::kepler_drift;
use crate::lanes::{Block, Lanes, Update};
use crate::systems::{Fault, SplitHamiltonian};

/// Slot of the orbit's h² (zero when Newtonian: no kick reads it).
const H2: usize = 6;

impl SplitHamiltonian<7> for KeplerWisdomHolman {
    relativistic_kepler_items!();

    // The drift's solver is long arithmetic on every lane and fills 512-bit units, plain
    // or compensated (CPU time per orbit-step, 256 vs 512 bits: plain `kepler` 58 vs 52 ns
    // at P/137.3, compensated 79 vs 67 ns at P/10).
    const WIDE: bool = true;

    #[inline(always)]
    fn kick_rate<const L: usize>(&self, b: &mut Block<7, L>, rate: &mut [Lanes<L>; 7]) {
        let inv_c2 = self.inv_c2();
        let s = &b.s;
        for l in 0..L {
            let r2 = lane_r2(s, l);
            b.closest[l] = b.closest[l].min(r2);
            let k = -self.gm / (r2 * r2.sqrt()) * (3.0 * s[H2][l] * inv_c2 / r2);
            rate[3][l] = k * s[0][l];
            rate[4][l] = k * s[1][l];
            rate[5][l] = k * s[2][l];
        }
    }

    #[inline(always)]
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<7, L>, h: f64) {
        let r0 = [b.s[0], b.s[1], b.s[2]];
        let v0 = [b.s[3], b.s[4], b.s[5]];
        let c_r = [b.comp[0], b.comp[1], b.comp[2]];
        let c_v = [b.comp[3], b.comp[4], b.comp[5]];
        let (flow, inc) = kepler_drift(self.gm, &[h; L], &r0, &v0, &c_r, &c_v, true);
        for l in 0..L {
            for k in 0..6 {
                U::add_pair(
                    &mut b.s[k][l],
                    &mut b.comp[k][l],
                    inc.hi[k][l],
                    inc.lo[k][l],
                );
            }
            // A radial orbit's pericentre is r = 0 (q = 0), which the universal-variable
            // flow passes through as a bounce: a collision whatever the radius.
            b.closest[l] = b.closest[l].min(flow.pericentre_r2[l]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analytic::universal::propagate;
    use crate::lanes::{Compensated, Plain};
    use crate::systems::kepler::{Kepler, KeplerParams, KeplerRelativistic};
    use crate::systems::non_finite;
    use std::f64::consts::TAU;

    fn wh(gm: f64, c: Option<f64>, collision_radius: f64) -> KeplerWisdomHolman {
        KeplerWisdomHolman(KeplerParams::new(gm, c, collision_radius))
    }

    const Y: [f64; 6] = [0.7, -0.4, 0.2, 0.1, 1.1, -0.3];

    #[test]
    fn the_drift_is_the_exact_kepler_flow() {
        let k = wh(1.3, None, 0.0);
        let mut b = Block::<7, 1>::from_states(&[k.from_public(&Y)]);
        k.drift::<Plain, 1>(&mut b, 0.37);
        let (r, v) = propagate(1.3, [Y[0], Y[1], Y[2]], [Y[3], Y[4], Y[5]], 0.37).unwrap();
        for i in 0..3 {
            assert!((b.s[i][0] - r[i]).abs() < 1e-15, "{i}");
            assert!((b.s[3 + i][0] - v[i]).abs() < 1e-15, "{i}");
        }
    }

    #[test]
    fn kick_plus_kepler_force_is_the_relativistic_force() {
        let (wh, rel, newton) = (
            wh(2.0, Some(3.0), 0.0),
            KeplerRelativistic(KeplerParams::new(2.0, Some(3.0), 0.0)),
            Kepler(KeplerParams::new(2.0, None, 0.0)),
        );
        let mut kick = [[0.0; 1]; 7];
        wh.kick_rate(
            &mut Block::<7, 1>::from_states(&[wh.from_public(&Y)]),
            &mut kick,
        );
        let mut full = [[0.0; 1]; 7];
        rel.kick_rate(
            &mut Block::<7, 1>::from_states(&[rel.from_public(&Y)]),
            &mut full,
        );
        let mut kepler = [[0.0; 1]; 6];
        newton.kick_rate(
            &mut Block::<6, 1>::from_states(&[newton.from_public(&Y)]),
            &mut kepler,
        );
        for i in 3..6 {
            let sum = kick[i][0] + kepler[i][0];
            assert!((sum - full[i][0]).abs() < 1e-14 * full[i][0].abs(), "{i}");
        }
        let e = |s: [f64; 7]| wh.energy(&Block::<7, 1>::from_states(&[s]).s)[0];
        let e_rel = rel.energy(&Block::<7, 1>::from_states(&[rel.from_public(&Y)]).s)[0];
        assert_eq!(e(wh.from_public(&Y)).to_bits(), e_rel.to_bits());
    }

    #[test]
    fn newtonian_kicks_are_zero() {
        let k = wh(1.0, None, 0.0);
        let mut rate = [[1.0; 1]; 7];
        k.kick_rate(
            &mut Block::<7, 1>::from_states(&[k.from_public(&Y)]),
            &mut rate,
        );
        assert!((3..6).all(|i| rate[i][0] == 0.0));
    }

    #[test]
    fn a_failed_solve_turns_only_its_lane_nan() {
        let k = wh(1.0, None, 0.0);
        // Lane 1 overflows inside the solver (|v|² |r|/GM is not representable).
        let bad = [1.0, 0.0, 0.0, 0.0, 1e300, 0.0];
        let mut b = Block::<7, 2>::from_states(&[k.from_public(&Y), k.from_public(&bad)]);
        k.drift::<Compensated, 2>(&mut b, 0.1);
        assert!(!non_finite(&b.lane(0)));
        assert!((0..6).all(|i| b.s[i][1].is_nan()));
        assert_eq!(k.fault(&b.lane(1), b.closest[1]), Some(Fault::NonFinite));
    }

    #[test]
    fn a_radial_plunge_is_a_collision() {
        // Falling straight in from rest at r = 1 reaches r = 0 at t = π/(2√2); the
        // universal-variable flow comes out the other side, bouncing.
        let k = wh(1.0, None, 0.0);
        let fall = std::f64::consts::PI / 8f64.sqrt();
        for (h, collides) in [(0.9 * fall, false), (1.1 * fall, true)] {
            let mut b =
                Block::<7, 1>::from_states(&[k.from_public(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0])]);
            k.drift::<Plain, 1>(&mut b, h);
            let expected = collides.then_some(Fault::Collision);
            assert_eq!(k.fault(&b.lane(0), b.closest[0]), expected, "{h}");
        }
    }

    #[test]
    fn a_pericentre_between_the_endpoints_is_seen() {
        // e = 0.9, a = 1: q = 0.1. One drift from apocentre across the pericentre to the
        // apocentre again's mirror point; the endpoints stay far out.
        let k = wh(1.0, None, 0.2);
        let apo = [-1.9, 0.0, 0.0, 0.0, -(0.1f64 / 1.9).sqrt(), 0.0];
        let period = TAU;
        for (h, passes) in [
            (0.45 * period, false),
            (0.55 * period, true),
            (-0.55 * period, true),
            (1.4 * period, true),
        ] {
            let mut b = Block::<7, 1>::from_states(&[k.from_public(&apo)]);
            k.drift::<Plain, 1>(&mut b, h);
            let r2 = b.s[0][0] * b.s[0][0] + b.s[1][0] * b.s[1][0];
            assert!(r2 > 0.2 * 0.2, "{h}: the endpoint itself is outside");
            let expected = if passes { Some(Fault::Collision) } else { None };
            assert_eq!(k.fault(&b.lane(0), b.closest[0]), expected, "{h}");
            if passes {
                assert!(
                    (b.closest[0].sqrt() - 0.1).abs() < 1e-14,
                    "{h}: q = {}",
                    b.closest[0].sqrt()
                );
            }
        }
        // Unbound: the one pericentre, either way round.
        let hyper = [0.5, -3.0, 0.0, 0.0, 1.2, 0.0];
        for (h, passes) in [(1.0, false), (4.0, true)] {
            let mut b = Block::<7, 1>::from_states(&[k.from_public(&hyper)]);
            k.drift::<Plain, 1>(&mut b, h);
            assert_eq!(b.closest[0] < f64::INFINITY, passes, "{h}");
        }
    }
}
