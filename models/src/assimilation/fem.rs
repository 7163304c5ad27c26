//! The actuator module's finite elements as a [`BendingModel`]: the bending angle `θ(P; p)` of
//! the module (paper §3.1) over a pressure sweep, with `∂θ/∂p` (the soft material's
//! parameters) and `∂θ/∂P` from the graph — reverse mode through the implicit displacement
//! solve, one adjoint per pressure point, reusing the factorization of the converged state.
//!
//! One compiled program per design and soft law serves every sweep and every fit iteration:
//! each point warm-starts from the last converged state (the previous pressure of the sweep,
//! or — at the first point — the same pressure of the previous sweep, since sweeps alternate
//! direction), falling back to load stepping from zero when a warm start fails. The last
//! result is kept, so a fit asking for residuals and then the Jacobian at the same point runs
//! the finite elements once.
//!
//! `ANGUILLA_FEM_LOG=1` prints one line per sweep to stderr.
//!
//! Designs: each design's height and width deltas move the module mesh through the geometry
//! model (nested solve → FFD → module nodes, [`ModuleDesign`]), the path `simulate bending`
//! takes, so data simulated at a design and fitted at it use the same mesh.

use super::bending::{BendingAngles, BendingModel};
use crate::eel::{MODULE_HEIGHT_M, ModuleDesign, ModuleOptions, baseline_parameters};
use crate::geometry::Design;
use crate::structure::{
    ElementKind, FemNewtonOptions, INTERMEDIATE_RTOL, Material, OutputKind, SolveOptions, StepOptions, StructureError,
    StructureGraph, step_to,
};
use anguilla_graph::{Program, VarId, derivative};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One module design of a bending experiment (`[designs.NAME]` of a `--designs` file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BendingDesign {
    /// Module height (m).
    pub height_m: f64,
    /// The paper's four width variables δ₁..δ₄ (m; none given means zeros).
    #[serde(default)]
    pub width_deltas_m: Vec<f64>,
}

/// The geometry model's design of a `[designs.NAME]` entry (missing width deltas are zeros).
fn design_of(d: &BendingDesign) -> Design {
    let mut width_deltas_m = [0.0; 4];
    for (w, v) in width_deltas_m.iter_mut().zip(&d.width_deltas_m) {
        *w = *v;
    }
    Design { height_m: d.height_m, width_deltas_m }
}

/// Options of [`FemBending`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FemBendingOptions {
    /// Mesh refinement (the module mesh's level; 0 is the coarsest).
    pub refine: usize,
    /// The paper's push–pull pressure (otherwise only the z < 0 chamber is pressurized).
    pub push_pull: bool,
    /// Height (m) of the baseline design (rows without a `design`).
    pub height_m: f64,
    /// Stiff region parameters `[E_c (Pa), ν_c]` (neo-Hookean).
    pub stiff: Vec<f64>,
    /// Named designs.
    pub designs: BTreeMap<String, BendingDesign>,
}

impl Default for FemBendingOptions {
    fn default() -> Self {
        FemBendingOptions {
            refine: 0,
            push_pull: true,
            height_m: MODULE_HEIGHT_M,
            stiff: baseline_parameters()[1].clone(),
            designs: BTreeMap::new(),
        }
    }
}

/// Work done by a [`FemBending`] model so far.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct FemBendingStats {
    /// Sweeps run through the finite elements.
    pub sweeps: usize,
    /// Sweeps answered from the kept last result.
    pub cached: usize,
    /// Sweeps that stopped at a pressure the module could not carry (or another solve error).
    pub failed_sweeps: usize,
    /// Pressure points solved.
    pub points: usize,
    /// Programs compiled (one per design and soft law).
    pub programs: usize,
    /// Warm starts that failed and fell back to load stepping from zero.
    pub cold_restarts: usize,
    /// Newton iterations over every program.
    pub newton_iterations: u64,
    /// Factorizations of the tangent (in the solves and for the adjoints).
    pub factorizations: u64,
    /// Wall time in the finite elements (compiling included).
    pub time: Duration,
}

/// The compiled program of one design and soft law.
struct Sweep {
    program: Program,
    pressure: VarId,
    params: VarId,
    angle: VarId,
    d_params: VarId,
    d_pressure: VarId,
    /// The pressure of the program's warm state (`None`: cold, the undeformed state).
    at_pa: Option<f64>,
    /// The soft parameters of the warm state.
    state_params: Vec<f64>,
    /// The last request and its answer.
    last: Option<(Vec<f64>, Vec<f64>, BendingAngles)>,
}

