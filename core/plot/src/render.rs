//! The three figures: the course (Fig. 3), the RL-SHAP diagram (Fig. 5) and the single-state
//! breakdown (Fig. 4). Drawing is generic over the plotters backend; PNG goes through an RGB
//! buffer encoded with `png`, SVG through plotters' SVG backend.

use crate::backend::Crisp;
use crate::colormap::{self, bucket, bucket_colour, colormap, Rgb};
use crate::font::{self, FAMILY};
use crate::route::FeatureInfo;
use crate::{
    Alarm, Figure, Format, Panel, PanelKind, PixelRect, PlotError, RenderOptions, Route,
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

fn draw_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> PlotError {
    PlotError::Draw(e.to_string())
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

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, PlotError> {
    let e = |e: png::EncodingError| PlotError::Png(e.to_string());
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

/// The course or the RL-SHAP diagram.
struct RouteFigure<'a> {
    route: &'a Route,
    opts: RenderOptions,
    shap: bool,
    features: Vec<FeatureInfo>,
    constant: Vec<bool>,
    x: Vec<f64>,
    x_range: (f64, f64),
    alarms: Vec<Alarm>,
}

impl<'a> RouteFigure<'a> {
    fn new(route: &'a Route, opts: &RenderOptions, shap: bool) -> Result<Self, PlotError> {
        if let Some(i) = opts.marker {
            if i >= route.steps.len() {
                return Err(PlotError::BadIndex {
                    index: i,
                    len: route.steps.len(),
                });
            }
        }
        let x: Vec<f64> = route.steps.iter().map(|s| s.x(opts.x_axis)).collect();
        let (lo, hi) = x
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let hi = if hi > lo { hi } else { lo + 1.0 };
        Ok(RouteFigure {
            route,
            opts: *opts,
            shap,
            features: route.features(),
            constant: (0..route.feature_names.len())
                .map(|i| route.is_constant(i))
                .collect(),
            x,
            x_range: (lo, hi),
            alarms: Vec::new(),
        })
    }

    fn n_panels(&self) -> u32 {
        2 + self.features.len() as u32
    }

    fn x_label(&self) -> &'static str {
        match self.opts.x_axis {
            XAxis::Position => "Position [m]",
            XAxis::Time => "Time [s]",
            XAxis::Step => "Step",
        }
    }

    /// Each explained step's explanation, by step index.
    fn explanation(&self, j: usize) -> Option<&StepExplanation> {
        self.route.steps[j].explanation.as_ref()
    }

    fn title(&self) -> String {
        let r = self.route;
        let what = if self.shap {
            format!("RL-SHAP diagram ({} SHAP)", r.method)
        } else {
            "Course over the route".to_string()
        };
        let at = match self.opts.marker {
            Some(i) => {
                let s = &r.steps[i];
                format!(
                    "; dashed line: state at {:.1} m (step {}, t = {:.1} s)",
                    s.position, s.step, s.time
                )
            }
            None => String::new(),
        };
        format!("{what}: model {}, {} steps{at}", r.model_id, r.steps.len())
    }

    /// Builds the chart of one panel with its mesh; the x axis labels only on the last panel.
    fn chart<'b, DB: DrawingBackend>(
        &self,
        area: &'b DrawingArea<DB, Shift>,
        y: (f64, f64),
        last: bool,
    ) -> Result<Chart<'b, DB>, PlotError> {
        let (x0, x1) = self.x_range;
        let mut chart = ChartBuilder::on(area)
            .margin_right(MARGIN_RIGHT)
            .margin_bottom(if last { 0 } else { 6 })
            .y_label_area_size(Y_LABELS)
            .x_label_area_size(if last { X_AXIS } else { 0 })
            .build_cartesian_2d(x0..x1, y.0..y.1)
            .map_err(draw_err)?;
        let yfmt = tick_formatter(y.0, y.1);
        let xfmt = tick_formatter(x0, x1);
        let mut mesh = chart.configure_mesh();
        mesh.x_labels(12)
            .y_labels(4)
            .x_max_light_lines(1)
            .y_max_light_lines(1)
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .axis_style(RGBColor(120, 120, 120))
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(PANEL_TITLE_SIZE))
            .y_label_formatter(&yfmt)
            .x_label_formatter(&xfmt);
        if last {
            mesh.x_desc(self.x_label());
        }
        mesh.draw().map_err(draw_err)?;
        Ok(chart)
    }

    fn marker<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        y: (f64, f64),
    ) -> Result<(), PlotError> {
        if let Some(i) = self.opts.marker {
            let x = self.x[i];
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, y.0), (x, y.1)],
                    7,
                    5,
                    rgb(MARKER).stroke_width(2),
                ))
                .map_err(draw_err)?;
        }
        Ok(())
    }

    /// Contiguous runs of steps that have a value (`None` breaks the curve).
    fn runs(&self, value: impl Fn(usize) -> Option<f64>) -> Vec<Vec<(f64, f64)>> {
        let mut out = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        for j in 0..self.x.len() {
            match value(j) {
                Some(v) => cur.push((self.x[j], v)),
                None => {
                    if !cur.is_empty() {
                        out.push(std::mem::take(&mut cur));
                    }
                }
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }

    /// A plain curve (gaps where `value` is `None`).
    fn curve<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        colour: Rgb,
        width: u32,
        value: impl Fn(usize) -> Option<f64>,
    ) -> Result<(), PlotError> {
        let style = rgb(colour).stroke_width(width);
        for run in self.runs(value) {
            if run.len() == 1 {
                chart
                    .draw_series(std::iter::once(Circle::new(run[0], width, style.filled())))
                    .map_err(draw_err)?;
            } else {
                chart
                    .draw_series(std::iter::once(PathElement::new(run, style)))
                    .map_err(draw_err)?;
            }
        }
        Ok(())
    }

    /// A curve coloured segment by segment by `shade` (SHAP value, action units): segments of
    /// the same colour step that follow each other are one path, so a route of thousands of
    /// steps is a few hundred paths.
    fn shaded_curve<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        value: impl Fn(usize) -> Option<(f64, f64)>,
    ) -> Result<(), PlotError> {
        let mut paths: Vec<(i32, Vec<(f64, f64)>)> = Vec::new();
        let mut open = false;
        let n = self.x.len();
        for j in 0..n {
            let Some((v, s)) = value(j) else {
                open = false;
                continue;
            };
            let p = (self.x[j], v);
            let next = if j + 1 < n { value(j + 1) } else { None };
            match next {
                Some((v1, s1)) => {
                    let b = bucket(0.5 * (s + s1));
                    let q = (self.x[j + 1], v1);
                    match paths.last_mut() {
                        Some((lb, path)) if open && *lb == b => path.push(q),
                        _ => paths.push((b, vec![p, q])),
                    }
                    open = true;
                }
                None => {
                    if !open {
                        // An isolated explained step: a dot.
                        paths.push((bucket(s), vec![p]));
                    }
                    open = false;
                }
            }
        }
        for (b, path) in paths {
            let style = rgb(bucket_colour(b)).stroke_width(CURVE_WIDTH);
            if path.len() == 1 {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        path[0],
                        CURVE_WIDTH,
                        style.filled(),
                    )))
                    .map_err(draw_err)?;
            } else {
                chart
                    .draw_series(std::iter::once(PathElement::new(path, style)))
                    .map_err(draw_err)?;
            }
        }
        Ok(())
    }

    fn speed_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        last: bool,
    ) -> Result<PixelRect, PlotError> {
        let steps = &self.route.steps;
        // f64::max skips NaN (unknown limits).
        let top = steps
            .iter()
            .map(|s| s.velocity.max(s.speed_limit))
            .fold(0.0, f64::max);
        let y = (0.0, (top * 1.12).max(1.0));
        let mut chart = self.chart(area, y, last)?;
        self.curve(&mut chart, LIMIT, 2, |j| {
            Some(steps[j].speed_limit).filter(|v| v.is_finite())
        })?;
        self.curve(&mut chart, CURVE, 2, |j| Some(steps[j].velocity))?;
        self.marker(&mut chart, y)?;
        // Legend in the upper right corner of the plotting area.
        let r = rect_of(chart.plotting_area());
        let plot = chart.plotting_area().strip_coord_spec();
        let (w, _) = plot.dim_in_pixel();
        let x0 = i32::try_from(w).unwrap_or(0) - 250;
        for (k, (c, label)) in [(CURVE, "speed"), (LIMIT, "speed limit")]
            .into_iter()
            .enumerate()
        {
            let xk = x0 + 110 * k as i32;
            plot.draw(&PathElement::new(
                vec![(xk, 10), (xk + 24, 10)],
                rgb(c).stroke_width(3),
            ))
            .map_err(draw_err)?;
            plot.draw(&Text::new(
                label,
                (xk + 30, 10),
                font(LABEL_SIZE).pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(draw_err)?;
        }
        Ok(r)
    }

    fn action_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        last: bool,
    ) -> Result<PixelRect, PlotError> {
        let steps = &self.route.steps;
        let y = (-1.15, 1.15);
        let mut chart = self.chart(area, y, last)?;
        if self.shap {
            self.curve(&mut chart, UNEXPLAINED, 1, |j| Some(steps[j].action))?;
            self.shaded_curve(&mut chart, |j| {
                self.explanation(j)
                    .map(|e| (steps[j].action, e.model_output - e.base_value))
            })?;
            self.curve(&mut chart, BASE_LINE, 2, |j| {
                self.explanation(j).map(|e| e.base_value)
            })?;
            // Monitor alarms: one translucent band per rule, stacked from the top, labelled
            // where the rule first fired.
            let mut rows: Vec<&str> = Vec::new();
            for a in &self.alarms {
                let (row, first) = match rows.iter().position(|r| *r == a.rule) {
                    Some(k) => (k, false),
                    None => {
                        rows.push(&a.rule);
                        (rows.len() - 1, true)
                    }
                };
                let top = 1.15 - 0.36 * row as f64;
                let c = if a.error {
                    Rgb(214, 39, 40)
                } else {
                    Rgb(255, 160, 0)
                };
                let (x0, x1) = (self.x[a.from], self.x[a.to]);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, top - 0.34), (x1.max(x0), top)],
                        rgb(c).mix(0.45).filled(),
                    )))
                    .map_err(draw_err)?;
                if first {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("{} {}", if a.error { "ERROR" } else { "WARN" }, a.rule),
                            (x0, top - 0.17),
                            font(LABEL_SIZE).pos(Pos::new(HPos::Left, VPos::Center)),
                        )))
                        .map_err(draw_err)?;
                }
            }
        } else {
            self.curve(&mut chart, CURVE, 2, |j| Some(steps[j].action))?;
        }
        self.marker(&mut chart, y)?;
        Ok(rect_of(chart.plotting_area()))
    }

    fn feature_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        i: usize,
        last: bool,
    ) -> Result<PixelRect, PlotError> {
        let (lo, hi) = self
            .route
            .steps
            .iter()
            .filter_map(|s| s.explanation.as_ref())
            .map(|e| e.feature_values[i])
            .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
        let y = if lo > hi {
            (0.0, 1.0) // no data
        } else if hi - lo <= 1e-9 * lo.abs().max(1.0) {
            let pad = (0.5 * lo.abs()).max(0.5);
            (lo - pad, hi + pad)
        } else {
            let pad = 0.1 * (hi - lo);
            (lo - pad, hi + pad)
        };
        let mut chart = self.chart(area, y, last)?;
        if self.shap {
            self.shaded_curve(&mut chart, |j| {
                self.explanation(j)
                    .map(|e| (e.feature_values[i], e.shap[i]))
            })?;
        } else {
            self.curve(&mut chart, CURVE, 2, |j| {
                self.explanation(j).map(|e| e.feature_values[i])
            })?;
        }
        self.marker(&mut chart, y)?;
        Ok(rect_of(chart.plotting_area()))
    }

    fn panel_title(&self, k: usize) -> String {
        let n = k + 1;
        match k {
            0 => format!("({n}) Speed and speed limit [m/s]"),
            1 if self.shap => {
                let base = self
                    .route
                    .steps
                    .iter()
                    .find_map(|s| s.explanation.as_ref().map(|e| e.base_value));
                format!(
                    "({n}) Action [\u{2212}1 = full braking, +1 = full acceleration], coloured by model output \u{2212} base value; grey line: base value E[f(z)] = {}",
                    base.map_or("-".into(), |b| plain(b, 3))
                )
            }
            1 => format!("({n}) Action [\u{2212}1 = full braking, +1 = full acceleration]"),
            _ => {
                let i = k - 2;
                let f = &self.features[i];
                let mut t = format!("({n}) {}", f.with_unit());
                if self.constant[i] {
                    let v = self
                        .route
                        .steps
                        .iter()
                        .find_map(|s| s.explanation.as_ref())
                        .map_or(0.0, |e| e.feature_values[i]);
                    t += &format!(" \u{2014} constant over the route ({})", compact(v));
                }
                t
            }
        }
    }

    /// The vertical colour bar from `top` to `bottom` (pixels relative to `strip`).
    fn color_bar<DB: DrawingBackend>(
        &self,
        strip: &DrawingArea<DB, Shift>,
        top: i32,
        bottom: i32,
    ) -> Result<PixelRect, PlotError> {
        let (bx0, bx1) = (34, 58);
        let h = (bottom - top).max(2);
        for py in top..bottom {
            let v = 1.0 - 2.0 * f64::from(py - top) / f64::from(h - 1);
            strip
                .draw(&Rectangle::new(
                    [(bx0, py), (bx1, py + 1)],
                    rgb(colormap(v)).filled(),
                ))
                .map_err(draw_err)?;
        }
        strip
            .draw(&Rectangle::new(
                [(bx0, top), (bx1, bottom)],
                RGBColor(120, 120, 120).stroke_width(1),
            ))
            .map_err(draw_err)?;
        for (v, label) in [
            (1.0, "+1"),
            (0.5, "+0.5"),
            (0.0, "0"),
            (-0.5, "\u{2212}0.5"),
            (-1.0, "\u{2212}1"),
        ] {
            let py = top + ((1.0 - v) / 2.0 * f64::from(h - 1)).round() as i32;
            strip
                .draw(&PathElement::new(
                    vec![(bx1, py), (bx1 + 5, py)],
                    RGBColor(80, 80, 80),
                ))
                .map_err(draw_err)?;
            strip
                .draw(&Text::new(
                    label,
                    (bx1 + 8, py),
                    font(LABEL_SIZE).pos(Pos::new(HPos::Left, VPos::Center)),
                ))
                .map_err(draw_err)?;
        }
        strip
            .draw(&Text::new(
                "SHAP value [action units]",
                (bx0 - 18, (top + bottom) / 2),
                font(PANEL_TITLE_SIZE)
                    .transform(FontTransform::Rotate270)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(draw_err)?;
        for (label, py, v) in [
            ("raises action", top - 14, VPos::Bottom),
            ("lowers action", bottom + 14, VPos::Top),
        ] {
            strip
                .draw(&Text::new(
                    label,
                    ((bx0 + bx1) / 2 + 12, py),
                    font(LABEL_SIZE).pos(Pos::new(HPos::Center, v)),
                ))
                .map_err(draw_err)?;
        }
        let (sx, sy) = strip.get_base_pixel();
        let u = |v: i32| u32::try_from(v.max(0)).unwrap_or(0);
        Ok(PixelRect {
            x0: u(sx + bx0),
            y0: u(sy + top),
            x1: u(sx + bx1),
            y1: u(sy + bottom),
        })
    }
}

impl Draw for RouteFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let w = if self.shap {
            WIDTH
        } else {
            WIDTH - COLOR_BAR_STRIP + 20
        };
        (w, HEADER + self.n_panels() * PANEL + X_AXIS)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<Vec<Panel>, PlotError> {
        root.fill(&WHITE_).map_err(draw_err)?;
        root.draw(&Text::new(
            self.title(),
            (Y_LABELS as i32, 14),
            font(TITLE_SIZE).pos(Pos::new(HPos::Left, VPos::Top)),
        ))
        .map_err(draw_err)?;
        let (_, body) = root.split_vertically(HEADER);
        // The same panel width in both figures; the course keeps a small right margin only.
        let (main, strip) = body.split_horizontally(WIDTH - COLOR_BAR_STRIP);
        let n = self.n_panels();
        let breaks: Vec<u32> = (1..n).map(|k| k * PANEL).collect();
        let areas = main.split_by_breakpoints([] as [u32; 0], breaks);
        let mut panels = Vec::with_capacity(areas.len() + 1);
        for (k, area) in areas.iter().enumerate() {
            let last = k + 1 == areas.len();
            let (head, plot) = area.split_vertically(PANEL_TITLE);
            head.draw(&Text::new(
                self.panel_title(k),
                (Y_LABELS as i32, 3),
                font(PANEL_TITLE_SIZE).pos(Pos::new(HPos::Left, VPos::Top)),
            ))
            .map_err(draw_err)?;
            let (kind, rect) = match k {
                0 => (PanelKind::Speed, self.speed_panel(&plot, last)?),
                1 => (PanelKind::Action, self.action_panel(&plot, last)?),
                _ => (
                    PanelKind::Feature(k - 2),
                    self.feature_panel(&plot, k - 2, last)?,
                ),
            };
            panels.push(Panel { kind, area: rect });
        }
        if self.shap {
            // The bar spans the coloured panels: the action and the features.
            let top = panels.get(1).map_or(0, |p| p.area.y0);
            let bottom = panels.last().map_or(0, |p| p.area.y1);
            let base = strip.get_base_pixel().1;
            let rel = |v: u32| i32::try_from(v).unwrap_or(0) - base;
            let bar = self.color_bar(&strip, rel(top), rel(bottom))?;
            panels.push(Panel {
                kind: PanelKind::ColorBar,
                area: bar,
            });
        }
        Ok(panels)
    }
}

