//! The PyO3 layer: borrow numpy arrays, call the core with the GIL released, hand
//! arrays back. Validation with user-facing messages happens in the Python package
//! first; the core checks again, and its errors become Python exceptions here, in one
//! place (`to_py_err`).

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyFixedUnicode, PyReadonlyArray1, PyReadonlyArray2,
    PyReadwriteArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyMemoryError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::analytic::Propagated;
use crate::engine::events::EventSpec;
use crate::engine::{self, Advance, Engine};
use crate::error::{try_with_capacity, Error};
use crate::registry::{self, SystemSpec};
use crate::systems::Fault;

/// Parameters as Python passes them, by name; None leaves an optional one out.
type Params = Vec<(String, Option<f64>)>;

fn to_py_err(e: Error) -> PyErr {
    match e {
        Error::InvalidArgument(m) => PyValueError::new_err(m),
        Error::CorruptState(m) => PyValueError::new_err(m),
        Error::OutOfMemory(m) => PyMemoryError::new_err(m),
    }
}

/// A zeroed output buffer of `len` values, or MemoryError (never an allocation abort).
fn zeroed(len: Option<usize>, what: &str) -> PyResult<Vec<f64>> {
    let fail = || {
        PyMemoryError::new_err(format!(
            "{what}: cannot allocate the output ({len:?} values)"
        ))
    };
    let len = len.ok_or_else(fail)?;
    if len == 0 {
        return Ok(Vec::new());
    }
    let layout = std::alloc::Layout::array::<f64>(len).map_err(|_| fail())?;
    // Zeroed by the allocator (calloc): a large block comes as fresh zero pages, so the
    // output is not written twice (zeros, then the results).
    // SAFETY: the layout has a non-zero size.
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<f64>();
    if ptr.is_null() {
        return Err(fail());
    }
    // SAFETY: allocated by the global allocator with this layout, and len zeros are
    // valid f64 values.
    Ok(unsafe { Vec::from_raw_parts(ptr, len, len) })
}

/// The longest status name, in characters: the width of the names' NumPy dtype, the one
/// `np.array(STATUS_NAMES)` has.
const STATUS_WIDTH: usize = {
    let names = Fault::STATUS_NAMES;
    let (mut i, mut width) = (0, 0);
    while i < names.len() {
        if names[i].len() > width {
            width = names[i].len();
        }
        i += 1;
    }
    width
};

type StatusName = PyFixedUnicode<STATUS_WIDTH>;

/// Each status code's name as NumPy stores it (the names are ASCII).
fn status_names() -> Vec<StatusName> {
    Fault::STATUS_NAMES
        .iter()
        .map(|name| {
            let mut chars = [0; STATUS_WIDTH];
            for (c, b) in chars.iter_mut().zip(name.bytes()) {
                *c = u32::from(b);
            }
            PyFixedUnicode(chars)
        })
        .collect()
}

fn spec(system: &str, params: Params) -> PyResult<SystemSpec> {
    SystemSpec::parse(system, &params).map_err(to_py_err)
}

fn contiguous<'a, T>(r: Result<&'a [T], numpy::AsSliceError>, what: &str) -> PyResult<&'a [T]> {
    r.map_err(|_| PyValueError::new_err(format!("{what}: expected a C-contiguous array")))
}

/// A batch under integration, as `keplerfast.Simulation` holds it.
#[pyclass(module = "keplerfast._core", name = "Engine")]
struct PyEngine {
    inner: Box<dyn Engine>,
    spec: SystemSpec,
    /// The engine's state carries the physical time as its last value.
    time_transformed: bool,
}

#[pymethods]
impl PyEngine {
    #[new]
    #[pyo3(signature = (system, params, y0, dt, method, compensated, monitor))]
    fn new(
        py: Python<'_>,
        system: &str,
        params: Params,
        y0: PyReadonlyArray2<'_, f64>,
        dt: f64,
        method: &str,
        compensated: bool,
        monitor: bool,
    ) -> PyResult<Self> {
        let spec = spec(system, params)?;
        let y = contiguous(y0.as_slice(), "y0")?;
        let dim = spec.state_dim(method);
        if y0.shape()[1] != dim {
            return Err(PyValueError::new_err(format!(
                "y0: the last axis must have {} values, found {}",
                dim,
                y0.shape()[1]
            )));
        }
        let inner = py
            .detach(|| spec.engine(method, dt, compensated, monitor, y))
            .map_err(to_py_err)?;
        Ok(PyEngine {
            inner,
            time_transformed: dim != spec.public_dim(),
            spec,
        })
    }

