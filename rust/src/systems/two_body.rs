//! The gravitational two-body problem in inertial coordinates,
//! H = ½ m1 |v1|² + ½ m2 |v2|² − G m1 m2 / |r1 − r2|, state [r1, r2, v1, v2].
//! Drift: r1 += h v1, r2 += h v2. Kick: with r = r1 − r2,
//! v1 += −h G m2 r/|r|³ and v2 += h G m1 r/|r|³, equal and opposite impulses, so the
//! total momentum and angular momentum are conserved by each sub-flow.

use nalgebra::Vector3;

use super::kepler::{cross, radial, radial_pericentre_passed, vec3};
use super::{separation_fault, Fault, SplitHamiltonian};
use crate::lanes::{add_scaled, Block, Lanes, Update};
use crate::registry::{Domain, KickDrift, Param, Registration};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBody {
    pub m1: f64,
    pub m2: f64,
    pub g: f64,
    /// A pair whose separation falls to this distance (or to zero) stops with
    /// `Fault::Collision`.
    pub collision_radius: f64,
}

impl TwoBody {
    pub fn new(m1: f64, m2: f64, g: f64) -> Self {
        TwoBody {
            m1,
            m2,
            g,
            collision_radius: 0.0,
        }
    }
}

/// The separation r1 − r2 of lane `l` and its squared length, [dx, dy, dz, |r|²].
#[inline(always)]
fn separation2<const L: usize>(s: &[Lanes<L>; 12], l: usize) -> [f64; 4] {
    let d = [s[0][l] - s[3][l], s[1][l] - s[4][l], s[2][l] - s[5][l]];
    [d[0], d[1], d[2], d[0] * d[0] + d[1] * d[1] + d[2] * d[2]]
}

pub const REGISTRATION: Registration = Registration {
    name: "TwoBody",
    params: &[
        Param::required("m1", Domain::Positive),
        Param::required("m2", Domain::Positive),
        Param::required("G", Domain::Positive),
        Param::required("collision_radius", Domain::NonNegative),
    ],
    dim: <TwoBody as SplitHamiltonian<12>>::PUBLIC_DIM,
    conserved: &["energy", "momentum", "angular_momentum"],
    centre: <TwoBody as SplitHamiltonian<12>>::HAS_CENTRE,
    configure: |v| {
        Box::new(KickDrift(TwoBody {
            m1: v.get(0),
            m2: v.get(1),
            g: v.get(2),
            collision_radius: v.get(3),
        }))
    },
};

impl SplitHamiltonian<12> for TwoBody {
    const PUBLIC_DIM: usize = 12;
    const KICKED: &'static [usize] = &[6, 7, 8, 9, 10, 11];
    const HAS_ANGULAR_MOMENTUM: bool = true;

    fn from_public(&self, y: &[f64]) -> [f64; 12] {
        std::array::from_fn(|k| y[k])
    }

    fn to_public(&self, s: &[f64; 12], y: &mut [f64]) {
        y[..12].copy_from_slice(s);
    }

    #[inline(always)]
    fn kick_rate<const L: usize>(&self, b: &mut Block<12, L>, rate: &mut [Lanes<L>; 12]) {
        for l in 0..L {
            let [dx, dy, dz, r2] = separation2(&b.s, l);
            b.closest[l] = b.closest[l].min(r2);
            let k = self.g / (r2 * r2.sqrt());
            let (k1, k2) = (-k * self.m2, k * self.m1);
            rate[6][l] = k1 * dx;
            rate[7][l] = k1 * dy;
            rate[8][l] = k1 * dz;
            rate[9][l] = k2 * dx;
            rate[10][l] = k2 * dy;
            rate[11][l] = k2 * dz;
        }
    }

