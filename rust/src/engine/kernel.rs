//! The inner loop over one block: steps, the per-step monitor, fault detection with
//! exact replay, and saving. Everything `integrate`, `Simulation`, batches and the
//! benchmarks run ends up here.

use super::energy::{step_jumped, EnergyWatch};
use super::events::{self, EventPlan, Found, Watch};
use crate::integrators::processed::ScaledProcessor;
use crate::integrators::stepper::{rk4_step, splitting_step, splitting_steps, ScaledSplitting};
use crate::lanes::{Block, CacheAligned, Lanes, Update};
use crate::systems::{Fault, SplitHamiltonian};

/// Steps between fault checks. A lane that faults inside a chunk is replayed alone
/// from the chunk's start, one checked step at a time, so its stopping point is exact.
/// The checks cost a few steps' worth per lane: at 64 they were 2–4% of a plain Kepler
/// ensemble's kernel time. A replay, rare, costs at most this many steps of one lane.
pub const CHECK_INTERVAL: u64 = 256;

/// How one step is taken.
#[derive(Clone, Debug)]
pub enum Stepper {
    Splitting(ScaledSplitting),
    Rk4(f64),
}

impl Stepper {
    /// A processed method's corrector, if the method is one.
    #[inline(always)]
    pub fn processor(&self) -> Option<&ScaledProcessor> {
        match self {
            Stepper::Splitting(c) => c.processor.as_deref(),
            Stepper::Rk4(_) => None,
        }
    }

    /// The block's states as reported (a processed method's corrector applied, on a
    /// copy); None when they are reported as they are.
    #[inline(always)]
    pub fn reported<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
        &self,
        sys: &S,
        b: &Block<N, L>,
    ) -> Option<Block<N, L>> {
        self.processor().map(|p| p.reported::<S, U, N, L>(sys, b))
    }
}

/// An orbit that stopped early: where, why, and its last regular state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stop<const N: usize> {
    pub fault: Fault,
    /// Steps completed (since the engine started) before the faulting step.
    pub step: u64,
    pub state: [f64; N],
    pub comp: [f64; N],
    pub max_energy_error: f64,
    pub max_angular_momentum_error: f64,
}

/// Reference invariants and running maxima of each lane's errors.
#[derive(Clone, Copy, Debug)]
pub struct Monitor<const L: usize> {
    pub e0: Lanes<L>,
    pub h0: [Lanes<L>; 3],
    pub max_de: Lanes<L>,
    pub max_dh: Lanes<L>,
}

impl<const L: usize> Monitor<L> {
    pub fn new<S: SplitHamiltonian<N>, const N: usize>(sys: &S, b: &Block<N, L>) -> Self {
        Monitor {
            e0: sys.energy(&b.s),
            h0: sys.angular_momentum(&b.s),
            max_de: [0.0; L],
            max_dh: [0.0; L],
        }
    }

    #[inline(always)]
    pub(crate) fn observe<S: SplitHamiltonian<N>, const N: usize>(
        &mut self,
        sys: &S,
        s: &[Lanes<L>; N],
    ) {
        let e = sys.energy(s);
        for l in 0..L {
            let scale = if self.e0[l] == 0.0 {
                1.0
            } else {
                self.e0[l].abs()
            };
            self.max_de[l] = self.max_de[l].max((e[l] - self.e0[l]).abs() / scale);
        }
        if S::HAS_ANGULAR_MOMENTUM {
            let h = sys.angular_momentum(s);
            for l in 0..L {
                let d2 = (0..3)
                    .map(|i| (h[i][l] - self.h0[i][l]).powi(2))
                    .sum::<f64>();
                let n2 = (0..3).map(|i| self.h0[i][l].powi(2)).sum::<f64>();
                let scale = if n2 == 0.0 { 1.0 } else { n2.sqrt() };
                self.max_dh[l] = self.max_dh[l].max(d2.sqrt() / scale);
            }
        }
    }

