//! The single-state breakdown (the paper's Fig. 4): a waterfall from the base value through
//! each feature's SHAP value to the model output, with the policy's action over all rows.

use super::*;

/// The single-state breakdown.
pub(super) struct Breakdown<'a> {
    pub(super) route: &'a Route,
    pub(super) index: usize,
    pub(super) e: &'a StepExplanation,
    pub(super) features: Vec<FeatureInfo>,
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

    /// The title line and the footer with the additivity check and the state.
    fn draw_texts<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), PlotError> {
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
        .map_err(draw_err)
    }

    /// The chart between header and footer, with its x axis drawn.
    fn chart<'b, DB: DrawingBackend>(
        &self,
        root: &'b DrawingArea<DB, Shift>,
    ) -> Result<Chart<'b, DB>, PlotError> {
        let (_, h) = self.size();
        let (_, body) = root.split_vertically(HEADER);
        let (body, _) = body.split_vertically(h - HEADER - BD_FOOTER);
        let (x0, x1) = self.x_range();
        let mut chart = ChartBuilder::on(&body)
            .margin_right(30)
            .margin_top(30)
            .y_label_area_size(BD_LABELS)
            .x_label_area_size(X_AXIS)
            .build_cartesian_2d(x0..x1, 0.0..self.rows() as f64)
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
        Ok(chart)
    }

    /// Grey outside the action range, the zero line and the dashed base-value line.
    fn draw_background<DB: DrawingBackend>(&self, plot: &Plot<DB>) -> Result<(), PlotError> {
        let (x0, x1) = self.x_range();
        let top = self.rows() as f64;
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
            [(self.e.base_value, 0.0), (self.e.base_value, top)],
            6,
            4,
            rgb(BASE_LINE).stroke_width(1),
        ))
        .map_err(draw_err)
    }

    /// The waterfall's rows: base value, one per feature, model output.
    fn draw_rows<DB: DrawingBackend>(&self, w: &mut Waterfall<'_, DB>) -> Result<(), PlotError> {
        let e = self.e;
        let cum = self.cumulative();
        w.bar(0.0, e.base_value, 0, BASE_LINE, BASE_LINE)?;
        w.label(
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
            w.bar(from, to, row, colormap(phi), edge.darker(0.2))?;
            w.connector(from, row)?;
            let unit = if f.unit.is_empty() || f.unit == "-" {
                String::new()
            } else {
                format!(" {}", f.unit)
            };
            w.label(
                row,
                format!("{} = {}{unit}", f.label, compact(e.feature_values[i])),
                signed(phi, 3),
                (from, to),
            );
        }
        // Model output.
        let out_row = w.rows - 1;
        w.connector(cum[cum.len() - 1], out_row)?;
        w.bar(
            0.0,
            e.model_output,
            out_row,
            colormap(e.model_output - e.base_value),
            Rgb(20, 20, 20),
        )?;
        w.label(
            out_row,
            "Model output f(x)".into(),
            plain(e.model_output, 3),
            (0.0, e.model_output),
        );
        Ok(())
    }

    /// The policy's action: a solid line over all rows with its number on top.
    fn draw_action<DB: DrawingBackend>(&self, w: &mut Waterfall<'_, DB>) -> Result<(), PlotError> {
        let a = self.route.steps[self.index].action;
        let top = w.rows as f64;
        w.plot
            .draw(&PathElement::new(
                vec![(a, 0.0), (a, top)],
                rgb(POLICY).stroke_width(2),
            ))
            .map_err(draw_err)?;
        let (ax, ay) = w.plot.map_coordinate(&(a, top));
        w.texts.push((
            format!("policy action {}", plain(a, 3)),
            (ax, ay - 14),
            HPos::Center,
            rgb(POLICY),
        ));
        Ok(())
    }
}

/// The plotting area of a chart.
type Plot<DB> = DrawingArea<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The rows of the waterfall on the plotting area, and the texts drawn after them on the root
/// (labels left of the plot, numbers beside the bars).
struct Waterfall<'p, DB: DrawingBackend> {
    plot: &'p Plot<DB>,
    rows: usize,
    label_x: i32,
    texts: Vec<(String, (i32, i32), HPos, RGBColor)>,
}

impl<DB: DrawingBackend> Waterfall<'_, DB> {
    /// Row r (0 at the top) spans y in [rows − r − 1, rows − r].
    fn band(&self, r: usize) -> (f64, f64) {
        let t = (self.rows - r) as f64;
        (t - 0.8, t - 0.2)
    }

    fn bar(&self, from: f64, to: f64, r: usize, fill: Rgb, edge: Rgb) -> Result<(), PlotError> {
        let (y0, y1) = self.band(r);
        self.plot
            .draw(&Rectangle::new([(from, y0), (to, y1)], rgb(fill).filled()))
            .map_err(draw_err)?;
        self.plot
            .draw(&Rectangle::new(
                [(from, y0), (to, y1)],
                rgb(edge).stroke_width(1),
            ))
            .map_err(draw_err)
    }

    /// Thin line from the previous bar's end down to this row.
    fn connector(&self, x: f64, r: usize) -> Result<(), PlotError> {
        let (_, y1) = self.band(r);
        self.plot
            .draw(&PathElement::new(
                vec![(x, y1), (x, y1 + 0.4)],
                RGBColor(110, 110, 110),
            ))
            .map_err(draw_err)
    }

    /// Pixel position of `x` at the middle of row `r`.
    fn px(&self, x: f64, r: usize) -> (i32, i32) {
        let (y0, y1) = self.band(r);
        self.plot.map_coordinate(&(x, 0.5 * (y0 + y1)))
    }

    /// A row's label left of the plot, its number beside the bar: right of a rightward bar's
    /// end, left of a leftward one's.
    fn label(&mut self, row: usize, s: String, number: String, (from, to): (f64, f64)) {
        let (_, y) = self.px(0.0, row);
        self.texts.push((s, (self.label_x, y), HPos::Right, TEXT));
        let (bx, by) = self.px(to, row);
        if to >= from {
            self.texts.push((number, (bx + 8, by), HPos::Left, TEXT));
        } else {
            self.texts.push((number, (bx - 8, by), HPos::Right, TEXT));
        }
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
        self.draw_texts(root)?;
        let chart = self.chart(root)?;
        let plot = chart.plotting_area();
        let r = rect_of(plot);
        self.draw_background(plot)?;
        let mut w = Waterfall {
            plot,
            rows: self.rows(),
            label_x: i32::try_from(r.x0).unwrap_or(0) - 14,
            texts: Vec::new(),
        };
        self.draw_rows(&mut w)?;
        self.draw_action(&mut w)?;
        for (s, (x, y), h, c) in w.texts {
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
