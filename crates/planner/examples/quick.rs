use ball_model::BallState;
use planner::*;
fn main() {
    let p = StrikePlanner::new(PlannerConfig::default()).unwrap();
    let ball = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2]);
    let c = p.plan_state(&ball);
    println!("{c:#?}");
    if let Ok(c) = c {
        let v = outgoing_velocity(&c.v_in, &c.racket_vel, &c.racket_normal, p.config().ball.racket_restitution);
        let s = BallState { t: 0.0, p: c.racket_pos, v };
        let land = p.flight_predictor().predict_to_plane(&s, 5.0).unwrap();
        println!("landing {:?}", land.bounces.as_slice().first().map(|b| (b.t, b.p)));
    }
}
