//! Reports of a discovery: `report.json` (the schema of `CLI.md`, plus the model states that
//! [`predict_rows`] rebuilds), `report.md` in sentences, and SVG plots of the data with the
//! baseline and extended fits and of the residuals against each variable.
//!
//! Errors and parameters in reports are in the unit of the file's response column (`kpa`,
//! `deg`, …), named by `response_unit`; moduli in Pa.

use super::bending::BendingModel;
use super::discover::{Candidate, Discovery};
use super::error::AssimilationError;
use super::experiment::{Experiment, ExperimentKind};
use super::fit::Fit;
use super::model::{ModelSpec, response_for};
use super::plot::{PALETTE, Series, Style, svg};
use serde_json::{Map, Value, json};
use std::sync::Arc;

fn params_json(spec: &ModelSpec, z: &[f64]) -> Value {
    let mut m = Map::new();
    for (k, v) in spec.physical(z) {
        m.insert(k, if v.is_finite() { json!(v) } else { Value::Null });
    }
    for (p, v) in spec.params().iter().zip(z).skip(1) {
        m.insert(p.name.to_string(), json!(v));
    }
    Value::Object(m)
}

fn model_state(fit: &Fit) -> Value {
    json!({"spec": fit.spec, "z": fit.z})
}

fn ci_json(fit: &Fit) -> Value {
    let Some(spec) = &fit.spec else { return Value::Null };
    let Some(se) = fit.std_errors() else { return json!({}) };
    let mut m = Map::new();
    for (k, p) in spec.params().iter().enumerate() {
        let (a, b) = (fit.z[k] - 1.96 * se[k], fit.z[k] + 1.96 * se[k]);
        if k == 0 {
            m.insert("E".into(), json!([a.exp(), b.exp()]));
        } else {
            m.insert(p.name.into(), json!([a.max(p.lower), b.min(p.upper)]));
        }
    }
    if let Some((_, at)) = spec.part(|e| e == super::extension::Extension::Gent) {
        let (a, b) = (fit.z[at] - 1.96 * se[at], fit.z[at] + 1.96 * se[at]);
        m.insert("Jm".into(), json!([1.0 / b, if a > 0.0 { json!(1.0 / a) } else { Value::Null }]));
    }
    Value::Object(m)
}

/// The training-RMSE reduction each cause of a candidate accounts for, in the response's unit.
fn contributions_json(c: &Candidate, unit_si: f64) -> Value {
    let mut m = Map::new();
    for (e, r) in &c.contributions {
        m.insert(e.name().into(), json!(r / unit_si));
    }
    Value::Object(m)
}

/// `report.json` of a discovery (`provenance` as given).
pub fn report_json(d: &Discovery, e: &Experiment, provenance: Value) -> Value {
    let u = e.response_unit.to_si;
    let b = &d.baseline;
    let bspec = b.spec.as_ref().expect("baseline spec");
    let cand = |c: &Candidate| {
        let spec = c.fit.spec.as_ref().expect("candidate spec");
        json!({
            "name": c.name(),
            "causes": c.causes().iter().map(|e| e.name()).collect::<Vec<_>>(),
            "contributions": contributions_json(c, u),
            "nested_in": c.nested_in.map(|(e, d)| json!({"name": e.name(), "delta_aicc": d})),
            "delta_aicc": c.delta_aicc,
            "cv_rmse": c.cv_rmse / u,
            "params": params_json(spec, &c.fit.z),
            "rmse_train": c.fit.rmse(&d.y, &d.train) / u,
            "lr": c.lr,
            "p_value": c.p_value,
            "p_adjusted": c.p_adjusted,
            "reference": c.reference,
            "post_check_failures": c.post_check_failures,
            "model_state": model_state(&c.fit),
        })
    };
    let extended = d.extended.map(|i| {
        let c = &d.candidates[i];
        json!({
            "model": c.name(),
            "contributions": contributions_json(c, u),
            "params": params_json(c.fit.spec.as_ref().expect("spec"), &c.fit.z),
            "ci95": ci_json(&c.fit),
            "rmse_train": c.fit.rmse(&d.y, &d.train) / u,
            "rmse_heldout": c.fit.rmse(&d.y, &d.heldout) / u,
            "model_state": model_state(&c.fit),
        })
    });
    let base_ho = b.rmse(&d.y, &d.heldout);
    let gain = d.extended.map_or(0.0, |i| 1.0 - d.candidates[i].fit.rmse(&d.y, &d.heldout) / base_ho);
    let diagnostics: Vec<Value> = d
        .diagnostics
        .iter()
        .map(|g| json!({"test": g.test, "ordering": g.ordering, "statistic": g.statistic, "p_value": g.p_value, "p_adjusted": g.p_adjusted, "in_family": g.in_family}))
        .collect();
    json!({
        "experiment": e.kind.name(),
        "response_unit": e.response_unit.unit,
        "n_rows": e.n_rows(),
        "n_train": d.train.len(),
        "n_heldout": d.heldout.len(),
        "noise_sd": d.noise_sd.map(|s| s / u),
        "baseline": {
            "model": "neo_hookean",
            "params": params_json(bspec, &b.z),
            "ci95": ci_json(b),
            "rmse_train": b.rmse(&d.y, &d.train) / u,
            "rmse_heldout": base_ho / u,
            "cv_rmse": d.baseline_cv_rmse / u,
            "model_state": model_state(b),
        },
        "diagnostics": diagnostics,
        "scores": d.scores,
        "skipped": d.skipped.iter().map(|(e, why)| json!({"name": e.name(), "reason": why})).collect::<Vec<_>>(),
        "candidates": d.candidates.iter().map(cand).collect::<Vec<_>>(),
        "verdict": d.verdict.name(),
        "cause": d.cause.iter().map(|c| c.name()).collect::<Vec<_>>(),
        "extended": extended,
        "gain": gain,
        "notes": d.notes,
        "provenance": provenance,
    })
}

