//! The Kepler problem with the seed's relativistic correction (API.md): the effective
//! potential gains −GM h²/(c² r³), h being the orbit's angular momentum taken from its
//! initial state, a parameter of the orbit. Per unit reduced mass,
//! H = ½|v|² − GM/r − GM h²/(c² r³), so a = −GM r/r³ (1 + 3h²/(c² r²)).
//!
//! Internal state [x, y, z, vx, vy, vz, h²]: the orbit's h² rides along in a slot no
//! sub-flow changes, so every orbit of a batch keeps its own. The Newtonian `Kepler`
//! stays separate, free of the extra multiply on its hot path.

use super::kepler::cross;
use super::{separation_fault, Fault, SplitHamiltonian};
use crate::lanes::{add_scaled, Block, Lanes, Update};

/// Slot of the orbit's h².
const H2: usize = 6;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeplerRelativistic {
    pub gm: f64,
    pub c: f64,
    /// An orbit whose separation falls to this radius (or to zero) stops with
    /// `Fault::Collision`.
    pub collision_radius: f64,
}

impl KeplerRelativistic {
    pub fn new(gm: f64, c: f64) -> Self {
        KeplerRelativistic {
            gm,
            c,
            collision_radius: 0.0,
        }
    }

    /// −GM (1 + 3h²/(c² r²)) / r³ for r², the factor of r in the acceleration.
    #[inline(always)]
    fn radial_factor(&self, r2: f64, h2: f64) -> f64 {
        relativistic_radial_factor(self.gm, 1.0 / (self.c * self.c), r2, h2)
    }
}

impl SplitHamiltonian<7> for KeplerRelativistic {
    const PUBLIC_DIM: usize = 6;
    const KICKED: &'static [usize] = &[3, 4, 5];
    const HAS_ANGULAR_MOMENTUM: bool = true;

    fn from_public(&self, y: &[f64]) -> [f64; 7] {
        let hx = y[1] * y[5] - y[2] * y[4];
        let hy = y[2] * y[3] - y[0] * y[5];
        let hz = y[0] * y[4] - y[1] * y[3];
        [
            y[0],
            y[1],
            y[2],
            y[3],
            y[4],
            y[5],
            hx * hx + hy * hy + hz * hz,
        ]
    }

    fn to_public(&self, s: &[f64; 7], y: &mut [f64]) {
        y[..6].copy_from_slice(&s[..6]);
    }

    #[inline(always)]
    fn kick_rate<const L: usize>(&self, b: &mut Block<7, L>, rate: &mut [Lanes<L>; 7]) {
        let s = &b.s;
        for l in 0..L {
            let r2 = s[0][l] * s[0][l] + s[1][l] * s[1][l] + s[2][l] * s[2][l];
            b.closest[l] = b.closest[l].min(r2);
            let k = self.radial_factor(r2, s[H2][l]);
            rate[3][l] = k * s[0][l];
            rate[4][l] = k * s[1][l];
            rate[5][l] = k * s[2][l];
        }
    }

