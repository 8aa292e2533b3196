//! Figures (plotters, SVG).

use anyhow::Result;
use ball_model::evaluation::EvalSummary;
use plotters::prelude::*;
use std::path::Path;

/// HITTER's Fig. 3: hit-position and hit-time error (mean ± std, and median)
/// against the time before the crossing.
pub fn eval_figure(s: &EvalSummary, path: &Path, label: &str) -> Result<()> {
    let root = SVGBackend::new(path, (1100, 450)).into_drawing_area();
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
