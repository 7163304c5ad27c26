//! `anguilla calibrate DATA.csv --material NAME [--fix KEY=VALUE,…] [--designs F] --out DIR`:
//! fits a material law to coupon data (through the law) or bending data (the soft material
//! through the module's finite elements) by Levenberg–Marquardt and writes `calibration.json`
//! (parameters, 95% intervals, RMSE, identifiability) and `fit.svg`.

use super::measured::{ModuleArgs, check_compressible, key_values, module_model, read_data};
use super::run_dir::{CommonArgs, RunDir, log_line, provenance, run_in};
use super::{CliError, print_line};
use anguilla::models::assimilation::{BendingModel, CalibrateOptions, calibrate_with};
use anguilla::models::io::progress_spinner;
use clap::Args;
use serde_json::{Map, Value, json};
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `anguilla calibrate`.
#[derive(Debug, Args)]
#[command(after_long_help = HELP)]
pub struct CalibrateArgs {
    /// Measured data (CSV with the columns of CLI.md).
    #[arg(value_name = "DATA.csv")]
    pub data: PathBuf,
    /// The law: neo_hookean, gent, yeoh, mooney_rivlin, ogden or mullins.
    #[arg(long, value_name = "NAME")]
    pub material: String,
    /// Base law of mullins [default: neo_hookean].
    #[arg(long, value_name = "NAME")]
    pub base: Option<String>,
    /// Parameters held fixed, KEY=VALUE,… (moduli in Pa).
    #[arg(long, value_name = "KEY=VALUE,…")]
    pub fix: Option<String>,
    /// The module model of bending data.
    #[command(flatten)]
    pub module: ModuleArgs,
    /// Model coupons as compressible (the lateral stretch solved for a traction-free face)
    /// instead of incompressible.
    #[arg(long)]
    pub compressible: bool,
    /// Output directory: calibration.json and fit.svg (on error the directory is left as it
    /// was, plus error.txt).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

const HELP: &str = "\
calibration.json: {material, params {KEY: value}, ci95 {KEY: [lo, hi]} (null when not
identifiable), rmse (in the unit of the data's response column, named by response_unit),
identifiability {singular_values, poorly_determined: [{combination {KEY: weight},
singular_value}]}, converged, provenance}. Positive parameters (E, Jm, C10, m) are fitted as
logarithms; the identifiability weights refer to the column-scaled fit variables.
Incompressible coupons depend on E and nu only through mu = E/(2(1+nu)): fix nu (e.g.
--fix nu=0.499) or the pair is reported as poorly determined. A parameter the fit leaves on
a bound of its search range (nu at 0.4999, a modulus 12 e-folds from the data's scale) has
ci95 null and is listed in poorly_determined alone with singular_value 0; a modulus there
(all-zero or negative stresses) also makes converged false.
Bending data (pressure_*, angle_deg) calibrate the soft material through the module's finite
elements (refine 0 by default, push-pull; stiff region E = 3.7 MPa, nu = 0.12), starting from
the paper's E = 0.22 MPa, nu = 0.499; mullins applies to coupons only. A pressure the module
cannot carry is an error naming the row.";

/// Runs the command.
///
/// # Errors
/// Exit code 1 for bad data, options or a failed fit; `--out` is left as it was, plus
/// `error.txt`.
pub fn run(args: CalibrateArgs) -> Result<(), CliError> {
    run_in(&args.out, |out| execute(&args, out).map_err(CliError::error))
}

fn execute(args: &CalibrateArgs, out: &mut RunDir) -> Result<(), String> {
    args.common.threads().map_err(|e| e.message)?;
    let experiment = read_data(&args.data)?;
    check_compressible(&experiment, args.compressible)?;
    let fem = module_model(&experiment, &args.module)?;
    let fix = match &args.fix {
        Some(t) => key_values("--fix", t)?,
        None => vec![],
    };
    let options = CalibrateOptions {
        material: args.material.clone(),
        base: args.base.clone(),
        fix,
        incompressible: !args.compressible,
        ..CalibrateOptions::default()
    };
    let model: Option<Arc<dyn BendingModel>> = fem.clone().map(|m| m as Arc<dyn BendingModel>);
    let spinner = progress_spinner("calibrate");
    spinner.set_message(format!("{} rows of {}", experiment.rows.len(), experiment.file));
    let c = calibrate_with(&experiment, &options, model.as_ref());
    spinner.finish_and_clear();
    let c = c.map_err(|e| e.to_string())?;
    if let Some(m) = &fem {
        let st = m.stats();
        log_line(&format!(
            "calibrate: {} ({} sweeps, {} answered from the last result, {} pressure points, {:.1} s in the finite elements)",
            m.describe(),
            st.sweeps,
            st.cached,
            st.points,
            st.time.as_secs_f64()
        ));
    }
    let u = experiment.response_unit.to_si;
    let params: Map<String, Value> = c.params.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
    let ci: Map<String, Value> =
        c.ci95.iter().map(|(k, v)| (k.clone(), v.map_or(Value::Null, |[a, b]| json!([a, b])))).collect();
    let mut report = json!({
        "material": c.material,
        "params": params,
        "ci95": ci,
        "rmse": c.rmse / u,
        "response_unit": experiment.response_unit.unit,
        "identifiability": {
            "singular_values": c.singular_values,
            "poorly_determined": c.poorly_determined,
        },
        "converged": c.converged,
        "provenance": provenance(0),
    });
    if let Some(m) = &fem {
        report["bending_model"] = serde_json::to_value(m.options()).map_err(|e| e.to_string())?;
    }
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    out.write("calibration.json", format!("{text}\n")).map_err(|e| e.message)?;
    out.write("fit.svg", anguilla::models::assimilation::calibration_plot(&experiment, &c)).map_err(|e| e.message)?;
    out.commit().map_err(|e| e.message)?;
    print_line(&serde_json::to_string(&report).map_err(|e| e.to_string())?).map_err(|e| e.message)
}