    #[inline(always)]
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<7, L>, h: f64) {
        for i in 0..3 {
            let v = b.s[3 + i];
            add_scaled::<U, 7, L>(b, i, h, &v);
        }
    }

    #[inline(always)]
    fn derivative<const L: usize>(&self, s: &[Lanes<L>; 7], ds: &mut [Lanes<L>; 7]) {
        for l in 0..L {
            let r2 = s[0][l] * s[0][l] + s[1][l] * s[1][l] + s[2][l] * s[2][l];
            let k = self.radial_factor(r2, s[H2][l]);
            for i in 0..3 {
                ds[i][l] = s[3 + i][l];
                ds[3 + i][l] = k * s[i][l];
            }
            ds[H2][l] = 0.0;
        }
    }

    #[inline(always)]
    fn energy<const L: usize>(&self, s: &[Lanes<L>; 7]) -> Lanes<L> {
        let inv_c2 = 1.0 / (self.c * self.c);
        std::array::from_fn(|l| {
            let r2 = s[0][l] * s[0][l] + s[1][l] * s[1][l] + s[2][l] * s[2][l];
            let v2 = s[3][l] * s[3][l] + s[4][l] * s[4][l] + s[5][l] * s[5][l];
            relativistic_energy(self.gm, inv_c2, r2, v2, s[H2][l])
        })
    }

    #[inline(always)]
    fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; 7]) -> [Lanes<L>; 3] {
        cross(s, 0, 3)
    }

    fn passed_through_singularity(&self, start: &[f64; 7], end: &[f64; 7]) -> bool {
        self.on_collision_course(start) && super::kepler::reversed(&start[..3], &end[..3])
    }

    fn on_collision_course(&self, s: &[f64; 7]) -> bool {
        super::kepler::radial(&s[..3], &s[3..6])
    }

    fn fault(&self, s: &[f64; 7], closest: f64) -> Option<Fault> {
        let r2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
        separation_fault(s, r2, closest, self.collision_radius)
    }
}

/// k of the acceleration a = k r, −GM/r³ (1 + 3h²/(c² r²)), from r², h² and 1/c².
#[inline(always)]
pub(crate) fn relativistic_radial_factor(gm: f64, inv_c2: f64, r2: f64, h2: f64) -> f64 {
    -gm / (r2 * r2.sqrt()) * (1.0 + 3.0 * h2 * inv_c2 / r2)
}

/// The conserved energy ½v² − GM/r − GM h²/(c² r³) of one state, from r², v², h² and
/// 1/c² (zero: Newtonian). Shared by every split of the relativistic Kepler problem.
#[inline(always)]
pub(crate) fn relativistic_energy(gm: f64, inv_c2: f64, r2: f64, v2: f64, h2: f64) -> f64 {
    0.5 * v2 - gm / r2.sqrt() * (1.0 + h2 * inv_c2 / r2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::systems::Kepler;

    #[test]
    fn the_correction_is_the_gradient_of_its_potential() {
        // −∂/∂x of −GM/r − GM h²/(c² r³), by central differences, against the kick rate.
        let k = KeplerRelativistic::new(1.0, 3.0);
        let s0 = k.from_public(&[0.7, -0.4, 0.2, 0.1, 1.1, -0.3]);
        let mut b = Block::<7, 1>::from_states(&[s0]);
        let mut rate = [[0.0; 1]; 7];
        k.kick_rate(&mut b, &mut rate);
        let potential = |s: &[f64; 7]| {
            let mut t = *s;
            t[3..6].fill(0.0);
            k.energy(&Block::<7, 1>::from_states(&[t]).s)[0]
        };
        for i in 0..3 {
            let d = 1e-5;
            let (mut up, mut down) = (s0, s0);
            up[i] += d;
            down[i] -= d;
            let force = -(potential(&up) - potential(&down)) / (2.0 * d);
            assert!(
                (force - rate[3 + i][0]).abs() < 1e-8,
                "{i}: {force} vs {}",
                rate[3 + i][0]
            );
        }
    }

    #[test]
    fn a_large_c_is_newtonian() {
        let y = [1.0, 0.2, -0.1, 0.0, 1.2, 0.3];
        let k = KeplerRelativistic::new(2.0, 1e12);
        let n = Kepler::new(2.0);
        let (mut rk, mut rn) = ([[0.0; 1]; 7], [[0.0; 1]; 6]);
        k.kick_rate(
            &mut Block::<7, 1>::from_states(&[k.from_public(&y)]),
            &mut rk,
        );
        n.kick_rate(
            &mut Block::<6, 1>::from_states(&[n.from_public(&y)]),
            &mut rn,
        );
        for i in 3..6 {
            assert!((rk[i][0] - rn[i][0]).abs() <= 1e-20 + 1e-15 * rn[i][0].abs());
        }
    }
}
