//! The Kepler problem of the relative coordinate, per unit reduced mass, with its
//! optional relativistic correction, in the four forms the engine integrates:
//!
//! * [`newtonian`]: H = ½|v|² − GM/r split as drift (r += h v) and kick (v += h a);
//! * [`relativistic`]: the same split with the potential −GM/r − GM h²/(c² r³);
//! * [`wisdom_holman`]: H = H_Kepler + H_perturbation, the exact Kepler flow as the drift
//!   (Wisdom & Holman 1991), for "kepler", "wh", "wh4" and "wh6";
//! * [`logh`]: the logarithmic Hamiltonian in extended phase space (Mikkola & Tanikawa
//!   1999; Preto & Tremaine 1999), for "logh" and "logh4".
//!
//! All four are built from one [`KeplerParams`]; what they share (the relativistic
//! orbit parameter h², the r² and v² of a lane, the energy and force of the potential,
//! the collision test) is written here once.

pub mod logh;
pub mod newtonian;
pub mod relativistic;
pub mod wisdom_holman;

use std::ops::Deref;

use nalgebra::Vector3;

use super::{separation_fault, Fault, SplitHamiltonian};
use crate::engine::{build, engine_bytes, Engine, Settings};
use crate::error::Error;
use crate::integrators::Scheme;
use crate::lanes::Lanes;
use crate::registry::{
    invariants_of, kepler_splits, kick_drift_schemes, Configured, Domain, Param, Registration,
    Split,
};

/// One public system, "Kepler"; its parameters choose the form of each split.
pub const REGISTRATION: Registration = Registration {
    name: "Kepler",
    params: &[
        Param::required("gm", Domain::Positive),
        Param::optional("c", Domain::Positive),
        Param::required("collision_radius", Domain::NonNegative),
    ],
    dim: <Kepler as SplitHamiltonian<6>>::PUBLIC_DIM,
    conserved: &["energy", "angular_momentum"],
    centre: <Kepler as SplitHamiltonian<6>>::HAS_CENTRE,
    configure: |v| Box::new(KeplerParams::new(v.get(0), v.optional(1), v.get(2))),
};

impl Configured for KeplerParams {
    fn splits(&self) -> Vec<(Split, Vec<Scheme>)> {
        // The relativistic kick has no force gradient written: those methods are Newtonian.
        let force_gradient = self.c.is_none() && <Kepler as SplitHamiltonian<6>>::FORCE_GRADIENT;
        let mut splits = vec![(Split::KineticPotential, kick_drift_schemes(force_gradient))];
        splits.extend(kepler_splits(self.c.is_some()));
        splits
    }

    fn engine(
        &self,
        split: Split,
        settings: Settings,
        y: &[f64],
    ) -> Result<Box<dyn Engine>, Error> {
        match (split, self.c) {
            // The Newtonian form is free of the relativistic multiply on its hot path.
            (Split::KineticPotential, None) => build(Kepler(*self), settings, y),
            (Split::KineticPotential, Some(_)) => build(KeplerRelativistic(*self), settings, y),
            (Split::KeplerPerturbation, _) => build(KeplerWisdomHolman(*self), settings, y),
            (Split::LogH, _) => build(KeplerLogH(*self), settings, y),
        }
    }

    fn engine_bytes(&self, split: Split, n: usize) -> usize {
        match (split, self.c) {
            (Split::KineticPotential, None) => engine_bytes::<6>(n),
            (Split::KineticPotential, Some(_)) | (Split::KeplerPerturbation, _) => {
                engine_bytes::<7>(n)
            }
            (Split::LogH, _) => engine_bytes::<9>(n),
        }
    }

    fn invariants(&self, y: &[f64], energy: &mut [f64], h: &mut [f64], budget: &mut [f64]) {
        match self.c {
            None => invariants_of(&Kepler(*self), y, energy, h, budget),
            Some(_) => invariants_of(&KeplerRelativistic(*self), y, energy, h, budget),
        }
    }
}

/// The parameters of a Kepler problem, whatever form integrates it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeplerParams {
    pub gm: f64,
    /// The speed of light; `None` is Newtonian.
    pub c: Option<f64>,
    /// An orbit whose separation falls to this radius (or to zero) stops with
    /// `Fault::Collision`.
    pub collision_radius: f64,
}

impl KeplerParams {
    pub fn new(gm: f64, c: Option<f64>, collision_radius: f64) -> Self {
        KeplerParams {
            gm,
            c,
            collision_radius,
        }
    }

    /// The full vector field of the 7-slot relativistic state (h² in slot 6 rides along),
    /// shared by the relativistic system and the Wisdom–Holman split of it.
    #[inline(always)]
    pub(crate) fn relativistic_derivative<const L: usize>(
        &self,
        s: &[Lanes<L>; 7],
        ds: &mut [Lanes<L>; 7],
    ) {
        let inv_c2 = self.inv_c2();
        for l in 0..L {
            let k = relativistic_radial_factor(self.gm, inv_c2, lane_r2(s, l), s[6][l]);
            for i in 0..3 {
                ds[i][l] = s[3 + i][l];
                ds[3 + i][l] = k * s[i][l];
            }
            ds[6][l] = 0.0;
        }
    }