    pub(crate) fn lane(&self, l: usize) -> Monitor<1> {
        Monitor {
            e0: [self.e0[l]],
            h0: [[self.h0[0][l]], [self.h0[1][l]], [self.h0[2][l]]],
            max_de: [self.max_de[l]],
            max_dh: [self.max_dh[l]],
        }
    }
}

/// One block's complete engine state.
#[derive(Clone, Debug)]
pub struct BlockState<const N: usize, const L: usize> {
    pub block: Block<N, L>,
    /// Boxed: inline it was a third of an unmonitored engine's memory (about 50 B per
    /// orbit), which every call faults in afresh.
    pub monitor: Option<Box<Monitor<L>>>,
    /// Stopped orbits, by lane: rare, so kept apart from the hot state.
    pub stops: Vec<(usize, Stop<N>)>,
    /// Lanes holding real orbits; the rest pad the block.
    pub lanes: usize,
    /// Events met since the engine's owner last took them, in the order of the run.
    pub found: Vec<Found<N>>,
}

impl<const N: usize, const L: usize> BlockState<N, L> {
    pub fn stop(&self, lane: usize) -> Option<&Stop<N>> {
        self.stops.iter().find(|(l, _)| *l == lane).map(|(_, s)| s)
    }

    pub fn running(&self, lane: usize) -> bool {
        self.stop(lane).is_none()
    }

    pub fn set_stop(&mut self, lane: usize, stop: Option<Stop<N>>) {
        self.stops.retain(|(l, _)| *l != lane);
        if let Some(s) = stop {
            self.stops.push((lane, s));
        }
    }
}

/// Where a block writes its saved states: `lanes` slabs of `rows_total × dim` values,
/// starting at row `row_offset` of each slab.
pub struct SaveTarget<'a> {
    pub out: &'a mut [f64],
    pub rows_total: usize,
    pub row_offset: usize,
    pub dim: usize,
}

#[inline(always)]
pub(crate) fn run_steps<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    b: &mut Block<N, L>,
    rate: &mut [Lanes<L>; N],
    mut monitor: Option<&mut Monitor<L>>,
    steps: u64,
) {
    // Unmonitored splitting steps take the register-resident path.
    if let (Stepper::Splitting(c), None) = (stepper, monitor.as_ref()) {
        return splitting_steps::<S, U, N, L>(sys, c, b, rate, steps);
    }
    for _ in 0..steps {
        match stepper {
            Stepper::Splitting(c) => splitting_step::<S, U, N, L>(sys, c, b, rate),
            Stepper::Rk4(h) => {
                rk4_step::<S, U, N, L>(sys, b, *h);
                // RK4 evaluates no kick rate, so `closest` would see no step at all and a
                // plunge through the collision radius between two fault checks would go
                // unnoticed; evaluate it (into the unused `rate`) at each step's end, as
                // the splittings do at theirs. The state's bits are untouched.
                sys.kick_rate(b, rate);
            }
        }
        // The monitor sees the states as reported.
        if let Some(m) = monitor.as_mut() {
            let reported = stepper.reported::<S, U, N, L>(sys, b);
            m.observe(sys, &reported.as_ref().unwrap_or(b).s);
        }
    }
}

pub(crate) fn initial_rate<S: SplitHamiltonian<N>, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    b: &mut Block<N, L>,
) -> [Lanes<L>; N] {
    let mut rate = [[0.0; L]; N];
    if matches!(stepper, Stepper::Splitting(_)) {
        sys.kick_rate(b, &mut rate);
    }
    rate
}

/// Why a lane that went from `start` to `end` must stop, if it must.
fn lane_fault<S: SplitHamiltonian<N>, const N: usize>(
    sys: &S,
    start: &[f64; N],
    end: &[f64; N],
    closest: f64,
) -> Option<Fault> {
    sys.fault(end, closest)
        .or_else(|| {
            sys.passed_through_singularity(start, end)
                .then_some(Fault::Collision)
        })
        .or_else(|| {
            // A radial orbit's only way to jump is through its centre: a collision.
            step_jumped(sys, start, end).then(|| {
                if sys.on_collision_course(start) {
                    Fault::Collision
                } else {
                    Fault::EnergyJump
                }
            })
        })
}