/// Predictions (in the response's file unit) of the report's extended model — or its baseline
/// (`which = Some("baseline")`), or a named candidate — at the rows of `experiment`.
///
/// # Errors
/// A report without the requested model, a model state that does not parse, or a row the model
/// cannot be evaluated at.
pub fn predict_rows(
    report: &Value,
    experiment: &Experiment,
    which: Option<&str>,
    bending: Option<&Arc<dyn BendingModel>>,
) -> Result<Vec<f64>, AssimilationError> {
    let bad = |m: String| AssimilationError::InvalidOption { option: "--report".into(), message: m };
    let Some(kind) = report["experiment"].as_str() else {
        return Err(bad("no \"experiment\" field: not a report.json written by `anguilla discover`".into()));
    };
    if kind != experiment.kind.name() {
        return Err(bad(format!("the report is for a {kind} experiment, the data are {}", experiment.kind.name())));
    }
    let (section, what) = match which {
        None => match &report["extended"] {
            Value::Null => (&report["baseline"], "baseline".to_string()),
            ext => (ext, "extended".to_string()),
        },
        Some("baseline") => (&report["baseline"], "baseline".to_string()),
        Some(name) => report["candidates"]
            .as_array()
            .and_then(|a| a.iter().find(|c| c["name"] == name))
            .map(|c| (c, format!("candidate '{name}'")))
            .ok_or_else(|| bad(format!("the report has no candidate '{name}'")))?,
    };
    let state = &section["model_state"];
    if state.is_null() {
        return Err(bad(format!("the {what} has no model_state")));
    }
    let spec: ModelSpec =
        serde_json::from_value(state["spec"].clone()).map_err(|e| bad(format!("{what}: model_state: {e}")))?;
    let z: Vec<f64> =
        serde_json::from_value(state["z"].clone()).map_err(|e| bad(format!("{what}: model_state: {e}")))?;
    if z.len() != spec.n_params() {
        return Err(bad(format!("{what}: model_state: parameter count does not match the model")));
    }
    // What predict evaluates is model_state; a report whose readable model or params say
    // otherwise (edited by hand) is refused rather than silently ignored.
    let model_name = spec.name();
    let shown_name = section.get("model").or_else(|| section.get("name")).and_then(Value::as_str);
    if shown_name.is_some_and(|n| n != model_name) {
        return Err(bad(format!(
            "the {what}'s model is '{}' but its model_state is '{model_name}' (edit model_state, not the readable fields)",
            shown_name.unwrap_or_default()
        )));
    }
    if let Some(shown) = section.get("params")
        && *shown != params_json(&spec, &z)
    {
        return Err(bad(format!(
            "the {what}'s params differ from its model_state (edit model_state, not the readable fields): {shown} vs {}",
            params_json(&spec, &z)
        )));
    }
    let name = spec.name();
    let resp = response_for(spec, experiment, bending).map_err(|f| row_err(experiment, &name, f))?;
    let mut y = vec![0.0; resp.n_rows()];
    resp.evaluate(&z, &mut y, None).map_err(|f| row_err(experiment, &name, f))?;
    let u = experiment.response_unit.to_si;
    Ok(y.into_iter().map(|v| v / u).collect())
}

