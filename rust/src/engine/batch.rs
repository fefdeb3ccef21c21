//! A batch of one system's states in blocks of `L` lanes: dispatches the blocks to the
//! thread pool and collects their states, statuses and monitors.

use super::events::{EventPlan, EventSpec, EventTable};
use super::kernel::{export_states, BlockState, Monitor, SaveTarget, Stepper};
use super::snapshot::{self, MonitorRecord, OrbitRecord};
use super::{pool, simd, validate, Advance, Engine, OrbitStatus, Settings};
use crate::error::{invalid, try_with_capacity, Error};
use crate::integrators::stepper::ScaledSplitting;
use crate::integrators::Scheme;
use crate::lanes::{Block, Compensated, Plain};
use crate::systems::SplitHamiltonian;

pub struct Batch<S: SplitHamiltonian<N>, const N: usize, const L: usize> {
    system: S,
    settings: Settings,
    stepper: Stepper,
    n: usize,
    blocks: Vec<BlockState<N, L>>,
    steps_done: u64,
    /// The events watched for and the chosen output times.
    plan: EventPlan,
}

impl<S: SplitHamiltonian<N>, const N: usize, const L: usize> Batch<S, N, L> {
    /// `y` holds `n` public states of `S::PUBLIC_DIM` values each, already validated.
    pub fn new(system: S, settings: Settings, y: &[f64]) -> Result<Self, Error> {
        let dim = S::PUBLIC_DIM;
        let n = y.len() / dim;
        let stepper = match &settings.scheme {
            Scheme::Splitting(s) => Stepper::Splitting(ScaledSplitting::new(s, settings.dt)),
            Scheme::Rk4 => Stepper::Rk4(settings.dt),
        };
        let mut blocks = spare::vec(n.div_ceil(L), "engine")?;
        // Block by block, so that no copy of the whole batch is held on the way.
        blocks.extend(y.chunks(L * dim).map(|rows| {
            let mut states = [[0.0; N]; L];
            let lanes = rows.len() / dim;
            for (state, row) in states.iter_mut().zip(rows.chunks_exact(dim)) {
                *state = system.from_public(row);
            }
            let mut block = Block::from_states(&states[..lanes]);
            // The monitor's references are the initial states as given; a processed
            // method's kernel then starts from z = π⁻¹(y).
            let monitor = settings
                .monitor
                .then(|| Box::new(Monitor::new(&system, &block)));
            if let Some(p) = stepper.processor() {
                let given = block;
                if settings.compensated {
                    p.pre::<S, Compensated, N, L>(&system, &mut block);
                } else {
                    p.pre::<S, Plain, N, L>(&system, &mut block);
                }
                // A state the inverse corrector cannot take (at a singularity, or
                // overflowing) starts as given: its first step stops it with its status.
                for l in 0..lanes {
                    if !block.lane(l).iter().all(|x| x.is_finite()) {
                        block.set_lane(l, &given.lane(l), &given.lane_comp(l));
                    }
                }
            }
            BlockState {
                monitor,
                block,
                stops: Vec::new(),
                lanes,
                found: Vec::new(),
            }
        }));
        Ok(Batch {
            plan: EventPlan::new(Vec::new(), settings.dt, dim, None, 0)
                .expect("no events is a valid plan"),
            system,
            settings,
            stepper,
            n,
            blocks,
            steps_done: 0,
        })
    }

    /// Every orbit's record, in batch order.
    fn records(&self) -> impl Iterator<Item = OrbitRecord<N>> + '_ {
        self.blocks.iter().flat_map(|bs| {
            (0..bs.lanes).map(move |lane| OrbitRecord {
                state: bs.block.lane(lane),
                comp: bs.block.lane_comp(lane),
                stop: bs.stop(lane).copied(),
                monitor: bs.monitor.as_deref().map_or(MonitorRecord::default(), |m| {
                    MonitorRecord {
                        e0: m.e0[lane],
                        h0: [m.h0[0][lane], m.h0[1][lane], m.h0[2][lane]],
                        max_de: m.max_de[lane],
                        max_dh: m.max_dh[lane],
                    }
                }),
            })
        })
    }
}

impl<S: SplitHamiltonian<N>, const N: usize, const L: usize> Drop for Batch<S, N, L> {
    fn drop(&mut self) {
        spare::keep(std::mem::take(&mut self.blocks));
    }
}

