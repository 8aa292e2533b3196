//! # figures
//!
//! The figures people look at, drawn with plotters as SVG, or PNG with the
//! embedded DejaVu Sans: HITTER's Fig. 3 (hit-point prediction error against
//! the time before the crossing, [`eval_figure`]) and Fig. 6 (a session's
//! balls on the hit plane, [`session_figure`]).

use ball_model::evaluation::EvalSummary;
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use std::path::Path;

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The path names neither format.
    #[error("figures are SVG or PNG: give a path ending in .svg or .png, not {0}")]
    Format(std::path::PathBuf),
    /// The backend failed (a file that cannot be written, a font).
    #[error("cannot draw the figure: {0}")]
    Draw(String),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for FigureError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        FigureError::Draw(e.to_string())
    }
}

/// The figures' results.
pub type Result<T, E = FigureError> = std::result::Result<T, E>;

/// The figure formats, chosen by the path's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    /// The format `path` names; an error for any other extension.
    pub fn of(path: &Path) -> Result<Self> {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("svg") => Ok(Format::Svg),
            Some(e) if e.eq_ignore_ascii_case("png") => Ok(Format::Png),
            _ => Err(FigureError::Format(path.to_path_buf())),
        }
    }
}

/// Text in a figure needs a font: DejaVu Sans (embedded in the binary, so a
/// machine without system fonts draws the same figure), registered once.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded bytes are a valid TrueType font; registering cannot fail for them.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// A figure that draws on any plotters backend.
trait Figure {
    /// Canvas size, pixels.
    const SIZE: (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// Draws `figure` into `path` in the format its extension names.
fn save<F: Figure>(path: &Path, figure: &F) -> Result<()> {
    register_font();
    match Format::of(path)? {
        Format::Svg => figure.draw(SVGBackend::new(path, F::SIZE).into_drawing_area()),
        Format::Png => figure.draw(BitMapBackend::new(path, F::SIZE).into_drawing_area()),
    }
}

/// HITTER's Fig. 3: hit-position and hit-time error (mean ± std, and median)
/// against the time before the crossing.
pub fn eval_figure(s: &EvalSummary, path: &Path, label: &str) -> Result<()> {
    save(path, &EvalFigure { s, label })
}

struct EvalFigure<'a> {
    s: &'a EvalSummary,
    label: &'a str,
}

impl Figure for EvalFigure<'_> {
    const SIZE: (u32, u32) = (1100, 450);
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw_eval(root, self.s, self.label)
    }
}

fn draw_eval<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    s: &EvalSummary,
    label: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(
        &format!("Prediction error vs time before crossing: {label}"),
        ("sans-serif", 18),
    )?;
    let (left, right) = root.split_horizontally(550);
    let bins: Vec<_> = s.bins.iter().filter(|b| b.valid > 0).collect();
    let t_max = s.bins.last().map_or(1.0, |b| b.t_before) + 0.05;
    let panels = [
        (left, "hit position error [cm]", 100.0, 0usize),
        (right, "hit time error [ms]", 1000.0, 1usize),
    ];
    for (area, ylabel, scale, which) in panels {
        let pick = |b: &ball_model::evaluation::BinStats| match which {
            0 => (b.pos_median, b.pos_mean, b.pos_std),
            _ => (b.time_median, b.time_mean, b.time_std),
        };
        let y_max = bins
            .iter()
            .map(|b| {
                let (_, m, sd) = pick(b);
                (m + sd) * scale
            })
            .fold(1.0f64, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.05..t_max, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("time before crossing [s]")
            .y_desc(ylabel)
            .draw()?;
        let blue = RGBColor(31, 119, 180);
        chart.draw_series(bins.iter().map(|b| {
            let (_, m, sd) = pick(b);
            ErrorBar::new_vertical(
                b.t_before,
                ((m - sd) * scale).max(0.0),
                m * scale,
                (m + sd) * scale,
                blue.filled(),
                8,
            )
        }))?;
        chart
            .draw_series(LineSeries::new(
                bins.iter().map(|b| (b.t_before, pick(b).1 * scale)),
                blue,
            ))?
            .label("mean ± std")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue));
        let orange = RGBColor(255, 127, 14);
        chart
            .draw_series(
                bins.iter()
                    .map(|b| Circle::new((b.t_before, pick(b).0 * scale), 4, orange.filled())),
            )?
            .label("median")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, orange.filled()));
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// HITTER's Fig. 6: every ball of a session at its target on the hit plane
/// (y across, z up), coloured by outcome, shaped by swing (circle forehand,
/// triangle backhand, cross when no plan was made), over the launcher's grid.
pub fn session_figure(
    report: &rehearsal::SessionReport,
    grid: &g1_sim::game::LauncherConfig,
    path: &Path,
) -> Result<()> {
    save(path, &SessionFigure { report, grid })
}

struct SessionFigure<'a> {
    report: &'a rehearsal::SessionReport,
    grid: &'a g1_sim::game::LauncherConfig,
}

impl Figure for SessionFigure<'_> {
    const SIZE: (u32, u32) = (800, 520);
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw_session(root, self.report, self.grid)
    }
}

fn draw_session<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    report: &rehearsal::SessionReport,
    grid: &g1_sim::game::LauncherConfig,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    use g1_sim::game::Outcome;
    root.fill(&WHITE)?;
    let title = format!(
        "Hit plane x = {:.2}: {} of {} returned, {} hit (seed {})",
        grid.hit_plane_x, report.returns, report.balls, report.hits, report.seed
    );
    let root = root.titled(&title, ("sans-serif", 18))?;
    let pad = 0.05;
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(
            (grid.y_range[0] - pad)..(grid.y_range[1] + pad),
            (grid.z_range[0] - pad)..(grid.z_range[1] + pad),
        )?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("y [m] (table frame)")
        .y_desc("z above the table [m]")
        .draw()?;
    // The launcher's blocks.
    let grey = RGBColor(200, 200, 200);
    let (mut y, mut z) = (grid.y_range[0], grid.z_range[0]);
    while y <= grid.y_range[1] + 1e-9 {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(y, grid.z_range[0]), (y, grid.z_range[1])],
            grey,
        )))?;
        y += grid.block;
    }
    while z <= grid.z_range[1] + 1e-9 {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(grid.y_range[0], z), (grid.y_range[1], z)],
            grey,
        )))?;
        z += grid.block;
    }
    let colour = |o: Outcome| match o {
        Outcome::Returned => RGBColor(44, 160, 44),
        Outcome::HitNotReturned => RGBColor(255, 127, 14),
        Outcome::Missed => RGBColor(214, 39, 40),
    };
    for o in [Outcome::Returned, Outcome::HitNotReturned, Outcome::Missed] {
        let c = colour(o);
        let balls: Vec<_> = report.results.iter().filter(|r| r.outcome == o).collect();
        chart
            .draw_series(balls.iter().map(|r| {
                let at = (r.target[0], r.target[1]);
                match r.swing {
                    Some(messages::Swing::Forehand) => Circle::new(at, 6, c.filled()).into_dyn(),
                    Some(_) => TriangleMarker::new(at, 7, c.filled()).into_dyn(),
                    None => Cross::new(at, 6, c.stroke_width(2)).into_dyn(),
                }
            }))?
            .label(format!("{} ({})", o.as_str(), balls.len()))
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    Ok(())
}