    #[getter]
    fn len(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn dim(&self) -> usize {
        self.inner.public_dim()
    }

    #[getter]
    fn steps_done(&self) -> u64 {
        self.inner.steps_done()
    }

    /// Advance by `steps`, saving after every `save_every`-th step into `out[:, row_offset:]`.
    #[pyo3(signature = (steps, save_every, out, row_offset, threads=None))]
    fn advance(
        &mut self,
        py: Python<'_>,
        steps: u64,
        save_every: u64,
        mut out: PyReadwriteArrayDyn<'_, f64>,
        row_offset: usize,
        threads: Option<usize>,
    ) -> PyResult<()> {
        let shape = out.shape().to_vec();
        if shape.len() != 3 || shape[0] != self.inner.len() || shape[2] != self.inner.public_dim() {
            return Err(PyValueError::new_err("out: expected shape (n, rows, dim)"));
        }
        let rows_total = shape[1];
        let buf = out
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("out: expected a C-contiguous array"))?;
        let inner = &mut self.inner;
        py.detach(|| {
            inner.advance(
                Advance::steps(steps)
                    .saving(save_every, buf, rows_total, row_offset)
                    .threads(threads),
            )
        })
        .map_err(to_py_err)
    }

    /// The current states, `(n, dim)`.
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (n, dim) = (self.inner.len(), self.inner.public_dim());
        let mut v = zeroed(n.checked_mul(dim), "states")?;
        self.inner.states(&mut v);
        PyArray1::from_vec(py, v).reshape([n, dim])
    }

    /// The current states into row `row` of `out` `(n, rows, dim)`: a run's first and
    /// last saved rows, written in place.
    fn write_states(&self, mut out: PyReadwriteArrayDyn<'_, f64>, row: usize) -> PyResult<()> {
        let shape = out.shape().to_vec();
        if shape.len() != 3
            || shape[0] != self.inner.len()
            || shape[2] != self.inner.public_dim()
            || row >= shape[1]
        {
            return Err(PyValueError::new_err(
                "out: expected shape (n, rows, dim) with more than `row` rows",
            ));
        }
        let buf = out
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("out: expected a C-contiguous array"))?;
        self.inner.states_at(buf, shape[1], row);
        Ok(())
    }

    /// Per orbit: a status code (an index into `STATUS_NAMES`; 0 is "ok") and the steps
    /// it completed (`steps_done` while it runs).
    fn statuses<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray1<u8>>, Bound<'py, PyArray1<u64>>)> {
        let done = self.inner.steps_done();
        let statuses = self.inner.statuses().map_err(to_py_err)?;
        let mut codes = try_with_capacity(statuses.len(), "statuses").map_err(to_py_err)?;
        let mut steps = try_with_capacity(statuses.len(), "statuses").map_err(to_py_err)?;
        for s in statuses {
            let (code, step) = s.map_or((0, done), |(f, step)| (f.code(), step));
            codes.push(code);
            steps.push(step);
        }
        Ok((PyArray1::from_vec(py, codes), PyArray1::from_vec(py, steps)))
    }

    /// Per orbit, the name of its status code (`STATUS_NAMES[code]`), as the NumPy str
    /// array `np.array(STATUS_NAMES)[codes]` is, written here: gathering 44-byte strings
    /// in NumPy cost 20 ns per orbit.
    fn status_names<'py>(
        &self,
        py: Python<'py>,
        codes: PyReadonlyArray1<'py, u8>,
    ) -> PyResult<Bound<'py, PyArray1<StatusName>>> {
        let table = status_names();
        let codes = codes.as_array();
        let mut names = try_with_capacity(codes.len(), "statuses").map_err(to_py_err)?;
        for &c in codes {
            let name = table
                .get(usize::from(c))
                .ok_or_else(|| PyValueError::new_err(format!("codes: {c} is no status code")))?;
            names.push(*name);
        }
        Ok(PyArray1::from_vec(py, names))
    }

    /// Per orbit running maxima `(energy, angular momentum)`, or None when unmonitored.
    fn monitor<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)>> {
        Ok(self
            .inner
            .monitor()
            .map_err(to_py_err)?
            .map(|(e, h)| (PyArray1::from_vec(py, e), PyArray1::from_vec(py, h))))
    }

    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_vec(
            py,
            self.inner.snapshot().map_err(to_py_err)?,
        ))
    }

    fn restore(&mut self, data: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let d = contiguous(data.as_slice(), "snapshot")?;
        self.inner.restore(d).map_err(to_py_err)
    }

    /// Events to watch for: `(kind, index, value, direction, terminal)` each, kind one of
    /// "pericentre", "apocentre", "crossing" (index, value, direction used by crossings).
    fn set_events(&mut self, events: Vec<(String, usize, f64, i64, bool)>) -> PyResult<()> {
        let specs = events
            .iter()
            .map(|(kind, index, value, direction, terminal)| {
                EventSpec::parse(&self.spec, kind, *index, *value, *direction, *terminal)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(to_py_err)?;
        let time_slot = self.time_transformed.then(|| self.inner.public_dim() - 1);
        let verbatim = engine::events::verbatim_components(&self.spec);
        self.inner
            .set_events(specs, time_slot, verbatim)
            .map_err(to_py_err)
    }

    /// Chosen output times: `advance` writes row i of `out` (shape `(n, len(times), dim)`)
    /// when it passes `times[i]`.
    fn set_output_times(&mut self, times: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let t = contiguous(times.as_slice(), "t_eval")?;
        self.inner.set_output_times(t).map_err(to_py_err)
    }

    /// The events met since the last call: `(orbit (int64), event (int64), t, y (k, dim))`,
    /// by orbit, each orbit's in the order met.
    #[allow(clippy::type_complexity)]
    fn take_events<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
    )> {
        let table = self.inner.take_events();
        let (n, dim) = (table.len(), self.inner.public_dim());
        Ok((
            PyArray1::from_vec(py, table.orbit),
            PyArray1::from_vec(py, table.event),
            PyArray1::from_vec(py, table.t),
            PyArray1::from_vec(py, table.y).reshape([n, dim])?,
        ))
    }
}

