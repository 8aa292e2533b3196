//! `hitter ball ...`: predict, fit and eval.

use anyhow::{bail, Context, Result};
use ball_data::Format;
use ball_model::crossval::{cross_validate, CvError, CvMethod, CvParams};
use ball_model::evaluation::{evaluate_set, spin_accuracy, PlaneRule};
use ball_model::identify_prediction::{fit_recordings, Objective, RecordingFit};
use ball_model::synthetic::{self, SyntheticSettings};
use ball_model::{
    BallModel, BallParams, Estimator, EstimatorSettings, Integrator, Predictor, PredictorSettings,
    Table, Trajectory,
};
use clap::{Args, Subcommand, ValueEnum};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum BallCommand {
    /// Predict, after every input row, where the ball crosses the plane x = X.
    ///
    /// IN.csv has the header `t,x,y,z` (s, m, table frame; empty or `nan`
    /// fields mark an invalid sample). OUT.csv gets one row per input row:
    /// `t,valid,t_hit,y_hit,z_hit,vx_hit,vy_hit,vz_hit` (valid 0: all fields 0).
    Predict(PredictArgs),
    /// Identify drag_k, restitution_h and restitution_v (with --model spin also the spin keys) from recordings.
    Fit(FitArgs),
    /// Reproduce HITTER's Fig. 3 on a data set: hit-position and hit-time error
    /// against time before the crossing.
    Eval(EvalArgs),
    /// Estimate the spin after every input row.
    ///
    /// IN.csv has the header `t,x,y,z`. OUT.csv gets one row per input row:
    /// `t,valid,wx,wy,wz` (rad/s, table frame; valid 0: all fields 0). Only
    /// the spin perpendicular to the velocity is seen in flight; the parallel
    /// component is the prior (zero before the first bounce).
    Spin(SpinArgs),
}

#[derive(Args)]
pub struct SpinArgs {
    /// Input samples, header `t,x,y,z`.
    #[arg(long, value_name = "IN.csv")]
    input: PathBuf,
    /// Ball parameters (TOML; `magnus_k` converts the residual acceleration to spin).
    #[arg(long, value_name = "P.toml")]
    params: Option<PathBuf>,
    /// Output spin estimates, one row per input row.
    #[arg(long, value_name = "OUT.csv")]
    output: PathBuf,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum IntegratorArg {
    /// Forward Euler at 1 ms (HITTER's method).
    Euler,
    /// Fourth-order Runge-Kutta at 25 ms (default).
    Rk4,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// HITTER's model: drag, gravity, restitution bounce.
    Nospin,
    /// Adds spin estimated from the flight: Magnus, spin decay, friction bounce.
    Spin,
}

impl ModelArg {
    fn ball_model(self) -> BallModel {
        match self {
            ModelArg::Nospin => BallModel::NoSpin,
            ModelArg::Spin => BallModel::Spin,
        }
    }
}

#[derive(Args)]
pub struct ModelArgs {
    /// Ball parameters (TOML: drag_k, restitution_h, restitution_v, gravity,
    /// radius, racket_restitution, and the spin model's magnus_k, spin_decay,
    /// table_friction, spin_inertia_ratio, spin_parallel_gain).
    #[arg(long, value_name = "P.toml")]
    params: Option<PathBuf>,
    /// Ball model.
    #[arg(long, value_enum, default_value = "nospin")]
    model: ModelArg,
    /// Integration scheme of the predictor.
    #[arg(long, value_enum, default_value = "rk4")]
    integrator: IntegratorArg,
    /// Fraction of the estimate's unexplained (spin) acceleration carried into
    /// the prediction until the first bounce; 0 is HITTER's plain model.
    #[arg(long, value_name = "G", default_value_t = PredictorSettings::default().residual_accel_gain, value_parser = crate::finite_f64)]
    residual_accel_gain: f64,
    /// HITTER's plain method for comparison: 31-sample quadratic least
    /// squares restarted at each bounce once 8 samples are in, forward Euler
    /// at 1 ms, the paper's k 0.0988, Ch 0.7646, Cv 0.8975 (unless --params).
    #[arg(long, conflicts_with_all = ["integrator", "residual_accel_gain", "model"])]
    hitter_baseline: bool,
    /// Score every recording on a table without a net (the readers already
    /// know SpinDOE's had none; this overrides them).
    #[arg(long)]
    no_net: bool,
}

impl ModelArgs {
    /// The parameters the prediction uses: --params, HITTER's paper's for
    /// --hitter-baseline, the defaults otherwise.
    fn params(&self) -> Result<BallParams> {
        match &self.params {
            None if self.hitter_baseline => Ok(BallParams::hitter_paper()),
            _ => self.flight_params(),
        }
    }

