//! Library errors, typed by layer. Every message is one line that names the file, the key
//! and the value where they are known. `is_input` separates bad input (exit 2) from
//! everything else (exit 1).

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scan file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    /// TOML syntax or schema error, with the line where the parser knows it.
    #[error("{path}{line}: {message}", line = line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse { path: PathBuf, line: Option<usize>, message: String },
    /// A value that parsed but is not valid (names key and value).
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    /// A bad command-line argument (`--set`, `--start`, `--objective`, …).
    #[error("{arg}: {message}")]
    Argument { arg: String, message: String },
    /// A grid that the host or device cannot hold.
    #[error("{0}")]
    TooLarge(String),
    /// No GPU adapter where one was required.
    #[error("{0}")]
    NoAdapter(String),
    /// A GPU failure while running (device lost, out of memory, validation).
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Writing outputs failed.
    #[error("{path}: cannot write: {source}")]
    Write { path: PathBuf, source: std::io::Error },
    /// An output path that cannot be used as given (a symlink, a folder that is not a
    /// scan's, a folder another scan holds), found before anything runs.
    #[error("{path}: {message}")]
    Output { path: PathBuf, message: String },
    /// A configuration the chosen backend cannot represent faithfully (f32 range).
    #[error("{0}")]
    Unrepresentable(String),
    /// An error about one input key, with the key and its value as data (the message is the
    /// inner error's): what the Python binding's `InputError.key` and `.value` carry.
    #[error("{inner}")]
    Keyed { inner: Box<Error>, key: String, value: Option<String> },
}

impl Error {
    /// This error, carrying the key it is about and the value given (as the message shows it).
    pub fn keyed(self, key: impl Into<String>, value: Option<String>) -> Error {
        match self {
            // The innermost key is the most precise; one wrapper is enough.
            Error::Keyed { .. } => self,
            inner => Error::Keyed { inner: Box::new(inner), key: key.into(), value },
        }
    }

    /// The input key this error is about, and its value, where known.
    pub fn key_value(&self) -> Option<(&str, Option<&str>)> {
        match self {
            Error::Keyed { key, value, .. } => Some((key, value.as_deref())),
            _ => None,
        }
    }

    /// The error without its key (the variant that says what went wrong).
    pub fn unkeyed(&self) -> &Error {
        match self {
            Error::Keyed { inner, .. } => inner,
            e => e,
        }
    }
}

impl Error {
    /// Bad input: exit code 2.
    pub fn is_input(&self) -> bool {
        matches!(
            self.unkeyed(),
            Error::Read { .. }
                | Error::Parse { .. }
                | Error::Invalid { .. }
                | Error::Argument { .. }
                | Error::TooLarge(_)
                | Error::NoAdapter(_)
                | Error::Output { .. }
                | Error::Unrepresentable(_)
        )
    }
}

pub type Result<T> = std::result::Result<T, Error>;