/// Energy `(n,)`, angular momentum `(n, 3)` and energy budget `(n,)` of `n` states: the
/// budget is the sum of the energy's terms' magnitudes, the scale the engine's energy
/// checks compare a change with (infinite for a system without a singular centre).
#[pyfunction]
fn invariants<'py>(
    py: Python<'py>,
    system: &str,
    params: Params,
    y: PyReadonlyArray2<'py, f64>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
)> {
    let spec = spec(system, params)?;
    let n = y.shape()[0];
    if y.shape()[1] != spec.public_dim() {
        return Err(PyValueError::new_err(format!(
            "y: the last axis must have {} values, found {}",
            spec.public_dim(),
            y.shape()[1]
        )));
    }
    let ys = contiguous(y.as_slice(), "y")?;
    let (mut e, mut h, mut budget) = (
        zeroed(Some(n), "invariants")?,
        zeroed(n.checked_mul(3), "invariants")?,
        zeroed(Some(n), "invariants")?,
    );
    py.detach(|| spec.invariants(ys, &mut e, &mut h, &mut budget));
    Ok((
        PyArray1::from_vec(py, e),
        PyArray1::from_vec(py, h).reshape([n, 3])?,
        PyArray1::from_vec(py, budget),
    ))
}

/// The orbits, among those `ok`, whose energy changed between the states `start` and
/// `end` `(n, dim)` (any strides: rows of a run's output) by more than `fraction` of its
/// scale, |E0| but at least `floor` times the smaller energy budget of the two states:
/// how many, and the first of the worst with its relative change ((0, 0, 0.0) when
/// none). A system without an energy budget (no singular centre) has none. In rows of
/// `CHUNK` states at a time, through the engine's own invariants, so that no array of
/// the batch's size is made.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn energy_drift(
    py: Python<'_>,
    system: &str,
    params: Params,
    start: PyReadonlyArray2<'_, f64>,
    end: PyReadonlyArray2<'_, f64>,
    ok: PyReadonlyArray1<'_, bool>,
    fraction: f64,
    floor: f64,
) -> PyResult<(usize, usize, f64)> {
    const CHUNK: usize = 64;
    let spec = spec(system, params)?;
    let dim = spec.public_dim();
    let (start, end, ok) = (start.as_array(), end.as_array(), ok.as_array());
    let n = ok.len();
    if start.shape() != [n, dim] || end.shape() != [n, dim] {
        return Err(PyValueError::new_err(format!(
            "start, end, ok: expected (n, {dim}) states and n flags"
        )));
    }
    Ok(py.detach(|| {
        let mut rows = vec![0.0; 2 * CHUNK * dim];
        let mut e = [0.0; 2 * CHUNK];
        let mut h = vec![0.0; 2 * CHUNK * 3];
        let mut budget = [0.0; 2 * CHUNK];
        let (mut count, mut worst, mut worst_relative) = (0, 0, 0.0);
        for first in (0..n).step_by(CHUNK) {
            let m = CHUNK.min(n - first);
            // The chunk's start states, then its end states.
            for (i, row) in (first..first + m).enumerate() {
                for k in 0..dim {
                    rows[i * dim + k] = start[[row, k]];
                    rows[(m + i) * dim + k] = end[[row, k]];
                }
            }
            spec.invariants(
                &rows[..2 * m * dim],
                &mut e[..2 * m],
                &mut h[..2 * m * 3],
                &mut budget[..2 * m],
            );
            for i in 0..m {
                let (e0, e1) = (e[i], e[m + i]);
                let scale = e0.abs().max(floor * budget[i].min(budget[m + i]));
                let relative = (e1 - e0).abs() / scale;
                if ok[first + i] && relative > fraction {
                    count += 1;
                    if count == 1 || relative > worst_relative {
                        (worst, worst_relative) = (first + i, relative);
                    }
                }
            }
        }
        (count, worst, worst_relative)
    }))
}

