//! `hitter plan`: one strike from a ball state, or the rally state machine over
//! a recorded trajectory.

use anyhow::{Context, Result};
use ball_model::EstimatorSettings;
use clap::{ArgGroup, Args};
use planner::{Frame, PlannerConfig, Rally, StrikeCommand, StrikePlanner};
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
#[command(group(ArgGroup::new("source").required(true).args(["state", "input"])))]
pub struct PlanArgs {
    /// Ball state `x,y,z,vx,vy,vz` (m, m/s, table frame) at t = 0.
    #[arg(
        long,
        value_name = "x,y,z,vx,vy,vz",
        allow_hyphen_values = true,
        requires = "json"
    )]
    state: Option<String>,
    /// Print one JSON object (with --state). Times are seconds from the state.
    #[arg(long)]
    json: bool,
    /// Recorded samples `t,x,y,z` for the rally state machine (one output row per frame).
    #[arg(long, value_name = "IN.csv", requires = "output")]
    input: Option<PathBuf>,
    /// Output of the state machine, one row per input row.
    #[arg(long, value_name = "OUT.csv")]
    output: Option<PathBuf>,
    /// Planner configuration (TOML; see `PlannerConfig`).
    #[arg(long, value_name = "C.toml")]
    config: Option<PathBuf>,
}

pub fn run(a: PlanArgs) -> Result<ExitCode> {
    let config = match &a.config {
        Some(p) => PlannerConfig::from_toml_file(p)
            .with_context(|| format!("reading --config {}", p.display()))?,
        None => PlannerConfig::default(),
    };
    if let Some(state) = &a.state {
        return plan_state(state, config);
    }
    let (input, output) = (
        a.input.expect("clap group"),
        a.output.expect("clap requires"),
    );
    plan_recording(&input, &output, config)?;
    Ok(ExitCode::SUCCESS)
}

fn vec3(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The JSON form of a command; times relative to `t0`.
pub fn command_json(c: &StrikeCommand, t0: f64) -> serde_json::Value {
    let q = c.racket_quat.into_inner();
    json!({
        "t_strike": c.t_strike - t0,
        "racket_pos": vec3(&c.racket_pos),
        "racket_vel": vec3(&c.racket_vel),
        "racket_normal": vec3(&c.racket_normal),
        "racket_quat_wxyz": [q.w, q.i, q.j, q.k],
        "base_target": c.base_target,
        "swing": c.swing.as_str(),
        "v_in": vec3(&c.v_in),
        "v_out": vec3(&c.v_out),
        "landing": vec3(&c.landing),
        "flight_time": c.flight_time,
        "constrained": c.constrained,
    })
}

fn plan_state(text: &str, config: PlannerConfig) -> Result<ExitCode> {
    let state = crate::parse_state(text)?;
    let planner = StrikePlanner::new(config)?;
    match planner.plan_state(&state) {
        Ok(cmd) => {
            println!("{}", command_json(&cmd, state.t));
            Ok(ExitCode::SUCCESS)
        }
        Err(reason) => {
            println!("{}", json!({ "error": reason.to_string() }));
            Ok(ExitCode::from(crate::EXIT_NO_STRIKE))
        }
    }
}

const HEADER: &str = "t,state,valid,t_strike,racket_x,racket_y,racket_z,racket_vx,racket_vy,racket_vz,\
normal_x,normal_y,normal_z,quat_w,quat_x,quat_y,quat_z,base_x,base_y,swing,landing_x,landing_y,landing_z,strikes,reason";

fn plan_recording(
    input: &std::path::Path,
    output: &std::path::Path,
    config: PlannerConfig,
) -> Result<()> {
    let traj = ball_data::read_tcsv(input)?;
    let estimator = EstimatorSettings::for_model(config.predictor.model);
    let mut rally = Rally::new(config, estimator)?;
    runtime::files::write_output::<anyhow::Error>(output, &[input], |out| {
        writeln!(out, "{HEADER}")?;
        for s in &traj.samples {
            let ball = s.is_valid().then(|| s.p.into());
            let o = rally.step(&Frame {
                t: s.t,
                ball,
                base: None,
            });
            match o.command {
                Ok(c) => {
                    let q = c.racket_quat.into_inner();
                    let nums = [
                        c.t_strike,
                        c.racket_pos.x,
                        c.racket_pos.y,
                        c.racket_pos.z,
                        c.racket_vel.x,
                        c.racket_vel.y,
                        c.racket_vel.z,
                        c.racket_normal.x,
                        c.racket_normal.y,
                        c.racket_normal.z,
                        q.w,
                        q.i,
                        q.j,
                        q.k,
                        c.base_target[0],
                        c.base_target[1],
                    ]
                    .map(|x| x.to_string())
                    .join(",");
                    let land = [c.landing.x, c.landing.y, c.landing.z]
                        .map(|x| x.to_string())
                        .join(",");
                    writeln!(
                        out,
                        "{},{},1,{nums},{},{land},{},",
                        s.t,
                        o.state.as_str(),
                        c.swing.as_str(),
                        o.strikes
                    )?;
                }
                Err(reason) => {
                    let zeros = ["0"; 16].join(",");
                    writeln!(
                        out,
                        "{},{},0,{zeros},,0,0,0,{},{}",
                        s.t,
                        o.state.as_str(),
                        o.strikes,
                        csv_text(&reason.to_string())
                    )?;
                }
            }
        }
        Ok(())
    })
}

fn csv_text(s: &str) -> String {
    if s.contains(',') || s.contains('"') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
