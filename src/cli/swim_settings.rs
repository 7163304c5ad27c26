//! The settings `simulate swim` and `codesign` share (CLI.md: they share every default — mesh
//! levels, element, materials, multipliers, steps — so `simulate swim` at a `codesign` optimum
//! reproduces its energy cost and net force), and the swimming body they build from them.

use super::CliError;
use super::simulate::{MaterialArgs, material};
use anguilla::models::eel::{DynamicOptions, MAX_MODULE_LEVEL, SwimFluidOptions, SwimSetup};
use anguilla::models::geometry::PanelMeshOptions;
use anguilla::models::structure::ElementKind;
use clap::Args;
use serde_json::{Value, json};

/// The module mesh level the swimming body uses by default (0: 3 690 unknowns; each SQP
/// iteration solves the structure and its adjoint once or twice).
pub const DEFAULT_SWIM_LEVEL: usize = 0;
/// Most solver steps per cycle accepted (each step is one dense solve on all panels).
const MAX_STEPS_PER_CYCLE: usize = 2_000;
/// Most panels along a side (the dense influence matrices grow with the square).
const MAX_SIDE_PANELS: usize = 60;

/// Flags of the swimming body shared by `simulate swim` and `codesign`.
#[derive(Debug, Args, Clone)]
pub struct SwimSettingsArgs {
    /// FEM mesh of the actuator module: the geometry model's module mesh at this level (0:
    /// 3 690 unknowns, the default; 1: 24 990).
    #[arg(long, default_value_t = DEFAULT_SWIM_LEVEL)]
    pub refine: usize,
    /// Element: hex8-mean-dilatation (locking free, default) or hex8 (full integration, which
    /// locks as the paper's P1 tetrahedra did: the paper's structural model).
    #[arg(long, default_value = "hex8-mean-dilatation")]
    pub element: String,
    /// The soft material (default the paper's baseline neo-Hookean E=220000,nu=0.499; the
    /// paper's updated one is E=250000,nu=0.42).
    #[command(flatten)]
    pub material: MaterialArgs,
    /// The stiff septum and end walls, neo-Hookean KEY=VALUE,… (default E=3700000,nu=0.12; the
    /// paper's updated one is E=8e8,nu=0.12).
    #[arg(long, value_name = "E=..,nu=..")]
    pub stiff_param: Option<String>,
    /// Solver steps per actuation cycle (31 geometry instants for the default 30).
    #[arg(long, default_value_t = 30)]
    pub steps_per_cycle: usize,
    /// Interior chordwise panel stations on each side of the body (the paper's 15: 456 panels).
    #[arg(long, default_value_t = PanelMeshOptions::default().n_side_chordwise)]
    pub panels_chordwise: usize,
    /// Spanwise panel rows on the sides (the paper's 11).
    #[arg(long, default_value_t = PanelMeshOptions::default().n_side_spanwise)]
    pub panels_spanwise: usize,
    /// Multiplier of the pressure force (the paper's calibration).
    #[arg(long, default_value_t = SwimFluidOptions::default().inviscid_scale)]
    pub inviscid_scale: f64,
    /// Multiplier of the skin friction (the paper's calibration).
    #[arg(long, default_value_t = SwimFluidOptions::default().friction_scale)]
    pub friction_scale: f64,
}

impl SwimSettingsArgs {
    /// The swimming body's setup, checked.
    ///
    /// # Errors
    /// A bad element, material, size or multiplier, naming the flag.
    pub fn setup(&self) -> Result<SwimSetup, CliError> {
        let element: ElementKind =
            self.element.parse().map_err(|e: String| CliError::error(format!("--element: {e}")))?;
        if self.refine > MAX_MODULE_LEVEL {
            return Err(CliError::error(format!(
                "--refine: level {} is above the largest module level {MAX_MODULE_LEVEL}",
                self.refine
            )));
        }
        if !(2..=MAX_STEPS_PER_CYCLE).contains(&self.steps_per_cycle) {
            return Err(CliError::error(format!(
                "--steps-per-cycle: {} is outside 2..={MAX_STEPS_PER_CYCLE}",
                self.steps_per_cycle
            )));
        }
        for (flag, n) in [("--panels-chordwise", self.panels_chordwise), ("--panels-spanwise", self.panels_spanwise)] {
            if !(1..=MAX_SIDE_PANELS).contains(&n) {
                return Err(CliError::error(format!("{flag}: {n} is outside 1..={MAX_SIDE_PANELS}")));
            }
        }
        for (flag, v) in [("--inviscid-scale", self.inviscid_scale), ("--friction-scale", self.friction_scale)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CliError::error(format!("{flag}: {v} must be a finite multiplier ≥ 0")));
            }
        }
        let (soft, soft_params) = material(&self.material, Some("E=220000,nu=0.499"))?;
        let stiff_args = MaterialArgs { material: "neo_hookean".into(), param: self.stiff_param.clone() };
        let (stiff, stiff_params) = material(&stiff_args, Some("E=3700000,nu=0.12"))
            .map_err(|e| CliError::error(format!("--stiff-param: {e}")))?;
        Ok(SwimSetup {
            level: self.refine,
            element,
            materials: [soft, stiff],
            params: vec![soft_params, stiff_params],
            dynamic: DynamicOptions { steps_per_cycle: self.steps_per_cycle, ..DynamicOptions::default() },
            panel: PanelMeshOptions { n_side_chordwise: self.panels_chordwise, n_side_spanwise: self.panels_spanwise },
            fluid: SwimFluidOptions {
                inviscid_scale: self.inviscid_scale,
                friction_scale: self.friction_scale,
                ..SwimFluidOptions::default()
            },
            ..SwimSetup::default()
        })
    }

    /// The settings as JSON, for summaries and for deciding whether a recorded run used them.
    pub fn to_json(&self, setup: &SwimSetup) -> Value {
        json!({
            "refine": self.refine,
            "element": setup.element.to_string(),
            "material": self.material.material,
            "soft_params": setup.params[0],
            "stiff_params": setup.params[1],
            "steps_per_cycle": self.steps_per_cycle,
            "panels_chordwise": self.panels_chordwise,
            "panels_spanwise": self.panels_spanwise,
            "inviscid_scale": self.inviscid_scale,
            "friction_scale": self.friction_scale,
            "viscosity_m2_s": setup.fluid.viscosity_m2_s,
            "density_kg_m3": setup.fluid.unsteady.density_kg_m3,
        })
    }
}
