//! Each operator against hand-computed traces, hysteresis, rule references, and the errors a
//! rules file can have.

use crate::{Background, EventKind, Monitor, Profile, Record, RuleSet};

fn names() -> Vec<String> {
    vec!["x".into(), "y".into()]
}

fn rules(body: &str) -> Result<RuleSet, crate::RuleError> {
    RuleSet::parse(body, "test.yaml", None, &names())
}

fn one(when: &str) -> String {
    format!("rules:\n  - id: r\n    severity: WARN\n    when: \"{when}\"\n    message: m\n")
}

fn rec(step: u32, x: f64, y: f64) -> Record {
    Record {
        step,
        time: 0.1 * f64::from(step),
        features: vec![x, y],
        normalized: vec![x / 10.0, y / 10.0],
        shap: vec![x, y],
        ..Default::default()
    }
}

/// The robustness of rule `r` at each step of the trace.
fn margins(when: &str, xs: &[f64], ys: &[f64]) -> Vec<f64> {
    let set = rules(&one(when)).unwrap_or_else(|e| panic!("{e}"));
    let mut m = Monitor::new(&set, &names(), None).unwrap();
    xs.iter()
        .zip(ys)
        .enumerate()
        .map(|(k, (&x, &y))| {
            m.step(&rec(k as u32, x, y)).unwrap();
            m.status()[0].margin.unwrap()
        })
        .collect()
}

fn close(a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{a:?} vs {b:?}");
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-12, "{a:?} vs {b:?}");
    }
}

#[test]
fn predicates_and_boolean_connectives() {
    let x = [0.0, 2.0, 4.0];
    close(
        &margins("x > 1 and not (x > 3)", &x, &[0.0; 3]),
        &[-1.0, 1.0, -1.0],
    );
    close(
        &margins("x < 1 or x >= 3", &x, &[0.0; 3]),
        &[1.0, -1.0, 1.0],
    );
    close(&margins("x == 2", &x, &[0.0; 3]), &[-2.0, 0.0, -2.0]);
    close(&margins("x != 2", &x, &[0.0; 3]), &[2.0, 0.0, 2.0]);
    // implies: max(−φ, ψ)
    close(
        &margins("x > 1 implies y > 0", &x, &[5.0, -1.0, 3.0]),
        &[5.0, -1.0, 3.0],
    );
    close(
        &margins("abs(x - 3) * 2 > max(y, 1) / 2", &x, &[4.0, 0.0, 0.0]),
        &[4.0, 1.5, 1.5],
    );
    // shap.x and norm.x
    close(
        &margins("shap.y - norm.x > 0", &x, &[1.0, 1.0, 1.0]),
        &[1.0, 0.8, 0.6],
    );
}

#[test]
fn historically_over_steps_and_seconds() {
    let x = [1.0, 2.0, 3.0, -1.0, 5.0, 6.0, 7.0];
    let z = [0.0; 7];
    // Before 3 evaluations have been seen the window is incomplete: at most 0.
    let want = [0.0, 0.0, 1.0, -1.0, -1.0, -1.0, 5.0];
    close(&margins("historically[3](x > 0)", &x, &z), &want);
    // [t − 0.2 s, t] at 0.1 s steps holds the same three evaluations.
    close(&margins("historically[0.2s](x > 0)", &x, &z), &want);
    close(&margins("historically[200ms](x > 0)", &x, &z), &want);
}

#[test]
fn once_and_atleast() {
    let z = [0.0; 5];
    close(
        &margins("once[2](x > 0)", &[-1.0, 2.0, -3.0, -4.0], &z[..4]),
        &[-1.0, 2.0, 2.0, -3.0],
    );
    // k-th largest in the window; fewer than k samples: at most 0.
    close(
        &margins("atleast[2, 3](x > 0)", &[1.0, -1.0, 2.0, -2.0, -3.0], &z),
        &[0.0, -1.0, 1.0, -1.0, -2.0],
    );
    // k = 1 is once.
    close(
        &margins("atleast[1, 2](x > 0)", &[-1.0, 2.0, -3.0, -4.0], &z[..4]),
        &[-1.0, 2.0, 2.0, -3.0],
    );
}

