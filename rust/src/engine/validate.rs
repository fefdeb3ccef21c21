//! Input checks, before any work starts: a refusal names the argument.

use super::Advance;
use crate::error::{invalid, Error};
use crate::systems::{non_finite, SplitHamiltonian};

/// `y` must hold a non-empty batch of finite public states of `S`, each of which has a
/// regular internal form.
pub fn states<S: SplitHamiltonian<N>, const N: usize>(system: &S, y: &[f64]) -> Result<(), Error> {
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
        non_finite(&s) || back.iter().any(|v| !v.is_finite())
    }) {
        return Err(invalid(format!(
            "y0: the state at flat index {i} cannot be integrated: in the system's internal \
             coordinates it overflows or is singular (values too large, or r = 0): {:?}",
            &y[i * dim..(i + 1) * dim]
        )));
    }
    Ok(())
}

pub fn dt(dt: f64) -> Result<(), Error> {
    if dt.is_finite() && dt != 0.0 {
        Ok(())
    } else {
        Err(invalid(format!(
            "dt: must be finite and non-zero, got {dt}"
        )))
    }
}

/// The request must fit its output buffer (`n` orbits of `dim` values) and keep the step
/// count representable after `steps_done` steps.
pub fn request(r: &Advance<'_>, n: usize, dim: usize, steps_done: u64) -> Result<(), Error> {
    let fits = usize::try_from(r.rows())
        .ok()
        .and_then(|rows| r.row_offset.checked_add(rows))
        .is_some_and(|end| end <= r.rows_total)
        && n.checked_mul(r.rows_total).and_then(|v| v.checked_mul(dim)) == Some(r.out.len());
    if !fits {
        return Err(invalid(
            "advance: the output buffer does not fit the saved states",
        ));
    }
    if steps_done.checked_add(r.steps).is_none() {
        return Err(invalid(format!(
            "steps: {} more steps would overflow the step count ({} done)",
            r.steps, steps_done
        )));
    }
    Ok(())
}
