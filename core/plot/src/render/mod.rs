//! The three figures: the course (Fig. 3), the RL-SHAP diagram (Fig. 5) and the single-state
//! breakdown (Fig. 4). Drawing is generic over the plotters backend; PNG goes through an RGB
//! buffer encoded with `png`, SVG through plotters' SVG backend. This module holds what the
//! figures share (colours, layout, fonts, number formats, the backend driver); the route
//! figures are in `route_figure.rs`, the breakdown in `breakdown.rs`.

mod breakdown;
mod route_figure;

use breakdown::Breakdown;
use route_figure::RouteFigure;

use crate::backend::Crisp;
use crate::colormap::{self, bucket, bucket_colour, colormap, Rgb};
use crate::font::{self, FAMILY};
use crate::route::FeatureInfo;
use crate::{
    Alarm, Cause, Figure, Format, Panel, PanelKind, PixelRect, PlotError, RenderOptions, Route,
    StepExplanation, XAxis,
};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Colour of the base-value line in the action panel (a darker grey than the scale's 0).
pub const BASE_LINE: Rgb = Rgb(105, 105, 105);
/// Vehicle speed and the course's curves (matplotlib's first colour, as the paper's Fig. 3).
const CURVE: Rgb = Rgb(31, 119, 180);
/// Speed limit (the paper's orange).
const LIMIT: Rgb = Rgb(255, 127, 14);
/// The policy's action in the breakdown.
const POLICY: Rgb = Rgb(0, 140, 70);
/// The dashed line at the chosen state.
const MARKER: Rgb = Rgb(20, 20, 20);
/// Parts of the action curve without an explanation.
const UNEXPLAINED: Rgb = Rgb(205, 205, 205);
const WHITE_: RGBColor = RGBColor(255, 255, 255);
const TEXT: RGBColor = RGBColor(25, 25, 25);
const GRID_BOLD: RGBColor = RGBColor(218, 218, 218);
const GRID_LIGHT: RGBColor = RGBColor(242, 242, 242);

// Layout of the route figures (pixels). Both route figures share it, so their panels line up;
// the RL-SHAP diagram adds the colour-bar strip on the right.
const WIDTH: u32 = 1400;
const HEADER: u32 = 46;
const PANEL: u32 = 128;
const PANEL_TITLE: u32 = 21;
const X_AXIS: u32 = 52;
const Y_LABELS: u32 = 70;
const MARGIN_RIGHT: u32 = 16;
const COLOR_BAR_STRIP: u32 = 130;
const CURVE_WIDTH: u32 = 3;

const TITLE_SIZE: f64 = 21.0;
const PANEL_TITLE_SIZE: f64 = 15.0;
const LABEL_SIZE: f64 = 13.0;

/// A drawing backend's error (generic over the backend, so kept as its message).
pub(crate) fn draw_err<E: std::error::Error + Send + Sync>(
    e: DrawingAreaErrorKind<E>,
) -> PlotError {
    PlotError::Draw(Cause::message(e.to_string()))
}

fn rgb(c: Rgb) -> RGBColor {
    c.into()
}

fn font(size: f64) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size).into_font()).color(&TEXT)
}

/// A figure's drawing code, for any backend.
trait Draw {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<Vec<Panel>, PlotError>;
}

fn render(d: &impl Draw, format: Format) -> Result<Figure, PlotError> {
    font::ensure()?;
    let (w, h) = d.size();
    let (bytes, panels) = match format {
        Format::Png => {
            let mut buf = vec![255u8; w as usize * h as usize * 3];
            let panels = {
                let backend = Crisp::new(
                    BitMapBackend::with_buffer(&mut buf, (w, h)),
                    font::font_ref()?,
                );
                let root = backend.into_drawing_area();
                let p = d.draw(&root)?;
                root.present().map_err(draw_err)?;
                p
            };
            (encode_png(&buf, w, h)?, panels)
        }
        Format::Svg => {
            let mut s = String::new();
            let panels = {
                let root = SVGBackend::with_string(&mut s, (w, h)).into_drawing_area();
                let p = d.draw(&root)?;
                root.present().map_err(draw_err)?;
                p
            };
            (s.into_bytes(), panels)
        }
    };
    Ok(Figure {
        format,
        width: w,
        height: h,
        bytes,
        panels,
    })
}

pub(crate) fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, PlotError> {
    let e = |e: png::EncodingError| PlotError::Png(Cause::new(e));
    let mut out = Vec::with_capacity(rgb.len() / 8);
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Default);
        let mut wr = enc.write_header().map_err(e)?;
        wr.write_image_data(rgb).map_err(e)?;
        wr.finish().map_err(e)?;
    }
    Ok(out)
}

