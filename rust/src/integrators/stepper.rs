//! The one stepping routine every splitting runs through, and the RK4 baseline.

use super::Splitting;
use crate::lanes::{add_scaled, Block, Lanes, Update};
use crate::systems::SplitHamiltonian;

/// A splitting's coefficients multiplied by the step, computed once per run.
#[derive(Clone, Debug)]
pub struct ScaledSplitting {
    kicks: Vec<f64>,
    drifts: Vec<f64>,
}

impl ScaledSplitting {
    pub fn new(s: &Splitting, h: f64) -> Self {
        ScaledSplitting {
            kicks: s.kicks.iter().map(|a| a * h).collect(),
            drifts: s.drifts.iter().map(|b| b * h).collect(),
        }
    }

    /// The same splitting over `theta` of the step: a sub-step of the same method
    /// (θ = 1 gives the step's own coefficients, bit for bit).
    pub fn fraction(&self, theta: f64) -> Self {
        ScaledSplitting {
            kicks: self.kicks.iter().map(|a| a * theta).collect(),
            drifts: self.drifts.iter().map(|b| b * theta).collect(),
        }
    }
}

/// One step of a splitting. On entry `rate` holds the kick rate at the current
/// coordinates; on exit it holds the rate at the new ones, ready for the next step.
#[inline(always)]
pub fn splitting_step<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
) {
    // kick drift | rate kick drift | … | rate kick: each group one pass where the system
    // fuses it, so a leapfrog step reads and writes the block twice, not four times.
    let m = c.drifts.len();
    sys.kick_drift::<U, L>(b, rate, c.kicks[0], c.drifts[0]);
    for i in 1..m {
        sys.rate_kick_drift::<U, L>(b, rate, c.kicks[i], Some(c.drifts[i]));
    }
    sys.rate_kick_drift::<U, L>(b, rate, c.kicks[m], None);
}

/// One classical Runge–Kutta step; the final combination goes through the update policy.
/// It evaluates no kick rate, so near-collisions are seen only in the states themselves.
#[inline(always)]
pub fn rk4_step<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    b: &mut Block<N, L>,
    h: f64,
) {
    let s0 = b.s;
    let mut k1 = [[0.0; L]; N];
    let mut k2 = [[0.0; L]; N];
    let mut k3 = [[0.0; L]; N];
    let mut k4 = [[0.0; L]; N];
    let mut tmp = [[0.0; L]; N];
    let stage = |tmp: &mut [Lanes<L>; N], k: &[Lanes<L>; N], a: f64| {
        for j in 0..N {
            for l in 0..L {
                tmp[j][l] = s0[j][l] + a * k[j][l];
            }
        }
    };
    sys.derivative(&s0, &mut k1);
    stage(&mut tmp, &k1, 0.5 * h);
    sys.derivative(&tmp, &mut k2);
    stage(&mut tmp, &k2, 0.5 * h);
    sys.derivative(&tmp, &mut k3);
    stage(&mut tmp, &k3, h);
    sys.derivative(&tmp, &mut k4);
    for j in 0..N {
        let inc: Lanes<L> =
            std::array::from_fn(|l| (k1[j][l] + 2.0 * k2[j][l] + 2.0 * k3[j][l] + k4[j][l]) / 6.0);
        add_scaled::<U, N, L>(b, j, h, &inc);
    }
}
