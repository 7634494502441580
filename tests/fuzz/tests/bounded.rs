//! The bounded fuzz run of the test command: 2,100 bag mutants (small seed bags, every chunk
//! compression) and 600 of each other input kind, from a fixed seed; zero crashes allowed.
//! Long runs: `cargo run --release -p rlshap-fuzz -- run --bag-mutants 100000` (README).

use rlshap_fuzz::run::run;

#[test]
fn bounded_fuzz_run_finds_no_crash() {
    let scratch = tempfile::tempdir().expect("tempdir");
    let t = std::time::Instant::now();
    let report = run(1, 2100, 600, true, scratch.path(), None).expect("seeds");
    for (kind, tally) in &report.kinds {
        eprintln!("{}", tally.summary(kind));
        for (id, what, msg) in tally.crashes.iter().take(10) {
            eprintln!("  crash: {kind} mutant {id} ({what}): {msg}");
        }
    }
    eprintln!("bounded fuzz run: {:.1} s", t.elapsed().as_secs_f64());
    let (_, bags) = &report.kinds[0];
    assert!(bags.inputs >= 2000 && bags.rejected > 0 && bags.accepted > 0);
    for (kind, tally) in &report.kinds[1..] {
        assert!(tally.inputs >= 500, "{kind}");
    }
    assert_eq!(
        report.crashes(),
        0,
        "crashes (rerun with `rlshap-fuzz run --seed 1 --save DIR` to keep the inputs)"
    );
}

/// Every committed regression input (`tests/regressions/`) through its readers in-process.
#[test]
fn regression_inputs_are_rejected_cleanly() {
    use rlshap_fuzz::targets::{self, Outcome, QuietPanics};
    let _quiet = QuietPanics::new();
    let root = rlshap_fuzz::workspace_root().join("tests/regressions");
    let scratch = tempfile::tempdir().expect("tempdir");
    let mut n = 0;
    let mut bad = Vec::new();
    for kind in ["bags", "states", "tracks", "launch", "models"] {
        let Ok(dir) = std::fs::read_dir(root.join(kind)) else {
            continue;
        };
        for e in dir.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "md") {
                continue;
            }
            let o = match kind {
                "bags" => targets::bag_readers(&p, scratch.path()),
                "models" => targets::model_file(&std::fs::read(&p).unwrap_or_default()),
                _ => {
                    let text = std::fs::read_to_string(&p).unwrap_or_default();
                    match kind {
                        "states" => targets::states_csv(
                            &text,
                            &rlshap_fuzz::seeds::state_columns().expect("columns"),
                        ),
                        "tracks" => targets::track_json(&text),
                        _ => targets::launch_yaml(&text),
                    }
                }
            };
            let valid = p.file_name().is_some_and(|n| n == "valid");
            if matches!(o, Outcome::Crash(_)) || matches!(o, Outcome::Accepted) != valid {
                bad.push(format!("{}: {o:?}", p.display()));
            }
            n += 1;
        }
    }
    drop(_quiet);
    assert!(bad.is_empty(), "{bad:#?}");
    assert!(n >= 14, "{n} regression inputs");
}
