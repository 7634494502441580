//! `rlshap plot BAG`: the paper's three figures from a recorded bag — the course (Fig. 3), the
//! RL-SHAP diagram (Fig. 5) and the single-state breakdown (Fig. 4) — and the per-feature SHAP
//! summary (printed and written next to the figures).

use crate::error::input;
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use rlshap_plot::{
    render_breakdown, render_course, render_rl_shap_marked, summary, Alarm, Format, RenderOptions,
    Route, StateSelector, Summary, XAxis,
};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum XArg {
    /// Position along the route, m.
    Position,
    /// Simulation time since the episode's first state, s.
    Time,
    /// Step number (the paper's notebook plots against the log index).
    Step,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    Png,
    Svg,
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The bag (rosbag2 directory or .mcap file) of a run with the explainer; its first
    /// episode is plotted.
    pub bag: PathBuf,
    /// Output directory (created if missing): course, rl_shap and breakdown figures,
    /// summary.txt and summary.json.
    #[arg(long, short, value_name = "DIR", default_value = "plots")]
    pub out: PathBuf,
    /// X axis of the course and the RL-SHAP diagram.
    #[arg(long, value_enum, default_value = "position")]
    pub x: XArg,
    /// State of the breakdown and of the dashed line: the first explained step at or past
    /// this position [default: 270 m (the paper's Fig. 4), or the middle explained step of a
    /// shorter route].
    #[arg(long, value_name = "METRES", conflicts_with = "step")]
    pub at: Option<f64>,
    /// State of the breakdown and of the dashed line by step number.
    #[arg(long, value_name = "N")]
    pub step: Option<u32>,
    /// Image formats, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "png")]
    pub format: Vec<FormatArg>,
    /// Rules whose active spans the RL-SHAP diagram marks (the explanation monitor, as
    /// `rlshap monitor`); default: the shipped rules.
    #[arg(long, value_name = "FILE")]
    pub rules: Option<PathBuf>,
    /// The explained actor, for the coverage rules' background set; default: the shipped actor.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Do not run the monitor (no rule marks).
    #[arg(long, conflicts_with_all = ["rules", "model"])]
    pub no_monitor: bool,
}

/// What to draw, independent of where the route came from.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    pub x_axis: XAxis,
    pub state: Option<StateSelector>,
    pub formats: Vec<Format>,
}

impl From<XArg> for XAxis {
    fn from(x: XArg) -> XAxis {
        match x {
            XArg::Position => XAxis::Position,
            XArg::Time => XAxis::Time,
            XArg::Step => XAxis::Step,
        }
    }
}

/// The requested image formats, each once, in the order given.
pub fn formats(args: &[FormatArg]) -> Vec<Format> {
    let mut formats: Vec<Format> = Vec::new();
    for f in args {
        let f = match f {
            FormatArg::Png => Format::Png,
            FormatArg::Svg => Format::Svg,
        };
        if !formats.contains(&f) {
            formats.push(f);
        }
    }
    formats
}

impl PlotArgs {
    pub fn options(&self) -> PlotOptions {
        PlotOptions {
            x_axis: self.x.into(),
            state: match (self.at, self.step) {
                (Some(m), _) => Some(StateSelector::At(m)),
                (None, Some(n)) => Some(StateSelector::Step(n)),
                (None, None) => None,
            },
            formats: formats(&self.format),
        }
    }
}

/// What [`plot_route`] wrote.
#[derive(Debug)]
pub struct Written {
    pub files: Vec<PathBuf>,
    /// Index into the route's steps of the state shown.
    pub state: usize,
    pub summary: Summary,
}

pub fn run(a: PlotArgs) -> Result<()> {
    let route = crate::bagread::route_from_bag(&a.bag)?;
    let alarms = if a.no_monitor {
        Vec::new()
    } else {
        let m = crate::commands::monitor::MonitorArgs {
            bag: a.bag.clone(),
            rules: a.rules.clone(),
            model: a.model.clone(),
            background: None,
            json: false,
            write_profile: None,
        };
        let r = crate::commands::monitor::replay(&m)?;
        crate::commands::monitor::alarms(&r, &route)
    };
    let w = plot_route_marked(&route, &a.options(), &a.out, &alarms)
        .with_context(|| format!("plotting {}", a.bag.display()))?;
    print!("{}", w.summary);
    println!();
    if let Some(text) = method_fidelity(&a.bag, &a.out)? {
        print!("{text}");
        println!();
    }
    for f in &w.files {
        tracing::info!("wrote {}", f.display());
    }
    eprintln!(
        "{} files in {} (state: step {})",
        w.files.len(),
        a.out.display(),
        route.steps[w.state].step
    );
    Ok(())
}