fn row_err(e: &Experiment, model: &str, f: super::model::RowFailure) -> AssimilationError {
    AssimilationError::Row {
        file: e.file.clone(),
        line: e.rows.get(f.row).map_or(0, |r| r.line),
        model: model.into(),
        message: f.message,
    }
}

fn fmt(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (0.01..1e4).contains(&a) {
        format!("{v:.3}").trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.3e}")
    }
}

fn x_label(e: &Experiment) -> (&'static str, f64) {
    match e.kind {
        ExperimentKind::Coupon => ("stretch", 1.0),
        ExperimentKind::Bending => ("pressure (kPa)", 1e-3),
    }
}

/// `report.md`: what the baseline gets wrong, what explains it, and the gain, in sentences.
pub fn report_markdown(d: &Discovery, e: &Experiment) -> String {
    let u = e.response_unit.to_si;
    let unit = match e.response_unit.unit.as_str() {
        "deg" => "°".to_string(),
        "pa" => " Pa".into(),
        "kpa" => " kPa".into(),
        "mpa" => " MPa".into(),
        "psi" => " psi".into(),
        other => format!(" {other}"),
    };
    let b = &d.baseline;
    let mut s = String::new();
    s.push_str(&format!("# Discrepancy discovery: {}\n\n", e.file));
    s.push_str(&format!(
        "{} {} experiment rows; every 4th row ({} rows) is held out and used only for the held-out errors below.\n\n",
        e.n_rows(),
        e.kind.name(),
        d.heldout.len()
    ));
    let e_pa = b.z[0].exp();
    s.push_str(&format!(
        "**Baseline.** The neo-Hookean model fitted with E = {} MPa leaves an RMSE of {}{unit} on the training rows and {}{unit} on the held-out rows",
        fmt(e_pa / 1e6),
        fmt(b.rmse(&d.y, &d.train) / u),
        fmt(b.rmse(&d.y, &d.heldout) / u)
    ));
    if let Some(sd) = d.noise_sd {
        s.push_str(&format!(" (the stated noise level is {}{unit})", fmt(sd / u)));
    }
    s.push_str(".\n\n");
    // Where the baseline misfits: the largest training residuals in the top and bottom fifths.
    let (xl, xs) = x_label(e);
    let mut idx = d.train.clone();
    idx.sort_by(|&a, &b| e.rows[a].x.total_cmp(&e.rows[b].x));
    let top = &idx[idx.len() * 4 / 5..];
    let r_top: Vec<f64> = top.iter().map(|&i| d.y[i] - b.predictions[i]).collect();
    let mean_top = r_top.iter().sum::<f64>() / r_top.len().max(1) as f64;
    let worst = r_top.iter().cloned().fold(0.0_f64, |a, v| if v.abs() > a.abs() { v } else { a });
    let what = match (e.kind, mean_top < 0.0) {
        (ExperimentKind::Bending, true) => "over-bends",
        (ExperimentKind::Bending, false) => "under-bends",
        (ExperimentKind::Coupon, true) => "over-predicts the stress",
        (ExperimentKind::Coupon, false) => "under-predicts the stress",
    };
    if let Some(&first) = top.first() {
        s.push_str(&format!(
            "Above {xl} {} the neo-Hookean model {what} by {} on average and by up to {}{unit}.\n\n",
            fmt(e.rows[first].x * xs),
            format_args!("{}{unit}", fmt(mean_top.abs() / u)),
            fmt(worst.abs() / u)
        ));
    }
    let rejected: Vec<String> = d
        .diagnostics
        .iter()
        .filter(|g| g.in_family && g.p_adjusted < 0.01)
        .map(|g| format!("{} along {} (adjusted p = {:.1e})", g.test, g.ordering, g.p_adjusted))
        .collect();
    if rejected.is_empty() {
        s.push_str("**Diagnostics.** No residual diagnostic rejects the baseline at the 1% family level.\n\n");
    } else {
        s.push_str(&format!("**Diagnostics.** The residuals show structure: {}.\n\n", rejected.join("; ")));
    }
    s.push_str("**Candidates** (refitted; ΔAICc against the baseline, negative is better):\n\n| extension | ΔAICc | CV RMSE | adjusted p | post-checks |\n|---|---|---|---|---|\n");
    for c in &d.candidates {
        s.push_str(&format!(
            "| {} | {} | {}{unit} | {:.1e} | {} |\n",
            c.name(),
            fmt(c.delta_aicc),
            fmt(c.cv_rmse / u),
            c.p_adjusted,
            if c.post_check_failures.is_empty() { "pass".to_string() } else { c.post_check_failures.join("; ") }
        ));
    }
    for (x, why) in &d.skipped {
        s.push_str(&format!("\n`{x}` was not screened: {why}."));
    }
    s.push_str("\n\n**Verdict: ");
    s.push_str(d.verdict.name());
    s.push_str(".** ");
    if let Some(i) = d.extended {
        let c = &d.candidates[i];
        let spec = c.fit.spec.as_ref().expect("spec");
        let params: Vec<String> = spec.physical(&c.fit.z).iter().map(|(k, v)| format!("{k} = {}", fmt(*v))).collect();
        let ho_b = b.rmse(&d.y, &d.heldout);
        let ho_e = c.fit.rmse(&d.y, &d.heldout);
        let what = match c.second {
            None => describe(c.extension).to_string(),
            Some(b) => {
                let d = describe(b);
                format!("{} together with {}{}", describe(c.extension), d[..1].to_lowercase(), &d[1..])
            }
        };
        let verb = if c.second.is_some() { "explain" } else { "explains" };
        s.push_str(&format!(
            "{what} {verb} it ({}); held-out RMSE falls from {}{unit} to {}{unit} (gain {:.1}%).",
            params.join(", "),
            fmt(ho_b / u),
            fmt(ho_e / u),
            100.0 * (1.0 - ho_e / ho_b)
        ));
        if c.second.is_some() {
            let shares: Vec<String> =
                c.contributions.iter().map(|(e, r)| format!("{e} {}{unit}", fmt(r / u))).collect();
            s.push_str(&format!(
                " Of the training RMSE the baseline leaves, each cause removes (split symmetrically over the order of adding them): {}.",
                shares.join(", ")
            ));
        }
    }
    for n in &d.notes {
        s.push_str(&format!(" {}{}.", n[..1].to_uppercase(), &n[1..]));
    }
    s.push_str("\n\nPlots: `fit.svg` (data, baseline and extended fits), `residuals_*.svg` (residuals against each variable).\n");
    s
}

