//! The batch engine: many independent states in blocks of `LANES`, advanced in parallel
//! on a thread pool. A lone state runs in a block of one, which takes the same
//! arithmetic (lanes never interact), so a state's trajectory is bit-identical whatever
//! batch it rides in and whatever the thread count.

pub mod kernel;
pub mod pool;
mod simd;

pub use simd::{level as simd_level, Level as SimdLevel};

use rayon::prelude::*;

use crate::error::{invalid, Error};
use crate::integrators::stepper::ScaledSplitting;
use crate::integrators::Scheme;
use crate::lanes::{Block, Compensated, Plain};
use crate::systems::{Fault, SplitHamiltonian};
use kernel::{export_states, BlockState, Monitor, SaveTarget, Stepper, Stop};

/// Block width of a batch: a multiple of every x86-64 vector width in f64.
pub const LANES: usize = 32;

/// How a run integrates, fixed when the engine is built.
#[derive(Clone, Debug)]
pub struct Settings {
    pub scheme: Scheme,
    pub dt: f64,
    /// Compensated (Kahan) summation in every state update.
    pub compensated: bool,
    /// Track each orbit's running maximum of its energy and angular-momentum errors.
    pub monitor: bool,
}

/// Per orbit: `None` while it runs, else why it stopped and after how many steps.
pub type OrbitStatus = Option<(Fault, u64)>;

/// A batch being integrated, whatever its system: what the bindings hold.
pub trait Engine: Send + Sync {
    fn len(&self) -> usize;
    fn public_dim(&self) -> usize;
    fn steps_done(&self) -> u64;
    fn settings(&self) -> &Settings;
    /// Advances every orbit by `steps`, saving each orbit's state after every
    /// `save_every`-th step of this call into `out`, laid out `(n, rows_total, dim)`,
    /// from row `row_offset` on. `save_every == 0` saves nothing.
    fn advance(
        &mut self,
        steps: u64,
        save_every: u64,
        out: &mut [f64],
        rows_total: usize,
        row_offset: usize,
        threads: Option<usize>,
    ) -> Result<(), Error>;
    /// The current public states, `(n, dim)`.
    fn states(&self, out: &mut [f64]);
    fn statuses(&self) -> Vec<OrbitStatus>;
    /// Per orbit (max relative energy error, max angular-momentum error), when monitored.
    fn monitor(&self) -> Option<(Vec<f64>, Vec<f64>)>;
    /// Everything needed to resume bit for bit, as plain numbers.
    fn snapshot(&self) -> Vec<f64>;
    /// Restores what `snapshot` gave (of an engine built with the same settings).
    fn restore(&mut self, data: &[f64]) -> Result<(), Error>;
}

pub struct Batch<S: SplitHamiltonian<N>, const N: usize, const L: usize> {
    system: S,
    settings: Settings,
    stepper: Stepper,
    n: usize,
    blocks: Vec<BlockState<N, L>>,
    steps_done: u64,
}

impl<S: SplitHamiltonian<N>, const N: usize, const L: usize> Batch<S, N, L> {
    /// `y` holds `n` public states of `S::PUBLIC_DIM` values each, already validated.
    pub fn new(system: S, settings: Settings, y: &[f64]) -> Self {
        let dim = S::PUBLIC_DIM;
        let states: Vec<[f64; N]> = y
            .chunks_exact(dim)
            .map(|row| system.from_public(row))
            .collect();
        let stepper = match &settings.scheme {
            Scheme::Splitting(s) => Stepper::Splitting(ScaledSplitting::new(s, settings.dt)),
            Scheme::Rk4 => Stepper::Rk4(settings.dt),
        };
        let blocks = states
            .chunks(L)
            .map(|chunk| {
                let block = Block::from_states(chunk);
                BlockState {
                    monitor: settings.monitor.then(|| Monitor::new(&system, &block)),
                    block,
                    stops: Vec::new(),
                    lanes: chunk.len(),
                }
            })
            .collect();
        Batch {
            system,
            settings,
            stepper,
            n: states.len(),
            blocks,
            steps_done: 0,
        }
    }

    /// Values per orbit in a snapshot: state, compensation, the stop record, monitor.
    const RECORD: usize = 2 * N + 4 + 2 * N + 6;
}

impl<S: SplitHamiltonian<N>, const N: usize, const L: usize> Engine for Batch<S, N, L> {
    fn len(&self) -> usize {
        self.n
    }

    fn public_dim(&self) -> usize {
        S::PUBLIC_DIM
    }

