//! The crate's error type: every failure a user can cause is reported through it.

/// Errors from reading a case, setting up or running a simulation, or writing output.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A case file could not be read or parsed (the message names the file and the key).
    #[error("{file}: {message}")]
    Case {
        /// The case file.
        file: String,
        /// What is wrong, naming the key.
        message: String,
    },
    /// A case value is outside its allowed range.
    #[error("{file}: {key} = {value} {expected}")]
    Invalid {
        /// The case file.
        file: String,
        /// The dotted key, e.g. `region[0].spacing`.
        key: String,
        /// The value given.
        value: String,
        /// The allowed range, e.g. `must be > 0`.
        expected: String,
    },
    /// A mesh file could not be read (the message names the line or section).
    #[error("{file}: {message}")]
    Mesh {
        /// The mesh file.
        file: String,
        /// What is wrong, and where.
        message: String,
    },
    /// The run went unstable or violated the CFL condition (the message is the diagnostic).
    #[error("{0}")]
    Unstable(String),
    /// Output could not be written.
    #[error("{0}")]
    Output(String),
}

impl Error {
    /// An out-of-range value.
    pub fn invalid(
        file: &str,
        key: impl Into<String>,
        value: impl ToString,
        expected: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            file: file.to_string(),
            key: key.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

/// Result with the crate's error type.
pub type Result<T> = std::result::Result<T, Error>;
