//! keplerfast's core: the classic Hamiltonian systems of Lagrangian mechanics split into exactly solvable
//! sub-flows, symplectic methods as composition coefficients of those sub-flows, and a
//! batch engine that advances many independent states in SIMD-friendly blocks on a
//! thread pool. Nothing here depends on Python; `python` is the thin PyO3 layer.

pub mod analytic;
pub mod engine;
pub mod error;
pub mod integrators;
pub mod lane_math;
pub mod lanes;
pub mod registry;
pub mod systems;

#[cfg(feature = "python")]
mod python;

pub use error::Error;

// The integration tests (rust/tests: the public API only, as a user's crate sees it) are
// compiled into this library's own test binary: as test crates of their own they made
// `cargo test` compile the whole core a second time, half of its build.
#[cfg(test)]
extern crate self as keplerfast;
#[cfg(test)]
#[path = "../tests/engine.rs"]
mod engine_tests;
#[cfg(test)]
#[path = "../tests/fuzz_core.rs"]
mod fuzz_core_tests;
