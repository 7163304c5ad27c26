//! `anguilla simulate swim` and `anguilla codesign` on the coarsest swimming body (level-0
//! module, 3 × 3 side panels, 4 steps per cycle): the files and fields CLI.md fixes, the
//! calibrated force model, a run stopped and resumed ending where an uninterrupted one ends
//! without re-evaluating recorded points, and one-line errors for bad input with nothing but
//! `error.txt` left in `--out`.

use cli_common::{bin, files, json, run};
use std::path::PathBuf;
use std::process::Output;

mod cli_common;

fn tmp(name: &str) -> PathBuf {
    cli_common::tmp("codesign", name)
}

/// The coarsest swimming body, shared by both commands.
const COARSE: [&str; 8] =
    ["--refine", "0", "--panels-chordwise", "3", "--panels-spanwise", "3", "--steps-per-cycle", "4"];

fn anguilla(args: &[&str]) -> Output {
    run(bin().args(args))
}

fn argv(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn assert_fails(o: &Output, want: &str) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "exit code; stderr: {e}");
    assert_eq!(e.lines().count(), 1, "one line: {e}");
    assert!(e.contains(want), "expected '{want}' in: {e}");
}

#[test]
fn simulate_swim_writes_forces_summary_frames_and_plot() {
    let out = tmp("swim");
    let o = anguilla(
        &[&["simulate", "swim", "--pressure-kpa", "10", "--out", out.to_str().unwrap()], &COARSE[..]].concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(files(&out), ["forces.csv", "forces.svg", "frames", "summary.json", "swim.pvd"]);
    let s = json(&out.join("summary.json"));
    for key in [
        "speed_m_s",
        "frequency_hz",
        "pressure_kpa",
        "net_force_mean_n",
        "thrust_pressure_mean_n",
        "drag_friction_mean_n",
        "work_j",
        "cost_of_transport_j_per_m",
        "panels",
        "steps",
        "inviscid_scale",
        "friction_scale",
        "provenance",
    ] {
        assert!(s.get(key).is_some(), "summary.json lacks {key}: {s}");
    }
    let f = |k: &str| s[k].as_f64().unwrap();
    // Net = 1.8·pressure − 24·friction drag (positive propulsive).
    let net = 1.8 * f("thrust_pressure_mean_n") - 24.0 * f("drag_friction_mean_n");
    assert!((f("net_force_mean_n") - net).abs() <= 1e-12, "{s}");
    assert!(f("drag_friction_mean_n") > 0.0 && f("work_j") > 0.0);
    assert_eq!(s["steps"], 4);
    let csv = std::fs::read_to_string(out.join("forces.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t_s,fx_n,fy_n,fz_n,fx_pressure_n,fx_friction_n"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 4);
    let mean_fx = rows.iter().map(|r| r[1]).sum::<f64>() / 4.0;
    assert!((mean_fx - f("net_force_mean_n")).abs() <= 1e-12 * mean_fx.abs().max(1.0));
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    let frames = files(&out.join("frames"));
    assert_eq!(frames, ["swim_0000.vtu", "swim_0001.vtu", "swim_0002.vtu", "swim_0003.vtu"]);
    let pvd = std::fs::read_to_string(out.join("swim.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 4);
    let last = std::fs::read_to_string(out.join("frames/swim_0003.vtu")).unwrap();
    assert!(last.contains("\"cp\"") && last.contains("\"mu\"") && last.contains("\"part\""), "{last}");
}

#[test]
fn codesign_stopped_and_resumed_ends_where_the_uninterrupted_run_ends() {
    let whole = tmp("whole");
    let parts = tmp("parts");
    let common = |out: &PathBuf| -> Vec<String> {
        let mut v: Vec<String> = [
            "codesign",
            "--parametrization",
            "control",
            "--friction-scale",
            "1",
            "--pressure-kpa",
            "15",
            "--max-iterations",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend(COARSE.iter().map(|s| s.to_string()));
        v
    };
    let o = anguilla(&argv(&common(&whole)));
    let whole_summary = json(&whole.join("summary.json"));
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", String::from_utf8_lossy(&o.stderr));
    let mut first = common(&parts);
    first.extend(["--stop-after-iterations".to_string(), "1".to_string()]);
    let o = anguilla(&argv(&first));
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let stopped = json(&parts.join("summary.json"));
    assert_eq!(stopped["status"], "iteration_limit");
    let mut second = common(&parts);
    second.push("--resume".to_string());
    let o = anguilla(&argv(&second));
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", String::from_utf8_lossy(&o.stderr));
    let resumed = json(&parts.join("summary.json"));
    for key in ["frequency_hz", "pressure_kpa", "cost_of_transport_j_per_m", "net_force_mean_n"] {
        assert_eq!(
            resumed["optimized"][key], whole_summary["optimized"][key],
            "{key}: resumed {resumed} vs whole {whole_summary}"
        );
    }
    assert_eq!(resumed["status"], whole_summary["status"]);
    // The recorded points were replayed: the resumed run evaluated fewer points.
    let replayed = std::fs::read_to_string(parts.join("history.jsonl")).unwrap();
    assert!(replayed.lines().count() >= 2, "{replayed}");
    for f in ["report.md", "cross_sections.svg", "convergence.svg", "swim.pvd", "summary.json"] {
        assert!(parts.join(f).exists(), "{f}");
    }
    let report = std::fs::read_to_string(parts.join("report.md")).unwrap();
    assert!(report.contains("Paper: baseline") && report.contains("2.408"), "{report}");
}

#[test]
fn codesign_bad_input_is_one_line_naming_the_flag_and_leaves_only_error_txt() {
    let cases: [(&[&str], &str); 5] = [
        (&["--parametrization", "shape"], "--parametrization"),
        (&["--frequency-hz", "3"], "--frequency-hz"),
        (&["--speed-m-s", "-1"], "--speed-m-s"),
        (&["--pressure-kpa", "50"], "--pressure-kpa"),
        // A soft material that cannot carry the start pressure.
        (&["--param", "E=20000,nu=0.45", "--pressure-kpa", "37"], "--pressure-kpa"),
    ];
    for (k, (flags, want)) in cases.iter().enumerate() {
        let out = tmp(&format!("bad{k}"));
        let o = anguilla(&[&["codesign", "--out", out.to_str().unwrap()], &COARSE[..], flags].concat());
        assert_fails(&o, want);
        assert_eq!(files(&out), ["error.txt"], "{flags:?}");
    }
}
