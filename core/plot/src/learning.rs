//! The learning-curve figure of a training run: the evaluation return and the mean
//! training-episode return against training steps, with the original project's best SAC agent
//! as a reference line.

use crate::font;
use crate::render::{draw_err, encode_png};
use crate::{Figure, Format, PlotError};
use plotters::prelude::*;

/// One evaluation of a training run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearningPoint {
    pub step: u64,
    /// Mean return of the deterministic actor's evaluation episodes.
    pub eval_mean_return: f64,
    /// Mean return of the last training episodes (with noise), if there were any.
    pub train_return_mean: Option<f64>,
}

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 560;

/// The evaluation return (blue) and the mean training-episode return (light blue) against
/// training steps, with the original project's best SAC agent (−116.7) as a dashed red line,
/// as a PNG; `None` for an empty curve. The y axis shows [−500, 0] (lower values are drawn at
/// the bottom edge) so the late curve stays readable.
pub fn render_learning_curve(points: &[LearningPoint]) -> Result<Option<Figure>, PlotError> {
    if points.is_empty() {
        return Ok(None);
    }
    font::ensure_sans_serif()?;
    let (w, h) = (WIDTH, HEIGHT);
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let x_max = points.iter().map(|p| p.step).max().unwrap_or(1).max(1) as f64 / 1e6;
        let y_min = -500.0;
        let mut chart = ChartBuilder::on(&root)
            .caption("DDPG on LongiControl: learning curve", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, y_min..0.0)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_desc("training steps [million]")
            .y_desc("return")
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_err)?;
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, -116.7), (x_max, -116.7)],
                8,
                6,
                RED.stroke_width(1),
            ))
            .map_err(draw_err)?
            .label("original best (SAC, 2.43 M steps): -116.7")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        let train: Vec<(f64, f64)> = points
            .iter()
            .filter_map(|p| {
                p.train_return_mean
                    .map(|r| (p.step as f64 / 1e6, r.max(y_min)))
            })
            .collect();
        let light = RGBColor(150, 150, 230);
        chart
            .draw_series(LineSeries::new(train, light))
            .map_err(draw_err)?
            .label("training episodes (with noise), mean of last 10")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], light));
        let pts: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (p.step as f64 / 1e6, p.eval_mean_return.max(y_min)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, BLUE.stroke_width(2)))
            .map_err(draw_err)?
            .label("evaluation, deterministic actor")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(180, 180, 180))
            .draw()
            .map_err(draw_err)?;
        root.present().map_err(draw_err)?;
    }
    Ok(Some(Figure {
        format: Format::Png,
        width: WIDTH,
        height: HEIGHT,
        bytes: encode_png(&buf, WIDTH, HEIGHT)?,
        panels: Vec::new(),
    }))
}
