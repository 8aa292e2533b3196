//! Observation rows from a CSV file (`hitter policy run --obs`): one
//! observation per line, `dim` comma-separated finite numbers, no header.

use crate::PolicyError;
use std::path::Path;

/// Reads every non-blank line of `path` as one observation of `dim` values.
pub fn read_observations(path: &Path, dim: usize) -> Result<Vec<Vec<f32>>, PolicyError> {
    let text = std::fs::read_to_string(path).map_err(|source| PolicyError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_observations(&text, dim, &path.display().to_string())
}

/// As [`read_observations`] from text; `origin` names it in errors
/// (`origin:line: ...`).
pub fn parse_observations(
    text: &str,
    dim: usize,
    origin: &str,
) -> Result<Vec<Vec<f32>>, PolicyError> {
    let bad = |line: usize, message: String| PolicyError::Input {
        origin: format!("{origin}:{line}"),
        message,
    };
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row: Vec<f32> = line
            .split(',')
            .map(|f| {
                let f = f.trim();
                f.parse::<f32>().map_err(|_| {
                    // At most 60 characters of the value: a field can be megabytes long.
                    let shown: String = f.chars().take(60).collect();
                    let more = if shown.len() < f.len() { "..." } else { "" };
                    bad(i + 1, format!("cannot parse {shown:?}{more} as a number"))
                })
            })
            .collect::<Result<_, _>>()?;
        if row.len() != dim {
            return Err(bad(
                i + 1,
                format!("{} values, the policy takes {dim}", row.len()),
            ));
        }
        if row.iter().any(|v| !v.is_finite()) {
            return Err(bad(i + 1, "non-finite observation".into()));
        }
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse_and_bad_lines_name_their_line() {
        let rows = parse_observations("1,2,3\n\n 4 , 5,6\n", 3, "o.csv").unwrap();
        assert_eq!(rows, vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]);
        for (text, needle) in [
            ("1,2\n", "o.csv:1: 2 values, the policy takes 3"),
            ("1,2,3\n1,x,3\n", "o.csv:2: cannot parse \"x\""),
            ("1,inf,3\n", "o.csv:1: non-finite"),
            ("1,NaN,3\n", "o.csv:1: non-finite"),
        ] {
            let err = parse_observations(text, 3, "o.csv")
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{err}");
        }
    }
}
