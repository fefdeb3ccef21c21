//! Methods as data. A symplectic method is a [`Splitting`]: the sequence of kick and drift
//! coefficients of one step, applied by the one stepping routine in [`stepper`]. The
//! Yoshida family are compositions of the kick-drift-kick leapfrog, built from their
//! published weights by [`Splitting::from_leapfrog_weights`]; `rk4` is the
//! non-symplectic baseline.

pub mod compositions;
pub mod stepper;

use crate::error::{invalid, Error};

/// The `order` of a splitting that is exact for the system it is offered on ("kepler").
pub const EXACT: u32 = u32::MAX;

/// One step: kick(a₀h) drift(b₁h) kick(a₁h) … drift(bₘh) kick(aₘh). The first and last
/// kicks act at the same coordinates in consecutive steps, so the kick rate is
/// evaluated m times per step.
#[derive(Clone, Debug, PartialEq)]
pub struct Splitting {
    pub name: &'static str,
    pub order: u32,
    pub kicks: Vec<f64>,
    pub drifts: Vec<f64>,
}

impl Splitting {
    /// The composition ∏ leapfrog(wᵢ h) of kick-drift-kick leapfrogs, with the half
    /// kicks between neighbouring stages merged into one.
    pub fn from_leapfrog_weights(name: &'static str, order: u32, weights: &[f64]) -> Self {
        let m = weights.len();
        let mut kicks = Vec::with_capacity(m + 1);
        kicks.push(0.5 * weights[0]);
        for i in 1..m {
            kicks.push(0.5 * (weights[i - 1] + weights[i]));
        }
        kicks.push(0.5 * weights[m - 1]);
        Splitting {
            name,
            order,
            kicks,
            drifts: weights.to_vec(),
        }
    }

    pub fn stages(&self) -> usize {
        self.drifts.len()
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Scheme {
    Splitting(Splitting),
    /// Classical fourth-order Runge–Kutta (not symplectic: energy drifts secularly).
    Rk4,
}

impl Scheme {
    pub fn name(&self) -> &'static str {
        match self {
            Scheme::Splitting(s) => s.name,
            Scheme::Rk4 => "rk4",
        }
    }

    pub fn order(&self) -> u32 {
        match self {
            Scheme::Splitting(s) => s.order,
            Scheme::Rk4 => 4,
        }
    }

    pub fn is_symplectic(&self) -> bool {
        matches!(self, Scheme::Splitting(_))
    }
}

/// Every method the engine knows for a kick/drift system, by name.
pub fn method_names() -> Vec<&'static str> {
    let mut names: Vec<&'static str> = compositions::splittings().iter().map(|s| s.name).collect();
    names.push("rk4");
    names
}

pub fn scheme(name: &str) -> Result<Scheme, Error> {
    if name == "rk4" {
        return Ok(Scheme::Rk4);
    }
    compositions::splittings()
        .into_iter()
        .find(|s| s.name == name)
        .map(Scheme::Splitting)
        .ok_or_else(|| {
            invalid(format!(
                "method: unknown method {name:?}; valid methods are {}",
                method_names().join(", ")
            ))
        })
}