    /// --params or the defaults: what synthetic flights fly.
    fn flight_params(&self) -> Result<BallParams> {
        match &self.params {
            Some(p) => BallParams::from_toml_file(p)
                .with_context(|| format!("reading --params {}", p.display())),
            None => Ok(BallParams::default()),
        }
    }

    fn predictor_settings(&self) -> PredictorSettings {
        if self.hitter_baseline {
            return PredictorSettings::hitter_plain();
        }
        let mut settings = match self.integrator {
            IntegratorArg::Euler => PredictorSettings::euler(),
            IntegratorArg::Rk4 => PredictorSettings {
                integrator: Integrator::Rk4,
                ..Default::default()
            },
        };
        settings.residual_accel_gain = self.residual_accel_gain;
        settings.model = self.model.ball_model();
        settings
    }

    fn predictor(&self, params: BallParams) -> Result<Predictor> {
        Ok(Predictor::new(
            params,
            self.table(),
            self.predictor_settings(),
        )?)
    }

    /// With --no-net, every recording is scored on a table without a net.
    fn apply_table(&self, trajs: &mut [Trajectory]) {
        if self.no_net {
            trajs
                .iter_mut()
                .for_each(|t| t.table = Some(Table::without_net()));
        }
    }

    fn table(&self) -> Table {
        if self.no_net {
            Table::without_net()
        } else {
            Table::default()
        }
    }

    fn estimator_settings(&self) -> EstimatorSettings {
        if self.hitter_baseline {
            EstimatorSettings::hitter_baseline()
        } else {
            EstimatorSettings::for_model(self.model.ball_model())
        }
    }
}

#[derive(Args)]
pub struct PredictArgs {
    /// Input samples, header `t,x,y,z`.
    #[arg(long, value_name = "IN.csv")]
    input: PathBuf,
    /// The hit plane x = X (m, table frame).
    #[arg(long, value_name = "X", allow_hyphen_values = true, value_parser = crate::finite_f64)]
    plane_x: f64,
    /// Output predictions, one row per input row.
    #[arg(long, value_name = "OUT.csv")]
    output: PathBuf,
    #[command(flatten)]
    model: ModelArgs,
}

#[derive(Args)]
pub struct DataArgs {
    /// Recording files or directories (every .csv in a directory).
    #[arg(required_unless_present = "synthetic", value_name = "FILES")]
    files: Vec<PathBuf>,
    /// Format of the files (detected from the header when left out).
    #[arg(long, value_parser = parse_format)]
    format: Option<Format>,
    /// Use a built-in synthetic data set (model flights seen through 1 mm noisy
    /// 360 Hz mocap with dropouts and ghost markers) instead of files.
    #[arg(long, conflicts_with = "files")]
    synthetic: bool,
    /// Seed of the synthetic data set.
    #[arg(long, default_value_t = 7)]
    seed: u64,
}

fn parse_format(s: &str) -> Result<Format, String> {
    s.parse()
}

impl DataArgs {
    fn load(&self, params: &BallParams) -> Result<Vec<Trajectory>> {
        if self.synthetic {
            let settings = SyntheticSettings {
                seed: self.seed,
                ..Default::default()
            };
            return Ok(synthetic::shots(params, &settings)?);
        }
        let trajs = ball_data::read_paths(&self.files, self.format)?;
        if trajs.is_empty() {
            bail!("no trajectories in the given files");
        }
        Ok(trajs)
    }
}

#[derive(Args)]
pub struct FitArgs {
    #[command(flatten)]
    data: DataArgs,
    /// `spin` also fits magnus_k (on the trajectories that carry a spin
    /// label; without labels it keeps its default) and, from the bounces,
    /// table_friction and spin_parallel_gain.
    #[arg(long, value_enum, default_value = "nospin")]
    model: ModelArg,
    /// What the parameters are chosen for.
    #[arg(long, value_enum, default_value = "prediction")]
    objective: ObjectiveArg,
    /// Where to write the fitted parameters (TOML).
    #[arg(long, value_name = "P.toml")]
    output: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ObjectiveArg {
    /// The parameters that predict the training trajectories' crossings
    /// best, from the estimator's own estimates (robust loss, bounded).
    Prediction,
    /// HITTER's per-sample regression: drag from every in-flight sample's
    /// acceleration, restitution from every bounce's velocity ratio.
    Regression,
}

#[derive(Args)]
pub struct EvalArgs {
    #[command(flatten)]
    data: DataArgs,
    /// A fixed hit plane x = X for every trajectory. Default: 3 cm short of each
    /// trajectory's last recorded x, never beyond -1.37.
    #[arg(long, value_name = "X", allow_hyphen_values = true, value_parser = crate::finite_f64)]
    plane_x: Option<f64>,
    #[command(flatten)]
    model: ModelArgs,
    /// Where to save the figure (SVG or PNG, by the extension).
    #[arg(
        long,
        value_name = "FIG.svg|FIG.png",
        default_value = "hitter_ball_eval.svg"
    )]
    plot: PathBuf,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// K-fold cross-validation by trajectory: fit on K-1 folds (with
    /// --objective), score the held-out fold; the fitted parameters, the
    /// defaults (or --params) and HITTER's plain method side by side.
    #[arg(
        long,
        value_name = "K",
        value_parser = clap::value_parser!(u32).range(2..=1000),
        conflicts_with = "hitter_baseline"
    )]
    cv: Option<u32>,
    /// With --cv: what the per-fold fit chooses the parameters for.
    #[arg(long, value_enum, default_value = "prediction", requires = "cv")]
    objective: ObjectiveArg,
}