/// The memory of the last engine dropped, kept for the next engine of the same size.
/// Calls on batches of one size (a sweep, a benchmark, `integrate` in a loop) would
/// otherwise each hand it back to the system at their end (glibc unmaps or trims a block
/// this large) and fault every page in again while building the next engine: for
/// `integrate` of 10^4 Kepler orbits and no steps, 83 ns per orbit against 160. One buffer is kept, of at most
/// `MAX_BYTES`, and given up as soon as an engine of another size is built.
mod spare {
    use std::alloc::Layout;
    use std::ptr::NonNull;
    use std::sync::Mutex;

    use crate::error::{try_with_capacity, Error};

    const MAX_BYTES: usize = 64 << 20;

    struct Buffer {
        ptr: NonNull<u8>,
        layout: Layout,
    }

    // SAFETY: the buffer is memory no value lives in, owned by the slot alone.
    unsafe impl Send for Buffer {}

    static SLOT: Mutex<Option<Buffer>> = Mutex::new(None);

    /// An empty Vec of capacity `cap`, in the kept buffer when it has that size.
    pub fn vec<T>(cap: usize, what: &str) -> Result<Vec<T>, Error> {
        let kept = SLOT.lock().ok().and_then(|mut slot| slot.take());
        if let Some(b) = kept {
            if std::mem::size_of::<T>() > 0 && Layout::array::<T>(cap).ok() == Some(b.layout) {
                // SAFETY: allocated by the global allocator with exactly the layout of
                // `cap` values of `T` (size and alignment), holding no value.
                return Ok(unsafe { Vec::from_raw_parts(b.ptr.as_ptr().cast::<T>(), 0, cap) });
            }
            // SAFETY: allocated by the global allocator with this layout, owned here.
            unsafe { std::alloc::dealloc(b.ptr.as_ptr(), b.layout) };
        }
        try_with_capacity(cap, what)
    }

    /// Keeps `v`'s memory for the next engine (its values are dropped now).
    pub fn keep<T>(mut v: Vec<T>) {
        v.clear();
        let Ok(layout) = Layout::array::<T>(v.capacity()) else {
            return;
        };
        if layout.size() == 0 || layout.size() > MAX_BYTES {
            return;
        }
        let Ok(mut slot) = SLOT.lock() else {
            return;
        };
        let mut v = std::mem::ManuallyDrop::new(v);
        let ptr = NonNull::new(v.as_mut_ptr().cast::<u8>()).expect("an allocated Vec's pointer");
        if let Some(old) = slot.replace(Buffer { ptr, layout }) {
            // SAFETY: allocated by the global allocator with this layout, owned here.
            unsafe { std::alloc::dealloc(old.ptr.as_ptr(), old.layout) };
        }
    }
}

