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

/// Reads one file, or every `.csv` file below a directory (its
/// subdirectories too, to [`MAX_DEPTH`] levels; sorted by path; `index.csv`
/// files are catalogues, not trajectories). `format: None` detects each
/// file's format from its header.
pub fn read_path(path: &Path, format: Option<Format>) -> Result<Vec<Trajectory>, DataError> {
    if path.is_dir() {
        let mut files = Vec::new();
        collect_csv(path, 0, &mut files)?;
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

/// How deep [`read_path`] looks below a directory (a bound, so a link
/// pointing back up cannot make it recurse for ever).
pub const MAX_DEPTH: usize = 8;

fn collect_csv(dir: &Path, depth: usize, files: &mut Vec<PathBuf>) -> Result<(), DataError> {
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let p = entry.map_err(io_err(dir))?.path();
        if p.is_dir() {
            if depth < MAX_DEPTH {
                collect_csv(&p, depth + 1, files)?;
            }
        } else if p.extension().is_some_and(|e| e == "csv")
            && p.file_name().is_some_and(|n| n != "index.csv")
        {
            files.push(p);
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    fn write_csv(path: &Path, x0: f64) {
        let rows: String = (0..5)
            .map(|k| format!("{},{},0.1,0.3\n", k as f64 / 360.0, x0 - 0.01 * k as f64))
            .collect();
        std::fs::write(path, format!("t,x,y,z\n{rows}")).unwrap();
    }

    #[test]
    fn a_directory_is_read_with_its_subdirectories_in_path_order() {
        let dir = tempfile::tempdir().unwrap();
        let nested = dir.path().join("3D_gt").join("day2");
        std::fs::create_dir_all(&nested).unwrap();
        write_csv(&dir.path().join("3D_gt").join("b.csv"), 1.0);
        write_csv(&nested.join("a.csv"), 2.0);
        std::fs::write(dir.path().join("index.csv"), "not,a,trajectory\n").unwrap();
        let trajs = read_path(dir.path(), None).unwrap();
        assert_eq!(trajs.len(), 2);
        // Sorted by path: 3D_gt/b.csv before 3D_gt/day2/a.csv.
        assert_eq!(trajs[0].samples[0].p.x, 1.0);
        assert_eq!(trajs[1].samples[0].p.x, 2.0);
    }

    #[test]
    fn a_directory_without_recordings_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("empty")).unwrap();
        assert!(matches!(
            read_path(dir.path(), None),
            Err(DataError::Empty { .. })
        ));
    }
}
