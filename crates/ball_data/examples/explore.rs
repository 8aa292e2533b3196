//! Scores one data set with any estimator and predictor settings, the way
//! the figures of docs/figures.md were explored:
//! `cargo run --release -p ball_data --example explore -- DIR` prints the
//! coverage and the median position [cm] / time [ms] error at 0.1-0.5 s.
//! Environment: `EST` and `PRED` are TOML overrides of `EstimatorSettings`
//! and `PredictorSettings` (e.g. `EST='window=120
//! window_span=0.25'`), `NOPRIOR=1` drops the acceleration prior, `P` a
//! parameter file, `NO_NET=1` a table without a net, `FIT=1` fits the
//! parameters for prediction first (in sample), `CV=1` runs 5-fold
//! cross-validation against HITTER's plain method instead, `DIAG=1` prints
//! the error components per horizon.
use ball_model::evaluation::{evaluate_set, PlaneRule};
use ball_model::{BallParams, EstimatorSettings, Predictor, PredictorSettings, Table};
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trajs = ball_data::read_path(&PathBuf::from(&args[1]), None).unwrap();
    let params = std::env::var("P").map_or(BallParams::default(), |p| {
        BallParams::from_toml_file(p.as_ref()).unwrap()
    });
    let mut est: EstimatorSettings =
        toml::from_str(&std::env::var("EST").unwrap_or_default()).unwrap();
    let pred: PredictorSettings =
        toml::from_str(&std::env::var("PRED").unwrap_or_default()).unwrap();
    if std::env::var_os("NOPRIOR").is_some() {
        est.accel_prior_sigma = None;
    }
    let table = if std::env::var_os("NO_NET").is_some() {
        Table::without_net()
    } else {
        Table::default()
    };
    if std::env::var_os("CV").is_some() {
        cv(&trajs, params, est, pred);
        return;
    }
    let mut params = params;
    if std::env::var_os("FIT").is_some() {
        let t0 = std::time::Instant::now();
        let keys = ball_model::identify_prediction::FitKey::for_model(pred.model);
        let mut trajs = trajs.clone();
        if std::env::var_os("NO_NET").is_some() {
            for t in &mut trajs {
                t.table = Some(Table::without_net());
            }
        }
        let r = ball_model::identify_prediction::identify_for_prediction(
            &trajs,
            &[params],
            keys,
            &pred,
            &est,
            &Default::default(),
        )
        .unwrap();
        eprint!("{r}");
        eprintln!("fit took {:.1} s", t0.elapsed().as_secs_f64());
        params = r.params;
    }
    let predictor = Predictor::new(params, table, pred).unwrap();
    if std::env::var_os("DIAG").is_some() {
        for h in [0.1, 0.2, 0.3, 0.4, 0.5] {
            diag(&trajs, &predictor, &est, h);
        }
    }
    let (_, sum) = evaluate_set(&trajs, &predictor, &est, PlaneRule::default()).unwrap();
    let mut line = format!("cov {:.1} |", 100.0 * sum.coverage);
    for h in [0.1, 0.2, 0.3, 0.4, 0.5] {
        let b = sum.bin(h).unwrap();
        line += &format!(" {:.2}/{:.1}", 100.0 * b.pos_median, 1e3 * b.time_median);
    }
    println!("{line}");
}

/// DIAG: per-frame errors at horizon H (±25 ms): components and fit sizes.
#[allow(dead_code)]
pub fn diag(
    trajs: &[ball_model::Trajectory],
    predictor: &Predictor,
    est: &EstimatorSettings,
    h: f64,
) {
    use ball_model::evaluation::scoring_plane;
    let mut rows = vec![];
    for traj in trajs {
        let Some((plane_x, t_cross, yz)) = scoring_plane(traj, PlaneRule::default()) else {
            continue;
        };
        let mut e =
            ball_model::Estimator::new(*est, *predictor.params(), *predictor.table()).unwrap();
        for s in traj
            .samples
            .iter()
            .filter(|s| s.t.is_finite() && s.t < t_cross)
        {
            let u = e.push(s.t, s.p.into());
            if ((t_cross - s.t) - h).abs() > 0.025 {
                continue;
            }
            let Some(est) = u.estimate.filter(|e| e.is_usable()) else {
                continue;
            };
            let Ok(hit) = predictor.predict_estimate(&est, plane_x) else {
                continue;
            };
            if !hit.reached_plane() {
                continue;
            }
            rows.push((
                hit.state.p.y - yz[0],
                hit.state.p.z - yz[1],
                hit.state.t - t_cross,
                est.quality.samples,
                hit.bounces.len(),
                s.p.x,
                est.state.v.norm(),
            ));
        }
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let n = rows.len();
    eprintln!("h={h}: {n} frames; median |dy| {:.2} cm, |dz| {:.2} cm, dy {:.2}, dz {:.2}, dt {:.1} ms; median samples {}, bounces>=1 {:.0}%, x {:.2}, speed {:.1}",
        100.0*med(rows.iter().map(|r| r.0.abs()).collect()), 100.0*med(rows.iter().map(|r| r.1.abs()).collect()),
        100.0*med(rows.iter().map(|r| r.0).collect()), 100.0*med(rows.iter().map(|r| r.1).collect()),
        1e3*med(rows.iter().map(|r| r.2).collect()), med(rows.iter().map(|r| r.3 as f64).collect()),
        100.0*rows.iter().filter(|r| r.4>=1).count() as f64/n as f64, med(rows.iter().map(|r| r.5).collect()), med(rows.iter().map(|r| r.6).collect()));
}

fn cv(
    trajs: &[ball_model::Trajectory],
    params: BallParams,
    est: EstimatorSettings,
    pred: PredictorSettings,
) {
    use ball_model::crossval::*;
    let methods = [
        CvMethod::fitted("fitted", pred, est),
        CvMethod::hitter_plain(),
    ];
    // As `hitter ball eval --cv`: the regression's start and the defaults'
    // (`params` only matters to the FIT path).
    let _ = params;
    let r = cross_validate(trajs, 5, PlaneRule::default(), &methods, |tr| {
        use ball_model::identify_prediction::{fit_recordings, Objective};
        fit_recordings(tr, pred.model, Objective::Prediction, &pred, &est)
            .map(|r| r.params)
            .map_err(|e| e.to_string())
    })
    .unwrap();
    let s = r.method("fitted").unwrap();
    let mut line = format!("cov {:.1} |", 100.0 * s.coverage);
    for h in HORIZONS {
        let b = s.bin(h).unwrap();
        line += &format!(" {:.2}/{:.1}", 100.0 * b.pos_median, 1e3 * b.time_median);
    }
    let worse: Vec<String> = r
        .compare("fitted", "hitter", 0.001, 0.0005)
        .unwrap()
        .iter()
        .filter(|c| !c.no_worse)
        .map(|c| {
            format!(
                "{:.1}s {:+.2}cm {:+.1}ms",
                c.t_before,
                100.0 * c.position_diff,
                1e3 * c.time_diff
            )
        })
        .collect();
    println!("{line} | worse: {}", worse.join(", "));
}
