//! The systems by name. Each system registers once (a [`Registration`] in its own file,
//! listed in [`SYSTEMS`]); the bindings, the parameter checks, the method lists and the
//! tests all read their facts from there.

use std::fmt;

use crate::engine::{build, engine_bytes, Engine, Settings, LANES};
use crate::error::{invalid, python_float, Error};
use crate::integrators::{compositions, Scheme, EXACT};
use crate::lanes::Block;
use crate::systems::{
    kepler, radial_kepler, simple_pendulum, spherical_pendulum, two_body, SplitHamiltonian,
};

/// Every system the core integrates, in the order users see them.
pub static SYSTEMS: &[Registration] = &[
    simple_pendulum::REGISTRATION,
    spherical_pendulum::REGISTRATION,
    radial_kepler::REGISTRATION,
    kepler::REGISTRATION,
    two_body::REGISTRATION,
];

/// The registration of the system called `name`.
pub fn registration(name: &str) -> Result<&'static Registration, Error> {
    SYSTEMS.iter().find(|r| r.name == name).ok_or_else(|| {
        let names: Vec<_> = SYSTEMS.iter().map(|r| r.name).collect();
        invalid(format!(
            "system: unknown system {name:?}; the systems are {}",
            names.join(", ")
        ))
    })
}

/// What a system is, as data.
pub struct Registration {
    pub name: &'static str,
    /// In constructor order.
    pub params: &'static [Param],
    /// Values of a public state.
    pub dim: usize,
    /// The conserved quantities, named as the Python system's methods that compute them.
    pub conserved: &'static [&'static str],
    /// Whether the system has a singular centre an orbit can fall into.
    pub centre: bool,
    /// The system at parameter values that `check` accepted.
    pub configure: fn(&Values) -> Box<dyn Configured>,
}

/// The set a parameter's values must lie in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Domain {
    Positive,
    NonNegative,
    Finite,
}

impl Domain {
    pub fn name(self) -> &'static str {
        match self {
            Domain::Positive => "positive",
            Domain::NonNegative => "non_negative",
            Domain::Finite => "finite",
        }
    }

    pub fn contains(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Domain::Positive => v > 0.0,
                Domain::NonNegative => v >= 0.0,
                Domain::Finite => true,
            }
    }

    /// The one message for a value outside the domain.
    fn refusal(self, name: &str, v: f64) -> Error {
        let what = match self {
            Domain::Positive => "finite and positive",
            Domain::NonNegative => "finite and non-negative",
            Domain::Finite => "finite",
        };
        invalid(format!("{name}: must be {what}, got {}", python_float(v)))
    }
}

/// A parameter of a system.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Param {
    pub name: &'static str,
    pub domain: Domain,
    /// May be left out (None).
    pub optional: bool,
}

impl Param {
    pub const fn required(name: &'static str, domain: Domain) -> Param {
        Param {
            name,
            domain,
            optional: false,
        }
    }

    pub const fn optional(name: &'static str, domain: Domain) -> Param {
        Param {
            name,
            domain,
            optional: true,
        }
    }
}

/// Checked parameter values, in the registration's order (None: an optional one left out).
#[derive(Clone, Debug, PartialEq)]
pub struct Values(Vec<Option<f64>>);

impl Values {
    /// A required parameter's value.
    pub fn get(&self, i: usize) -> f64 {
        self.0[i].unwrap_or(f64::NAN)
    }

    /// An optional parameter's value.
    pub fn optional(&self, i: usize) -> Option<f64> {
        self.0[i]
    }
}

/// A parameter value as a caller gives it: a number, or None for an optional one.
pub trait ParamValue: Copy {
    fn value(self) -> Option<f64>;
}

impl ParamValue for f64 {
    fn value(self) -> Option<f64> {
        Some(self)
    }
}

impl ParamValue for Option<f64> {
    fn value(self) -> Option<f64> {
        self
    }
}

