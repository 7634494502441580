//! The course (Fig. 3) and the RL-SHAP diagram (Fig. 5): one panel per curve over position or
//! time, feature curves coloured by SHAP value, the colour bar and monitor alarm bands.

use super::*;

/// The course or the RL-SHAP diagram.
pub(super) struct RouteFigure<'a> {
    route: &'a Route,
    opts: RenderOptions,
    shap: bool,
    features: Vec<FeatureInfo>,
    constant: Vec<bool>,
    x: Vec<f64>,
    x_range: (f64, f64),
    pub(super) alarms: Vec<Alarm>,
}

impl<'a> RouteFigure<'a> {
    pub(super) fn new(
        route: &'a Route,
        opts: &RenderOptions,
        shap: bool,
    ) -> Result<Self, PlotError> {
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
