//! Events and chosen output times, on the method's own trajectory.
//!
//! An event is a sign change of an event function of the public state between the ends
//! of a step. The kernel evaluates every function on every lane after every step (one
//! pass over the lanes, see [`Watch`]; a Kepler orbit's apsides inside the method's own
//! passes, see `watched_in_pass`) and only flags the lanes that crossed; a flagged
//! lane is then replayed alone from its window's start (the same arithmetic, so the
//! same bits) and each crossing is located by root finding on the fraction θ of the step:
//! the state at θ is one sub-step of the method, of length θ·dt, from the step's start.
//! A chosen output time is one such sub-step from the step before it, taken on a copy.
//! Nothing here writes to the running block, so events and output times never change
//! the run, and a lane's events depend only on that lane's states: batch = solo.

use super::kernel::{self, initial_rate, run_steps, BlockState, Monitor, Stepper, Stop};
use crate::error::{invalid, Error};
use crate::integrators::stepper::{
    carried_leapfrog, carried_leapfrog_looked_at, kick_ended_step, rk4_step, splitting_step,
    ScaledSplitting,
};
use crate::lanes::{Block, Lanes, Update};
use crate::registry::SystemSpec;
use crate::systems::{apply_kick, Fault, SplitHamiltonian};

/// Width in θ (the fraction of the step) to which an event is located: 1e-12·|dt| in time.
pub const ROOT_TOLERANCE: f64 = 1e-12;

/// A scalar function of the public state whose zeros are events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EventFunction {
    /// `y[index] − value`.
    Component { index: usize, value: f64 },
    /// r·v of the relative coordinate r = y[r..r+3] − y[r_other..r_other+3] (nothing
    /// subtracted when `None`), v likewise: zero at the apsides, rising through
    /// pericentre and falling through apocentre.
    RadialMotion {
        r: usize,
        r_other: Option<usize>,
        v: usize,
        v_other: Option<usize>,
    },
}

impl EventFunction {
    #[inline(always)]
    pub fn eval(&self, y: &[f64]) -> f64 {
        self.eval_with(|i| y[i])
    }

    /// Its value from the public components `y(i)`: one expression for every caller, so
    /// the kernel's watch and the replay see the same bits.
    #[inline(always)]
    fn eval_with(&self, y: impl Fn(usize) -> f64) -> f64 {
        match *self {
            EventFunction::Component { index, value } => y(index) - value,
            EventFunction::RadialMotion {
                r,
                r_other,
                v,
                v_other,
            } => {
                let rel = |at: usize, other: Option<usize>, i: usize| match other {
                    Some(o) => y(at + i) - y(o + i),
                    None => y(at + i),
                };
                rel(r, r_other, 0) * rel(v, v_other, 0)
                    + rel(r, r_other, 1) * rel(v, v_other, 1)
                    + rel(r, r_other, 2) * rel(v, v_other, 2)
            }
        }
    }

    /// Its rate of change from the components `y(i)` and their rates `dy(i)`.
    #[inline(always)]
    fn rate_with(&self, y: impl Fn(usize) -> f64, dy: impl Fn(usize) -> f64) -> f64 {
        match *self {
            EventFunction::Component { index, .. } => dy(index),
            EventFunction::RadialMotion {
                r,
                r_other,
                v,
                v_other,
            } => {
                let rel = |y: &dyn Fn(usize) -> f64, at: usize, other: Option<usize>, i: usize| {
                    match other {
                        Some(o) => y(at + i) - y(o + i),
                        None => y(at + i),
                    }
                };
                (0..3)
                    .map(|i| {
                        rel(&dy, r, r_other, i) * rel(&y, v, v_other, i)
                            + rel(&y, r, r_other, i) * rel(&dy, v, v_other, i)
                    })
                    .sum()
            }
        }
    }

    /// The largest public index it reads.
    #[inline(always)]
    fn max_index(&self) -> usize {
        match *self {
            EventFunction::Component { index, .. } => index,
            // Plain comparisons: the kernel's watch asks it at every step.
            EventFunction::RadialMotion {
                r,
                r_other,
                v,
                v_other,
            } => r.max(v).max(r_other.unwrap_or(0)).max(v_other.unwrap_or(0)) + 2,
        }
    }
}

/// The apsis function of a system: r·v of its (relative) position, or ṙ in polar form.
pub fn apsis_function(system: &SystemSpec) -> Option<EventFunction> {
    match system.registration.name {
        // [x, y, z, vx, vy, vz] in every Kepler form, with or without c.
        "Kepler" => Some(EventFunction::RadialMotion {
            r: 0,
            r_other: None,
            v: 3,
            v_other: None,
        }),
        "RadialKepler" => Some(EventFunction::Component {
            index: 2,
            value: 0.0,
        }),
        // r = r1 − r2, v = v1 − v2.
        "TwoBody" => Some(EventFunction::RadialMotion {
            r: 0,
            r_other: Some(3),
            v: 6,
            v_other: Some(9),
        }),
        _ => None,
    }
}

/// How many leading public components a system's engines keep verbatim, as the internal
/// slot of the same index (checked against `to_public` by a test): event functions of
/// those alone are read straight from the lanes, a pass the compiler vectorises.
pub fn verbatim_components(system: &SystemSpec) -> usize {
    match system.registration.name {
        // [x, y, z, vx, vy, vz] first in every Kepler form (Newtonian, relativistic,
        // Wisdom–Holman, logarithmic Hamiltonian).
        "Kepler" => 6,
        "TwoBody" => 12,
        "SimplePendulum" => 2,
        // [r, φ, ṙ, h]: φ̇ = h/r² is computed.
        "RadialKepler" => 3,
        // Integrated in Cartesian coordinates on the sphere; and any system not listed.
        _ => 0,
    }
}

/// One event a run watches for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventSpec {
    pub function: EventFunction,
    /// +1: upward crossings only, −1: downward only, 0: both.
    pub direction: i8,
    /// The orbit stops at its first such event.
    pub terminal: bool,
    /// Also watch for two crossings inside one step (a grazing pass), which leave the
    /// function with the same sign at the step's ends: crossings only. The apsides need
    /// no such watch: r·v vanishes twice per orbit, half an orbit apart.
    pub grazing: bool,
}

impl EventSpec {
    /// An event by its user-facing kind: "pericentre", "apocentre" or "crossing"
    /// (of public component `index` through `value`, in `direction`).
    pub fn parse(
        system: &SystemSpec,
        kind: &str,
        index: usize,
        value: f64,
        direction: i64,
        terminal: bool,
    ) -> Result<Self, Error> {
        let apsis = |direction| {
            apsis_function(system)
                .map(|function| EventSpec {
                    function,
                    direction,
                    terminal,
                    grazing: false,
                })
                .ok_or_else(|| {
                    invalid(format!(
                        "events: {kind:?} is defined for the Kepler problem, RadialKepler and \
                         TwoBody, not for this system; use Event.crossing(index, value) instead"
                    ))
                })
        };
        match kind {
            "pericentre" => apsis(1),
            "apocentre" => apsis(-1),
            "crossing" => {
                let dim = system.public_dim();
                if index >= dim {
                    return Err(invalid(format!(
                        "events: crossing index {index} is outside the state (dim {dim})"
                    )));
                }
                if !value.is_finite() {
                    return Err(invalid(format!(
                        "events: crossing value must be finite, got {value}"
                    )));
                }
                if !(-1..=1).contains(&direction) {
                    return Err(invalid(format!(
                        "events: crossing direction must be -1, 0 or +1, got {direction}"
                    )));
                }
                Ok(EventSpec {
                    function: EventFunction::Component { index, value },
                    direction: direction as i8,
                    terminal,
                    grazing: true,
                })
            }
            _ => Err(invalid(format!(
                "events: unknown event kind {kind:?}; expected \"pericentre\", \"apocentre\" \
                 or \"crossing\""
            ))),
        }
    }

    /// Whether the function going from `a` (a step's start) to `b` (its end) is this event.
    #[inline(always)]
    fn crossed(&self, a: f64, b: f64) -> bool {
        let up = a < 0.0 && b >= 0.0;
        let down = a > 0.0 && b <= 0.0;
        match self.direction {
            1 => up,
            -1 => down,
            _ => up || down,
        }
    }
}

/// A chosen output time: the state after `step` steps, then a sub-step of `theta`·dt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputPoint {
    pub step: u64,
    pub theta: f64,
    /// Its row in the output.
    pub row: usize,
}

/// What a run watches for and where it writes chosen output times; fixed per engine.
#[derive(Clone, Debug, Default)]
pub struct EventPlan {
    pub specs: Vec<EventSpec>,
    /// The distinct event functions, evaluated once per step each.
    functions: Vec<EventFunction>,
    /// For each spec, its function's index in `functions`.
    function_of: Vec<usize>,
    /// Per function, whether two crossings inside one step are watched for: some spec of
    /// it asks for it, and its rate is known (it reads verbatim components only).
    grazing: Vec<bool>,
    /// Sorted by step.
    pub points: Vec<OutputPoint>,
    pub dt: f64,
    /// The public slot of the physical time for a time-transformed method, whose event
    /// times are read from the state.
    pub time_slot: Option<usize>,
    /// Leading public components that are internal slots verbatim (`verbatim_components`).
    verbatim: usize,
}

impl EventPlan {
    pub fn new(
        specs: Vec<EventSpec>,
        dt: f64,
        public_dim: usize,
        time_slot: Option<usize>,
        verbatim: usize,
    ) -> Result<Self, Error> {
        let mut functions: Vec<EventFunction> = Vec::new();
        let mut function_of = Vec::with_capacity(specs.len());
        for s in &specs {
            if s.function.max_index() >= public_dim {
                return Err(invalid("events: an event reads outside the state"));
            }
            let at = functions
                .iter()
                .position(|f| *f == s.function)
                .unwrap_or_else(|| {
                    functions.push(s.function);
                    functions.len() - 1
                });
            function_of.push(at);
        }
        let grazing = (0..functions.len())
            .map(|k| {
                functions[k].max_index() < verbatim
                    && specs
                        .iter()
                        .zip(&function_of)
                        .any(|(s, &f)| f == k && s.grazing)
            })
            .collect();
        Ok(EventPlan {
            specs,
            functions,
            function_of,
            grazing,
            points: Vec::new(),
            dt,
            time_slot,
            verbatim,
        })
    }

    /// Chosen output times `times` (in order of the run: increasing for dt > 0,
    /// decreasing for dt < 0, all on the run's side of 0), row i for time i.
    pub fn set_times(&mut self, times: &[f64]) -> Result<(), Error> {
        if self.time_slot.is_some() {
            return Err(invalid(
                "t_eval: a time-transformed method steps in a fictitious time, so an orbit's \
                 physical time at each step is known only as it runs; use a fixed-step method",
            ));
        }
        let dt = self.dt;
        let mut points = Vec::with_capacity(times.len());
        for (row, &t) in times.iter().enumerate() {
            let steps = t / dt;
            if !(steps.is_finite() && steps >= 0.0 && steps < 2f64.powi(63)) {
                return Err(invalid(format!(
                    "t_eval: {t} is not a finite time on the run's side of 0 (dt = {dt})"
                )));
            }
            let mut step = steps.floor() as u64;
            // The step before t, with t − step·dt in [0, dt) despite the rounding of t/dt.
            let fraction = |step: u64| (t - step as f64 * dt) / dt;
            while step > 0 && fraction(step) < 0.0 {
                step -= 1;
            }
            while fraction(step) >= 1.0 {
                step += 1;
            }
            points.push(OutputPoint {
                step,
                theta: fraction(step).max(0.0),
                row,
            });
        }
        if points.windows(2).any(|w| w[1].step < w[0].step) {
            return Err(invalid(
                "t_eval: times must be monotonic in the run's direction",
            ));
        }
        self.points = points;
        Ok(())
    }

