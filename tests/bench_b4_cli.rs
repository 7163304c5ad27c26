//! `anguilla bench B4` prints one JSON line per Hock–Schittkowski problem with the fields
//! BENCHMARKS.md fixes.

use serde_json::Value;
use std::process::Command;

#[test]
fn bench_b4_prints_twelve_converged_lines() {
    let out = Command::new(env!("CARGO_BIN_EXE_anguilla")).args(["bench", "B4"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 12);
    for l in &lines {
        for key in ["bench", "problem", "f", "fstar", "n_fev", "n_gev", "iterations", "converged"] {
            assert!(l.get(key).is_some(), "{l} has no {key}");
        }
        assert_eq!(l["bench"], "B4");
        assert_eq!(l["converged"], true, "{l}");
    }
    assert_eq!(lines[10]["problem"], "hs071");
}
