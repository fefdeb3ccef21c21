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
