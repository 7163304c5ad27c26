//! `anguilla simulate`: the virtual bending experiment on the actuator module and the coupon
//! curves (uniaxial, equibiaxial, pure shear), as CLI.md fixes them; `simulate flow` is
//! [`super::simulate_flow`].

use super::CliError;
use super::run_dir::{CommonArgs, RunDir, log_line, provenance, run_in, stderr_is_terminal};
use anguilla::graph::LinearKind;
use anguilla::models::eel::{BendingCheckpoint, BendingOptions, DEFAULT_MODULE_LEVEL, ModuleDesign, simulate_bending};
use anguilla::models::io::{LinePlot, Series};
use anguilla::models::structure::{CouponMode, ElementKind, FemNewtonOptions, Material, coupon_curve, solution_vtu};
use anguilla::solvers::FaerLinearSolver;
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::sync::Arc;

/// The most points a `--stretch` range may have (each is a point of the written curve).
const MAX_STRETCH_POINTS: usize = 1_000_000;
/// The most points a `--pressures-kpa` range may have (each is a finite-element solve).
const MAX_PRESSURE_POINTS: usize = 10_000;

/// Arguments of `anguilla simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The experiment.
    #[command(subcommand)]
    pub experiment: Experiment,
}

/// The experiments.
#[derive(Debug, Subcommand)]
pub enum Experiment {
    /// Bending angle and applied work of the push–pull module over a pressure range: writes
    /// DIR/bending.csv (pressure_kpa,angle_deg,work_j,angle_volume_weighted_deg; +P in the
    /// z < 0 chamber bends toward +z, positive), DIR/peak.vtu and DIR/bending.svg.
    Bending(BendingArgs),
    /// Uniaxial coupon: DIR/uniaxial.csv (stretch,nominal_stress_pa).
    Uniaxial(CouponArgs),
    /// Equibiaxial coupon: DIR/equibiaxial.csv (stretch,nominal_stress_pa).
    Equibiaxial(CouponArgs),
    /// Pure-shear coupon: DIR/pure-shear.csv (stretch,nominal_stress_pa).
    PureShear(CouponArgs),
    /// Potential flow about a rigid body (with --viscous the boundary layer and skin
    /// friction): DIR/surface.csv, DIR/forces.csv, DIR/summary.json, DIR/flow.pvd with
    /// DIR/frames/*.vtu (cp, mu, velocity, the wake sheet) and DIR/forces.svg.
    Flow(super::simulate_flow::FlowArgs),
    /// The robot swimming along +x for one design and control: DIR/forces.csv, summary.json
    /// (net force, thrust, friction, work, cost of transport), swim.pvd with frames/*.vtu and
    /// forces.svg.
    Swim(super::simulate_swim::SwimArgs),
}

/// Material selection shared by the experiments.
#[derive(Debug, Args, Clone)]
pub struct MaterialArgs {
    /// Material law: neo_hookean, gent, yeoh, mooney_rivlin, ogden, mullins (kebab-case aliases
    /// accepted).
    #[arg(long, default_value = "neo_hookean")]
    pub material: String,
    /// Parameters as KEY=VALUE,… (moduli in Pa; mullins takes base=NAME too). Bending defaults
    /// to the paper's soft elastomer E=220000,nu=0.499.
    #[arg(long)]
    pub param: Option<String>,
}