    /// Whether an event of the plan stops its orbit (a terminal one).
    fn stops_orbits(&self) -> bool {
        self.specs.iter().any(|s| s.terminal)
    }

    pub fn watches(&self) -> bool {
        !self.specs.is_empty()
    }

    fn watches_grazing(&self) -> bool {
        self.grazing.iter().any(|&g| g)
    }

    /// Whether the plan watches a Kepler orbit's apsides alone: r·v of the internal
    /// slots 0 to 5, which they hold verbatim, with no grazing passes. A system's own
    /// passes can watch that function (`watched_in_pass`), and its sign changes are half
    /// a period apart (`apsis_spacings`).
    fn watches_apsides_alone(&self) -> bool {
        self.verbatim >= 6
            && !self.watches_grazing()
            && self.functions == [RADIAL_MOTION_OF_SLOTS_0_TO_5]
    }

    /// Each function's θ-rate (dt × its time derivative) at one lane's internal state,
    /// into `out`, for the functions watched for grazing passes (0 for the others).
    fn rates<S: SplitHamiltonian<N>, const N: usize>(
        &self,
        sys: &S,
        s: &[f64; N],
        out: &mut Vec<f64>,
    ) {
        out.clear();
        if !self.watches_grazing() {
            out.resize(self.functions.len(), 0.0);
            return;
        }
        let lanes: [Lanes<1>; N] = std::array::from_fn(|k| [s[k]]);
        let mut ds = [[0.0; 1]; N];
        sys.derivative(&lanes, &mut ds);
        out.extend(self.functions.iter().zip(&self.grazing).map(|(f, &g)| {
            if g {
                self.dt * f.rate_with(|i| s[i], |i| ds[i][0])
            } else {
                0.0
            }
        }));
    }

    /// Each function's value at one lane's internal state, into `out`.
    fn values<S: SplitHamiltonian<N>, const N: usize>(
        &self,
        sys: &S,
        s: &[f64; N],
        out: &mut Vec<f64>,
    ) {
        let mut y = [0.0; N];
        sys.to_public(s, &mut y);
        out.clear();
        out.extend(self.functions.iter().map(|f| f.eval(&y)));
    }
}

/// Per lane: every function's value (and for grazing passes its rate) at the last
/// step's end, and the steps of the current window after which one changed sign; the
/// replay's reusable buffers.
#[derive(Clone, Debug)]
pub struct Watch<const N: usize, const L: usize> {
    previous: Vec<Lanes<L>>,
    /// Per function watched for grazing passes, its θ-rate at the last step's end.
    rates: Vec<Lanes<L>>,
    /// Per lane, bit j set when an event function may have changed sign in step j of
    /// the window (or passed its value twice): a mask, so that recording it is one OR per
    /// vector of lanes, with no branch.
    changed: [u64; L],
    /// The block at the current window's start (its compensation terms only when
    /// compensated: a plain update never changes them), the replay's starting point.
    start: WindowStart<N, L>,
    forecast: ApsisForecast<N, L>,
    scratch: Scratch<N>,
}

/// Per lane, where its next apsis is expected and the state kept just before it
/// (`run_forecast_apsides`). A forecast only chooses where a replay starts: a wrong
/// one costs a longer replay, never an event.
#[derive(Clone, Copy, Debug)]
struct ApsisForecast<const N: usize, const L: usize> {
    /// The run's step count (fractional) at the next apsis; NaN where unknown.
    next: [f64; L],
    /// The run's step count at the last apsis met; NaN where unknown.
    last: [f64; L],
    /// Steps between two apsides, on the orbit when it was forecast; NaN where unknown.
    apart: [f64; L],
    /// Steps into the current chunk after which the state is kept; `u64::MAX`: none.
    keep_at: [u64; L],
    kept: [Option<Start<N>>; L],
}

impl<const N: usize, const L: usize> ApsisForecast<N, L> {
    fn new() -> Self {
        ApsisForecast {
            next: [f64::NAN; L],
            last: [f64::NAN; L],
            apart: [f64::NAN; L],
            keep_at: [u64::MAX; L],
            kept: [None; L],
        }
    }

    /// Sets `lane`'s keep step for its next apsis, if that falls after `now` steps of
    /// the chunk starting at step `first`, `chunk` steps long.
    fn schedule(&mut self, lane: usize, first: u64, chunk: u64, now: u64) {
        #[cfg(test)]
        let shift = tests::FORECAST_SHIFT.load(std::sync::atomic::Ordering::Relaxed) as f64;
        #[cfg(not(test))]
        let shift = 0.0;
        let margin = keep_margin(self.apart[lane]);
        let keep = (self.next[lane] - first as f64 - margin + shift).floor();
        self.keep_at[lane] = if !(keep < chunk as f64) {
            u64::MAX
        } else if keep <= now as f64 {
            if now == 0 {
                0
            } else {
                u64::MAX
            }
        } else {
            keep as u64
        };
    }

    /// After an apsis at step count `t`: the next is expected the last two's distance
    /// on (the method's orbit keeps its own period, not quite its energy's), or, with
    /// no last one close to the forecast's distance, that far on.
    fn met(&mut self, lane: usize, t: f64) {
        let apart = self.apart[lane];
        let measured = t - self.last[lane];
        let spacing = if measured > 0.5 * apart && measured < 2.0 * apart {
            measured
        } else {
            apart
        };
        self.last[lane] = t;
        self.next[lane] = t + spacing;
    }
}

/// Steps before a lane's expected apsis its state is kept, for the forecast's error: a
/// tenth of a step and a thousandth of the steps between two apsides (the leapfrog's,
/// both apsides at dt = P/1000, e = 0.5: a few hundredths of a step). The state is kept
/// after the whole steps before that: a replay takes one or two steps.
fn keep_margin(apart: f64) -> f64 {
    0.1 + 1e-3 * apart
}

/// Steps of the forecast run's longest stretch between two looks at every lane's r·v
/// (a replay's steps are a 64-bit mask).
const SEGMENT: u64 = 64;

/// What a replay starts from: the states, compensation terms and monitor of a block.
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
struct WindowStart<const N: usize, const L: usize> {
    s: [Lanes<L>; N],
    comp: [Lanes<L>; N],
    monitor: Option<Monitor<L>>,
}

/// Buffers a replay reuses from lane to lane, so that locating an event allocates nothing.
#[derive(Clone, Debug, Default)]
struct Scratch<const N: usize> {
    g_start: Vec<f64>,
    g_end: Vec<f64>,
    m_start: Vec<f64>,
    m_end: Vec<f64>,
    /// Per function, the crossings located in the current step (two for a grazing pass).
    located: Vec<Option<[Option<Crossing<N>>; 2]>>,
    hits: Vec<(f64, usize, Block<N, 1>)>,
    /// The splitting's coefficients scaled to a sub-step (a clone of the run's, once).
    fraction: Option<ScaledSplitting>,
}

/// Every lane's value of `f` at the block's states, handed to `sink(lane, value)` in
/// lane order: straight from the lanes when `f` reads verbatim components only, else
/// through each lane's public state (built in a buffer of the internal size: no system's
/// public state is larger). A sink rather than a returned array, so that the kernel's
/// watch compares and stores each value in the same pass over the lanes.
#[inline(always)]
fn for_lane_values<S: SplitHamiltonian<N>, const N: usize, const L: usize>(
    sys: &S,
    f: &EventFunction,
    verbatim: usize,
    s: &[Lanes<L>; N],
    mut sink: impl FnMut(usize, f64),
) {
    if f.max_index() >= verbatim {
        for l in 0..L {
            let mut y = [0.0; N];
            sys.to_public(&std::array::from_fn(|k| s[k][l]), &mut y);
            sink(l, f.eval(&y));
        }
        return;
    }
    match *f {
        EventFunction::Component { index, value } => {
            let x = &s[index];
            for l in 0..L {
                sink(l, x[l] - value);
            }
        }
        // `eval_with`'s arithmetic, written as whole-lane passes.
        EventFunction::RadialMotion {
            r,
            r_other: None,
            v,
            v_other: None,
        } => {
            let (r0, r1, r2) = (&s[r], &s[r + 1], &s[r + 2]);
            let (v0, v1, v2) = (&s[v], &s[v + 1], &s[v + 2]);
            for l in 0..L {
                sink(l, r0[l] * v0[l] + r1[l] * v1[l] + r2[l] * v2[l]);
            }
        }
        EventFunction::RadialMotion {
            r,
            r_other: Some(ro),
            v,
            v_other: Some(vo),
        } => {
            for l in 0..L {
                let d = |a: usize, b: usize| s[a][l] - s[b][l];
                sink(
                    l,
                    d(r, ro) * d(v, vo)
                        + d(r + 1, ro + 1) * d(v + 1, vo + 1)
                        + d(r + 2, ro + 2) * d(v + 2, vo + 2),
                );
            }
        }
        EventFunction::RadialMotion { .. } => {
            for l in 0..L {
                sink(l, f.eval_with(|i| s[i][l]));
            }
        }
    }
}

/// `for_lane_values` gathered into an array.
#[inline(always)]
fn lane_values<S: SplitHamiltonian<N>, const N: usize, const L: usize>(
    sys: &S,
    f: &EventFunction,
    verbatim: usize,
    s: &[Lanes<L>; N],
) -> Lanes<L> {
    let mut g = [0.0; L];
    for_lane_values(sys, f, verbatim, s, |l, x| g[l] = x);
    g
}

/// Every lane's θ-rate of the functions watched for grazing passes at the block's
/// states (`ds` their derivative), `EventPlan::rates`'s arithmetic lane by lane.
#[inline(always)]
fn lane_rates<const N: usize, const L: usize>(
    plan: &EventPlan,
    k: usize,
    s: &[Lanes<L>; N],
    ds: &[Lanes<L>; N],
) -> Lanes<L> {
    let f = &plan.functions[k];
    std::array::from_fn(|l| plan.dt * f.rate_with(|i| s[i][l], |i| ds[i][l]))
}

/// Whether a function went from `g0` to `g1` through zero: from one sign to zero or the
/// other sign (a zero at the start is the previous step's crossing).
#[inline(always)]
fn sign_changed(g0: f64, g1: f64) -> bool {
    (g0 < 0.0 && g1 >= 0.0) || (g0 > 0.0 && g1 <= 0.0)
}

