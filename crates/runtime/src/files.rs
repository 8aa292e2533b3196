//! Output files as every command writes them: never one of the command's
//! inputs, written to a temporary file beside the target and renamed into
//! place, so a failed or interrupted command leaves the old file (or none)
//! rather than half a new one. A device or a pipe is written in place.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output names one of the inputs.
    #[error("the output {output} is the input {input}; choose another path")]
    IsAnInput { output: PathBuf, input: PathBuf },
    /// Creating, writing or renaming failed.
    #[error("cannot {what} {path}: {source}")]
    Io {
        what: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> OutputError + 'a {
    move |source| OutputError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// Two paths naming one file (also through links or `..`).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// An error if `output` names one of `inputs` (checked before long work, so
/// it is refused at once, not after the work).
pub fn refuse_input_as_output(output: &Path, inputs: &[&Path]) -> Result<(), OutputError> {
    match inputs.iter().find(|i| same_file(i, output)) {
        Some(input) => Err(OutputError::IsAnInput {
            output: output.to_path_buf(),
            input: input.to_path_buf(),
        }),
        None => Ok(()),
    }
}

/// Writes `path` through `write`, refusing a path that names one of `inputs`.
/// `write`'s own error passes through; the helper's are [`OutputError`]s.
pub fn write_output<E: From<OutputError>>(
    path: &Path,
    inputs: &[&Path],
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> Result<(), E>,
) -> Result<(), E> {
    refuse_input_as_output(path, inputs)?;
    // A device or a pipe (`/dev/null`, a FIFO) is written in place: renaming
    // a temporary file over it would replace the device node.
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(io("open", path))?;
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        return Ok(out.flush().map_err(io("write", path))?);
    }
    let tmp = sibling(path, "tmp");
    let file = std::fs::File::create(&tmp).map_err(io("create", path))?;
    let mut out = BufWriter::new(file);
    let written = write(&mut out).and_then(|()| {
        out.flush().map_err(io("write", path))?;
        Ok(out.get_ref().sync_all().map_err(io("write", path))?)
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp); // the write's error is what matters
        return Err(e);
    }
    Ok(std::fs::rename(&tmp, path).map_err(io("move the output to", path))?)
}

/// Checks up front that `path` can be written (its folder exists and takes a
/// new file), so a long run does not end by losing its results to a bad path.
pub fn check_writable(path: &Path) -> Result<(), OutputError> {
    let probe = sibling(path, "probe");
    std::fs::File::create(&probe).map_err(io("write", path))?;
    let _ = std::fs::remove_file(&probe); // created just now; nothing depends on it
    Ok(())
}

/// `.NAME.PID.EXT` beside `path`.
fn sibling(path: &Path, ext: &str) -> PathBuf {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("output");
    path.with_file_name(format!(".{name}.{}.{ext}", std::process::id()))
}