/// Arguments of the coupon experiments.
#[derive(Debug, Args)]
pub struct CouponArgs {
    /// The material.
    #[command(flatten)]
    pub material: MaterialArgs,
    /// Stretches start:stop:step (inclusive of stop; a negative step unloads).
    #[arg(long, allow_hyphen_values = true)]
    pub stretch: String,
    /// Exact incompressible kinematics (otherwise the lateral faces are solved traction free).
    #[arg(long)]
    pub incompressible: bool,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Arguments of the bending experiment.
#[derive(Debug, Args)]
pub struct BendingArgs {
    /// Pump pressures start:stop:step in kPa (inclusive of stop).
    #[arg(long, allow_hyphen_values = true)]
    pub pressures_kpa: String,
    /// The soft material (the stiff septum and end walls stay neo-Hookean E = 3.7 MPa,
    /// ν = 0.12).
    #[command(flatten)]
    pub material: MaterialArgs,
    /// Target mid-section height H* in m (the geometry model's nested solve stretches the
    /// body to it), within [0.6, 2.0]·H0 [default: H0, the baseline geometry's own measured
    /// height, 0.0667004927 m, as `anguilla geometry` reports it].
    #[arg(long, allow_hyphen_values = true)]
    pub height_m: Option<f64>,
    /// The paper's width variables d1,d2,d3,d4 in m (translations of the outer FFD width
    /// sections; d1 the top/bottom rows, d4 mid-height), each within [−0.4·w0/2, w0/2].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_value = "0,0,0,0")]
    pub width_deltas_m: Vec<f64>,
    /// FEM mesh: the geometry model's module mesh at this level — 0 (3 690 unknowns; 3 696
    /// with --contact), 1 (24 990; 26 280, the default), 2 (179 190; 197 808, the paper's ≈2e5;
    /// about 5 GB of memory and hours with --contact).
    #[arg(long, default_value_t = DEFAULT_MODULE_LEVEL)]
    pub refine: usize,
    /// FEM mesh between levels: this many elements along every edge of the section's blocks
    /// and along x, instead of --refine's 2^level (1 to 5; 3 has 85 176 unknowns with
    /// --contact, between levels 1 and 2).
    #[arg(long)]
    pub divisions: Option<usize>,
    /// Element: hex8-mean-dilatation (locking free, default) or hex8 (full integration).
    #[arg(long, default_value = "hex8-mean-dilatation")]
    pub element: String,
    /// Pressurize only the z < 0 chamber (+P) instead of the paper's push–pull (+P / −P).
    #[arg(long)]
    pub one_chamber: bool,
    /// Mesh the chamber cavities with a very soft third-medium fill, so the vacuum chamber's
    /// walls cannot pass through each other (contact).
    #[arg(long)]
    pub contact: bool,
    /// Print Newton's iteration table (residual, step length, decrement, times) to stderr.
    #[arg(long)]
    pub verbose: bool,
    /// Newton iterations per load-step attempt before it counts as failed (and the step is
    /// halved).
    #[arg(long, default_value_t = FemNewtonOptions::default().max_iterations)]
    pub max_newton_iterations: usize,
    /// From each load step's third Newton iteration on, shorten a step that passes the
    /// energy's minimum along it to that minimum (for load steps where full steps cycle).
    #[arg(long)]
    pub energy_line_search: bool,
    /// Accept only stable equilibria (no negative eigenvalue of the tangent, read off its
    /// factor): past a buckling point, leave the unstable branch along its buckling mode.
    #[arg(long)]
    pub seek_stable: bool,
    /// `--threads N`: threads for the sparse factorizations (default 1: bitwise reproducible;
    /// more is faster on large meshes, and may change the last bits).
    #[command(flatten)]
    pub common: CommonArgs,
    /// Write DIR/checkpoint.json (the converged state and the curve so far) after each
    /// pressure point, for --resume.
    #[arg(long)]
    pub checkpoint: bool,
    /// Continue the load path from a checkpoint.json of a run of the same problem and
    /// pressure points: the points up to its pressure come from the file.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses `start:stop:step`, inclusive of stop, of at most `max_points` points (checked before
/// anything is allocated).
fn parse_range(text: &str, flag: &str, max_points: usize) -> Result<Vec<f64>, CliError> {
    let bad = || CliError::error(format!("{flag}: expected start:stop:step, got '{text}'"));
    let parts: Vec<f64> =
        text.split(':').map(|p| p.trim().parse::<f64>().map_err(|_| bad())).collect::<Result<_, _>>()?;
    let [a, b, s] = parts[..] else { return Err(bad()) };
    if !(a.is_finite() && b.is_finite() && s.is_finite()) || s == 0.0 || (b - a) * s < 0.0 {
        return Err(CliError::error(format!("{flag}: '{text}' has a zero step or one pointing away from stop")));
    }
    let steps = ((b - a) / s + 1e-9).floor();
    if !(steps.is_finite() && steps + 2.0 <= max_points as f64) {
        return Err(CliError::error(format!(
            "{flag}: '{text}' has {:.4e} points; at most {max_points} are accepted (use a larger step)",
            steps + 1.0
        )));
    }
    let n = steps as usize;
    let mut v: Vec<f64> = (0..=n).map(|k| a + s * k as f64).collect();
    if let Some(last) = v.last_mut()
        && (b - *last).abs() < 1e-9 * s.abs()
    {
        *last = b;
    } else {
        v.push(b);
    }
    Ok(v)
}

/// Parses `--material` and `--param` into a material and its values.
pub(super) fn material(args: &MaterialArgs, default: Option<&str>) -> Result<(Material, Vec<f64>), CliError> {
    let text = args.param.as_deref().or(default).unwrap_or("");
    let mut base = None;
    let mut pairs: Vec<(String, f64)> = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (k, v) = item
            .split_once('=')
            .ok_or_else(|| CliError::error(format!("--param: expected KEY=VALUE, got '{item}'")))?;
        let k = k.trim();
        if (k == "base" && base.is_some()) || pairs.iter().any(|(seen, _)| seen == k) {
            return Err(CliError::error(format!("--param: {k} is given twice")));
        }
        if k == "base" {
            base = Some(v.trim().to_string());
            continue;
        }
        let value: f64 =
            v.trim().parse().map_err(|_| CliError::error(format!("--param: {k} = '{v}' is not a number")))?;
        if !value.is_finite() {
            return Err(CliError::error(format!("--param: {k} = {value} is not finite")));
        }
        pairs.push((k.trim().to_string(), value));
    }
    let refs: Vec<(&str, f64)> = pairs.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    Material::from_params_with_base(&args.material, base.as_deref(), &refs)
        .map_err(|e| CliError::error(format!("--param: {e}")))
}

/// The bending curve as an SVG line plot (angle in degrees against pressure in kPa).
fn bending_svg(points: &[(f64, f64)]) -> String {
    LinePlot {
        title: "Bending angle of the module".into(),
        x_label: "pressure (kPa)".into(),
        y_label: "bending angle (deg)".into(),
        series: vec![Series {
            name: "simulated".into(),
            points: points.iter().map(|&(x, y)| [x, y]).collect(),
            color: "steelblue".into(),
            width: 2.0,
            dashed: false,
            closed: false,
        }],
        equal_aspect: false,
    }
    .to_svg()
}

/// Runs `anguilla simulate`.
///
/// # Errors
/// Exit code 1 for bad input or a failed model (the message also goes to `DIR/error.txt`).
pub fn run(args: SimulateArgs) -> Result<(), CliError> {
    match args.experiment {
        Experiment::Bending(a) => bending(a),
        Experiment::Uniaxial(a) => coupon(a, CouponMode::Uniaxial),
        Experiment::Equibiaxial(a) => coupon(a, CouponMode::Equibiaxial),
        Experiment::PureShear(a) => coupon(a, CouponMode::PureShear),
        Experiment::Flow(a) => super::simulate_flow::run(a),
        Experiment::Swim(a) => super::simulate_swim::run(a),
    }
}

fn coupon(args: CouponArgs, mode: CouponMode) -> Result<(), CliError> {
    run_in(&args.out, |out| {
        args.common.threads()?;
        let stretches = parse_range(&args.stretch, "--stretch", MAX_STRETCH_POINTS)?;
        let (m, p) = material(&args.material, None)?;
        let curve = coupon_curve(&m, &p, mode, &stretches, args.incompressible)
            .map_err(|e| CliError::error(format!("{mode}: {e}")))?;
        let mut csv = String::from("stretch,nominal_stress_pa\n");
        for pt in curve {
            csv.push_str(&format!("{},{}\n", pt.stretch, pt.nominal_stress_pa));
        }
        out.write(&format!("{}.csv", mode.name()), csv)
    })
}

fn bending(args: BendingArgs) -> Result<(), CliError> {
    run_in(&args.out, |out| bending_in(&args, out))
}

fn bending_in(args: &BendingArgs, out: &mut RunDir) -> Result<(), CliError> {
    let threads = args.common.threads()?;
    let soft = material(&args.material, Some("E=220000,nu=0.499"))?;
    let width_deltas_m: [f64; 4] = args.width_deltas_m.as_slice().try_into().map_err(|_| {
        CliError::error(format!(
            "--width-deltas-m: expected four values D1,D2,D3,D4, got {}",
            args.width_deltas_m.len()
        ))
    })?;
    let element: ElementKind = args.element.parse().map_err(|e: String| CliError::error(format!("--element: {e}")))?;
    let pressures_kpa = parse_range(&args.pressures_kpa, "--pressures-kpa", MAX_PRESSURE_POINTS)?;
    if args.max_newton_iterations == 0 {
        return Err(CliError::error("--max-newton-iterations: must be at least 1"));
    }
    // The baseline is the geometry's own measured height, so the default design does not
    // stretch the body.
    let height_m = match args.height_m {
        Some(h) => h,
        None => {
            ModuleDesign::baseline_design().map_err(|e| CliError::error(format!("simulate bending: {e}")))?.height_m
        }
    };
    let mut options = BendingOptions {
        pressures_pa: pressures_kpa.iter().map(|p| p * 1e3).collect(),
        soft,
        height_m,
        refine: args.refine,
        divisions: args.divisions,
        element,
        push_pull: !args.one_chamber,
        contact: args.contact,
        width_deltas_m,
        progress: stderr_is_terminal(),
        provenance: Some(provenance(0)),
        ..BendingOptions::default()
    };
    options.solve.newton.verbose = args.verbose;
    options.solve.newton.max_iterations = args.max_newton_iterations;
    options.solve.newton.energy_line_search = args.energy_line_search;
    options.solve.newton.seek_stable = args.seek_stable;
    if threads > 1 {
        options.solve.linear_solver =
            Some(Arc::new(FaerLinearSolver::new(LinearKind::SparseLblt).with_threads(threads)));
    }
    // The checkpoint is live (it must survive a killed run), so it goes straight into --out.
    options.checkpoint_path = args.checkpoint.then(|| out.path().join("checkpoint.json"));
    if let Some(path) = &args.resume {
        options.resume = Some(BendingCheckpoint::read(path).map_err(|e| CliError::error(format!("--resume: {e}")))?);
    }
    let started = std::time::Instant::now();
    let result = simulate_bending(&options).map_err(|e| CliError::error(format!("simulate bending: {e}")))?;
    log_line(&format!(
        "simulate bending: {} cells, {} unknowns, {} element, {} load steps, {:.2} s",
        result.asm.problem().mesh.n_cells(),
        result.asm.n_free(),
        element,
        result.steps,
        started.elapsed().as_secs_f64()
    ));
    let mut csv = String::from("pressure_kpa,angle_deg,work_j,angle_volume_weighted_deg\n");
    let mut plot = Vec::new();
    for (pt, kpa) in result.points.iter().zip(&pressures_kpa) {
        let row = [pt.angle_rad.to_degrees(), pt.work_j, pt.angle_volume_weighted_rad.to_degrees()];
        // A resumed old checkpoint has no volume-weighted angle (NaN, documented); the others
        // must be finite.
        if !(row[0].is_finite() && row[1].is_finite()) {
            return Err(CliError::error(format!(
                "simulate bending: at {kpa} kPa the angle ({} deg) or work ({} J) is not finite",
                row[0], row[1]
            )));
        }
        csv.push_str(&format!("{},{},{},{}\n", kpa, row[0], row[1], row[2]));
        plot.push((*kpa, row[0]));
    }
    let vtu = solution_vtu(&result.asm, &result.peak_u).map_err(|e| CliError::error(format!("peak.vtu: {e}")))?;
    out.write("peak.vtu", vtu)?;
    out.write("bending.svg", bending_svg(&plot))?;
    out.write("bending.csv", csv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_inclusive_of_stop() {
        assert_eq!(parse_range("0:45:5", "r", 100).unwrap().len(), 10);
        assert_eq!(parse_range("1:2:0.25", "r", 100).unwrap(), vec![1.0, 1.25, 1.5, 1.75, 2.0]);
        assert_eq!(parse_range("2:1:-0.5", "r", 100).unwrap(), vec![2.0, 1.5, 1.0]);
        assert!(parse_range("0:1:0", "r", 100).is_err());
        assert!(parse_range("0:1", "r", 100).is_err());
        assert!(parse_range("0:1:-1", "r", 100).is_err());
    }

    #[test]
    fn ranges_with_too_many_points_are_refused_before_allocating() {
        let e = parse_range("1:2:1e-9", "--stretch", MAX_STRETCH_POINTS).unwrap_err();
        assert!(e.message.contains("at most 1000000"), "{}", e.message);
        assert!(parse_range("0:1e300:1e-300", "--stretch", MAX_STRETCH_POINTS).is_err());
        assert_eq!(parse_range("0:9:1", "r", 11).unwrap().len(), 10);
    }
}
