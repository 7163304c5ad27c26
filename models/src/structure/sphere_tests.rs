//! The inflated thick-walled sphere (issue 6): the octant mesh of [`sphere_octant_problem`]
//! with mean-dilatation hexahedra at ν = 0.499 under a follower cavity pressure, against the
//! closed-form pressure–stretch relation of the incompressible neo-Hookean sphere and a
//! converged 1-D radial solution of the library's compressible law.
//!
//! Closed form. With hoop stretch `λ = r/R`, incompressibility gives `r³ − R³ = a³ − A³` and the
//! radial stretch `λ⁻²`; the neo-Hookean Cauchy stresses differ by `σ_θθ − σ_rr = μ(λ² − λ⁻⁴)`.
//! Radial equilibrium `dσ_rr/dr + 2(σ_rr − σ_θθ)/r = 0` with `σ_rr(a) = −P`, `σ_rr(b) = 0`
//! gives `P = ∫_a^b 2μ(λ² − λ⁻⁴) dr/r`. Along the deformed wall `dr/r = −dλ/(λ(λ³ − 1))`
//! (differentiate `r³(1 − λ⁻³) = a³ − A³`), and `λ² − λ⁻⁴ = λ⁻⁴(λ³ − 1)(λ³ + 1)`, so
//! `P = 2μ ∫_{λ_b}^{λ_a} (λ⁻² + λ⁻⁵) dλ = μ [2λ⁻¹ + ½λ⁻⁴]_{λ_a}^{λ_b}` — the inflation of a
//! spherical shell in Ogden, *Non-linear Elastic Deformations* (1984), for the neo-Hookean energy — with
//! `λ_b³ = 1 + (A/B)³(λ_a³ − 1)`. Its small-strain limit `P = 4μ(ε_a − ε_b)` is the linear
//! incompressible thick sphere. For `B/A = 2` the pressure peaks at `λ_a ≈ 1.83`
//! (`P ≈ 0.816 μ`); the comparison stays below that limit point, where the stretch is a
//! single-valued function of the pressure.

use super::sphere::{sphere_layer_nodes, sphere_octant_problem};
use super::*;
use anguilla_graph::Program;
use std::sync::Arc;

const INNER_M: f64 = 0.01;
const OUTER_M: f64 = 0.02;
const MU_PA: f64 = 1.0e5;
/// The analytic inner stretches at which the pressures are chosen (all below the limit point).
const TARGET_STRETCHES: [f64; 4] = [1.1, 1.2, 1.3, 1.5];
/// Inner stretch at the pressure maximum for B/A = 2 (bisection brackets stay below it).
const LIMIT_STRETCH: f64 = 1.82;

/// `λ_b` from `λ_a` (incompressible).
fn outer_stretch(la: f64) -> f64 {
    (1.0 + (INNER_M / OUTER_M).powi(3) * (la.powi(3) - 1.0)).cbrt()
}

/// Closed form `P/μ = [2λ⁻¹ + ½λ⁻⁴]_{λ_a}^{λ_b}` (dimensionless).
fn closed_form_pressure(la: f64) -> f64 {
    let f = |l: f64| 2.0 / l + 0.5 * l.powi(-4);
    f(outer_stretch(la)) - f(la)
}

/// `P/μ = ∫_a^b 2(λ² − λ⁻⁴) dr/r` by composite Simpson over the deformed wall, with
/// `λ(r) = r/(r³ − (a³ − A³))^{1/3}` — the equilibrium integral before any substitution.
fn quadrature_pressure(la: f64) -> f64 {
    let a = la * INNER_M;
    let c = a.powi(3) - INNER_M.powi(3);
    let b = (OUTER_M.powi(3) + c).cbrt();
    let g = |r: f64| {
        let l = r / (r.powi(3) - c).cbrt();
        2.0 * (l * l - l.powi(-4)) / r
    };
    let n = 2000;
    let h = (b - a) / n as f64;
    let mut s = g(a) + g(b);
    for k in 1..n {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * g(a + h * k as f64);
    }
    s * h / 3.0
}

