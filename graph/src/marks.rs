//! Design-variable, objective and constraint marks on graph variables, with bounds and scaling.
//!
//! Scaling is affine and applied by the optimizer: `x_scaled = (x + adder) · scaler`, likewise
//! for the objective and constraints. Bounds are in unscaled (model) units.

use crate::error::GraphError;
use crate::graph::Graph;
use crate::ids::VarId;

/// Bounds and scaling of a design variable; each field has one value or one per element.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignVariable {
    /// The marked variable (an input leaf).
    pub var: VarId,
    /// Lower bounds (`-inf` = none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf` = none).
    pub upper: Vec<f64>,
    /// Multiplier of the scaled variable.
    pub scaler: Vec<f64>,
    /// Shift of the scaled variable.
    pub adder: Vec<f64>,
}

/// Scaling of the objective.
#[derive(Clone, Debug, PartialEq)]
pub struct Objective {
    /// The marked variable (one element).
    pub var: VarId,
    /// Multiplier of the scaled objective.
    pub scaler: f64,
    /// Shift of the scaled objective.
    pub adder: f64,
}

/// Bounds and scaling of a constraint; `lower == upper` makes it an equality.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    /// The marked variable.
    pub var: VarId,
    /// Lower bounds (`-inf` = none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf` = none).
    pub upper: Vec<f64>,
    /// Multiplier of the scaled constraint.
    pub scaler: Vec<f64>,
    /// Shift of the scaled constraint.
    pub adder: Vec<f64>,
}

/// Options for [`Graph::mark_design_variable`]: everything unbounded and unscaled by default.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    /// Lower bounds: one value or one per element.
    pub lower: Vec<f64>,
    /// Upper bounds: one value or one per element.
    pub upper: Vec<f64>,
    /// Scaler: one value or one per element.
    pub scaler: Vec<f64>,
    /// Adder: one value or one per element.
    pub adder: Vec<f64>,
}

impl Default for Bounds {
    fn default() -> Self {
        Bounds { lower: vec![f64::NEG_INFINITY], upper: vec![f64::INFINITY], scaler: vec![1.0], adder: vec![0.0] }
    }
}

impl Bounds {
    /// Unbounded, unscaled.
    pub fn new() -> Self {
        Self::default()
    }
    /// With a scalar lower bound.
    pub fn lower(mut self, v: f64) -> Self {
        self.lower = vec![v];
        self
    }
    /// With a scalar upper bound.
    pub fn upper(mut self, v: f64) -> Self {
        self.upper = vec![v];
        self
    }
    /// An equality: lower = upper = `v` (for constraints).
    pub fn equals(mut self, v: f64) -> Self {
        self.lower = vec![v];
        self.upper = vec![v];
        self
    }
    /// With per-element lower bounds.
    pub fn lower_each(mut self, v: Vec<f64>) -> Self {
        self.lower = v;
        self
    }
    /// With per-element upper bounds.
    pub fn upper_each(mut self, v: Vec<f64>) -> Self {
        self.upper = v;
        self
    }
    /// With a scalar scaler.
    pub fn scaler(mut self, v: f64) -> Self {
        self.scaler = vec![v];
        self
    }
    /// With a scalar adder.
    pub fn adder(mut self, v: f64) -> Self {
        self.adder = vec![v];
        self
    }
}

#[derive(Clone, Debug, Default)]
pub(crate) struct Marks {
    pub(crate) design_variables: Vec<DesignVariable>,
    pub(crate) objective: Option<Objective>,
    pub(crate) constraints: Vec<Constraint>,
}

fn expand(name: &str, field: &str, v: Vec<f64>, n: usize) -> Result<Vec<f64>, GraphError> {
    match v.len() {
        1 => Ok(vec![v[0]; n]),
        m if m == n => Ok(v),
        m => Err(GraphError::Invalid(format!("{name}: {field} has {m} values for {n} elements"))),
    }
}

