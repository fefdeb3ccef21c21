//! A batch of one system's states in blocks of `L` lanes: dispatches the blocks to the
//! thread pool and collects their states, statuses and monitors.

use rayon::prelude::*;

use super::kernel::{export_states, BlockState, Monitor, SaveTarget, Stepper};
use super::snapshot::{self, MonitorRecord, OrbitRecord};
use super::{pool, simd, validate, Advance, Engine, OrbitStatus, Settings};
use crate::error::Error;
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

    /// Every orbit's record, in batch order.
    fn records(&self) -> impl ExactSizeIterator<Item = OrbitRecord<N>> + '_ {
        let lanes = self
            .blocks
            .iter()
            .flat_map(|bs| (0..bs.lanes).map(move |lane| (bs, lane)));
        let records: Vec<_> = lanes
            .map(|(bs, lane)| OrbitRecord {
                state: bs.block.lane(lane),
                comp: bs.block.lane_comp(lane),
                stop: bs.stop(lane).copied(),
                monitor: bs
                    .monitor
                    .map_or(MonitorRecord::default(), |m| MonitorRecord {
                        e0: m.e0[lane],
                        h0: [m.h0[0][lane], m.h0[1][lane], m.h0[2][lane]],
                        max_de: m.max_de[lane],
                        max_dh: m.max_dh[lane],
                    }),
            })
            .collect();
        records.into_iter()
    }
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
        let Advance {
            steps,
            save_every,
            out,
            rows_total,
            row_offset,
            threads,
        } = request;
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
        snapshot::encode(self.steps_done, self.records())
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
}
