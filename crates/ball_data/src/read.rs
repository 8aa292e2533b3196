use crate::error::{io_err, DataError};
use crate::formats::{self, Format};
use ball_model::Trajectory;
use std::path::{Path, PathBuf};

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
    parse_text(&text, path, format)
}

/// Parses a recording's text; `path` names it in errors and trajectory names.
/// `format: None` detects it from the header.
pub fn parse_text(
    text: &str,
    path: &Path,
    format: Option<Format>,
) -> Result<Vec<Trajectory>, DataError> {
    let format = match format {
        Some(f) => f,
        None => Format::detect(text).ok_or_else(|| DataError::UnknownFormat {
            path: path.to_path_buf(),
        })?,
    };
    let trajs = match format {
        Format::Csv => vec![formats::parse_tcsv(text, path)?],
        Format::Tt3d => vec![formats::parse_tt3d(text, path)?],
        Format::Spindoe => vec![formats::parse_spindoe(text, path)?],
        Format::Mpi => formats::parse_mpi(text, path)?,
        Format::Vicon => vec![formats::parse_vicon(text, path)?],
    };
    if trajs.iter().all(|t| t.samples.is_empty()) {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(trajs)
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