    fn steps_done(&self) -> u64 {
        self.steps_done
    }

    fn settings(&self) -> &Settings {
        &self.settings
    }

    fn advance(
        &mut self,
        steps: u64,
        save_every: u64,
        out: &mut [f64],
        rows_total: usize,
        row_offset: usize,
        threads: Option<usize>,
    ) -> Result<(), Error> {
        let dim = S::PUBLIC_DIM;
        let rows = if save_every == 0 {
            0
        } else {
            (steps / save_every) as usize
        };
        let fits = row_offset
            .checked_add(rows)
            .is_some_and(|end| end <= rows_total)
            && self
                .n
                .checked_mul(rows_total)
                .and_then(|v| v.checked_mul(dim))
                == Some(out.len());
        if !fits {
            return Err(invalid(
                "advance: the output buffer does not fit the saved states",
            ));
        }
        if self.steps_done.checked_add(steps).is_none() {
            return Err(invalid(format!(
                "steps: {} more steps would overflow the step count ({} done)",
                steps, self.steps_done
            )));
        }
        let (sys, stepper, compensated) = (&self.system, &self.stepper, self.settings.compensated);
        let before = self.steps_done;
        let run = |bs: &mut BlockState<N, L>, slab: &mut [f64]| {
            let target = SaveTarget {
                out: slab,
                rows_total,
                row_offset,
                dim,
            };
            if compensated {
                simd::advance::<S, Compensated, N, L>(
                    sys, stepper, bs, before, steps, save_every, target,
                )
            } else {
                simd::advance::<S, Plain, N, L>(sys, stepper, bs, before, steps, save_every, target)
            }
        };
        let slab = L * rows_total * dim;
        if self.blocks.len() == 1 {
            run(&mut self.blocks[0], out);
        } else {
            let pool = pool::pool(threads)?;
            let blocks = &mut self.blocks;
            pool.install(|| {
                if slab == 0 {
                    blocks.par_iter_mut().for_each(|bs| run(bs, &mut []));
                } else {
                    blocks
                        .par_iter_mut()
                        .zip(out.par_chunks_mut(slab))
                        .for_each(|(bs, o)| run(bs, o));
                }
            });
        }
        self.steps_done += steps;
        Ok(())
    }

    fn states(&self, out: &mut [f64]) {
        let dim = S::PUBLIC_DIM;
        for (bs, o) in self.blocks.iter().zip(out.chunks_mut(L * dim)) {
            export_states(&self.system, bs, o, dim);
        }
    }

    fn statuses(&self) -> Vec<OrbitStatus> {
        self.blocks
            .iter()
            .flat_map(|bs| (0..bs.lanes).map(|l| bs.stop(l).map(|s| (s.fault, s.step))))
            .collect()
    }

    fn monitor(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        if !self.settings.monitor {
            return None;
        }
        let (mut de, mut dh) = (Vec::with_capacity(self.n), Vec::with_capacity(self.n));
        for bs in &self.blocks {
            let m = bs.monitor.as_ref()?;
            for lane in 0..bs.lanes {
                match bs.stop(lane) {
                    None => {
                        de.push(m.max_de[lane]);
                        dh.push(m.max_dh[lane]);
                    }
                    Some(stop) => {
                        de.push(stop.max_energy_error);
                        dh.push(stop.max_angular_momentum_error);
                    }
                }
            }
        }
        Some((de, dh))
    }

    fn snapshot(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(1 + self.n * Self::RECORD);
        v.push(f64::from_bits(self.steps_done));
        for bs in &self.blocks {
            for lane in 0..bs.lanes {
                v.extend(bs.block.lane(lane));
                v.extend(bs.block.lane_comp(lane));
                match bs.stop(lane) {
                    None => v.extend(std::iter::repeat_n(0.0, 4 + 2 * N)),
                    Some(s) => {
                        v.push(fault_code(s.fault));
                        v.push(f64::from_bits(s.step));
                        v.push(s.max_energy_error);
                        v.push(s.max_angular_momentum_error);
                        v.extend(s.state);
                        v.extend(s.comp);
                    }
                }
                let m = bs.monitor.unwrap_or(Monitor {
                    e0: [0.0; L],
                    h0: [[0.0; L]; 3],
                    max_de: [0.0; L],
                    max_dh: [0.0; L],
                });
                v.extend([m.e0[lane], m.h0[0][lane], m.h0[1][lane], m.h0[2][lane]]);
                v.extend([m.max_de[lane], m.max_dh[lane]]);
            }
        }
        v
    }

