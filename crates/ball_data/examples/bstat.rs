use ball_model::{BallParams, Estimator, SampleEvent};
use std::path::PathBuf;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trajs = ball_data::read_path(&PathBuf::from(&args[1]), None).unwrap();
    let mut hist = [0usize; 6];
    for tr in &trajs {
        let mut est = Estimator::with_params(BallParams::default()).unwrap();
        let mut ev = vec![];
        for (i, s) in tr.samples.iter().enumerate() {
            let u = est.push(s.t, s.p.into());
            if !matches!(u.event, SampleEvent::Accepted) { ev.push((i, u.event, (s.p.z*1000.0).round())); }
        }
        let st = est.stats();
        hist[(st.bounces as usize).min(5)] += 1;
        if st.bounces != 1 || st.outlier_resets > 0 || st.gap_resets > 0 { println!("{} n={} {:?}", tr.name, tr.samples.len(), ev); }
    }
    println!("bounce histogram {:?}", hist);
}