    /// The conserved energy of the 7-slot relativistic state, per lane.
    #[inline(always)]
    pub(crate) fn relativistic_energy_lanes<const L: usize>(&self, s: &[Lanes<L>; 7]) -> Lanes<L> {
        let inv_c2 = self.inv_c2();
        std::array::from_fn(|l| {
            relativistic_energy(self.gm, inv_c2, lane_r2(s, l), lane_v2(s, l), s[6][l])
        })
    }

    /// The energy budget |T| + |V| of the 7-slot relativistic state, per lane.
    #[inline(always)]
    pub(crate) fn relativistic_budget_lanes<const L: usize>(&self, s: &[Lanes<L>; 7]) -> Lanes<L> {
        let inv_c2 = self.inv_c2();
        std::array::from_fn(|l| {
            relativistic_budget(self.gm, inv_c2, lane_r2(s, l), lane_v2(s, l), s[6][l])
        })
    }

    /// 1/c², zero when Newtonian.
    #[inline(always)]
    pub fn inv_c2(&self) -> f64 {
        self.c.map_or(0.0, |c| 1.0 / (c * c))
    }

    /// The orbit's squared angular momentum |r × v|² from its public state, the
    /// parameter h² of the relativistic term (zero when Newtonian: nothing reads it).
    pub fn orbit_h2(&self, y: &[f64]) -> f64 {
        if self.c.is_none() {
            return 0.0;
        }
        vec3(&y[..3]).cross(&vec3(&y[3..6])).norm_squared()
    }

    /// The fault of a state whose position is in slots 0..3.
    pub fn fault<const N: usize>(&self, s: &[f64; N], closest: f64) -> Option<Fault> {
        separation_fault(
            s,
            vec3(&s[..3]).norm_squared(),
            closest,
            self.collision_radius,
        )
    }
}

/// The four forms, each a `KeplerParams` under its own type (so that each has its own
/// `SplitHamiltonian`), reading the parameters through `Deref`.
macro_rules! kepler_form {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $name(pub KeplerParams);

        impl Deref for $name {
            type Target = KeplerParams;
            #[inline(always)]
            fn deref(&self) -> &KeplerParams {
                &self.0
            }
        }
    };
}

kepler_form!(
    /// The Newtonian kick/drift split (`c` is ignored: see [`KeplerRelativistic`]).
    Kepler
);
kepler_form!(
    /// The relativistic kick/drift split; `c` must be given.
    KeplerRelativistic
);
kepler_form!(
    /// The Wisdom–Holman split: exact Kepler drift, relativistic kick.
    KeplerWisdomHolman
);
kepler_form!(
    /// The logarithmic Hamiltonian, time-transformed.
    KeplerLogH
);

/// The items the two relativistic forms (kick/drift and Wisdom–Holman) share in their
/// `SplitHamiltonian<7>` impls: the state layout [x, y, z, vx, vy, vz, h²], the vector
/// field, energy and budget of `KeplerParams`, and the centre's tests. Only the kick and
/// the drift differ between the two splits.
macro_rules! relativistic_kepler_items {
    () => {
        const PUBLIC_DIM: usize = 6;
        const KICKED: &'static [usize] = &[3, 4, 5];
        const HAS_ANGULAR_MOMENTUM: bool = true;
        const HAS_CENTRE: bool = true;

        fn from_public(&self, y: &[f64]) -> [f64; 7] {
            [y[0], y[1], y[2], y[3], y[4], y[5], self.orbit_h2(y)]
        }

        fn to_public(&self, s: &[f64; 7], y: &mut [f64]) {
            y[..6].copy_from_slice(&s[..6]);
        }

        #[inline(always)]
        fn derivative<const L: usize>(&self, s: &[Lanes<L>; 7], ds: &mut [Lanes<L>; 7]) {
            self.0.relativistic_derivative(s, ds)
        }

        #[inline(always)]
        fn energy<const L: usize>(&self, s: &[Lanes<L>; 7]) -> Lanes<L> {
            self.0.relativistic_energy_lanes(s)
        }

        #[inline(always)]
        fn energy_budget<const L: usize>(&self, s: &[Lanes<L>; 7]) -> Lanes<L> {
            self.0.relativistic_budget_lanes(s)
        }

        #[inline(always)]
        fn angular_momentum<const L: usize>(&self, s: &[Lanes<L>; 7]) -> [Lanes<L>; 3] {
            $crate::systems::kepler::cross(s, 0, 3)
        }

        fn passed_through_singularity(&self, start: &[f64; 7], end: &[f64; 7]) -> bool {
            $crate::systems::kepler::plunged_through_centre(start, end)
        }

        fn on_collision_course(&self, s: &[f64; 7]) -> bool {
            $crate::systems::kepler::on_radial_orbit(s)
        }

        fn fault(&self, s: &[f64; 7], closest: f64) -> Option<Fault> {
            self.0.fault(s, closest)
        }
    };
}
pub(crate) use relativistic_kepler_items;