#[test]
fn since_rise_fall() {
    // s_t = max(ψ_t, min(φ_t, s_{t−1}))
    close(
        &margins(
            "since(x > 0, y > 0)",
            &[1.0, 1.0, -1.0, 1.0],
            &[-1.0, 2.0, -1.0, -1.0],
        ),
        &[-1.0, 2.0, -1.0, -1.0],
    );
    close(
        &margins("since(x > 0, y > 0)", &[1.0, 3.0, 4.0], &[-1.0, 2.0, -5.0]),
        &[-1.0, 2.0, 2.0],
    );
    let x = [1.0, 2.0, -1.0, 3.0];
    let z = [0.0; 4];
    close(&margins("rise(x > 0)", &x, &z), &[1.0, -1.0, -2.0, 1.0]);
    close(&margins("fall(x > 0)", &x, &z), &[-1.0, -2.0, 1.0, -3.0]);
}

#[test]
fn prev_delta_and_numeric_windows() {
    let x = [1.0, 3.0, 2.0];
    let z = [0.0; 3];
    close(&margins("delta(x) > 0", &x, &z), &[0.0, 2.0, -1.0]);
    close(&margins("x > prev(x)", &x, &z), &[0.0, 2.0, -1.0]);
    close(
        &margins("mean[2](x) > 0", &[1.0, 3.0, -5.0], &z),
        &[1.0, 2.0, -1.0],
    );
    close(&margins("max[2](x) > 2", &x, &z), &[-1.0, 1.0, 1.0]);
    close(&margins("min[1s](x) > 0", &x, &z), &[1.0, 1.0, 1.0]);
}

#[test]
fn hysteresis_and_events() {
    let t = "rules:\n  - id: r\n    severity: ERROR\n    features: [x]\n    when: x > 0\n    \
             message: 'x = {x:+.1} at {step}, margin {margin:.2}'\n    clear: {margin: 0.5, steps: 2}\n";
    let set = rules(t).unwrap();
    let mut m = Monitor::new(&set, &names(), None).unwrap();
    let mut ev = Vec::new();
    for (k, x) in [1.0, -0.2, -1.0, 0.3, -1.0, -1.0, 2.0]
        .into_iter()
        .enumerate()
    {
        ev.extend(m.step(&rec(k as u32, x, 0.0)).unwrap().iter().cloned());
    }
    let got: Vec<(EventKind, u32)> = ev.iter().map(|e| (e.kind, e.step)).collect();
    assert_eq!(
        got,
        [
            (EventKind::Fired, 0),
            (EventKind::Cleared, 5),
            (EventKind::Fired, 6)
        ]
    );
    assert_eq!(ev[0].message, "x = +1.0 at 0, margin 1.00");
    assert_eq!(ev[1].message, "cleared: x = -1.0 at 5, margin -1.00");
    assert_eq!(ev[0].features, ["x"]);
    let st = &m.status()[0];
    assert_eq!(
        (st.stats.fired, st.stats.holding, st.stats.evaluations),
        (2, 3, 7)
    );
    assert!(st.active);
    assert_eq!(st.stats.active_steps, 5 + 1);
}

#[test]
fn a_new_episode_clears_and_restarts() {
    let set = rules(&one("historically[2](x > 0)")).unwrap();
    let mut m = Monitor::new(&set, &names(), None).unwrap();
    m.step(&rec(0, 1.0, 0.0)).unwrap();
    assert_eq!(m.step(&rec(1, 1.0, 0.0)).unwrap().len(), 1);
    let mut r = rec(0, 1.0, 0.0);
    r.episode = 1;
    r.time = 5.0;
    let ev = m.step(&r).unwrap().to_vec();
    assert_eq!(ev.len(), 1);
    assert_eq!(
        (ev[0].kind, ev[0].episode, ev[0].step),
        (EventKind::Cleared, 0, 1)
    );
    // The window restarted: incomplete again.
    assert_eq!(m.status()[0].margin, Some(0.0));
    // Out of order within an episode: an error, nothing changes.
    let mut back = rec(0, 1.0, 0.0);
    back.episode = 1;
    back.time = 5.0;
    assert!(m
        .step(&back)
        .unwrap_err()
        .to_string()
        .contains("step order"));
    let mut bad = rec(1, f64::NAN, 0.0);
    bad.episode = 1;
    bad.time = 5.1;
    assert!(m.step(&bad).is_err());
    assert_eq!(m.records(), 3);
}

