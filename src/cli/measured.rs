//! What `calibrate`, `discover` and `predict` share: reading a data file, provenance, atomic
//! outputs, and leaving only `error.txt` in `--out` after a failure.

use anguilla::models::assimilation::{Experiment, read_experiment};
use anguilla::solvers::write_atomic;
use serde_json::{Value, json};
use std::path::Path;

/// Reads and parses a measured-data CSV (errors name the file, line and column).
pub fn read_data(path: &Path) -> Result<Experiment, String> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
    read_experiment(&name, &text).map_err(|e| e.to_string())
}

/// `{"version", "command", "seed"}`.
pub fn provenance(seed: u64) -> Value {
    let args: Vec<String> = std::env::args().skip(1).collect();
    json!({"version": env!("CARGO_PKG_VERSION"), "command": format!("anguilla {}", args.join(" ")), "seed": seed})
}

/// Creates `out`, then writes files into it atomically, remembering their names.
pub struct OutDir<'a> {
    dir: &'a Path,
    written: Vec<String>,
}

impl<'a> OutDir<'a> {
    /// Creates the directory (and removes an `error.txt` of an earlier failed run).
    pub fn create(dir: &'a Path) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
        let _ = std::fs::remove_file(dir.join("error.txt"));
        Ok(OutDir { dir, written: Vec::new() })
    }

    /// Writes `name` atomically.
    pub fn write(&mut self, name: &str, contents: &str) -> Result<(), String> {
        write_atomic(&self.dir.join(name), contents).map_err(|e| e.to_string())?;
        self.written.push(name.to_string());
        Ok(())
    }
}

/// After an error: removes what this run wrote (and any earlier outputs of the same names) and
/// leaves `error.txt` with the message.
pub fn leave_only_error(dir: &Path, message: &str, names: &[&str]) {
    if std::fs::create_dir_all(dir).is_err() {
        return;
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let ours = names.contains(&name.as_str())
                || (name.starts_with("residuals_") && name.ends_with(".svg"))
                || (name.starts_with('.') && name.ends_with(".tmp"));
            if ours {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    let _ = std::fs::write(dir.join("error.txt"), format!("{message}\n"));
}

/// Parses `KEY=VALUE,…`.
pub fn key_values(flag: &str, text: &str) -> Result<Vec<(String, f64)>, String> {
    text.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|kv| {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("{flag}: '{kv}' is not KEY=VALUE"))?;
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
    /// Module mesh level for bending data (0 is the coarsest).
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub refine: usize,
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
    use anguilla::models::assimilation::{ExperimentKind, FemBending, FemBendingOptions};
    if experiment.kind != ExperimentKind::Bending {
        if args.designs.is_some() {
            return Err("--designs: applies to bending experiments only".into());
        }
        return Ok(None);
    }
    let mut options = FemBendingOptions { refine: args.refine, push_pull: !args.one_chamber, ..Default::default() };
    if let Some(path) = &args.designs {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
        let file: DesignsFile = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].lines().count().max(1));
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