/// When the bag holds explanations of exact and of other methods: each other method's fidelity
/// table against exact on the steps both explained, printed and written to `fidelity.txt` and
/// `fidelity.json` in `out`.
fn method_fidelity(bag: &Path, out: &Path) -> Result<Option<String>> {
    let mut by = crate::bagread::explanations_by_method(bag)?;
    let Some(exact) = by.remove("exact") else {
        return Ok(None);
    };
    if by.is_empty() {
        return Ok(None);
    }
    let mut text = String::new();
    let mut json = serde_json::Map::new();
    for (method, ex) in &by {
        let (mut r, mut e) = (Vec::new(), Vec::new());
        let mut names = Vec::new();
        for (key, m) in ex {
            let Some(x) = exact.get(key) else { continue };
            if x.shap_values.len() != m.shap_values.len() {
                continue;
            }
            names.clone_from(&m.feature_names);
            let conv = |v: &rlshap_msgs::Explanation| rlshap_shap::Explanation {
                base_value: v.base_value,
                fx: v.model_output,
                phi: v.shap_values.clone(),
            };
            r.push(conv(x));
            e.push(conv(m));
        }
        if r.is_empty() {
            continue;
        }
        let f = rlshap_fidelity::compare(&names, &r, &e, 5)
            .map_err(|e| input(format!("{}: {e}", bag.display())))?;
        text.push_str(&f.to_text(method, "exact"));
        json.insert(method.clone(), serde_json::to_value(&f)?);
    }
    if json.is_empty() {
        return Ok(None);
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    crate::io::write_atomic(&out.join("fidelity.txt"), text.as_bytes())?;
    let body = serde_json::to_string_pretty(&serde_json::Value::Object(json))?;
    crate::io::write_atomic(&out.join("fidelity.json"), (body + "\n").as_bytes())?;
    Ok(Some(text))
}

/// Draws the three figures of `route` in every format and writes the summary, all into `out`.
/// Bad routes (no steps, no explanations, a state outside the route) are input errors.
pub fn plot_route(route: &Route, o: &PlotOptions, out: &Path) -> Result<Written> {
    plot_route_marked(route, o, out, &[])
}

/// [`plot_route`] with monitor alarms marked on the RL-SHAP diagram.
pub fn plot_route_marked(
    route: &Route,
    o: &PlotOptions,
    out: &Path,
    alarms: &[Alarm],
) -> Result<Written> {
    if route.steps.is_empty() {
        return Err(input("no vehicle states with commands: nothing to plot"));
    }
    if route.explained() == 0 {
        return Err(input(
            "no explanations (nothing on the explanation topic): record with explainer_node running to plot SHAP values",
        ));
    }
    route.validate().map_err(input)?;
    let state = match o.state {
        Some(sel) => route.select(sel),
        None => route.default_state(),
    }
    .map_err(|e| match (o.state, &e) {
        (Some(StateSelector::At(_)), rlshap_plot::PlotError::OutsideRoute { .. }) => {
            input(format!("--at: {e}"))
        }
        (Some(StateSelector::Step(_)), _) => input(format!("--step: {e}")),
        _ => input(e),
    })?;
    let summary = summary(route).map_err(input)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let figure_opts = RenderOptions {
        x_axis: o.x_axis,
        marker: Some(state),
    };
    // The paper's Fig. 3 has no state marker; Fig. 5 has the dashed line.
    let course_opts = RenderOptions {
        marker: None,
        ..figure_opts
    };
    let mut files = Vec::new();
    for &format in &o.formats {
        let ext = format.extension();
        for (name, fig) in [
            ("course", render_course(route, &course_opts, format)),
            (
                "rl_shap",
                render_rl_shap_marked(route, &figure_opts, alarms, format),
            ),
            ("breakdown", render_breakdown(route, state, format)),
        ] {
            let path = out.join(format!("{name}.{ext}"));
            fig.and_then(|f| f.save(&path))
                .with_context(|| format!("{}", path.display()))?;
            files.push(path);
        }
    }
    let text = out.join("summary.txt");
    crate::io::write_atomic(&text, format!("{summary}\n").as_bytes())?;
    files.push(text);
    let json = out.join("summary.json");
    let body = serde_json::to_string_pretty(&summary).context("summary JSON")?;
    crate::io::write_atomic(&json, (body + "\n").as_bytes())?;
    files.push(json);
    Ok(Written {
        files,
        state,
        summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Args as Cli, Command};
    use clap::Parser;
    use rlshap_nn::ActorModel;
    use rlshap_plot::raster::Raster;
    use rlshap_plot::{render_rl_shap, PanelKind, Rgb, RouteStep, StepExplanation, BASE_LINE};
    use rlshap_shap::{BackgroundSet, DeepExplainer, Explainer};
    use rlshap_sim::{Env, EnvConfig, Feature, Track};

    /// The real pipeline without DDS: the paper's actor drives the paper route, DeepSHAP (the
    /// paper's method) explains every state against a background of every 10th route state,
    /// as the explainer node would.
    fn paper_route() -> Route {
        let model = ActorModel::load(&rlshap_node::model::paper_actor_path()).unwrap();
        let features: Vec<Feature> = model
            .feature_names
            .iter()
            .map(|n| Feature::from_name(n).unwrap())
            .collect();
        let raw = |obs: &rlshap_sim::Observation| -> Vec<f64> {
            features.iter().map(|&f| obs.get(f)).collect()
        };
        let mut env = Env::fixed(Track::preset("paper").unwrap(), EnvConfig::default());
        let mut obs = env.reset();
        let mut states = Vec::new(); // (step, time, position, velocity, limit, raw, action)
        loop {
            let x = raw(&obs);
            let a = model.act(&x);
            let st = *env.state();
            states.push((
                st.steps,
                st.time,
                st.position,
                st.velocity,
                obs.get(Feature::CurrentSpeedLimit),
                x,
                a,
            ));
            let s = env.step(a);
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        let m = model.n_inputs();
        let norm = |x: &[f64]| {
            let mut n = vec![0.0; m];
            model.normalize(x, &mut n);
            n
        };
        let bg: Vec<f64> = states.iter().step_by(10).flat_map(|s| norm(&s.5)).collect();
        let bg = BackgroundSet::new(m, bg, None).unwrap();
        let ex = DeepExplainer::new(&model.actor.cast::<f64>(), &bg).unwrap();
        let xs: Vec<f64> = states.iter().flat_map(|s| norm(&s.5)).collect();
        let expl = ex.explain_many(&xs, true).unwrap();
        Route {
            feature_names: model.feature_names.clone(),
            method: "deep".into(),
            model_id: model.model_id(),
            steps: states
                .into_iter()
                .zip(expl)
                .map(
                    |((step, time, position, velocity, limit, x, a), e)| RouteStep {
                        step,
                        time,
                        position,
                        velocity,
                        speed_limit: limit,
                        action: a,
                        explanation: Some(StepExplanation {
                            base_value: e.base_value,
                            model_output: e.fx,
                            shap: e.phi,
                            feature_values: x,
                        }),
                    },
                )
                .collect(),
        }
    }

    fn options(args: &[&str]) -> PlotOptions {
        let mut argv = vec!["rlshap", "plot", "BAG"];
        argv.extend_from_slice(args);
        match Cli::try_parse_from(argv).unwrap().command {
            Command::Plot(a) => a.options(),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn flags() {
        let o = options(&[]);
        assert_eq!(
            (o.x_axis, o.state, o.formats.clone()),
            (XAxis::Position, None, vec![Format::Png])
        );
        let o = options(&["--x", "time", "--at", "270", "--format", "svg,png,svg"]);
        assert_eq!(o.x_axis, XAxis::Time);
        assert_eq!(o.state, Some(StateSelector::At(270.0)));
        assert_eq!(o.formats, vec![Format::Svg, Format::Png]);
        assert_eq!(
            options(&["--step", "12"]).state,
            Some(StateSelector::Step(12))
        );
        for bad in [
            &["--at", "3", "--step", "4"][..],
            &["--format", "jpg"],
            &["--x", "distance"],
            &["--at", "far"],
        ] {
            let mut argv = vec!["rlshap", "plot", "BAG"];
            argv.extend_from_slice(bad);
            assert!(Cli::try_parse_from(argv).is_err(), "{bad:?}");
        }
        assert!(
            Cli::try_parse_from(["rlshap", "plot"]).is_err(),
            "BAG is required"
        );
    }

    #[test]
    fn paper_route_figures_and_findings() {
        let route = paper_route();
        assert!(route.steps.len() > 800);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("figs");
        let o = PlotOptions {
            x_axis: XAxis::Position,
            state: None,
            formats: vec![Format::Png, Format::Svg],
        };
        let w = plot_route(&route, &o, &out).unwrap();
        assert_eq!(w.files.len(), 8);
        for f in &w.files {
            assert!(std::fs::metadata(f).unwrap().len() > 500, "{}", f.display());
        }
        // The default state is the paper's: the first step at or past 270 m.
        let s = &route.steps[w.state];
        assert!(s.position >= 270.0 && route.steps[w.state - 1].position < 270.0);

        // The RL-SHAP diagram: red and blue where a feature's SHAP values have both signs,
        // the grey base line in the action panel.
        let fig = render_rl_shap(
            &route,
            &RenderOptions {
                marker: Some(w.state),
                ..RenderOptions::default()
            },
            Format::Png,
        )
        .unwrap();
        let png = std::fs::read(out.join("rl_shap.png")).unwrap();
        assert_eq!(png, fig.bytes, "the file is the rendered figure");
        let img = Raster::decode_png(&png).unwrap();
        assert_eq!((img.width, img.height), (fig.width, fig.height));
        let mut both = 0;
        for i in 0..route.feature_names.len() {
            let (neg, pos) = route
                .steps
                .iter()
                .filter_map(|s| s.explanation.as_ref())
                .fold((0.0f64, 0.0f64), |(a, b), e| {
                    (a.min(e.shap[i]), b.max(e.shap[i]))
                });
            let area = fig.panel(PanelKind::Feature(i)).unwrap();
            let (red, blue) = (
                img.count(area, Rgb::is_reddish),
                img.count(area, Rgb::is_bluish),
            );
            if pos > 0.5 {
                assert!(
                    red > 50,
                    "{}: SHAP up to {pos:.2}, {red} red px",
                    route.feature_names[i]
                );
            }
            if neg < -0.5 {
                assert!(
                    blue > 50,
                    "{}: SHAP down to {neg:.2}, {blue} blue px",
                    route.feature_names[i]
                );
            }
            if pos > 0.5 && neg < -0.5 {
                both += 1;
            }
        }
        assert!(
            both >= 1,
            "some feature pushes both ways on the paper route"
        );
        let act = fig.panel(PanelKind::Action).unwrap();
        let (_, n) = img.best_row(act, |p| p == BASE_LINE);
        assert!(n > (act.x1 - act.x0) * 8 / 10, "base line {n} px");

        // The paper's findings as numbers: velocity's SHAP falls as the speed rises ("blue for
        // high velocities, red for low"), the current speed limit matters a lot, the next-but-one
        // limit little, and energy_factor (constant) not at all.
        let by = |name: &str| {
            w.summary
                .features
                .iter()
                .find(|f| f.name == name)
                .unwrap()
                .clone()
        };
        let v = by("velocity");
        assert!(v.correlation.unwrap() < -0.5, "{v:?}");
        let cur = by("current_speed_limit");
        let far = by("future_speed_limit_2");
        assert!(
            cur.mean_abs_shap > 3.0 * far.mean_abs_shap,
            "{cur:?} {far:?}"
        );
        let ef = by("energy_factor");
        assert!(ef.constant && ef.correlation.is_none() && ef.dominance == 0.0);
        let shares: f64 = w.summary.features.iter().map(|f| f.dominance).sum();
        assert!((shares - 1.0).abs() < 1e-9);
        let text = std::fs::read_to_string(out.join("summary.txt")).unwrap();
        assert!(text.contains("Current speed limit") && text.contains("Energy factor (constant)"));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(json["explained"], route.steps.len());
    }

    #[test]
    fn bad_routes_are_input_errors() {
        let dir = tempfile::tempdir().unwrap();
        let o = PlotOptions {
            x_axis: XAxis::Position,
            state: Some(StateSelector::At(5000.0)),
            formats: vec![Format::Png],
        };
        let mut route = rlshap_plot::synthetic::route(200);
        let e = plot_route(&route, &o, dir.path()).unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        assert!(
            format!("{e:#}").contains("--at: 5000 m is outside the route"),
            "{e:#}"
        );
        let o = PlotOptions {
            state: Some(StateSelector::Step(9999)),
            ..o
        };
        let e = plot_route(&route, &o, dir.path()).unwrap_err();
        assert!(
            format!("{e:#}").starts_with("--step: the route has no step 9999"),
            "{e:#}"
        );
        route.steps.iter_mut().for_each(|s| s.explanation = None);
        let e = plot_route(&route, &o, dir.path()).unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        assert!(format!("{e:#}").contains("no explanations"), "{e:#}");
        route.steps.clear();
        let e = plot_route(&route, &o, dir.path()).unwrap_err();
        assert!(format!("{e:#}").contains("nothing to plot"), "{e:#}");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "nothing written"
        );
    }
}