/// The exact Kepler solution of `n` states `(n, 6)` at `k` times: `(n, k, 6)` and how
/// many states the solver failed on (their rows are NaN; so are those of states holding
/// a NaN), or `(None, index)` with the flat index of the first infinite value of a state
/// without NaN, found before any work.
#[pyfunction]
fn propagate_kepler<'py>(
    py: Python<'py>,
    gm: f64,
    y0: PyReadonlyArray2<'py, f64>,
    t: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Option<Bound<'py, numpy::PyArray3<f64>>>, usize)> {
    let (n, k) = (y0.shape()[0], t.shape()[0]);
    if y0.shape()[1] != 6 {
        return Err(PyValueError::new_err(
            "y0: the last axis must have 6 values",
        ));
    }
    let (ys, ts) = (
        contiguous(y0.as_slice(), "y0")?,
        contiguous(t.as_slice(), "t")?,
    );
    let len = n
        .checked_mul(k)
        .and_then(|nk| nk.checked_mul(6))
        .ok_or_else(|| PyMemoryError::new_err("propagate_kepler: the output is too large"))?;
    // Not zeroed: the core writes every value (zeroing it first took a memset per call).
    let mut out: Vec<f64> = try_with_capacity(len, "propagate_kepler").map_err(to_py_err)?;
    let found = py.detach(|| {
        crate::analytic::propagate_batch(gm, ys, ts, &mut out.spare_capacity_mut()[..len], None)
    });
    match found {
        Propagated::Done { failed } => {
            // SAFETY: `Done` means every one of the `len` values was written.
            unsafe { out.set_len(len) };
            Ok((
                Some(PyArray1::from_vec(py, out).reshape([n, k, 6])?),
                failed,
            ))
        }
        Propagated::Infinite { index } => Ok((None, index)),
    }
}

