//! `anguilla discover DATA.csv --out DIR [--noise-sd V] [--seed N]`: baseline fit, residual
//! diagnostics, score tests, refits and selection of the extension library; writes
//! `report.json`, `report.md` and SVG plots.

use super::measured::{OutDir, leave_only_error, provenance, read_data};
use super::{CliError, print_line};
use anguilla::models::assimilation::{DiscoverOptions, discover, report_json, report_markdown, write_plots};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `anguilla discover`.
#[derive(Debug, Args)]
#[command(after_long_help = HELP)]
pub struct DiscoverArgs {
    /// Measured data (CSV with the columns of CLI.md).
    #[arg(value_name = "DATA.csv")]
    pub data: PathBuf,
    /// Output directory: report.json, report.md, fit.svg, residuals_*.svg (on error only
    /// error.txt).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The baseline law (only neo_hookean, the paper's).
    #[arg(long, value_name = "NAME", default_value = "neo_hookean")]
    pub baseline: String,
    /// Noise standard deviation, in the unit of the data's response column.
    #[arg(long, value_name = "V")]
    pub noise_sd: Option<f64>,
    /// Design definitions for bending data (TOML).
    #[arg(long, value_name = "F")]
    pub designs: Option<PathBuf>,
    /// Seed of the parametric bootstrap.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Model coupons as compressible instead of incompressible.
    #[arg(long)]
    pub compressible: bool,
    /// Poisson ratio of the soft material (held fixed).
    #[arg(long, value_name = "NU", default_value_t = 0.499)]
    pub nu: f64,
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
Each candidate carries a model_state that `anguilla predict --candidate NAME` evaluates.";

/// Runs the command.
///
/// # Errors
/// Exit code 1 for bad data or options, leaving only `error.txt` in `--out`.
pub fn run(args: DiscoverArgs) -> Result<(), CliError> {
    execute(&args).map_err(|message| {
        leave_only_error(&args.out, &message, &["report.json", "report.md", "fit.svg"]);
        CliError::error(message)
    })
}

fn execute(args: &DiscoverArgs) -> Result<(), String> {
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
    if experiment.kind == anguilla::models::assimilation::ExperimentKind::Bending {
        return Err(format!(
            "{}: bending experiments need the module's finite-element bending model, which this build does not provide yet",
            experiment.file
        ));
    }
    if args.designs.is_some() {
        return Err("--designs: applies to bending experiments only".into());
    }
    let options = DiscoverOptions {
        noise_sd: args.noise_sd.map(|s| s * experiment.response_unit.to_si),
        nu: args.nu,
        incompressible: !args.compressible,
        seed: args.seed,
        ..DiscoverOptions::default()
    };
    let d = discover(&experiment, None, &options).map_err(|e| e.to_string())?;
    let report = report_json(&d, &experiment, provenance(args.seed));
    let mut out = OutDir::create(&args.out)?;
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    out.write("report.json", &format!("{text}\n"))?;
    out.write("report.md", &report_markdown(&d, &experiment))?;
    write_plots(&d, &experiment, &mut |name, contents| out.write(name, contents))?;
    print_line(&json!({"verdict": report["verdict"], "cause": report["cause"], "gain": report["gain"]}).to_string())
        .map_err(|e| e.message)
}
