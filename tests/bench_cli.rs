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
fn missing_benchmarks_say_so() {
    let out = anguilla(&["bench", "b5"]);
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "{\"bench\":\"B5\",\"status\":\"not_available\",\"reason\":\"the fluid model does not exist yet\"}\n"
    );
}

#[test]
fn bad_names_are_usage_errors_and_bad_sizes_errors() {
    assert_eq!(anguilla(&["bench", "B7"]).status.code(), Some(2));
    let out = anguilla(&["bench", "B0", "--size", "0"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr, "error: B0: --size: B0 takes the number of elements per value (a positive integer), got '0'\n");
}
