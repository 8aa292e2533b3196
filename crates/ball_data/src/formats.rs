use crate::error::{number, shorten, DataError};
use ball_model::{Estimator, EstimatorSettings, Sample, SampleEvent, Table, Trajectory};
use nalgebra::Vector3;
use std::collections::BTreeMap;
use std::path::Path;

/// A recording format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `t,x,y,z` in the table frame.
    Csv,
    /// TT3D 3-D ground truth, `Timestamp,X,Y,Z`.
    Tt3d,
    /// SpinDOE, `t;x;y;z` without header, spin in `index.csv` beside it.
    Spindoe,
    /// MPI-IS launcher data, `all_trajectories.csv`.
    Mpi,
    /// G1 lab Vicon logs (mocap bridge or RobotBridge3).
    Vicon,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "csv" => Ok(Self::Csv),
            "tt3d" => Ok(Self::Tt3d),
            "spindoe" => Ok(Self::Spindoe),
            "mpi" => Ok(Self::Mpi),
            "vicon" => Ok(Self::Vicon),
            other => Err(format!(
                "unknown format {other:?}: use tt3d, spindoe, mpi, vicon or csv"
            )),
        }
    }
}

impl Format {
    /// Detects the format from the first line.
    pub fn detect(text: &str) -> Option<Self> {
        let first = text.lines().next()?.trim().to_ascii_lowercase();
        let header: Vec<&str> = first.split(',').map(str::trim).collect();
        if header == ["t", "x", "y", "z"] {
            Some(Self::Csv)
        } else if header == ["timestamp", "x", "y", "z"] {
            Some(Self::Tt3d)
        } else if first.starts_with("file,traj,t_s") {
            Some(Self::Mpi)
        } else if header.contains(&"ball_x_m") || header.contains(&"vicon_time_s") {
            Some(Self::Vicon)
        } else if first.split(';').count() == 4
            && first.split(';').all(|f| f.trim().parse::<f64>().is_ok())
        {
            Some(Self::Spindoe)
        } else {
            None
        }
    }
}

fn reader(text: &str, delimiter: u8, headers: bool) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .delimiter(delimiter)
        .has_headers(headers)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes())
}

fn csv_err(path: &Path, e: csv::Error) -> DataError {
    let line = e.position().map_or(0, |p| p.line());
    DataError::Parse {
        path: path.to_path_buf(),
        line,
        message: e.to_string(),
    }
}