#[test]
fn rule_references_and_foreach() {
    let t = "rules:\n  - id: a\n    severity: WARN\n    when: x > 1\n    message: a\n  \
             - id: b\n    severity: ERROR\n    when: rule.a and rule.big.y\n    message: b\n  \
             - id: big\n    severity: WARN\n    foreach: all\n    when: abs(shap.$f) > 2\n    \
             message: '{feature} {shap.$f:.1}'\n";
    let set = rules(t).unwrap();
    let mut m = Monitor::new(&set, &names(), None).unwrap();
    let ids: Vec<String> = m.status().into_iter().map(|s| s.id).collect();
    assert_eq!(ids, ["a", "b", "big.x", "big.y"]);
    let ev = m.step(&rec(0, 3.0, 4.0)).unwrap().to_vec();
    // b = min(x − 1, |y| − 2) = min(2, 2)
    let b = ev.iter().find(|e| e.rule == "b").unwrap();
    assert!((b.margin - 2.0).abs() < 1e-12);
    let by = ev.iter().find(|e| e.rule == "big.y").unwrap();
    assert_eq!(
        (by.message.as_str(), by.features.clone()),
        ("y 4.0", vec!["y".to_string()])
    );
}

#[test]
fn derived_signals() {
    // top_flip: the top |SHAP| feature changed (x → y at step 1, back at step 3).
    let xs = [3.0, 1.0, 1.0, 5.0];
    let ys = [1.0, 2.0, 2.0, 0.0];
    close(&margins("top_flip", &xs, &ys), &[-2.0, 1.0, -1.0, 5.0]);
    close(
        &margins("top_feature > 0.5", &xs, &ys),
        &[-0.5, 0.5, 0.5, -0.5],
    );
    close(&margins("state_delta > 0", &xs, &ys), &[0.0, 0.2, 0.0, 0.4]);
    close(
        &margins("episode_time > 0.15", &xs, &ys),
        &[-0.15, -0.05, 0.05, 0.15],
    );
    // The background: rows (0, 0) and (0.5, 0.5) in normalized units.
    let set = rules(&one("bg_outside > 0 or bg_distance > 1")).unwrap();
    let bg = Background::new(2, vec![0.0, 0.0, 0.5, 0.5]).unwrap();
    let mut m = Monitor::new(&set, &names(), Some(bg)).unwrap();
    m.step(&rec(0, 8.0, 5.0)).unwrap(); // normalized (0.8, 0.5): 0.3 outside
    assert!((m.status()[0].margin.unwrap() - 0.3).abs() < 1e-12);
    // Without a background the rule is disabled, not wrong.
    let mut m = Monitor::new(&set, &names(), None).unwrap();
    m.step(&rec(0, 8.0, 5.0)).unwrap();
    assert!(m.status()[0].disabled.is_some() && m.status()[0].margin.is_none());
}

