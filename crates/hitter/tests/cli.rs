//! The `hitter` binary's file contracts and error handling, run in a fresh
//! temporary directory through one `setup()` helper.

use ball_model::{BallParams, BallState, Predictor};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

struct Dir {
    dir: tempfile::TempDir,
}

fn setup() -> Dir {
    Dir {
        dir: tempfile::tempdir().unwrap(),
    }
}

impl Dir {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    /// Runs `hitter args`, which must succeed, and parses its stdout as JSON.
    fn hitter_json(&self, args: &[&str]) -> serde_json::Value {
        let out = self.hitter(args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    }
    fn hitter(&self, args: &[&str]) -> Output {
        let out = Command::new(env!("CARGO_BIN_EXE_hitter"))
            .args(args)
            .current_dir(self.dir.path())
            .output()
            .unwrap();
        eprintln!(
            "$ hitter {}\nstatus: {}\nstdout:\n{}\nstderr:\n{}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }
}

/// `key` summed over the objects of the JSON array `rows`.
fn summed(rows: &serde_json::Value, key: &str) -> f64 {
    rows.as_array()
        .expect("an array")
        .iter()
        .map(|r| r[key].as_f64().expect("a number"))
        .sum()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn shot() -> BallState {
    BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2])
}

/// The true crossing of x = -1.37 (t, y, z) of [`shot`] under the default model.
fn shot_truth() -> (f64, f64, f64) {
    let h = Predictor::with_params(BallParams::default())
        .unwrap()
        .predict_to_plane(&shot(), -1.37)
        .unwrap();
    (h.state.t, h.state.p.y, h.state.p.z)
}

/// An incoming shot (default model) sampled at 360 Hz, with a `nan` row and a blank row.
fn shot_csv() -> String {
    let model = Predictor::with_params(BallParams::default()).unwrap();
    let mut text = String::from("t,x,y,z\n");
    for i in 0..120 {
        let t = i as f64 / 360.0;
        let p = model.predict_until(&shot(), t).unwrap().state.p;
        let (x, y, z) = (p.x, p.y, p.z);
        if i == 40 {
            text.push_str(&format!("{t},nan,nan,nan\n"));
        } else if i == 41 {
            text.push_str(&format!("{t},,,\n"));
        } else {
            text.push_str(&format!("{t},{x},{y},{z}\n"));
        }
    }
    text
}

#[test]
fn predict_writes_one_row_per_input_row() {
    let d = setup();
    let input = d.write("in.csv", &shot_csv());
    let output = d.path("out.csv");
    let out = d.hitter(&[
        "ball",
        "predict",
        "--input",
        s(&input),
        "--plane-x",
        "-1.37",
        "--output",
        s(&output),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&output).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,valid,t_hit,y_hit,z_hit,vx_hit,vy_hit,vz_hit"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 120);
    assert!(rows.iter().all(|r| r.len() == 8));
    assert!(
        rows[..3]
            .iter()
            .all(|r| r[1] == 0.0 && r[2..].iter().all(|x| *x == 0.0)),
        "too few samples must be invalid"
    );
    let valid: Vec<_> = rows.iter().filter(|r| r[1] == 1.0).collect();
    assert!(valid.len() > 100, "{} valid rows", valid.len());
    // Valid predictions from the second half of the record hit the true crossing.
    let (t_hit, y_hit, z_hit) = shot_truth();
    for r in &valid[valid.len() / 2..] {
        assert!((r[2] - t_hit).abs() < 0.002, "t_hit {} vs {t_hit}", r[2]);
        assert!(
            (r[3] - y_hit).abs() < 0.005 && (r[4] - z_hit).abs() < 0.005,
            "{r:?} vs ({y_hit}, {z_hit})"
        );
        assert!(r[5] < 0.0, "vx at the plane must be toward -x");
    }
    // Rows keep the input order and times.
    assert!((rows[50][0] - 50.0 / 360.0).abs() < 1e-12);
}

#[test]
fn fit_writes_params_that_predict_reads() {
    let d = setup();
    let params = d.path("p.toml");
    let out = d.hitter(&["ball", "fit", "--synthetic", "--output", s(&params)]);
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("drag_k") && stdout.contains("rms residual"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&params).unwrap();
    for key in [
        "drag_k",
        "restitution_h",
        "restitution_v",
        "gravity",
        "radius",
        "racket_restitution",
    ] {
        assert!(text.contains(key), "{key} missing from\n{text}");
    }
    let input = d.write("in.csv", &shot_csv());
    let out = d.hitter(&[
        "ball",
        "predict",
        "--input",
        s(&input),
        "--plane-x",
        "-1.37",
        "--params",
        s(&params),
        "--output",
        s(&d.path("o.csv")),
    ]);
    assert!(out.status.success());
}

#[test]
fn eval_prints_the_table_and_saves_the_figure() {
    let d = setup();
    let fig = d.path("fig.svg");
    let out = d.hitter(&["ball", "eval", "--synthetic", "--plot", s(&fig)]);
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("t_before[s]") && stdout.lines().count() >= 13,
        "{stdout}"
    );
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("time before crossing"));
    let out = d.hitter(&["ball", "eval", "--synthetic", "--json", "--plot", s(&fig)]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["bins"].as_array().unwrap().len(), 11);
    assert!(v["coverage"].as_f64().unwrap() > 0.8);
}

/// `hitter ball eval --cv K`: the fitted parameters, the defaults and
/// HITTER's plain method on the same held-out folds, and the verdict.
#[test]
fn eval_cv_scores_three_methods_on_the_held_out_folds() {
    let d = setup();
    let fig = d.path("cv.svg");
    let out = d.hitter(&[
        "ball",
        "eval",
        "--synthetic",
        "--cv",
        "4",
        "--plot",
        s(&fig),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "4-fold cross-validation",
        "fitted ",
        "defaults ",
        "hitter ",
        "fold 3 (30..40)",
        "fitted vs hitter:",
        "on the frames both predict",
    ] {
        assert!(text.contains(needle), "{needle:?} missing from\n{text}");
    }
    assert!(std::fs::read_to_string(&fig).unwrap().starts_with("<svg"));
    let v = d.hitter_json(&[
        "ball",
        "eval",
        "--synthetic",
        "--cv",
        "4",
        "--json",
        "--plot",
        s(&fig),
    ]);
    assert_eq!(v["k"], 4);
    assert_eq!(v["folds"].as_array().unwrap().len(), 4);
    let names: Vec<&str> = v["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["fitted", "defaults", "hitter"]);
    assert_eq!(v["fitted_vs_hitter"].as_array().unwrap().len(), 5);
    // The synthetic flights fly the defaults, so "defaults" is the truth:
    // parameters fitted on three folds predict the fourth as well.
    assert!(
        v["fitted_vs_fixed"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c["no_worse"] == true),
        "{}",
        v["fitted_vs_fixed"]
    );
    // K must split the trajectories; --objective belongs to --cv.
    assert_fails_with(
        &d.hitter(&["ball", "eval", "--synthetic", "--cv", "1"]),
        &["--cv"],
    );
    assert_fails_with(
        &d.hitter(&[
            "ball",
            "eval",
            "--synthetic",
            "--cv",
            "41",
            "--plot",
            s(&fig),
        ]),
        &["cannot split 40 trajectories into 41 folds"],
    );
    assert_fails_with(
        &d.hitter(&["ball", "eval", "--synthetic", "--objective", "regression"]),
        &["--cv"],
    );
    // The baseline is one of the methods already.
    assert_fails_with(
        &d.hitter(&[
            "ball",
            "eval",
            "--synthetic",
            "--cv",
            "4",
            "--hitter-baseline",
        ]),
        &["--hitter-baseline"],
    );
}

/// `--hitter-baseline` predicts with the paper's parameters unless `--params`.
#[test]
fn the_hitter_baseline_predicts_with_the_papers_parameters() {
    let d = setup();
    let fig = d.path("f.svg");
    let defaults = d.write("defaults.toml", &BallParams::default().to_toml_string());
    let run = |extra: &[&str]| {
        let mut args = vec![
            "ball",
            "eval",
            "--synthetic",
            "--hitter-baseline",
            "--json",
            "--plot",
            s(&fig),
        ];
        args.extend_from_slice(extra);
        d.hitter_json(&args)["bins"][3]["pos_median"]
            .as_f64()
            .unwrap()
    };
    // The flights fly the defaults (or --params); the baseline predicts
    // them with the paper's drag and Ch unless --params says otherwise.
    let (paper, defaults) = (run(&[]), run(&["--params", s(&defaults)]));
    assert!(paper > defaults, "{paper} vs {defaults}");
}

/// `hitter sim --world W.toml` (issue 20): the world's keys are read, an
/// unknown key or a bad value is refused naming it and the file, and a
/// session plays in the world it names.
#[test]
fn sim_world_reads_its_keys_and_refuses_unknown_ones() {
    let d = setup();
    for (name, text, key) in [
        ("bad.toml", "[ball]\ndrag = 0.1\n", "drag"),
        ("slow.toml", "[mocap]\nlatency_s = 0.5\n", "latency_s"),
        ("typo.toml", "[racket]\norcale = true\n", "orcale"),
    ] {
        let world = d.write(name, text);
        assert_fails_with(
            &d.hitter(&["sim", "--balls", "1", "--world", s(&world)]),
            &[name, key],
        );
    }
    assert_fails_with(
        &d.hitter(&["sim", "--balls", "1", "--world", s(&d.path("none.toml"))]),
        &["none.toml"],
    );
    let lab = d.write(
        "lab.toml",
        "[ball]\ndrag_k = 0.125\nracket_restitution = 0.8\n[mocap]\nrate_hz = 240.0\nnoise_std_m = 0.002\nlatency_s = 0.008\ndropout_prob = 0.02\n",
    );
    let log = d.path("run.mcap");
    let v = d.hitter_json(&[
        "sim",
        "--balls",
        "2",
        "--seed",
        "3",
        "--world",
        s(&lab),
        "--json",
        "--log",
        s(&log),
    ]);
    assert_eq!(v["balls"], 2);
    // The log says which world its frames came from.
    let notes = mocap_io::Log::open(&log).unwrap().notes();
    let (_, text) = notes
        .iter()
        .find(|(kind, _)| kind == runtime::notes::SIM_WORLD_NOTE)
        .expect("a sim_world note");
    let logged = rehearsal::world::World::from_toml_str(text, "the log").unwrap();
    assert_eq!(
        logged,
        rehearsal::world::World::from_toml_file(&lab).unwrap()
    );
    let today = d.hitter_json(&["sim", "--balls", "2", "--seed", "3", "--json"]);
    // Another world, another session (the prediction error differs at least).
    assert_ne!(v["prediction"], today["prediction"]);
}

/// `--oracle-racket` (`[racket] oracle = true`): every ball struck exactly as
/// planned, which the reports say; the planner alone returns every ball of
/// these sessions (the arm's racket does not: seed 62's rally ends by us).
#[test]
fn sim_oracle_racket_strikes_as_planned_and_says_so() {
    let d = setup();
    let v = d.hitter_json(&[
        "sim",
        "--balls",
        "6",
        "--seed",
        "2",
        "--oracle-racket",
        "--json",
    ]);
    assert_eq!(v["racket"], "oracle");
    assert_eq!(v["returns"], 6, "{}", v["results"]);
    // The contact seconds: the session's are the balls' summed.
    let per_ball = summed(&v["results"], "contact_s");
    let session = v["contact_s"].as_f64().unwrap();
    assert!(
        session >= 0.0 && (session - per_ball).abs() < 1e-9,
        "{session} vs {per_ball}"
    );
    let arm = d.hitter_json(&["sim", "--balls", "1", "--json"]);
    assert_eq!(arm["racket"], "arm");
    let oracle = d.write("oracle.toml", "[racket]\noracle = true\n");
    let rally = |extra: &[&str]| {
        let mut args = vec!["sim", "rally", "--seed", "62", "--max-shots", "3", "--json"];
        args.extend_from_slice(extra);
        d.hitter_json(&args)
    };
    let ours = rally(&[]);
    assert_eq!(ours["racket"], "arm");
    assert_eq!(ours["shots"], 1, "{ours}");
    let shots = summed(&ours["our_shots"], "contact_s");
    assert!(
        shots <= ours["contact_s"].as_f64().unwrap() + 1e-9,
        "{ours}"
    );
    let planned = rally(&["--world", s(&oracle)]);
    assert_eq!(planned["racket"], "oracle");
    assert_eq!(planned["ended_by"], "shot_limit", "{planned}");
    let text = d.hitter(&[
        "sim",
        "rally",
        "--seed",
        "62",
        "--max-shots",
        "1",
        "--oracle-racket",
    ]);
    assert!(text.status.success());
    assert!(String::from_utf8_lossy(&text.stdout).contains("oracle racket"));
    // `sim serve`'s plans are made on the deploy side: refused before any I/O.
    assert_fails_with(
        &d.hitter(&[
            "sim",
            "serve",
            "--interface",
            "lo",
            "--natnet",
            "127.0.0.1:1511",
            "--oracle-racket",
        ]),
        &["oracle racket", "deploy side"],
    );
}

/// `hitter sim --safety [S.toml]`: the deploy's safety layer in the loop,
/// its counts in the report; limits it refuses are refused before the
/// session starts, naming the key.
#[test]
fn sim_safety_reports_what_the_layer_did_and_refuses_bad_limits() {
    let d = setup();
    let wide = d.write("wide.toml", "position_margin = 0.3\n");
    assert_fails_with(
        &d.hitter(&["sim", "--balls", "1", "--safety", s(&wide)]),
        &["position_margin", "no range"],
    );
    let unknown = d.write("unknown.toml", "margin = 0.1\n");
    assert_fails_with(
        &d.hitter(&["sim", "--balls", "1", "--safety", s(&unknown)]),
        &["unknown.toml", "margin"],
    );
    let v = d.hitter_json(&["sim", "--balls", "1", "--safety", "--json"]);
    assert!(v["safety"]["watchdog"] == 0, "{}", v["safety"]);
    // The swing's torques reach the layer's clamp; its position clamp no
    // longer acts here: the striking controller brakes its joints inside
    // the limits less 0.05 rad (`limit_approach_gain`).
    assert!(
        v["safety"]["torque"].as_u64().unwrap() > 0,
        "{}",
        v["safety"]
    );
    assert_eq!(v["safety"]["position"], 0, "{}", v["safety"]);
    let bare = d.hitter_json(&["sim", "--balls", "1", "--json"]);
    assert!(bare.get("safety").is_none());
}

/// prediction fit after the regression it starts from; regression alone is
/// HITTER's per-sample fit.
#[test]
fn fit_objective_prediction_is_the_default_and_regression_is_kept() {
    let d = setup();
    let (p_pred, p_reg) = (d.path("pred.toml"), d.path("reg.toml"));
    let out = d.hitter(&["ball", "fit", "--synthetic", "--output", s(&p_pred)]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("prediction fit on 40 trajectories"), "{text}");
    assert!(text.contains("spin_shrinkage"), "{text}");
    let out = d.hitter(&[
        "ball",
        "fit",
        "--synthetic",
        "--objective",
        "regression",
        "--output",
        s(&p_reg),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && !text.contains("prediction fit"),
        "{text}"
    );
    let (pred, reg) = (
        BallParams::from_toml_file(&p_pred).unwrap(),
        BallParams::from_toml_file(&p_reg).unwrap(),
    );
    // The synthetic shots fly the defaults: both fits land near them.
    let truth = BallParams::default();
    for p in [pred, reg] {
        assert!((p.drag_k - truth.drag_k).abs() < 0.01, "{p:?}");
        assert!(
            (p.restitution_h - truth.restitution_h).abs() < 0.03,
            "{p:?}"
        );
    }
    let v = d.hitter_json(&[
        "ball",
        "fit",
        "--synthetic",
        "--json",
        "--output",
        s(&p_pred),
    ]);
    assert!(v["prediction"]["frames"].as_u64().unwrap() > 500, "{v}");
    assert!(
        v["regression"]["bounces_used"].as_u64().unwrap() > 30,
        "{v}"
    );
}

fn assert_fails_with(out: &Output, needles: &[&str]) {
    assert!(!out.status.success(), "should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
}

#[test]
fn bad_input_exits_non_zero_naming_file_and_line() {
    let d = setup();
    let o = d.path("o.csv");
    let missing = d.hitter(&[
        "ball",
        "predict",
        "--input",
        "nope.csv",
        "--plane-x",
        "-1.37",
        "--output",
        s(&o),
    ]);
    assert_fails_with(&missing, &["nope.csv"]);
    let header = d.write("h.csv", "time,x,y,z\n0,1,2,3\n");
    let out = d.hitter(&[
        "ball",
        "predict",
        "--input",
        s(&header),
        "--plane-x",
        "-1.37",
        "--output",
        s(&o),
    ]);
    assert_fails_with(&out, &["h.csv", "header"]);
    let number = d.write("n.csv", "t,x,y,z\n0,1,2,3\n0.1,1,zwei,3\n");
    let out = d.hitter(&[
        "ball",
        "predict",
        "--input",
        s(&number),
        "--plane-x",
        "-1.37",
        "--output",
        s(&o),
    ]);
    assert_fails_with(&out, &["n.csv:3", "zwei"]);
    let params = d.write("p.toml", "drag_k = 0.1\nspin = 2\n");
    let good = d.write("g.csv", &shot_csv());
    let out = d.hitter(&[
        "ball",
        "predict",
        "--input",
        s(&good),
        "--plane-x",
        "-1.37",
        "--params",
        s(&params),
        "--output",
        s(&o),
    ]);
    assert_fails_with(&out, &["p.toml", "spin"]);
    let out = d.hitter(&["ball", "eval", s(&number)]);
    assert_fails_with(&out, &["n.csv:3"]);
    let out = d.hitter(&[
        "ball",
        "fit",
        s(&d.path("absent")),
        "--output",
        s(&d.path("p2.toml")),
    ]);
    assert_fails_with(&out, &["absent"]);
}

const PLAN_KEYS: [&str; 10] = [
    "t_strike",
    "racket_pos",
    "racket_vel",
    "racket_normal",
    "racket_quat_wxyz",
    "base_target",
    "swing",
    "v_in",
    "v_out",
    "landing",
];

#[test]
fn plan_state_prints_one_json_object() {
    let d = setup();
    let out = d.hitter(&["plan", "--state", "1.4,0.1,0.3,-5.5,-0.2,1.2", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in PLAN_KEYS {
        assert!(v.get(key).is_some(), "{key} missing: {v}");
    }
    assert_eq!(v["racket_quat_wxyz"].as_array().unwrap().len(), 4);
    assert_eq!(v["landing"].as_array().unwrap().len(), 3);
    assert!((v["racket_pos"][0].as_f64().unwrap() + 1.37).abs() < 1e-9);
    let t = v["t_strike"].as_f64().unwrap();
    assert!(t > 0.3 && t < 1.0, "t_strike {t} is relative to the state");
    assert!(["forehand", "backhand"].contains(&v["swing"].as_str().unwrap()));
}

#[test]
fn plan_state_without_a_strike_exits_3_with_an_error_object() {
    let d = setup();
    let out = d.hitter(&["plan", "--state", "1.4,0.1,0.3,5.5,-0.2,1.2", "--json"]);
    assert_eq!(out.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["error"].as_str().unwrap().contains("not coming"), "{v}");
    let out = d.hitter(&["plan", "--state", "1,2,3", "--json"]);
    assert!(!out.status.success());
}

#[test]
fn plan_over_a_recording_writes_one_row_per_frame() {
    let d = setup();
    let input = d.write("in.csv", &shot_csv());
    let output = d.path("plan.csv");
    let out = d.hitter(&["plan", "--input", s(&input), "--output", s(&output)]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&output).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[..3], ["t", "state", "valid"]);
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 120);
    assert!(
        rows.iter().any(|r| r.contains(",tracking,1,")),
        "no tracking row"
    );
    let plan_with = |config: &std::path::Path| {
        d.hitter(&[
            "plan",
            "--input",
            s(&input),
            "--output",
            s(&output),
            "--config",
            s(config),
        ])
    };
    // The spin model end to end (predictor and estimator) plans the same shot.
    let out = plan_with(&d.write("spin.toml", "[predictor]\nmodel = \"spin\"\n"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&output).unwrap();
    assert_eq!(text.lines().count(), 121);
    assert!(
        text.contains(",tracking,1,"),
        "no tracking row with the spin model"
    );
    let out = plan_with(&d.write("c.toml", "hit_plane_x = 0.5\n"));
    assert_fails_with(&out, &["c.toml", "hit_plane_x"]);
}

#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_the_program_quietly() {
    // `hitter ball eval --synthetic | head -1`: the reader leaves after one line.
    let d = setup();
    let mut child = Command::new(env!("CARGO_BIN_EXE_hitter"))
        .args(["ball", "eval", "--synthetic", "--plot", s(&d.path("f.svg"))])
        .current_dir(d.dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // close the read end before the program prints
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn sim_stand_prints_the_contract_keys() {
    let d = setup();
    let out = d.hitter(&[
        "sim",
        "stand",
        "--seconds",
        "1",
        "--base",
        "fixed",
        "--json",
    ]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "pelvis_z_min",
        "pelvis_z_max",
        "max_joint_error_rad",
        "finite",
        "steps",
        "wall_s",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    assert_eq!(v["finite"], true);
    assert_eq!(v["steps"], 500);
    let bad = d.hitter(&["sim", "stand", "--urdf", "missing.urdf"]);
    assert_fails_with(&bad, &["missing.urdf"]);
}

#[test]
fn bench_sim_json_is_the_configurations_array_and_an_object_with_shared_world() {
    let d = setup();
    let rows = d.hitter_json(&["bench", "sim", "--seconds", "0.02", "--json"]);
    let rows = rows.as_array().expect("an array without --shared-world");
    assert_eq!(rows.len(), 6, "three bases at 4 and 2 iterations");
    let both = d.hitter_json(&[
        "bench",
        "sim",
        "--seconds",
        "0.02",
        "--shared-world",
        "--json",
    ]);
    assert_eq!(both["configurations"].as_array().unwrap().len(), 6);
    let shared = both["shared_world"].as_array().unwrap();
    let robots: Vec<u64> = shared
        .iter()
        .map(|r| r["robots"].as_u64().unwrap())
        .collect();
    assert_eq!(robots, [1, 4, 8, 16]);
    for r in shared {
        assert_eq!(r["steps"], 10);
        assert_eq!(r["finite"], true);
        assert!(r["robot_steps_per_s"].as_f64().unwrap() > 0.0, "{r}");
    }
}

#[test]
fn sim_ball_writes_360hz_rows_from_the_given_state() {
    let d = setup();
    let out_csv = d.path("ball.csv");
    let out = d.hitter(&[
        "sim",
        "ball",
        "--state",
        "1.0,0.1,0.25,-5,-0.3,1.2",
        "--seconds",
        "1",
        "--output",
        s(&out_csv),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,y,z,vx,vy,vz"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 361);
    assert_eq!(rows[0], vec![0.0, 1.0, 0.1, 0.25, -5.0, -0.3, 1.2]);
    for (k, r) in rows.iter().enumerate() {
        assert!((r[0] - k as f64 / 360.0).abs() < 1e-12);
    }
    // One bounce on our half: vz turns from negative to positive once.
    let flips = rows
        .windows(2)
        .filter(|w| w[0][6] < 0.0 && w[1][6] > 0.0)
        .count();
    assert_eq!(flips, 1);
    let bad = d.hitter(&["sim", "ball", "--state", "1,2,3", "--output", s(&out_csv)]);
    assert_fails_with(&bad, &["--state", "six numbers"]);
}

#[test]
fn sim_session_prints_the_contract_keys() {
    let d = setup();
    let out = d.hitter(&["sim", "--balls", "2", "--seed", "3", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["balls"], 2);
    for key in ["hits", "returns", "hit_rate", "return_rate"] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    for r in results {
        let outcome = r["outcome"].as_str().unwrap();
        assert!(
            ["missed", "hit_not_returned", "returned"].contains(&outcome),
            "{r}"
        );
    }
    // The same seed gives the same session.
    let again = d.hitter(&["sim", "--balls", "2", "--seed", "3", "--json"]);
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(v["results"], w["results"]);
}

/// A `--config` that sets one key keeps the session's planner elsewhere:
/// forehands only, which the model controller needs (the planner's own
/// default plans backhands, and seed 3's first balls went to them).
#[test]
fn sim_config_changes_only_the_keys_it_sets() {
    let d = setup();
    let same = d.write("same.toml", "commit_time = 0.3\n");
    let backhands = d.write("backhands.toml", "forehand_only = false\n");
    let run = |config: Option<&Path>| {
        let mut args = vec!["sim", "--balls", "3", "--seed", "3", "--json"];
        if let Some(c) = config {
            args.extend(["--config", s(c)]);
        }
        d.hitter_json(&args)["results"].clone()
    };
    let session = run(None);
    assert_eq!(run(Some(&same)), session);
    let swings = |r: &serde_json::Value| {
        r.as_array()
            .unwrap()
            .iter()
            .map(|b| b["swing"].as_u64())
            .collect::<Vec<_>>()
    };
    assert!(swings(&session).iter().all(|w| *w == Some(0)), "{session}");
    assert!(swings(&run(Some(&backhands))).contains(&Some(1)));
}

/// A planner configuration of the spin model, forehands only (as the session's default).
fn spin_planner_config(d: &Dir) -> PathBuf {
    d.write(
        "spin.toml",
        "forehand_only = true\n[predictor]\nmodel = \"spin\"\n",
    )
}

#[test]
fn sim_session_serves_spin_to_the_spin_planner() {
    let d = setup();
    let config = spin_planner_config(&d);
    let args = [
        "sim",
        "--balls",
        "2",
        "--seed",
        "3",
        "--json",
        "--topspin=-200,200",
        "--sidespin",
        "-50,50",
        "--config",
        s(&config),
    ];
    let v = d.hitter_json(&args);
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    for r in results {
        let w: Vec<f64> = r["spin"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        // Launched toward -x: topspin is about -y, so w_y = -topspin.
        assert!(
            w[0] == 0.0 && w[1].abs() <= 200.0 && w[2].abs() <= 50.0,
            "{w:?}"
        );
        assert!(w[1] != 0.0 && w[2] != 0.0, "{w:?}");
    }
    let again = d.hitter(&args);
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(v["results"], w["results"]);
    // Without spin the serves carry none.
    let plain = d.hitter(&["sim", "--balls", "1", "--seed", "3", "--json"]);
    let p: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    assert_eq!(p["results"][0]["spin"], serde_json::json!([0.0, 0.0, 0.0]));
    let bad = d.hitter(&["sim", "--balls", "1", "--topspin", "300,100"]);
    assert_fails_with(&bad, &["--topspin", "LOW must not exceed HIGH"]);
    let bad = d.hitter(&["sim", "--balls", "1", "--sidespin", "1"]);
    assert_fails_with(&bad, &["--sidespin", "LOW,HIGH"]);
}

/// The hit-point prediction's median error in the bin nearest `t_before`, m.
fn prediction_median(report: &serde_json::Value, t_before: f64) -> f64 {
    let bins = report["prediction"]["bins"].as_array().unwrap();
    let bin = bins
        .iter()
        .min_by(|a, b| {
            let d = |x: &serde_json::Value| (x["t_before"].as_f64().unwrap() - t_before).abs();
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    bin["pos_median"].as_f64().unwrap()
}

/// Issue 9 in closed loop: serves with up to 200 rad/s of topspin or backspin
/// (the simulated ball then flies and bounces by the spin model). HITTER's
/// no-spin planner misses the bounce and returns fewer; the spin planner
/// (`[predictor] model = "spin"`) predicts the hit point to under a centimetre
/// and returns nearly all (docs/simulator.md, "Spinning serves").
#[test]
fn the_spin_planner_returns_spinning_serves_the_no_spin_planner_misses() {
    let d = setup();
    let config = spin_planner_config(&d);
    let run = |extra: &[&str]| {
        let mut args = vec![
            "sim",
            "--balls",
            "10",
            "--seed",
            "1",
            "--json",
            "--topspin=-200,200",
        ];
        args.extend_from_slice(extra);
        d.hitter_json(&args)
    };
    let nospin = run(&[]);
    let spin = run(&["--config", s(&config)]);
    let returns = |v: &serde_json::Value| v["returns"].as_u64().unwrap();
    assert!(
        returns(&spin) >= 9,
        "spin planner: {} of 10",
        returns(&spin)
    );
    // The no-spin planner returned 8 until its prediction shrank the
    // curvature it cannot tell from noise (spin_shrinkage, issue 22): 9.
    assert!(
        returns(&spin) > returns(&nospin),
        "spin {} vs no-spin {}",
        returns(&spin),
        returns(&nospin)
    );
    let (e_spin, e_nospin) = (
        prediction_median(&spin, 0.2),
        prediction_median(&nospin, 0.2),
    );
    assert!(
        e_spin < 0.01 && e_spin < 0.6 * e_nospin,
        "{e_spin} vs {e_nospin} m"
    );
}

/// A backspin shot (spin model, fine steps) sampled at 360 Hz until before its bounce.
fn spinning_csv(w: Vector3<f64>) -> (String, Vec<Vector3<f64>>) {
    let params = BallParams::default();
    let mut s = BallState::new(0.0, [1.4, 0.1, 0.35], [-5.0, -0.2, 1.0]);
    let mut spin = w;
    let mut text = String::from("t,x,y,z\n");
    let mut velocities = vec![];
    for i in 0..100 {
        let t = i as f64 / 360.0;
        while s.t < t - 1e-12 {
            let h = (t - s.t).min(0.0005);
            (s, spin) = ball_model::Integrator::Rk4.step_spin(&params, &s, &spin, h);
        }
        text.push_str(&format!("{t},{},{},{}\n", s.p.x, s.p.y, s.p.z));
        velocities.push(s.v);
    }
    (text, velocities)
}

#[test]
fn spin_writes_the_spin_perpendicular_to_the_velocity() {
    let d = setup();
    let w = Vector3::new(0.0, 200.0, -60.0);
    let (csv, velocities) = spinning_csv(w);
    let input = d.write("spin_in.csv", &csv);
    let output = d.path("spin_out.csv");
    let out = d.hitter(&["ball", "spin", "--input", s(&input), "--output", s(&output)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&output).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "t,valid,wx,wy,wz");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 100);
    assert!(rows[0][1] == 0.0 && rows[99][1] == 1.0);
    // Noise-free: the last estimate's perpendicular spin is within 15 %.
    let u = velocities[84].normalize(); // the window's mean time
    let perp = |x: Vector3<f64>| x - u * x.dot(&u);
    let estimate = Vector3::new(rows[99][2], rows[99][3], rows[99][4]);
    let err = (perp(estimate) - perp(w)).norm();
    assert!(
        err < 0.15 * perp(w).norm(),
        "{estimate} vs {w}: {err} rad/s"
    );
}

#[test]
fn fit_with_the_spin_model_fits_the_bounce_without_spin_labels() {
    let d = setup();
    let p = d.path("p.toml");
    let out = d.hitter(&[
        "ball",
        "fit",
        "--synthetic",
        "--model",
        "spin",
        "--output",
        s(&p),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("kept: no spin labels"), "{text}");
    let fitted = ball_model::BallParams::from_toml_file(&p).unwrap();
    assert_eq!(fitted.magnus_k, ball_model::BallParams::default().magnus_k);
    // Spinless synthetic shots: their bounces show no along-flight spin (the
    // regression's gain). The prediction fit's scan may move the gain within
    // its grid: its kick offsets the sideways drift that the noisy sidespin
    // estimate predicts (held out it predicts these shots better,
    // docs/ball_model.md).
    let regression_gain: f64 = text
        .lines()
        .find(|l| l.contains("median tangential bounce error"))
        .and_then(|l| l.split('=').nth(1)?.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no regression gain in {text}"));
    assert!(regression_gain.abs() <= 0.2, "{text}");
    assert!(text.contains("the scan's best of"), "{text}");
    assert!(
        (fitted.spin_parallel_gain - regression_gain).abs() <= 0.4 + 1e-9,
        "{fitted:?} vs {regression_gain}"
    );
    assert!((0.05..0.5).contains(&fitted.table_friction), "{fitted:?}");
}

#[test]
fn sim_rally_prints_shots_and_why_it_ended() {
    let d = setup();
    let v = d.hitter_json(&["sim", "rally", "--seed", "3", "--max-shots", "2", "--json"]);
    let shots = v["shots"].as_u64().unwrap();
    let ended_by = v["ended_by"].as_str().unwrap();
    assert!(shots <= 2, "{v}");
    // Seed 3 returns the first two balls (measured), so the limit ends it.
    assert_eq!((shots, ended_by), (2, "shot_limit"), "{v}");
    // Each of our shots: what the strike met and how far the racket was.
    let ours = v["our_shots"].as_array().unwrap();
    assert_eq!(ours.len(), 2, "{v}");
    for shot in ours {
        assert_eq!(shot["outcome"], "returned", "{shot}");
        let point = shot["strike_point"].as_array().unwrap();
        assert!((point[0].as_f64().unwrap() + 1.37).abs() < 1e-6, "{shot}");
        assert!(point[1].as_f64().unwrap().abs() < 0.8, "{shot}");
        let error = shot["racket_pos_error"].as_f64().unwrap();
        assert!((0.0..0.1).contains(&error), "{shot}");
        assert!(shot["racket_vel_error"].as_f64().unwrap() >= 0.0, "{shot}");
    }
    // A rally we end (seed 62 loses its second ball, measured): the shot
    // that ended it is the last one listed, with the verdict `ended_by` names.
    let v = d.hitter_json(&["sim", "rally", "--seed", "62", "--max-shots", "3", "--json"]);
    let (shots, ended_by) = (
        v["shots"].as_u64().unwrap(),
        v["ended_by"].as_str().unwrap(),
    );
    let ours = v["our_shots"].as_array().unwrap();
    if ended_by.starts_with("missed") || ended_by.starts_with("hit_not_returned") {
        assert_eq!(ours.len() as u64, shots + 1, "{v}");
        let last = ours.last().unwrap();
        let verdict = format!(
            "{}: {}",
            last["outcome"].as_str().unwrap(),
            last["reason"].as_str().unwrap()
        );
        assert_eq!(verdict, ended_by, "{v}");
    } else {
        assert_eq!(ours.len() as u64, shots, "{v}");
    }
    assert!(
        ours[..shots as usize]
            .iter()
            .all(|s| s["outcome"] == "returned"),
        "{v}"
    );
    // Two G1s: the opponent plays with its own planner and controller.
    let args = [
        "sim",
        "rally",
        "--opponent",
        "g1",
        "--seed",
        "3",
        "--max-shots",
        "2",
    ];
    let v = d.hitter_json(&[&args[..], &["--json"]].concat());
    assert_eq!(v["opponent"], "g1", "{v}");
    let (ours, theirs) = (
        v["shots"].as_u64().unwrap(),
        v["opponent_shots"].as_u64().unwrap(),
    );
    // Each side returns at most one more ball than the other has.
    assert!(ours <= 2 && theirs <= ours && ours <= theirs + 1, "{v}");
    assert!(v["sim_s"].as_f64().unwrap() > 0.5, "{v}");
}

#[test]
fn sim_plot_writes_the_hit_plane_figure() {
    let d = setup();
    let fig = d.path("fig6.svg");
    let out = d.hitter(&["sim", "--balls", "3", "--plot", s(&fig), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("returned ("),
        "{}",
        &svg[..200.min(svg.len())]
    );
    // PNG by the extension, text drawn with the embedded font.
    let png = d.path("fig.png");
    let out = d.hitter(&["sim", "--balls", "2", "--plot", s(&png)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for path in [png.clone(), d.path("fig_prediction.png")] {
        let bytes = std::fs::read(&path).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{}",
            path.display()
        );
        // 800 x 520 and 1100 x 450 RGB, mostly white: far from empty, far from raw.
        assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    }
    let width = u32::from_be_bytes(std::fs::read(&png).unwrap()[16..20].try_into().unwrap());
    assert_eq!(width, 800);
    let jpg = d.hitter(&["sim", "--balls", "1", "--plot", s(&d.path("fig.jpg"))]);
    assert_fails_with(&jpg, &[".svg or .png", "fig.jpg"]);
}

#[test]
fn a_missing_locomotion_policy_says_how_to_fetch_it() {
    let dir = setup();
    let missing = dir.path("nowhere/ppo_g1_29dof.onnx");
    let missing = missing.to_str().unwrap();
    for args in [
        vec!["sim", "walk", "--policy", missing],
        vec![
            "sim", "--base", "floating", "--legs", missing, "--balls", "1",
        ],
        vec!["sim", "rally", "--base", "floating", "--legs", missing],
    ] {
        let out = dir.hitter(&args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("scripts/fetch-policy") && err.contains(missing),
            "{args:?}: {err}"
        );
    }
    // The kinematic pelvis' limits do not apply to legs.
    let out = dir.hitter(&["sim", "--base", "floating", "--base-limits", "0.2,1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--base-limits"));
    // A trained whole-body policy moves its own legs: --legs does not apply.
    let out = dir.hitter(&["sim", "--controller", "x.onnx", "--legs", missing]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--legs"));
}