type Key = (Option<String>, Material);

/// The module finite elements as a [`BendingModel`] (see the module docs).
pub struct FemBending {
    options: FemBendingOptions,
    // Few keys (designs × laws): a list, since `Material` is not `Hash`.
    sweeps: Mutex<Vec<(Key, Arc<Mutex<Sweep>>)>>,
    stats: Mutex<FemBendingStats>,
    /// The models made by [`BendingModel::fresh`] (their work counts in [`FemBending::stats`]).
    forks: Mutex<Vec<Arc<FemBending>>>,
}

impl std::fmt::Debug for FemBending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FemBending({:?})", self.options)
    }
}

/// A warm start from other parameters gets a few halvings before the cold fallback takes over.
/// Spans are short and warm solves take 2–4 iterations, so every success doubles the
/// increment, as these sweeps were tuned with.
const WARM_STEPS: StepOptions = StepOptions {
    min_fraction: 1.0 / 8.0,
    max_attempts: 6,
    first_increment_pa: None,
    intermediate_rtol: Some(INTERMEDIATE_RTOL),
    grow_within_iterations: usize::MAX,
};

/// Load stepping within one span of [`Sweep::step`]: increments down to 1/16 of it.
const STEPS: StepOptions = StepOptions {
    min_fraction: 1.0 / 16.0,
    max_attempts: 24,
    first_increment_pa: None,
    intermediate_rtol: Some(INTERMEDIATE_RTOL),
    grow_within_iterations: usize::MAX,
};

/// Newton iterations per solve: warm starts converge in 2–4, a cold start at 10 kPa in about
/// 8; a diverging solve stops early and its increment is halved.
const NEWTON_ITERATIONS: usize = 15;

impl FemBending {
    /// The model with `options`.
    ///
    /// # Errors
    /// A design the geometry model cannot build (a height that is not positive, width deltas
    /// that are not four values, either outside the geometry's bounds — named with the
    /// design), or stiff parameters that are not `[E_c, ν_c]`.
    pub fn new(options: FemBendingOptions) -> Result<Self, String> {
        if options.stiff.len() != 2 {
            return Err(format!("stiff: expected [E_c, nu_c], got {} values", options.stiff.len()));
        }
        Material::NEO_HOOKEAN.validate(&options.stiff).map_err(|e| format!("stiff: {e}"))?;
        let check_height = |what: &str, h: f64| {
            if h > 0.0 && h.is_finite() { Ok(()) } else { Err(format!("{what}: height_m = {h} must be positive")) }
        };
        check_height("baseline design", options.height_m)?;
        let geometry = crate::eel::baseline_geometry().map_err(|e| e.to_string())?;
        geometry
            .check_design(&Design { height_m: options.height_m, width_deltas_m: [0.0; 4] })
            .map_err(|e| format!("baseline design: {e}"))?;
        for (name, d) in &options.designs {
            check_height(&format!("design '{name}'"), d.height_m)?;
            if !d.width_deltas_m.is_empty() && d.width_deltas_m.len() != 4 {
                return Err(format!("design '{name}': width_deltas_m needs 4 values, got {}", d.width_deltas_m.len()));
            }
            geometry.check_design(&design_of(d)).map_err(|e| format!("design '{name}': {e}"))?;
        }
        Ok(FemBending {
            options,
            sweeps: Mutex::new(Vec::new()),
            stats: Mutex::new(FemBendingStats::default()),
            forks: Mutex::new(Vec::new()),
        })
    }

    /// The options (stored in reports so predictions rebuild the same model).
    pub fn options(&self) -> &FemBendingOptions {
        &self.options
    }

    /// Work done so far (by this model and the ones made from it by `fresh`).
    pub fn stats(&self) -> FemBendingStats {
        let mut st = self.stats.lock().map(|s| *s).unwrap_or_default();
        if let Ok(forks) = self.forks.lock() {
            for f in forks.iter() {
                let o = f.stats();
                st.sweeps += o.sweeps;
                st.cached += o.cached;
                st.failed_sweeps += o.failed_sweeps;
                st.points += o.points;
                st.programs += o.programs;
                st.cold_restarts += o.cold_restarts;
                st.newton_iterations += o.newton_iterations;
                st.factorizations += o.factorizations;
                st.time += o.time;
            }
        }
        if let Ok(sweeps) = self.sweeps.lock() {
            for (_, s) in sweeps.iter() {
                if let Ok(s) = s.lock() {
                    st.newton_iterations += s.program.counter("newton_iterations");
                    st.factorizations +=
                        s.program.counter("factorizations_in_solve") + s.program.counter("factorizations_in_adjoint");
                }
            }
        }
        st
    }