/// Replays one lane of a chunk step by step from its start and returns where it stops.
pub(crate) fn replay_lane<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    start: &BlockState<N, L>,
    lane: usize,
    steps_before: u64,
    chunk: u64,
) -> Option<Stop<N>> {
    let mut b = Block::<N, 1>::from_states(&[start.block.lane(lane)]);
    b.set_lane(0, &start.block.lane(lane), &start.block.lane_comp(lane));
    let mut monitor = start.monitor.as_ref().map(|m| m.lane(lane));
    let mut rate = initial_rate(sys, stepper, &mut b);
    for j in 0..chunk {
        let (prev, prev_comp, prev_monitor) = (b.lane(0), b.lane_comp(0), monitor);
        b.closest = [f64::INFINITY];
        run_steps::<S, U, N, 1>(sys, stepper, &mut b, &mut rate, monitor.as_mut(), 1);
        if let Some(fault) = lane_fault(sys, &prev, &b.lane(0), b.closest[0]) {
            return Some(Stop {
                fault,
                step: steps_before + j,
                state: prev,
                comp: prev_comp,
                max_energy_error: prev_monitor.map_or(f64::NAN, |m| m.max_de[0]),
                max_angular_momentum_error: prev_monitor.map_or(f64::NAN, |m| m.max_dh[0]),
            });
        }
    }
    None
}

/// A stopped lane keeps being computed with its block; give it a running neighbour's
/// state so that it carries regular numbers (no overflow or subnormal slow paths).
pub(crate) fn park_lane<const N: usize, const L: usize>(bs: &mut BlockState<N, L>, lane: usize) {
    if let Some(donor) = (0..bs.lanes).find(|&l| bs.running(l)) {
        let (s, c) = (bs.block.lane(donor), bs.block.lane_comp(donor));
        bs.block.set_lane(lane, &s, &c);
    }
}

fn save_rows<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    bs: &BlockState<N, L>,
    target: &mut SaveTarget<'_>,
    row: usize,
) {
    let dim = target.dim;
    let reported = stepper.reported::<S, U, N, L>(sys, &bs.block);
    let block = reported.as_ref().unwrap_or(&bs.block);
    for lane in 0..bs.lanes {
        let at = (lane * target.rows_total + target.row_offset + row) * dim;
        let dst = &mut target.out[at..at + dim];
        match bs.stop(lane) {
            None => sys.to_public(&block.lane(lane), dst),
            Some(_) => dst.fill(f64::NAN),
        }
    }
}