/// Whether the cubic Hermite curve through values `a`, `b` (of one sign) and θ-rates
/// `m0`, `m1` at a step's ends may take the other sign inside it: one of its inner
/// Bernstein coefficients has it (the curve lies in their convex hull). Cheap, so the
/// kernel asks it at every step; the replay then asks the curve itself.
#[inline(always)]
fn may_graze(a: f64, m0: f64, b: f64, m1: f64) -> bool {
    let (b1, b2) = (a + m0 / 3.0, b - m1 / 3.0);
    (a > 0.0 && b > 0.0 && (b1 < 0.0 || b2 < 0.0)) || (a < 0.0 && b < 0.0 && (b1 > 0.0 || b2 > 0.0))
}

impl<const N: usize, const L: usize> Watch<N, L> {
    pub fn new<S: SplitHamiltonian<N>>(sys: &S, plan: &EventPlan, b: &Block<N, L>) -> Option<Self> {
        plan.watches().then(|| Watch {
            previous: plan
                .functions
                .iter()
                .map(|f| lane_values(sys, f, plan.verbatim, &b.s))
                .collect(),
            rates: if plan.watches_grazing() {
                let mut ds = [[0.0; L]; N];
                sys.derivative(&b.s, &mut ds);
                (0..plan.functions.len())
                    .map(|k| {
                        if plan.grazing[k] {
                            lane_rates(plan, k, &b.s, &ds)
                        } else {
                            [0.0; L]
                        }
                    })
                    .collect()
            } else {
                Vec::new()
            },
            changed: [0; L],
            start: WindowStart {
                s: b.s,
                comp: b.comp,
                monitor: None,
            },
            forecast: ApsisForecast::new(),
            scratch: Scratch::default(),
        })
    }

    /// Records the changes of sign since the last look as `bit` of each lane's mask (the
    /// window's steps since then: one step's, or all of a window's looked at once; the
    /// block now holds the states after them, `s` as reported).
    #[inline(always)]
    fn observe<S: SplitHamiltonian<N>>(
        &mut self,
        sys: &S,
        plan: &EventPlan,
        s: &[Lanes<L>; N],
        bit: u64,
    ) {
        let ds = plan.watches_grazing().then(|| {
            let mut ds = [[0.0; L]; N];
            sys.derivative(s, &mut ds);
            ds
        });
        for (k, (f, previous)) in plan
            .functions
            .iter()
            .zip(self.previous.iter_mut())
            .enumerate()
        {
            match ds.as_ref().filter(|_| plan.grazing[k]) {
                Some(ds) => {
                    let now = lane_values(sys, f, plan.verbatim, s);
                    let (m1, m0) = (lane_rates(plan, k, s, ds), &mut self.rates[k]);
                    for l in 0..L {
                        let (a, b) = (previous[l], now[l]);
                        let changed = sign_changed(a, b) || may_graze(a, m0[l], b, m1[l]);
                        self.changed[l] |= if changed { bit } else { 0 };
                    }
                    *m0 = m1;
                    *previous = now;
                }
                None => {
                    let changed = &mut self.changed;
                    for_lane_values(sys, f, plan.verbatim, s, |l, now| {
                        flag_sign_change(&mut previous[l], &mut changed[l], bit, now)
                    });
                }
            }
        }
    }
}

/// Sets `bit` of `changed` when a function may have changed sign between `*previous`
/// and `now`, and keeps `now`: every sign change and a few more (a zero at the step's
/// start, a product that underflows) in one multiplication and comparison, no branch,
/// in the pass that evaluates the function; the replay takes the exact test
/// (`crossings_in_step`).
#[inline(always)]
fn flag_sign_change(previous: &mut f64, changed: &mut u64, bit: u64, now: f64) {
    let flagged = *previous * now <= 0.0;
    *changed |= if flagged { bit } else { 0 };
    *previous = now;
}

/// The apsis function of `[x, y, z, vx, vy, vz]`, the one a system's passes can watch.
const RADIAL_MOTION_OF_SLOTS_0_TO_5: EventFunction = EventFunction::RadialMotion {
    r: 0,
    r_other: None,
    v: 3,
    v_other: None,
};

/// The run's splitting when its own passes can watch the plan's functions: the apsides
/// alone, of a system whose passes see its radial motion (`SEES_RADIAL_MOTION`), stepped
/// by a splitting with kicks at its ends and no corrector, with no monitor (which must
/// see every step's end). The passes then watch each lane while they hold its state,
/// and the leapfrog keeps its carried closing kicks, where a separate watch took a pass
/// of its own and a closing kick at every step.
fn watched_in_pass<'a, S: SplitHamiltonian<N>, const N: usize>(
    stepper: &'a Stepper,
    plan: &EventPlan,
    monitored: bool,
) -> Option<&'a ScaledSplitting> {
    match stepper {
        Stepper::Splitting(c)
            if S::SEES_RADIAL_MOTION
                && !monitored
                && c.processor.is_none()
                && c.kicks_at_ends()
                && plan.watches_apsides_alone() =>
        {
            Some(c)
        }
        _ => None,
    }
}

/// Each lane's least time between two apsides (`SplitHamiltonian::apsis_spacing`), when
/// the plan watches a Kepler orbit's apsides alone: where they are at least
/// `SPARSE_APSIDES` windows apart for every running lane, its r·v changes sign at most
/// once in a window, so the signs at the window's ends show whether it did, and the
/// replay finds the step. The same events as a look after every step, with no look at
/// all inside the window: the method's passes run as they run without events.
#[inline(always)]
fn apsis_spacings<S: SplitHamiltonian<N>, const N: usize, const L: usize>(
    sys: &S,
    plan: &EventPlan,
    bs: &BlockState<N, L>,
) -> Option<Lanes<L>> {
    #[cfg(test)]
    if tests::LOOK_EVERY_STEP.load(std::sync::atomic::Ordering::Relaxed) {
        return None;
    }
    // The whole block's spacings in one vectorised pass: lane by lane, in a function of
    // its own compiled for the baseline, they took 2 % of a leapfrog's run at P/16000.
    plan.watches_apsides_alone()
        .then(|| sys.apsis_spacing(&bs.block.s))
}

/// The longest window (up to `SEGMENT`, at least `WINDOW` steps) such that every
/// running lane's apsides are `SPARSE_APSIDES` windows apart; None if there is none.
#[inline(always)]
fn sparse_window<const N: usize, const L: usize>(
    spacing: &Lanes<L>,
    dt: f64,
    bs: &BlockState<N, L>,
) -> Option<u64> {
    let least = (0..bs.lanes)
        .filter(|&l| bs.running(l))
        .map(|l| spacing[l])
        .fold(f64::INFINITY, f64::min);
    let window = (least / (SPARSE_APSIDES * dt.abs())).min(SEGMENT as f64);
    (window >= WINDOW as f64).then_some(window as u64)
}

/// Windows between two apsides, at least, for `apsis_spacings`: a margin of two over one
/// window, for the method's orbit, whose period is not exactly its energy's (at dt = P/32,
/// the coarsest this allows, a leapfrog orbit's is within a few percent of it).
const SPARSE_APSIDES: f64 = 2.0;

/// `window` steps of the splitting `c` (see `watched_in_pass`), their changes of sign
/// recorded in `watch` as `Watch::observe` records them, bit for bit.
#[inline(always)]
fn steps_watched_in_pass<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    plan: &EventPlan,
    c: &ScaledSplitting,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
    watch: &mut Watch<N, L>,
    window: u64,
) {
    let (previous, changed) = (&mut watch.previous[0], &mut watch.changed);
    if c.is_leapfrog() {
        carried_leapfrog::<S, U, N, L>(sys, c, b, rate, window, |j, l, g| {
            flag_sign_change(&mut previous[l], &mut changed[l], 1 << j, g)
        });
        // The window's last step ends with its closing kick, after the passes.
        watch.observe(sys, plan, &b.s, 1 << (window - 1));
    } else {
        for j in 0..window {
            kick_ended_step::<S, U, N, L>(sys, c, b, rate, |l, g| {
                flag_sign_change(&mut previous[l], &mut changed[l], 1 << j, g)
            });
        }
    }
}

/// An event met by one lane, in internal coordinates until exported.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Found<const N: usize> {
    pub lane: usize,
    pub event: usize,
    /// Steps completed before the step it fell in.
    pub step: u64,
    pub theta: f64,
    pub state: [f64; N],
}

/// Exported events as flat columns, by orbit, each orbit's in the order met: the
/// orbit's flat index, the index of its spec, its time, and the public state there
/// (`y`: one row of the system's public size per event). Columns rather than a record
/// per event: the export is then four appends per event, with no allocation of its own.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventTable {
    pub orbit: Vec<i64>,
    pub event: Vec<i64>,
    pub t: Vec<f64>,
    pub y: Vec<f64>,
}

impl EventTable {
    pub fn with_capacity(events: usize, dim: usize) -> Self {
        EventTable {
            orbit: Vec::with_capacity(events),
            event: Vec::with_capacity(events),
            t: Vec::with_capacity(events),
            y: Vec::with_capacity(events * dim),
        }
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

impl<const N: usize> Found<N> {
    /// Appends this event of the block whose first lane is orbit `first_orbit`.
    pub fn export_into<S: SplitHamiltonian<N>>(
        &self,
        sys: &S,
        plan: &EventPlan,
        first_orbit: usize,
        table: &mut EventTable,
    ) {
        let at = table.y.len();
        table.y.resize(at + S::PUBLIC_DIM, 0.0);
        let y = &mut table.y[at..];
        sys.to_public(&self.state, y);
        table.t.push(match plan.time_slot {
            Some(slot) => y[slot],
            None => self.step as f64 * plan.dt + self.theta * plan.dt,
        });
        table.orbit.push((first_orbit + self.lane) as i64);
        table.event.push(self.event as i64);
    }
}

/// One sub-step of `theta`·dt of the method, from the (reported) states in `b`.
#[inline(always)]
pub fn substep<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    b: &mut Block<N, L>,
    theta: f64,
) {
    match stepper {
        Stepper::Splitting(c) => {
            // A processed method's sub-step is the whole method over θ·dt, π ∘ K ∘ π⁻¹,
            // from a reported state to a reported state.
            let c = c.fraction(theta);
            if let Some(p) = c.processor.as_deref() {
                p.pre::<S, U, N, L>(sys, b);
            }
            let mut rate = [[0.0; L]; N];
            sys.kick_rate(b, &mut rate);
            splitting_step::<S, U, N, L>(sys, &c, b, &mut rate);
            if let Some(p) = c.processor.as_deref() {
                p.post::<S, U, N, L>(sys, b);
            }
        }
        Stepper::Rk4(h) => rk4_step::<S, U, N, L>(sys, b, h * theta),
    }
}

/// The cubic Hermite interpolant on θ ∈ [0, 1] of an event function with values `g0`,
/// `g1` and θ-rates `m0`, `m1` (dt × its time derivative) at a step's ends: an estimate
/// of the crossing to O(dt⁴), from which a correction or two on the method's own
/// sub-step reach the tolerance.
#[derive(Clone, Copy, Debug)]
struct Hermite {
    c: [f64; 4],
}

impl Hermite {
    fn new(g0: f64, m0: f64, g1: f64, m1: f64) -> Self {
        let d = g1 - g0;
        Hermite {
            c: [g0, m0, 3.0 * d - 2.0 * m0 - m1, m0 + m1 - 2.0 * d],
        }
    }

