//! Sweeps estimator/predictor settings over a data set and prints the 0.3 s / 0.2 s figures.
//! `cargo run --release -p ball_data --example sweep -- DIR [params.toml]`; the lists to
//! sweep come from `W` (windows), `PR` (acceleration prior σ, `none` for none), `G`
//! (residual acceleration gains, no-spin model), `NS` (the narrow prior σ of the
//! prior mixture, `none` for the single prior); `MODEL=spin` sweeps the spin model,
//! `NO_NET=1` scores on a table without a net.
use ball_model::evaluation::{evaluate_set, PlaneRule};
use ball_model::{BallParams, EstimatorSettings, Predictor, PredictorSettings, Table};
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trajs = ball_data::read_path(&PathBuf::from(&args[1]), None).unwrap();
    let params = args.get(2).map_or(BallParams::default(), |p| {
        BallParams::from_toml_file(p.as_ref()).unwrap()
    });
    let windows: Vec<usize> = std::env::var("W")
        .unwrap_or("31".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let priors: Vec<Option<f64>> = std::env::var("PR")
        .unwrap_or("4".into())
        .split(',')
        .map(|s| s.parse().ok())
        .collect();
    let gains: Vec<f64> = std::env::var("G")
        .unwrap_or("0,0.5,1".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let spin = std::env::var("MODEL").is_ok_and(|m| m == "spin");
    let (predictor_base, estimator_base) = if spin {
        (PredictorSettings::spin(), EstimatorSettings::spin())
    } else {
        (PredictorSettings::default(), EstimatorSettings::default())
    };
    // Unset: the model's own setting.
    let narrows: Vec<Option<f64>> = match std::env::var("NS") {
        Ok(list) => list.split(',').map(|s| s.parse().ok()).collect(),
        Err(_) => vec![estimator_base.accel_prior_narrow_sigma],
    };
    let table = if std::env::var_os("NO_NET").is_some() {
        Table::without_net()
    } else {
        Table::default()
    };
    for &w in &windows {
        for &pr in &priors {
            for (&ns, &g) in narrows
                .iter()
                .flat_map(|ns| gains.iter().map(move |g| (ns, g)))
            {
                let predictor = Predictor::new(
                    params,
                    table,
                    PredictorSettings {
                        residual_accel_gain: g,
                        ..predictor_base
                    },
                )
                .unwrap();
                let s = EstimatorSettings {
                    window: w,
                    accel_prior_sigma: pr,
                    accel_prior_narrow_sigma: ns,
                    post_bounce_samples: estimator_base.post_bounce_samples.min(w),
                    min_samples: estimator_base.min_samples.min(w),
                    ..estimator_base
                };
                let (_, sum) = evaluate_set(&trajs, &predictor, &s, PlaneRule::default()).unwrap();
                let b3 = sum.bin(0.3).unwrap();
                let b2 = sum.bin(0.2).unwrap();
                println!("w={w:2} prior={pr:?} narrow={ns:?} gain={g}  cov={:.3}  0.3s: {:.2} cm {:.1} ms  0.2s: {:.2} cm {:.1} ms  valid@0.3 {}/{}",
                    sum.coverage, 100.0*b3.pos_median, 1e3*b3.time_median, 100.0*b2.pos_median, 1e3*b2.time_median, b3.valid, b3.frames);
            }
        }
    }
}
