//! Benchmark B4: SQP on twelve Hock–Schittkowski problems, built as graphs (analytic gradients
//! from the graph), from their standard starting points.
//!
//! The problems and optimal values are those of `anchors/hs_slsqp.py` (the scipy SLSQP peer):
//! `hs001 hs006 hs007 hs021 hs028 hs035 hs039 hs040 hs046 hs065 hs071 hs076`. Each run prints
//! one JSON line `{"bench":"B4","problem","f","fstar","n_fev","n_gev","iterations","converged"}`
//! (plus `status`, `feasibility`, `optimality`), where `n_gev` counts evaluations of the
//! objective gradient together with the constraint Jacobian.

use crate::error::ModelError;
use anguilla_graph::{Array, Bounds, Graph, GraphError, VarId};
use anguilla_ops::{add, log, mul, powi, shift, sin, sub};
use anguilla_solvers::{Problem, SqpOptions, SqpReport, Status, sqp};
use serde::Serialize;

/// One Hock–Schittkowski problem: its graph (marks included) and its known optimal value.
#[derive(Debug)]
pub struct HsProblem {
    /// `hs001` … `hs076`.
    pub name: &'static str,
    /// The graph, with design variables (starting from their defaults), objective and
    /// constraints marked.
    pub graph: Graph,
    /// The optimal objective value.
    pub fstar: f64,
}

/// The B4 JSON record of one problem (field names fixed by BENCHMARKS.md; `status`,
/// `feasibility`, `optimality` and `message` are extra).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct B4Record {
    /// Always `"B4"`.
    pub bench: &'static str,
    /// `hs001` … `hs076`.
    pub problem: &'static str,
    /// The final objective.
    pub f: f64,
    /// The known optimal objective.
    pub fstar: f64,
    /// Function evaluations.
    pub n_fev: usize,
    /// Gradient evaluations (objective gradient and constraint Jacobian together).
    pub n_gev: usize,
    /// SQP iterations.
    pub iterations: usize,
    /// Whether the run ended `converged`.
    pub converged: bool,
    /// The status word.
    pub status: &'static str,
    /// Final largest constraint violation.
    pub feasibility: f64,
    /// Final scaled optimality measure.
    pub optimality: f64,
    /// Detail on the status (empty when converged).
    pub message: String,
}

impl B4Record {
    fn new(problem: &'static str, fstar: f64, r: &SqpReport) -> Self {
        B4Record {
            bench: "B4",
            problem,
            f: r.f,
            fstar,
            n_fev: r.n_fev,
            n_gev: r.n_gev,
            iterations: r.iterations,
            converged: r.status == Status::Converged,
            status: r.status.as_str(),
            feasibility: r.feasibility,
            optimality: r.optimality,
            message: r.message.clone(),
        }
    }
}

/// A few graph-building shorthands for the problem definitions below.
struct Build {
    g: Graph,
    x: Vec<VarId>,
    bounds: Vec<(f64, f64)>,
}

type R = Result<VarId, GraphError>;

