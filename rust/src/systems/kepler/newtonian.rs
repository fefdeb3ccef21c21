//! The Kepler problem of the relative coordinate, H = ½|v|² − GM/|r| per unit reduced
//! mass. Drift: r += h v. Kick: v += h a(r), with a = −GM r/|r|³.

use super::{cross, lane_r2, lane_v2, on_radial_orbit, plunged_through_centre, vec3, Kepler};
use crate::lanes::{closer, Block, Lanes, Update};
use crate::systems::{Fault, SplitHamiltonian};

impl SplitHamiltonian<6> for Kepler {
    const PUBLIC_DIM: usize = 6;
    const KICKED: &'static [usize] = &[3, 4, 5];
    const HAS_ANGULAR_MOMENTUM: bool = true;

    fn from_public(&self, y: &[f64]) -> [f64; 6] {
        std::array::from_fn(|k| y[k])
    }

    fn to_public(&self, s: &[f64; 6], y: &mut [f64]) {
        y[..6].copy_from_slice(s);
    }

    #[inline(always)]
    fn kick_rate<const L: usize>(&self, b: &mut Block<6, L>, rate: &mut [Lanes<L>; 6]) {
        let s = &b.s;
        for l in 0..L {
            let r2 = lane_r2(s, l);
            b.closest[l] = closer(b.closest[l], r2);
            let k = -self.gm / (r2 * r2.sqrt());
            rate[3][l] = k * s[0][l];
            rate[4][l] = k * s[1][l];
            rate[5][l] = k * s[2][l];
        }
    }

    #[inline(always)]
    fn drift<U: Update, const L: usize>(&self, b: &mut Block<6, L>, h: f64) {
        // Velocities and positions as disjoint borrows: no copy of the velocity lanes.
        let (r, v) = b.s.split_at_mut(3);
        for i in 0..3 {
            for l in 0..L {
                U::add(&mut r[i][l], &mut b.comp[i][l], h * v[i][l]);
            }
        }
    }

