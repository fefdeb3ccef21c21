//! The classic systems of Lagrangian mechanics, each written as a Hamiltonian H = T + V split into two sub-flows
//! that are solved exactly: the *drift* (flow of T) and the *kick* (flow of V). A kick
//! changes only the slots in `KICKED`, at a rate that depends only on the other slots,
//! so its exact flow is `s += h * rate` and the rate can be cached between the kick at
//! the end of one stage and the kick at the start of the next.

pub mod kepler;
pub mod radial_kepler;
pub mod simple_pendulum;
pub mod spherical_pendulum;
pub mod two_body;

use crate::lanes::{add_scaled, Block, Lanes, Update};

pub use kepler::{Kepler, KeplerLogH, KeplerParams, KeplerRelativistic, KeplerWisdomHolman};
pub use radial_kepler::RadialKepler;
pub use simple_pendulum::SimplePendulum;
pub use spherical_pendulum::SphericalPendulum;
pub use two_body::TwoBody;

/// The one table of faults: each variant with its status name, in status-code order
/// (code 0 is "ok"; a fault's code is its place in the table, from 1). A new status is
/// a new line at the end, so the codes of saved runs keep their meaning.
macro_rules! fault_table {
    ($($(#[$doc:meta])* $variant:ident => $name:literal,)+) => {
        /// Why an orbit stopped before the requested number of steps.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[repr(u8)]
        pub enum Fault {
            $($(#[$doc])* $variant,)+
        }

        impl Fault {
            /// Every fault, in code order.
            pub const ALL: &'static [Fault] = &[$(Fault::$variant),+];
            /// Every status an orbit can have, by code: 0 is "ok", then each fault.
            pub const STATUS_NAMES: &'static [&'static str] = &["ok", $($name),+];
        }
    };
}

fault_table! {
    /// The separation reached the system's collision radius (or zero).
    Collision => "collision",
    /// A state variable became NaN or infinite (overflow).
    NonFinite => "non-finite",
    /// One step changed the energy by more than a quarter of the energy budget of its
    /// better resolved end (`SplitHamiltonian::energy_budget`): an unresolved passage
    /// near the centre, whose result is nonsense however regular it looks.
    EnergyJump => "energy-jump",
    /// A terminal event: the orbit stopped where it met it.
    Event => "event",
}

impl Fault {
    /// This fault's index in `STATUS_NAMES`.
    pub fn code(self) -> u8 {
        self as u8 + 1
    }

    pub fn name(self) -> &'static str {
        Self::STATUS_NAMES[usize::from(self.code())]
    }

    /// The fault of a status code; None for "ok" and for codes no fault has.
    pub fn from_code(code: u8) -> Option<Fault> {
        Self::ALL.get(usize::from(code).checked_sub(1)?).copied()
    }
}

/// A system in the form the engine integrates. `N` is the internal state size, which may
/// differ from the public one (a spherical pendulum integrates on its sphere in Cartesian
/// coordinates; per-orbit constants ride along as slots no sub-flow changes).
pub trait SplitHamiltonian<const N: usize>: Send + Sync + Clone + 'static {
    /// Size of the public state (`dim` in the Python API).
    const PUBLIC_DIM: usize;
    /// The slots a kick changes.
    const KICKED: &'static [usize];
    /// Whether the system has an angular momentum to monitor.
    const HAS_ANGULAR_MOMENTUM: bool;

    /// Internal state from a public one. The public state has been checked to be finite.
    fn from_public(&self, y: &[f64]) -> [f64; N];
    /// Public state from an internal one.
    fn to_public(&self, s: &[f64; N], y: &mut [f64]);

    /// Rate of the kick at the current coordinates, in the `KICKED` slots of `rate`.
    /// It may lower `b.closest` to record how near the state came to a singularity.
    fn kick_rate<const L: usize>(&self, b: &mut Block<N, L>, rate: &mut [Lanes<L>; N]);
    /// Exact flow of the kinetic part over a time `h` (any sign).
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<N, L>, h: f64);
    /// The full vector field ds/dt, for the non-symplectic baseline.
    fn derivative<const L: usize>(&self, s: &[Lanes<L>; N], ds: &mut [Lanes<L>; N]);

    /// kick(`h_kick`) at the cached `rate`, then drift(`h_drift`): the first stage of a
    /// step. A system may fuse the two into one pass over the lanes; the arithmetic of
    /// each lane must stay exactly that of the two sub-flows in turn.
    #[inline(always)]
    fn kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<N, L>,
        rate: &[Lanes<L>; N],
        h_kick: f64,
        h_drift: f64,
    ) {
        apply_kick::<Self, U, N, L>(b, rate, h_kick);
        self.drift::<U, L>(b, h_drift);
    }

    /// The kick rate at the current coordinates (into `rate`), kick(`h_kick`), then
    /// drift(`h_drift`) if given: every later stage of a step. Fusable as `kick_drift`.
    #[inline(always)]
    fn rate_kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<N, L>,
        rate: &mut [Lanes<L>; N],
        h_kick: f64,
        h_drift: Option<f64>,
    ) {
        self.kick_rate(b, rate);
        apply_kick::<Self, U, N, L>(b, rate, h_kick);
        if let Some(h) = h_drift {
            self.drift::<U, L>(b, h);
        }
    }

    /// kick(`h_first`) at the cached `rate` if given (the previous step's closing kick,
    /// carried into this pass), kick(`h_kick`) at it, drift(`h_drift`), the kick rate at
    /// the new coordinates (into `rate`), then kick(`h_last`) at it if given: one force
    /// evaluation of a step and the updates around it. Fusable as `kick_drift`.
    #[inline(always)]
    fn kick_drift_rate<U: Update, const L: usize>(
        &self,
        b: &mut Block<N, L>,
        rate: &mut [Lanes<L>; N],
        h_first: Option<f64>,
        h_kick: f64,
        h_drift: f64,
        h_last: Option<f64>,
    ) {
        if let Some(h) = h_first {
            apply_kick::<Self, U, N, L>(b, rate, h);
        }
        apply_kick::<Self, U, N, L>(b, rate, h_kick);
        self.drift::<U, L>(b, h_drift);
        self.kick_rate(b, rate);
        if let Some(h) = h_last {
            apply_kick::<Self, U, N, L>(b, rate, h);
        }
    }

    /// Whether `kick_drift_rate_seen` hands over the radial motion r·v of `[x, y, z, vx,
    /// vy, vz]` (slots 0–5) inside its pass; where false it never calls `seen`.
    const SEES_RADIAL_MOTION: bool = false;

    /// `kick_drift_rate`, handing `seen(lane, r·v)` each lane's radial motion at the end
    /// of a step while the pass has that state in registers: after the carried kick
    /// `h_first` (the previous step's end) when given, else after the closing kick
    /// `h_last` when given. It lets an event watch read no array again; the value is
    /// `EventFunction::RadialMotion`'s, bit for bit. Only called where
    /// `SEES_RADIAL_MOTION` is true.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn kick_drift_rate_seen<U: Update, const L: usize>(
        &self,
        b: &mut Block<N, L>,
        rate: &mut [Lanes<L>; N],
        h_first: Option<f64>,
        h_kick: f64,
        h_drift: f64,
        h_last: Option<f64>,
        _seen: impl FnMut(usize, f64),
    ) {
        self.kick_drift_rate::<U, L>(b, rate, h_first, h_kick, h_drift, h_last);
    }

    /// Per lane, a lower bound on the time between two successive zeros of the radial
    /// motion r·v of slots 0–5 (two apsides) on the orbit through its state: half the
    /// period of a bound Kepler orbit, infinite for an unbound one (a single pericentre);
    /// zero where the system knows none. An event watch can then look at r·v less often
    /// than every step.
    fn apsis_spacing<const L: usize>(&self, _s: &[Lanes<L>; N]) -> Lanes<L> {
        [0.0; L]
    }

    /// The time along the exact flow from one lane's state to the next zero of r·v of
    /// slots 0–5 (`forward`), or back to the last one, and the time between two: where
    /// an event watch expects an apsis, so that it keeps the state just before it. NaN
    /// where the system knows none.
    fn apsis_times(&self, _s: &[f64; N], _forward: bool) -> (f64, f64) {
        (f64::NAN, f64::NAN)
    }

    /// Whether `force_gradient` is implemented, so that the force-gradient methods apply.
    const FORCE_GRADIENT: bool = false;

    /// Whether the compensated kernel runs faster on 512-bit vectors than on 256-bit ones
    /// where the CPU has both (see `engine::simd`): true where its additions, four per
    /// update, are what fills the vector units.
    const WIDE_COMPENSATED: bool = false;

    /// Whether the kernels run faster on 512-bit vectors in both updates, plain too.
    const WIDE: bool = false;

    /// G = ∇|F|² in the `KICKED` slots, at the current coordinates, where `rate` holds
    /// the force F there (the unit-mass form of −∇{V,{T,V}}, as {V,{T,V}} = −|∇V|²
    /// for T = ½|p|²). Only called when
    /// `FORCE_GRADIENT` is true; the default fills NaN, so a misuse shows as a
    /// non-finite orbit, never as quietly wrong numbers.
    #[inline(always)]
    fn force_gradient<const L: usize>(
        &self,
        _b: &Block<N, L>,
        _rate: &[Lanes<L>; N],
        grad: &mut [Lanes<L>; N],
    ) {
        for &k in Self::KICKED {
            grad[k] = [f64::NAN; L];
        }
    }

    /// The kick rate at the current coordinates (into `rate`), the force-gradient kick
    /// s += `h_kick` F + `h_grad` G, then drift(`h_drift`) if given. Fusable as `kick_drift`.
    #[inline(always)]
    fn rate_gradient_kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<N, L>,
        rate: &mut [Lanes<L>; N],
        h_kick: f64,
        h_grad: f64,
        h_drift: Option<f64>,
    ) {
        self.kick_rate(b, rate);
        let mut grad = [[0.0; L]; N];
        self.force_gradient(b, rate, &mut grad);
        for &k in Self::KICKED {
            let (s, c) = (&mut b.s[k], &mut b.comp[k]);
            for l in 0..L {
                U::add(
                    &mut s[l],
                    &mut c[l],
                    h_kick * rate[k][l] + h_grad * grad[k][l],
                );
            }
        }
        if let Some(h) = h_drift {
            self.drift::<U, L>(b, h);
        }
    }

    /// The conserved energy, per lane.
    fn energy<const L: usize>(&self, s: &[Lanes<L>; N]) -> Lanes<L>;

    /// The energy budget of each lane's state, Σ|terms of the energy| (|T| + |V| for
    /// Kepler): a step whose energy changes by more than a quarter of the budget at both
    /// its ends stops as `Fault::EnergyJump` (see `engine::energy`). Only a singular centre lets a step do that at any
    /// step size (with bounded forces a step changes the energy by what the method
    /// makes of that step), so only systems with a centre have a budget.
    fn energy_budget<const L: usize>(&self, _s: &[Lanes<L>; N]) -> Lanes<L> {
        [f64::INFINITY; L]
    }

    /// Whether the system has a singular centre an orbit can fall into (where
    /// `energy_budget` is finite).
    const HAS_CENTRE: bool = false;
    /// The conserved angular momentum vector (zero where the system has none; a
    /// conserved scalar component sits in z).
    fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; N]) -> [Lanes<L>; 3];

    /// Why this (finite) state cannot be integrated further, if it cannot; `closest` is
    /// the smallest singularity measure the kicks met since the last check.
    fn fault(&self, s: &[f64; N], closest: f64) -> Option<Fault>;

    /// Whether one step from `start` to `end` (both finite) passed through the system's
    /// singular point without any force evaluation seeing it: a fixed step carries an
    /// exactly radial plunge straight through r = 0.
    fn passed_through_singularity(&self, _start: &[f64; N], _end: &[f64; N]) -> bool {
        false
    }

    /// Whether an orbit in this state can pass through the singular point between
    /// force evaluations (then the engine checks its every step); a radial orbit can.
    fn on_collision_course(&self, _s: &[f64; N]) -> bool {
        false
    }
}

