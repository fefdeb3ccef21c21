//! The one error type of the core; the bindings map it to Python exceptions in one place.

use std::fmt;

#[derive(Clone, Debug, PartialEq)]
pub enum Error {
    /// A parameter or input outside its domain; the message names it.
    InvalidArgument(String),
    /// A checkpoint or serialized engine state that cannot be trusted.
    CorruptState(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidArgument(m) | Error::CorruptState(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {}

pub(crate) fn invalid(msg: impl Into<String>) -> Error {
    Error::InvalidArgument(msg.into())
}

/// `v` as Python's `repr(float)` writes it (`-1.0`, `1e-05`, `1e+300`, `nan`), so that a
/// message reads the same whichever layer raised it.
pub fn python_float(v: f64) -> String {
    if v.is_nan() {
        return "nan".into();
    }
    // Rust's Debug is the shortest round-trip form with Python's switch to scientific
    // notation (below 1e-4, from 1e16); Python writes the exponent signed, two digits.
    let s = format!("{v:?}");
    match s.split_once('e') {
        None => s,
        Some((mantissa, exp)) => {
            let (sign, digits) = match exp.strip_prefix('-') {
                Some(d) => ('-', d),
                None => ('+', exp),
            };
            format!("{mantissa}e{sign}{digits:0>2}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::python_float;

    #[test]
    fn floats_read_as_python_writes_them() {
        for (v, py) in [
            (-1.0, "-1.0"),
            (0.0, "0.0"),
            (-0.0, "-0.0"),
            (1e-5, "1e-05"),
            (1.5e300, "1.5e+300"),
            (1e16, "1e+16"),
            (123.25, "123.25"),
            (0.0001, "0.0001"),
            (5e-324, "5e-324"),
            (f64::NAN, "nan"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(python_float(v), py);
        }
    }
}
