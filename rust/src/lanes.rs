//! Structure-of-arrays blocks: `L` independent states side by side, so that every
//! arithmetic statement of a sub-flow is a loop over lanes the compiler vectorises.
//! Lanes never interact, and each operation is a correctly rounded IEEE operation
//! (Rust never contracts `a * b + c` into an FMA), so a state's result does not depend on
//! the block width, its lane, or its neighbours: batch and solo agree bit for bit.

use crate::analytic::dd::two_sum;

/// One value per lane.
pub type Lanes<const L: usize> = [f64; L];

/// A block of `L` states of an `N`-slot internal state vector. On a cache line's
/// boundary, so that a vector of lanes never straddles two lines (each pass loads and
/// stores every slot of the block).
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
pub struct Block<const N: usize, const L: usize> {
    /// The state, slot-major: `s[slot][lane]`.
    pub s: [Lanes<L>; N],
    /// Compensation terms of compensated summation (zero under plain updates).
    pub comp: [Lanes<L>; N],
    /// The smallest value of the system's singularity measure (r² for Kepler) met by
    /// the force evaluations since the engine last looked; `f64::INFINITY` otherwise.
    pub closest: Lanes<L>,
}

impl<const N: usize, const L: usize> Block<N, L> {
    pub fn from_states(states: &[[f64; N]]) -> Self {
        debug_assert!(!states.is_empty() && states.len() <= L);
        let mut b = Block {
            s: [[0.0; L]; N],
            comp: [[0.0; L]; N],
            closest: [f64::INFINITY; L],
        };
        for lane in 0..L {
            // Padding lanes repeat the last real state, so they stay as regular as it is.
            let src = &states[lane.min(states.len() - 1)];
            for k in 0..N {
                b.s[k][lane] = src[k];
            }
        }
        b
    }

    #[inline(always)]
    pub fn lane(&self, lane: usize) -> [f64; N] {
        std::array::from_fn(|k| self.s[k][lane])
    }

    #[inline(always)]
    pub fn lane_comp(&self, lane: usize) -> [f64; N] {
        std::array::from_fn(|k| self.comp[k][lane])
    }

    pub fn set_lane(&mut self, lane: usize, state: &[f64; N], comp: &[f64; N]) {
        for k in 0..N {
            self.s[k][lane] = state[k];
            self.comp[k][lane] = comp[k];
        }
    }
}

/// A value on a cache line's boundary: the kick rates a block's passes read and write
/// with it, kept apart from the block.
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
pub struct CacheAligned<T>(pub T);

/// How a sub-flow adds an increment to a state variable.
pub trait Update: Copy + Send + Sync + 'static {
    /// Whether `add` carries a compensation term (four additions per update, not one).
    const COMPENSATED: bool;
    fn add(x: &mut f64, comp: &mut f64, inc: f64);
    /// `x += hi + lo`, an increment known beyond double precision (`|lo| <= ulp(hi)`).
    fn add_pair(x: &mut f64, comp: &mut f64, hi: f64, lo: f64);
}

/// `x += inc`: round-off accumulates linearly in the number of steps.
#[derive(Clone, Copy, Debug)]
pub struct Plain;

/// Kahan's compensated sum: the low-order bits lost in `x + inc` are carried in `comp`
/// and fed back into the next increment, so round-off random-walks (Brouwer's law).
#[derive(Clone, Copy, Debug)]
pub struct Compensated;

impl Update for Plain {
    const COMPENSATED: bool = false;
    #[inline(always)]
    fn add(x: &mut f64, _comp: &mut f64, inc: f64) {
        *x += inc;
    }

    /// Rounded once, as `x + (hi + lo)` nearly: when `x + hi` cancels (a drift to a
    /// pericentre) `lo` is then above the rounding of the result.
    #[inline(always)]
    fn add_pair(x: &mut f64, _comp: &mut f64, hi: f64, lo: f64) {
        *x = add_pair_rounded(*x, hi, lo);
    }
}

impl Update for Compensated {
    const COMPENSATED: bool = true;
    #[inline(always)]
    fn add(x: &mut f64, comp: &mut f64, inc: f64) {
        let y = inc + *comp;
        let t = *x + y;
        *comp = y - (t - *x);
        *x = t;
    }

    /// `x + comp` kept as an exact double-double sum (two-sums, no rounding of the
    /// increment into `comp` as in `add`): the increment's `lo` would otherwise be lost
    /// again in `hi + comp`.
    #[inline(always)]
    fn add_pair(x: &mut f64, comp: &mut f64, hi: f64, lo: f64) {
        let (t, e) = two_sum(*x, hi);
        let (t, e) = two_sum(t, e + (*comp + lo));
        *x = t;
        *comp = e;
    }
}

/// `x + (hi + lo)`, rounded once but for the rounding of the small `e + lo`.
#[inline(always)]
pub fn add_pair_rounded(x: f64, hi: f64, lo: f64) -> f64 {
    let (t, e) = two_sum(x, hi);
    t + (e + lo)
}

/// `block.s[slot] += h * rate` lane by lane, through the update policy.
#[inline(always)]
pub fn add_scaled<U: Update, const N: usize, const L: usize>(
    b: &mut Block<N, L>,
    slot: usize,
    h: f64,
    rate: &Lanes<L>,
) {
    let (s, c) = (&mut b.s[slot], &mut b.comp[slot]);
    for l in 0..L {
        U::add(&mut s[l], &mut c[l], h * rate[l]);
    }
}

/// The smaller of a running minimum `closest` (never NaN: it starts at infinity) and a new
/// value: `closest.min(value)` bit for bit, as one compare-and-select where `f64::min`'s
/// NaN handling costs two more vector instructions per use.
#[inline(always)]
pub fn closer(closest: f64, value: f64) -> f64 {
    if value < closest {
        value
    } else {
        closest
    }
}
