//! The structure model's errors.

use anguilla_graph::{EvalError, GraphError};

/// An error of the structural model: bad materials, meshes or loads, failed solves.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StructureError {
    /// A material name that is not in `CLI.md`.
    #[error("unknown material '{0}' (expected neo_hookean, gent, yeoh, mooney_rivlin, ogden or mullins)")]
    UnknownMaterial(String),
    /// A parameter the material needs was not given.
    #[error("material {material}: parameter '{key}' is missing")]
    MissingParameter {
        /// The material.
        material: String,
        /// The missing key.
        key: String,
    },
    /// A parameter key the material does not take.
    #[error("material {material}: unknown parameter '{key}' (expected {expected})")]
    UnknownParameter {
        /// The material.
        material: String,
        /// The key given.
        key: String,
        /// The keys it takes.
        expected: String,
    },
    /// A parameter value outside the law's valid range.
    #[error("material {material}: invalid parameter {key} = {value}: {reason}")]
    InvalidParameter {
        /// The material.
        material: String,
        /// The key.
        key: String,
        /// The value given.
        value: f64,
        /// The condition it breaks.
        reason: String,
    },
    /// A deformation outside the domain of a law or element (`det F ≤ 0`, Gent's limit).
    #[error("{}{violation}", cell.map(|c| format!("cell {c}: ")).unwrap_or_default())]
    Domain {
        /// The cell (element) it happened in, when the check ran inside one.
        cell: Option<usize>,
        /// Which condition failed, with its values.
        violation: DomainViolation,
    },
    /// A malformed mesh, load, boundary condition or study input.
    #[error("{}{reason}", part.prefix())]
    Mesh {
        /// The part of the problem at fault.
        part: MeshPart,
        /// What is wrong with it.
        reason: String,
    },
    /// An iterative solve that did not converge.
    #[error("{solve} ({report})")]
    NotConverged {
        /// What was solved for, and where.
        solve: String,
        /// The solver's last state.
        report: SolverReport,
    },
    /// Load stepping could not reach the requested pressure.
    #[error(
        "the structure cannot carry {target_pa:.6e} Pa: load stepping reached {reached_pa:.6e} Pa after {steps} steps, then the increment fell below {min_increment_pa:.3e} Pa ({last_failure})"
    )]
    LoadNotCarried {
        /// The requested load (Pa).
        target_pa: f64,
        /// The largest load at which a solution was found (Pa).
        reached_pa: f64,
        /// Converged load steps taken.
        steps: usize,
        /// The smallest increment tried (Pa).
        min_increment_pa: f64,
        /// The last solver failure.
        last_failure: String,
    },
    /// Building the model's graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running the model's program failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
}

impl StructureError {
    /// A domain violation outside any cell (a material point, a coupon).
    pub fn domain(violation: DomainViolation) -> Self {
        StructureError::Domain { cell: None, violation }
    }

    /// A malformed input in `part`.
    pub fn mesh(part: MeshPart, reason: impl Into<String>) -> Self {
        StructureError::Mesh { part, reason: reason.into() }
    }

    /// The same error located in `cell` when it is a domain violation that has no cell yet.
    pub fn in_cell(self, cell: usize) -> Self {
        match self {
            StructureError::Domain { cell: None, violation } => StructureError::Domain { cell: Some(cell), violation },
            other => other,
        }
    }
}

/// A condition of a law's or element's domain that a state broke.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DomainViolation {
    /// The reference (undeformed) cell maps with a non-positive Jacobian.
    #[error("reference cell is inverted or degenerate (det dX/dxi = {det_reference:.3e})")]
    DegenerateReference {
        /// `det dX/dξ` at the quadrature point.
        det_reference: f64,
    },
    /// The reference cell's Jacobian cannot be inverted (post-processing of a solution).
    #[error("the reference cell is degenerate (dX/dxi has no inverse)")]
    SingularReference,
    /// The deformation gradient at a quadrature point of an element has `det F ≤ 0` (or NaN).
    #[error("inverted element: det F = {det_f:.3e} at quadrature point {point}")]
    InvertedElement {
        /// The quadrature point within the cell.
        point: usize,
        /// `det F` there.
        det_f: f64,
    },
    /// A material law evaluated at `det F ≤ 0`.
    #[error("{material}: det F = {det_f:.6e} is not positive (inverted material)")]
    InvertedMaterial {
        /// The material (its display name).
        material: String,
        /// `det F`.
        det_f: f64,
    },
    /// Gent's first invariant reached the chain-locking limit.
    #[error("gent: I1 - 3 = {i1_minus_3:.6e} reached the limit Jm = {jm:.6e} (chain locking)")]
    ChainLocking {
        /// `I1 − 3` of the state.
        i1_minus_3: f64,
        /// The limit `Jm`.
        jm: f64,
    },
    /// A coupon stretch that is not positive and finite.
    #[error("stretch {stretch} is not positive")]
    NonPositiveStretch {
        /// The stretch given.
        stretch: f64,
    },
    /// A coupon point whose stress, lateral stretch or energy is not finite.
    #[error(
        "at stretch {stretch:?} the nominal stress is {nominal_stress_pa:?} Pa (lateral stretch {lateral_stretch:?}): not finite for {material} with parameters {params:?}"
    )]
    NonFiniteStress {
        /// The stretch.
        stretch: f64,
        /// The nominal stress found (Pa).
        nominal_stress_pa: f64,
        /// The lateral stretch found.
        lateral_stretch: f64,
        /// The material (its display name).
        material: String,
        /// Its parameters.
        params: Vec<f64>,
    },
}

/// The part of a structural problem a [`StructureError::Mesh`] is about.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshPart {
    /// The problem as a whole (array lengths, counts, options).
    Problem,
    /// One cell.
    Cell(usize),
    /// One node.
    Node(usize),
    /// One material region.
    Region(usize),
    /// One degree of freedom.
    Dof(usize),
    /// A named load.
    Load(String),
    /// The inputs of a named mesh generator or study (`sphere`, `module`, `observed order`).
    Inputs(&'static str),
}

impl MeshPart {
    fn prefix(&self) -> String {
        match self {
            MeshPart::Problem => String::new(),
            MeshPart::Cell(c) => format!("cell {c}: "),
            MeshPart::Node(n) => format!("node {n}: "),
            MeshPart::Region(r) => format!("region {r}: "),
            MeshPart::Dof(d) => format!("dof {d}: "),
            MeshPart::Load(name) => format!("load {name}: "),
            MeshPart::Inputs(what) => format!("{what}: "),
        }
    }
}

/// The last state of an iterative scalar solve that stopped without converging.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "after {iterations} residual evaluations: last {unknown} = {last_iterate}, {residual_name} = {residual:.3e} {residual_unit}"
)]
pub struct SolverReport {
    /// Residual evaluations made.
    pub iterations: usize,
    /// The unknown's symbol.
    pub unknown: &'static str,
    /// Its last value.
    pub last_iterate: f64,
    /// The residual's symbol.
    pub residual_name: &'static str,
    /// The residual at the last iterate.
    pub residual: f64,
    /// The residual's unit.
    pub residual_unit: &'static str,
}
