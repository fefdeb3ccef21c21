//! The systems by name, as the bindings build them from a name and its parameters.
//! This is where a system meets the methods it supports.

use crate::engine::{build, Engine, Settings};
use crate::error::{invalid, Error};
use crate::integrators::{self, Scheme};
use crate::lanes::Block;
use crate::systems::{Kepler, SplitHamiltonian};

/// Named parameters, as the Python layer passes them.
pub type Params = [(String, f64)];

fn param(params: &Params, name: &str) -> Result<f64, Error> {
    params
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| *v)
        .ok_or_else(|| invalid(format!("{name}: missing parameter")))
}

fn positive(params: &Params, name: &str) -> Result<f64, Error> {
    let v = param(params, name)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(format!("{name}: must be finite and positive, got {v}")))
    }
}

fn non_negative(params: &Params, name: &str) -> Result<f64, Error> {
    let v = param(params, name)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(format!("{name}: must be finite and non-negative, got {v}")))
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum SystemSpec {
    Kepler(Kepler),
}

impl SystemSpec {
    pub fn parse(name: &str, params: &Params) -> Result<Self, Error> {
        match name {
            "Kepler" => Ok(SystemSpec::Kepler(Kepler {
                gm: positive(params, "gm")?,
                collision_radius: non_negative(params, "collision_radius")?,
            })),
            _ => Err(invalid(format!("system: unknown system {name:?}"))),
        }
    }

    pub fn public_dim(&self) -> usize {
        match self {
            SystemSpec::Kepler(_) => <Kepler as SplitHamiltonian<6>>::PUBLIC_DIM,
        }
    }

    pub fn methods(&self) -> Vec<&'static str> {
        integrators::method_names()
    }

    fn scheme(&self, method: &str) -> Result<Scheme, Error> {
        integrators::scheme(method).map_err(|_| {
            invalid(format!(
                "method: unknown method {method:?}; valid methods are {}",
                self.methods().join(", ")
            ))
        })
    }

    /// An engine for `y` (`n` public states, flattened).
    pub fn engine(
        &self,
        method: &str,
        dt: f64,
        compensated: bool,
        monitor: bool,
        y: &[f64],
    ) -> Result<Box<dyn Engine>, Error> {
        let settings = Settings { scheme: self.scheme(method)?, dt, compensated, monitor };
        match self {
            SystemSpec::Kepler(k) => build(*k, settings, y),
        }
    }

    /// Energy `(n,)` and angular momentum `(n, 3)` of `n` public states.
    pub fn invariants(&self, y: &[f64], energy: &mut [f64], h: &mut [f64]) {
        match self {
            SystemSpec::Kepler(k) => invariants_of(k, y, energy, h),
        }
    }
}

fn invariants_of<S: SplitHamiltonian<N>, const N: usize>(
    sys: &S,
    y: &[f64],
    energy: &mut [f64],
    h: &mut [f64],
) {
    for (i, row) in y.chunks_exact(S::PUBLIC_DIM).enumerate() {
        let b = Block::<N, 1>::from_states(&[sys.from_public(row)]);
        energy[i] = sys.energy(&b.s)[0];
        let l = sys.angular_momentum(&b.s);
        for k in 0..3 {
            h[3 * i + k] = l[k][0];
        }
    }
}