impl Build {
    fn new(start: &[f64]) -> Self {
        let mut g = Graph::new();
        let x =
            start.iter().enumerate().map(|(i, &v)| g.input_with(&format!("x{}", i + 1), Array::scalar(v))).collect();
        Build { g, x, bounds: vec![(f64::NEG_INFINITY, f64::INFINITY); start.len()] }
    }
    fn x(&self, i: usize) -> VarId {
        self.x[i - 1]
    }
    fn c(&mut self, v: f64) -> VarId {
        self.g.scalar(v)
    }
    fn add(&mut self, a: VarId, b: VarId) -> R {
        add(&mut self.g, a, b)
    }
    fn sub(&mut self, a: VarId, b: VarId) -> R {
        sub(&mut self.g, a, b)
    }
    fn mul(&mut self, a: VarId, b: VarId) -> R {
        mul(&mut self.g, a, b)
    }
    fn scale(&mut self, a: VarId, k: f64) -> R {
        anguilla_graph::scale(&mut self.g, a, k)
    }
    fn shift(&mut self, a: VarId, k: f64) -> R {
        shift(&mut self.g, a, k)
    }
    fn pow(&mut self, a: VarId, n: i32) -> R {
        powi(&mut self.g, a, n)
    }
    /// `Σ kᵢ·xᵢ + k₀` over `(i, kᵢ)`.
    fn linear(&mut self, terms: &[(usize, f64)], k0: f64) -> R {
        let mut acc = self.c(k0);
        for &(i, k) in terms {
            let t = self.scale(self.x(i), k)?;
            acc = self.add(acc, t)?;
        }
        Ok(acc)
    }
    /// `Σ kᵢ·tᵢ` over already-built terms.
    fn sum(&mut self, terms: &[(VarId, f64)]) -> R {
        let mut acc = self.c(0.0);
        for &(t, k) in terms {
            let t = self.scale(t, k)?;
            acc = self.add(acc, t)?;
        }
        Ok(acc)
    }
    fn bound(&mut self, i: usize, lower: f64, upper: f64) -> Result<(), GraphError> {
        self.bounds[i - 1] = (lower, upper);
        Ok(())
    }
    /// Marks every variable as a design variable, in order, with its bounds.
    fn mark_variables(&mut self) -> Result<(), GraphError> {
        for (&v, &(lower, upper)) in self.x.iter().zip(&self.bounds) {
            self.g.mark_design_variable(v, Bounds::new().lower(lower).upper(upper))?;
        }
        Ok(())
    }
    fn objective(&mut self, f: VarId) -> Result<(), GraphError> {
        self.g.set_name(f, "f");
        self.mark_variables()?;
        self.g.mark_objective(f, 1.0, 0.0)
    }
    fn equals(&mut self, name: &str, c: VarId, v: f64) -> Result<(), GraphError> {
        self.g.set_name(c, name);
        self.g.mark_constraint(c, Bounds::new().equals(v))
    }
    fn at_least(&mut self, name: &str, c: VarId, v: f64) -> Result<(), GraphError> {
        self.g.set_name(c, name);
        self.g.mark_constraint(c, Bounds::new().lower(v))
    }
    fn done(self, name: &'static str, fstar: f64) -> HsProblem {
        HsProblem { name, graph: self.g, fstar }
    }
}

/// The names of the B4 problems, in order.
pub const HS_PROBLEMS: [&str; 12] =
    ["hs001", "hs006", "hs007", "hs021", "hs028", "hs035", "hs039", "hs040", "hs046", "hs065", "hs071", "hs076"];

/// Builds the Hock–Schittkowski problem `name` (one of [`HS_PROBLEMS`]).
///
/// # Errors
/// [`GraphError::Invalid`] for an unknown name; graph errors never happen for the known ones.
pub fn hs_problem(name: &str) -> Result<HsProblem, GraphError> {
    match name {
        "hs001" => hs001(),
        "hs006" => hs006(),
        "hs007" => hs007(),
        "hs021" => hs021(),
        "hs028" => hs028(),
        "hs035" => hs035(),
        "hs039" => hs039(),
        "hs040" => hs040(),
        "hs046" => hs046(),
        "hs065" => hs065(),
        "hs071" => hs071(),
        "hs076" => hs076(),
        other => Err(GraphError::Invalid(format!("unknown B4 problem {other}; known: {}", HS_PROBLEMS.join(" ")))),
    }
}

fn hs001() -> Result<HsProblem, GraphError> {
    // min 100(x2 − x1²)² + (1 − x1)²,  x2 ≥ −1.5.
    let mut b = Build::new(&[-2.0, 1.0]);
    let x1sq = b.pow(b.x(1), 2)?;
    let d = b.sub(b.x(2), x1sq)?;
    let t1 = b.pow(d, 2)?;
    let e = b.linear(&[(1, -1.0)], 1.0)?;
    let t2 = b.pow(e, 2)?;
    let f = b.sum(&[(t1, 100.0), (t2, 1.0)])?;
    b.bound(2, -1.5, f64::INFINITY)?;
    b.objective(f)?;
    Ok(b.done("hs001", 0.0))
}

fn hs006() -> Result<HsProblem, GraphError> {
    // min (1 − x1)²  s.t.  10(x2 − x1²) = 0.
    let mut b = Build::new(&[-1.2, 1.0]);
    let e = b.linear(&[(1, -1.0)], 1.0)?;
    let f = b.pow(e, 2)?;
    b.objective(f)?;
    let x1sq = b.pow(b.x(1), 2)?;
    let d = b.sub(b.x(2), x1sq)?;
    let c = b.scale(d, 10.0)?;
    b.equals("c1", c, 0.0)?;
    Ok(b.done("hs006", 0.0))
}