/// The incompressible inner stretch at `P/μ` (bisection on the rising branch).
fn closed_form_stretch(p_over_mu: f64) -> f64 {
    let (mut lo, mut hi) = (1.0, LIMIT_STRETCH);
    assert!(closed_form_pressure(hi) > p_over_mu, "pressure {p_over_mu} μ is beyond the limit point");
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if closed_form_pressure(mid) < p_over_mu { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The library's compressible neo-Hookean, `ψ = μ/2(I₁ − 3) − μ ln J + Λ/2 (ln J)²`, in the
/// radial deformation `r(R)`: principal nominal stresses `P_i = μ(λ_i − λ_i⁻¹) + Λ ln J/λ_i`.
struct Radial {
    mu: f64,
    lame: f64,
}

impl Radial {
    fn new(nu: f64) -> Self {
        Radial { mu: MU_PA, lame: 2.0 * MU_PA * nu / (1.0 - 2.0 * nu) }
    }
    fn nominal(&self, li: f64, j: f64) -> f64 {
        self.mu * (li - 1.0 / li) + self.lame * j.ln() / li
    }
    /// The radial stretch at hoop stretch `lt` carrying the radial nominal stress `pr`:
    /// `μ(λ_r² − 1) + Λ ln(λ_r λ_θ²) − P_r λ_r = 0`, increasing in `λ_r` where used.
    fn radial_stretch(&self, lt: f64, pr: f64) -> f64 {
        let g = |lr: f64| self.mu * (lr * lr - 1.0) + self.lame * (lr * lt * lt).ln() - pr * lr;
        let dg = |lr: f64| 2.0 * self.mu * lr + self.lame / lr - pr;
        let mut lr = 1.0 / (lt * lt);
        for _ in 0..50 {
            let step = g(lr) / dg(lr);
            lr -= step;
            assert!(lr > 0.0, "radial stretch left the domain");
            if step.abs() < 1e-15 * lr {
                break;
            }
        }
        lr
    }
    /// `(dr/dR, dP_r/dR)` of the reference equilibrium `dP_r/dR + 2(P_r − P_θ)/R = 0`.
    fn rate(&self, big_r: f64, r: f64, pr: f64) -> (f64, f64) {
        let lt = r / big_r;
        let lr = self.radial_stretch(lt, pr);
        let j = lr * lt * lt;
        (lr, -2.0 * (pr - self.nominal(lt, j)) / big_r)
    }
    /// `P_r(B)` after RK4 in `n` steps from `r(A) = λ_a A`, `P_r(A) = −p λ_a²` (Cauchy
    /// `σ_rr = −p` on the deformed cavity wall).
    fn outer_traction(&self, p: f64, la: f64, n: usize) -> f64 {
        let h = (OUTER_M - INNER_M) / n as f64;
        let (mut r, mut pr) = (la * INNER_M, -p * la * la);
        for k in 0..n {
            let x = INNER_M + h * k as f64;
            let k1 = self.rate(x, r, pr);
            let k2 = self.rate(x + 0.5 * h, r + 0.5 * h * k1.0, pr + 0.5 * h * k1.1);
            let k3 = self.rate(x + 0.5 * h, r + 0.5 * h * k2.0, pr + 0.5 * h * k2.1);
            let k4 = self.rate(x + h, r + h * k3.0, pr + h * k3.1);
            r += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            pr += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        }
        pr
    }
    /// The inner stretch at cavity pressure `p` (Pa): shooting on `λ_a` (bisection) for a
    /// traction-free outer surface, RK4 with `n` steps.
    fn inner_stretch(&self, p: f64, n: usize) -> f64 {
        let (mut lo, mut hi) = (1.0, LIMIT_STRETCH);
        assert!(self.outer_traction(p, lo, n) < 0.0 && self.outer_traction(p, hi, n) > 0.0, "no bracket at {p} Pa");
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.outer_traction(p, mid, n) < 0.0 { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    }
}

/// FEM inner stretches `(mean, max − min)` over the cavity-wall nodes at each pressure (Pa,
/// increasing), loading by adaptive stepping from zero.
fn fem_stretches(n_arc: usize, n_radial: usize, element: ElementKind, nu: f64, pressures: &[f64]) -> Vec<(f64, f64)> {
    let problem = sphere_octant_problem(INNER_M, OUTER_M, n_arc, n_radial, element).unwrap();
    let asm = Arc::new(Assembly::new(problem).unwrap());
    let params = vec![2.0 * MU_PA * (1.0 + nu), nu];
    let sg = StructureGraph::new(asm.clone(), &[params], 0.0, &SolveOptions::default()).unwrap();
    let mut program = Program::compile(&sg.graph, &[sg.u]).unwrap();
    let mut at = 0.0;
    let mut out = Vec::new();
    let mut full = vec![0.0; 3 * asm.n_nodes()];
    let mesh = &asm.problem().mesh;
    for &p in pressures {
        step_to(&mut program, sg.pressure, at, p, &StepOptions::default())
            .unwrap_or_else(|e| panic!("mesh {n_arc}x{n_radial}: {e}"));
        at = p;
        asm.expand(program.get(sg.u).unwrap(), &mut full);
        let stretches: Vec<f64> = (0..sphere_layer_nodes(n_arc))
            .map(|n| {
                let x = mesh.nodes_m[n];
                let r2: f64 = (0..3).map(|i| (x[i] + full[3 * n + i]).powi(2)).sum();
                r2.sqrt() / INNER_M
            })
            .collect();
        let mean = stretches.iter().sum::<f64>() / stretches.len() as f64;
        let spread =
            stretches.iter().cloned().fold(f64::MIN, f64::max) - stretches.iter().cloned().fold(f64::MAX, f64::min);
        out.push((mean, spread));
    }
    out
}

fn target_pressures() -> Vec<f64> {
    TARGET_STRETCHES.iter().map(|&l| MU_PA * closed_form_pressure(l)).collect()
}

#[test]
fn the_closed_form_sphere_relation_matches_the_equilibrium_quadrature_and_the_radial_solution() {
    for la in [1.02, 1.1, 1.3, 1.5, 1.8, 2.5] {
        let (c, q) = (closed_form_pressure(la), quadrature_pressure(la));
        assert!((c - q).abs() < 1e-10, "λ_a = {la}: closed form {c} vs quadrature {q}");
    }
    // Small strain: P = 4μ(ε_a − ε_b) with ε_b = ε_a (A/B)³.
    let eps = 1e-6;
    let linear = 4.0 * eps * (1.0 - (INNER_M / OUTER_M).powi(3));
    assert!((closed_form_pressure(1.0 + eps) / linear - 1.0).abs() < 1e-5);
    // The limit point is above every target and the bisection bracket.
    assert!(closed_form_pressure(1.83) > closed_form_pressure(LIMIT_STRETCH));
    assert!(closed_form_pressure(LIMIT_STRETCH) > closed_form_pressure(1.5));
    // The compressible radial solution converges in its step count and tends to the closed
    // form as ν → 1/2 (the gap is O(μ/Λ)).
    for &la in &TARGET_STRETCHES {
        let p = MU_PA * closed_form_pressure(la);
        let radial = Radial::new(0.4999999);
        let (coarse, fine) = (radial.inner_stretch(p, 200), radial.inner_stretch(p, 400));
        assert!((coarse - fine).abs() < 1e-9, "radial RK4 not converged at λ_a = {la}: {coarse} vs {fine}");
        assert!((fine - la).abs() < 1e-4, "ν → 1/2: radial {fine} vs closed form {la}");
    }
}

/// Tolerance on the inner stretch `λ_a` (relative) at the CI mesh, 4 × 4 cells per patch and
/// 4 layers. `sphere_mesh_convergence` (ν = 0.499, errors at P = 0.287, 0.480, 0.611, 0.755 μ)
/// against the 1-D radial solution of the same law:
///
/// | mesh | cells | λ_a error | `λ_a − 1` error |
/// |---|---|---|---|
/// | 2×2, 2 layers | 24 | −0.53, −1.02, −1.53, −2.89 % | −5.8, −6.1, −6.6, −8.7 % |
/// | 4×4, 4 layers | 192 | −0.13, −0.26, −0.39, −0.75 % | −1.5, −1.6, −1.7, −2.3 % |
/// | 8×8, 8 layers | 1536 | −0.03, −0.07, −0.10, −0.19 % | −0.4, −0.4, −0.4, −0.6 % |
/// | 16×16, 16 layers | 12288 | −0.01, −0.02, −0.03, −0.05 % | −0.1, −0.1, −0.1, −0.1 % |
///
/// The error falls by 3.9–4.0× per halving of the cell size (second order, always too stiff).
/// Against the incompressible closed form the finest mesh is within 0.011 %, the ν = 0.499
/// radial solution lying 0.004–0.037 % above the closed form. The bounds below are 1.35× the
/// CI mesh's worst errors; the 2 × 2 mesh and full integration (locking) exceed them.
const TOLERANCE_STRETCH: f64 = 0.01;
/// Tolerance on `λ_a − 1` (relative) at the CI mesh (see [`TOLERANCE_STRETCH`]).
const TOLERANCE_DISPLACEMENT: f64 = 0.03;

/// `(λ_fem/λ_ref − 1, (λ_fem − 1)/(λ_ref − 1) − 1)`.
fn errors(fem: f64, reference: f64) -> (f64, f64) {
    (fem / reference - 1.0, (fem - 1.0) / (reference - 1.0) - 1.0)
}

/// The FEM inner stretch at the CI mesh against the closed form and the 1-D radial solution,
/// with the convergence from the 2 × 2 mesh and the locking of full integration as evidence
/// that the comparison discriminates.
#[test]
fn inflated_sphere_matches_the_closed_form_pressure_stretch_relation() {
    let nu = 0.499;
    let pressures = target_pressures();
    let radial = Radial::new(nu);
    let fem = fem_stretches(4, 4, ElementKind::Hex8MeanDilatation, nu, &pressures);
    let coarse = fem_stretches(2, 2, ElementKind::Hex8MeanDilatation, nu, &pressures);
    for (k, (&p, &(l_fem, spread))) in pressures.iter().zip(&fem).enumerate() {
        let l_1d = radial.inner_stretch(p, 400);
        let la = closed_form_stretch(p / MU_PA);
        assert!((la - TARGET_STRETCHES[k]).abs() < 1e-12);
        let (e_closed, d_closed) = errors(l_fem, la);
        let (e_1d, d_1d) = errors(l_fem, l_1d);
        let (e_coarse, _) = errors(coarse[k].0, l_1d);
        eprintln!(
            "P = {:.4} μ: FEM λ_a = {l_fem:.5} (spread {spread:.1e}); closed form {la:.5}: {:+.3}% (λ−1: {:+.2}%); \
             radial ν = {nu} {l_1d:.5}: {:+.3}% (λ−1: {:+.2}%); 2×2 mesh {:+.3}%",
            p / MU_PA,
            100.0 * e_closed,
            100.0 * d_closed,
            100.0 * e_1d,
            100.0 * d_1d,
            100.0 * e_coarse
        );
        for (name, e, d, reference) in [("closed form", e_closed, d_closed, la), ("radial", e_1d, d_1d, l_1d)] {
            assert!(
                e.abs() < TOLERANCE_STRETCH && d.abs() < TOLERANCE_DISPLACEMENT,
                "P = {p} Pa: FEM λ_a = {l_fem} vs {name} {reference}"
            );
        }
        // Second order: halving the cells cuts the error by about 4 (at least 3 asked).
        assert!(e_coarse.abs() > 3.0 * e_1d.abs(), "no convergence at P = {p} Pa: 2×2 {e_coarse}, 4×4 {e_1d}");
    }
    assert!(errors(coarse[3].0, TARGET_STRETCHES[3]).0.abs() > TOLERANCE_STRETCH);
    // Full integration locks at ν = 0.499: the same mesh is far too stiff.
    let locked = fem_stretches(4, 4, ElementKind::Hex8Full, nu, &pressures[..1]);
    let (e, _) = errors(locked[0].0, TARGET_STRETCHES[0]);
    eprintln!("full integration at P = {:.4} μ: λ_a = {:.5} ({:+.3}%)", pressures[0] / MU_PA, locked[0].0, 100.0 * e);
    assert!(e < -TOLERANCE_STRETCH, "full integration should lock: {}", locked[0].0);
}

/// Mesh convergence of the inner stretch, printed as a table (release: `cargo test --release
/// -p anguilla-models sphere_mesh_convergence -- --ignored --nocapture`; the 16 × 16 mesh takes
/// about 15 minutes in the dev profile on a loaded machine).
#[test]
#[ignore]
fn sphere_mesh_convergence() {
    let nu = 0.499;
    let pressures = target_pressures();
    let radial = Radial::new(nu);
    let refs: Vec<f64> = pressures.iter().map(|&p| radial.inner_stretch(p, 400)).collect();
    eprintln!(
        "| mesh | P/μ | FEM λ_a | closed form λ_a | err vs closed | radial ν={nu} λ_a | err vs radial | λ−1 err vs radial |"
    );
    eprintln!("|---|---|---|---|---|---|---|---|");
    for (n_arc, n_radial) in [(2, 2), (4, 4), (8, 8), (16, 16)] {
        let started = std::time::Instant::now();
        let fem = fem_stretches(n_arc, n_radial, ElementKind::Hex8MeanDilatation, nu, &pressures);
        for (k, &(l_fem, _)) in fem.iter().enumerate() {
            eprintln!(
                "| {n_arc}×{n_arc}×3, {n_radial} layers | {:.4} | {l_fem:.5} | {:.5} | {:+.3}% | {:.5} | {:+.3}% | {:+.2}% |",
                pressures[k] / MU_PA,
                TARGET_STRETCHES[k],
                100.0 * errors(l_fem, TARGET_STRETCHES[k]).0,
                refs[k],
                100.0 * errors(l_fem, refs[k]).0,
                100.0 * errors(l_fem, refs[k]).1
            );
        }
        eprintln!("({n_arc}x{n_radial}: {:.1} s)", started.elapsed().as_secs_f64());
    }
}