/// The course of the route (the paper's Fig. 3): speed and speed limit, the action, then every
/// feature of the model, over position or time. Steps without an explanation leave gaps in the
/// feature curves (their values come with the explanations).
pub fn render_course(
    route: &Route,
    opts: &RenderOptions,
    format: Format,
) -> Result<Figure, PlotError> {
    route.validate()?;
    render(&RouteFigure::new(route, opts, false)?, format)
}

/// The RL-SHAP diagram (the paper's Fig. 5): the course's panels with each feature's curve
/// coloured by its SHAP value on the blue–grey–red scale of [`colormap`] (normalized to the
/// action range [−1, 1], colour bar on the right), the action coloured by its total SHAP
/// contribution (model output − base value) with the base value as a grey line, and a dashed
/// vertical line at `opts.marker`.
pub fn render_rl_shap(
    route: &Route,
    opts: &RenderOptions,
    format: Format,
) -> Result<Figure, PlotError> {
    route.validate_explained()?;
    render(&RouteFigure::new(route, opts, true)?, format)
}

/// [`render_rl_shap`] with the spans during which monitor rules were active drawn as bands at
/// the top of the action panel (red: ERROR, orange: WARN), each labelled with its rule.
pub fn render_rl_shap_marked(
    route: &Route,
    opts: &RenderOptions,
    alarms: &[Alarm],
    format: Format,
) -> Result<Figure, PlotError> {
    route.validate_explained()?;
    for a in alarms {
        if a.from > a.to || a.to >= route.steps.len() {
            return Err(PlotError::BadIndex {
                index: a.to.max(a.from),
                len: route.steps.len(),
            });
        }
    }
    let mut f = RouteFigure::new(route, opts, true)?;
    f.alarms = alarms.to_vec();
    render(&f, format)
}

/// The single-state breakdown (the paper's Fig. 4) of step `index` of the route: the base value,
/// each feature's SHAP value as a step from the running sum, the model output, and the policy's
/// action, all with their numbers.
pub fn render_breakdown(route: &Route, index: usize, format: Format) -> Result<Figure, PlotError> {
    route.validate_explained()?;
    let step = route.steps.get(index).ok_or(PlotError::BadIndex {
        index,
        len: route.steps.len(),
    })?;
    let e = step
        .explanation
        .as_ref()
        .ok_or(PlotError::NotExplained(step.step))?;
    render(
        &Breakdown {
            route,
            index,
            e,
            features: route.features(),
        },
        format,
    )
}

/// Tick label with as many decimals as the axis range needs.
fn tick_formatter(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let span = (hi - lo).abs().max(1e-9);
    let decimals = (-(span / 4.0).log10()).ceil().clamp(0.0, 4.0) as usize;
    move |v: &f64| {
        let v = if v.abs() < 1e-12 { 0.0 } else { *v };
        format!("{v:.decimals$}")
    }
}

/// `+1.45` / `−0.78` (a real minus sign).
fn signed(v: f64, decimals: usize) -> String {
    let s = format!("{v:+.decimals$}");
    s.replacen('-', "\u{2212}", 1)
}

fn plain(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    s.replacen('-', "\u{2212}", 1)
}

/// A compact number for values of any size (feature values in labels).
fn compact(v: f64) -> String {
    let a = v.abs();
    let d = if a >= 100.0 {
        1
    } else if a >= 10.0 {
        2
    } else {
        3
    };
    plain(v, d)
}

fn rect_of<DB: DrawingBackend, X, Y>(area: &DrawingArea<DB, Cartesian2d<X, Y>>) -> PixelRect
where
    X: Ranged,
    Y: Ranged,
{
    let (xr, yr) = area.get_pixel_range();
    let u = |v: i32| u32::try_from(v.max(0)).unwrap_or(0);
    PixelRect {
        x0: u(xr.start),
        y0: u(yr.start),
        x1: u(xr.end),
        y1: u(yr.end),
    }
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_formats() {
        assert_eq!(signed(-0.78, 2), "\u{2212}0.78");
        assert_eq!(signed(1.45, 2), "+1.45");
        assert_eq!(compact(150.0), "150.0");
        assert_eq!(compact(-2.5), "\u{2212}2.500");
        let f = tick_formatter(-1.15, 1.15);
        assert_eq!(f(&0.5), "0.5");
        assert_eq!(f(&-1e-17), "0.0");
        assert_eq!(tick_formatter(0.0, 150.0)(&50.0), "50");
    }
}