fn hs007() -> Result<HsProblem, GraphError> {
    // min log(1 + x1²) − x2  s.t.  (1 + x1²)² + x2² − 4 = 0.
    let mut b = Build::new(&[2.0, 2.0]);
    let x1sq = b.pow(b.x(1), 2)?;
    let a = b.shift(x1sq, 1.0)?;
    let la = log(&mut b.g, a)?;
    let f = b.sub(la, b.x(2))?;
    b.objective(f)?;
    let a2 = b.pow(a, 2)?;
    let x2sq = b.pow(b.x(2), 2)?;
    let s = b.add(a2, x2sq)?;
    let c = b.shift(s, -4.0)?;
    b.equals("c1", c, 0.0)?;
    Ok(b.done("hs007", -(3.0f64).sqrt()))
}

fn hs021() -> Result<HsProblem, GraphError> {
    // min 0.01x1² + x2² − 100  s.t.  10x1 − x2 − 10 ≥ 0,  2 ≤ x1 ≤ 50,  −50 ≤ x2 ≤ 50.
    let mut b = Build::new(&[-1.0, -1.0]);
    let x1sq = b.pow(b.x(1), 2)?;
    let x2sq = b.pow(b.x(2), 2)?;
    let s = b.sum(&[(x1sq, 0.01), (x2sq, 1.0)])?;
    let f = b.shift(s, -100.0)?;
    b.bound(1, 2.0, 50.0)?;
    b.bound(2, -50.0, 50.0)?;
    b.objective(f)?;
    let c = b.linear(&[(1, 10.0), (2, -1.0)], -10.0)?;
    b.at_least("c1", c, 0.0)?;
    Ok(b.done("hs021", -99.96))
}

fn hs028() -> Result<HsProblem, GraphError> {
    // min (x1 + x2)² + (x2 + x3)²  s.t.  x1 + 2x2 + 3x3 − 1 = 0.
    let mut b = Build::new(&[-4.0, 1.0, 1.0]);
    let a = b.linear(&[(1, 1.0), (2, 1.0)], 0.0)?;
    let c = b.linear(&[(2, 1.0), (3, 1.0)], 0.0)?;
    let a2 = b.pow(a, 2)?;
    let c2 = b.pow(c, 2)?;
    let f = b.add(a2, c2)?;
    b.objective(f)?;
    let h = b.linear(&[(1, 1.0), (2, 2.0), (3, 3.0)], -1.0)?;
    b.equals("c1", h, 0.0)?;
    Ok(b.done("hs028", 0.0))
}

fn hs035() -> Result<HsProblem, GraphError> {
    // min 9 − 8x1 − 6x2 − 4x3 + 2x1² + 2x2² + x3² + 2x1x2 + 2x1x3
    // s.t. 3 − x1 − x2 − 2x3 ≥ 0,  x ≥ 0.
    let mut b = Build::new(&[0.5, 0.5, 0.5]);
    let lin = b.linear(&[(1, -8.0), (2, -6.0), (3, -4.0)], 9.0)?;
    let x1sq = b.pow(b.x(1), 2)?;
    let x2sq = b.pow(b.x(2), 2)?;
    let x3sq = b.pow(b.x(3), 2)?;
    let x12 = b.mul(b.x(1), b.x(2))?;
    let x13 = b.mul(b.x(1), b.x(3))?;
    let f = b.sum(&[(lin, 1.0), (x1sq, 2.0), (x2sq, 2.0), (x3sq, 1.0), (x12, 2.0), (x13, 2.0)])?;
    for i in 1..=3 {
        b.bound(i, 0.0, f64::INFINITY)?;
    }
    b.objective(f)?;
    let c = b.linear(&[(1, -1.0), (2, -1.0), (3, -2.0)], 3.0)?;
    b.at_least("c1", c, 0.0)?;
    Ok(b.done("hs035", 1.0 / 9.0))
}

fn hs039() -> Result<HsProblem, GraphError> {
    // min −x1  s.t.  x2 − x1³ − x3² = 0,  x1² − x2 − x4² = 0.
    let mut b = Build::new(&[2.0, 2.0, 2.0, 2.0]);
    let f = b.scale(b.x(1), -1.0)?;
    b.objective(f)?;
    let x1c = b.pow(b.x(1), 3)?;
    let x3sq = b.pow(b.x(3), 2)?;
    let c1 = b.sum(&[(b.x(2), 1.0), (x1c, -1.0), (x3sq, -1.0)])?;
    b.equals("c1", c1, 0.0)?;
    let x1sq = b.pow(b.x(1), 2)?;
    let x4sq = b.pow(b.x(4), 2)?;
    let c2 = b.sum(&[(x1sq, 1.0), (b.x(2), -1.0), (x4sq, -1.0)])?;
    b.equals("c2", c2, 0.0)?;
    Ok(b.done("hs039", -1.0))
}