    fn value(&self, t: f64) -> f64 {
        let c = &self.c;
        ((c[3] * t + c[2]) * t + c[1]) * t + c[0]
    }

    fn slope(&self, t: f64) -> f64 {
        let c = &self.c;
        (3.0 * c[3] * t + 2.0 * c[2]) * t + c[1]
    }

    /// A zero in (lo, hi), its values at the ends being of opposite signs: Newton from
    /// the chord's zero, kept inside a bracket by bisection.
    fn root(&self, (mut lo, mut hi): (f64, f64)) -> f64 {
        let g0 = self.value(lo);
        let mut t = lo + (hi - lo) * g0 / (g0 - self.value(hi));
        for _ in 0..40 {
            if !(t > lo && t < hi) {
                t = 0.5 * (lo + hi);
            }
            let p = self.value(t);
            if p == 0.0 {
                break;
            }
            if (p > 0.0) == (g0 > 0.0) {
                lo = t;
            } else {
                hi = t;
            }
            let next = t - p / self.slope(t);
            // A first estimate: the interpolant itself is good to O(dt⁴) only.
            if (next - t).abs() < 1e-12 {
                return next.clamp(lo, hi);
            }
            t = next;
        }
        t
    }

    /// An extremum inside (0, 1) whose value has the sign opposite to both ends' (of one
    /// sign): the curve crosses zero twice there, once on each side of it.
    fn opposite_extremum(&self) -> Option<f64> {
        let [g0, m0, c2, c3] = self.c;
        // The slope m0 + 2·c2·t + 3·c3·t², its zeros by the cancellation-free formula.
        let (a, b) = (3.0 * c3, 2.0 * c2);
        let candidates = if a == 0.0 {
            [-m0 / b, f64::NAN]
        } else {
            let disc = b * b - 4.0 * a * m0;
            if disc < 0.0 {
                return None;
            }
            let q = -0.5 * (b + disc.sqrt().copysign(b));
            [q / a, m0 / q]
        };
        candidates
            .into_iter()
            .filter(|&t| t > 0.0 && t < 1.0 && self.value(t) * g0 < 0.0)
            .min_by(|&x, &y| (self.value(x) * g0).total_cmp(&(self.value(y) * g0)))
    }
}

/// A crossing located inside a step: its θ, the state there, and the function's values
/// on either side of it (which say its direction).
#[derive(Clone, Copy, Debug)]
struct Crossing<const N: usize> {
    theta: f64,
    at: Block<N, 1>,
    before: f64,
    after: f64,
}

/// One end of a bracket of a root: θ, the function's value there, the state there.
type Bracket<const N: usize> = (f64, f64, Block<N, 1>);

/// The state a sub-step of θ·dt of the method takes `start` to (`rate`: the kick rate
/// at `start`, as the step used it), in the replay's reusable buffers.
fn substep_from<S: SplitHamiltonian<N>, U: Update, const N: usize>(
    sys: &S,
    stepper: &Stepper,
    fraction: &mut Option<ScaledSplitting>,
    (start, rate): (&Block<N, 1>, &[Lanes<1>; N]),
    theta: f64,
) -> Block<N, 1> {
    #[cfg(test)]
    tests::SUBSTEPS.with(|c| c.set(c.get() + 1));
    let mut b = *start;
    match stepper {
        // A processed method's sub-step starts from the corrected state: the whole
        // method over θ·dt (its kernel's rate at `start` is not the one needed).
        Stepper::Splitting(c) if c.processor.is_some() => {
            substep::<S, U, N, 1>(sys, stepper, &mut b, theta)
        }
        Stepper::Splitting(c) => {
            let scaled = fraction.get_or_insert_with(|| c.clone());
            c.fraction_into(theta, scaled);
            let mut r = *rate;
            splitting_step::<S, U, N, 1>(sys, scaled, &mut b, &mut r);
        }
        Stepper::Rk4(h) => rk4_step::<S, U, N, 1>(sys, &mut b, h * theta),
    }
    b
}

/// Corrections from the Hermite estimate before the root finder falls back to bisection
/// (which always ends: the bracket halves each time).
const MAX_CORRECTIONS: usize = 8;

/// The state where `f` crosses zero in the step from `start` (kick rate `rate` as the
/// step used it), inside the bracket from `lo` to `hi` (θ, value, state; values of
/// opposite signs, or zero at `hi`), to within `ROOT_TOLERANCE` in θ: a first estimate
/// from `cubic`, the cubic Hermite interpolant of `f` and its rate at the step's ends
/// (when `f` reads the lanes' verbatim components, whose rates are the system's vector
/// field), then secant corrections on the method's own sub-step inside a bracket that
/// every evaluation narrows; done when a correction is below the tolerance (the root is
/// then that close to the last sub-step's θ), or when the bracket is that narrow (the
/// end of smaller |f|).
#[allow(clippy::too_many_arguments)]
fn locate<S: SplitHamiltonian<N>, U: Update, const N: usize>(
    sys: &S,
    stepper: &Stepper,
    fraction: &mut Option<ScaledSplitting>,
    f: &EventFunction,
    start: (&Block<N, 1>, &[Lanes<1>; N]),
    cubic: Option<Hermite>,
    (mut lo, mut g_lo, mut b_lo): Bracket<N>,
    (mut hi, mut g_hi, mut b_hi): Bracket<N>,
) -> (f64, Block<N, 1>) {
    if g_hi == 0.0 {
        return (hi, b_hi);
    }
    let value = |b: &Block<N, 1>| {
        let mut y = [0.0; N];
        sys.to_public(&b.lane(0), &mut y);
        f.eval(&y)
    };
    let mut theta;
    let mut slope;
    match cubic.filter(|c| c.c.iter().all(|x| x.is_finite())) {
        Some(c) => {
            theta = c.root((lo, hi));
            slope = c.slope(theta);
        }
        None => {
            theta = lo + (hi - lo) * g_lo / (g_lo - g_hi);
            slope = (g_hi - g_lo) / (hi - lo);
        }
    }
    let mut previous: Option<(f64, f64)> = None;
    let margin = 0.5 * ROOT_TOLERANCE;
    // Bisection alone needs ~40 halvings; the cap only guards against a non-finite f.
    for correction in 0..200 {
        if hi - lo <= ROOT_TOLERANCE {
            break;
        }
        if !(theta > lo && theta < hi) {
            theta = 0.5 * (lo + hi);
        }
        // Never closer than half the tolerance to an end: a point just past a converged
        // estimate brackets the root at once.
        theta = theta.clamp(lo + margin, hi - margin);
        let b = substep_from::<S, U, N>(sys, stepper, fraction, start, theta);
        let g = value(&b);
        if g == 0.0 {
            return (theta, b);
        }
        if !g.is_finite() {
            // A sub-step that overflows cannot bracket: fall back to bisection.
            (hi, b_hi) = (theta, b);
            previous = None;
            theta = 0.5 * (lo + hi);
            continue;
        }
        if (g > 0.0) == (g_hi > 0.0) {
            (hi, g_hi, b_hi) = (theta, g, b);
        } else {
            (lo, g_lo, b_lo) = (theta, g, b);
        }
        if let Some((t, gt)) = previous {
            if gt != g {
                slope = (g - gt) / (theta - t);
            }
        }
        let step = -g / slope;
        let next = theta + step;
        if step.abs() <= ROOT_TOLERANCE && next >= lo && next <= hi {
            return (theta, b);
        }
        previous = Some((theta, g));
        theta = if correction < MAX_CORRECTIONS && next.is_finite() {
            next
        } else {
            0.5 * (lo + hi)
        };
    }
    if g_lo.abs() <= g_hi.abs() {
        (lo, b_lo)
    } else {
        (hi, b_hi)
    }
}

/// The crossings of function `k` in the step from `start` (value `g0`, θ-rate `m0`)
/// to `end` (`g1`, `m1`): one where the sign changes between the ends (whether or not
/// a spec wants its direction: the caller sorts them out); two where it does not but
/// the function is watched for grazing passes and the cubic Hermite curve through the
/// ends dips to the other sign inside the step, confirmed by the sign of the method's
/// own sub-step at the curve's extremum (the crossings are then located on either side
/// of it); none otherwise.
#[allow(clippy::too_many_arguments)]
fn crossings_in_step<S: SplitHamiltonian<N>, U: Update, const N: usize>(
    sys: &S,
    stepper: &Stepper,
    plan: &EventPlan,
    k: usize,
    fraction: &mut Option<ScaledSplitting>,
    start: (&Block<N, 1>, &[Lanes<1>; N]),
    end: &Block<N, 1>,
    (g0, g1): (f64, f64),
    (m0, m1): (f64, f64),
) -> [Option<Crossing<N>>; 2] {
    let f = &plan.functions[k];
    let changed = sign_changed(g0, g1);
    let grazing = plan.grazing[k] && may_graze(g0, m0, g1, m1);
    if !changed && !grazing {
        return [None, None];
    }
    let cubic = if plan.grazing[k] {
        Some(Hermite::new(g0, m0, g1, m1))
    } else {
        // The rates are computed for the events watched for grazing passes only.
        (f.max_index() < plan.verbatim).then(|| {
            let m = |b: &Block<N, 1>| {
                let mut ds = [[0.0; 1]; N];
                sys.derivative(&b.s, &mut ds);
                plan.dt * f.rate_with(|i| b.s[i][0], |i| ds[i][0])
            };
            Hermite::new(g0, m(start.0), g1, m(end))
        })
    };
    let ends = ((0.0, g0, *start.0), (1.0, g1, *end));
    if changed {
        let (theta, at) =
            locate::<S, U, N>(sys, stepper, fraction, f, start, cubic, ends.0, ends.1);
        return [
            Some(Crossing {
                theta,
                at,
                before: g0,
                after: g1,
            }),
            None,
        ];
    }
    let Some(cubic) = cubic.filter(|c| c.c.iter().all(|x| x.is_finite())) else {
        return [None, None];
    };
    let Some(theta) = cubic.opposite_extremum() else {
        return [None, None];
    };
    let at = substep_from::<S, U, N>(sys, stepper, fraction, start, theta);
    let mut y = [0.0; N];
    sys.to_public(&at.lane(0), &mut y);
    let g = f.eval(&y);
    if !(g * g0 <= 0.0) {
        // The curve dipped; the method's own trajectory did not (or is not finite).
        return [None, None];
    }
    if g == 0.0 {
        // Touching zero at the extremum: one crossing into zero, none out of it.
        return [
            Some(Crossing {
                theta,
                at,
                before: g0,
                after: 0.0,
            }),
            None,
        ];
    }
    let middle = (theta, g, at);
    let (t1, at1) = locate::<S, U, N>(
        sys,
        stepper,
        fraction,
        f,
        start,
        Some(cubic),
        ends.0,
        middle,
    );
    let (t2, at2) = locate::<S, U, N>(
        sys,
        stepper,
        fraction,
        f,
        start,
        Some(cubic),
        middle,
        ends.1,
    );
    [
        Some(Crossing {
            theta: t1,
            at: at1,
            before: g0,
            after: g,
        }),
        Some(Crossing {
            theta: t2,
            at: at2,
            before: g,
            after: g1,
        }),
    ]
}

/// Steps watched before the changes are looked at. A lane that changed sign is replayed
/// alone from the window's start, so a window costs a copy of the block at its start
/// (a few hundredths of a step per orbit at 8) and an event up to 7 replayed steps of
/// one lane; at 64, with the states of lanes about to cross kept instead, the watch was
/// half again a plain leapfrog step.
const WINDOW: u64 = 8;

/// Steps of a window of terminal apsides looked at once (`apsis_spacings`), except the
/// leapfrog's: a replay goes back half as far as from `WINDOW`'s, and a window's end
/// costs one look at r·v and a copy of the block. yoshida4's events, both apsides at
/// dt = P/1000: 3.06 ns per orbit-step at 8, 2.72 at 4, 3.31 at 2; the leapfrog's 2.35
/// at 8, 2.41 at 4 (before non-terminal ones were forecast, `run_forecast_apsides`).
const SPARSE_WINDOW: u64 = 4;

/// Runs `chunk` steps of the block (which started the chunk as `chunk_start`, after
/// `first_step` steps) in windows of `WINDOW` (`SPARSE_WINDOW` where looked at once;
/// non-terminal apsides far enough apart: `run_forecast_apsides`), watching the event
/// functions after each step, then replays alone each lane whose functions changed sign
/// in the window, from the window's start, locating its crossings in the steps that changed. Their events go
/// to `pending`; a lane that meets a terminal event stops there (unless a fault came
/// first in the chunk: then it stops at the fault) and is parked. Returns whether a lane
/// was parked. Inlined into the kernel, so that it is compiled for the kernel's vector
/// instructions.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn run_watched<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    plan: &EventPlan,
    bs: &mut BlockState<N, L>,
    rate: &mut [Lanes<L>; N],
    watch: &mut Watch<N, L>,
    chunk_start: &BlockState<N, L>,
    first_step: u64,
    chunk: u64,
    pending: &mut Vec<Found<N>>,
) -> bool {
    let mut parked = false;
    let mut done = 0;
    let spacing = apsis_spacings(sys, plan, bs);
    let sparse = spacing.as_ref().and_then(|s| sparse_window(s, plan.dt, bs));
    if let Some(segment) = sparse {
        if !plan.stops_orbits() {
            run_forecast_apsides::<S, U, N, L>(
                sys,
                stepper,
                plan,
                bs,
                rate,
                watch,
                chunk_start,
                (first_step, chunk),
                segment,
                pending,
            );
            return false;
        }
    }
    let sparse = sparse.is_some();
    let in_pass = watched_in_pass::<S, N>(stepper, plan, bs.monitor.is_some());
    let full_window = match stepper {
        Stepper::Splitting(c) if sparse && !c.is_leapfrog() => SPARSE_WINDOW,
        _ => WINDOW,
    };
    while done < chunk {
        let window = full_window.min(chunk - done);
        let at = first_step + done;
        // The chunk's start copy serves the first window.
        if done > 0 {
            watch.start.s = bs.block.s;
            if U::COMPENSATED {
                watch.start.comp = bs.block.comp;
            }
            // An engine is monitored from its start or never: unmonitored, the copy
            // stays None, and assigning the Option anew would copy its whole size.
            if let Some(m) = bs.monitor.as_deref() {
                watch.start.monitor = Some(*m);
            }
        }
        watch.changed = [0; L];
        // Each lane's r·v at the window's start, from which a flagged lane's step of
        // change is estimated (`band_of_change`).
        let window_start_values = if sparse { watch.previous[0] } else { [0.0; L] };
        match in_pass {
            _ if sparse => {
                run_steps::<S, U, N, L>(
                    sys,
                    stepper,
                    &mut bs.block,
                    rate,
                    bs.monitor.as_deref_mut(),
                    window,
                );
                let reported = stepper.reported::<S, U, N, L>(sys, &bs.block);
                let s = &reported.as_ref().unwrap_or(&bs.block).s;
                watch.observe(sys, plan, s, (1 << window) - 1);
            }
            Some(c) => steps_watched_in_pass::<S, U, N, L>(
                sys,
                plan,
                c,
                &mut bs.block,
                rate,
                watch,
                window,
            ),
            None => {
                for j in 0..window {
                    run_steps::<S, U, N, L>(
                        sys,
                        stepper,
                        &mut bs.block,
                        rate,
                        bs.monitor.as_deref_mut(),
                        1,
                    );
                    let reported = stepper.reported::<S, U, N, L>(sys, &bs.block);
                    let s = &reported.as_ref().unwrap_or(&bs.block).s;
                    watch.observe(sys, plan, s, 1 << j);
                }
            }
        }
        done += window;
        if watch.changed[..bs.lanes].iter().fold(0, |any, &m| any | m) == 0 {
            continue;
        }
        let mut stopped = false;
        for lane in 0..bs.lanes {
            let mask = watch.changed[lane];
            if mask == 0 || !bs.running(lane) {
                continue;
            }
            // The first window starts at the chunk's start copy; a plain update leaves
            // the compensation terms as they were.
            let (s, comp, monitor) = if done == window {
                let b = &chunk_start.block;
                (&b.s, &b.comp, chunk_start.monitor.as_deref())
            } else {
                let w = &watch.start;
                let comp = if U::COMPENSATED {
                    &w.comp
                } else {
                    &bs.block.comp
                };
                (&w.s, comp, w.monitor.as_ref())
            };
            let start = Start {
                step: at,
                state: std::array::from_fn(|k| s[k][lane]),
                comp: std::array::from_fn(|k| comp[k][lane]),
                monitor: monitor.map(|m| m.lane(lane)),
            };
            let looked_once = sparse.then(|| {
                let (g0, g1) = (window_start_values[lane], watch.previous[0][lane]);
                (g0, g1, window)
            });
            let replayed = replay_window::<S, U, N>(
                sys,
                stepper,
                plan,
                &start,
                (lane, mask),
                looked_once,
                pending,
                &mut watch.scratch,
            );
            let Replayed::Crossed(Some(event_stop)) = replayed else {
                continue;
            };
            // A fault earlier in the chunk (or in the event's own step) comes first.
            let steps_to_event = event_stop.step - first_step + 1;
            let fault = kernel::replay_lane::<S, U, N, L>(
                sys,
                stepper,
                chunk_start,
                lane,
                first_step,
                steps_to_event,
            );
            let stop = fault.unwrap_or(event_stop);
            drop_from(pending, lane, stop.step + u64::from(fault.is_none()));
            bs.set_stop(lane, Some(stop));
            kernel::park_lane(bs, lane);
            stopped = true;
        }
        if stopped {
            // The rate is a pure function of the coordinates: the other lanes' bits stay.
            *rate = initial_rate(sys, stepper, &mut bs.block);
            parked = true;
        }
    }
    parked
}