fn describe(e: super::extension::Extension) -> &'static str {
    use super::extension::Extension::*;
    match e {
        Gent => "Strain stiffening (Gent)",
        Yeoh => "A Yeoh law (softening then stiffening)",
        Ogden => "A one-term Ogden law",
        MooneyRivlin => "A second-invariant term (Mooney–Rivlin)",
        Mullins => "Softening on reloading (Ogden–Roxburgh Mullins effect)",
        Viscoelastic => "Viscoelastic relaxation (one Prony term)",
        Deadband => "A pressure dead-band",
        AngleBias => "An angle gain and offset of the measurement",
        PressureBias => "A pressure-sensor gain and offset",
    }
}

/// Writes `fit.svg` and `residuals_<variable>.svg` into `dir` (through `write`, which writes a
/// file atomically).
///
/// # Errors
/// The writer's error.
pub fn write_plots(
    d: &Discovery,
    e: &Experiment,
    write: &mut dyn FnMut(&str, &str) -> Result<(), String>,
) -> Result<(), String> {
    let u = e.response_unit.to_si;
    let (xl, xs) = x_label(e);
    let yl = format!("{} ({})", e.response_unit.column, e.response_unit.unit);
    let ext = d.extended.map(|i| &d.candidates[i]);
    let mut series = Vec::new();
    let mut strata: Vec<String> = e
        .rows
        .iter()
        .map(|r| format!("{}{}", r.mode.map_or("", |m| m.name()), r.design.clone().unwrap_or_default()))
        .collect();
    strata.sort();
    strata.dedup();
    for (k, st) in strata.iter().enumerate() {
        let idx: Vec<usize> = (0..e.n_rows())
            .filter(|&i| {
                &format!("{}{}", e.rows[i].mode.map_or("", |m| m.name()), e.rows[i].design.clone().unwrap_or_default())
                    == st
            })
            .collect();
        let label = if st.is_empty() { "data".to_string() } else { st.clone() };
        series.push(Series {
            name: label,
            points: idx.iter().map(|&i| (e.rows[i].x * xs, d.y[i] / u)).collect(),
            style: Style::Points,
            color: PALETTE[k % 2 * 3],
        });
        let mut sorted = idx.clone();
        sorted.sort_by(|&a, &b| e.rows[a].x.total_cmp(&e.rows[b].x).then(a.cmp(&b)));
        if e.has_unloading() {
            sorted = idx.clone();
        }
        series.push(Series {
            name: format!("{} baseline", if st.is_empty() { "" } else { st }),
            points: sorted.iter().map(|&i| (e.rows[i].x * xs, d.baseline.predictions[i] / u)).collect(),
            style: Style::Line,
            color: PALETTE[1],
        });
        if let Some(c) = ext {
            series.push(Series {
                name: format!("{} {}", if st.is_empty() { "" } else { st }, c.name()),
                points: sorted.iter().map(|&i| (e.rows[i].x * xs, c.fit.predictions[i] / u)).collect(),
                style: Style::Line,
                color: PALETTE[2],
            });
        }
    }
    write("fit.svg", &svg(&format!("{}: data and fits", e.file), xl, &yl, &series, false))?;
    let mut vars: Vec<(&str, String, Vec<f64>)> = vec![
        ("x", xl.to_string(), e.rows.iter().map(|r| r.x * xs).collect()),
        (
            "predicted",
            format!("baseline prediction ({})", e.response_unit.unit),
            d.baseline.predictions.iter().map(|p| p / u).collect(),
        ),
        ("order", "row (file order)".into(), (0..e.n_rows()).map(|i| i as f64).collect()),
    ];
    if e.has_cycle {
        vars.push(("cycle", "cycle".into(), e.rows.iter().map(|r| r.cycle.unwrap_or(0.0)).collect()));
    }
    if e.has_time {
        vars.push(("time", "time (s)".into(), e.rows.iter().map(|r| r.time_s.unwrap_or(0.0)).collect()));
    }
    for (file, label, xv) in vars {
        let mut s = vec![Series {
            name: "baseline residual".into(),
            points: d.train.iter().map(|&i| (xv[i], (d.y[i] - d.baseline.predictions[i]) / u)).collect(),
            style: Style::Points,
            color: PALETTE[1],
        }];
        if let Some(c) = ext {
            s.push(Series {
                name: format!("{} residual", c.name()),
                points: d.train.iter().map(|&i| (xv[i], (d.y[i] - c.fit.predictions[i]) / u)).collect(),
                style: Style::Points,
                color: PALETTE[2],
            });
        }
        let name =
            if file == "x" { if e.kind == ExperimentKind::Coupon { "stretch" } else { "pressure" } } else { file };
        write(
            &format!("residuals_{name}.svg"),
            &svg(
                &format!("residuals against {label}"),
                &label,
                &format!("residual ({})", e.response_unit.unit),
                &s,
                true,
            ),
        )?;
    }
    Ok(())
}