impl Registration {
    /// The named values `given`, checked against the parameters' domains.
    pub fn check<P: ParamValue>(&self, given: &[(String, P)]) -> Result<Values, Error> {
        if let Some((name, _)) = given
            .iter()
            .find(|(k, _)| !self.params.iter().any(|p| p.name == k))
        {
            let names: Vec<_> = self.params.iter().map(|p| p.name).collect();
            return Err(invalid(format!(
                "{name}: not a parameter of {}; its parameters are {}",
                self.name,
                names.join(", ")
            )));
        }
        let values = self
            .params
            .iter()
            .map(|p| {
                let mut named = given.iter().filter(|(k, _)| k == p.name);
                let value = named.next().and_then(|(_, v)| v.value());
                if named.next().is_some() {
                    return Err(invalid(format!("{}: given twice", p.name)));
                }
                match value {
                    None if p.optional => Ok(None),
                    None => Err(invalid(format!("{}: missing parameter", p.name))),
                    Some(v) if p.domain.contains(v) => Ok(Some(v)),
                    Some(v) => Err(p.domain.refusal(p.name, v)),
                }
            })
            .collect::<Result<_, _>>()?;
        Ok(Values(values))
    }
}

/// A split of a system's Hamiltonian into sub-flows the engine composes; a method
/// composes one of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// H = T + V: drift of the kinetic energy, kick of the potential (every system).
    KineticPotential,
    /// H = H_Kepler + H_perturbation: exact Kepler drift (Wisdom–Holman).
    KeplerPerturbation,
    /// The logarithmic Hamiltonian in extended phase space: time-transformed.
    LogH,
}

impl Split {
    /// Whether `dt` is a step in a fictitious time, the physical time being one more
    /// value of the state, after the system's own.
    pub fn time_transformed(self) -> bool {
        self == Split::LogH
    }
}

/// A system at given parameter values: the splits it offers and their engines.
pub trait Configured: Send + Sync {
    /// The splits it offers with their methods, the kinetic/potential split first.
    fn splits(&self) -> Vec<(Split, Vec<Scheme>)>;
    /// An engine of the split for `y` (public states of the split, flattened).
    fn engine(&self, split: Split, settings: Settings, y: &[f64])
        -> Result<Box<dyn Engine>, Error>;
    /// Energy `(n,)` and angular momentum `(n, 3)` of `n` public states.
    fn invariants(&self, y: &[f64], energy: &mut [f64], h: &mut [f64], budget: &mut [f64]);
    /// Bytes the engine of the split holds for `n` states (`engine::engine_bytes`).
    fn engine_bytes(&self, split: Split, n: usize) -> usize;
}

/// Every kick/drift method, in the order users see them; the force-gradient ones only
/// for a system whose kick has the gradient (`SplitHamiltonian::FORCE_GRADIENT`).
/// Each splitting is built once (looked up name by name, every splitting was built once
/// per method: 0.38 ms of every engine's construction).
pub fn kick_drift_schemes(force_gradient: bool) -> Vec<Scheme> {
    let mut schemes: Vec<Scheme> = compositions::splittings()
        .into_iter()
        .filter(|s| force_gradient || !s.uses_force_gradient())
        .map(Scheme::Splitting)
        .collect();
    schemes.push(Scheme::Rk4);
    schemes
}

/// The methods of the Kepler splits of the Kepler problem (see `systems::kepler`);
/// "kepler", the exact Kepler flow alone, ignores a relativistic perturbation, so it is
/// offered only when there is none.
pub fn kepler_splits(relativistic: bool) -> [(Split, Vec<Scheme>); 2] {
    let wisdom_holman = compositions::kepler_splittings()
        .into_iter()
        .filter(|s| !relativistic || s.order != EXACT)
        .map(Scheme::Splitting)
        .collect();
    let logh = compositions::logh_splittings()
        .into_iter()
        .map(Scheme::Splitting)
        .collect();
    [
        (Split::KeplerPerturbation, wisdom_holman),
        (Split::LogH, logh),
    ]
}

/// A system with the kinetic/potential split alone, integrated as `S`.
pub struct KickDrift<S, const N: usize>(pub S);

