//! Where the time of a structural solve of the actuator module goes: the module on the
//! geometry model's mesh (`module_problem(k, …)`, hex8 mean dilatation, baseline materials,
//! push–pull follower pressure) loaded from 0 to a pressure (or through a sweep) by `step_to`,
//! with every factorization and solve of the tangent timed.
//!
//! `cargo run --release --example fem_solve_timing -- [K] [P_KPA] [LINEAR] [--verbose]`
//!
//! - `K`: the module mesh level (0: 3 690 unknowns, 1: 24 990, 2: 179 190; default 0);
//! - `P_KPA`: target pressure in kPa (default 5), or a sweep `START:STOP:STEP` (kPa, one load
//!   stepping per point as `anguilla simulate bending` runs it, a line per point);
//! - `LINEAR`: `auto` (the structure's default, sparse LBLᵀ), `lu`, `llt`, `lblt` (default `auto`);
//! - `--verbose`: Newton's per-iteration log (with step sizes, decrements and times);
//! - `--secant`: warm starts from the secant predictor instead of the last converged state;
//! - `--full-attempts`: no early stop of diverging Newton attempts;
//! - `--factor-at-solution`: factorize at each converged state (unused without an adjoint);
//! - `--chord`: chord steps with `chord_contraction = 0.1` (off by default, see `FemNewton`);
//! - `--energy-line-search`: Newton steps shortened to the energy's minimum along them
//!   (`FemNewtonOptions::energy_line_search`);
//! - `--full-integration`: the fully integrated hex8 (locking, stiff) instead of mean dilatation;
//! - `--tight-intermediate`: load steps before a target solved to Newton's full tolerance
//!   (`StepOptions::intermediate_rtol = None`) instead of the default 1e-6;
//! - `--threads N`: the numeric factorizations on `N` threads (as `simulate bending --threads`;
//!   the factor may then differ from the sequential one in the last bits);
//! - `--always-double`: every converged load step doubles the increment
//!   (`StepOptions::grow_within_iterations = usize::MAX`) instead of only the fast ones;
//! - `--one-iteration`: a single Newton iteration at the target pressure from `u = 0` (one
//!   factorization and one solve; the solve then reports non-convergence), to measure the fill,
//!   the factorization time and the memory of meshes too large for the whole load path.
//!
//! Prints unknowns, tangent nonzeros, fill of the factor, load steps, Newton iterations,
//! factorizations, time per factorization and per solve, total time, and peak RSS (`VmHWM`).

use anguilla::graph::{Factorization, LinearError, LinearKind, LinearSolver, Predictor, Program, SparsityPattern};
use anguilla::models::eel::{MODULE_HEIGHT_M, baseline_parameters, module_problem};
use anguilla::models::structure::{
    Assembly, ElementKind, FemNewtonOptions, OutputKind, SolveOptions, StepOptions, StructureGraph, step_to,
    structure_linear_solver,
};
use anguilla::solvers::FaerLinearSolver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, Default)]
struct Stats {
    analyses: usize,
    analyze: Duration,
    factors: Vec<Duration>,
    factors_cpu: Vec<Duration>,
    failed_factors: usize,
    solves: Vec<Duration>,
    transposed_solves: usize,
    factor_nnz: Option<usize>,
    pattern_nnz: usize,
}

/// Wraps a linear solver and records the time of every call.
#[derive(Debug)]
struct Timed {
    inner: Arc<dyn LinearSolver>,
    stats: Arc<Mutex<Stats>>,
}

#[derive(Debug)]
struct TimedFactorization {
    inner: Box<dyn Factorization>,
    stats: Arc<Mutex<Stats>>,
}

impl LinearSolver for Timed {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn analyze(&self, pattern: &SparsityPattern) -> Result<Box<dyn Factorization>, LinearError> {
        let t = Instant::now();
        let inner = self.inner.analyze(pattern)?;
        let mut s = self.stats.lock().unwrap();
        s.analyses += 1;
        s.analyze += t.elapsed();
        s.pattern_nnz = pattern.nnz();
        Ok(Box::new(TimedFactorization { inner, stats: self.stats.clone() }))
    }
}

impl Factorization for TimedFactorization {
    fn factor(&mut self, values: &[f64]) -> Result<(), LinearError> {
        let (t, c) = (Instant::now(), thread_cpu());
        let result = self.inner.factor(values);
        let mut s = self.stats.lock().unwrap();
        s.factors.push(t.elapsed());
        s.factors_cpu.push(thread_cpu().saturating_sub(c));
        if result.is_err() {
            s.failed_factors += 1;
        }
        s.factor_nnz = self.inner.factor_nnz().or(s.factor_nnz);
        result
    }
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        let t = Instant::now();
        let result = self.inner.solve_in_place(rhs);
        self.stats.lock().unwrap().solves.push(t.elapsed());
        result
    }
    fn solve_transpose_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        self.stats.lock().unwrap().transposed_solves += 1;
        self.inner.solve_transpose_in_place(rhs)
    }
    fn n_factorizations(&self) -> usize {
        self.inner.n_factorizations()
    }
    fn factor_nnz(&self) -> Option<usize> {
        self.inner.factor_nnz()
    }
}

