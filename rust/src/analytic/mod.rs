//! Exact solutions the integrators are checked against and build on.

pub mod universal;