/// The non-terminal apsides of Kepler orbits at least `SPARSE_APSIDES` segments of
/// `segment` steps apart (`sparse_window`), watched by a forecast: each lane's next
/// apsis is expected where its orbit's mean anomaly next reaches 0 or π
/// (`SplitHamiltonian::apsis_times`), then the last two apsides' distance on; its
/// state is kept a step or so before (`keep_margin`), and r·v is looked at once a
/// segment. A lane whose r·v changed sign in a segment is replayed from its kept state
/// when that precedes the change, else from the segment's start, reached from the
/// chunk's. The steps run as they run without events, with a look at a few lanes' states
/// between them and at the block's once a segment; a leapfrog's stay carried, each look
/// giving a copy its closing kick. Windows of 8 steps, each with a copy of the block and
/// a replay from the window's start, cost the leapfrog both apsides at dt = P/1000
/// 2.0-2.3× the run without events.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn run_forecast_apsides<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    plan: &EventPlan,
    bs: &mut BlockState<N, L>,
    rate: &mut [Lanes<L>; N],
    watch: &mut Watch<N, L>,
    chunk_start: &BlockState<N, L>,
    (first_step, chunk): (u64, u64),
    segment: u64,
    pending: &mut Vec<Found<N>>,
) {
    let running: [bool; L] = std::array::from_fn(|l| l < bs.lanes && bs.running(l));
    let lane_start = |l: usize| Start {
        step: first_step,
        state: chunk_start.block.lane(l),
        comp: chunk_start.block.lane_comp(l),
        monitor: None,
    };
    let forecast = &mut watch.forecast;
    for l in (0..L).filter(|&l| running[l]) {
        if !(forecast.next[l] >= first_step as f64) {
            let (ahead, apart) = sys.apsis_times(&chunk_start.block.lane(l), plan.dt > 0.0);
            forecast.next[l] = first_step as f64 + ahead / plan.dt.abs();
            forecast.apart[l] = apart / plan.dt.abs();
            forecast.last[l] = f64::NAN;
        }
        forecast.schedule(l, first_step, chunk, 0);
        forecast.kept[l] = (forecast.keep_at[l] == 0).then(|| lane_start(l));
    }
    // The chunk's next look: a segment's end or a lane's keep step.
    let next_look = |forecast: &ApsisForecast<N, L>, j: u64| {
        let segment_end = (j / segment + 1) * segment;
        (0..L)
            .map(|l| forecast.keep_at[l])
            .filter(|&k| k > j)
            .fold(segment_end, u64::min)
    };
    let first_look = next_look(&watch.forecast, 0);
    // At the end of a segment, `j` steps into the chunk, the block's states as reported.
    let mut segment_end = |watch: &mut Watch<N, L>,
                           j: u64,
                           (s, comp): (&[Lanes<L>; N], &[Lanes<L>; N]),
                           seen: &[Lanes<L>; N]| {
        {
            let from = (j - 1) / segment * segment;
            let window_start_values = watch.previous[0];
            watch.changed = [0; L];
            watch.observe(sys, plan, seen, 1);
            // A lane kept for an apsis still to come is kept anew here, where the next
            // segment starts: its replay then needs no steps from an earlier segment.
            let forecast = &mut watch.forecast;
            for l in (0..L).filter(|&l| running[l] && watch.changed[l] == 0) {
                if forecast.kept[l].is_some_and(|k| k.step >= first_step + from) && j < chunk {
                    forecast.kept[l] = Some(Start {
                        step: first_step + j,
                        state: std::array::from_fn(|k| s[k][l]),
                        comp: std::array::from_fn(|k| comp[k][l]),
                        monitor: None,
                    });
                }
            }
            for l in (0..L).filter(|&l| running[l] && watch.changed[l] != 0) {
                let found = pending.len();
                let end = first_step + j;
                // No change between a state kept in the segment before and this one's
                // start: the one change is after it.
                let kept = watch.forecast.kept[l].filter(|k| k.step < end && end - k.step <= 64);
                let mut replayed = Replayed::Unchanged;
                if let Some(k) = kept {
                    let mask = u64::MAX >> (64 - (end - k.step));
                    replayed = replay_lane::<S, U, N>(
                        sys,
                        stepper,
                        plan,
                        &k,
                        (l, mask),
                        true,
                        pending,
                        &mut watch.scratch,
                    );
                }
                if let Replayed::Unchanged = replayed {
                    let start = advanced::<S, U, N>(sys, stepper, &lane_start(l), from);
                    let ends = (window_start_values[l], watch.previous[0][l], j - from);
                    replay_window::<S, U, N>(
                        sys,
                        stepper,
                        plan,
                        &start,
                        (l, u64::MAX >> (64 - (j - from))),
                        Some(ends),
                        pending,
                        &mut watch.scratch,
                    );
                }
                if let Some(f) = pending[found..].last() {
                    let forecast = &mut watch.forecast;
                    forecast.met(l, f.step as f64 + f.theta);
                    forecast.schedule(l, first_step, chunk, j);
                }
            }
        }
    };
    let ends_segment = |j: u64| j % segment == 0;
    match stepper {
        Stepper::Splitting(c) if c.is_leapfrog() && L > 1 && bs.monitor.is_none() => {
            let mut end = chunk_start.block;
            carried_leapfrog_looked_at::<S, U, N, L>(
                sys,
                c,
                &mut bs.block,
                rate,
                chunk,
                |_, _, _| {},
                first_look,
                // Inlined, so that it is compiled for the kernel's vector instructions (a
                // closure of its own is compiled for the baseline's: its look took 15 % of
                // the run).
                #[inline(always)]
                |j, b, rate, closing_kick| {
                    // A kept lane's closing kick on its own: the same bits as the block's.
                    let forecast = &mut watch.forecast;
                    for l in (0..L).filter(|&l| forecast.keep_at[l] == j) {
                        let mut lane = Block::<N, 1>::from_states(&[b.lane(l)]);
                        lane.set_lane(0, &b.lane(l), &b.lane_comp(l));
                        let mut lane_rate = [[0.0; 1]; N];
                        for k in 0..N {
                            lane_rate[k][0] = rate[k][l];
                        }
                        apply_kick::<S, U, N, 1>(&mut lane, &lane_rate, closing_kick);
                        forecast.kept[l] = Some(Start {
                            step: first_step + j,
                            state: lane.lane(0),
                            comp: lane.lane_comp(0),
                            monitor: None,
                        });
                    }
                    if ends_segment(j) {
                        end.s = b.s;
                        if U::COMPENSATED {
                            end.comp = b.comp;
                        }
                        apply_kick::<S, U, N, L>(&mut end, rate, closing_kick);
                        segment_end(watch, j, (&end.s, &end.comp), &end.s);
                    }
                    next_look(&watch.forecast, j)
                },
            );
        }
        _ => {
            let mut j = 0;
            let mut at = first_look;
            while j < chunk {
                let steps = at.min(chunk) - j;
                run_steps::<S, U, N, L>(
                    sys,
                    stepper,
                    &mut bs.block,
                    rate,
                    bs.monitor.as_deref_mut(),
                    steps,
                );
                j += steps;
                if j == chunk {
                    break;
                }
                // A lane is kept as the steps leave it; looked at as reported.
                let forecast = &mut watch.forecast;
                for l in (0..L).filter(|&l| forecast.keep_at[l] == j) {
                    forecast.kept[l] = Some(Start {
                        step: first_step + j,
                        state: bs.block.lane(l),
                        comp: bs.block.lane_comp(l),
                        monitor: None,
                    });
                }
                if ends_segment(j) {
                    let reported = stepper.reported::<S, U, N, L>(sys, &bs.block);
                    let seen = &reported.as_ref().unwrap_or(&bs.block).s;
                    segment_end(watch, j, (&bs.block.s, &bs.block.comp), seen);
                }
                at = next_look(&watch.forecast, j);
            }
        }
    }
    let reported = stepper.reported::<S, U, N, L>(sys, &bs.block);
    let seen = &reported.as_ref().unwrap_or(&bs.block).s;
    segment_end(watch, chunk, (&bs.block.s, &bs.block.comp), seen);
}

