//! Renders the three figures of the synthetic route and prints its summary:
//! `cargo run -p rlshap-plot --example figures -- OUT_DIR [STEPS]`.

use rlshap_plot::{
    render_breakdown, render_course, render_rl_shap, summary, synthetic, Format, RenderOptions,
};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "target/figures".into()));
    let n: u32 = args.next().map_or(Ok(1000), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;
    let route = synthetic::route(n);
    let state = route.default_state()?;
    let opts = RenderOptions {
        marker: Some(state),
        ..RenderOptions::default()
    };
    for format in [Format::Png, Format::Svg] {
        let ext = format.extension();
        render_course(&route, &opts, format)?.save(&out.join(format!("course.{ext}")))?;
        render_rl_shap(&route, &opts, format)?.save(&out.join(format!("rl_shap.{ext}")))?;
        render_breakdown(&route, state, format)?.save(&out.join(format!("breakdown.{ext}")))?;
    }
    println!("{}", summary(&route)?);
    Ok(())
}
