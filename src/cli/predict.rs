//! `anguilla predict --report DIR/report.json DATA.csv`: evaluates the report's extended model
//! (or its baseline, or one candidate) at the rows of DATA.csv and prints the CSV with a
//! `predicted` column appended.

use super::measured::{read_data, report_model};
use super::{CliError, print_line};
use anguilla::models::assimilation::predict_rows;
use anguilla::models::io::read_csv_records;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `anguilla predict`.
#[derive(Debug, Args)]
#[command(after_long_help = HELP)]
pub struct PredictArgs {
    /// The report written by `anguilla discover`.
    #[arg(long, value_name = "DIR/report.json")]
    pub report: PathBuf,
    /// Rows to predict at (CSV with the columns of CLI.md; the response column may be absent).
    #[arg(value_name = "DATA.csv")]
    pub data: PathBuf,
    /// Evaluate the baseline instead of the extended model.
    #[arg(long, conflicts_with = "candidate")]
    pub baseline: bool,
    /// Evaluate this refitted candidate of the report instead.
    #[arg(long, value_name = "NAME")]
    pub candidate: Option<String>,
    /// `--threads`.
    #[command(flatten)]
    pub common: super::run_dir::CommonArgs,
}

const HELP: &str = "\
Prints DATA.csv's header and rows (comments and blank lines dropped) with a `predicted` column
appended, in the unit of the file's response column (Pa or deg when the file has none). Models
with a load history (mullins, viscoelastic) follow the rows in file order, as discover does.
With a verdict of none the report has no extended model and the baseline is evaluated.
Bending reports are evaluated through the module finite-element model recorded in their
bending_model (mesh level, chambers, designs).
What is evaluated is the section's model_state; a report whose readable model or params no
longer match it (edited by hand) is refused, naming the section.";

/// Runs the command.
///
/// # Errors
/// Exit code 1 for an unreadable report or data file, or rows the model cannot evaluate.
pub fn run(args: PredictArgs) -> Result<(), CliError> {
    args.common.threads()?;
    let report_text = std::fs::read_to_string(&args.report)
        .map_err(|e| CliError::error(format!("{}: cannot read: {e}", args.report.display())))?;
    let report: serde_json::Value = serde_json::from_str(&report_text)
        .map_err(|e| CliError::error(format!("{}: line {}: {e}", args.report.display(), e.line())))?;
    let experiment = read_data(&args.data).map_err(CliError::error)?;
    let which = if args.baseline { Some("baseline") } else { args.candidate.as_deref() };
    let model = report_model(&report).map_err(|e| CliError::error(format!("{}: {e}", args.report.display())))?;
    let y = predict_rows(&report, &experiment, which, model.as_ref()).map_err(|e| CliError::error(e.to_string()))?;
    let text = std::fs::read_to_string(&args.data).map_err(|e| CliError::error(e.to_string()))?;
    // The rows are echoed as written (quotes kept), one record per line of the input.
    let records =
        read_csv_records(&args.data.display().to_string(), &text).map_err(|e| CliError::error(e.to_string()))?;
    let mut lines = records.iter().map(|r| r.raw.as_str());
    let header = lines.next().unwrap_or_default();
    let mut out = format!("{},predicted", header.trim_end());
    for (line, v) in lines.zip(&y) {
        out.push('\n');
        out.push_str(line.trim_end());
        out.push(',');
        out.push_str(&format!("{v}"));
    }
    print_line(&out)
}