pub fn run(cmd: BallCommand) -> Result<()> {
    match cmd {
        BallCommand::Predict(a) => predict(a),
        BallCommand::Fit(a) => fit(a),
        BallCommand::Eval(a) => eval(a),
        BallCommand::Spin(a) => spin(a),
    }
}

fn fmt_f(x: f64) -> String {
    if x == 0.0 {
        "0".to_string()
    } else {
        format!("{x}")
    }
}

fn predict(a: PredictArgs) -> Result<()> {
    let params = a.model.params()?;
    let predictor = a.model.predictor(params)?;
    let traj = ball_data::read_tcsv(&a.input)?;
    let mut est = Estimator::new(a.model.estimator_settings(), params, a.model.table())?;
    let mut valid = 0usize;
    runtime::files::write_output::<anyhow::Error>(&a.output, &[&a.input], |out| {
        writeln!(out, "t,valid,t_hit,y_hit,z_hit,vx_hit,vy_hit,vz_hit")?;
        for s in &traj.samples {
            let update = est.push(s.t, s.p.into());
            let hit = update
                .estimate
                .filter(|e| e.is_usable())
                .and_then(|e| predictor.predict_estimate(&e, a.plane_x).ok())
                .filter(|h| h.reached_plane());
            match hit {
                Some(h) => {
                    let (p, v) = (h.state.p, h.state.v);
                    let row = [h.state.t, p.y, p.z, v.x, v.y, v.z].map(fmt_f).join(",");
                    writeln!(out, "{},1,{row}", fmt_f(s.t))?;
                    valid += 1;
                }
                None => writeln!(out, "{},0,0,0,0,0,0,0", fmt_f(s.t))?,
            }
        }
        Ok(())
    })?;
    warn_if_none_valid(valid, traj.samples.len(), "prediction", est.stats());
    Ok(())
}

/// A file of nothing but invalid rows gets a word on stderr, not a silent exit 0.
fn warn_if_none_valid(valid: usize, rows: usize, what: &str, stats: &ball_model::EstimatorStats) {
    if valid == 0 {
        eprintln!(
            "warning: no valid {what} in {rows} rows (estimator: {} accepted, {} invalid, {} out of order, {} outliers, {} duplicates)",
            stats.accepted, stats.invalid, stats.out_of_order, stats.outliers, stats.duplicate
        );
    }
}