/// r² of lane `l`, the position in slots 0..3 of `s`.
#[inline(always)]
pub(crate) fn lane_r2<const L: usize>(s: &[Lanes<L>], l: usize) -> f64 {
    s[0][l] * s[0][l] + s[1][l] * s[1][l] + s[2][l] * s[2][l]
}

/// v² of lane `l`, the velocity in slots 3..6 of `s`.
#[inline(always)]
pub(crate) fn lane_v2<const L: usize>(s: &[Lanes<L>], l: usize) -> f64 {
    s[3][l] * s[3][l] + s[4][l] * s[4][l] + s[5][l] * s[5][l]
}

/// k of the acceleration a = k r, −GM/r³ (1 + 3h²/(c² r²)), from r², h² and 1/c².
#[inline(always)]
pub(crate) fn relativistic_radial_factor(gm: f64, inv_c2: f64, r2: f64, h2: f64) -> f64 {
    -gm / (r2 * r2.sqrt()) * (1.0 + 3.0 * h2 * inv_c2 / r2)
}

/// The conserved energy ½v² − GM/r − GM h²/(c² r³) of one state, from r², v², h² and
/// 1/c² (zero: Newtonian). Shared by every split of the relativistic Kepler problem.
#[inline(always)]
pub(crate) fn relativistic_energy(gm: f64, inv_c2: f64, r2: f64, v2: f64, h2: f64) -> f64 {
    0.5 * v2 - gm / r2.sqrt() * (1.0 + h2 * inv_c2 / r2)
}

/// The energy budget ½v² + GM/r (1 + h²/(c² r²)) of one state: the magnitudes of the
/// terms of `relativistic_energy`.
#[inline(always)]
pub(crate) fn relativistic_budget(gm: f64, inv_c2: f64, r2: f64, v2: f64, h2: f64) -> f64 {
    0.5 * v2 + gm / r2.sqrt() * (1.0 + h2 * inv_c2 / r2)
}

/// The 3-vector in `s[..3]`.
#[inline]
pub(crate) fn vec3(s: &[f64]) -> Vector3<f64> {
    Vector3::new(s[0], s[1], s[2])
}

/// Radial to round-off, |r × v| ≤ 64 ε |r| |v|: an orbit that falls straight in.
pub(crate) fn radial(r: &Vector3<f64>, v: &Vector3<f64>) -> bool {
    let tolerance = 64.0 * f64::EPSILON;
    r.cross(v).norm_squared() <= tolerance * tolerance * r.norm_squared() * v.norm_squared()
}

/// A radial orbit whose position reversed its direction went through the centre.
pub(crate) fn reversed(r0: &Vector3<f64>, r1: &Vector3<f64>) -> bool {
    r0.dot(r1) < 0.0
}

/// Whether the state (position in slots 0..3, velocity in 3..6) falls straight in.
pub(crate) fn on_radial_orbit<const N: usize>(s: &[f64; N]) -> bool {
    radial(&vec3(&s[..3]), &vec3(&s[3..6]))
}

/// Whether a radial orbit (to round-off) went through its pericentre between the
/// positions and velocities (r0, v0) and (r1, v1): a radial orbit's pericentre is the
/// centre, so passing it, whatever the method made of the step, is a collision. It passed
/// when its position reversed, or when it came in (or from rest) and leaves outward.
pub(crate) fn radial_pericentre_passed(
    r0: &Vector3<f64>,
    v0: &Vector3<f64>,
    r1: &Vector3<f64>,
    v1: &Vector3<f64>,
) -> bool {
    radial(r0, v0) && (reversed(r0, r1) || (r0.dot(v0) <= 0.0 && r1.dot(v1) > 0.0))
}

/// `radial_pericentre_passed` for states with the position in slots 0..3 and the
/// velocity in 3..6.
pub(crate) fn plunged_through_centre<const N: usize>(start: &[f64; N], end: &[f64; N]) -> bool {
    radial_pericentre_passed(
        &vec3(&start[..3]),
        &vec3(&start[3..6]),
        &vec3(&end[..3]),
        &vec3(&end[3..6]),
    )
}

/// (s[q..q+3] × s[p..p+3]) per lane.
#[inline(always)]
pub(crate) fn cross<const N: usize, const L: usize>(
    s: &[Lanes<L>; N],
    q: usize,
    p: usize,
) -> [Lanes<L>; 3] {
    let mut h = [[0.0; L]; 3];
    for l in 0..L {
        let (x, y, z) = (s[q][l], s[q + 1][l], s[q + 2][l]);
        let (vx, vy, vz) = (s[p][l], s[p + 1][l], s[p + 2][l]);
        h[0][l] = y * vz - z * vy;
        h[1][l] = z * vx - x * vz;
        h[2][l] = x * vy - y * vx;
    }
    h
}