impl<S: SplitHamiltonian<N>, const N: usize> Configured for KickDrift<S, N> {
    fn splits(&self) -> Vec<(Split, Vec<Scheme>)> {
        vec![(
            Split::KineticPotential,
            kick_drift_schemes(S::FORCE_GRADIENT),
        )]
    }

    fn engine(
        &self,
        _split: Split,
        settings: Settings,
        y: &[f64],
    ) -> Result<Box<dyn Engine>, Error> {
        build(self.0.clone(), settings, y)
    }

    fn invariants(&self, y: &[f64], energy: &mut [f64], h: &mut [f64], budget: &mut [f64]) {
        invariants_of(&self.0, y, energy, h, budget)
    }

    fn engine_bytes(&self, _split: Split, n: usize) -> usize {
        engine_bytes::<N>(n)
    }
}

/// Energy, angular momentum and energy budget (`SplitHamiltonian::energy_budget`,
/// infinite for a system without a centre) of public states of `S`, through the
/// engine's formulas. In blocks of `LANES` states, the engine's width, so the formulas
/// run vectorised (lanes never interact: a state's invariants are those of a block of one).
pub fn invariants_of<S: SplitHamiltonian<N>, const N: usize>(
    sys: &S,
    y: &[f64],
    energy: &mut [f64],
    h: &mut [f64],
    budget: &mut [f64],
) {
    let dim = S::PUBLIC_DIM;
    for (c, rows) in y.chunks(LANES * dim).enumerate() {
        let lanes = rows.len() / dim;
        if lanes == 0 {
            break;
        }
        let mut states = [[0.0; N]; LANES];
        for (state, row) in states.iter_mut().zip(rows.chunks_exact(dim)) {
            *state = sys.from_public(row);
        }
        let b = Block::<N, LANES>::from_states(&states[..lanes]);
        let (e, bud, l) = (
            sys.energy(&b.s),
            sys.energy_budget(&b.s),
            sys.angular_momentum(&b.s),
        );
        let first = c * LANES;
        for lane in 0..lanes {
            energy[first + lane] = e[lane];
            budget[first + lane] = bud[lane];
            for k in 0..3 {
                h[3 * (first + lane) + k] = l[k][lane];
            }
        }
    }
}

/// A method as users see it.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodInfo {
    pub name: &'static str,
    /// The order of convergence; None for a method exact for the system.
    pub order: Option<u32>,
    pub time_transformed: bool,
}

/// A system by name, at checked parameter values.
pub struct SystemSpec {
    pub registration: &'static Registration,
    pub values: Values,
    configured: Box<dyn Configured>,
}

impl fmt::Debug for SystemSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SystemSpec")
            .field("name", &self.registration.name)
            .field("values", &self.values)
            .finish()
    }
}

impl SystemSpec {
    pub fn parse<P: ParamValue>(name: &str, params: &[(String, P)]) -> Result<Self, Error> {
        let registration = registration(name)?;
        let values = registration.check(params)?;
        Ok(SystemSpec {
            configured: (registration.configure)(&values),
            registration,
            values,
        })
    }

    pub fn public_dim(&self) -> usize {
        self.registration.dim
    }

    pub fn method_infos(&self) -> Vec<MethodInfo> {
        self.configured
            .splits()
            .into_iter()
            .flat_map(|(split, schemes)| {
                schemes.into_iter().map(move |s| MethodInfo {
                    name: s.name(),
                    order: (s.order() != EXACT).then_some(s.order()),
                    time_transformed: split.time_transformed(),
                })
            })
            .collect()
    }

