#[path = "../src/bench/b4.rs"]
#[allow(dead_code)]
mod b4;
use anguilla_solvers::SqpOptions;

#[test]
fn explore() {
    let scipy = [19, 9, 501, 2, 4, 6, 13, 7, 44, 9, 6, 7];
    let variants: Vec<(&str, SqpOptions)> = vec![
        ("default", SqpOptions::default()),
        ("nochange", SqpOptions { objective_change_tol: 0.0, ..Default::default() }),
        ("nosoc", SqpOptions { second_order_correction: false, ..Default::default() }),
        ("opt1e-5", SqpOptions { optimality_tol: 1e-5, ..Default::default() }),
        ("feas1e-8", SqpOptions { feasibility_tol: 1e-8, ..Default::default() }),
    ];
    for (label, o) in variants {
        let mut line = format!("{label:>14}:");
        let mut wins = 0;
        for (k, name) in b4::PROBLEMS.iter().enumerate() {
            let r = b4::run_problem(name, &o).unwrap();
            let ok = r.report.status == anguilla_solvers::Status::Converged
                && (r.report.f - r.fstar).abs() <= 1e-6 * r.fstar.abs().max(1.0);
            if r.report.n_gev <= scipy[k] {
                wins += 1;
            }
            line += &format!(" {}{}/{}", if ok { "" } else { "!" }, r.report.n_gev, r.report.n_fev);
        }
        eprintln!("{line}  wins {wins}");
    }
}

#[test]
fn trace() {
    let which = std::env::var("HS").unwrap_or("hs035".into());
    let hs = b4::problem(&which).unwrap();
    let mut p = anguilla_solvers::Problem::from_graph(&hs.graph).unwrap();
    let mut obs = |_: &anguilla_solvers::Problem, it: &anguilla_solvers::Iteration| {
        eprintln!(
            "{:3} f={:.12e} opt={:.3e} feas={:.3e} step={:.3e} a={:.3} el={} x={:?}",
            it.iteration, it.f, it.optimality, it.feasibility, it.step, it.step_length, it.elastic, it.x
        );
        anguilla_solvers::Control::Continue
    };
    let r = anguilla_solvers::sqp(&mut p, &SqpOptions::default(), &mut obs);
    eprintln!("{:?} {}", r.status, r.message);
}