/// `fit.svg` of a calibration: the data and the calibrated law against the explanatory
/// variable, one colour per coupon mode.
pub fn calibration_plot(e: &Experiment, c: &super::calibrate::Calibration) -> String {
    let u = e.response_unit.to_si;
    let (xl, xs) = x_label(e);
    let y = e.responses().unwrap_or_else(|_| vec![f64::NAN; e.n_rows()]);
    let mut modes: Vec<String> =
        e.rows.iter().map(|r| r.mode.map_or(String::new(), |m| m.name().to_string())).collect();
    modes.sort();
    modes.dedup();
    let mut series = Vec::new();
    for (k, m) in modes.iter().enumerate() {
        let idx: Vec<usize> =
            (0..e.n_rows()).filter(|&i| e.rows[i].mode.map_or(String::new(), |x| x.name().to_string()) == *m).collect();
        series.push(Series {
            name: format!("{m} data"),
            points: idx.iter().map(|&i| (e.rows[i].x * xs, y[i] / u)).collect(),
            style: Style::Points,
            color: PALETTE[(2 * k) % 6],
        });
        series.push(Series {
            name: format!("{m} {}", c.material),
            points: idx.iter().map(|&i| (e.rows[i].x * xs, c.predictions[i] / u)).collect(),
            style: Style::Line,
            color: PALETTE[(2 * k + 1) % 6],
        });
    }
    svg(
        &format!("{}: {} calibration", e.file, c.material),
        xl,
        &format!("{} ({})", e.response_unit.column, e.response_unit.unit),
        &series,
        false,
    )
}
