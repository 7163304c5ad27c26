//! End-to-end tests of `anguilla bench`: the JSON lines of BENCHMARKS.md, allocation counting
//! in the binary, and the records of benchmarks that do not exist yet.

use serde_json::Value;
use std::process::{Command, Output};

fn anguilla(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anguilla")).args(args).output().expect("the binary runs")
}

fn lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect()
}

#[test]
fn b0_prints_its_line_with_zero_allocations_per_run() {
    let out = anguilla(&["bench", "B0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let records = lines(&out);
    assert_eq!(records.len(), 1);
    let r = &records[0];
    assert_eq!(r["bench"], "B0");
    assert_eq!(r["nodes"], 10_000);
    assert!(r["runs"].as_u64().unwrap() > 0);
    assert!(r["ns_per_node"].as_f64().unwrap() > 0.0);
    assert_eq!(r["allocations_per_run"].as_f64(), Some(0.0));
}

#[test]
fn b3_prints_its_line_with_no_factorization_in_the_adjoint() {
    let out = anguilla(&["bench", "b3", "--size", "16"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let records = lines(&out);
    assert_eq!(records.len(), 1);
    let r = &records[0];
    assert_eq!((r["bench"].as_str(), r["problem"].as_str()), (Some("B3"), Some("bratu2d")));
    assert_eq!(r["states"], 256);
    assert_eq!(r["factorizations_in_adjoint"], 0);
    assert!(r["newton_iterations"].as_u64().unwrap() >= 3);
    for field in ["t_solve_s", "t_newton_iteration_s", "t_adjoint_s", "ratio"] {
        assert!(r[field].as_f64().unwrap() > 0.0, "{field}: {r}");
    }
    let (adjoint, fd) = (r["dJ_dlambda"].as_f64().unwrap(), r["dJ_dlambda_fd"].as_f64().unwrap());
    assert!((adjoint - fd).abs() < 1e-6 * fd.abs(), "{adjoint} vs {fd}");
}

#[test]
fn an_unknown_benchmark_is_a_usage_error_naming_the_choices() {
    let out = anguilla(&["bench", "b7"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8(out.stderr).unwrap();
    assert!(e.contains("b7") && e.contains("B0 … B6"), "{e}");
}

#[test]
fn b5_reads_steps_per_cycle_and_cycles() {
    let out = anguilla(&["bench", "B5", "--cycles", "0"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr, "error: B5: --cycles: B5 needs a positive whole number\n");
    let out = anguilla(&["bench", "B5", "--size", "3"]);
    assert_eq!(out.status.code(), Some(1));
    let out = anguilla(&["bench", "B5", "--steps-per-cycle", "1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = String::from_utf8(out.stdout).unwrap();
    let r: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!((r["bench"].as_str(), r["panels"].as_u64(), r["steps"].as_u64()), (Some("B5"), Some(456), Some(1)));
    for field in ["net_force_mean_n", "thrust_pressure_mean_n", "t_forward_s", "t_gradient_s", "gradient_ratio"] {
        assert!(r[field].as_f64().unwrap().is_finite(), "{field}: {r}");
    }
}

#[test]
fn bad_names_are_usage_errors_and_bad_sizes_errors() {
    assert_eq!(anguilla(&["bench", "B7"]).status.code(), Some(2));
    let out = anguilla(&["bench", "B0", "--size", "0"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr, "error: B0: --size: B0 takes the number of elements per value (a positive integer), got '0'\n");
}
