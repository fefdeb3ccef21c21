//! The simple pendulum, L = ½ m l² θ̇² + m g l cos θ, θ from the downward vertical.
//! With ω = θ̇: H = ½ m l² ω² − m g l cos θ. Drift: θ += h ω. Kick: ω += −h (g/l) sin θ,
//! with the sine taken over whole lanes (`lane_math`), so that the kick vectorises.

use super::{non_finite, Fault, SplitHamiltonian};
use crate::lane_math;
use crate::lanes::{add_scaled, Block, Lanes, Update};
use crate::registry::{Domain, KickDrift, Param, Registration};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimplePendulum {
    pub length: f64,
    /// Any finite value: zero is a free rotor, negative an inverted gravity.
    pub g: f64,
    pub mass: f64,
}

impl SimplePendulum {
    pub fn new(length: f64, g: f64, mass: f64) -> Self {
        SimplePendulum { length, g, mass }
    }
}

pub const REGISTRATION: Registration = Registration {
    name: "SimplePendulum",
    params: &[
        Param::required("length", Domain::Positive),
        Param::required("g", Domain::Finite),
        Param::required("mass", Domain::Positive),
    ],
    dim: <SimplePendulum as SplitHamiltonian<2>>::PUBLIC_DIM,
    conserved: &["energy"],
    centre: <SimplePendulum as SplitHamiltonian<2>>::HAS_CENTRE,
    configure: |v| Box::new(KickDrift(SimplePendulum::new(v.get(0), v.get(1), v.get(2)))),
};

impl SplitHamiltonian<2> for SimplePendulum {
    const PUBLIC_DIM: usize = 2;
    const KICKED: &'static [usize] = &[1];
    const HAS_ANGULAR_MOMENTUM: bool = false;

    fn from_public(&self, y: &[f64]) -> [f64; 2] {
        [y[0], y[1]]
    }

    fn to_public(&self, s: &[f64; 2], y: &mut [f64]) {
        y[..2].copy_from_slice(s);
    }

    #[inline(always)]
    fn kick_rate<const L: usize>(&self, b: &mut Block<2, L>, rate: &mut [Lanes<L>; 2]) {
        let k = -self.g / self.length;
        let sin = lane_math::sin(&b.s[0]);
        for l in 0..L {
            rate[1][l] = k * sin[l];
        }
    }

    #[inline(always)]
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<2, L>, h: f64) {
        let omega = b.s[1];
        add_scaled::<U, 2, L>(b, 0, h, &omega);
    }

    const FORCE_GRADIENT: bool = true;

    /// The lane sine fills 512-bit units (measured ~20% faster than 256 bits).
    const WIDE: bool = true;

    /// F = k sin θ with k = −g/l, so G = d(F²)/dθ = 2k cos θ F.
    #[inline(always)]
    fn force_gradient<const L: usize>(
        &self,
        b: &Block<2, L>,
        rate: &[Lanes<L>; 2],
        grad: &mut [Lanes<L>; 2],
    ) {
        let k2 = 2.0 * (-self.g / self.length);
        let cos = lane_math::cos(&b.s[0]);
        for l in 0..L {
            grad[1][l] = k2 * cos[l] * rate[1][l];
        }
    }

    /// The default's arithmetic with one sine-cosine pass for both the force and its
    /// gradient (the default takes them in two).
    #[inline(always)]
    fn rate_gradient_kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<2, L>,
        rate: &mut [Lanes<L>; 2],
        h_kick: f64,
        h_grad: f64,
        h_drift: Option<f64>,
    ) {
        let k = -self.g / self.length;
        let k2 = 2.0 * k;
        let (sin, cos) = lane_math::sin_cos(&b.s[0]);
        let (s, c) = (&mut b.s[1], &mut b.comp[1]);
        for l in 0..L {
            rate[1][l] = k * sin[l];
            let grad = k2 * cos[l] * rate[1][l];
            U::add(&mut s[l], &mut c[l], h_kick * rate[1][l] + h_grad * grad);
        }
        if let Some(h) = h_drift {
            self.drift::<U, L>(b, h);
        }
    }

    #[inline(always)]
    fn derivative<const L: usize>(&self, s: &[Lanes<L>; 2], ds: &mut [Lanes<L>; 2]) {
        let k = -self.g / self.length;
        let sin = lane_math::sin(&s[0]);
        for l in 0..L {
            ds[0][l] = s[1][l];
            ds[1][l] = k * sin[l];
        }
    }

    #[inline(always)]
    fn energy<const L: usize>(&self, s: &[Lanes<L>; 2]) -> Lanes<L> {
        let ml = self.mass * self.length;
        std::array::from_fn(|l| {
            0.5 * ml * self.length * s[1][l] * s[1][l] - ml * self.g * s[0][l].cos()
        })
    }

    #[inline(always)]
    fn angular_momentum<const L: usize>(&self, _s: &[Lanes<L>; 2]) -> [Lanes<L>; 3] {
        [[0.0; L]; 3]
    }

    fn fault(&self, s: &[f64; 2], _closest: f64) -> Option<Fault> {
        non_finite(s).then_some(Fault::NonFinite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::compositions::splittings;
    use crate::integrators::stepper::{splitting_step, ScaledSplitting};
    use crate::lanes::Plain;

    #[test]
    fn leapfrog_keeps_the_energy_of_a_large_swing_bounded() {
        let p = SimplePendulum::new(1.0, 9.81, 1.0);
        let lf = &splittings()[0];
        let c = ScaledSplitting::new(lf, 1e-3);
        let mut b = Block::<2, 1>::from_states(&[[2.5, 0.0]]);
        let e0 = p.energy(&b.s)[0];
        let mut rate = [[0.0; 1]; 2];
        p.kick_rate(&mut b, &mut rate);
        let mut worst: f64 = 0.0;
        for _ in 0..20_000 {
            splitting_step::<SimplePendulum, Plain, 2, 1>(&p, &c, &mut b, &mut rate);
            worst = worst.max(((p.energy(&b.s)[0] - e0) / e0).abs());
        }
        // Leapfrog's energy error is O(h²) and does not grow: ~1e-5 at this step.
        assert!(worst < 1e-4, "worst relative energy error {worst}");
    }
}