#[test]
fn reference_profile() {
    let dir = std::env::temp_dir().join(format!("rlshap-monitor-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = Profile::from_records(
        &[rec(0, 1.0, -2.0), rec(1, 3.0, 0.0)],
        &names(),
        "t",
        "m",
        "exact",
    );
    assert_eq!(p.mean_abs_shap["x"], 2.0);
    std::fs::write(dir.join("p.json"), serde_json::to_string(&p).unwrap()).unwrap();
    let t = "reference: p.json\nrules:\n  - id: d\n    severity: WARN\n    foreach: [y]\n    \
             when: mean[2](abs(shap.$f)) > ref.$f\n    message: m\n";
    std::fs::write(dir.join("r.yaml"), t).unwrap();
    let set = RuleSet::load(&dir.join("r.yaml"), &names()).unwrap();
    let mut m = Monitor::new(&set, &names(), None).unwrap();
    m.step(&rec(0, 0.0, 3.0)).unwrap();
    assert_eq!(m.status()[0].id, "d.y");
    assert!((m.status()[0].margin.unwrap() - 2.0).abs() < 1e-12); // 3 − 1
                                                                  // Without the reference: an error at its use.
    let e = rules(&t.replace("reference: p.json\n", "")).unwrap_err();
    assert!(e.message.contains("reference profile"), "{e}");
    std::fs::remove_dir_all(dir).ok();
}

/// (file text, line, column, text the message contains)
#[test]
fn errors_name_file_line_column_and_rule() {
    let base = "rules:\n  - id: r\n    severity: WARN\n    when: x > 1\n    message: m\n";
    let cases: Vec<(String, usize, usize, &str)> = vec![
        // unknown feature in an expression: points at the name
        (
            base.replace("x > 1", "shap.velocity > 1"),
            4,
            11,
            "unknown feature 'velocity'",
        ),
        (
            base.replace("x > 1", "x > 1 and z < 2"),
            4,
            21,
            "unknown signal 'z'",
        ),
        (
            base.replace("x > 1", "'x > 1 and z < 2'"),
            4,
            22,
            "unknown signal 'z'",
        ),
        // bad operator
        (
            base.replace("x > 1", "wobble[3](x > 1)"),
            4,
            11,
            "unknown operator 'wobble'",
        ),
        (base.replace("x > 1", "x >> 1"), 4, 14, "unexpected '>'"),
        (base.replace("x > 1", "x + 1"), 4, 11, "must be a condition"),
        (
            base.replace("x > 1", "historically[3](x)"),
            4,
            27,
            "needs a condition",
        ),
        (
            base.replace("x > 1", "x > 1 and 2"),
            4,
            21,
            "needs a condition",
        ),
        (
            base.replace("x > 1", "historically[0](x > 1)"),
            4,
            11,
            "window",
        ),
        (
            base.replace("x > 1", "once(x > 1)"),
            4,
            11,
            "needs a window",
        ),
        // missing severity, bad severity
        (
            base.replace("    severity: WARN\n", ""),
            2,
            7,
            "missing 'severity'",
        ),
        (base.replace("WARN", "FATAL"), 3, 15, "WARN or ERROR"),
        (
            base.replace("message: m", "message: '{nope:.2}'"),
            5,
            16,
            "unknown signal 'nope'",
        ),
        (
            base.replace("message: m", "messge: m"),
            5,
            5,
            "unknown key 'messge'",
        ),
        (
            base.replace("message: m", "message: m\n    features: [x, w]"),
            6,
            19,
            "unknown feature 'w'",
        ),
        (
            base.replace("rules:", "rulez:"),
            1,
            1,
            "unknown key 'rulez'",
        ),
        (format!("{base}{}", &base[7..]), 6, 9, "duplicate rule id"),
        (base.replace("x > 1", "$f > 1"), 4, 11, "foreach"),
        // YAML syntax
        (base.replace("message: m", "message: [m"), 6, 1, ""),
    ];
    for (text, line, col, want) in cases {
        let e = rules(&text).unwrap_err();
        assert_eq!((e.line, e.col), (line, col), "{e}\n{text}");
        assert!(e.to_string().contains(want), "{e}");
        assert!(
            e.to_string()
                .starts_with(&format!("test.yaml:{line}:{col}: ")),
            "{e}"
        );
        if line >= 2 && !want.is_empty() && !want.contains("rulez") {
            assert!(
                e.rule.as_deref() == Some("r") || want.contains("duplicate"),
                "{e}"
            );
        }
    }
}

#[test]
fn a_cycle_of_rule_references_is_an_error() {
    let t = "rules:\n  - id: a\n    severity: WARN\n    when: rule.b or x > 1\n    message: a\n  \
             - id: b\n    severity: WARN\n    when: not rule.c\n    message: b\n  \
             - id: c\n    severity: ERROR\n    when: rule.a\n    message: c\n";
    let e = rules(t).unwrap_err();
    assert_eq!(
        (e.line, e.col, e.rule.as_deref()),
        (4, 11, Some("a")),
        "{e}"
    );
    assert!(e.message.contains("cycle: a → b → c → a"), "{e}");
    let self_ref =
        "rules:\n  - id: a\n    severity: WARN\n    when: x > 0 and rule.a\n    message: a\n";
    assert!(rules(self_ref).unwrap_err().message.contains("a → a"));
    let unknown = self_ref.replace("rule.a", "rule.zz");
    assert!(rules(&unknown)
        .unwrap_err()
        .message
        .contains("unknown rule 'zz'"));
}

#[test]
fn block_scalar_positions() {
    let t = "rules:\n  - id: r\n    severity: WARN\n    when: >\n      x > 1 and\n      bogus < 2\n    message: m\n";
    let e = rules(t).unwrap_err();
    assert_eq!((e.line, e.col), (6, 7), "{e}");
}
