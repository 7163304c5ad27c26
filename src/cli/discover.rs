//! `anguilla discover DATA.csv --out DIR [--noise-sd V] [--designs F] [--seed N]`: baseline
//! fit, residual diagnostics, score tests, refits and selection of the extension library
//! (coupons through the material laws, bending through the module's finite elements); writes
//! `report.json`, `report.md` and SVG plots.

use super::measured::{ModuleArgs, check_compressible, module_model, read_data};
use super::run_dir::{CommonArgs, RunDir, log_line, provenance, run_in, stderr_is_terminal};
use super::{CliError, print_line};
use anguilla::models::assimilation::{
    BendingModel, DiscoverOptions, discover, report_json, report_markdown, write_plots,
};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `anguilla discover`.
#[derive(Debug, Args)]
#[command(after_long_help = HELP)]
pub struct DiscoverArgs {
    /// Measured data (CSV with the columns of CLI.md).
    #[arg(value_name = "DATA.csv")]
    pub data: PathBuf,
    /// Output directory: report.json, report.md, fit.svg, residuals_*.svg (on error the
    /// directory is left as it was, plus error.txt).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The baseline law (only neo_hookean, the paper's).
    #[arg(long, value_name = "NAME", default_value = "neo_hookean")]
    pub baseline: String,
    /// Noise standard deviation, in the unit of the data's response column.
    #[arg(long, value_name = "V")]
    pub noise_sd: Option<f64>,
    /// The module model of bending data.
    #[command(flatten)]
    pub module: ModuleArgs,
    /// Refit only this many extensions, the best by their score tests [default: every
    /// applicable one].
    #[arg(long, value_name = "N")]
    pub max_refits: Option<usize>,
    /// Seed of the parametric bootstrap.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Model coupons as compressible instead of incompressible.
    #[arg(long)]
    pub compressible: bool,
    /// Poisson ratio of the soft material (held fixed).
    #[arg(long, value_name = "NU", default_value_t = 0.499)]
    pub nu: f64,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
}

const HELP: &str = "\
Held-out rows: every 4th row in file order (0-based i with i % 4 == 3), never used for fitting
or selection. Errors in report.json are in the unit of the response column (response_unit).
Verdicts: explained | none | unexplained | ambiguous. A candidate is supported when its
Holm-adjusted likelihood-ratio p-value is below 0.01 and its AICc is at least 10 below the
baseline's; the best supported one must pass the post-checks (residual diagnostics, identifiable
new parameters, better blocked cross-validation) or the verdict is unexplained.
Extensions: gent, yeoh, ogden, mooney_rivlin, mullins (needs reloading below an earlier
maximum), viscoelastic (needs time_s), deadband, angle_bias, pressure_bias (bending).
Each candidate carries a model_state that `anguilla predict --candidate NAME` evaluates.
Bending data go through the module's finite elements (refine 0 by default, push-pull); the
report's bending_model records the model (mesh level, chambers, designs) so predict rebuilds
it. mullins and viscoelastic apply to coupon experiments only.";

/// Runs the command.
///
/// # Errors
/// Exit code 1 for bad data or options; `--out` is left as it was, plus `error.txt`. The
/// directory is opened (and locked) before anything is computed.
pub fn run(args: DiscoverArgs) -> Result<(), CliError> {
    run_in(&args.out, |out| execute(&args, out).map_err(CliError::error))
}

fn execute(args: &DiscoverArgs, out: &mut RunDir) -> Result<(), String> {
    args.common.threads().map_err(|e| e.message)?;
    if !args.baseline.replace('-', "_").eq_ignore_ascii_case("neo_hookean") {
        return Err(format!(
            "--baseline: '{}': only neo_hookean (the paper's law) is a discovery baseline",
            args.baseline
        ));
    }
    if let Some(sd) = args.noise_sd
        && !(sd > 0.0 && sd.is_finite())
    {
        return Err(format!("--noise-sd: {sd} must be positive and finite"));
    }
    if !(args.nu > -1.0 && args.nu < 0.5) {
        return Err(format!("--nu: {} must lie in (-1, 0.5)", args.nu));
    }
    let experiment = read_data(&args.data)?;
    check_compressible(&experiment, args.compressible)?;
    let fem = module_model(&experiment, &args.module)?;
    let options = DiscoverOptions {
        noise_sd: args.noise_sd.map(|s| s * experiment.response_unit.to_si),
        nu: args.nu,
        incompressible: !args.compressible,
        seed: args.seed,
        // Every applicable extension is refitted, bending ones too (seven finite-element
        // fits): on bending data the score tests rank poorly — a deadband at its null is a
        // pressure offset to first order, and strong effects tie every p-value near zero — so
        // only the refits tell the candidates apart.
        max_refits: args.max_refits,
        ..DiscoverOptions::default()
    };
    let model: Option<Arc<dyn BendingModel>> = fem.clone().map(|m| m as Arc<dyn BendingModel>);
    let d = discover(&experiment, model.as_ref(), &options).map_err(|e| e.to_string())?;
    // A log line (stderr, quiet when not a terminal unless ANGUILLA_FEM_LOG is set).
    if let Some(m) = &fem {
        let st = m.stats();
        let line = format!(
            "discover: {} ({} sweeps, {} failed, {} answered from the last result, {} pressure points, {} cold restarts, {} Newton iterations, {} factorizations, {:.1} s in the finite elements)",
            m.describe(),
            st.sweeps,
            st.failed_sweeps,
            st.cached,
            st.points,
            st.cold_restarts,
            st.newton_iterations,
            st.factorizations,
            st.time.as_secs_f64()
        );
        if std::env::var_os("ANGUILLA_FEM_LOG").is_some() && !stderr_is_terminal() {
            eprintln!("{line}");
        } else {
            log_line(&line);
        }
    }
    let mut report = report_json(&d, &experiment, provenance(args.seed));
    if let Some(m) = &fem {
        // What `predict` rebuilds the model from.
        report["bending_model"] = serde_json::to_value(m.options()).map_err(|e| e.to_string())?;
    }
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    out.write("report.json", format!("{text}\n")).map_err(|e| e.message)?;
    out.write("report.md", report_markdown(&d, &experiment)).map_err(|e| e.message)?;
    write_plots(&d, &experiment, &mut |name, contents| out.write(name, contents).map_err(|e| e.message))?;
    out.commit().map_err(|e| e.message)?;
    print_line(&json!({"verdict": report["verdict"], "cause": report["cause"], "gain": report["gain"]}).to_string())
        .map_err(|e| e.message)
}