/// Iterates records with their line numbers, checking the field count.
fn records<'a>(
    rdr: &'a mut csv::Reader<&'a [u8]>,
    path: &'a Path,
    fields: usize,
) -> impl Iterator<Item = Result<(u64, csv::StringRecord), DataError>> + 'a {
    rdr.records().map(move |r| {
        let rec = r.map_err(|e| csv_err(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() < fields {
            return Err(DataError::Parse {
                path: path.to_path_buf(),
                line,
                message: format!("expected {fields} fields, found {}", rec.len()),
            });
        }
        Ok((line, rec))
    })
}

fn check_header(text: &str, path: &Path, expected: &'static str) -> Result<(), DataError> {
    let first = text
        .lines()
        .next()
        .unwrap_or("")
        .trim()
        .trim_start_matches('\u{feff}');
    let norm: Vec<String> = first
        .split(',')
        .map(|s| s.trim().to_ascii_lowercase())
        .collect();
    let want: Vec<&str> = expected.split(',').collect();
    if norm.iter().map(String::as_str).eq(want.iter().copied()) {
        Ok(())
    } else {
        Err(DataError::Header {
            path: path.to_path_buf(),
            found: shorten(first),
            expected,
        })
    }
}

fn name(path: &Path) -> String {
    path.display().to_string()
}

pub(crate) fn parse_tcsv(text: &str, path: &Path) -> Result<Trajectory, DataError> {
    check_header(text, path, "t,x,y,z")?;
    let mut rdr = reader(text, b',', true);
    let mut traj = Trajectory {
        name: name(path),
        ..Default::default()
    };
    for rec in records(&mut rdr, path, 4) {
        let (line, r) = rec?;
        let v = |i: usize, c: &str| number(&r[i], path, line, c);
        let t = v(0, "t")?;
        // A position may be missing (NaN: the ball was not seen); a time may
        // not: it orders the samples and every consumer divides by it.
        if !t.is_finite() {
            return Err(DataError::Parse {
                path: path.to_path_buf(),
                line,
                message: format!("column `t`: {t} is not a time (every row needs a finite t)"),
            });
        }
        traj.samples
            .push(Sample::new(t, [v(1, "x")?, v(2, "y")?, v(3, "z")?]));
    }
    Ok(traj)
}

/// Rotates about z by ±90° so that travel along +/-Y becomes travel toward -x.
fn along_y_to_table(traj: &mut Trajectory) {
    let clean = traj.clean_samples();
    let toward_minus_y = match (clean.first(), clean.last()) {
        (Some(a), Some(b)) => b.p.y < a.p.y,
        _ => true,
    };
    let rot = |v: &mut Vector3<f64>| {
        let (x, y) = (v.x, v.y);
        if toward_minus_y {
            // (X, Y) -> (Y, -X): a rotation by -90° about z.
            v.x = y;
            v.y = -x;
        } else {
            // (X, Y) -> (-Y, X): a rotation by +90° about z.
            v.x = -y;
            v.y = x;
        }
    };
    traj.samples.iter_mut().for_each(|s| rot(&mut s.p));
    if let Some(w) = traj.spin.as_mut() {
        rot(w);
    }
}

pub(crate) fn parse_tt3d(text: &str, path: &Path) -> Result<Trajectory, DataError> {
    check_header(text, path, "timestamp,x,y,z")?;
    let mut rdr = reader(text, b',', true);
    let mut traj = Trajectory {
        name: name(path),
        ..Default::default()
    };
    let mut t0 = None;
    for rec in records(&mut rdr, path, 4) {
        let (line, r) = rec?;
        let v = |i: usize, c: &str| number(&r[i], path, line, c);
        let t = v(0, "Timestamp")?;
        let t0 = *t0.get_or_insert(t);
        traj.samples
            .push(Sample::new(t - t0, [v(1, "X")?, v(2, "Y")?, v(3, "Z")?]));
    }
    along_y_to_table(&mut traj);
    Ok(traj)
}

/// SpinDOE's ball-centre z at the bounce is ≈ -3 mm (SOURCE.md), so its table
/// surface sits 23 mm below its z = 0.
const SPINDOE_Z_OFFSET: f64 = 0.023;

pub(crate) fn parse_spindoe(text: &str, path: &Path) -> Result<Trajectory, DataError> {
    let mut rdr = reader(text, b';', false);
    let mut traj = Trajectory {
        name: name(path),
        spin: spindoe_spin(path)?,
        // The launcher set-up had no net: 43% of its balls cross the net
        // line below the net's top.
        table: Some(Table::without_net()),
        ..Default::default()
    };
    for rec in records(&mut rdr, path, 4) {
        let (line, r) = rec?;
        let v = |i: usize, c: &str| number(&r[i], path, line, c);
        traj.samples.push(Sample::new(
            v(0, "t")?,
            [v(1, "x")?, v(2, "y")?, v(3, "z")? + SPINDOE_Z_OFFSET],
        ));
    }
    along_y_to_table(&mut traj);
    Ok(traj)
}

/// The spin label of a SpinDOE file `NNN.csv` from `index.csv` beside it.
fn spindoe_spin(path: &Path) -> Result<Option<Vector3<f64>>, DataError> {
    let Some(number_in_name) = path
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.parse::<u32>().ok())
    else {
        return Ok(None);
    };
    let index = path.with_file_name("index.csv");
    let Ok(text) = std::fs::read_to_string(&index) else {
        return Ok(None);
    };
    let mut rdr = reader(&text, b',', true);
    for rec in records(&mut rdr, &index, 4) {
        let (line, r) = rec?;
        if r[0].trim().parse::<u32>().ok() == Some(number_in_name) {
            let v = |i: usize, c: &str| number(&r[i], &index, line, c);
            return Ok(Some(Vector3::new(
                v(1, "x_spin")?,
                v(2, "y_spin")?,
                v(3, "z_spin")?,
            )));
        }
    }
    Ok(None)
}

/// MPI-IS: x = 0 at the launcher-side end line, z above the floor with the table
/// top at ≈ 0.74 m (bounce ball-centre z ≈ 0.76 m), shots toward +x.
const MPI_HALF_LENGTH: f64 = 1.37;
const MPI_TABLE_Z: f64 = 0.74;

