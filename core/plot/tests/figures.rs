//! The three figures rendered from a synthetic route and checked pixel by pixel: sizes, the
//! colours the SHAP values call for in each panel, the grey base line, the dashed state marker,
//! rendered text; SVG output; the speed bar; bad input.

#![allow(clippy::unwrap_used)]

use rlshap_plot::colormap::{BLUE, GREY, RED};
use rlshap_plot::raster::Raster;
use rlshap_plot::{
    colormap, render_breakdown, render_course, render_rl_shap, summary, synthetic, Figure, Format,
    PanelKind, PixelRect, PlotError, RenderOptions, Rgb, Route, StateSelector, XAxis, BASE_LINE,
};
use std::time::Instant;

fn png(fig: &Figure) -> Raster {
    assert_eq!(fig.format, Format::Png);
    assert!(fig.bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
    let r = Raster::decode_png(&fig.bytes).unwrap();
    assert_eq!((r.width, r.height), (fig.width, fig.height));
    r
}

/// A panel's plotting area without its one-pixel frame.
fn inner(r: PixelRect) -> PixelRect {
    PixelRect {
        x0: r.x0 + 2,
        y0: r.y0 + 1,
        x1: r.x1 - 1,
        y1: r.y1 - 1,
    }
}

fn dark(p: Rgb) -> bool {
    p.0 < 90 && p.1 < 90 && p.2 < 90
}

/// Largest |SHAP| of each sign of feature `i` over the route.
fn extremes(route: &Route, i: usize) -> (f64, f64) {
    route
        .steps
        .iter()
        .filter_map(|s| s.explanation.as_ref())
        .fold((0.0, 0.0), |(neg, pos), e| {
            (f64::min(neg, e.shap[i]), f64::max(pos, e.shap[i]))
        })
}

fn route_and_state() -> (Route, usize) {
    let route = synthetic::route(900);
    let state = route.select(StateSelector::At(270.0)).unwrap();
    (route, state)
}

#[test]
fn rl_shap_diagram_colours_each_feature_by_its_shap_values() {
    let (route, state) = route_and_state();
    let opts = RenderOptions {
        marker: Some(state),
        ..RenderOptions::default()
    };
    let fig = render_rl_shap(&route, &opts, Format::Png).unwrap();
    let img = png(&fig);
    // Speed, action, eight features (energy_factor included, marked constant), colour bar.
    assert_eq!((fig.width, fig.height), (1400, 46 + 10 * 128 + 52));
    assert_eq!(fig.panels.len(), 11);
    let mut both_signs = 0;
    for i in 0..route.feature_names.len() {
        let area = inner(fig.panel(PanelKind::Feature(i)).unwrap());
        assert!(
            area.y1 - area.y0 > 80 && area.x1 - area.x0 > 1100,
            "{area:?}"
        );
        let red = img.count(area, Rgb::is_reddish);
        let blue = img.count(area, Rgb::is_bluish);
        let (neg, pos) = extremes(&route, i);
        // Pixels read as red or blue from |SHAP| ≈ 0.35 on (see the colour map tests).
        if pos > 0.45 {
            assert!(
                red > 100,
                "feature {i}: max SHAP {pos:.2} but {red} red pixels"
            );
        }
        if neg < -0.45 {
            assert!(
                blue > 100,
                "feature {i}: min SHAP {neg:.2} but {blue} blue pixels"
            );
        }
        if pos > 0.45 && neg < -0.45 {
            both_signs += 1;
        }
        if pos < 0.2 && neg > -0.2 {
            assert_eq!((red, blue), (0, 0), "feature {i} has only weak SHAP values");
            // Drawn in (nearly) neutral grey.
            let greyish = img.count(area, |p| {
                p != Rgb(255, 255, 255) && p.0.abs_diff(p.2) < 30 && p.0 > 120 && p.0 < 200
            });
            assert!(greyish > 500, "feature {i}: {greyish} grey pixels");
        }
    }
    assert!(
        both_signs >= 2,
        "the synthetic route has features of both signs"
    );
    // energy_factor (last): constant value, SHAP exactly 0: the curve is exactly the scale's 0.
    let ef = inner(fig.panel(PanelKind::Feature(7)).unwrap());
    assert!(img.count(ef, |p| p == GREY) > 1000);

    // Action panel: the base value as a grey horizontal line at its height.
    let act = inner(fig.panel(PanelKind::Action).unwrap());
    let (row, n) = img.best_row(act, |p| p == BASE_LINE);
    let width = act.x1 - act.x0;
    assert!(n > width * 8 / 10, "base line covers {n} of {width} px");
    let full = fig.panel(PanelKind::Action).unwrap();
    let y_of = |v: f64| f64::from(full.y0) + (1.15 - v) / 2.3 * f64::from(full.y1 - full.y0);
    assert!(
        (f64::from(row) - y_of(0.08)).abs() <= 3.0,
        "base line at row {row}, expected {:.0}",
        y_of(0.08)
    );
    // The action itself is coloured: it accelerates (red) early and brakes (blue) before 600 m.
    assert!(img.count(act, Rgb::is_reddish) > 200);
    assert!(img.count(act, Rgb::is_bluish) > 200);
    // The speed panel has its two curves and no SHAP colours.
    let speed = inner(fig.panel(PanelKind::Speed).unwrap());
    assert!(img.count(speed, |p| p == Rgb(255, 127, 14)) > 500);
    assert!(img.count(speed, |p| p == Rgb(31, 119, 180)) > 500);

    // The dashed line at the chosen state, in every panel, at its position.
    let x = route.steps[state].position;
    for p in fig.panels.iter().filter(|p| p.kind != PanelKind::ColorBar) {
        let col = f64::from(p.area.x0) + x / 1000.0 * f64::from(p.area.x1 - p.area.x0);
        let a = inner(p.area);
        let hits = (col as u32 - 2..=col as u32 + 2)
            .map(|c| {
                img.count(
                    PixelRect {
                        x0: c,
                        x1: c + 1,
                        ..a
                    },
                    |q| q == Rgb(20, 20, 20),
                )
            })
            .max()
            .unwrap();
        let h = (a.y1 - a.y0) as usize;
        assert!(hits > h / 3 && hits < h, "{:?}: {hits} of {h}", p.kind);
    }

    // Colour bar: red on top, grey in the middle, blue at the bottom.
    let bar = fig.panel(PanelKind::ColorBar).unwrap();
    let xm = (bar.x0 + bar.x1) / 2;
    assert_eq!(img.pixel(xm, bar.y0 + 1), RED);
    assert_eq!(img.pixel(xm, bar.y1 - 1), BLUE);
    assert!(img.pixel(xm, (bar.y0 + bar.y1) / 2).0.abs_diff(GREY.0) < 4);
    assert_eq!(bar.y0, fig.panel(PanelKind::Action).unwrap().y0);

    // Text is rendered (title and panel titles): dark anti-aliased glyph pixels.
    let title = PixelRect {
        x0: 60,
        y0: 8,
        x1: 900,
        y1: 42,
    };
    assert!(img.count(title, dark) > 800, "title text");
    let aa = img.count(title, |p| p.0 > 90 && p.0 < 230 && p.0 == p.2);
    assert!(aa > 200, "text is anti-aliased: {aa}");
}

#[test]
fn course_shows_the_same_panels_without_shap_colours() {
    let (route, _) = route_and_state();
    let fig = render_course(&route, &RenderOptions::default(), Format::Png).unwrap();
    let img = png(&fig);
    // Same panel heights as the RL-SHAP diagram, no colour-bar strip.
    assert_eq!((fig.width, fig.height), (1290, 46 + 10 * 128 + 52));
    assert_eq!(fig.panels.len(), 10);
    assert!(fig.panel(PanelKind::ColorBar).is_none());
    let shap = render_rl_shap(&route, &RenderOptions::default(), Format::Png).unwrap();
    for (a, b) in fig.panels.iter().zip(&shap.panels) {
        assert_eq!(a, b, "panels line up between Fig. 3 and Fig. 5");
    }
    for i in 0..8 {
        let area = inner(fig.panel(PanelKind::Feature(i)).unwrap());
        assert_eq!(img.count(area, Rgb::is_reddish), 0, "feature {i}");
        assert!(
            img.count(area, |p| p == Rgb(31, 119, 180)) > 900,
            "feature {i} curve"
        );
    }
    // No marker asked for: no dashed line anywhere in the panels.
    for p in &fig.panels {
        assert_eq!(img.count(inner(p.area), |q| q == Rgb(20, 20, 20)), 0);
    }
}

#[test]
fn breakdown_draws_every_contribution_and_the_policy_action() {
    let (route, state) = route_and_state();
    let e = route.steps[state].explanation.clone().unwrap();
    let fig = render_breakdown(&route, state, Format::Png).unwrap();
    let img = png(&fig);
    assert_eq!(fig.width, 1400);
    assert_eq!(fig.height, 46 + 30 + 10 * 40 + 52 + 40);
    let area = inner(fig.panel(PanelKind::Breakdown).unwrap());
    // Each non-zero contribution is a bar filled with its SHAP value's colour, the longer the
    // wider: pixels of that colour ∝ |SHAP|.
    let px_per_unit = {
        let (lo, hi) = (-1.0f64, 1.0f64); // the axis covers at least the action range
        f64::from(area.x1 - area.x0) / (hi - lo)
    };
    for (i, &phi) in e.shap.iter().enumerate() {
        if phi.abs() < 0.02 {
            continue;
        }
        let n = img.count(area, |p| p == colormap(phi));
        let expected = phi.abs() * px_per_unit * 24.0 * 0.5; // 24 px bars, axis ≥ 2 units wide
        assert!(n as f64 > expected * 0.8, "feature {i} ({phi:+.3}): {n} px");
    }
    // The policy's action: a green vertical line through all rows.
    let green = Rgb(0, 140, 70);
    let (_, n) = img.best_column(area, |p| p == green);
    assert!(n > (area.y1 - area.y0) * 9 / 10, "policy line {n}");
    // Labels and numbers are text: lots of dark pixels left of the plot.
    let labels = PixelRect {
        x0: 20,
        y0: area.y0,
        x1: area.x0 - 10,
        y1: area.y1,
    };
    assert!(img.count(labels, dark) > 3000);
    // A step without an explanation cannot be broken down.
    let gap = route
        .steps
        .iter()
        .position(|s| s.explanation.is_none())
        .unwrap();
    assert!(matches!(
        render_breakdown(&route, gap, Format::Png),
        Err(PlotError::NotExplained(_))
    ));
}

#[test]
fn time_axis_moves_the_marker_to_the_state_time() {
    let mut route = synthetic::route(600);
    // Slow start: time no longer proportional to position.
    for s in &mut route.steps {
        s.time = (s.time * 10.0).sqrt();
    }
    let state = route.select(StateSelector::At(700.0)).unwrap();
    let opts = RenderOptions {
        x_axis: XAxis::Time,
        marker: Some(state),
    };
    let fig = render_rl_shap(&route, &opts, Format::Png).unwrap();
    let img = png(&fig);
    let area = fig.panel(PanelKind::Feature(0)).unwrap();
    let t_end = route.steps.last().unwrap().time;
    let want = f64::from(area.x0) + route.steps[state].time / t_end * f64::from(area.x1 - area.x0);
    let (col, n) = img.best_column(inner(area), |q| q == Rgb(20, 20, 20));
    assert!(n > 20);
    assert!((f64::from(col) - want).abs() <= 3.0, "{col} vs {want:.0}");
}

#[test]
fn svg_output() {
    let (route, state) = route_and_state();
    let opts = RenderOptions {
        marker: Some(state),
        ..RenderOptions::default()
    };
    for fig in [
        render_course(&route, &opts, Format::Svg).unwrap(),
        render_rl_shap(&route, &opts, Format::Svg).unwrap(),
        render_breakdown(&route, state, Format::Svg).unwrap(),
    ] {
        let s = std::str::from_utf8(&fig.bytes).unwrap();
        assert!(s.starts_with("<svg"), "{}", &s[..40]);
        assert!(s.trim_end().ends_with("</svg>"));
        assert!(s.contains(&format!("width=\"{}\"", fig.width)));
        assert!(s.contains("Velocity"));
        assert!(s.contains("font-family=\"DejaVu Sans, sans-serif\""));
    }
    let s = String::from_utf8(render_rl_shap(&route, &opts, Format::Svg).unwrap().bytes).unwrap();
    let hex = |c: Rgb| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
    assert!(s.contains(&hex(BASE_LINE)), "base line");
    assert!(s.contains(&hex(colormap(1.0))) && s.contains(&hex(colormap(-1.0))));
    assert!(s.contains("SHAP value [action units]"));
}

#[test]
fn a_2000_step_route_renders_well_within_two_seconds() {
    let route = synthetic::route(2000);
    let t = Instant::now();
    let state = route.default_state().unwrap();
    let opts = RenderOptions {
        marker: Some(state),
        ..RenderOptions::default()
    };
    let figs = [
        render_course(&route, &opts, Format::Png).unwrap(),
        render_rl_shap(&route, &opts, Format::Png).unwrap(),
        render_breakdown(&route, state, Format::Png).unwrap(),
    ];
    let s = summary(&route).unwrap();
    let dt = t.elapsed();
    assert!(dt.as_secs_f64() < 2.0, "{dt:?}");
    assert_eq!(s.steps, 2000);
    // PNGs stay small (compressed, mostly white).
    for f in &figs {
        assert!(f.bytes.len() < 400_000, "{} bytes", f.bytes.len());
    }
}

#[test]
fn save_writes_the_file_atomically_and_names_the_path_on_error() {
    let (route, state) = route_and_state();
    let fig = render_breakdown(&route, state, Format::Png).unwrap();
    let dir = std::env::temp_dir().join(format!("rlshap-plot-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("breakdown.png");
    fig.save(&path).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), fig.bytes);
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(names.len(), 1, "no temporary file left");
    std::fs::remove_dir_all(&dir).unwrap();
    let err = fig.save(&dir.join("missing/x.png")).unwrap_err();
    assert!(
        matches!(&err, PlotError::Io { path, .. } if path.ends_with("missing/x.png")),
        "{err}"
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let opts = RenderOptions::default();
    let empty = Route {
        feature_names: vec!["velocity".into()],
        method: "exact".into(),
        model_id: "m".into(),
        steps: vec![],
    };
    assert_eq!(
        render_course(&empty, &opts, Format::Png).unwrap_err(),
        PlotError::EmptyRoute
    );
    assert_eq!(
        render_rl_shap(&empty, &opts, Format::Svg).unwrap_err(),
        PlotError::EmptyRoute
    );
    assert_eq!(
        render_breakdown(&empty, 0, Format::Png).unwrap_err(),
        PlotError::EmptyRoute
    );
    assert_eq!(summary(&empty).unwrap_err(), PlotError::EmptyRoute);

    // No explanations: the course still draws (speed and action), nothing else does.
    let mut bare = synthetic::route(100);
    bare.steps.iter_mut().for_each(|s| s.explanation = None);
    let fig = render_course(&bare, &opts, Format::Png).unwrap();
    let img = png(&fig);
    assert!(
        img.count(inner(fig.panel(PanelKind::Action).unwrap()), |p| p
            == Rgb(31, 119, 180))
            > 300
    );
    assert_eq!(
        render_rl_shap(&bare, &opts, Format::Png).unwrap_err(),
        PlotError::NoExplanations
    );
    assert_eq!(
        render_breakdown(&bare, 3, Format::Png).unwrap_err(),
        PlotError::NoExplanations
    );
    assert_eq!(summary(&bare).unwrap_err(), PlotError::NoExplanations);
    assert_eq!(
        bare.select(StateSelector::At(10.0)).unwrap_err(),
        PlotError::NoExplanations
    );

    let route = synthetic::route(100);
    assert!(matches!(
        route.select(StateSelector::At(1000.5)),
        Err(PlotError::OutsideRoute { .. })
    ));
    assert!(matches!(
        route.select(StateSelector::At(-1.0)),
        Err(PlotError::OutsideRoute { .. })
    ));
    assert_eq!(
        render_breakdown(&route, 100, Format::Png).unwrap_err(),
        PlotError::BadIndex {
            index: 100,
            len: 100
        }
    );
    let marker_out = RenderOptions {
        marker: Some(500),
        ..opts
    };
    assert!(matches!(
        render_rl_shap(&route, &marker_out, Format::Png),
        Err(PlotError::BadIndex { index: 500, .. })
    ));

    // Truncated or inconsistent explanations.
    let mut short = route.clone();
    short.steps[10].explanation.as_mut().unwrap().shap.pop();
    let e = render_rl_shap(&short, &opts, Format::Png).unwrap_err();
    assert_eq!(
        e.to_string(),
        "step 10: shap has 7 values, the route has 8 features"
    );
    let mut nan = route.clone();
    nan.steps[20].action = f64::NAN;
    assert!(matches!(
        render_course(&nan, &opts, Format::Png),
        Err(PlotError::NonFinite { step: 20, .. })
    ));
    let mut nameless = route.clone();
    nameless.feature_names.clear();
    assert!(matches!(
        summary(&nameless),
        Err(PlotError::FeatureCount { expected: 0, .. })
    ));
    // An unknown speed limit (no preview for a step) is a gap, not an error.
    let mut gap = route.clone();
    gap.steps[30].speed_limit = f64::NAN;
    let fig = render_course(&gap, &opts, Format::Png).unwrap();
    let speed = inner(fig.panel(PanelKind::Speed).unwrap());
    assert!(png(&fig).count(speed, |p| p == Rgb(255, 127, 14)) > 300);
    // A single step, or all steps at one position: drawn, not a division by zero.
    let mut one = route.clone();
    one.steps.truncate(1);
    let fig = render_rl_shap(
        &one,
        &RenderOptions {
            marker: Some(0),
            ..opts
        },
        Format::Png,
    )
    .unwrap();
    assert_eq!(fig.panels.len(), 11);
    render_breakdown(&one, 0, Format::Png).unwrap();
    assert_eq!(one.select(StateSelector::At(0.0)), Ok(0));
}

/// The learning curve draws its text through plotters' default families (`sans-serif`), which
/// the other figures never register: it must render on its own.
#[test]
fn learning_curve_renders() {
    use rlshap_plot::{render_learning_curve, LearningPoint};
    assert!(render_learning_curve(&[]).unwrap().is_none());
    let pts: Vec<LearningPoint> = (0..20u64)
        .map(|i| LearningPoint {
            step: i * 25_000,
            eval_mean_return: -1000.0 / (1.0 + i as f64) - 110.0,
            train_return_mean: (i > 0).then(|| -800.0 / i as f64 - 150.0),
        })
        .collect();
    let fig = render_learning_curve(&pts).unwrap().unwrap();
    let r = Raster::decode_png(&fig.bytes).unwrap();
    assert_eq!((r.width, r.height), (1000, 560));
    let dark = r
        .rgb
        .chunks_exact(3)
        .filter(|p| p.iter().all(|&c| c < 100))
        .count();
    assert!(dark > 500, "text and axes drawn: {dark} dark pixels");
}
