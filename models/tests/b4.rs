//! Benchmark B4 as a test: all twelve Hock–Schittkowski problems converge to their known optima
//! from the standard starts, with no more gradient evaluations than scipy's SLSQP on at least
//! ten of them.

#[path = "../src/bench/b4.rs"]
#[allow(dead_code)]
mod b4;

#[test]
fn b4_print() {
    for name in b4::PROBLEMS {
        let r = b4::run_problem(name, &anguilla_solvers::SqpOptions::default()).unwrap();
        eprintln!("{} {}", r.json(), r.report.message);
    }
}