fn spin(a: SpinArgs) -> Result<()> {
    let params = match &a.params {
        Some(p) => BallParams::from_toml_file(p)
            .with_context(|| format!("reading --params {}", p.display()))?,
        None => BallParams::default(),
    };
    if params.magnus_k == 0.0 {
        bail!("magnus_k is 0 in the parameters: the spin cannot be estimated");
    }
    let traj = ball_data::read_tcsv(&a.input)?;
    let mut est = Estimator::new(EstimatorSettings::spin(), params, Table::default())?;
    let mut valid = 0usize;
    runtime::files::write_output::<anyhow::Error>(&a.output, &[&a.input], |out| {
        writeln!(out, "t,valid,wx,wy,wz")?;
        for s in &traj.samples {
            match est.push(s.t, s.p.into()).estimate.filter(|e| e.is_usable()) {
                Some(e) => {
                    let w = e.spin.as_slice().iter().map(|&x| fmt_f(x));
                    writeln!(out, "{},1,{}", fmt_f(s.t), w.collect::<Vec<_>>().join(","))?;
                    valid += 1;
                }
                None => writeln!(out, "{},0,0,0,0", fmt_f(s.t))?,
            }
        }
        Ok(())
    })?;
    warn_if_none_valid(valid, traj.samples.len(), "spin estimate", est.stats());
    Ok(())
}

/// Fits `model`'s parameters to `trajs` for `objective`, predicting as
/// evaluation does with `predictor` from `estimator`'s estimates.
fn fit_params(
    trajs: &[Trajectory],
    model: ModelArg,
    objective: ObjectiveArg,
    predictor: &PredictorSettings,
    estimator: &EstimatorSettings,
) -> Result<RecordingFit> {
    let objective = match objective {
        ObjectiveArg::Prediction => Objective::Prediction,
        ObjectiveArg::Regression => Objective::Regression,
    };
    Ok(fit_recordings(
        trajs,
        model.ball_model(),
        objective,
        predictor,
        estimator,
    )?)
}

