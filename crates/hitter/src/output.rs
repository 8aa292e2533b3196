//! Output files: never one of the command's inputs, written to a temporary
//! file beside the target and renamed into place, so a failed or interrupted
//! command leaves the old file (or none) rather than half a new one. A device
//! or a pipe is written in place.

use anyhow::{bail, Context, Result};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes `path` through `write`, refusing a path that names one of `inputs`.
pub fn write_output(
    path: &Path,
    inputs: &[&Path],
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> Result<()>,
) -> Result<()> {
    if let Some(input) = inputs.iter().find(|i| runtime::replay::same_file(i, path)) {
        bail!(
            "the output {} is the input {}; choose another path",
            path.display(),
            input.display()
        );
    }
    // A device or a pipe (`/dev/null`, `/dev/stdout`, a FIFO) is written in
    // place: renaming a temporary file over it would replace the device node.
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let mut out = BufWriter::new(file);
        return write(&mut out)
            .and_then(|()| Ok(out.flush()?))
            .with_context(|| format!("cannot write {}", path.display()));
    }
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("output");
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let file = std::fs::File::create(&tmp)
        .with_context(|| format!("cannot create {} (for {})", tmp.display(), path.display()))?;
    let mut out = BufWriter::new(file);
    let written = write(&mut out).and_then(|()| {
        out.flush()?;
        out.get_ref().sync_all()?;
        Ok(())
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp); // the error below is what matters
        return Err(e.context(format!("cannot write {}", path.display())));
    }
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))
}

/// Checks up front that `path` can be written (its folder exists and takes a
/// new file), so a long run does not end by losing its results to a bad path.
pub fn check_writable(path: &Path) -> Result<()> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("output");
    let probe = path.with_file_name(format!(".{name}.{}.probe", std::process::id()));
    std::fs::File::create(&probe).with_context(|| format!("cannot write {}", path.display()))?;
    let _ = std::fs::remove_file(&probe); // created just now; gone or not, nothing depends on it
    Ok(())
}

/// A ball state `x,y,z,vx,vy,vz` (m, m/s) at t = 0, every number finite.
pub fn parse_ball_state(flag: &str, text: &str) -> Result<ball_model::BallState> {
    let values: Vec<f64> = text
        .split(',')
        .map(|f| {
            f.trim()
                .parse::<f64>()
                .with_context(|| format!("{flag}: cannot parse {f:?} as a number"))
        })
        .collect::<Result<_>>()?;
    let [x, y, z, vx, vy, vz] = values[..] else {
        bail!(
            "{flag} `{text}`: expected six numbers x,y,z,vx,vy,vz, got {}",
            values.len()
        );
    };
    let s = ball_model::BallState::new(0.0, [x, y, z], [vx, vy, vz]);
    if !s.is_finite() {
        bail!("{flag} `{text}`: every number must be finite");
    }
    Ok(s)
}