    pub fn methods(&self) -> Vec<&'static str> {
        self.method_infos().into_iter().map(|m| m.name).collect()
    }

    /// The split a method integrates, and its scheme.
    fn split_and_scheme(&self, method: &str) -> Result<(Split, Scheme), Error> {
        self.configured
            .splits()
            .into_iter()
            .find_map(|(split, schemes)| {
                schemes
                    .into_iter()
                    .find(|s| s.name() == method)
                    .map(|s| (split, s))
            })
            .ok_or_else(|| {
                invalid(format!(
                    "method: unknown method {method:?}; valid methods are {}",
                    self.methods().join(", ")
                ))
            })
    }

    /// Values per state the engine of `method` takes and returns: the public dim, plus
    /// the physical time for a time-transformed method.
    pub fn state_dim(&self, method: &str) -> usize {
        let extra = self
            .split_and_scheme(method)
            .is_ok_and(|(split, _)| split.time_transformed());
        self.public_dim() + usize::from(extra)
    }

    /// An engine for `y` (`n` states of `state_dim(method)` values, flattened).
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
        self.configured.engine(split, settings, y)
    }

    /// Energy `(n,)`, angular momentum `(n, 3)` and energy budget `(n,)` of `n` public states.
    pub fn invariants(&self, y: &[f64], energy: &mut [f64], h: &mut [f64], budget: &mut [f64]) {
        self.configured.invariants(y, energy, h, budget)
    }

    /// Bytes the engine of `method` holds for `n` states while it lives.
    pub fn engine_bytes(&self, method: &str, n: usize) -> Result<usize, Error> {
        let (split, _) = self.split_and_scheme(method)?;
        Ok(self.configured.engine_bytes(split, n))
    }
}

/// Checks `params` against the system's domains, with the one copy of the messages.
pub fn check_params<P: ParamValue>(system: &str, params: &[(String, P)]) -> Result<(), Error> {
    registration(system)?.check(params).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parameters every system accepts, from its registration: 1.5 for each.
    fn ordinary(r: &Registration) -> Vec<(String, f64)> {
        r.params.iter().map(|p| (p.name.to_string(), 1.5)).collect()
    }

    #[test]
    fn every_method_of_every_system_builds_an_engine_of_its_state_dim() {
        for r in SYSTEMS {
            for c in [None, Some(3.0)] {
                let mut params = ordinary(r);
                if !r.params.iter().any(|p| p.name == "c") {
                    if c.is_some() {
                        continue;
                    }
                } else {
                    params.retain(|(k, _)| k != "c");
                    params.extend(c.map(|c| ("c".to_string(), c)));
                }
                let spec = SystemSpec::parse(r.name, &params).unwrap();
                for m in spec.method_infos() {
                    let dim = spec.state_dim(m.name);
                    assert_eq!(dim, r.dim + usize::from(m.time_transformed), "{}", m.name);
                    let y: Vec<f64> = (0..2 * dim).map(|k| 0.4 + 0.1 * k as f64).collect();
                    let e = spec.engine(m.name, 1e-3, true, false, &y).unwrap();
                    assert_eq!((e.public_dim(), e.len()), (dim, 2), "{} {}", r.name, m.name);
                }
            }
        }
    }

    #[test]
    fn domains_refuse_with_one_message() {
        let r = registration("Kepler").unwrap();
        let check = |gm: f64| {
            r.check(&[
                ("gm".to_string(), gm),
                ("collision_radius".to_string(), 0.0),
            ])
            .map(|_| ())
        };
        assert_eq!(check(1.0), Ok(()));
        assert_eq!(
            check(-1.0),
            Err(invalid("gm: must be finite and positive, got -1.0"))
        );
        assert!(r.check(&[("gm".to_string(), 1.0)]).is_err(), "missing");
        assert!(r
            .check(&[
                ("gm".to_string(), 1.0),
                ("collision_radius".to_string(), 0.0),
                ("mass".to_string(), 1.0)
            ])
            .is_err());
        let relativistic = SystemSpec::parse(
            "Kepler",
            &[
                ("gm".to_string(), Some(1.0)),
                ("c".to_string(), Some(2.0)),
                ("collision_radius".to_string(), Some(0.0)),
            ],
        )
        .unwrap();
        assert!(!relativistic.methods().contains(&"kepler"));
    }

    #[test]
    fn every_kick_drift_method_has_a_scheme() {
        for force_gradient in [false, true] {
            assert_eq!(
                kick_drift_schemes(force_gradient).len(),
                crate::integrators::method_names(force_gradient).len()
            );
        }
    }
}
