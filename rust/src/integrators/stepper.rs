//! The one stepping routine every splitting runs through, and the RK4 baseline.

use super::processed::ScaledProcessor;
use super::Splitting;
use crate::lanes::{add_scaled, Block, Lanes, Update};
use crate::systems::{apply_kick, SplitHamiltonian};

/// A splitting's coefficients multiplied by the step (the gradient ones by its cube),
/// computed once per run.
#[derive(Clone, Debug)]
pub struct ScaledSplitting {
    kicks: Vec<f64>,
    drifts: Vec<f64>,
    /// Per kick, zero for a plain one; empty for a splitting without force gradients.
    gradients: Vec<f64>,
    /// The step starts and ends with a drift: no kick at either end, so no rate is
    /// carried from one step to the next.
    drift_ends: bool,
    /// A processed method's corrector (the splitting is then its kernel): applied to
    /// reported copies only, never in the steps.
    pub processor: Option<Box<ScaledProcessor>>,
}

impl ScaledSplitting {
    pub fn new(s: &Splitting, h: f64) -> Self {
        let m = s.drifts.len();
        ScaledSplitting {
            kicks: s.kicks.iter().map(|a| a * h).collect(),
            drifts: s.drifts.iter().map(|b| b * h).collect(),
            gradients: if s.uses_force_gradient() {
                s.gradients.iter().map(|c| c * (h * h * h)).collect()
            } else {
                Vec::new()
            },
            // With no kick inside the step either ("kepler"), the end kicks stay: their
            // force evaluation is how the engine sees a step come near the centre.
            drift_ends: m > 1 && s.kicks[0] == 0.0 && s.kicks[m] == 0.0,
            processor: (!s.processor.is_empty())
                .then(|| Box::new(ScaledProcessor::new(&s.processor, h))),
        }
    }

    /// The same splitting over `theta` of the step: a sub-step of the same method
    /// (θ = 1 gives the step's own coefficients, bit for bit).
    pub fn fraction(&self, theta: f64) -> Self {
        ScaledSplitting {
            kicks: self.kicks.iter().map(|a| a * theta).collect(),
            drifts: self.drifts.iter().map(|b| b * theta).collect(),
            gradients: self
                .gradients
                .iter()
                .map(|c| c * (theta * theta * theta))
                .collect(),
            drift_ends: self.drift_ends,
            processor: self.processor.as_ref().map(|p| Box::new(p.fraction(theta))),
        }
    }

    /// Whether each step starts and ends with a kick and no kick uses a force gradient:
    /// the shape whose passes each end in a force evaluation (`kick_ended_step`).
    pub fn kicks_at_ends(&self) -> bool {
        self.gradients.is_empty() && !self.drift_ends
    }

    /// Whether it is the leapfrog: kicks at the ends and one force evaluation a step.
    pub fn is_leapfrog(&self) -> bool {
        self.drifts.len() == 1 && self.kicks_at_ends()
    }

    /// `fraction(theta)` written into `out`, a clone of this splitting: the same
    /// coefficients, with no allocation (the event root finder takes many sub-steps).
    pub fn fraction_into(&self, theta: f64, out: &mut Self) {
        for (o, a) in out.kicks.iter_mut().zip(&self.kicks) {
            *o = a * theta;
        }
        for (o, b) in out.drifts.iter_mut().zip(&self.drifts) {
            *o = b * theta;
        }
        for (o, c) in out.gradients.iter_mut().zip(&self.gradients) {
            *o = c * (theta * theta * theta);
        }
    }
}

/// One step of a splitting. On entry `rate` holds the kick rate at the current
/// coordinates (unless the step starts with a drift); on exit it holds the rate at the
/// new ones, ready for the next step.
#[inline(always)]
pub fn splitting_step<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
) {
    if c.kicks_at_ends() {
        return kick_ended_step::<S, U, N, L>(sys, c, b, rate, |_, _| {});
    }
    let m = c.drifts.len();
    // kick drift | rate kick drift | … | rate kick, a force-gradient kick computing its
    // gradient with its rate; a step that starts with a drift carries no rate in.
    if c.drift_ends {
        sys.drift::<U, L>(b, c.drifts[0]);
    } else {
        sys.kick_drift::<U, L>(b, rate, c.kicks[0], c.drifts[0]);
    }
    for i in 1..m {
        match c.gradients.get(i) {
            Some(&g) if g != 0.0 => {
                sys.rate_gradient_kick_drift::<U, L>(b, rate, c.kicks[i], g, Some(c.drifts[i]))
            }
            _ => sys.rate_kick_drift::<U, L>(b, rate, c.kicks[i], Some(c.drifts[i])),
        }
    }
    if !c.drift_ends {
        sys.rate_kick_drift::<U, L>(b, rate, c.kicks[m], None);
    }
}

