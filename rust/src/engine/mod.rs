//! The batch engine: many independent states in blocks of `LANES`, advanced in parallel
//! on a thread pool. A lone state runs in a block of one, which takes the same
//! arithmetic (lanes never interact), so a state's trajectory is bit-identical whatever
//! batch it rides in and whatever the thread count.
//!
//! The jobs, by file: this one is the interface (`Engine`, `Advance`, `build`);
//! `validate` checks inputs before work starts; `batch` dispatches blocks to threads and
//! collects their results; `snapshot` is the checkpoint format; `kernel` is the inner
//! loop over one block, `energy` its energy-jump check.

mod batch;
mod energy;
pub mod events;
pub mod kernel;
pub mod pool;
mod simd;
mod snapshot;
mod validate;

pub use simd::{level as simd_level, Level as SimdLevel};
pub use snapshot::SNAPSHOT_VERSION;

use crate::error::{invalid, Error};
use crate::integrators::Scheme;
use crate::systems::{Fault, SplitHamiltonian};
use batch::Batch;
use events::{EventSpec, EventTable};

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

/// One call of `Engine::advance`: how far, and where the saved states go.
#[derive(Debug)]
pub struct Advance<'a> {
    pub steps: u64,
    /// Save each orbit's state after every `save_every`-th step of this call; 0 saves
    /// nothing.
    pub save_every: u64,
    /// The saved states, laid out `(n, rows_total, dim)`, written from row `row_offset` on.
    pub out: &'a mut [f64],
    pub rows_total: usize,
    pub row_offset: usize,
    /// Threads to run on; None is the default (see `pool::default_threads`).
    pub threads: Option<usize>,
}

impl Advance<'static> {
    /// `steps` steps, saving nothing, on the default threads.
    pub fn steps(steps: u64) -> Self {
        Advance {
            steps,
            save_every: 0,
            out: &mut [],
            rows_total: 0,
            row_offset: 0,
            threads: None,
        }
    }
}

impl<'a> Advance<'a> {
    pub fn threads(self, threads: Option<usize>) -> Self {
        Advance { threads, ..self }
    }

    /// Saving after every `save_every`-th step into `out`, `(n, rows_total, dim)`, from
    /// row `row_offset` on.
    pub fn saving<'b>(
        self,
        save_every: u64,
        out: &'b mut [f64],
        rows_total: usize,
        row_offset: usize,
    ) -> Advance<'b> {
        Advance {
            steps: self.steps,
            save_every,
            out,
            rows_total,
            row_offset,
            threads: self.threads,
        }
    }

    /// Rows this call saves per orbit.
    pub fn rows(&self) -> u64 {
        self.steps.checked_div(self.save_every).unwrap_or(0)
    }
}

/// A batch being integrated, whatever its system: what the bindings hold.
pub trait Engine: Send + Sync {
    fn len(&self) -> usize;
    fn public_dim(&self) -> usize;
    fn steps_done(&self) -> u64;
    fn settings(&self) -> &Settings;
    /// Advances every orbit as `request` says.
    fn advance(&mut self, request: Advance<'_>) -> Result<(), Error>;
    /// The current public states, `(n, dim)`.
    fn states(&self, out: &mut [f64]) {
        self.states_at(out, 1, 0);
    }
    /// The current public states into row `row` of `out`, laid out `(n, rows_total, dim)`
    /// as `Advance::out` is: a run's first and last saved rows, with no copy in between.
    fn states_at(&self, out: &mut [f64], rows_total: usize, row: usize);
    fn statuses(&self) -> Result<Vec<OrbitStatus>, Error>;
    /// Per orbit (max relative energy error, max angular-momentum error), when monitored.
    #[allow(clippy::type_complexity)]
    fn monitor(&self) -> Result<Option<(Vec<f64>, Vec<f64>)>, Error>;
    /// Everything needed to resume bit for bit, as plain numbers (see `snapshot`).
    fn snapshot(&self) -> Result<Vec<f64>, Error>;
    /// Restores what `snapshot` gave (of an engine built with the same settings).
    fn restore(&mut self, data: &[f64]) -> Result<(), Error>;
    /// The events to watch for from now on; `time_slot` is the public slot of the
    /// physical time of a time-transformed method (event times are read from it).
    /// `verbatim`: leading public components kept verbatim as internal slots
    /// (`events::verbatim_components`), which the kernel reads straight from the lanes.
    fn set_events(
        &mut self,
        specs: Vec<EventSpec>,
        time_slot: Option<usize>,
        verbatim: usize,
    ) -> Result<(), Error>;
    /// Chosen output times: each `advance` writes row i of `out` when it passes time i
    /// (the sub-step from the step before it, on a copy); `save_every` rows are then off.
    fn set_output_times(&mut self, times: &[f64]) -> Result<(), Error>;
    /// The events met since the last call, by orbit, each orbit's in the order met.
    fn take_events(&mut self) -> EventTable;
}

/// A batch of `S` states, in blocks of one for a lone state and of `LANES` otherwise.
pub fn build<S: SplitHamiltonian<N>, const N: usize>(
    system: S,
    settings: Settings,
    y: &[f64],
) -> Result<Box<dyn Engine>, Error> {
    validate::states(&system, y)?;
    validate::dt(settings.dt)?;
    if settings.scheme.uses_force_gradient() && !S::FORCE_GRADIENT {
        return Err(invalid(format!(
            "method: {} needs the force gradient, which this system does not provide",
            settings.scheme.name()
        )));
    }
    Ok(if y.len() == S::PUBLIC_DIM {
        Box::new(Batch::<S, N, 1>::new(system, settings, y)?)
    } else {
        Box::new(Batch::<S, N, LANES>::new(system, settings, y)?)
    })
}

/// Bytes the engine `build` makes for `n` states of an `N`-slot system holds while it
/// lives (its blocks; a snapshot takes `snapshot_bytes` more while it is taken).
pub fn engine_bytes<const N: usize>(n: usize) -> usize {
    if n == 1 {
        batch::bytes::<N, 1>(n)
    } else {
        batch::bytes::<N, LANES>(n)
    }
}

/// Bytes of the snapshot of `n` states of an `N`-slot system.
pub fn snapshot_bytes<const N: usize>(n: usize) -> usize {
    snapshot::len::<N>(n).saturating_mul(std::mem::size_of::<f64>())
}