    fn design(&self, design: Option<&str>) -> Result<Design, String> {
        match design {
            None => Ok(Design { height_m: self.options.height_m, width_deltas_m: [0.0; 4] }),
            Some(name) => self.options.designs.get(name).map(design_of).ok_or_else(|| {
                let known: Vec<&str> = self.options.designs.keys().map(String::as_str).collect();
                format!(
                    "design '{name}' is not defined (--designs defines {})",
                    if known.is_empty() { "none".to_string() } else { known.join(", ") }
                )
            }),
        }
    }

    fn build(&self, design: Option<&str>, material: &Material, params: &[f64]) -> Result<Sweep, String> {
        let md = ModuleDesign::with_options(
            self.options.refine,
            ElementKind::Hex8MeanDilatation,
            [*material, Material::NEO_HOOKEAN],
            &self.design(design)?,
            &ModuleOptions { push_pull: self.options.push_pull, ..Default::default() },
        )
        .map_err(|e| e.to_string())?;
        let asm = md.asm.clone();
        let solve = SolveOptions {
            newton: FemNewtonOptions { max_iterations: NEWTON_ITERATIONS, ..FemNewtonOptions::default() },
            ..SolveOptions::default()
        };
        let mut sg = StructureGraph::new(asm, &[params.to_vec(), self.options.stiff.clone()], 0.0, &solve)
            .map_err(|e| e.to_string())?;
        let angle = sg.output(&OutputKind::BendingAngle).map_err(|e| e.to_string())?;
        let grads = derivative(&mut sg.graph, angle, &[sg.params[0], sg.pressure]).map_err(|e| e.to_string())?;
        let program = Program::compile(&sg.graph, &[angle, grads[0], grads[1]]).map_err(|e| e.to_string())?;
        Ok(Sweep {
            program,
            pressure: sg.pressure,
            params: sg.params[0],
            angle,
            d_params: grads[0],
            d_pressure: grads[1],
            at_pa: None,
            state_params: params.to_vec(),
            last: None,
        })
    }
}

impl Sweep {
    /// Solves at `p` (Pa) from the warm state — load stepping from it when it holds the current
    /// parameters (`fresh`), one short attempt otherwise, then load stepping from zero; returns
    /// whether it fell back to zero.
    fn solve_at(&mut self, p: f64, fresh: bool) -> Result<bool, StructureError> {
        if let Some(a) = self.at_pa {
            if fresh {
                // Stepping from a converged state of these parameters is as good as stepping
                // from zero: if it fails, the load is not carried.
                return self.step(a, p).map(|()| false);
            }
            if step_to(&mut self.program, self.pressure, a, p, &WARM_STEPS).is_ok() {
                self.at_pa = Some(p);
                return Ok(false);
            }
        }
        // The undeformed state solves P = 0 for any parameters.
        self.program.reset_state();
        self.at_pa = None;
        self.step(0.0, p).map(|()| true)
    }

    /// Load stepping from the converged state at `from` to `to` in spans of at most half the
    /// current pressure (2.5 kPa at least), so a load beyond the module's reach fails after a
    /// few halvings near its limit, not after halvings all the way down from the target.
    fn step(&mut self, from: f64, to: f64) -> Result<(), StructureError> {
        let mut at = from;
        let mut steps = 0;
        while at != to {
            let span = (0.5 * at.abs()).max(2.5e3);
            let next = if (to - at).abs() <= span { to } else { at + span * (to - at).signum() };
            match step_to(&mut self.program, self.pressure, at, next, &STEPS) {
                Ok(report) => {
                    steps += report.converged_pa.len();
                    at = next;
                    self.at_pa = Some(at);
                }
                Err(StructureError::LoadNotCarried {
                    reached_pa, steps: s, min_increment_pa, last_failure, ..
                }) => {
                    // The program holds the last converged state (the undeformed one at 0).
                    self.at_pa = Some(reached_pa);
                    return Err(StructureError::LoadNotCarried {
                        target_pa: to,
                        reached_pa,
                        steps: steps + s,
                        min_increment_pa,
                        last_failure,
                    });
                }
                Err(e) => {
                    self.program.reset_state();
                    self.at_pa = None;
                    return Err(e);
                }
            }
        }
        Ok(())
    }
}

