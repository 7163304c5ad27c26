//! Benchmark B4 as a test: all twelve Hock–Schittkowski problems converge to their known optima
//! from the standard starts, and need no more gradient evaluations than scipy's SLSQP on at
//! least ten of them.

use anguilla_models::bench::{HS_PROBLEMS, run_b4_problem};
use anguilla_solvers::{SqpOptions, Status};

/// scipy 1.17.1 SLSQP (`ftol=1e-10, maxiter=500`, analytic gradients) on the same problems:
/// gradient evaluations (`ngev`) as printed by `/work/venv/bin/python anchors/hs_slsqp.py`.
/// HS007 stops at scipy's iteration limit (501 gradient evaluations, `success: false`).
const SCIPY_NGEV: [(&str, usize); 12] = [
    ("hs001", 19),
    ("hs006", 9),
    ("hs007", 501),
    ("hs021", 2),
    ("hs028", 4),
    ("hs035", 6),
    ("hs039", 13),
    ("hs040", 7),
    ("hs046", 44),
    ("hs065", 9),
    ("hs071", 6),
    ("hs076", 7),
];

#[test]
fn b4_converges_to_the_known_optima_with_at_most_slsqps_gradients() {
    let mut at_most = 0;
    for (name, scipy) in SCIPY_NGEV {
        assert!(HS_PROBLEMS.contains(&name));
        let (rec, report) = run_b4_problem(name, &SqpOptions::default()).unwrap();
        eprintln!("{}", serde_json::to_string(&rec).unwrap());
        assert_eq!(report.status, Status::Converged, "{name}: {}", report.message);
        assert!(rec.converged);
        let tol = 1e-6 * rec.fstar.abs().max(1.0);
        assert!((rec.f - rec.fstar).abs() <= tol, "{name}: f = {}, f* = {}", rec.f, rec.fstar);
        assert!(rec.feasibility <= 1e-8, "{name}: feasibility {}", rec.feasibility);
        assert_eq!(rec.n_gev, report.n_gev);
        if rec.n_gev <= scipy {
            at_most += 1;
        }
    }
    assert!(at_most >= 10, "only {at_most} of 12 problems within scipy's gradient count");
}
