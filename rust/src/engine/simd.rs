//! Run-time choice of the widest vector instructions the CPU has. The kernel is one
//! generic function compiled three times; every lane operation is a correctly rounded
//! IEEE operation, so all three give the same bits.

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

pub fn level() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static LEVEL: OnceLock<Level> = OnceLock::new();
        *LEVEL.get_or_init(|| {
            let forced = std::env::var("KEPLERFAST_SIMD").unwrap_or_default();
            let detected = if is_x86_feature_detected!("avx512f") {
                Level::Avx512
            } else if is_x86_feature_detected!("avx2") {
                Level::Avx2
            } else {
                Level::Baseline
            };
            match forced.as_str() {
                "baseline" => Level::Baseline,
                "avx2" if detected != Level::Baseline => Level::Avx2,
                _ => detected,
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    Level::Baseline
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
        match level() {
            // SAFETY: the CPU was checked for the instructions each variant enables.
            Level::Avx512 => unsafe {
                return avx512::<S, U, N, L>(
                    sys, stepper, bs, before, steps, save_every, target, plan,
                );
            },
            Level::Avx2 => unsafe {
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