impl Graph {
    /// Marks input `var` as a design variable.
    ///
    /// # Errors
    /// If `var` is not an input, a field has the wrong length, a lower bound exceeds its upper
    /// bound, or a scaler is zero or not finite.
    pub fn mark_design_variable(&mut self, var: VarId, b: Bounds) -> Result<(), GraphError> {
        self.check_var(var)?;
        let name = self.label(var);
        if !self.is_input(var) {
            return Err(GraphError::Invalid(format!("{name}: only an input can be a design variable")));
        }
        let n = self.shape(var).size();
        let dv = DesignVariable {
            var,
            lower: expand(&name, "lower", b.lower, n)?,
            upper: expand(&name, "upper", b.upper, n)?,
            scaler: expand(&name, "scaler", b.scaler, n)?,
            adder: expand(&name, "adder", b.adder, n)?,
        };
        check_bounds(&name, &dv.lower, &dv.upper, &dv.scaler)?;
        // Re-marking keeps the variable's place, so the flattening order stays stable.
        match self.marks.design_variables.iter_mut().find(|d| d.var == var) {
            Some(d) => *d = dv,
            None => self.marks.design_variables.push(dv),
        }
        Ok(())
    }

    /// Marks the scalar `var` as the objective (replacing any earlier one).
    ///
    /// # Errors
    /// If `var` has more than one element or the scaler is zero or not finite.
    pub fn mark_objective(&mut self, var: VarId, scaler: f64, adder: f64) -> Result<(), GraphError> {
        self.check_var(var)?;
        if self.shape(var).size() != 1 {
            return Err(GraphError::Invalid(format!(
                "{}: the objective must have one element, it has shape {}",
                self.label(var),
                self.shape(var)
            )));
        }
        if scaler == 0.0 || !scaler.is_finite() {
            return Err(GraphError::Invalid(format!(
                "{}: objective scaler must be finite and nonzero",
                self.label(var)
            )));
        }
        self.marks.objective = Some(Objective { var, scaler, adder });
        Ok(())
    }

    /// Marks `var` as a constraint with the bounds in `b` (`Bounds::new().equals(0.0)` for an
    /// equality).
    ///
    /// # Errors
    /// As [`mark_design_variable`](Self::mark_design_variable), and if both bounds are infinite.
    pub fn mark_constraint(&mut self, var: VarId, b: Bounds) -> Result<(), GraphError> {
        self.check_var(var)?;
        let name = self.label(var);
        let n = self.shape(var).size();
        let c = Constraint {
            var,
            lower: expand(&name, "lower", b.lower, n)?,
            upper: expand(&name, "upper", b.upper, n)?,
            scaler: expand(&name, "scaler", b.scaler, n)?,
            adder: expand(&name, "adder", b.adder, n)?,
        };
        check_bounds(&name, &c.lower, &c.upper, &c.scaler)?;
        if c.lower.iter().zip(&c.upper).any(|(l, u)| l.is_infinite() && u.is_infinite()) {
            return Err(GraphError::Invalid(format!("{name}: a constraint needs a finite lower or upper bound")));
        }
        match self.marks.constraints.iter_mut().find(|d| d.var == var) {
            Some(d) => *d = c,
            None => self.marks.constraints.push(c),
        }
        Ok(())
    }

    /// The design variables, in marking order.
    pub fn design_variables(&self) -> &[DesignVariable] {
        &self.marks.design_variables
    }

    /// The objective, if one is marked.
    pub fn objective(&self) -> Option<&Objective> {
        self.marks.objective.as_ref()
    }

    /// The constraints, in marking order.
    pub fn constraints(&self) -> &[Constraint] {
        &self.marks.constraints
    }
}

fn check_bounds(name: &str, lower: &[f64], upper: &[f64], scaler: &[f64]) -> Result<(), GraphError> {
    for (i, (l, u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || u.is_nan() || l > u {
            return Err(GraphError::Invalid(format!("{name}[{i}]: lower bound {l} exceeds upper bound {u}")));
        }
    }
    if let Some(i) = scaler.iter().position(|s| *s == 0.0 || !s.is_finite()) {
        return Err(GraphError::Invalid(format!("{name}[{i}]: scaler must be finite and nonzero")));
    }
    Ok(())
}
