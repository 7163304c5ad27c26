//! What `calibrate`, `discover` and `predict` share: reading a data file, `KEY=VALUE` lists,
//! and the module model of bending data.

use anguilla::models::assimilation::{Experiment, ExperimentKind, read_experiment};
use serde_json::Value;
use std::path::Path;

/// Reads and parses a measured-data CSV (errors name the file, line and column).
pub fn read_data(path: &Path) -> Result<Experiment, String> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
    read_experiment(&name, &text).map_err(|e| e.to_string())
}

/// Refuses `--compressible` on bending data (the module model has its own kinematics).
pub fn check_compressible(experiment: &Experiment, compressible: bool) -> Result<(), String> {
    if compressible && experiment.kind == ExperimentKind::Bending {
        return Err(format!(
            "--compressible: applies to coupon experiments only ({} holds bending data, modelled by the module's finite elements)",
            experiment.file
        ));
    }
    Ok(())
}

/// Parses `KEY=VALUE,…`.
pub fn key_values(flag: &str, text: &str) -> Result<Vec<(String, f64)>, String> {
    text.split(',')
        .filter(|s| !s.trim().is_empty())
        .enumerate()
        .map(|(i, kv)| {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("{flag}: '{kv}' is not KEY=VALUE"))?;
            if text.split(',').take(i).filter_map(|e| e.split_once('=')).any(|(seen, _)| seen.trim() == k.trim()) {
                return Err(format!("{flag}: {} is given twice", k.trim()));
            }
            let v: f64 =
                v.trim().parse().map_err(|_| format!("{flag}: {}: '{}' is not a number", k.trim(), v.trim()))?;
            if !v.is_finite() {
                return Err(format!("{flag}: {}: value must be finite", k.trim()));
            }
            Ok((k.trim().to_string(), v))
        })
        .collect()
}

/// The module finite-element model of bending experiments (`calibrate`, `discover`).
#[derive(Debug, Clone, clap::Args)]
pub struct ModuleArgs {
    /// Design definitions for bending data (TOML: `[designs.NAME] height_m = …,
    /// width_deltas_m = [...]`; each design moves the module mesh through the geometry model).
    #[arg(long, value_name = "F")]
    pub designs: Option<std::path::PathBuf>,
    /// Module mesh level for bending data (0 is the coarsest) [default: 0].
    #[arg(long, value_name = "K")]
    pub refine: Option<usize>,
    /// Pressurize only the z < 0 chamber instead of the paper's push–pull.
    #[arg(long)]
    pub one_chamber: bool,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignsFile {
    designs: std::collections::BTreeMap<String, anguilla::models::assimilation::BendingDesign>,
}

/// The bending model for `experiment` (`None` for coupon data, where `--designs` is refused);
/// every design the rows name must be defined.
pub fn module_model(
    experiment: &Experiment,
    args: &ModuleArgs,
) -> Result<Option<std::sync::Arc<anguilla::models::assimilation::FemBending>>, String> {
    use anguilla::models::assimilation::{FemBending, FemBendingOptions};
    if experiment.kind != ExperimentKind::Bending {
        let given = [
            ("--designs", args.designs.is_some()),
            ("--refine", args.refine.is_some()),
            ("--one-chamber", args.one_chamber),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
            return Err(format!("{flag}: applies to bending experiments only ({} holds coupon data)", experiment.file));
        }
        return Ok(None);
    }
    let mut options =
        FemBendingOptions { refine: args.refine.unwrap_or(0), push_pull: !args.one_chamber, ..Default::default() };
    if let Some(path) = &args.designs {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
        let file: DesignsFile = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1);
            match line {
                Some(l) => format!("{name}:{l}: {}", e.message()),
                None => format!("{name}: {}", e.message()),
            }
        })?;
        options.designs = file.designs;
    }
    for r in &experiment.rows {
        if let Some(d) = &r.design
            && !options.designs.contains_key(d)
        {
            return Err(format!(
                "{}:{}: column 'design': design '{d}' is not defined ({})",
                experiment.file,
                r.line,
                match &args.designs {
                    Some(p) => format!("{} does not define it", p.display()),
                    None => "give its height with --designs FILE.toml".into(),
                }
            ));
        }
    }
    let model = FemBending::new(options).map_err(|e| match &args.designs {
        Some(p) => format!("{}: {e}", p.display()),
        None => e,
    })?;
    Ok(Some(std::sync::Arc::new(model)))
}

/// The bending model a report was made with (`bending_model` in `report.json`).
pub fn report_model(
    report: &Value,
) -> Result<Option<std::sync::Arc<dyn anguilla::models::assimilation::BendingModel>>, String> {
    use anguilla::models::assimilation::{FemBending, FemBendingOptions};
    if report["experiment"].as_str() != Some("bending") {
        return Ok(None);
    }
    let options: FemBendingOptions = match &report["bending_model"] {
        Value::Null => FemBendingOptions::default(),
        v => serde_json::from_value(v.clone()).map_err(|e| format!("bending_model: {e}"))?,
    };
    Ok(Some(std::sync::Arc::new(FemBending::new(options)?)))
}