fn fit(a: FitArgs) -> Result<()> {
    let inputs: Vec<&Path> = a.data.files.iter().map(PathBuf::as_path).collect();
    runtime::files::refuse_input_as_output(&a.output, &inputs)?;
    let trajs = a.data.load(&BallParams::default())?;
    let predictor = PredictorSettings {
        model: a.model.ball_model(),
        ..Default::default()
    };
    let estimator = EstimatorSettings::for_model(a.model.ball_model());
    let fitted = fit_params(&trajs, a.model, a.objective, &predictor, &estimator)?;
    runtime::files::write_output::<anyhow::Error>(&a.output, &inputs, |out| {
        Ok(out.write_all(fitted.params.to_toml_string().as_bytes())?)
    })?;
    if a.json {
        let mut v = serde_json::json!({ "params": fitted.params });
        if let Some(r) = &fitted.regression {
            v["regression"] = serde_json::to_value(r)?;
        }
        if let Some(spin) = &fitted.spin {
            v["spin"] = serde_json::to_value(spin)?;
        }
        if let Some(p) = &fitted.prediction {
            v["prediction"] = serde_json::to_value(p)?;
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    match &fitted.regression {
        Some(r) if a.objective == ObjectiveArg::Regression => print!("{r}"),
        Some(r) => print!("regression (the prediction fit's start):\n{r}"),
        None => {
            println!("regression: too little data, the prediction fit starts from the defaults")
        }
    }
    if let Some(s) = &fitted.spin {
        print!("{s}");
    }
    if let Some(p) = &fitted.prediction {
        print!("{p}");
    }
    println!("wrote {}", a.output.display());
    Ok(())
}

fn eval(a: EvalArgs) -> Result<()> {
    let params = a.model.params()?;
    let predictor = a.model.predictor(params)?;
    // Synthetic flights fly the given (or default) parameters, whichever
    // method scores them.
    let mut trajs = a.data.load(&a.model.flight_params()?)?;
    a.model.apply_table(&mut trajs);
    let rule = match a.plane_x {
        // Finite: the flag's value parser is finite_f64.
        Some(x) => PlaneRule::Fixed(x),
        None => PlaneRule::default(),
    };
    if let Some(k) = a.cv {
        return eval_cv(&a, &trajs, params, rule, k as usize);
    }
    let (_, summary) = evaluate_set(&trajs, &predictor, &a.model.estimator_settings(), rule)?;
    let spin = if a.model.model == ModelArg::Spin && trajs.iter().any(|t| t.spin.is_some()) {
        Some(spin_accuracy(
            &trajs,
            &params,
            &a.model.table(),
            &a.model.estimator_settings(),
        )?)
    } else {
        None
    };
    figures::eval_figure(&summary, &a.plot, &source_label(&a.data))
        .with_context(|| format!("cannot write the figure {}", a.plot.display()))?;
    if a.json {
        let mut v = serde_json::to_value(&summary)?;
        if let Some(spin) = &spin {
            v["spin"] = serde_json::to_value(spin)?;
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{summary}");
        if let Some(s) = &spin {
            let q = |x: [f64; 5], scale: f64| x.map(|v| format!("{:.0}", v * scale)).join(" / ");
            println!(
                "spin estimate (last before the bounce, component perpendicular to the velocity) on {} labelled trajectories:",
                s.trajectories
            );
            println!(
                "  angle error deg, 10/25/50/75/90 %: {}",
                q(s.angle_deg, 1.0)
            );
            println!(
                "  magnitude error %, 10/25/50/75/90 %: {}",
                q(s.magnitude_rel, 100.0)
            );
        }
        println!("figure: {}", a.plot.display());
    }
    Ok(())
}

/// The tolerances of "no worse than HITTER's plain method": 1 mm, 0.5 ms.
const NO_WORSE_POSITION_M: f64 = 0.001;
const NO_WORSE_TIME_S: f64 = 0.0005;

/// `hitter ball eval --cv K`: the fitted parameters, the defaults (or
/// --params) and HITTER's plain method, each scored on the held-out folds.
fn eval_cv(
    a: &EvalArgs,
    trajs: &[Trajectory],
    params: BallParams,
    rule: PlaneRule,
    k: usize,
) -> Result<()> {
    let predictor = a.model.predictor_settings();
    let estimator = a.model.estimator_settings();
    let methods = [
        CvMethod::fitted("fitted", predictor, estimator),
        CvMethod {
            name: if a.model.params.is_some() {
                "params"
            } else {
                "defaults"
            }
            .into(),
            params: CvParams::Fixed(params),
            predictor,
            estimator,
        },
        CvMethod::hitter_plain(),
    ];
    let report = cross_validate(trajs, k, rule, &methods, |training| {
        fit_params(training, a.model.model, a.objective, &predictor, &estimator).map(|f| f.params)
    })
    .map_err(|e| match e {
        CvError::Fit { fold, error } => error.context(format!("fitting fold {fold}")),
        other => anyhow::anyhow!("{other}"),
    })?;
    let fitted = report.method("fitted").expect("a method above");
    figures::eval_figure(fitted, &a.plot, &source_label(&a.data))
        .with_context(|| format!("cannot write the figure {}", a.plot.display()))?;
    let against = |b: &str| {
        report
            .compare("fitted", b, NO_WORSE_POSITION_M, NO_WORSE_TIME_S)
            .expect("methods above")
    };
    let (vs_hitter, vs_fixed) = (against("hitter"), against(&methods[1].name));
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["fitted_vs_hitter"] = serde_json::to_value(&vs_hitter)?;
        v["fitted_vs_fixed"] = serde_json::to_value(&vs_fixed)?;
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    print!("{report}");
    for (name, cmp) in [
        ("hitter", &vs_hitter),
        (methods[1].name.as_str(), &vs_fixed),
    ] {
        let worse: Vec<String> = cmp
            .iter()
            .filter(|c| !c.no_worse)
            .map(|c| {
                format!(
                    "{:.1} s ({:+.2} cm, {:+.1} ms)",
                    c.t_before,
                    100.0 * c.position_diff,
                    1e3 * c.time_diff
                )
            })
            .collect();
        if worse.is_empty() {
            println!("fitted vs {name}: no worse at any horizon (1 mm / 0.5 ms tolerance)");
        } else {
            println!("fitted vs {name}: worse at {}", worse.join(", "));
        }
        let common: Vec<String> = cmp
            .iter()
            .map(|c| {
                format!(
                    "{:.1} s {:+.2} cm {:+.1} ms",
                    c.t_before,
                    100.0 * c.common_position_diff,
                    1e3 * c.common_time_diff
                )
            })
            .collect();
        println!("  on the frames both predict: {}", common.join(", "));
    }
    println!("figure (fitted): {}", a.plot.display());
    Ok(())
}

fn source_label(d: &DataArgs) -> String {
    if d.synthetic {
        return format!("synthetic data set (seed {})", d.seed);
    }
    let names: Vec<String> = d.files.iter().map(|p| short(p)).collect();
    names.join(", ")
}

fn short(p: &Path) -> String {
    let parts: Vec<_> = p.components().rev().take(2).collect();
    parts
        .iter()
        .rev()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}