/// The fault of a state at squared distance `r2` from its system's singular point, with
/// `closest` the smallest the kicks met since the last check: a collision within
/// `radius` first (at r = 0 the force is 0/0 and the state turns NaN too), else any
/// non-finite value.
pub fn separation_fault<const N: usize>(
    s: &[f64; N],
    r2: f64,
    closest: f64,
    radius: f64,
) -> Option<Fault> {
    let rc2 = radius * radius;
    if r2 <= rc2 || closest <= rc2 {
        Some(Fault::Collision)
    } else if non_finite(s) {
        Some(Fault::NonFinite)
    } else {
        None
    }
}

/// The exact kick: `s += h * rate` in the `KICKED` slots.
#[inline(always)]
pub fn apply_kick<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    b: &mut Block<N, L>,
    rate: &[Lanes<L>; N],
    h: f64,
) {
    for &k in S::KICKED {
        add_scaled::<U, N, L>(b, k, h, &rate[k]);
    }
}

#[cfg(test)]
mod tests {
    use super::Fault;

    #[test]
    fn codes_names_and_the_table_agree() {
        assert_eq!(Fault::STATUS_NAMES[0], "ok");
        assert_eq!(Fault::STATUS_NAMES.len(), Fault::ALL.len() + 1);
        for &f in Fault::ALL {
            assert_eq!(Fault::from_code(f.code()), Some(f));
            assert_eq!(Fault::STATUS_NAMES[usize::from(f.code())], f.name());
        }
        assert_eq!(Fault::from_code(0), None);
        assert_eq!(Fault::from_code(Fault::ALL.len() as u8 + 1), None);
    }
}

/// A state is non-finite when any slot is NaN or infinite.
#[inline]
pub fn non_finite<const N: usize>(s: &[f64; N]) -> bool {
    s.iter().any(|v| !v.is_finite())
}