/// Advances one block by `steps`, saving after every `save_every`-th step of this call
/// (none when `save_every` is 0) and at the plan's output points met on the way (those
/// at the call's first and last step included), recording the plan's events.
/// `steps_before` is the engine's step count on entry.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn advance_block<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    bs: &mut BlockState<N, L>,
    steps_before: u64,
    steps: u64,
    save_every: u64,
    mut target: SaveTarget<'_>,
    plan: &EventPlan,
) {
    let mut rate = CacheAligned(initial_rate(sys, stepper, &mut bs.block));
    let mut energy = EnergyWatch::new(sys, &bs.block);
    let mut watch = Watch::new(
        sys,
        plan,
        stepper
            .reported::<S, U, N, L>(sys, &bs.block)
            .as_ref()
            .unwrap_or(&bs.block),
    );
    // Held apart while the block runs, so that the chunks' start copies do not copy it.
    let mut found = std::mem::take(&mut bs.found);
    let write_points = |bs: &BlockState<N, L>, target: &mut SaveTarget<'_>, step: u64| {
        let (rows_total, dim) = (target.rows_total, target.dim);
        events::write_points::<S, U, N, L>(
            sys, stepper, plan, bs, step, target.out, rows_total, dim,
        );
    };
    write_points(bs, &mut target, steps_before);
    let mut done = 0u64;
    let mut saved = 0usize;
    // Each chunk's events, final once its fault checks have passed; one buffer for all
    // chunks (`append` leaves it empty), so that a chunk with events allocates nothing.
    let mut pending = Vec::new();
    while done < steps {
        let to_save = if save_every > 0 {
            save_every - done % save_every
        } else {
            u64::MAX
        };
        let to_point = events::next_point_after(plan, steps_before + done)
            .map_or(u64::MAX, |p| p - (steps_before + done));
        let chunk = CHECK_INTERVAL.min(steps - done).min(to_save).min(to_point);
        let start = bs.clone();
        bs.block.closest = [f64::INFINITY; L];
        let mut parked = match watch.as_mut() {
            None => {
                run_steps::<S, U, N, L>(
                    sys,
                    stepper,
                    &mut bs.block,
                    &mut rate.0,
                    bs.monitor.as_deref_mut(),
                    chunk,
                );
                false
            }
            Some(w) => events::run_watched::<S, U, N, L>(
                sys,
                stepper,
                plan,
                bs,
                &mut rate.0,
                w,
                &start,
                steps_before + done,
                chunk,
                &mut pending,
            ),
        };
        let energy_end = EnergyWatch::new(sys, &bs.block);
        for lane in 0..bs.lanes {
            if bs.running(lane)
                && (sys
                    .fault(&bs.block.lane(lane), bs.block.closest[lane])
                    .is_some()
                    || sys.on_collision_course(&start.block.lane(lane))
                    || energy.suspect(&energy_end, lane))
            {
                let stop = replay_lane::<S, U, N, L>(
                    sys,
                    stepper,
                    &start,
                    lane,
                    steps_before + done,
                    chunk,
                );
                if let Some(s) = stop {
                    events::drop_from(&mut pending, lane, s.step);
                    bs.set_stop(lane, stop);
                    park_lane(bs, lane);
                    parked = true;
                }
            }
        }
        energy = energy_end;
        found.append(&mut pending);
        if parked {
            // The rate is a pure function of the coordinates: the other lanes' bits stay.
            rate = CacheAligned(initial_rate(sys, stepper, &mut bs.block));
            energy = EnergyWatch::new(sys, &bs.block);
        }
        done += chunk;
        if save_every > 0 && done % save_every == 0 {
            save_rows::<S, U, N, L>(sys, stepper, bs, &mut target, saved);
            saved += 1;
        }
        write_points(bs, &mut target, steps_before + done);
    }
    bs.found = found;
}

/// The block's public states now, as reported (stopped orbits at their last regular
/// state), into row `target.row_offset` of each lane's slab.
pub fn export_states<S: SplitHamiltonian<N>, U: Update, const N: usize, const L: usize>(
    sys: &S,
    stepper: &Stepper,
    bs: &BlockState<N, L>,
    target: SaveTarget<'_>,
) {
    let dim = target.dim;
    let reported = stepper.reported::<S, U, N, L>(sys, &bs.block);
    let block = reported.as_ref().unwrap_or(&bs.block);
    for lane in 0..bs.lanes {
        let state = match bs.stop(lane) {
            None => block.lane(lane),
            // A terminal event's state was located on reported states already.
            Some(stop) if stop.fault == Fault::Event => stop.state,
            Some(stop) => match stepper.processor() {
                None => stop.state,
                Some(p) => {
                    let mut b = Block::<N, 1>::from_states(&[stop.state]);
                    b.set_lane(0, &stop.state, &stop.comp);
                    p.reported::<S, U, N, 1>(sys, &b).lane(0)
                }
            },
        };
        let at = (lane * target.rows_total + target.row_offset) * dim;
        sys.to_public(&state, &mut target.out[at..at + dim]);
    }
}