    // The two fused stages of every splitting step: the same per-lane arithmetic as
    // kick, drift and kick_rate in turn, in one pass over the lanes.
    #[inline(always)]
    fn kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<6, L>,
        rate: &[Lanes<L>; 6],
        h_kick: f64,
        h_drift: f64,
    ) {
        let (r, v) = b.s.split_at_mut(3);
        let (cr, cv) = b.comp.split_at_mut(3);
        for l in 0..L {
            for i in 0..3 {
                U::add(&mut v[i][l], &mut cv[i][l], h_kick * rate[3 + i][l]);
                U::add(&mut r[i][l], &mut cr[i][l], h_drift * v[i][l]);
            }
        }
    }

    #[inline(always)]
    fn kick_drift_rate<U: Update, const L: usize>(
        &self,
        b: &mut Block<6, L>,
        rate: &mut [Lanes<L>; 6],
        h_first: Option<f64>,
        h_kick: f64,
        h_drift: f64,
        h_last: Option<f64>,
    ) {
        self.kick_drift_rate_seen::<U, L>(b, rate, h_first, h_kick, h_drift, h_last, |_, _| {});
    }

    const SEES_RADIAL_MOTION: bool = true;

    #[inline(always)]
    fn kick_drift_rate_seen<U: Update, const L: usize>(
        &self,
        b: &mut Block<6, L>,
        rate: &mut [Lanes<L>; 6],
        h_first: Option<f64>,
        h_kick: f64,
        h_drift: f64,
        h_last: Option<f64>,
        mut seen: impl FnMut(usize, f64),
    ) {
        if let Some(h_first) = h_first {
            debug_assert!(
                h_last.is_none(),
                "a carried kick and a closing one in one pass"
            );
            return kick_kick_drift_rate_pipelined::<U, L>(
                self.gm, b, rate, h_first, h_kick, h_drift, seen,
            );
        }
        let (r, v) = b.s.split_at_mut(3);
        let (cr, cv) = b.comp.split_at_mut(3);
        let (last, h) = (h_last.is_some(), h_last.unwrap_or(0.0));
        for l in 0..L {
            for i in 0..3 {
                U::add(&mut v[i][l], &mut cv[i][l], h_kick * rate[3 + i][l]);
                U::add(&mut r[i][l], &mut cr[i][l], h_drift * v[i][l]);
            }
            let r2 = r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l];
            b.closest[l] = closer(b.closest[l], r2);
            let k = -self.gm / (r2 * r2.sqrt());
            for i in 0..3 {
                rate[3 + i][l] = k * r[i][l];
            }
            if last {
                for i in 0..3 {
                    U::add(&mut v[i][l], &mut cv[i][l], h * rate[3 + i][l]);
                }
                seen(l, radial_motion(r, v, l));
            }
        }
    }

    #[inline(always)]
    fn rate_kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<6, L>,
        rate: &mut [Lanes<L>; 6],
        h_kick: f64,
        h_drift: Option<f64>,
    ) {
        let (r, v) = b.s.split_at_mut(3);
        let (cr, cv) = b.comp.split_at_mut(3);
        // A loop-invariant branch: the compiler writes the loop once for each case.
        let (drifting, h) = (h_drift.is_some(), h_drift.unwrap_or(0.0));
        for l in 0..L {
            let r2 = lane_r2(r, l);
            b.closest[l] = closer(b.closest[l], r2);
            let k = -self.gm / (r2 * r2.sqrt());
            for i in 0..3 {
                rate[3 + i][l] = k * r[i][l];
                U::add(&mut v[i][l], &mut cv[i][l], h_kick * rate[3 + i][l]);
            }
            if drifting {
                for i in 0..3 {
                    U::add(&mut r[i][l], &mut cr[i][l], h * v[i][l]);
                }
            }
        }
    }

    const FORCE_GRADIENT: bool = true;
    const WIDE_COMPENSATED: bool = true;

    /// |F|² = GM²/r⁴, so G = ∇|F|² = −4 GM² r/r⁶ = −4k F with k = −GM/r³.
    #[inline(always)]
    fn force_gradient<const L: usize>(
        &self,
        b: &Block<6, L>,
        rate: &[Lanes<L>; 6],
        grad: &mut [Lanes<L>; 6],
    ) {
        let s = &b.s;
        for l in 0..L {
            let r2 = s[0][l] * s[0][l] + s[1][l] * s[1][l] + s[2][l] * s[2][l];
            let k4 = -4.0 * (-self.gm / (r2 * r2.sqrt()));
            for i in 3..6 {
                grad[i][l] = k4 * rate[i][l];
            }
        }
    }

    #[inline(always)]
    fn rate_gradient_kick_drift<U: Update, const L: usize>(
        &self,
        b: &mut Block<6, L>,
        rate: &mut [Lanes<L>; 6],
        h_kick: f64,
        h_grad: f64,
        h_drift: Option<f64>,
    ) {
        let (r, v) = b.s.split_at_mut(3);
        let (cr, cv) = b.comp.split_at_mut(3);
        let (drifting, h) = (h_drift.is_some(), h_drift.unwrap_or(0.0));
        for l in 0..L {
            let r2 = r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l];
            b.closest[l] = closer(b.closest[l], r2);
            let k = -self.gm / (r2 * r2.sqrt());
            let k4 = -4.0 * k;
            for i in 0..3 {
                let f = k * r[i][l];
                rate[3 + i][l] = f;
                U::add(&mut v[i][l], &mut cv[i][l], h_kick * f + h_grad * (k4 * f));
            }
            if drifting {
                for i in 0..3 {
                    U::add(&mut r[i][l], &mut cr[i][l], h * v[i][l]);
                }
            }
        }
    }

    #[inline(always)]
    fn derivative<const L: usize>(&self, s: &[Lanes<L>; 6], ds: &mut [Lanes<L>; 6]) {
        for l in 0..L {
            let r2 = lane_r2(s, l);
            let k = -self.gm / (r2 * r2.sqrt());
            for i in 0..3 {
                ds[i][l] = s[3 + i][l];
                ds[3 + i][l] = k * s[i][l];
            }
        }
    }

    #[inline(always)]
    fn energy<const L: usize>(&self, s: &[Lanes<L>; 6]) -> Lanes<L> {
        std::array::from_fn(|l| 0.5 * lane_v2(s, l) - self.gm / lane_r2(s, l).sqrt())
    }

    #[inline(always)]
    fn energy_budget<const L: usize>(&self, s: &[Lanes<L>; 6]) -> Lanes<L> {
        std::array::from_fn(|l| 0.5 * lane_v2(s, l) + self.gm / lane_r2(s, l).sqrt())
    }

    const HAS_CENTRE: bool = true;

    #[inline(always)]
    fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; 6]) -> [Lanes<L>; 3] {
        cross(s, 0, 3)
    }

    fn passed_through_singularity(&self, start: &[f64; 6], end: &[f64; 6]) -> bool {
        plunged_through_centre(start, end)
    }

    fn on_collision_course(&self, s: &[f64; 6]) -> bool {
        on_radial_orbit(s)
    }

    fn fault(&self, s: &[f64; 6], closest: f64) -> Option<Fault> {
        self.0.fault(s, closest)
    }

    /// Pericentre to apocentre is half a period, P/2 = π √(a³/GM) with a = −GM/(2E);
    /// but no more than `PERICENTRE_TIMES` the pericentre's dynamical time √(r_p³/GM),
    /// r_p = a(1 − e): a method's orbit that does not resolve its pericentre passage is
    /// no ellipse, and its r·v may change sign sooner.
    #[inline(always)]
    fn apsis_spacing<const L: usize>(&self, s: &[Lanes<L>; 6]) -> Lanes<L> {
        let e = self.energy(s);
        let h = cross(s, 0, 3);
        let mut spacing = [0.0; L];
        for l in 0..L {
            let a = -self.gm / (2.0 * e[l]);
            let h2 = h[0][l] * h[0][l] + h[1][l] * h[1][l] + h[2][l] * h[2][l];
            let ecc = (1.0 + 2.0 * e[l] * h2 / (self.gm * self.gm))
                .max(0.0)
                .sqrt();
            let rp = h2 / (self.gm * (1.0 + ecc));
            let passage = PERICENTRE_TIMES * (rp * rp * rp / self.gm).sqrt();
            spacing[l] = if !e[l].is_finite() {
                0.0
            } else if e[l] >= 0.0 {
                passage
            } else {
                (std::f64::consts::PI * (a * a * a / self.gm).sqrt()).min(passage)
            };
        }
        spacing
    }

    /// On a bound orbit, from the mean anomaly M = E − e sin E, its eccentric anomaly E
    /// read off e cos E = 1 − r/a and e sin E = r·v/√(GM a): the apsides are at M = 0
    /// and π, a mean motion √(GM/a³) apart from it. NaN on an unbound orbit.
    fn apsis_times(&self, s: &[f64; 6], forward: bool) -> (f64, f64) {
        let (r, v) = (vec3(&s[..3]), vec3(&s[3..]));
        let energy = 0.5 * v.norm_squared() - self.gm / r.norm();
        if !(energy < 0.0) {
            return (f64::NAN, f64::NAN);
        }
        let a = -self.gm / (2.0 * energy);
        let e_sin = r.dot(&v) / (self.gm * a).sqrt();
        let e_cos = 1.0 - r.norm() / a;
        let mean = (e_sin.atan2(e_cos) - e_sin).rem_euclid(std::f64::consts::TAU);
        let since_last = mean % std::f64::consts::PI;
        let to_go = if forward {
            std::f64::consts::PI - since_last
        } else {
            since_last
        };
        let time = (a * a * a / self.gm).sqrt();
        (to_go * time, std::f64::consts::PI * time)
    }
}

