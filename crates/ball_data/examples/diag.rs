//! Signed error components in the 0.3 s bin, before/after bounce split.
use ball_model::evaluation::{true_crossing, PlaneRule};
use ball_model::{BallParams, Estimator, EstimatorSettings, Predictor, Table};
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trajs = ball_data::read_path(&PathBuf::from(&args[1]), None).unwrap();
    let params = args.get(2).map_or(BallParams::default(), |p| BallParams::from_toml_file(p.as_ref()).unwrap());
    let predictor = Predictor::with_params(params).unwrap();
    let tb: f64 = std::env::var("TB").ok().and_then(|s| s.parse().ok()).unwrap_or(0.3);
    let mut rows = vec![];
    for tr in &trajs {
        let clean = tr.clean_samples();
        let plane = (clean.last().unwrap().p.x + 0.03).max(-1.37);
        let Some((tc, yz)) = true_crossing(&clean, plane) else { continue };
        let mut est = Estimator::new(EstimatorSettings::default(), params, Table::default()).unwrap();
        for s in &tr.samples {
            if s.t >= tc { break; }
            let u = est.push(s.t, s.p.into());
            if ((tc - s.t) - tb).abs() > 0.025 { continue; }
            if let Some(e) = u.estimate.filter(|e| e.is_usable()) {
                if let Ok(h) = predictor.predict_to_plane(&e.state, plane) {
                    if h.reached_plane() {
                        rows.push((h.state.p.y - yz[0], h.state.p.z - yz[1], h.state.t - tc, h.bounces.len(), e.state.v.norm(), e.accel.z));
                        if h.bounces.len() == 0 && std::env::var("V").is_ok() { println!("{} t={:.3} tc={:.3} n={} err=({:.3},{:.3}) p={:?} v={:?} a={:?} plane={plane:.3} last={:?}", tr.name, s.t, tc, e.quality.samples, h.state.p.y - yz[0], h.state.p.z - yz[1], e.state.p.as_slice(), e.state.v.as_slice(), e.accel.as_slice(), clean.last().unwrap().p.as_slice()); }
                    }
                }
            }
        }
    }
    let _ = PlaneRule::default();
    for nb in 0..3 {
        let r: Vec<_> = rows.iter().filter(|r| r.3 == nb).collect();
        if r.is_empty() { continue; }
        let n = r.len() as f64;
        let m = |f: &dyn Fn(&&(f64,f64,f64,usize,f64,f64)) -> f64| r.iter().map(|x| f(x)).sum::<f64>() / n;
        let mut e: Vec<f64> = r.iter().map(|x| (x.0*x.0 + x.1*x.1).sqrt()).collect();
        e.sort_by(f64::total_cmp);
        println!("bounces={nb} n={} dy={:.3} dz={:.3} dt={:.4} |dy|={:.3} |dz|={:.3} med={:.3} az={:.2}", r.len(), m(&|x| x.0), m(&|x| x.1), m(&|x| x.2), m(&|x| x.0.abs()), m(&|x| x.1.abs()), e[e.len()/2], m(&|x| x.5));
    }
}