/// `start` after `steps` more steps, as a replay takes them.
fn advanced<S: SplitHamiltonian<N>, U: Update, const N: usize>(
    sys: &S,
    stepper: &Stepper,
    start: &Start<N>,
    steps: u64,
) -> Start<N> {
    if steps == 0 {
        return *start;
    }
    let mut b = Block::<N, 1>::from_states(&[start.state]);
    b.set_lane(0, &start.state, &start.comp);
    let mut rate = initial_rate(sys, stepper, &mut b);
    run_steps::<S, U, N, 1>(sys, stepper, &mut b, &mut rate, None, steps);
    Start {
        step: start.step + steps,
        state: b.lane(0),
        comp: b.lane_comp(0),
        monitor: None,
    }
}

/// Replays a flagged lane's window from `start` (`replay_lane`). Looked at once (the
/// function's values at the window's ends and its length in `looked_once`), the
/// window's one change of sign is first looked for in the steps those values point to;
/// the whole window only when it is not there (the replay is the same up to the step
/// that changes).
#[allow(clippy::too_many_arguments)]
fn replay_window<S: SplitHamiltonian<N>, U: Update, const N: usize>(
    sys: &S,
    stepper: &Stepper,
    plan: &EventPlan,
    start: &Start<N>,
    (lane, changed): (usize, u64),
    looked_once: Option<(f64, f64, u64)>,
    pending: &mut Vec<Found<N>>,
    scratch: &mut Scratch<N>,
) -> Replayed<N> {
    let sparse = looked_once.is_some();
    let mut replay = |mask| {
        replay_lane::<S, U, N>(
            sys,
            stepper,
            plan,
            start,
            (lane, mask),
            sparse,
            pending,
            scratch,
        )
    };
    match looked_once.and_then(|(g0, g1, window)| band_of_change(g0, g1, window)) {
        Some(band) => match replay(band) {
            Replayed::Unchanged => replay(changed),
            crossed => crossed,
        },
        None => replay(changed),
    }
}

/// Forgets `lane`'s pending events from step `step` on (after it stopped there).
pub fn drop_from<const N: usize>(pending: &mut Vec<Found<N>>, lane: usize, step: u64) {
    pending.retain(|f| f.lane != lane || f.step < step);
}

/// The steps of a window of `window` steps where a function going from `g0` at its
/// start to `g1` at its end (of opposite signs) most likely changes sign, as a mask:
/// the step its chord crosses zero in, and the neighbour nearer the crossing when that
/// is within half a step of their boundary. None when the values give no estimate.
fn band_of_change(g0: f64, g1: f64, window: u64) -> Option<u64> {
    let at = window as f64 * g0 / (g0 - g1);
    if !(at >= 0.0 && at <= window as f64) {
        return None;
    }
    let last = window - 1;
    let first = ((at - 0.5).floor().max(0.0) as u64).min(last);
    let end = ((at + 0.5).floor().max(0.0) as u64).min(last);
    Some((u64::MAX >> (63 - end)) & (u64::MAX << first))
}

/// What a lane's replay met.
enum Replayed<const N: usize> {
    /// No function changed sign in the steps looked at.
    Unchanged,
    /// Its events, recorded; its stop at the first terminal one.
    Crossed(Option<Stop<N>>),
}

/// One lane before a step: its state after `step` steps.
#[derive(Clone, Copy, Debug)]
struct Start<const N: usize> {
    step: u64,
    state: [f64; N],
    comp: [f64; N],
    monitor: Option<Monitor<1>>,
}

/// Replays one flagged lane from `start` through the steps set in `changed` (bit j:
/// the step after `start.step + j` steps; up to the first that changes sign when
/// `one_change`, each function changing at most once), records its events in `found`,
/// and returns whether a function changed sign in those steps, and its stop at its first
/// terminal event. The steps in between are taken without a look at the event
/// functions: each lane's arithmetic is the same alone and in its block.
fn replay_lane<S: SplitHamiltonian<N>, U: Update, const N: usize>(
    sys: &S,
    stepper: &Stepper,
    plan: &EventPlan,
    start: &Start<N>,
    (lane, mut changed): (usize, u64),
    one_change: bool,
    found: &mut Vec<Found<N>>,
    scratch: &mut Scratch<N>,
) -> Replayed<N> {
    let mut b = Block::<N, 1>::from_states(&[start.state]);
    b.set_lane(0, &start.state, &start.comp);
    let mut monitor = start.monitor;
    let mut rate = initial_rate(sys, stepper, &mut b);
    let Scratch {
        g_start,
        g_end,
        m_start,
        m_end,
        located,
        hits,
        fraction,
    } = scratch;
    // Events are found on the states as reported (a processed method's corrected ones).
    let reported = |b: &Block<N, 1>| stepper.reported::<S, U, N, 1>(sys, b).unwrap_or(*b);
    let mut replayed = 0;
    // The state after the last replayed step as reported, its values in `g_end` and
    // `m_end`: the next step's start when it follows at once.
    let mut last: Option<Block<N, 1>> = None;
    let mut crossed = false;
    while changed != 0 {
        let j = u64::from(changed.trailing_zeros());
        changed &= changed - 1;
        if j > replayed {
            run_steps::<S, U, N, 1>(
                sys,
                stepper,
                &mut b,
                &mut rate,
                monitor.as_mut(),
                j - replayed,
            );
            last = None;
        }
        let before = match last {
            Some(at) => {
                std::mem::swap(g_start, g_end);
                std::mem::swap(m_start, m_end);
                at
            }
            None => {
                let at = reported(&b);
                plan.values(sys, &at.lane(0), g_start);
                plan.rates(sys, &at.lane(0), m_start);
                at
            }
        };
        let (before_monitor, before_rate) = (monitor, rate);
        run_steps::<S, U, N, 1>(sys, stepper, &mut b, &mut rate, monitor.as_mut(), 1);
        replayed = j + 1;
        let after = reported(&b);
        plan.values(sys, &after.lane(0), g_end);
        plan.rates(sys, &after.lane(0), m_end);
        last = Some(after);
        let may_cross = (0..plan.functions.len()).any(|k| {
            let (g0, g1) = (g_start[k], g_end[k]);
            sign_changed(g0, g1) || (plan.grazing[k] && may_graze(g0, m_start[k], g1, m_end[k]))
        });
        if !may_cross {
            continue;
        }
        crossed = true;
        located.clear();
        located.resize(plan.functions.len(), None);
        hits.clear();
        for (e, spec) in plan.specs.iter().enumerate() {
            let k = plan.function_of[e];
            let crossings = located[k].get_or_insert_with(|| {
                crossings_in_step::<S, U, N>(
                    sys,
                    stepper,
                    plan,
                    k,
                    fraction,
                    (&before, &before_rate),
                    &after,
                    (g_start[k], g_end[k]),
                    (m_start[k], m_end[k]),
                )
            });
            for c in crossings.iter().flatten() {
                if spec.crossed(c.before, c.after) {
                    hits.push((c.theta, e, c.at));
                }
            }
        }
        if one_change && located.iter().flatten().any(|c| c[0].is_some()) {
            // The window's one change of sign: its later steps change none.
            changed = 0;
        }
        hits.sort_by(|x, y| x.0.total_cmp(&y.0));
        for &(theta, event, at) in hits.iter() {
            found.push(Found {
                lane,
                event,
                step: start.step + j,
                theta,
                state: at.lane(0),
            });
            if plan.specs[event].terminal {
                let mut m = before_monitor;
                if let Some(m) = m.as_mut() {
                    m.observe(sys, &at.s);
                }
                return Replayed::Crossed(Some(Stop {
                    fault: Fault::Event,
                    step: start.step + j,
                    state: at.lane(0),
                    comp: at.lane_comp(0),
                    max_energy_error: m.map_or(f64::NAN, |m| m.max_de[0]),
                    max_angular_momentum_error: m.map_or(f64::NAN, |m| m.max_dh[0]),
                }));
            }
        }
    }
    if crossed {
        Replayed::Crossed(None)
    } else {
        Replayed::Unchanged
    }
}