/// One step of a splitting with kicks at its ends and no force gradient
/// (`kicks_at_ends`): kick drift rate | kick drift rate | … | kick drift rate kick, one
/// pass over the lanes per force evaluation where the system fuses it, so that the
/// additions (four per update when compensated) overlap the square root and the division.
/// `seen(lane, r·v)` gets each lane's radial motion at the step's end inside the last
/// pass, where the system sees it (`SEES_RADIAL_MOTION`).
#[inline(always)]
pub fn kick_ended_step<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
    seen: impl FnMut(usize, f64),
) {
    let m = c.drifts.len();
    for i in 0..m - 1 {
        sys.kick_drift_rate::<U, L>(b, rate, None, c.kicks[i], c.drifts[i], None);
    }
    sys.kick_drift_rate_seen::<U, L>(
        b,
        rate,
        None,
        c.kicks[m - 1],
        c.drifts[m - 1],
        Some(c.kicks[m]),
        seen,
    );
}

/// `steps` ≥ 1 leapfrog steps, each step's closing kick carried into the next step's
/// pass (the same operations on every value, in the same order), so that a pass ends at
/// its force evaluation and a system can pipeline it over the lanes (Kepler: plain
/// 2.5-2.9 -> 2.25-2.3 ns per orbit-step, compensated 3.98 -> 3.65-3.75). `seen(j, lane,
/// r·v)` gets the radial motion at the end of step j < `steps` − 1 inside the pass that
/// carries its closing kick, where the system sees it (`SEES_RADIAL_MOTION`); the last
/// step's end is the block's state on return.
#[inline(always)]
pub fn carried_leapfrog<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
    steps: u64,
    seen: impl FnMut(u64, usize, f64),
) {
    carried_leapfrog_looked_at::<S, U, N, L>(
        sys,
        c,
        b,
        rate,
        steps,
        seen,
        u64::MAX,
        |_, _, _, _| u64::MAX,
    );
}

/// `carried_leapfrog`, handing `look(j, block, rate, h)` the block after step j =
/// `first_look` (if < `steps`) and then after each step j < `steps` the last look
/// returned, its closing kick `h` at `rate` still to come: a look that leaves the steps
/// carried, where ending them there and starting anew cost a pass without the
/// pipelining, a closing kick, and a load and store of the whole block, each time.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn carried_leapfrog_looked_at<
    S: SplitHamiltonian<N>,
    U: Update,
    const N: usize,
    const L: usize,
>(
    sys: &S,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
    steps: u64,
    mut seen: impl FnMut(u64, usize, f64),
    first_look: u64,
    mut look: impl FnMut(u64, &Block<N, L>, &[Lanes<L>; N], f64) -> u64,
) {
    let (h_kick, h_drift, h_last) = (c.kicks[0], c.drifts[0], c.kicks[1]);
    sys.kick_drift_rate::<U, L>(b, rate, None, h_kick, h_drift, None);
    let mut next_look = first_look;
    for j in 1..steps {
        if j == next_look {
            next_look = look(j, b, rate, h_last);
        }
        sys.kick_drift_rate_seen::<U, L>(b, rate, Some(h_last), h_kick, h_drift, None, |l, g| {
            seen(j - 1, l, g)
        });
    }
    apply_kick::<S, U, N, L>(b, rate, h_last);
}

/// `steps` steps of a splitting. A lone state (a block of one lane) is copied into a
/// local block for them, which the compiler keeps in registers: its steps form one
/// chain of dependent operations, and a store and reload of the state at every stage
/// would lengthen it. Wider blocks are vectorised loops over their lanes in place.
#[inline(always)]
pub fn splitting_steps<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
    steps: u64,
) {
    if L == 1 {
        let mut local: Block<N, 1> = Block {
            s: std::array::from_fn(|k| [b.s[k][0]]),
            comp: std::array::from_fn(|k| [b.comp[k][0]]),
            closest: [b.closest[0]],
        };
        let mut r: [Lanes<1>; N] = std::array::from_fn(|k| [rate[k][0]]);
        if c.is_leapfrog() {
            // One force evaluation a step (leapfrog): `splitting_step`'s one stage, with
            // its coefficients and shape checks out of the loop, where they lengthened the
            // chain from step to step (Kepler: 21.9 ns a step before, 19.2-19.7 after).
            let (h_kick, h_drift, h_last) = (c.kicks[0], c.drifts[0], c.kicks[1]);
            for _ in 0..steps {
                sys.kick_drift_rate::<U, 1>(
                    &mut local,
                    &mut r,
                    None,
                    h_kick,
                    h_drift,
                    Some(h_last),
                );
            }
        } else {
            for _ in 0..steps {
                splitting_step::<S, U, N, 1>(sys, c, &mut local, &mut r);
            }
        }
        for k in 0..N {
            (b.s[k][0], b.comp[k][0], rate[k][0]) = (local.s[k][0], local.comp[k][0], r[k][0]);
        }
        b.closest[0] = local.closest[0];
    } else if c.is_leapfrog() && steps > 0 {
        // Yoshida's three passes ran slower carried (plain 6.1-6.5 -> 7.9-11.8 ns).
        carried_leapfrog::<S, U, N, L>(sys, c, b, rate, steps, |_, _, _| {});
    } else {
        for _ in 0..steps {
            splitting_step::<S, U, N, L>(sys, c, b, rate);
        }
    }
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