pub(crate) fn parse_mpi(text: &str, path: &Path) -> Result<Vec<Trajectory>, DataError> {
    let mut rdr = reader(text, b',', true);
    let mut groups: BTreeMap<(String, u32), Trajectory> = BTreeMap::new();
    for rec in records(&mut rdr, path, 6) {
        let (line, r) = rec?;
        let traj_no = r[1].parse::<u32>().map_err(|_| DataError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!("column `traj`: cannot parse {:?} as an integer", &r[1]),
        })?;
        let v = |i: usize, c: &str| number(&r[i], path, line, c);
        let (t, x, y, z) = (v(2, "t_s")?, v(3, "x_m")?, v(4, "y_m")?, v(5, "z_m")?);
        let key = (r[0].to_string(), traj_no);
        let traj = groups.entry(key.clone()).or_insert_with(|| Trajectory {
            name: format!("{}#{}/{}", name(path), key.0, key.1),
            ..Default::default()
        });
        traj.samples
            .push(Sample::new(t, [MPI_HALF_LENGTH - x, -y, z - MPI_TABLE_Z]));
    }
    Ok(groups.into_values().collect())
}

/// The G1 lab's table centre is at x = 1.365 m of the mocap world frame and its
/// top at z ≈ 0.74 m (SOURCE.md of pingpong-g1-vicon).
const VICON_TABLE_X: f64 = 1.365;
const VICON_TABLE_Z: f64 = 0.74;
const VICON_RATE_HZ: f64 = 300.0;

pub(crate) fn parse_vicon(text: &str, path: &Path) -> Result<Trajectory, DataError> {
    let mut rdr = reader(text, b',', true);
    let headers = rdr.headers().map_err(|e| csv_err(path, e))?.clone();
    let col = |names: &[&str]| {
        names
            .iter()
            .find_map(|n| headers.iter().position(|h| h == *n))
    };
    let missing = |what: &'static str| DataError::Header {
        path: path.to_path_buf(),
        found: shorten(&headers.iter().collect::<Vec<_>>().join(",")),
        expected: what,
    };
    let time_col = col(&["vicon_time_s"]);
    let frame_col = col(&["frame_number"]);
    if time_col.is_none() && frame_col.is_none() {
        return Err(missing("a vicon_time_s or frame_number column"));
    }
    let xyz = [
        col(&["ball_x_m", "x_m"]).ok_or_else(|| missing("ball_x_m or x_m"))?,
        col(&["ball_y_m", "y_m"]).ok_or_else(|| missing("ball_y_m or y_m"))?,
        col(&["ball_z_m", "z_m"]).ok_or_else(|| missing("ball_z_m or z_m"))?,
    ];
    let valid_col = col(&["ball_valid", "valid"]);
    let occluded_col = col(&["ball_occluded", "occluded"]);
    let mut traj = Trajectory {
        name: name(path),
        ..Default::default()
    };
    let mut t0 = None;
    for rec in records(&mut rdr, path, headers.len()) {
        let (line, r) = rec?;
        let v = |i: usize| number(&r[i], path, line, &headers[i]);
        // The frame clock is the true capture time; host times carry receive jitter.
        let t_abs = match time_col {
            Some(c) => v(c)?,
            None => v(frame_col.expect("checked above"))? / VICON_RATE_HZ,
        };
        let t = t_abs - *t0.get_or_insert(t_abs);
        let flag = |c: Option<usize>, good: f64| -> Result<bool, DataError> {
            Ok(c.map_or(Ok(good), v)? == good)
        };
        let ok = flag(valid_col, 1.0)? && flag(occluded_col, 0.0)?;
        let p = if ok {
            [
                v(xyz[0])? - VICON_TABLE_X,
                v(xyz[1])?,
                v(xyz[2])? - VICON_TABLE_Z,
            ]
        } else {
            [f64::NAN; 3]
        };
        traj.samples.push(Sample::new(t, p));
    }
    traj.orient_toward_negative_x();
    cut_at_first_contact(&mut traj);
    Ok(traj)
}