/// Writes the rows of the output points at `step` (the block's states are those after
/// `step` steps): a sub-step of each point's θ on a copy; NaN for stopped lanes.
pub fn write_points<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    plan: &EventPlan,
    bs: &BlockState<N, L>,
    step: u64,
    out: &mut [f64],
    rows_total: usize,
    dim: usize,
) {
    let first = plan.points.partition_point(|p| p.step < step);
    let mut reported = None;
    for p in plan.points[first..].iter().take_while(|p| p.step == step) {
        // A processed method's points are sub-steps from the corrected state.
        let mut b = *reported.get_or_insert_with(|| {
            stepper
                .reported::<S, U, N, L>(sys, &bs.block)
                .unwrap_or(bs.block)
        });
        if p.theta > 0.0 {
            substep::<S, U, N, L>(sys, stepper, &mut b, p.theta);
        }
        for lane in 0..bs.lanes {
            let at = (lane * rows_total + p.row) * dim;
            let dst = &mut out[at..at + dim];
            if bs.running(lane) {
                sys.to_public(&b.lane(lane), dst);
            } else {
                dst.fill(f64::NAN);
            }
        }
    }
}

/// The step of the first output point after `step`, if any.
pub fn next_point_after(plan: &EventPlan, step: u64) -> Option<u64> {
    let i = plan.points.partition_point(|p| p.step <= step);
    plan.points.get(i).map(|p| p.step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::Advance;
    use std::cell::Cell;
    use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};

    /// One exported event, for comparisons.
    #[derive(Clone, Debug, PartialEq)]
    struct EventRecord {
        orbit: usize,
        event: usize,
        t: f64,
        y: Vec<f64>,
    }

    fn records(table: EventTable) -> Vec<EventRecord> {
        let dim = table.y.len() / table.len().max(1);
        (0..table.len())
            .map(|i| EventRecord {
                orbit: table.orbit[i] as usize,
                event: table.event[i] as usize,
                t: table.t[i],
                y: table.y[i * dim..(i + 1) * dim].to_vec(),
            })
            .collect()
    }

    thread_local! {
        /// Sub-steps the locator took on this thread.
        pub(super) static SUBSTEPS: Cell<usize> = const { Cell::new(0) };
    }

    /// Whether engines look at the apsides after every step, never at a window's end
    /// only (`apsis_spacings`). Global, for the pool's threads: the tests that set it
    /// check that it changes nothing, so the others' results stay as they are.
    pub(super) static LOOK_EVERY_STEP: AtomicBool = AtomicBool::new(false);

    /// Steps added to where engines keep a lane's state before its forecast apsis
    /// (`ApsisForecast::schedule`): global like `LOOK_EVERY_STEP`, and changing nothing
    /// either.
    pub(super) static FORECAST_SHIFT: AtomicI64 = AtomicI64::new(0);

    /// The locator's cost per event, in sub-steps of the method: a lone orbit (run on
    /// the calling thread) at dt = P/1000, like the cost benchmark's.
    #[test]
    fn an_apsis_takes_at_most_three_sub_steps_from_the_hermite_estimate() {
        let spec = kepler();
        for (e, method, most) in [(0.5, "leapfrog", 3.0), (0.5, "yoshida4", 2.0)] {
            let rp: f64 = 1.0 - e;
            let y = [rp, 0.0, 0.0, 0.0, ((1.0 + e) / rp).sqrt(), 0.0];
            let dt = std::f64::consts::TAU / 1000.0;
            let mut engine = spec.engine(method, dt, true, false, &y).unwrap();
            engine
                .set_events(apsides(&spec, false), None, verbatim_components(&spec))
                .unwrap();
            SUBSTEPS.with(|c| c.set(0));
            engine.advance(Advance::steps(10_250)).unwrap();
            // About 20 apsides in 10.25 orbits (a coarse method's orbit precesses).
            let events = engine.take_events().len();
            assert!(
                (18..=22).contains(&events),
                "{method} e = {e}: {events} events"
            );
            let per_event = SUBSTEPS.with(|c| c.get()) as f64 / events as f64;
            eprintln!("{method}, e = {e}: {per_event} sub-steps per event");
            assert!(
                per_event <= most,
                "{method} e = {e}: {per_event} sub-steps per event"
            );
        }
    }

    fn kepler() -> SystemSpec {
        SystemSpec::parse(
            "Kepler",
            &[("gm".into(), 1.0), ("collision_radius".into(), 0.0)],
        )
        .unwrap()
    }

    /// Bound orbits of eccentricities 0.1 … 0.8 starting at pericentre, a = 1.
    fn orbits(n: usize) -> Vec<f64> {
        (0..n)
            .flat_map(|i| {
                let e = 0.1 + 0.7 * i as f64 / n as f64;
                let (rp, tilt) = (1.0 - e, 0.3 * i as f64);
                let vp = ((1.0 + e) / rp).sqrt();
                [rp, 0.0, 0.0, 0.0, vp * tilt.cos(), vp * tilt.sin()]
            })
            .collect()
    }

    fn apsides(spec: &SystemSpec, terminal: bool) -> Vec<EventSpec> {
        vec![
            EventSpec::parse(spec, "pericentre", 0, 0.0, 0, false).unwrap(),
            EventSpec::parse(spec, "apocentre", 0, 0.0, 0, terminal).unwrap(),
        ]
    }

    /// Runs `y` in engine calls of `calls` steps; (final states, events, statuses).
    fn run(
        method: &str,
        y: &[f64],
        calls: &[u64],
        threads: Option<usize>,
        events: Vec<EventSpec>,
    ) -> (Vec<f64>, Vec<EventRecord>, Vec<super::super::OrbitStatus>) {
        let spec = kepler();
        let mut e = spec.engine(method, 0.01, true, false, y).unwrap();
        e.set_events(events, None, verbatim_components(&spec))
            .unwrap();
        let mut records = Vec::new();
        for &steps in calls {
            e.advance(Advance::steps(steps).threads(threads)).unwrap();
            records.extend(super::tests::records(e.take_events()));
        }
        records.sort_by_key(|r| r.orbit);
        let mut out = vec![0.0; y.len()];
        e.states(&mut out);
        (out, records, e.statuses().unwrap())
    }

    #[test]
    fn events_never_change_the_run_and_are_the_same_in_batch_solo_and_any_chunking() {
        let y = orbits(37);
        let spec = kepler();
        for method in ["leapfrog", "yoshida4", "rk4"] {
            let (plain, none, _) = run(method, &y, &[1500], None, Vec::new());
            assert!(none.is_empty());
            let (with, events, _) = run(method, &y, &[1500], Some(2), apsides(&spec, false));
            assert_eq!(plain, with, "{method}: events changed the run");
            // 15 time units of orbits of period 2π from pericentre: apocentres at π and
            // 3π, pericentres at 2π and 4π (the start, at r·v = 0, is no crossing).
            assert_eq!(events.len(), 4 * 37, "{method}");
            let (_, chunked, _) = run(
                method,
                &y,
                &[1, 333, 7, 1159],
                Some(1),
                apsides(&spec, false),
            );
            assert_eq!(events, chunked, "{method}: chunking changed the events");
            for i in [0, 17, 36] {
                let (_, alone, _) = run(
                    method,
                    &y[6 * i..6 * i + 6],
                    &[1500],
                    None,
                    apsides(&spec, false),
                );
                let batch: Vec<_> = events.iter().filter(|r| r.orbit == i).collect();
                assert_eq!(alone.len(), batch.len(), "{method} orbit {i}");
                for (a, b) in alone.iter().zip(batch) {
                    assert_eq!(
                        (a.event, a.t, &a.y),
                        (b.event, b.t, &b.y),
                        "{method} orbit {i}"
                    );
                }
            }
        }
    }

    /// The apsides looked at once a window or a segment (`apsis_spacings`), with states
    /// kept where forecast or anywhere else, inside the method's passes at every step
    /// (unmonitored: `watched_in_pass`) and by a pass of their own after every step
    /// (monitored) are the same events, bit for bit, terminal ones and their stops
    /// included, plain and compensated, in any chunking of the run.
    #[test]
    fn apsides_seen_once_a_window_in_the_passes_or_after_each_step_are_the_same() {
        let spec = kepler();
        // Orbits from pericentre (r·v = 0 at the start) and from other phases.
        let mut y = orbits(41);
        for (i, lane) in y.chunks_mut(6).enumerate().filter(|(i, _)| i % 3 == 1) {
            let t = 0.37 * i as f64;
            let (c, s) = (t.cos(), t.sin());
            let (x0, z, vy) = (lane[0], lane[2], lane[4]);
            lane[..5].copy_from_slice(&[x0 * c, x0 * s, z, -vy * s, vy * c]);
        }
        let dt = std::f64::consts::TAU / 1000.0;
        for method in ["leapfrog", "yoshida4", "blanesmoan6"] {
            for compensated in [false, true] {
                for terminal in [false, true] {
                    let watched = |monitor: bool, every_step: bool, shift: i64, calls: &[u64]| {
                        LOOK_EVERY_STEP.store(every_step, Ordering::Relaxed);
                        FORECAST_SHIFT.store(shift, Ordering::Relaxed);
                        let mut e = spec.engine(method, dt, compensated, monitor, &y).unwrap();
                        e.set_events(apsides(&spec, terminal), None, verbatim_components(&spec))
                            .unwrap();
                        let mut found = Vec::new();
                        for &steps in calls {
                            e.advance(Advance::steps(steps)).unwrap();
                            found.extend(records(e.take_events()));
                        }
                        LOOK_EVERY_STEP.store(false, Ordering::Relaxed);
                        FORECAST_SHIFT.store(0, Ordering::Relaxed);
                        found.sort_by_key(|r| r.orbit);
                        let mut out = vec![0.0; y.len()];
                        e.states(&mut out);
                        (out, found, e.statuses().unwrap())
                    };
                    let what = format!("{method}, compensated {compensated}, terminal {terminal}");
                    let once_a_window = watched(false, false, 0, &[3, 1500, 1, 2001]);
                    assert!(
                        once_a_window.1.len() >= 41,
                        "{what}: {} events",
                        once_a_window.1.len()
                    );
                    // States kept too early, too late, or in the segment after.
                    for (monitor, every_step, shift, calls) in [
                        (false, true, 0, &[3, 1500, 1, 2001][..]),
                        (true, true, 0, &[3, 1500, 1, 2001]),
                        (true, false, 0, &[3505]),
                        (false, false, 0, &[700, 5, 2800]),
                        (false, false, -9, &[3505]),
                        (false, false, 2, &[3505]),
                        (true, false, 70, &[700, 5, 2800]),
                    ] {
                        assert_eq!(
                            once_a_window,
                            watched(monitor, every_step, shift, calls),
                            "{what}: monitor {monitor}, every step {every_step}, shift {shift}, \
                             calls {calls:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_window_looked_at_once_is_replayed_first_where_its_chord_crosses_zero() {
        // The chord's step, and its neighbour within half a step of the crossing.
        assert_eq!(band_of_change(1.0, -1.0, 8), Some(0b1_1000));
        assert_eq!(band_of_change(1.0, -3.0, 8), Some(0b110));
        assert_eq!(band_of_change(-1.0, 31.0, 8), Some(0b1));
        assert_eq!(band_of_change(-7.0, 1.0, 8), Some(0b1100_0000));
        // A zero at either end: the first or the last step.
        assert_eq!(band_of_change(0.0, 1.0, 8), Some(0b1));
        assert_eq!(band_of_change(1.0, 0.0, 8), Some(0b1000_0000));
        assert_eq!(band_of_change(1.0, 0.0, 64), Some(1 << 63));
        // No estimate: one sign, or not finite.
        assert_eq!(band_of_change(1.0, 2.0, 8), None);
        assert_eq!(band_of_change(f64::NAN, -1.0, 8), None);
        assert_eq!(band_of_change(0.0, 0.0, 8), None);
    }

    #[test]
    fn an_apsis_is_located_where_r_dot_v_vanishes_on_the_methods_sub_step() {
        let y = orbits(5);
        let (_, events, _) = run("yoshida8", &y, &[2000], None, apsides(&kepler(), false));
        for r in &events {
            let rv: f64 = (0..3).map(|i| r.y[i] * r.y[3 + i]).sum();
            let scale = (0..3).map(|i| r.y[i] * r.y[i]).sum::<f64>().sqrt()
                * (0..3).map(|i| r.y[3 + i] * r.y[3 + i]).sum::<f64>().sqrt();
            // |d(r·v)/dt| ≲ v² + GM/r = O(scale / (a few dt)): a θ-bracket of 1e-12 gives
            // r·v of order 1e-12 · dt · that rate.
            assert!(rv.abs() < 1e-11 * scale, "r·v = {rv} at t = {}", r.t);
        }
        // Alternating pericentre / apocentre for each orbit, times increasing.
        for i in 0..5 {
            let mine: Vec<_> = events.iter().filter(|r| r.orbit == i).collect();
            for w in mine.windows(2) {
                assert_ne!(w[0].event, w[1].event);
                assert!(w[1].t > w[0].t);
            }
        }
    }

    #[test]
    fn a_terminal_event_stops_its_orbit_there_and_the_others_run_on() {
        let y = orbits(3);
        let (states, events, statuses) =
            run("yoshida4", &y, &[400, 600], None, apsides(&kepler(), true));
        for (i, status) in statuses.iter().enumerate() {
            let (fault, step) = status.expect("every orbit reaches apocentre within 10 time units");
            assert_eq!(fault, Fault::Event);
            let last = events.iter().filter(|r| r.orbit == i).last().unwrap();
            assert_eq!(
                last.event, 1,
                "the orbit's last event is the terminal apocentre"
            );
            assert_eq!(
                &states[6 * i..6 * i + 6],
                &last.y[..],
                "final = the state at the event"
            );
            assert!(last.t >= step as f64 * 0.01 && last.t <= (step + 1) as f64 * 0.01);
        }
        // Without the terminal flag, the same first apocentres.
        let (_, free, _) = run("yoshida4", &y, &[1000], None, apsides(&kepler(), false));
        for i in 0..3 {
            let first = free.iter().find(|r| r.orbit == i && r.event == 1).unwrap();
            let stopped = events
                .iter()
                .find(|r| r.orbit == i && r.event == 1)
                .unwrap();
            assert_eq!(first, stopped);
        }
    }

    #[test]
    fn a_resumed_engine_finds_the_events_of_an_uninterrupted_one() {
        let y = orbits(9);
        let spec = kepler();
        let (_, whole, _) = run("yoshida6", &y, &[1200], None, apsides(&spec, false));
        let mut first = spec.engine("yoshida6", 0.01, true, false, &y).unwrap();
        first
            .set_events(apsides(&spec, false), None, verbatim_components(&spec))
            .unwrap();
        first.advance(Advance::steps(517)).unwrap();
        let mut events = records(first.take_events());
        let mut resumed = spec.engine("yoshida6", 0.01, true, false, &y).unwrap();
        resumed.restore(&first.snapshot().unwrap()).unwrap();
        resumed
            .set_events(apsides(&spec, false), None, verbatim_components(&spec))
            .unwrap();
        resumed.advance(Advance::steps(683)).unwrap();
        events.extend(records(resumed.take_events()));
        events.sort_by_key(|r| r.orbit);
        assert_eq!(events, whole);
    }

    fn run_with_dt(method: &str, y: &[f64], dt: f64, steps: u64) -> Vec<f64> {
        let mut e = kepler().engine(method, dt, true, false, y).unwrap();
        e.advance(Advance::steps(steps)).unwrap();
        let mut out = vec![0.0; y.len()];
        e.states(&mut out);
        out
    }

    #[test]
    fn output_times_are_sub_steps_from_the_step_before_and_leave_the_run_alone() {
        let y = orbits(4);
        let spec = kepler();
        let times = [0.0, 0.005, 0.01, 1.2345, 3.0, 3.0, 7.777, 10.0];
        let mut e = spec.engine("yoshida8", 0.01, true, false, &y).unwrap();
        e.set_output_times(&times).unwrap();
        let (n, k) = (4, times.len());
        let mut out = vec![0.0; n * k * 6];
        e.advance(
            Advance::steps(600)
                .threads(Some(2))
                .saving(0, &mut out, k, 0),
        )
        .unwrap();
        e.advance(
            Advance::steps(400)
                .threads(Some(2))
                .saving(0, &mut out, k, 0),
        )
        .unwrap();
        let mut fin = vec![0.0; n * 6];
        e.states(&mut fin);
        let (plain, _, _) = run("yoshida8", &y, &[1000], None, Vec::new());
        assert_eq!(fin, plain);
        for i in 0..n {
            let r0 = std::array::from_fn(|j| y[6 * i + j]);
            let v0 = std::array::from_fn(|j| y[6 * i + 3 + j]);
            for (row, &t) in times.iter().enumerate() {
                let (r, v) = crate::analytic::universal::propagate(1.0, r0, v0, t).unwrap();
                let exact: Vec<f64> = r.iter().chain(v.iter()).copied().collect();
                let got = &out[(i * k + row) * 6..(i * k + row + 1) * 6];
                for j in 0..6 {
                    assert!(
                        (got[j] - exact[j]).abs() < 1e-9,
                        "orbit {i} t {t}: {got:?} vs {exact:?}"
                    );
                }
            }
            // Half a step from the start (halving is exact, so the coefficients are the
            // same): one step of dt/2.
            let half = run_with_dt("yoshida8", &y[6 * i..6 * i + 6], 0.005, 1);
            assert_eq!(&out[(i * k + 1) * 6..(i * k + 2) * 6], &half[..]);
            // At the start and on the grid: the run's own states.
            assert_eq!(&out[i * k * 6..i * k * 6 + 6], &y[6 * i..6 * i + 6]);
            assert_eq!(
                &out[(i * k + k - 1) * 6..(i * k + k) * 6],
                &fin[6 * i..6 * i + 6]
            );
        }
    }

    /// `verbatim_components` against each engine form's own `to_public`.
    #[test]
    fn verbatim_components_are_the_internal_slots_of_the_same_index() {
        use crate::systems::*;
        fn check<S: SplitHamiltonian<N>, const N: usize>(sys: S, y: &[f64], verbatim: usize) {
            let s = sys.from_public(y);
            let mut back = vec![0.0; S::PUBLIC_DIM];
            sys.to_public(&s, &mut back);
            for i in 0..verbatim {
                assert_eq!(s[i], y[i], "slot {i}");
                assert_eq!(back[i], y[i], "public {i}");
            }
        }
        let y: Vec<f64> = (0..13).map(|i| 0.37 + 0.11 * i as f64).collect();
        let spec = |name: &str, params: &[(&str, f64)]| {
            let p: Vec<(String, f64)> = params.iter().map(|(k, v)| (k.to_string(), *v)).collect();
            verbatim_components(&SystemSpec::parse(name, &p).unwrap())
        };
        let kepler = spec("Kepler", &[("gm", 1.0), ("collision_radius", 0.0)]);
        let newtonian = kepler::KeplerParams::new(1.0, None, 0.0);
        let relativistic = kepler::KeplerParams::new(1.0, Some(30.0), 0.0);
        check(Kepler(newtonian), &y[..6], kepler);
        check(KeplerRelativistic(relativistic), &y[..6], kepler);
        check(KeplerWisdomHolman(relativistic), &y[..6], kepler);
        check(KeplerLogH(newtonian), &y[..7], kepler);
        let two = spec(
            "TwoBody",
            &[
                ("m1", 1.0),
                ("m2", 2.0),
                ("G", 1.0),
                ("collision_radius", 0.0),
            ],
        );
        check(TwoBody::new(1.0, 2.0, 1.0), &y[..12], two);
        let pendulum = [("length", 1.0), ("g", 9.81), ("mass", 1.0)];
        check(
            SimplePendulum::new(1.0, 9.81, 1.0),
            &y[..2],
            spec("SimplePendulum", &pendulum),
        );
        check(
            RadialKepler::new(1.0, Some(30.0)),
            &y[..4],
            spec("RadialKepler", &[("gm", 1.0), ("c", 30.0)]),
        );
        assert_eq!(spec("SphericalPendulum", &pendulum), 0);
    }

    #[test]
    fn bad_events_and_times_are_refused() {
        let spec = kepler();
        let pendulum = SystemSpec::parse(
            "SimplePendulum",
            &[
                ("length".into(), 1.0),
                ("g".into(), 9.81),
                ("mass".into(), 1.0),
            ],
        )
        .unwrap();
        assert!(EventSpec::parse(&pendulum, "pericentre", 0, 0.0, 0, false).is_err());
        assert!(EventSpec::parse(&spec, "crossing", 6, 0.0, 0, false).is_err());
        assert!(EventSpec::parse(&spec, "crossing", 0, f64::NAN, 0, false).is_err());
        assert!(EventSpec::parse(&spec, "crossing", 0, 0.0, 2, false).is_err());
        assert!(EventSpec::parse(&spec, "perihelion", 0, 0.0, 0, false).is_err());
        let mut e = spec
            .engine("leapfrog", 0.1, true, false, &orbits(1))
            .unwrap();
        assert!(e.set_output_times(&[1.0, 0.5]).is_err());
        assert!(e.set_output_times(&[-1.0]).is_err());
        assert!(e.set_output_times(&[f64::INFINITY]).is_err());
    }
}
