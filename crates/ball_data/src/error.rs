//! The errors of reading recordings, and the field parser every format shares.

use std::path::{Path, PathBuf};

/// Errors reading recordings. Every variant names the file; parse errors the line.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Parse {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{path}: unexpected header {found:?}; expected {expected}")]
    Header {
        path: PathBuf,
        found: String,
        expected: &'static str,
    },
    #[error("{path}: cannot tell the format (use --format tt3d|spindoe|mpi|vicon|csv)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: no trajectory in it")]
    Empty { path: PathBuf },
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DataError + '_ {
    move |source| DataError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Parses a number; empty and `nan` (any case) are an invalid sample (NaN).
pub(crate) fn number(field: &str, path: &Path, line: u64, column: &str) -> Result<f64, DataError> {
    let f = field.trim();
    if f.is_empty() || f.eq_ignore_ascii_case("nan") {
        return Ok(f64::NAN);
    }
    f.parse::<f64>().map_err(|_| DataError::Parse {
        path: path.to_path_buf(),
        line,
        message: format!(
            "column `{column}`: cannot parse {:?} as a number",
            shorten(f)
        ),
    })
}

/// At most 60 characters of a value quoted in an error, so a 3 MB header line
/// or a 301-digit number does not flood the terminal.
pub(crate) fn shorten(text: &str) -> String {
    const KEEP: usize = 60;
    match text.char_indices().nth(KEEP) {
        Some((cut, _)) => format!("{}... ({} bytes)", &text[..cut], text.len()),
        None => text.to_string(),
    }
}