/// Drops everything from the first catch, hit or floor bounce on: the sample
/// where the first run of outliers began that made the estimator restart.
fn cut_at_first_contact(traj: &mut Trajectory) {
    let Ok(mut est) = Estimator::with_params(Default::default()) else {
        return;
    };
    let settings = EstimatorSettings::default();
    let mut run_start = None;
    let mut flying = false;
    for (i, s) in traj.samples.iter().enumerate() {
        let up = est.push(s.t, s.p.into());
        flying |= up
            .estimate
            .is_some_and(|e| e.quality.in_flight && e.state.v.norm() > 2.0);
        match up.event {
            SampleEvent::Outlier if run_start.is_none() => run_start = Some(i),
            SampleEvent::Accepted | SampleEvent::Bounce => run_start = None,
            SampleEvent::OutlierReset if flying => {
                let cut = run_start.unwrap_or(i + 1 - settings.outlier_run);
                traj.samples.truncate(cut);
                return;
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn tcsv_empty_and_nan_fields_are_invalid_samples() {
        let t = parse_tcsv(
            "t,x,y,z\n0,1,2,3\n0.1,,2,3\n0.2,nan,NaN,1\n",
            &PathBuf::from("a.csv"),
        )
        .unwrap();
        assert_eq!(t.samples.len(), 3);
        assert!(t.samples[0].is_valid());
        assert!(!t.samples[1].is_valid() && !t.samples[2].is_valid());
    }

    #[test]
    fn tcsv_bad_number_names_file_and_line() {
        let err =
            parse_tcsv("t,x,y,z\n0,1,2,3\n0.1,abc,2,3\n", &PathBuf::from("in.csv")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("in.csv:3:"), "{msg}");
        assert!(msg.contains("abc"), "{msg}");
    }

    /// Issue 23: `log from-csv` wrote `"t": null` for a NaN or inf time and
    /// reported success; the log then could not be replayed.
    #[test]
    fn issue_23_a_non_finite_time_names_file_and_line() {
        for t in ["nan", "inf", "-inf", ""] {
            let text = format!("t,x,y,z\n0,1,2,3\n{t},1,2,3\n");
            let msg = parse_tcsv(&text, &PathBuf::from("in.csv"))
                .unwrap_err()
                .to_string();
            assert!(
                msg.starts_with("in.csv:3:") && msg.contains("finite t"),
                "{msg}"
            );
        }
    }

    /// Issue 23: 301-digit numbers and 3 MB header lines were echoed whole.
    #[test]
    fn issue_23_long_values_are_cut_in_errors() {
        let long = "9".repeat(301);
        let text = format!("t,x,y,z\n0,{long}x,2,3\n");
        let msg = parse_tcsv(&text, &PathBuf::from("in.csv"))
            .unwrap_err()
            .to_string();
        assert!(msg.len() < 200 && msg.contains("(302 bytes)"), "{msg}");
        let header = "h".repeat(3 << 20);
        let msg = parse_tcsv(&format!("{header}\n"), &PathBuf::from("in.csv"))
            .unwrap_err()
            .to_string();
        assert!(msg.len() < 200, "{} bytes", msg.len());
    }

    #[test]
    fn tcsv_bad_header_is_an_error() {
        let err = parse_tcsv("time,x,y,z\n0,1,2,3\n", &PathBuf::from("in.csv")).unwrap_err();
        assert!(matches!(err, DataError::Header { .. }), "{err}");
    }

    #[test]
    fn tcsv_short_row_is_an_error() {
        let err = parse_tcsv("t,x,y,z\n0,1,2\n", &PathBuf::from("in.csv")).unwrap_err();
        assert!(err.to_string().starts_with("in.csv:2:"), "{err}");
    }

    #[test]
    fn tt3d_is_rotated_to_fly_toward_minus_x() {
        let text = "Timestamp,X,Y,Z\n10.0,0.1,1.0,0.3\n10.01,0.1,0.9,0.3\n";
        let t = parse_tt3d(text, &PathBuf::from("001.csv")).unwrap();
        assert_eq!(t.samples[0].t, 0.0);
        assert!(t.samples[1].p.x < t.samples[0].p.x);
        // (X, Y) = (0.1, 1.0) -> (1.0, -0.1)
        assert!((t.samples[0].p - Vector3::new(1.0, -0.1, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn formats_are_detected() {
        assert_eq!(Format::detect("t,x,y,z\n"), Some(Format::Csv));
        assert_eq!(Format::detect("Timestamp,X,Y,Z\n"), Some(Format::Tt3d));
        assert_eq!(
            Format::detect("0.000;0.006;0.946;0.241\n"),
            Some(Format::Spindoe)
        );
        assert_eq!(Format::detect("file,traj,t_s,x_m\n"), Some(Format::Mpi));
        assert_eq!(
            Format::detect("host_time_s,elapsed_s,frame_number,ball_x_m\n"),
            Some(Format::Vicon)
        );
        assert_eq!(Format::detect("hello\n"), None);
    }
}
