//! Run-time choice of the vector instructions a kernel runs with. The kernel is one
//! generic function compiled three times; every lane operation is a correctly rounded
//! IEEE operation, so all three give the same bits, and the choice is one of speed only.
//!
//! On a CPU with AVX-512 the 256-bit kernel is the faster one for most systems and
//! updates: a plain Kepler step is bound by the latency of its square root and division,
//! which the twice as many independent 256-bit chains of a block hide better. Measured on
//! a Sapphire Rapids-class core (CPU time per orbit-step, 256 vs 512 bits): plain Kepler
//! leapfrog 1.64 vs 1.78 ns and yoshida4 4.50 vs 4.83 ns. A system whose compensated
//! kernel fills the wider units (Kepler's) says so with
//! `SplitHamiltonian::WIDE_COMPENSATED`, one whose kernels fill them in both updates with
//! `SplitHamiltonian::WIDE` (the simple pendulum, whose lane sine is a long stream of
//! independent multiplications and additions: yoshida4 8.6 vs 11.1 ns plain). `KEPLERFAST_SIMD=avx512` runs every
//! kernel at 512 bits (how the tests compare the levels), `avx2` and `baseline` cap the
//! level.

use super::events::EventPlan;
use super::kernel::{advance_block, BlockState, SaveTarget, Stepper};
use crate::lanes::Update;
use crate::systems::SplitHamiltonian;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Baseline,
    Avx2,
    Avx512,
}

/// The widest level this CPU has, as capped by `KEPLERFAST_SIMD`.
pub fn level() -> Level {
    choice().0
}

/// The level, and whether `KEPLERFAST_SIMD=avx512` asks for 512-bit kernels everywhere.
fn choice() -> (Level, bool) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static CHOICE: OnceLock<(Level, bool)> = OnceLock::new();
        *CHOICE.get_or_init(|| {
            let forced = std::env::var("KEPLERFAST_SIMD").unwrap_or_default();
            let detected = if is_x86_feature_detected!("avx512f") {
                Level::Avx512
            } else if is_x86_feature_detected!("avx2") {
                Level::Avx2
            } else {
                Level::Baseline
            };
            let level = match forced.as_str() {
                "baseline" => Level::Baseline,
                "avx2" if detected != Level::Baseline => Level::Avx2,
                _ => detected,
            };
            (level, forced == "avx512")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    (Level::Baseline, false)
}

#[allow(clippy::too_many_arguments)]
pub fn advance<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    bs: &mut BlockState<N, L>,
    before: u64,
    steps: u64,
    save_every: u64,
    target: SaveTarget<'_>,
    plan: &EventPlan,
) {
    #[cfg(target_arch = "x86_64")]
    if L > 1 {
        let (level, wide_everywhere) = choice();
        let wide = wide_everywhere || S::WIDE || (U::COMPENSATED && S::WIDE_COMPENSATED);
        match level {
            // SAFETY: the CPU was checked for the instructions each variant enables.
            Level::Avx512 if wide => unsafe {
                return avx512::<S, U, N, L>(
                    sys, stepper, bs, before, steps, save_every, target, plan,
                );
            },
            Level::Avx512 | Level::Avx2 => unsafe {
                return avx2::<S, U, N, L>(
                    sys, stepper, bs, before, steps, save_every, target, plan,
                );
            },
            Level::Baseline => {}
        }
    }
    advance_block::<S, U, N, L>(sys, stepper, bs, before, steps, save_every, target, plan)
}

#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2")]
unsafe fn avx2<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    bs: &mut BlockState<N, L>,
    before: u64,
    steps: u64,
    save_every: u64,
    target: SaveTarget<'_>,
    plan: &EventPlan,
) {
    advance_block::<S, U, N, L>(sys, stepper, bs, before, steps, save_every, target, plan)
}

#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f")]
unsafe fn avx512<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    bs: &mut BlockState<N, L>,
    before: u64,
    steps: u64,
    save_every: u64,
    target: SaveTarget<'_>,
    plan: &EventPlan,
) {
    advance_block::<S, U, N, L>(sys, stepper, bs, before, steps, save_every, target, plan)
}
