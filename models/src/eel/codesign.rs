//! The co-design problems of the paper's Table II, marked on the swimming body's graph: design
//! variables with the paper's bounds and scalers (reference study §6), the energy cost `CoT`
//! as the objective and a zero cycle-mean net force along the swimming direction as the one
//! equality constraint. Any optimizer that reads a graph's marks (the SQP of `solvers`) solves
//! them; every derivative comes from traversal of the one graph.
//!
//! | parametrization | design variables |
//! |---|---|
//! | `control` | f, p (the baseline shape) |
//! | `high-level` | f, p, one width delta for all four sections, height H* |
//! | `multilevel` | f, p, δ₁..δ₄, height H* |

use super::error::EelError;
use super::swim::{SwimGraph, SwimPoint, SwimSetup, WidthInputs};
use crate::geometry::GeometryError;
use crate::structure::{STRUCTURE_LABEL, StepOptions, step_to};
use anguilla_graph::{Bounds, EvalError, Program, VarId};
use anguilla_solvers::{OptimizeError, PrepareFn, Problem};

/// Actuation frequency bounds (Hz) and scaler.
pub const FREQUENCY_BOUNDS_HZ: (f64, f64) = (0.5, 1.0);
/// Scaler of the frequency.
pub const FREQUENCY_SCALER: f64 = 10.0;
/// Peak pump pressure bounds (Pa).
pub const PRESSURE_BOUNDS_PA: (f64, f64) = (5.0e3, 3.75e4);
/// Scaler of the pressure.
pub const PRESSURE_SCALER: f64 = 1.0e-4;
/// Scaler of the width deltas.
pub const WIDTH_SCALER: f64 = 1.0e3;
/// Scaler of the height.
pub const HEIGHT_SCALER: f64 = 1.0e2;
/// Scaler of the objective `CoT`.
pub const OBJECTIVE_SCALER: f64 = 10.0;
/// Scaler of the net-force constraint.
pub const NET_FORCE_SCALER: f64 = 10.0;
/// The optimized designs' swimming speed in body lengths per second (the paper's 0.66).
pub const BODY_LENGTHS_PER_SECOND: f64 = 0.66;
/// The baseline's swimming speed (m/s; the paper's Table II).
pub const BASELINE_SPEED_M_S: f64 = 0.13;

/// Which variables the co-design optimizes.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Parametrization {
    /// Frequency and pressure at the baseline shape.
    Control,
    /// Frequency, pressure, one width delta and the height.
    HighLevel,
    /// Frequency, pressure, four width deltas and the height.
    Multilevel,
}

impl Parametrization {
    /// All parametrizations, in the order of the paper's Table II.
    pub const ALL: [Parametrization; 3] =
        [Parametrization::Control, Parametrization::HighLevel, Parametrization::Multilevel];

    /// The name the CLI uses: `control`, `high-level`, `multilevel`.
    pub fn name(self) -> &'static str {
        match self {
            Parametrization::Control => "control",
            Parametrization::HighLevel => "high-level",
            Parametrization::Multilevel => "multilevel",
        }
    }

    /// The parametrization of a CLI name.
    ///
    /// # Errors
    /// [`EelError::Geometry`] naming the value and the accepted names.
    pub fn parse(name: &str) -> Result<Parametrization, EelError> {
        Parametrization::ALL.into_iter().find(|p| p.name() == name).ok_or_else(|| {
            GeometryError::InvalidInput(format!(
                "--parametrization: unknown parametrization '{name}' (expected control, high-level or multilevel)"
            ))
            .into()
        })
    }

    /// How the width deltas enter the graph.
    pub fn width_inputs(self) -> WidthInputs {
        match self {
            Parametrization::HighLevel => WidthInputs::Uniform,
            _ => WidthInputs::PerSection,
        }
    }
}

/// The swimming body's graph with a co-design problem marked on it.
#[derive(Debug)]
pub struct CodesignGraph {
    /// The swimming body (its graph carries the marks).
    pub swim: SwimGraph,
    /// The parametrization marked.
    pub parametrization: Parametrization,
}

impl CodesignGraph {
    /// Builds the swimming body at `point` (its width inputs as `parametrization` needs) and
    /// marks the problem: the design variables with their bounds and scalers, `CoT` (scaler 10)
    /// and the cycle-mean net force along +x equal to zero (scaler 10).
    ///
    /// # Errors
    /// [`EelError::Geometry`] naming the flag for a start outside the bounds (frequency,
    /// pressure, height, width deltas) or an impossible speed; the swimming body's errors.
    pub fn new(setup: &SwimSetup, point: &SwimPoint, parametrization: Parametrization) -> Result<Self, EelError> {
        check_control(point)?;
        let setup = SwimSetup { width: parametrization.width_inputs(), ..setup.clone() };
        let mut swim = SwimGraph::new(&setup, point)?;
        let bounds = swim.module.geometry.bounds();
        let g = &mut swim.design.structure.graph;
        let scaled = |lower: f64, upper: f64, scaler: f64| Bounds::new().lower(lower).upper(upper).scaler(scaler);
        g.mark_design_variable(swim.frequency, scaled(FREQUENCY_BOUNDS_HZ.0, FREQUENCY_BOUNDS_HZ.1, FREQUENCY_SCALER))?;
        g.mark_design_variable(
            swim.design.structure.pressure,
            scaled(PRESSURE_BOUNDS_PA.0, PRESSURE_BOUNDS_PA.1, PRESSURE_SCALER),
        )?;
        if parametrization != Parametrization::Control {
            let (lo, hi) = bounds.width_delta_m;
            g.mark_design_variable(swim.width_input, scaled(lo, hi, WIDTH_SCALER))?;
            let (lo, hi) = bounds.height_m;
            g.mark_design_variable(swim.design.height, scaled(lo, hi, HEIGHT_SCALER))?;
        }
        g.mark_objective(swim.cost_of_transport, OBJECTIVE_SCALER, 0.0)?;
        g.mark_constraint(swim.fluid.net_force_n, Bounds::new().equals(0.0).scaler(NET_FORCE_SCALER))?;
        Ok(CodesignGraph { swim, parametrization })
    }
}