    #[inline(always)]
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<12, L>, h: f64) {
        for i in 0..6 {
            let v = b.s[6 + i];
            add_scaled::<U, 12, L>(b, i, h, &v);
        }
    }

    #[inline(always)]
    fn derivative<const L: usize>(&self, s: &[Lanes<L>; 12], ds: &mut [Lanes<L>; 12]) {
        for l in 0..L {
            let [dx, dy, dz, r2] = separation2(s, l);
            let k = self.g / (r2 * r2.sqrt());
            let (k1, k2) = (-k * self.m2, k * self.m1);
            for i in 0..6 {
                ds[i][l] = s[6 + i][l];
            }
            ds[6][l] = k1 * dx;
            ds[7][l] = k1 * dy;
            ds[8][l] = k1 * dz;
            ds[9][l] = k2 * dx;
            ds[10][l] = k2 * dy;
            ds[11][l] = k2 * dz;
        }
    }

    #[inline(always)]
    fn energy<const L: usize>(&self, s: &[Lanes<L>; 12]) -> Lanes<L> {
        std::array::from_fn(|l| {
            let v1 = s[6][l] * s[6][l] + s[7][l] * s[7][l] + s[8][l] * s[8][l];
            let v2 = s[9][l] * s[9][l] + s[10][l] * s[10][l] + s[11][l] * s[11][l];
            let r = separation2(s, l)[3].sqrt();
            0.5 * (self.m1 * v1 + self.m2 * v2) - self.g * self.m1 * self.m2 / r
        })
    }

    /// The total angular momentum m1 r1 × v1 + m2 r2 × v2.
    /// The budget of the relative motion, ½ μ |v1 − v2|² + G m1 m2/r: the kicks are equal
    /// and opposite, so the centre of mass's energy never changes.
    #[inline(always)]
    fn energy_budget<const L: usize>(&self, s: &[Lanes<L>; 12]) -> Lanes<L> {
        let mu = self.m1 * self.m2 / (self.m1 + self.m2);
        std::array::from_fn(|l| {
            let dv: [f64; 3] = std::array::from_fn(|i| s[6 + i][l] - s[9 + i][l]);
            let v2 = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2];
            0.5 * mu * v2 + self.g * self.m1 * self.m2 / separation2(s, l)[3].sqrt()
        })
    }

    const HAS_CENTRE: bool = true;

    #[inline(always)]
    fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; 12]) -> [Lanes<L>; 3] {
        let (l1, l2) = (cross(s, 0, 6), cross(s, 3, 9));
        std::array::from_fn(|i| std::array::from_fn(|l| self.m1 * l1[i][l] + self.m2 * l2[i][l]))
    }

    fn passed_through_singularity(&self, start: &[f64; 12], end: &[f64; 12]) -> bool {
        radial_pericentre_passed(
            &relative(start, 0),
            &relative(start, 6),
            &relative(end, 0),
            &relative(end, 6),
        )
    }

    fn on_collision_course(&self, s: &[f64; 12]) -> bool {
        radial(&relative(s, 0), &relative(s, 6))
    }

    fn fault(&self, s: &[f64; 12], closest: f64) -> Option<Fault> {
        let r2 = relative(s, 0).norm_squared();
        separation_fault(s, r2, closest, self.collision_radius)
    }
}

/// r1 − r2 (at = 0) or v1 − v2 (at = 6) of a two-body state: its reduction to the
/// relative coordinate.
fn relative(s: &[f64; 12], at: usize) -> Vector3<f64> {
    vec3(&s[at..]) - vec3(&s[at + 3..])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_impulses_are_equal_and_opposite() {
        let sys = TwoBody::new(3.0, 0.5, 2.0);
        let y = [1.0, 0.0, 0.2, -0.5, 0.3, 0.0, 0.0, 0.4, 0.0, 0.1, -2.4, 0.0];
        let mut b = Block::<12, 1>::from_states(&[y]);
        let mut rate = [[0.0; 1]; 12];
        sys.kick_rate(&mut b, &mut rate);
        for i in 0..3 {
            let net = sys.m1 * rate[6 + i][0] + sys.m2 * rate[9 + i][0];
            assert!(net.abs() < 1e-15, "axis {i}: net force {net}");
        }
    }
}