/// Pericentre dynamical times that bound `apsis_spacing`: the sparse looks then need
/// dt ≤ √(r_p³/GM)/2 (at e = 0.9, dt ≤ P/400).
const PERICENTRE_TIMES: f64 = 8.0;

/// Lanes the force evaluation of `kick_kick_drift_rate_pipelined` trails its updates by.
const FORCE_LAG: usize = 16;

/// `kick_drift_rate` with a carried kick and no closing one (a leapfrog step's pass
/// between two others), software-pipelined over the lanes: the loop that updates lane `l`
/// evaluates the force of lane `l - lag`, whose r² is known by then, so the square root
/// and the division of one lane overlap the additions of the next instead of holding the
/// out-of-order window. Each lane's operations are those of the sub-flows in turn, in the
/// same order, so the bits are those of the plain loop.
#[inline(always)]
fn kick_kick_drift_rate_pipelined<U: Update, const L: usize>(
    gm: f64,
    b: &mut Block<6, L>,
    rate: &mut [Lanes<L>; 6],
    h_first: f64,
    h_kick: f64,
    h_drift: f64,
    mut seen: impl FnMut(usize, f64),
) {
    let lag = if L >= 2 * FORCE_LAG { FORCE_LAG } else { L };
    let Block { s, comp, closest } = b;
    let (r, v) = s.split_at_mut(3);
    let (cr, cv) = comp.split_at_mut(3);
    let mut r2 = [0.0; L];
    let h = (h_first, h_kick, h_drift);
    for l in 0..lag {
        lane_kicks_drift::<U, L>(r, v, cr, cv, rate, &mut r2, l, h, &mut seen);
    }
    for l in lag..L {
        lane_kicks_drift::<U, L>(r, v, cr, cv, rate, &mut r2, l, h, &mut seen);
        lane_force(gm, r, closest, rate, r2[l - lag], l - lag);
    }
    for l in L - lag..L {
        lane_force(gm, r, closest, rate, r2[l], l);
    }
}