/// The lane solver's corrections for state `i` of `y0` `(n, 6)` over time `t[i]`, and
/// whether the scalar solver took the lane (see `analytic::solver_iterations`): the
/// benchmarks' iteration counts. Private to the benchmarks.
#[pyfunction]
fn kepler_solver_iterations<'py>(
    py: Python<'py>,
    gm: f64,
    y0: PyReadonlyArray2<'py, f64>,
    t: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<bool>>)> {
    if y0.shape()[1] != 6 || y0.shape()[0] != t.shape()[0] {
        return Err(PyValueError::new_err(
            "y0, t: expected (n, 6) states and n times",
        ));
    }
    let (ys, ts) = (
        contiguous(y0.as_slice(), "y0")?,
        contiguous(t.as_slice(), "t")?,
    );
    let counts = py.detach(|| crate::analytic::solver_iterations(gm, ys, ts));
    let (iterations, scalar): (Vec<u32>, Vec<bool>) = counts.into_iter().unzip();
    Ok((
        PyArray1::from_vec(py, iterations),
        PyArray1::from_vec(py, scalar),
    ))
}

/// The methods a system supports at these parameters, in the order users see them:
/// (name, order or None when exact for the system, time-transformed).
#[pyfunction]
fn methods(system: &str, params: Params) -> PyResult<Vec<(&'static str, Option<u32>, bool)>> {
    Ok(spec(system, params)?
        .method_infos()
        .into_iter()
        .map(|m| (m.name, m.order, m.time_transformed))
        .collect())
}

/// Raises ValueError, with the one copy of the message, unless every parameter is in
/// its domain (and every required one is given).
#[pyfunction]
fn check_params(system: &str, params: Params) -> PyResult<()> {
    registry::check_params(system, &params).map_err(to_py_err)
}

/// Every system's facts, keyed by the core's system name.
#[pyfunction]
fn system_table(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let table = PyDict::new(py);
    for r in registry::SYSTEMS {
        let params = r
            .params
            .iter()
            .map(|p| {
                let d = PyDict::new(py);
                d.set_item("name", p.name)?;
                d.set_item("domain", p.domain.name())?;
                d.set_item("optional", p.optional)?;
                Ok(d)
            })
            .collect::<PyResult<Vec<_>>>()?;
        let facts = PyDict::new(py);
        facts.set_item("dim", r.dim)?;
        facts.set_item("params", params)?;
        facts.set_item("conserved", r.conserved.to_vec())?;
        facts.set_item("centre", r.centre)?;
        table.set_item(r.name, facts)?;
    }
    Ok(table)
}

/// Bytes the engine of `method` holds for `n` states of the system while it lives
/// (inputs and outputs are the caller's; a snapshot takes `snapshot` bytes more).
#[pyfunction]
fn engine_bytes(system: &str, params: Params, method: &str, n: usize) -> PyResult<usize> {
    spec(system, params)?
        .engine_bytes(method, n)
        .map_err(to_py_err)
}

/// The vector instruction set the kernels run with on this CPU.
#[pyfunction]
fn simd_level() -> &'static str {
    match engine::simd_level() {
        engine::SimdLevel::Baseline => "baseline",
        engine::SimdLevel::Avx2 => "avx2",
        engine::SimdLevel::Avx512 => "avx512",
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEngine>()?;
    m.add_function(wrap_pyfunction!(invariants, m)?)?;
    m.add_function(wrap_pyfunction!(energy_drift, m)?)?;
    m.add_function(wrap_pyfunction!(methods, m)?)?;
    m.add_function(wrap_pyfunction!(check_params, m)?)?;
    m.add_function(wrap_pyfunction!(engine_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(system_table, m)?)?;
    m.add_function(wrap_pyfunction!(propagate_kepler, m)?)?;
    m.add_function(wrap_pyfunction!(kepler_solver_iterations, m)?)?;
    m.add_function(wrap_pyfunction!(simd_level, m)?)?;
    m.add("LANES", engine::LANES)?;
    m.add("STATUS_NAMES", crate::systems::Fault::STATUS_NAMES.to_vec())?;
    m.add("CHECK_INTERVAL", engine::kernel::CHECK_INTERVAL)?;
    Ok(())
}
