//! JSON records of Levenberg–Marquardt runs: one history line per trial step (with the
//! evaluations since the previous one, for hot starts) and the summary of a fit.

use super::lm::{LmIteration, LmReport};
use crate::optimize::{EvaluationRecord, evaluation_json};
use serde_json::{Map, Value, json};

fn num(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

/// The history line of one trial step (accepted or not). `x` is the parameters by name (as the caller names
/// them); `f` is the residual sum of squares, `optimality` the largest cosine between the
/// residual and a free Jacobian column, `feasibility` 0 (bounds always hold).
pub fn lm_iteration_json(x: Value, it: &LmIteration, evaluations: &[EvaluationRecord], provenance: &Value) -> Value {
    json!({
        "iteration": it.iteration,
        "x": x,
        "f": num(it.rss),
        "optimality": num(it.orthogonality),
        "feasibility": 0.0,
        "step": num(it.step),
        "damping": num(it.damping),
        "gain_ratio": num(it.gain_ratio),
        "accepted": it.accepted,
        "time_s": it.time.as_secs_f64(),
        "n_fev": it.n_fev,
        "n_gev": it.n_jev,
        "evaluations": evaluations.iter().map(evaluation_json).collect::<Vec<_>>(),
        "provenance": provenance,
    })
}

/// The summary of a fit: the fields of an optimization summary (`status`, `x`, `f` = RSS,
/// `optimality`, `feasibility`, `n_fev`, `n_gev` = Jacobian evaluations, `iterations` = trial
/// steps) plus `accepted_steps` and
/// `least_squares`: `rss`, `dof`, `residual_sd`, `stop`, `std_errors` and `covariance` by
/// parameter label (null when not identifiable), `at_bound`, `sensitivities` (‖∂r/∂x_j‖), and
/// `identifiability` (`singular_values`, `poorly_determined`: `[{combination, singular_value}]`).
pub fn lm_summary_json(x: Value, labels: &[String], report: &LmReport, provenance: &Value) -> Value {
    let mut ls = Map::new();
    ls.insert("rss".into(), num(report.rss));
    ls.insert("stop".into(), serde_json::to_value(report.stop).unwrap_or(Value::Null));
    if let Some(st) = &report.statistics {
        ls.insert("dof".into(), json!(st.dof));
        ls.insert("residual_sd".into(), num(st.sigma2.sqrt()));
        let by_label =
            |v: &[f64]| -> Value { Value::Object(labels.iter().zip(v).map(|(l, &x)| (l.clone(), num(x))).collect()) };
        ls.insert("std_errors".into(), st.std_errors.as_deref().map_or(Value::Null, by_label));
        let n = labels.len();
        ls.insert(
            "covariance".into(),
            st.covariance.as_ref().map_or(Value::Null, |c| {
                Value::Object(
                    labels.iter().enumerate().map(|(i, l)| (l.clone(), by_label(&c[i * n..(i + 1) * n]))).collect(),
                )
            }),
        );
        ls.insert(
            "at_bound".into(),
            Value::Object(labels.iter().zip(&st.at_bound).map(|(l, &b)| (l.clone(), json!(b))).collect()),
        );
        ls.insert("sensitivities".into(), by_label(&st.column_norms));
        let free: Vec<&String> = labels.iter().zip(&st.at_bound).filter(|(_, b)| !**b).map(|(l, _)| l).collect();
        let id = &st.identifiability;
        let poorly: Vec<Value> = id
            .poorly_determined
            .iter()
            .map(|&k| {
                let combination: Map<String, Value> =
                    free.iter().zip(&id.directions[k]).map(|(l, &w)| ((*l).clone(), num(w))).collect();
                json!({"combination": combination, "singular_value": num(id.singular_values[k])})
            })
            .collect();
        ls.insert(
            "identifiability".into(),
            json!({
                "singular_values": id.singular_values.iter().map(|&s| num(s)).collect::<Vec<_>>(),
                "poorly_determined": poorly,
                "threshold": id.threshold,
            }),
        );
    }
    json!({
        "status": report.status.as_str(),
        "x": x,
        "f": num(report.rss),
        "optimality": num(report.orthogonality),
        "feasibility": 0.0,
        "n_fev": report.n_fev,
        "n_gev": report.n_jev,
        "iterations": report.iterations,
        "accepted_steps": report.accepted_steps,
        "message": report.message,
        "least_squares": Value::Object(ls),
        "elapsed_s": report.elapsed.as_secs_f64(),
        "provenance": provenance,
    })
}
