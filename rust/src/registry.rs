//! The systems by name, as the bindings build them from a name and its parameters.
//! This is where a system meets the methods it supports.

use crate::engine::{build, Engine, Settings};
use crate::error::{invalid, Error};
use crate::integrators::{self, compositions, Scheme, Splitting};
use crate::lanes::Block;
use crate::systems::{
    Kepler, KeplerLogH, KeplerRelativistic, KeplerWisdomHolman, RadialKepler, SimplePendulum,
    SphericalPendulum, SplitHamiltonian, TwoBody,
};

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
        Err(invalid(format!(
            "{name}: must be finite and positive, got {v}"
        )))
    }
}

fn non_negative(params: &Params, name: &str) -> Result<f64, Error> {
    let v = param(params, name)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(format!(
            "{name}: must be finite and non-negative, got {v}"
        )))
    }
}

fn finite(params: &Params, name: &str) -> Result<f64, Error> {
    let v = param(params, name)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(format!("{name}: must be finite, got {v}")))
    }
}

/// A parameter that may be absent (the Python layer leaves out a `None`), positive if given.
fn optional_positive(params: &Params, name: &str) -> Result<Option<f64>, Error> {
    if params.iter().any(|(k, _)| k == name) {
        positive(params, name).map(Some)
    } else {
        Ok(None)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum SystemSpec {
    Kepler(Kepler),
    KeplerRelativistic(KeplerRelativistic),
    SimplePendulum(SimplePendulum),
    SphericalPendulum(SphericalPendulum),
    RadialKepler(RadialKepler),
    TwoBody(TwoBody),
}

impl SystemSpec {
    pub fn parse(name: &str, params: &Params) -> Result<Self, Error> {
        match name {
            "Kepler" => Ok(SystemSpec::Kepler(Kepler {
                gm: positive(params, "gm")?,
                collision_radius: non_negative(params, "collision_radius")?,
            })),
            "KeplerRelativistic" => Ok(SystemSpec::KeplerRelativistic(KeplerRelativistic {
                gm: positive(params, "gm")?,
                c: positive(params, "c")?,
                collision_radius: non_negative(params, "collision_radius")?,
            })),
            "SimplePendulum" => Ok(SystemSpec::SimplePendulum(SimplePendulum::new(
                positive(params, "length")?,
                finite(params, "g")?,
                positive(params, "mass")?,
            ))),
            "SphericalPendulum" => Ok(SystemSpec::SphericalPendulum(SphericalPendulum::new(
                positive(params, "length")?,
                finite(params, "g")?,
                positive(params, "mass")?,
            ))),
            "RadialKepler" => Ok(SystemSpec::RadialKepler(RadialKepler::new(
                positive(params, "gm")?,
                optional_positive(params, "c")?,
            ))),
            "TwoBody" => Ok(SystemSpec::TwoBody(TwoBody {
                m1: positive(params, "m1")?,
                m2: positive(params, "m2")?,
                g: positive(params, "G")?,
                collision_radius: non_negative(params, "collision_radius")?,
            })),
            _ => Err(invalid(format!("system: unknown system {name:?}"))),
        }
    }

    pub fn public_dim(&self) -> usize {
        match self {
            SystemSpec::Kepler(_) => <Kepler as SplitHamiltonian<6>>::PUBLIC_DIM,
            SystemSpec::KeplerRelativistic(_) => {
                <KeplerRelativistic as SplitHamiltonian<7>>::PUBLIC_DIM
            }
            SystemSpec::SimplePendulum(_) => <SimplePendulum as SplitHamiltonian<2>>::PUBLIC_DIM,
            SystemSpec::SphericalPendulum(_) => {
                <SphericalPendulum as SplitHamiltonian<7>>::PUBLIC_DIM
            }
            SystemSpec::RadialKepler(_) => <RadialKepler as SplitHamiltonian<4>>::PUBLIC_DIM,
            SystemSpec::TwoBody(_) => <TwoBody as SplitHamiltonian<12>>::PUBLIC_DIM,
        }
    }

    pub fn methods(&self) -> Vec<&'static str> {
        let mut names = integrators::method_names(self.has_force_gradient());
        names.extend(self.kepler_split_methods().iter().map(|(_, s)| s.name));
        names
    }

    /// Whether the system's kick has the force gradient the force-gradient methods use.
    fn has_force_gradient(&self) -> bool {
        match self {
            SystemSpec::Kepler(_) => <Kepler as SplitHamiltonian<6>>::FORCE_GRADIENT,
            SystemSpec::KeplerRelativistic(_) => {
                <KeplerRelativistic as SplitHamiltonian<7>>::FORCE_GRADIENT
            }
            SystemSpec::SimplePendulum(_) => <SimplePendulum as SplitHamiltonian<2>>::FORCE_GRADIENT,
            SystemSpec::SphericalPendulum(_) => {
                <SphericalPendulum as SplitHamiltonian<7>>::FORCE_GRADIENT
            }
            SystemSpec::RadialKepler(_) => <RadialKepler as SplitHamiltonian<4>>::FORCE_GRADIENT,
            SystemSpec::TwoBody(_) => <TwoBody as SplitHamiltonian<12>>::FORCE_GRADIENT,
        }
    }

    /// (gm, c, collision_radius) of the Kepler systems, which have splits of their own.
    fn kepler_params(&self) -> Option<(f64, Option<f64>, f64)> {
        match self {
            SystemSpec::Kepler(k) => Some((k.gm, None, k.collision_radius)),
            SystemSpec::KeplerRelativistic(k) => Some((k.gm, Some(k.c), k.collision_radius)),
            _ => None,
        }
    }

    /// The methods of the splits only the Kepler systems have.
    fn kepler_split_methods(&self) -> Vec<(Split, Splitting)> {
        let Some((_, c, _)) = self.kepler_params() else {
            return Vec::new();
        };
        let wisdom_holman = compositions::kepler_splittings()
            .into_iter()
            // The Kepler flow alone ignores the perturbation: it integrates only the
            // Newtonian problem (exactly).
            .filter(|s| c.is_none() || s.name != "kepler")
            .map(|s| (Split::KeplerPerturbation, s));
        let logh = compositions::logh_splittings()
            .into_iter()
            .map(|s| (Split::LogH, s));
        wisdom_holman.chain(logh).collect()
    }

    /// The split a method integrates, and its scheme.
    fn split_and_scheme(&self, method: &str) -> Result<(Split, Scheme), Error> {
        if let Ok(scheme) = integrators::scheme(method, self.has_force_gradient()) {
            return Ok((Split::KineticPotential, scheme));
        }
        self.kepler_split_methods()
            .into_iter()
            .find(|(_, s)| s.name == method)
            .map(|(split, s)| (split, Scheme::Splitting(s)))
            .ok_or_else(|| {
                invalid(format!(
                    "method: unknown method {method:?}; valid methods are {}",
                    self.methods().join(", ")
                ))
            })
    }

    /// Values per state the engine of `method` takes and returns: the public dim, plus
    /// the physical time for a time-transformed method (see `KeplerLogH`).
    pub fn state_dim(&self, method: &str) -> usize {
        match self.split_and_scheme(method) {
            Ok((Split::LogH, _)) => <KeplerLogH as SplitHamiltonian<9>>::PUBLIC_DIM,
            _ => self.public_dim(),
        }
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
        let (split, scheme) = self.split_and_scheme(method)?;
        let settings = Settings {
            scheme,
            dt,
            compensated,
            monitor,
        };
        match (split, self.kepler_params()) {
            (Split::KeplerPerturbation, Some((gm, c, radius))) => {
                return build(KeplerWisdomHolman::new(gm, c, radius), settings, y)
            }
            (Split::LogH, Some((gm, c, radius))) => {
                return build(KeplerLogH::new(gm, c, radius), settings, y)
            }
            _ => {}
        }
        match self {
            SystemSpec::Kepler(k) => build(*k, settings, y),
            SystemSpec::KeplerRelativistic(k) => build(*k, settings, y),
            SystemSpec::SimplePendulum(p) => build(*p, settings, y),
            SystemSpec::SphericalPendulum(p) => build(*p, settings, y),
            SystemSpec::RadialKepler(k) => build(*k, settings, y),
            SystemSpec::TwoBody(t) => build(*t, settings, y),
        }
    }

    /// Energy `(n,)` and angular momentum `(n, 3)` of `n` public states.
    pub fn invariants(&self, y: &[f64], energy: &mut [f64], h: &mut [f64]) {
        match self {
            SystemSpec::Kepler(k) => invariants_of(k, y, energy, h),
            SystemSpec::KeplerRelativistic(k) => invariants_of(k, y, energy, h),
            SystemSpec::SimplePendulum(p) => invariants_of(p, y, energy, h),
            SystemSpec::SphericalPendulum(p) => invariants_of(p, y, energy, h),
            SystemSpec::RadialKepler(k) => invariants_of(k, y, energy, h),
            SystemSpec::TwoBody(t) => invariants_of(t, y, energy, h),
        }
    }
}

/// Which split of the Hamiltonian a method composes; the method name selects it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Split {
    /// H = T + V: drift of the kinetic energy, kick of the potential (every system).
    KineticPotential,
    /// H = H_Kepler + H_perturbation: exact Kepler drift (`KeplerWisdomHolman`).
    KeplerPerturbation,
    /// The logarithmic Hamiltonian in extended phase space (`KeplerLogH`).
    LogH,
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