fn hs040() -> Result<HsProblem, GraphError> {
    // min −x1x2x3x4  s.t.  x1³ + x2² − 1 = 0,  x1²x4 − x3 = 0,  x4² − x2 = 0.
    let mut b = Build::new(&[0.8; 4]);
    let p12 = b.mul(b.x(1), b.x(2))?;
    let p34 = b.mul(b.x(3), b.x(4))?;
    let p = b.mul(p12, p34)?;
    let f = b.scale(p, -1.0)?;
    b.objective(f)?;
    let x1c = b.pow(b.x(1), 3)?;
    let x2sq = b.pow(b.x(2), 2)?;
    let s = b.add(x1c, x2sq)?;
    let c1 = b.shift(s, -1.0)?;
    b.equals("c1", c1, 0.0)?;
    let x1sq = b.pow(b.x(1), 2)?;
    let t = b.mul(x1sq, b.x(4))?;
    let c2 = b.sub(t, b.x(3))?;
    b.equals("c2", c2, 0.0)?;
    let x4sq = b.pow(b.x(4), 2)?;
    let c3 = b.sub(x4sq, b.x(2))?;
    b.equals("c3", c3, 0.0)?;
    Ok(b.done("hs040", -0.25))
}

fn hs046() -> Result<HsProblem, GraphError> {
    // min (x1 − x2)² + (x3 − 1)² + (x4 − 1)⁴ + (x5 − 1)⁶
    // s.t. x1²x4 + sin(x4 − x5) − 1 = 0,  x2 + x3⁴x4² − 2 = 0.
    let mut b = Build::new(&[std::f64::consts::SQRT_2 / 2.0, 1.75, 0.5, 2.0, 2.0]);
    let d12 = b.sub(b.x(1), b.x(2))?;
    let t1 = b.pow(d12, 2)?;
    let d3 = b.shift(b.x(3), -1.0)?;
    let t2 = b.pow(d3, 2)?;
    let d4 = b.shift(b.x(4), -1.0)?;
    let t3 = b.pow(d4, 4)?;
    let d5 = b.shift(b.x(5), -1.0)?;
    let t4 = b.pow(d5, 6)?;
    let f = b.sum(&[(t1, 1.0), (t2, 1.0), (t3, 1.0), (t4, 1.0)])?;
    b.objective(f)?;
    let x1sq = b.pow(b.x(1), 2)?;
    let a = b.mul(x1sq, b.x(4))?;
    let d45 = b.sub(b.x(4), b.x(5))?;
    let s45 = sin(&mut b.g, d45)?;
    let s = b.add(a, s45)?;
    let c1 = b.shift(s, -1.0)?;
    b.equals("c1", c1, 0.0)?;
    let x3q = b.pow(b.x(3), 4)?;
    let x4sq = b.pow(b.x(4), 2)?;
    let t = b.mul(x3q, x4sq)?;
    let s2 = b.add(b.x(2), t)?;
    let c2 = b.shift(s2, -2.0)?;
    b.equals("c2", c2, 0.0)?;
    Ok(b.done("hs046", 0.0))
}

fn hs065() -> Result<HsProblem, GraphError> {
    // min (x1 − x2)² + (x1 + x2 − 10)²/9 + (x3 − 5)²
    // s.t. 48 − x1² − x2² − x3² ≥ 0,  −4.5 ≤ x1, x2 ≤ 4.5,  −5 ≤ x3 ≤ 5.
    let mut b = Build::new(&[-5.0, 5.0, 0.0]);
    let d12 = b.sub(b.x(1), b.x(2))?;
    let t1 = b.pow(d12, 2)?;
    let s = b.linear(&[(1, 1.0), (2, 1.0)], -10.0)?;
    let t2 = b.pow(s, 2)?;
    let d3 = b.shift(b.x(3), -5.0)?;
    let t3 = b.pow(d3, 2)?;
    let f = b.sum(&[(t1, 1.0), (t2, 1.0 / 9.0), (t3, 1.0)])?;
    b.bound(1, -4.5, 4.5)?;
    b.bound(2, -4.5, 4.5)?;
    b.bound(3, -5.0, 5.0)?;
    b.objective(f)?;
    let x1sq = b.pow(b.x(1), 2)?;
    let x2sq = b.pow(b.x(2), 2)?;
    let x3sq = b.pow(b.x(3), 2)?;
    let q = b.sum(&[(x1sq, -1.0), (x2sq, -1.0), (x3sq, -1.0)])?;
    let c = b.shift(q, 48.0)?;
    b.at_least("c1", c, 0.0)?;
    Ok(b.done("hs065", 0.9535288567))
}

