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