/// Lane `l`'s kicks `h.0` and `h.1` at the cached rate, its drift `h.2`, and its new r²;
/// its radial motion between the two kicks (the previous step's end) to `seen`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn lane_kicks_drift<U: Update, const L: usize>(
    r: &mut [Lanes<L>],
    v: &mut [Lanes<L>],
    cr: &mut [Lanes<L>],
    cv: &mut [Lanes<L>],
    rate: &[Lanes<L>; 6],
    r2: &mut [f64; L],
    l: usize,
    (h_first, h_kick, h_drift): (f64, f64, f64),
    seen: &mut impl FnMut(usize, f64),
) {
    // Each component's operations in the order of the sub-flows; the components do not
    // depend on one another, so all three first kicks can come before the watch.
    for i in 0..3 {
        U::add(&mut v[i][l], &mut cv[i][l], h_first * rate[3 + i][l]);
    }
    seen(l, radial_motion(r, v, l));
    for i in 0..3 {
        U::add(&mut v[i][l], &mut cv[i][l], h_kick * rate[3 + i][l]);
        U::add(&mut r[i][l], &mut cr[i][l], h_drift * v[i][l]);
    }
    r2[l] = lane_r2(r, l);
}

/// r·v of lane `l`, in `EventFunction::RadialMotion`'s order of operations.
#[inline(always)]
fn radial_motion<const L: usize>(r: &[Lanes<L>], v: &[Lanes<L>], l: usize) -> f64 {
    r[0][l] * v[0][l] + r[1][l] * v[1][l] + r[2][l] * v[2][l]
}