fn hs071() -> Result<HsProblem, GraphError> {
    // min x1x4(x1 + x2 + x3) + x3  s.t.  x1x2x3x4 ≥ 25,  Σxᵢ² = 40,  1 ≤ x ≤ 5.
    let mut b = Build::new(&[1.0, 5.0, 5.0, 1.0]);
    let s = b.linear(&[(1, 1.0), (2, 1.0), (3, 1.0)], 0.0)?;
    let x14 = b.mul(b.x(1), b.x(4))?;
    let t = b.mul(x14, s)?;
    let f = b.add(t, b.x(3))?;
    for i in 1..=4 {
        b.bound(i, 1.0, 5.0)?;
    }
    b.objective(f)?;
    let x23 = b.mul(b.x(2), b.x(3))?;
    let p = b.mul(x14, x23)?;
    b.at_least("c1", p, 25.0)?;
    let sq: Vec<VarId> = (1..=4).map(|i| b.pow(b.x(i), 2)).collect::<Result<_, _>>()?;
    let terms: Vec<(VarId, f64)> = sq.into_iter().map(|t| (t, 1.0)).collect();
    let c2 = b.sum(&terms)?;
    b.equals("c2", c2, 40.0)?;
    Ok(b.done("hs071", 17.0140173))
}

fn hs076() -> Result<HsProblem, GraphError> {
    // min x1² + 0.5x2² + x3² + 0.5x4² − x1x3 + x3x4 − x1 − 3x2 + x3 − x4
    // s.t. 5 − x1 − 2x2 − x3 − x4 ≥ 0,  4 − 3x1 − x2 − 2x3 + x4 ≥ 0,  x2 + 4x3 − 1.5 ≥ 0,  x ≥ 0.
    let mut b = Build::new(&[0.5; 4]);
    let sq: Vec<VarId> = (1..=4).map(|i| b.pow(b.x(i), 2)).collect::<Result<_, _>>()?;
    let x13 = b.mul(b.x(1), b.x(3))?;
    let x34 = b.mul(b.x(3), b.x(4))?;
    let lin = b.linear(&[(1, -1.0), (2, -3.0), (3, 1.0), (4, -1.0)], 0.0)?;
    let f = b.sum(&[(sq[0], 1.0), (sq[1], 0.5), (sq[2], 1.0), (sq[3], 0.5), (x13, -1.0), (x34, 1.0), (lin, 1.0)])?;
    for i in 1..=4 {
        b.bound(i, 0.0, f64::INFINITY)?;
    }
    b.objective(f)?;
    let c1 = b.linear(&[(1, -1.0), (2, -2.0), (3, -1.0), (4, -1.0)], 5.0)?;
    b.at_least("c1", c1, 0.0)?;
    let c2 = b.linear(&[(1, -3.0), (2, -1.0), (3, -2.0), (4, 1.0)], 4.0)?;
    b.at_least("c2", c2, 0.0)?;
    let c3 = b.linear(&[(2, 1.0), (3, 4.0)], -1.5)?;
    b.at_least("c3", c3, 0.0)?;
    Ok(b.done("hs076", -4.681818181))
}

/// Runs one B4 problem with `options`, returning its record and the full report.
///
/// # Errors
/// An unknown name, or a problem that cannot be set up from its graph.
pub fn run_b4_problem(name: &str, options: &SqpOptions) -> Result<(B4Record, SqpReport), ModelError> {
    let hs = hs_problem(name)?;
    let mut p = Problem::from_graph(&hs.graph)?;
    let report = sqp(&mut p, options, &mut ());
    Ok((B4Record::new(hs.name, hs.fstar, &report), report))
}

/// Runs all twelve problems with default options, in [`HS_PROBLEMS`] order, passing each record
/// to `emit` as it is produced.
///
/// # Errors
/// As [`run_b4_problem`].
pub fn run_b4(emit: &mut dyn FnMut(B4Record)) -> Result<(), ModelError> {
    for name in HS_PROBLEMS {
        emit(run_b4_problem(name, &SqpOptions::default())?.0);
    }
    Ok(())
}