/// Bytes of the blocks of a batch of `n` states, monitors counted (an unmonitored
/// engine holds less).
pub fn bytes<const N: usize, const L: usize>(n: usize) -> usize {
    n.div_ceil(L)
        .saturating_mul(std::mem::size_of::<BlockState<N, L>>() + std::mem::size_of::<Monitor<L>>())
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

    fn advance(&mut self, request: Advance<'_>) -> Result<(), Error> {
        let dim = S::PUBLIC_DIM;
        validate::request(&request, self.n, dim, self.steps_done)?;
        if self.plan.points.len() > request.rows_total {
            return Err(invalid(
                "advance: the output buffer has fewer rows than the chosen output times",
            ));
        }
        let Advance {
            steps,
            save_every,
            out,
            rows_total,
            row_offset,
            threads,
        } = request;
        let (sys, stepper, compensated) = (&self.system, &self.stepper, self.settings.compensated);
        let plan = &self.plan;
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
                    sys, stepper, bs, before, steps, save_every, target, plan,
                )
            } else {
                simd::advance::<S, Plain, N, L>(
                    sys, stepper, bs, before, steps, save_every, target, plan,
                )
            }
        };
        let slab = L * rows_total * dim;
        if self.blocks.len() == 1 {
            run(&mut self.blocks[0], out);
        } else if slab == 0 {
            pool::for_each_shared(threads, self.blocks.iter_mut(), |bs| run(bs, &mut []))?;
        } else {
            pool::for_each_shared(
                threads,
                self.blocks.iter_mut().zip(out.chunks_mut(slab)),
                |(bs, o)| run(bs, o),
            )?;
        }
        self.steps_done += steps;
        Ok(())
    }

    fn states_at(&self, out: &mut [f64], rows_total: usize, row: usize) {
        let dim = S::PUBLIC_DIM;
        for (bs, slab) in self.blocks.iter().zip(out.chunks_mut(L * rows_total * dim)) {
            let target = SaveTarget {
                out: slab,
                rows_total,
                row_offset: row,
                dim,
            };
            if self.settings.compensated {
                export_states::<S, Compensated, N, L>(&self.system, &self.stepper, bs, target);
            } else {
                export_states::<S, Plain, N, L>(&self.system, &self.stepper, bs, target);
            }
        }
    }

    fn statuses(&self) -> Result<Vec<OrbitStatus>, Error> {
        let mut v = try_with_capacity(self.n, "statuses")?;
        v.extend(
            self.blocks
                .iter()
                .flat_map(|bs| (0..bs.lanes).map(|l| bs.stop(l).map(|s| (s.fault, s.step)))),
        );
        Ok(v)
    }

    fn monitor(&self) -> Result<Option<(Vec<f64>, Vec<f64>)>, Error> {
        if !self.settings.monitor {
            return Ok(None);
        }
        let (mut de, mut dh) = (
            try_with_capacity(self.n, "monitor")?,
            try_with_capacity(self.n, "monitor")?,
        );
        for bs in &self.blocks {
            let Some(m) = bs.monitor.as_ref() else {
                return Ok(None);
            };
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
        Ok(Some((de, dh)))
    }

    fn snapshot(&self) -> Result<Vec<f64>, Error> {
        snapshot::encode(self.steps_done, self.n, self.records())
    }

    fn restore(&mut self, data: &[f64]) -> Result<(), Error> {
        let (steps_done, records) = snapshot::decode::<N>(data, self.n)?;
        let mut records = records.into_iter();
        for bs in &mut self.blocks {
            for (lane, r) in (0..bs.lanes).zip(records.by_ref()) {
                bs.block.set_lane(lane, &r.state, &r.comp);
                bs.set_stop(lane, r.stop);
                if let Some(m) = bs.monitor.as_mut() {
                    let MonitorRecord {
                        e0,
                        h0,
                        max_de,
                        max_dh,
                    } = r.monitor;
                    m.e0[lane] = e0;
                    for i in 0..3 {
                        m.h0[i][lane] = h0[i];
                    }
                    m.max_de[lane] = max_de;
                    m.max_dh[lane] = max_dh;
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
        self.steps_done = steps_done;
        Ok(())
    }

    fn set_events(
        &mut self,
        specs: Vec<EventSpec>,
        time_slot: Option<usize>,
        verbatim: usize,
    ) -> Result<(), Error> {
        let points = std::mem::take(&mut self.plan.points);
        let verbatim = verbatim.min(N);
        self.plan = EventPlan::new(specs, self.settings.dt, S::PUBLIC_DIM, time_slot, verbatim)?;
        self.plan.points = points;
        Ok(())
    }

    fn set_output_times(&mut self, times: &[f64]) -> Result<(), Error> {
        self.plan.set_times(times)
    }

    fn take_events(&mut self) -> EventTable {
        let (sys, plan) = (&self.system, &self.plan);
        let total = self.blocks.iter().map(|bs| bs.found.len()).sum();
        let mut table = EventTable::with_capacity(total, S::PUBLIC_DIM);
        let mut order = Vec::new();
        for (i, bs) in self.blocks.iter_mut().enumerate() {
            // Found stretch by stretch: by lane (a counting sort, stable: each lane's
            // events stay in the order of the run), exported in that order.
            let mut next = [0usize; L];
            for f in &bs.found {
                next[f.lane] += 1;
            }
            let mut at = 0;
            for n in next.iter_mut() {
                (*n, at) = (at, at + *n);
            }
            order.resize(bs.found.len(), 0);
            for (k, f) in bs.found.iter().enumerate() {
                order[next[f.lane]] = k;
                next[f.lane] += 1;
            }
            for &k in &order {
                bs.found[k].export_into(sys, plan, i * L, &mut table);
            }
            // Emptied, not dropped: the next call's events reuse the memory.
            bs.found.clear();
        }
        table
    }
}