/// The single-state breakdown.
struct Breakdown<'a> {
    route: &'a Route,
    index: usize,
    e: &'a StepExplanation,
    features: Vec<FeatureInfo>,
}

const BD_WIDTH: u32 = 1400;
const BD_ROW: u32 = 40;
const BD_LABELS: u32 = 380;
const BD_FOOTER: u32 = 40;

impl Breakdown<'_> {
    fn rows(&self) -> usize {
        self.features.len() + 2
    }

    /// Running sums: `cum[0] = base`, `cum[i + 1] = base + φ_0 + … + φ_i`.
    fn cumulative(&self) -> Vec<f64> {
        let mut c = Vec::with_capacity(self.features.len() + 1);
        let mut acc = self.e.base_value;
        c.push(acc);
        for phi in &self.e.shap {
            acc += phi;
            c.push(acc);
        }
        c
    }

    fn x_range(&self) -> (f64, f64) {
        let step = &self.route.steps[self.index];
        let mut lo: f64 = -1.0;
        let mut hi: f64 = 1.0;
        for v in self
            .cumulative()
            .into_iter()
            .chain([self.e.model_output, step.action, 0.0])
        {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let pad = 0.14 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

impl Draw for Breakdown<'_> {
    fn size(&self) -> (u32, u32) {
        (
            BD_WIDTH,
            HEADER + 30 + self.rows() as u32 * BD_ROW + X_AXIS + BD_FOOTER,
        )
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<Vec<Panel>, PlotError> {
        root.fill(&WHITE_).map_err(draw_err)?;
        let step = &self.route.steps[self.index];
        let e = self.e;
        root.draw(&Text::new(
            format!(
                "SHAP values at {:.1} m (step {}, t = {:.1} s): {} SHAP, model {}",
                step.position, step.step, step.time, self.route.method, self.route.model_id
            ),
            (24, 14),
            font(TITLE_SIZE).pos(Pos::new(HPos::Left, VPos::Top)),
        ))
        .map_err(draw_err)?;
        let sum: f64 = e.shap.iter().sum();
        let residual = e.base_value + sum - e.model_output;
        let (_, h) = self.size();
        root.draw(&Text::new(
            format!(
                "base value {} + sum of SHAP values {} = {} (model output {}, residual {:.1e});  policy action {};  v = {:.2} m/s, limit {:.2} m/s",
                plain(e.base_value, 3),
                signed(sum, 3),
                plain(e.base_value + sum, 3),
                plain(e.model_output, 3),
                residual,
                plain(step.action, 3),
                step.velocity,
                step.speed_limit,
            ),
            (24, h as i32 - BD_FOOTER as i32 + 8),
            font(PANEL_TITLE_SIZE).pos(Pos::new(HPos::Left, VPos::Top)),
        ))
        .map_err(draw_err)?;
        let (_, body) = root.split_vertically(HEADER);
        let (body, _) = body.split_vertically(h - HEADER - BD_FOOTER);
        let rows = self.rows();
        let (x0, x1) = self.x_range();
        let mut chart = ChartBuilder::on(&body)
            .margin_right(30)
            .margin_top(30)
            .y_label_area_size(BD_LABELS)
            .x_label_area_size(X_AXIS)
            .build_cartesian_2d(x0..x1, 0.0..rows as f64)
            .map_err(draw_err)?;
        let xfmt = tick_formatter(x0, x1);
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(0)
            .x_labels(14)
            .x_max_light_lines(1)
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .axis_style(RGBColor(120, 120, 120))
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(PANEL_TITLE_SIZE))
            .x_label_formatter(&xfmt)
            .x_desc("Action [\u{2212}1 = full braking, +1 = full acceleration]")
            .draw()
            .map_err(draw_err)?;
        let plot = chart.plotting_area();
        let r = rect_of(plot);
        let top = rows as f64;
        // Outside the action range: the policy's action is clipped there.
        for (a, b) in [(x0, -1.0), (1.0, x1)] {
            if b > a {
                plot.draw(&Rectangle::new(
                    [(a, 0.0), (b, top)],
                    RGBColor(238, 238, 238).filled(),
                ))
                .map_err(draw_err)?;
            }
        }
        plot.draw(&PathElement::new(
            vec![(0.0, 0.0), (0.0, top)],
            RGBColor(150, 150, 150),
        ))
        .map_err(draw_err)?;
        // Vertical line of the base value over all rows, the start of the waterfall.
        plot.draw(&DashedPathElement::new(
            [(e.base_value, 0.0), (e.base_value, top)],
            6,
            4,
            rgb(BASE_LINE).stroke_width(1),
        ))
        .map_err(draw_err)?;
        // Row r (0 at the top) spans y in [rows − r − 1, rows − r].
        let band = |r: usize| {
            let t = (rows - r) as f64;
            (t - 0.8, t - 0.2)
        };
        let bar = |from: f64, to: f64, r: usize, fill: Rgb, edge: Rgb| -> Result<(), PlotError> {
            let (y0, y1) = band(r);
            plot.draw(&Rectangle::new([(from, y0), (to, y1)], rgb(fill).filled()))
                .map_err(draw_err)?;
            plot.draw(&Rectangle::new(
                [(from, y0), (to, y1)],
                rgb(edge).stroke_width(1),
            ))
            .map_err(draw_err)
        };
        // Thin line from the previous bar's end down to this row.
        let connector = |x: f64, r: usize| -> Result<(), PlotError> {
            let (_, y1) = band(r);
            plot.draw(&PathElement::new(
                vec![(x, y1), (x, y1 + 0.4)],
                RGBColor(110, 110, 110),
            ))
            .map_err(draw_err)
        };
        let px = |x: f64, r: usize| {
            let (y0, y1) = band(r);
            plot.map_coordinate(&(x, 0.5 * (y0 + y1)))
        };
        let mut texts: Vec<(String, (i32, i32), HPos, RGBColor)> = Vec::new();
        let label_x = i32::try_from(r.x0).unwrap_or(0) - 14;
        // A row's label left of the plot, its number beside the bar: right of a rightward
        // bar's end, left of a leftward one's.
        let mut label = |row: usize, s: String, number: String, (from, to): (f64, f64)| {
            let (_, y) = px(0.0, row);
            texts.push((s, (label_x, y), HPos::Right, TEXT));
            if to >= from {
                let (bx, by) = px(to, row);
                texts.push((number, (bx + 8, by), HPos::Left, TEXT));
            } else {
                let (bx, by) = px(to, row);
                texts.push((number, (bx - 8, by), HPos::Right, TEXT));
            }
        };
        let cum = self.cumulative();
        bar(0.0, e.base_value, 0, BASE_LINE, BASE_LINE)?;
        label(
            0,
            "Base value E[f(z)]".into(),
            plain(e.base_value, 3),
            (0.0, e.base_value),
        );
        // One row per feature: a bar from the running sum by its SHAP value.
        for (i, f) in self.features.iter().enumerate() {
            let row = i + 1;
            let (from, to) = (cum[i], cum[i + 1]);
            let phi = e.shap[i];
            let edge = if phi >= 0.0 {
                colormap::RED
            } else {
                colormap::BLUE
            };
            bar(from, to, row, colormap(phi), edge.darker(0.2))?;
            connector(from, row)?;
            let unit = if f.unit.is_empty() || f.unit == "-" {
                String::new()
            } else {
                format!(" {}", f.unit)
            };
            label(
                row,
                format!("{} = {}{unit}", f.label, compact(e.feature_values[i])),
                signed(phi, 3),
                (from, to),
            );
        }
        // Model output.
        let out_row = rows - 1;
        connector(cum[cum.len() - 1], out_row)?;
        bar(
            0.0,
            e.model_output,
            out_row,
            colormap(e.model_output - e.base_value),
            Rgb(20, 20, 20),
        )?;
        label(
            out_row,
            "Model output f(x)".into(),
            plain(e.model_output, 3),
            (0.0, e.model_output),
        );
        // The policy's action: a solid line over all rows with its number on top.
        let a = step.action;
        plot.draw(&PathElement::new(
            vec![(a, 0.0), (a, top)],
            rgb(POLICY).stroke_width(2),
        ))
        .map_err(draw_err)?;
        let (ax, ay) = plot.map_coordinate(&(a, top));
        texts.push((
            format!("policy action {}", plain(a, 3)),
            (ax, ay - 14),
            HPos::Center,
            rgb(POLICY),
        ));
        for (s, (x, y), h, c) in texts {
            root.draw(&Text::new(
                s,
                (x, y),
                font(PANEL_TITLE_SIZE)
                    .color(&c)
                    .pos(Pos::new(h, VPos::Center)),
            ))
            .map_err(draw_err)?;
        }
        Ok(vec![Panel {
            kind: PanelKind::Breakdown,
            area: r,
        }])
    }
}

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