impl BendingModel for FemBending {
    fn fresh(&self) -> Option<Arc<dyn BendingModel>> {
        let fork = Arc::new(FemBending {
            options: self.options.clone(),
            sweeps: Mutex::new(Vec::new()),
            stats: Mutex::new(FemBendingStats::default()),
            forks: Mutex::new(Vec::new()),
        });
        self.forks.lock().ok()?.push(fork.clone());
        Some(fork)
    }

    fn describe(&self) -> String {
        format!(
            "module FEM, refine {}, {}",
            self.options.refine,
            if self.options.push_pull { "push-pull" } else { "one chamber" }
        )
    }

    fn angles(
        &self,
        design: Option<&str>,
        material: &Material,
        params: &[f64],
        pressures_pa: &[f64],
    ) -> Result<BendingAngles, (usize, String)> {
        let started = Instant::now();
        material.validate(params).map_err(|e| (0, e.to_string()))?;
        if material.mullins {
            return Err((0, "mullins softening is fitted to coupon experiments only in this version".into()));
        }
        if let Some(i) = pressures_pa.iter().position(|p| !p.is_finite()) {
            return Err((i, format!("pressure {} Pa is not finite", pressures_pa[i])));
        }
        let key: Key = (design.map(str::to_string), *material);
        let existing = self
            .sweeps
            .lock()
            .map_err(|_| (0, "poisoned model cache".to_string()))?
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, s)| s.clone());
        let sweep = match existing {
            Some(s) => s,
            None => {
                let s = Arc::new(Mutex::new(self.build(design, material, params).map_err(|m| (0, m))?));
                self.sweeps.lock().map_err(|_| (0, "poisoned model cache".to_string()))?.push((key, s.clone()));
                if let Ok(mut st) = self.stats.lock() {
                    st.programs += 1;
                }
                s
            }
        };
        let mut s = sweep.lock().map_err(|_| (0, "poisoned model program".to_string()))?;
        if let Some((p0, q0, out)) = &s.last
            && p0 == params
            && q0 == pressures_pa
        {
            let out = out.clone();
            drop(s);
            if let Ok(mut st) = self.stats.lock() {
                st.cached += 1;
                st.time += started.elapsed();
            }
            return Ok(out);
        }
        s.last = None;
        let (pv, np, n) = (s.params, params.len(), pressures_pa.len());
        s.program.set(pv, params).map_err(|e| (0, e.to_string()))?;
        // Alternate the sweep's direction so its first point starts from the same pressure.
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| pressures_pa[a].total_cmp(&pressures_pa[b]));
        if let (Some(a), Some(&lo), Some(&hi)) = (s.at_pa, order.first(), order.last())
            && (a - pressures_pa[hi]).abs() < (a - pressures_pa[lo]).abs()
        {
            order.reverse();
        }
        let mut out = BendingAngles { angle_rad: vec![0.0; n], d_params: vec![0.0; n * np], d_pressure: vec![0.0; n] };
        let mut cold = 0;
        let same_params = s.state_params == params;
        s.state_params = params.to_vec();
        for (k, &i) in order.iter().enumerate() {
            match s.solve_at(pressures_pa[i], k > 0 || same_params) {
                Ok(fell_back) => cold += usize::from(fell_back),
                Err(e) => {
                    if std::env::var_os("ANGUILLA_FEM_LOG").is_some() {
                        eprintln!(
                            "fem sweep: {} {params:?} failed at {:.6e} Pa after {:.2} s: {e}",
                            material.name(),
                            pressures_pa[i],
                            started.elapsed().as_secs_f64()
                        );
                    }
                    if let Ok(mut st) = self.stats.lock() {
                        st.failed_sweeps += 1;
                        st.time += started.elapsed();
                    }
                    return Err((i, e.to_string()));
                }
            }
            let read = |v: VarId| s.program.get(v).map(<[f64]>::to_vec).map_err(|e| (i, e.to_string()));
            out.angle_rad[i] = read(s.angle)?[0];
            out.d_params[i * np..(i + 1) * np].copy_from_slice(&read(s.d_params)?);
            out.d_pressure[i] = read(s.d_pressure)?[0];
        }
        s.last = Some((params.to_vec(), pressures_pa.to_vec(), out.clone()));
        drop(s);
        if std::env::var_os("ANGUILLA_FEM_LOG").is_some() {
            eprintln!(
                "fem sweep: {} {params:?} at {n} pressures, {} cold, {:.2} s",
                material.name(),
                cold,
                started.elapsed().as_secs_f64()
            );
        }
        if let Ok(mut st) = self.stats.lock() {
            st.sweeps += 1;
            st.points += n;
            st.cold_restarts += cold;
            st.time += started.elapsed();
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The score test of `gent` on bending data uses `∂θ/∂κ` at the null `κ = 1/J_m = 0`
    /// (evaluated at the floor `κ = 1e-5`, `J_m = 1e5`, through `∂θ/∂J_m · ∂J_m/∂κ`): it must
    /// be the slope of the angle in `κ` (a finite difference from the null to `κ = 0.02`),
    /// negative (strain stiffening bends less) and not lost to cancellation at large `J_m`.
    #[test]
    fn gent_sensitivity_at_the_null_is_the_slope_in_kappa() {
        use crate::assimilation::{BendingResponse, Extension, ModelSpec, Response, read_experiment, scales_for};
        let text = "pressure_kpa,angle_deg\n0,0\n4,0\n8,0\n";
        let e = read_experiment("bend.csv", text).unwrap();
        let model: Arc<dyn BendingModel> = Arc::new(FemBending::new(FemBendingOptions::default()).unwrap());
        let spec = ModelSpec {
            extension: Some(Extension::Gent),
            second: None,
            nu: 0.499,
            incompressible: true,
            scales: scales_for(&e, 0.22e6, 0.499),
        };
        let r = BendingResponse::new(spec, &e, model).unwrap();
        let ln_e = 0.22e6f64.ln();
        let (mut y0, mut j0) = (vec![0.0; 3], vec![0.0; 6]);
        r.evaluate(&[ln_e, 0.0], &mut y0, Some(&mut j0)).unwrap();
        let h = 0.02;
        let mut y1 = vec![0.0; 3];
        r.evaluate(&[ln_e, h], &mut y1, None).unwrap();
        assert!(y0[0].abs() < 1e-12 && j0[1].abs() < 1e-12, "at rest: θ = {}, dθ/dκ = {}", y0[0], j0[1]);
        for i in 1..3 {
            let (slope, fd) = (j0[2 * i + 1], (y1[i] - y0[i]) / h);
            eprintln!("row {i}: dθ/dκ at the null {slope:e} rad, chord to κ = {h} {fd:e} rad");
            assert!(slope < 0.0 && fd < 0.0, "row {i}: dθ/dκ = {slope:e}, finite difference {fd:e}");
            // The angle is smooth in κ: the chord over [0, 0.02] matches the tangent at 0 to
            // within the curvature's share (a few percent).
            assert!((slope - fd).abs() <= 0.05 * fd.abs(), "row {i}: dθ/dκ = {slope:e}, finite difference {fd:e}");
        }
    }

    /// Sweep time and derivative accuracy of the coarse module (`--ignored --nocapture`).
    #[test]
    #[ignore = "timing probe"]
    fn sweep_timing_probe() {
        let model = FemBending::new(FemBendingOptions::default()).unwrap();
        let pressures: Vec<f64> = (1..=8).map(|k| 1.25e3 * k as f64).collect();
        let pressures: Vec<f64> = std::env::var("PROBE_PRESSURES_KPA")
            .ok()
            .map(|v| v.split(',').map(|p| p.parse::<f64>().unwrap() * 1e3).collect())
            .unwrap_or(pressures);
        let one_chamber = std::env::var("PROBE_ONE_CHAMBER").is_ok();
        let model = if one_chamber {
            FemBending::new(FemBendingOptions { push_pull: false, ..Default::default() }).unwrap()
        } else {
            model
        };
        for (k, e) in [0.22e6, 0.22e6, 0.221e6, 0.23e6].into_iter().enumerate() {
            let t = Instant::now();
            let out = model.angles(None, &Material::NEO_HOOKEAN, &[e, 0.499], &pressures).unwrap();
            eprintln!(
                "sweep {k} E = {e}: {:.2} s, angles (deg) {:?}, dθ/dE {:?}, dθ/dP {:?}",
                t.elapsed().as_secs_f64(),
                out.angle_rad.iter().map(|a| a.to_degrees()).collect::<Vec<_>>(),
                out.d_params.iter().step_by(2).collect::<Vec<_>>(),
                out.d_pressure
            );
        }
        eprintln!("{:?}", model.stats());
    }
}
