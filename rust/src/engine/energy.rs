//! The energy-jump check: a step that changes an orbit's energy by more than a quarter of
//! the energy budget of its better resolved end (Σ|terms of the energy| there, see
//! `SplitHamiltonian::energy_budget`) has passed an unresolved close approach to the
//! centre and produced nonsense, however regular the state looks. No resolved step of
//! any method comes near that: its energy error is a tiny fraction of the budget.
//!
//! Checked cheaply: the energies at the ends of each chunk of `CHECK_INTERVAL` steps
//! select the lanes to replay (at half the threshold, so that a chunk holding a jump
//! is replayed), and the replay judges each step alone, so where a stop falls never depends on
//! how the run was chunked.

use crate::lanes::{Block, Lanes};
use crate::systems::SplitHamiltonian;

/// A step that changes the energy by more than this fraction of its ends' budget stops.
const STEP_FRACTION: f64 = 0.25;
/// A chunk whose energy changed by this fraction of its ends' budget is replayed.
const CHUNK_FRACTION: f64 = 0.5 * STEP_FRACTION;

/// Each lane's energy and budget at one point of a run.
#[derive(Clone, Copy, Debug)]
pub struct EnergyWatch<const L: usize> {
    energy: Lanes<L>,
    budget: Lanes<L>,
}

impl<const L: usize> EnergyWatch<L> {
    pub fn new<S: SplitHamiltonian<N>, const N: usize>(sys: &S, b: &Block<N, L>) -> Self {
        if S::HAS_CENTRE {
            EnergyWatch {
                energy: sys.energy(&b.s),
                budget: sys.energy_budget(&b.s),
            }
        } else {
            EnergyWatch {
                energy: [0.0; L],
                budget: [f64::INFINITY; L],
            }
        }
    }

    /// Whether lane `l` may hold a jump between this point and `later`.
    pub fn suspect(&self, later: &Self, l: usize) -> bool {
        jumped(
            self.energy[l],
            later.energy[l],
            CHUNK_FRACTION * self.budget[l].min(later.budget[l]),
        )
    }
}

/// Whether the step from `start` to `end` (one lane) jumped.
pub fn step_jumped<S: SplitHamiltonian<N>, const N: usize>(
    sys: &S,
    start: &[f64; N],
    end: &[f64; N],
) -> bool {
    if !S::HAS_CENTRE {
        return false;
    }
    let (a, b) = (
        EnergyWatch::new(sys, &Block::<N, 1>::from_states(&[*start])),
        EnergyWatch::new(sys, &Block::<N, 1>::from_states(&[*end])),
    );
    jumped(
        a.energy[0],
        b.energy[0],
        STEP_FRACTION * a.budget[0].min(b.budget[0]),
    )
}

#[inline(always)]
fn jumped(e0: f64, e1: f64, allowed: f64) -> bool {
    (e1 - e0).abs() > allowed
}
