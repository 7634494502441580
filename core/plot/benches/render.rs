//! Rendering a 2,000-step route: each figure alone and all three as the CLI does (PNG), plus
//! the RL-SHAP diagram as SVG. The bar: all three figures in ≤ 2 s.

use criterion::{criterion_group, criterion_main, Criterion};
use rlshap_plot::{
    render_breakdown, render_course, render_rl_shap, summary, synthetic, Format, RenderOptions,
};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let route = synthetic::route(2000);
    let state = route.default_state().expect("explained route");
    let opts = RenderOptions {
        marker: Some(state),
        ..RenderOptions::default()
    };
    let mut g = c.benchmark_group("render_2000_steps");
    g.sample_size(10);
    g.bench_function("course_png", |b| {
        b.iter(|| render_course(black_box(&route), &opts, Format::Png).expect("course"))
    });
    g.bench_function("rl_shap_png", |b| {
        b.iter(|| render_rl_shap(black_box(&route), &opts, Format::Png).expect("rl-shap"))
    });
    g.bench_function("breakdown_png", |b| {
        b.iter(|| render_breakdown(black_box(&route), state, Format::Png).expect("breakdown"))
    });
    g.bench_function("rl_shap_svg", |b| {
        b.iter(|| render_rl_shap(black_box(&route), &opts, Format::Svg).expect("svg"))
    });
    g.bench_function("all_three_png_and_summary", |b| {
        b.iter(|| {
            let r = black_box(&route);
            (
                render_course(r, &opts, Format::Png).expect("course"),
                render_rl_shap(r, &opts, Format::Png).expect("rl-shap"),
                render_breakdown(r, state, Format::Png).expect("breakdown"),
                summary(r).expect("summary"),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