impl CodesignGraph {
    /// The optimization problem of the marks: every evaluation first follows the module's
    /// load path from rest to the point's pressure at the point's design (a structure-only
    /// program, [`step_to`]), then runs the whole chain from that solution — so each
    /// evaluation depends on its point alone (a resumed run ends bitwise where an
    /// uninterrupted one does), and a pressure the module cannot carry at a design is a model
    /// failure the optimizer backs off from.
    ///
    /// Also returns the clock of the load paths: the seconds spent solving the structure
    /// alone, so a run can say where its time goes.
    ///
    /// # Errors
    /// [`OptimizeError`] when the programs cannot be built.
    pub fn problem(&self) -> Result<(Problem, StructureClock), OptimizeError> {
        let g = &self.swim.design.structure.graph;
        let structure = Program::compile(g, &[self.swim.design.structure.u])?;
        let inputs: Vec<(VarId, std::ops::Range<usize>)> = {
            let mut at = 0;
            g.design_variables()
                .iter()
                .map(|d| {
                    let n = g.shape(d.var).size();
                    at += n;
                    (d.var, at - n..at)
                })
                .collect()
        };
        let pressure = self.swim.design.structure.pressure;
        let clock = StructureClock::default();
        let mut load_path = LoadPath { structure, inputs, pressure, last: None, clock: clock.clone() };
        let prepare: PrepareFn = Box::new(move |x, program| load_path.prepare(x, program));
        Ok((Problem::from_graph_prepared(g, prepare)?, clock))
    }
}

/// Seconds spent on the module's load paths (shared with the problem that spends them).
#[derive(Clone, Debug, Default)]
pub struct StructureClock(std::rc::Rc<std::cell::Cell<f64>>);

impl StructureClock {
    /// The seconds so far.
    pub fn seconds(&self) -> f64 {
        self.0.get()
    }
}

/// The module's load path from rest at a design point, and its last solution.
struct LoadPath {
    structure: Program,
    inputs: Vec<(VarId, std::ops::Range<usize>)>,
    pressure: VarId,
    /// The bits of the last point and the structure's solution there.
    last: Option<(Vec<u64>, Vec<f64>)>,
    clock: StructureClock,
}

impl LoadPath {
    fn prepare(&mut self, x: &[f64], program: &mut Program) -> Result<(), EvalError> {
        let bits: Vec<u64> = x.iter().map(|v| v.to_bits()).collect();
        if self.last.as_ref().is_none_or(|(b, _)| *b != bits) {
            self.last = None;
            let mut target_pa = None;
            for (v, r) in &self.inputs {
                if *v == self.pressure {
                    target_pa = Some(x[r.start]);
                }
                if self.structure.has_input(*v) {
                    self.structure.set(*v, &x[r.clone()])?;
                }
            }
            let target_pa = target_pa.ok_or_else(|| EvalError::input("the pressure is not a design variable"))?;
            self.structure.reset_state();
            let started = std::time::Instant::now();
            let stepped = step_to(&mut self.structure, self.pressure, 0.0, target_pa, &StepOptions::default());
            self.clock.0.set(self.clock.0.get() + started.elapsed().as_secs_f64());
            stepped.map_err(|e| {
                EvalError::domain(format!("the module's load path to {:.4} kPa at this design: {e}", target_pa / 1e3))
            })?;
            let u = self.structure.outputs().first().copied().ok_or_else(|| EvalError::input("no structure output"))?;
            self.last = Some((bits, self.structure.get(u)?.to_vec()));
        }
        let (_, u) = self.last.as_ref().expect("set above");
        program.set_warm_start(STRUCTURE_LABEL, u)
    }
}

/// Checks the control and speed of a start point against the problem's bounds.
///
/// # Errors
/// [`EelError::Geometry`] naming the flag.
pub fn check_control(point: &SwimPoint) -> Result<(), EelError> {
    let within = |v: f64, (lo, hi): (f64, f64)| v.is_finite() && v >= lo && v <= hi;
    if !within(point.frequency_hz, FREQUENCY_BOUNDS_HZ) {
        return Err(GeometryError::InvalidInput(format!(
            "--frequency-hz: {} Hz is outside the bounds [{}, {}] Hz",
            point.frequency_hz, FREQUENCY_BOUNDS_HZ.0, FREQUENCY_BOUNDS_HZ.1
        ))
        .into());
    }
    if !within(point.pressure_pa, PRESSURE_BOUNDS_PA) {
        return Err(GeometryError::InvalidInput(format!(
            "--pressure-kpa: {} kPa is outside the bounds [{}, {}] kPa",
            point.pressure_pa / 1e3,
            PRESSURE_BOUNDS_PA.0 / 1e3,
            PRESSURE_BOUNDS_PA.1 / 1e3
        ))
        .into());
    }
    if !(point.speed_m_s > 0.0 && point.speed_m_s <= 5.0) {
        return Err(GeometryError::InvalidInput(format!(
            "--speed-m-s: {} m/s is not a speed the robot can swim at (needs 0 < U ≤ 5 m/s)",
            point.speed_m_s
        ))
        .into());
    }
    Ok(())
}