    fn restore(&mut self, data: &[f64]) -> Result<(), Error> {
        if data.len() != 1 + self.n * Self::RECORD {
            return Err(Error::CorruptState(format!(
                "engine state: expected {} values for {} orbits, found {}",
                1 + self.n * Self::RECORD,
                self.n,
                data.len()
            )));
        }
        let mut records = data[1..].chunks_exact(Self::RECORD);
        for bs in &mut self.blocks {
            for lane in 0..bs.lanes {
                let r = records.next().expect("length checked above");
                let arr = |o: usize| -> [f64; N] { std::array::from_fn(|k| r[o + k]) };
                bs.block.set_lane(lane, &arr(0), &arr(N));
                let t = 2 * N;
                let stop = match r[t] {
                    c if c == 0.0 => None,
                    c => Some(Stop {
                        fault: fault_from_code(c)?,
                        step: r[t + 1].to_bits(),
                        max_energy_error: r[t + 2],
                        max_angular_momentum_error: r[t + 3],
                        state: arr(t + 4),
                        comp: arr(t + 4 + N),
                    }),
                };
                bs.set_stop(lane, stop);
                let m0 = t + 4 + 2 * N;
                if let Some(m) = bs.monitor.as_mut() {
                    m.e0[lane] = r[m0];
                    for i in 0..3 {
                        m.h0[i][lane] = r[m0 + 1 + i];
                    }
                    m.max_de[lane] = r[m0 + 4];
                    m.max_dh[lane] = r[m0 + 5];
                }
            }
            // Padding lanes follow the last real one, as when the batch was built.
            let (s, c) = (
                bs.block.lane(bs.lanes - 1),
                bs.block.lane_comp(bs.lanes - 1),
            );
            for lane in bs.lanes..L {
                bs.block.set_lane(lane, &s, &c);
            }
        }
        self.steps_done = data[0].to_bits();
        Ok(())
    }
}

fn fault_code(f: Fault) -> f64 {
    match f {
        Fault::Collision => 1.0,
        Fault::NonFinite => 2.0,
    }
}

fn fault_from_code(c: f64) -> Result<Fault, Error> {
    match c {
        c if c == 1.0 => Ok(Fault::Collision),
        c if c == 2.0 => Ok(Fault::NonFinite),
        _ => Err(Error::CorruptState(format!(
            "engine state: unknown stop code {c}"
        ))),
    }
}

/// A batch of `S` states, in blocks of one for a lone state and of `LANES` otherwise.
pub fn build<S: SplitHamiltonian<N>, const N: usize>(
    system: S,
    settings: Settings,
    y: &[f64],
) -> Result<Box<dyn Engine>, Error> {
    let dim = S::PUBLIC_DIM;
    if y.is_empty() || y.len() % dim != 0 {
        return Err(invalid(format!(
            "y0: expected a non-empty batch of states of {dim} values"
        )));
    }
    if !y.iter().all(|v| v.is_finite()) {
        return Err(invalid("y0: every state value must be finite"));
    }
    // A finite state whose internal form overflows (e.g. h = r² φ̇ of a huge r), or
    // whose internal form has no public one (φ̇ = h/r² at r = 0), would start as NaN
    // and never be the "last regular state" a stopped orbit reports.
    let mut back = vec![0.0; dim];
    if let Some(i) = y.chunks_exact(dim).position(|row| {
        let s = system.from_public(row);
        system.to_public(&s, &mut back);
        crate::systems::non_finite(&s) || back.iter().any(|v| !v.is_finite())
    }) {
        return Err(invalid(format!(
            "y0: the state at flat index {i} cannot be integrated: in the system's internal \
             coordinates it overflows or is singular (values too large, or r = 0): {:?}",
            &y[i * dim..(i + 1) * dim]
        )));
    }
    if settings.scheme.uses_force_gradient() && !S::FORCE_GRADIENT {
        return Err(invalid(format!(
            "method: {} needs the force gradient, which this system does not provide",
            settings.scheme.name()
        )));
    }
    if !settings.dt.is_finite() || settings.dt == 0.0 {
        return Err(invalid(format!(
            "dt: must be finite and non-zero, got {}",
            settings.dt
        )));
    }
    Ok(if y.len() == dim {
        Box::new(Batch::<S, N, 1>::new(system, settings, y))
    } else {
        Box::new(Batch::<S, N, LANES>::new(system, settings, y))
    })
}