/// Lane `l`'s kick rate from its r², into `rate`.
#[inline(always)]
fn lane_force<const L: usize>(
    gm: f64,
    r: &[Lanes<L>],
    closest: &mut Lanes<L>,
    rate: &mut [Lanes<L>; 6],
    r2: f64,
    l: usize,
) {
    closest[l] = closer(closest[l], r2);
    let k = -gm / (r2 * r2.sqrt());
    for i in 0..3 {
        rate[3 + i][l] = k * r[i][l];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::compositions::splittings;
    use crate::integrators::stepper::{splitting_step, splitting_steps, ScaledSplitting};
    use crate::lanes::{Compensated, Plain};
    use crate::systems::kepler::KeplerParams;

    /// Kepler without its fused stages: the trait's sub-flows one after another.
    #[derive(Clone)]
    struct Unfused(Kepler);

    impl SplitHamiltonian<6> for Unfused {
        const PUBLIC_DIM: usize = 6;
        const KICKED: &'static [usize] = <Kepler as SplitHamiltonian<6>>::KICKED;
        const HAS_ANGULAR_MOMENTUM: bool = true;
        fn from_public(&self, y: &[f64]) -> [f64; 6] {
            self.0.from_public(y)
        }
        fn to_public(&self, s: &[f64; 6], y: &mut [f64]) {
            self.0.to_public(s, y)
        }
        fn kick_rate<const L: usize>(&self, b: &mut Block<6, L>, rate: &mut [Lanes<L>; 6]) {
            self.0.kick_rate(b, rate)
        }
        fn drift<U: Update, const L: usize>(&self, b: &mut Block<6, L>, h: f64) {
            self.0.drift::<U, L>(b, h)
        }
        fn derivative<const L: usize>(&self, s: &[Lanes<L>; 6], ds: &mut [Lanes<L>; 6]) {
            self.0.derivative(s, ds)
        }
        fn energy<const L: usize>(&self, s: &[Lanes<L>; 6]) -> Lanes<L> {
            self.0.energy(s)
        }
        fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; 6]) -> [Lanes<L>; 3] {
            self.0.angular_momentum(s)
        }
        fn fault(&self, s: &[f64; 6], closest: f64) -> Option<Fault> {
            self.0.fault(s, closest)
        }
        const FORCE_GRADIENT: bool = true;
        fn force_gradient<const L: usize>(
            &self,
            b: &Block<6, L>,
            rate: &[Lanes<L>; 6],
            grad: &mut [Lanes<L>; 6],
        ) {
            self.0.force_gradient(b, rate, grad)
        }
    }

    fn run<S: SplitHamiltonian<6>, U: Update>(sys: &S, method: &str, steps: usize) -> Block<6, 4> {
        let states: Vec<[f64; 6]> = (0..4)
            .map(|i| {
                [
                    1.0 - 0.2 * i as f64,
                    0.1,
                    0.0,
                    0.05,
                    1.1 + 0.1 * i as f64,
                    0.2,
                ]
            })
            .collect();
        let mut b = Block::<6, 4>::from_states(&states);
        let splitting = splittings().into_iter().find(|s| s.name == method).unwrap();
        let c = ScaledSplitting::new(&splitting, 0.003);
        let mut rate = [[0.0; 4]; 6];
        sys.kick_rate(&mut b, &mut rate);
        for _ in 0..steps {
            splitting_step::<S, U, 6, 4>(sys, &c, &mut b, &mut rate);
        }
        b
    }

    #[test]
    fn fused_stages_give_the_bits_of_the_sub_flows_in_turn() {
        let k = Kepler(KeplerParams::new(1.3, None, 0.0));
        for method in [
            "leapfrog",
            "yoshida4",
            "blanesmoan6",
            "kahanli8",
            "blanesmoan6a",
            "chin4",
            "omelyan6",
            "omelyan8",
        ] {
            let (fused, plain) = (
                run::<_, Compensated>(&k, method, 500),
                run::<_, Compensated>(&Unfused(k), method, 500),
            );
            assert_eq!(
                (fused.s, fused.comp, fused.closest),
                (plain.s, plain.comp, plain.closest),
                "{method}"
            );
            let (fused, plain) = (
                run::<_, Plain>(&k, method, 500),
                run::<_, Plain>(&Unfused(k), method, 500),
            );
            assert_eq!(fused.s, plain.s, "{method}");
        }
    }

    /// A block wide enough for the pipelined passes (the force trailing the updates by
    /// `FORCE_LAG` lanes), advanced by `splitting_steps` (closing kicks carried into the
    /// next pass) on `sys`, and by `splitting_step` one step at a time on the sub-flows.
    fn carried_and_single<U: Update>(k: &Kepler, method: &str, steps: u64) -> [Block<6, 32>; 2] {
        let states: Vec<[f64; 6]> = (0..32)
            .map(|i| {
                let t = 0.2 * i as f64;
                [
                    1.2 * t.cos(),
                    0.9 * t.sin(),
                    0.05 * t,
                    -0.6 * t.sin(),
                    0.8 * t.cos(),
                    0.02,
                ]
            })
            .collect();
        let splitting = splittings().into_iter().find(|s| s.name == method).unwrap();
        let c = ScaledSplitting::new(&splitting, 0.003);
        let mut carried = Block::<6, 32>::from_states(&states);
        let mut rate = [[0.0; 32]; 6];
        k.kick_rate(&mut carried, &mut rate);
        // In two calls, as the engine's chunks make them.
        splitting_steps::<_, U, 6, 32>(k, &c, &mut carried, &mut rate, steps / 3);
        splitting_steps::<_, U, 6, 32>(k, &c, &mut carried, &mut rate, steps - steps / 3);
        let unfused = Unfused(*k);
        let mut single = Block::<6, 32>::from_states(&states);
        let mut rate = [[0.0; 32]; 6];
        unfused.kick_rate(&mut single, &mut rate);
        for _ in 0..steps {
            splitting_step::<_, U, 6, 32>(&unfused, &c, &mut single, &mut rate);
        }
        [carried, single]
    }

    #[test]
    fn carried_pipelined_passes_give_the_bits_of_single_steps() {
        let k = Kepler(KeplerParams::new(1.3, None, 0.0));
        for method in ["leapfrog", "yoshida4", "blanesmoan6", "kahanli8"] {
            let [carried, single] = carried_and_single::<Compensated>(&k, method, 500);
            assert_eq!(
                (carried.s, carried.comp, carried.closest),
                (single.s, single.comp, single.closest),
                "{method}"
            );
            let [carried, single] = carried_and_single::<Plain>(&k, method, 500);
            assert_eq!(
                (carried.s, carried.closest),
                (single.s, single.closest),
                "{method}"
            );
        }
    }

    /// On an ellipse of a = 2, e = 0.6 about GM = 3, at eccentric anomalies around it:
    /// the time to the next apsis, back to the last, and between two, from Kepler's
    /// equation.
    #[test]
    fn the_time_to_an_apsis_is_the_mean_anomaly_still_to_go() {
        let (gm, a, e) = (3.0, 2.0, 0.6);
        let k = Kepler(KeplerParams::new(gm, None, 0.0));
        let n = (gm / (a * a * a)).sqrt();
        let pi = std::f64::consts::PI;
        for big_e in [0.1, 1.0, 3.0, 3.3, 4.5, 6.2] {
            let (s, c) = f64::sin_cos(big_e);
            let speed = (gm / a).sqrt() / (1.0 - e * c);
            let b = (1.0 - e * e).sqrt();
            let state = [a * (c - e), a * b * s, 0.0, -speed * s, speed * b * c, 0.0];
            let since = (big_e - e * s) % pi / n;
            let to_go = pi / n - since;
            assert!(
                (k.apsis_times(&state, true).0 - to_go).abs() < 1e-12,
                "E = {big_e}"
            );
            assert!(
                (k.apsis_times(&state, false).0 - since).abs() < 1e-12,
                "E = {big_e}"
            );
            assert!((k.apsis_times(&state, true).1 - pi / n).abs() < 1e-12);
        }
        let unbound = [1.0, 0.0, 0.0, 0.0, 3.0, 0.0];
        assert!(k.apsis_times(&unbound, true).0.is_nan());
    }
}
