//! The hidden-effect suite of issue 7: 40 coupon library trials, 20 null trials, 10 trials with
//! an effect outside the library and actuator-bending library trials through the module finite
//! elements (2 in CI, 6 in the audit), on committed seeds; the stand-in pipelines "always gent",
//! "always none" and "closest by RMSE" must fail it. `cargo test --test discovery -- --ignored`
//! runs the audit variant on fresh seeds (printed; `DISCOVERY_SEED` reproduces a run).

mod discovery_harness;

use discovery_harness::{Hidden, make_trial, plan, print_table, real_answers, recovery, run_all, score, stand_in};

fn suite(base_seed: u64, label: &str, bending: usize) {
    let started = std::time::Instant::now();
    let trials: Vec<_> = plan(bending)
        .into_iter()
        .enumerate()
        .map(|(k, h)| make_trial(k, base_seed.wrapping_add(1000 + k as u64), h))
        .collect();
    assert_eq!(trials.iter().filter(|t| matches!(t.hidden, Hidden::Library(_))).count(), 40);
    assert_eq!(trials.iter().filter(|t| matches!(t.hidden, Hidden::Bending(_))).count(), bending);
    eprintln!("trials generated in {:.1} s", started.elapsed().as_secs_f64());
    let root = std::env::temp_dir().join(format!("anguilla-discovery-{label}-{}", std::process::id()));
    let outcomes = run_all(&trials, &root);
    print_table(&trials, &outcomes);
    let (answers, gains) = real_answers(&outcomes);
    let real = score(&trials, &answers, Some(&gains));
    eprintln!("{}", real.line(&format!("pipeline ({label}, base seed {base_seed})")));
    let (n, median, covered) = recovery(&trials, &outcomes);
    eprintln!(
        "parameter recovery (diagnostic): median relative error {median:.3} over {n} trials, 95% intervals cover the truth in {covered}/{n}"
    );
    let mut stand_ins_fail = true;
    for which in ["always gent", "always none", "closest by RMSE"] {
        let s = score(&trials, &stand_in(&outcomes, which), None);
        eprintln!("{}", s.line(which));
        stand_ins_fail &= !s.passes();
    }
    let _ = std::fs::remove_dir_all(&root);
    eprintln!("suite run time: {:.1} s", started.elapsed().as_secs_f64());
    assert!(real.passes(), "the pipeline fails the suite: {}", real.line("pipeline"));
    assert!(stand_ins_fail, "a stand-in pipeline passes the suite, so the suite cannot tell a pipeline from a guess");
}

#[test]
fn hidden_effect_suite_on_committed_seeds() {
    // Two bending trials through the FEM (a deadband and an angle offset; one bending discovery
    // is a few CPU minutes in the dev profile); DISCOVERY_CI_BENDING=N runs N instead.
    let bending = std::env::var("DISCOVERY_CI_BENDING").ok().and_then(|s| s.parse().ok()).unwrap_or(2);
    suite(0, "ci", bending);
}

#[test]
#[ignore = "audit: fresh seeds, run with --ignored"]
fn hidden_effect_suite_audit_on_fresh_seeds() {
    let seed = std::env::var("DISCOVERY_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or_else(|| {
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(std::process::id() as u64);
        h.finish()
    });
    eprintln!("audit base seed: {seed} (DISCOVERY_SEED={seed} reproduces this run)");
    suite(seed, "audit", 6);
}

/// The bending trials of the suite alone, with their table and times (a diagnostic; the
/// suite above scores them with the rest). `DISCOVERY_BENDING=N` trials (default 6),
/// `DISCOVERY_SEED` the base seed (default 0, the CI seeds).
#[test]
#[ignore = "diagnostic: the bending trials alone, run with --ignored"]
fn bending_trials_alone() {
    let started = std::time::Instant::now();
    let n = std::env::var("DISCOVERY_BENDING").ok().and_then(|s| s.parse().ok()).unwrap_or(6);
    let seed: u64 = std::env::var("DISCOVERY_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
    let trials: Vec<_> = plan(n)
        .into_iter()
        .enumerate()
        .filter(|(_, h)| matches!(h, Hidden::Bending(_)))
        .map(|(k, h)| make_trial(k, seed.wrapping_add(1000 + k as u64), h))
        .collect();
    eprintln!("{} bending trials generated in {:.1} s", trials.len(), started.elapsed().as_secs_f64());
    let root = std::env::temp_dir().join(format!("anguilla-discovery-bending-{}", std::process::id()));
    let outcomes = run_all(&trials, &root);
    print_table(&trials, &outcomes);
    let (answers, _) = real_answers(&outcomes);
    let correct = trials
        .iter()
        .zip(&answers)
        .filter(|(t, a)| a.verdict == "explained" && t.hidden.library().is_some_and(|n| a.cause == [n]))
        .count();
    let within =
        trials.iter().zip(&answers).filter(|(t, a)| a.verdict == "explained" && a.heldout <= 1.15 * t.sigma).count();
    eprintln!(
        "bending: correct {correct}/{}, held-out ≤ 1.15σ in {within} explained; run time {:.1} s",
        trials.len(),
        started.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&root);
}
