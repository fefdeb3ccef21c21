//! The checkpoint format of an engine, as plain f64s: a header, then one record per
//! orbit in batch order. Version 2 (version 1 had no header but the step count):
//!
//! ```text
//! header: SNAPSHOT_VERSION, steps_done (the bits of a u64)
//! record: state[N], comp[N],                          the internal state, compensation
//!         stop code (0: running), stop step (u64 bits),
//!         stop max energy error, stop max angular-momentum error,
//!         stop state[N], stop comp[N],                the last regular state (0 if running)
//!         monitor e0, h0[3], max energy error, max angular-momentum error (0 if none)
//! ```

use super::kernel::Stop;
use crate::error::Error;
use crate::systems::Fault;

/// The layout's version, the first value of every snapshot; restore refuses others.
pub const SNAPSHOT_VERSION: f64 = 2.0;

/// Values before the first record.
const HEADER: usize = 2;

/// An orbit's monitor: reference invariants and running maxima (all zero unmonitored).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MonitorRecord {
    pub e0: f64,
    pub h0: [f64; 3],
    pub max_de: f64,
    pub max_dh: f64,
}

/// Everything the engine holds of one orbit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitRecord<const N: usize> {
    pub state: [f64; N],
    pub comp: [f64; N],
    pub stop: Option<Stop<N>>,
    pub monitor: MonitorRecord,
}

impl<const N: usize> OrbitRecord<N> {
    /// Values per record.
    pub const LEN: usize = 2 * N + (4 + 2 * N) + 6;

    fn write(&self, v: &mut Vec<f64>) {
        v.extend(self.state);
        v.extend(self.comp);
        match &self.stop {
            None => v.extend(std::iter::repeat_n(0.0, 4 + 2 * N)),
            Some(s) => {
                v.extend([
                    f64::from(s.fault.code()),
                    f64::from_bits(s.step),
                    s.max_energy_error,
                    s.max_angular_momentum_error,
                ]);
                v.extend(s.state);
                v.extend(s.comp);
            }
        }
        let m = &self.monitor;
        v.extend([m.e0, m.h0[0], m.h0[1], m.h0[2], m.max_de, m.max_dh]);
    }

    fn read(r: &[f64]) -> Result<Self, Error> {
        let mut at = 0;
        let mut take = |k: usize| {
            let part = &r[at..at + k];
            at += k;
            part
        };
        let array = |part: &[f64]| -> [f64; N] { std::array::from_fn(|k| part[k]) };
        let state = array(take(N));
        let comp = array(take(N));
        let [code, step, max_de, max_dh] = [take(1)[0], take(1)[0], take(1)[0], take(1)[0]];
        let (stop_state, stop_comp) = (array(take(N)), array(take(N)));
        let stop = if code == 0.0 {
            None
        } else {
            let fault = fault_of_code(code)?;
            Some(Stop {
                fault,
                step: step.to_bits(),
                max_energy_error: max_de,
                max_angular_momentum_error: max_dh,
                state: stop_state,
                comp: stop_comp,
            })
        };
        let m = take(6);
        Ok(OrbitRecord {
            state,
            comp,
            stop,
            monitor: MonitorRecord {
                e0: m[0],
                h0: [m[1], m[2], m[3]],
                max_de: m[4],
                max_dh: m[5],
            },
        })
    }
}

fn fault_of_code(code: f64) -> Result<Fault, Error> {
    let known = (1.0..=f64::from(u8::MAX)).contains(&code) && code.fract() == 0.0;
    known
        .then(|| Fault::from_code(code as u8))
        .flatten()
        .ok_or_else(|| Error::CorruptState(format!("engine state: unknown stop code {code}")))
}

/// The snapshot of an engine that has taken `steps_done` steps.
pub fn encode<const N: usize>(
    steps_done: u64,
    records: impl ExactSizeIterator<Item = OrbitRecord<N>>,
) -> Vec<f64> {
    let mut v = Vec::with_capacity(HEADER + records.len() * OrbitRecord::<N>::LEN);
    v.extend([SNAPSHOT_VERSION, f64::from_bits(steps_done)]);
    for r in records {
        r.write(&mut v);
    }
    v
}

/// The step count and the `n` records of a snapshot, or why it cannot be trusted.
pub fn decode<const N: usize>(data: &[f64], n: usize) -> Result<(u64, Vec<OrbitRecord<N>>), Error> {
    let expected = HEADER + n * OrbitRecord::<N>::LEN;
    if data.first() != Some(&SNAPSHOT_VERSION) {
        return Err(Error::CorruptState(format!(
            "engine state: not a snapshot of layout version {SNAPSHOT_VERSION} (first value {:?})",
            data.first()
        )));
    }
    if data.len() != expected {
        return Err(Error::CorruptState(format!(
            "engine state: expected {expected} values for {n} orbits, found {}",
            data.len()
        )));
    }
    let records = data[HEADER..]
        .chunks_exact(OrbitRecord::<N>::LEN)
        .map(OrbitRecord::read)
        .collect::<Result<_, _>>()?;
    Ok((data[1].to_bits(), records))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(stopped: bool) -> OrbitRecord<2> {
        OrbitRecord {
            state: [1.0, 2.0],
            comp: [1e-17, -1e-17],
            stop: stopped.then_some(Stop {
                fault: Fault::Collision,
                step: 12,
                state: [0.5, 0.25],
                comp: [0.0, 1e-18],
                max_energy_error: 1e-9,
                max_angular_momentum_error: 2e-9,
            }),
            monitor: MonitorRecord {
                e0: -0.5,
                h0: [0.0, 0.0, 1.0],
                max_de: 1e-10,
                max_dh: 0.0,
            },
        }
    }

    #[test]
    fn records_round_trip_and_other_versions_are_refused() {
        let records = [record(false), record(true)];
        let data = encode(u64::MAX - 3, records.iter().copied());
        assert_eq!(data.len(), 2 + 2 * OrbitRecord::<2>::LEN);
        let (steps, back) = decode::<2>(&data, 2).unwrap();
        assert_eq!((steps, &back[..]), (u64::MAX - 3, &records[..]));
        let mut old = data.clone();
        old[0] = 1.0;
        assert!(decode::<2>(&old, 2).is_err());
        assert!(decode::<2>(&data[..data.len() - 1], 2).is_err());
        let mut bad_code = data;
        bad_code[2 + OrbitRecord::<2>::LEN + 4] = 1.5;
        assert!(decode::<2>(&bad_code, 2).is_err());
    }
}
