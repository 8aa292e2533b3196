use crate::formats::{self, Format};
use ball_model::{Sample, Trajectory};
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
        message: format!("column `{column}`: cannot parse {f:?} as a number"),
    })
}

/// Reads the project's `t,x,y,z` CSV (table frame, recorded order). Empty or
/// `nan` fields give an invalid sample; any other unparsable field is an error.
pub fn read_tcsv(path: &Path) -> Result<Trajectory, DataError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    formats::parse_tcsv(&text, path)
}

/// Reads one file or every `.csv` file of a directory (sorted by name).
/// `format: None` detects it from the header.
pub fn read_path(path: &Path, format: Option<Format>) -> Result<Vec<Trajectory>, DataError> {
    if path.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(io_err(path))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|e| e == "csv")
                    && p.file_name().is_some_and(|n| n != "index.csv")
            })
            .collect();
        files.sort();
        let mut out = Vec::new();
        for f in files {
            out.extend(read_file(&f, format)?);
        }
        if out.is_empty() {
            return Err(DataError::Empty {
                path: path.to_path_buf(),
            });
        }
        return Ok(out);
    }
    read_file(path, format)
}

/// [`read_path`] over several paths, concatenated.
pub fn read_paths(paths: &[PathBuf], format: Option<Format>) -> Result<Vec<Trajectory>, DataError> {
    let mut out = Vec::new();
    for p in paths {
        out.extend(read_path(p, format)?);
    }
    Ok(out)
}

fn read_file(path: &Path, format: Option<Format>) -> Result<Vec<Trajectory>, DataError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let format = match format {
        Some(f) => f,
        None => Format::detect(&text).ok_or_else(|| DataError::UnknownFormat {
            path: path.to_path_buf(),
        })?,
    };
    let trajs = match format {
        Format::Csv => vec![formats::parse_tcsv(&text, path)?],
        Format::Tt3d => vec![formats::parse_tt3d(&text, path)?],
        Format::Spindoe => vec![formats::parse_spindoe(&text, path)?],
        Format::Mpi => formats::parse_mpi(&text, path)?,
        Format::Vicon => vec![formats::parse_vicon(&text, path)?],
    };
    if trajs.iter().all(|t| t.samples.is_empty()) {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(trajs)
}

pub(crate) fn sample(t: f64, p: [f64; 3]) -> Sample {
    Sample::new(t, p)
}