/// CPU time of the calling thread (utime + stime of `/proc/thread-self/stat`, 10 ms ticks):
/// on a shared machine wall time also counts other processes' time slices.
fn thread_cpu() -> Duration {
    cpu_from("/proc/thread-self/stat")
}

fn cpu_from(path: &str) -> Duration {
    let Ok(stat) = std::fs::read_to_string(path) else { return Duration::ZERO };
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let ticks: u64 = fields.get(11..13).map(|f| f.iter().filter_map(|v| v.parse::<u64>().ok()).sum()).unwrap_or(0);
    Duration::from_millis(ticks * 10)
}

fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn summary(d: &[Duration]) -> String {
    if d.is_empty() {
        return "none".into();
    }
    let mut v: Vec<f64> = d.iter().map(Duration::as_secs_f64).collect();
    let total: f64 = v.iter().sum();
    v.sort_by(f64::total_cmp);
    format!(
        "{} × (min {:.3} s, median {:.3} s, max {:.3} s), total {:.2} s",
        v.len(),
        v[0],
        v[v.len() / 2],
        v[v.len() - 1],
        total
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let verbose = args.iter().any(|a| a == "--verbose");
    let one_iteration = args.iter().any(|a| a == "--one-iteration");
    let flag = |name: &str| args.iter().any(|a| a == name);
    // Positional arguments: everything that is neither a flag nor the value of `--threads`.
    let positional: Vec<&String> = args
        .iter()
        .enumerate()
        .filter(|(i, a)| !a.starts_with("--") && (*i == 0 || args[i - 1] != "--threads"))
        .map(|(_, a)| a)
        .collect();
    let k: usize = positional.first().map(|s| s.parse()).transpose()?.unwrap_or(0);
    // One pressure, or a sweep `start:stop:step` (kPa, stop included) like the CLI's.
    let pressures_kpa: Vec<f64> = match positional.get(1).map(|s| s.as_str()) {
        None => vec![5.0],
        Some(spec) if spec.contains(':') => {
            let v: Vec<f64> = spec.split(':').map(|x| x.parse()).collect::<Result<_, _>>()?;
            let [start, stop, step] = v[..] else { return Err(format!("bad sweep {spec:?}").into()) };
            let n = ((stop - start) / step + 1e-9).floor() as usize;
            (0..=n).map(|k| start + step * k as f64).collect()
        }
        Some(p) => vec![p.parse()?],
    };
    let pressure_kpa = *pressures_kpa.last().expect("one pressure");
    let kind = match positional.get(2).map(|s| s.as_str()).unwrap_or("auto") {
        "auto" => None,
        "lu" => Some(LinearKind::SparseLu),
        "llt" => Some(LinearKind::SparseLlt),
        "lblt" => Some(LinearKind::SparseLblt),
        other => return Err(format!("unknown linear solver {other:?} (auto, lu, llt, lblt)").into()),
    };

    let t_build = Instant::now();
    let element = if flag("--full-integration") { ElementKind::Hex8Full } else { ElementKind::Hex8MeanDilatation };
    let problem = module_problem(k, MODULE_HEIGHT_M, element)?;
    let asm = Arc::new(Assembly::new(problem)?);
    let stats = Arc::new(Mutex::new(Stats::default()));
    let threads: usize = match args.iter().position(|a| a == "--threads") {
        Some(i) => args.get(i + 1).ok_or("--threads needs a count")?.parse()?,
        None => 1,
    };
    let inner: Arc<dyn LinearSolver> = if threads > 1 {
        if kind.is_some_and(|k| k != LinearKind::SparseLblt) {
            return Err("--threads applies to the sparse LBLᵀ only".into());
        }
        Arc::new(FaerLinearSolver::new(LinearKind::SparseLblt).with_threads(threads))
    } else {
        structure_linear_solver(kind)
    };
    let solver_name = inner.name();
    let options = SolveOptions {
        linear_solver: Some(Arc::new(Timed { inner, stats: stats.clone() })),
        newton: FemNewtonOptions {
            verbose,
            max_iterations: if one_iteration { 1 } else { FemNewtonOptions::default().max_iterations },
            stop_diverging: !flag("--full-attempts"),
            chord_contraction: if flag("--chord") { 0.1 } else { 0.0 },
            factor_at_solution: flag("--factor-at-solution"),
            energy_line_search: flag("--energy-line-search"),
            ..Default::default()
        },
        predictor: if flag("--secant") { Predictor::Secant } else { Predictor::LastState },
        ..Default::default()
    };
    let mut sg = StructureGraph::new(asm.clone(), &baseline_parameters(), 0.0, &options)?;
    let angle = sg.output(&OutputKind::BendingAngle)?;
    let mut program = Program::compile(&sg.graph, &[sg.u, angle])?;
    let t_build = t_build.elapsed();
    eprintln!(
        "module k = {k}: {} unknowns, {} cells, linear solver {solver_name}, symmetric tangent {}; built in {:.2} s",
        asm.n_free(),
        asm.problem().mesh.n_cells(),
        asm.symmetric_tangent(),
        t_build.as_secs_f64()
    );

    let (t_solve, c_solve) = (Instant::now(), cpu_from("/proc/self/stat"));
    let result = if one_iteration {
        program.set(sg.pressure, &[pressures_kpa[0] * 1e3])?;
        if let Err(e) = program.run() {
            eprintln!("one iteration: {}", e.to_string().lines().next().unwrap_or(""));
        }
        Ok(anguilla::models::structure::StepReport::default())
    } else {
        // One `step_to` per pressure point, as `anguilla simulate bending` runs a sweep.
        let mut at = 0.0;
        let stepping = StepOptions {
            intermediate_rtol: if flag("--tight-intermediate") {
                None
            } else {
                StepOptions::default().intermediate_rtol
            },
            grow_within_iterations: if flag("--always-double") {
                usize::MAX
            } else {
                StepOptions::default().grow_within_iterations
            },
            ..StepOptions::default()
        };
        let mut all = anguilla::models::structure::StepReport::default();
        let mut outcome = Ok(());
        for &kpa in &pressures_kpa {
            let factors_before = stats.lock().unwrap().factors.len();
            match step_to(&mut program, sg.pressure, at, kpa * 1e3, &stepping) {
                Ok(r) => {
                    let factors = stats.lock().unwrap().factors.len() - factors_before;
                    eprintln!(
                        "point {kpa:>6.2} kPa: angle {:>9.4} deg, {} load steps ({} failed), {factors} factorizations, \
                         {:.1} s wall, {:.1} s cpu so far",
                        program.get(angle)?[0].to_degrees(),
                        r.converged_pa.len(),
                        r.failures,
                        t_solve.elapsed().as_secs_f64(),
                        cpu_from("/proc/self/stat").saturating_sub(c_solve).as_secs_f64()
                    );
                    all.converged_pa.extend(r.converged_pa);
                    all.failures += r.failures;
                    at = kpa * 1e3;
                }
                Err(e) => {
                    outcome = Err(e);
                    break;
                }
            }
        }
        outcome.map(|()| all)
    };
    let (t_solve, c_solve) = (t_solve.elapsed(), cpu_from("/proc/self/stat").saturating_sub(c_solve));
    let s = stats.lock().unwrap();
    let steps = match &result {
        Ok(r) => {
            let kpa: Vec<String> = r.converged_pa.iter().map(|p| format!("{:.4}", p / 1e3)).collect();
            eprintln!("load steps (kPa): {} ({} failed attempts)", kpa.join(", "), r.failures);
            r.converged_pa.len()
        }
        Err(e) => {
            eprintln!("load stepping failed: {e}");
            0
        }
    };
    let iterations = program.counter("newton_iterations");
    let n = asm.n_free();
    eprintln!("tangent: n = {n}, nnz = {} ({:.1} per row)", s.pattern_nnz, s.pattern_nnz as f64 / n as f64);
    match s.factor_nnz {
        Some(f) => eprintln!(
            "factor: nnz = {f} ({:.1}× the tangent's lower triangle, {:.0} MB of values)",
            f as f64 / ((s.pattern_nnz + n) as f64 / 2.0),
            f as f64 * 8.0 / 1e6
        ),
        None => eprintln!("factor: nnz not reported by {solver_name}"),
    }
    eprintln!("analyze: {} × {:.3} s", s.analyses, s.analyze.as_secs_f64());
    eprintln!("factorizations (wall): {} ({} failed)", summary(&s.factors), s.failed_factors);
    eprintln!("factorizations (cpu): {}", summary(&s.factors_cpu));
    eprintln!("solves: {}; transposed solves: {}", summary(&s.solves), s.transposed_solves);
    eprintln!(
        "newton: {iterations} iterations over {steps} converged steps ({:.1} per step); solves {}",
        iterations as f64 / steps.max(1) as f64,
        program.counter("implicit_solves")
    );
    if result.is_ok() && !one_iteration {
        eprintln!("bending angle at {pressure_kpa} kPa: {:.6} deg", program.get(angle)?[0].to_degrees());
    }
    eprintln!(
        "total solve {:.2} s wall, {:.2} s cpu; peak RSS {}",
        t_solve.as_secs_f64(),
        c_solve.as_secs_f64(),
        peak_rss_mb().map(|m| format!("{m:.0} MB")).unwrap_or_else(|| "unknown".into())
    );
    result?;
    Ok(())
}
