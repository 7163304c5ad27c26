//! End-to-end tests of `anguilla optimize`: the Hock–Schittkowski and NIST problem files of
//! tests/data, summaries and histories as CLI.md fixes them, stop and resume (counting
//! evaluations), truncated histories, exit code 3, and bad files (exit 1, only error.txt, the
//! message naming file, line and column).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn anguilla(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anguilla")).args(args).output().expect("the binary runs")
}

fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// A fresh output directory for one test.
fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("anguilla-optimize-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

fn history(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("history.jsonl"))
        .expect("history.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a history line is JSON"))
        .collect()
}

fn run(file: &str, dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["optimize", file, "--out", dir.to_str().unwrap()];
    args.extend(extra);
    anguilla(&args)
}

/// The file names in `dir`, sorted, without the run lock `.anguilla.lock`.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != ".anguilla.lock")
        .collect();
    v.sort();
    v
}

const HS: [(&str, f64); 12] = [
    ("hs001", 0.0),
    ("hs006", 0.0),
    ("hs007", -1.7320508075688772),
    ("hs021", -99.96),
    ("hs028", 0.0),
    ("hs035", 0.1111111111111111),
    ("hs039", -1.0),
    ("hs040", -0.25),
    ("hs046", 0.0),
    ("hs065", 0.9535288567),
    ("hs071", 17.0140173),
    ("hs076", -4.681818181),
];

#[test]
fn hock_schittkowski_files_converge() {
    for (name, fstar) in HS {
        let dir = out_dir(name);
        let out = run(&data(&format!("{name}.toml")), &dir, &[]);
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let s = summary(&dir);
        for key in ["status", "x", "f", "optimality", "feasibility", "n_fev", "n_gev", "iterations", "provenance"] {
            assert!(s.get(key).is_some(), "{name}: summary without {key}");
        }
        for key in ["version", "command", "seed"] {
            assert!(s["provenance"].get(key).is_some(), "{name}: provenance without {key}");
        }
        assert_eq!(s["status"], "converged");
        let f = s["f"].as_f64().unwrap();
        assert!((f - fstar).abs() <= 1e-6 * fstar.abs().max(1.0), "{name}: f = {f}");
        assert!(s["feasibility"].as_f64().unwrap() <= 1e-8);
        // The summary printed on stdout is the file's.
        let printed: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(printed, s);
        let h = history(&dir);
        assert_eq!(h.len() as u64, s["iterations"].as_u64().unwrap() + 1, "{name}: one line per iteration");
        for (k, line) in h.iter().enumerate() {
            assert_eq!(line["iteration"].as_u64(), Some(k as u64));
            for key in ["x", "f", "constraints", "optimality", "feasibility", "step", "merit", "time_s", "provenance"] {
                assert!(line.get(key).is_some(), "{name}: history line without {key}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// NIST StRD certified values: (file stem, parameters, standard deviations, RSS).
const NIST: [(&str, &[f64], &[f64], f64); 4] = [
    ("misra1a", &[2.3894212918E+02, 5.5015643181E-04], &[2.7070075241E+00, 7.2668688436E-06], 1.2455138894E-01),
    (
        "thurber",
        &[
            1.2881396800E+03,
            1.4910792535E+03,
            5.8323836877E+02,
            7.5416644291E+01,
            9.6629502864E-01,
            3.9797285797E-01,
            4.9727297349E-02,
        ],
        &[
            4.6647963344E+00,
            3.9571156086E+01,
            2.8698696102E+01,
            5.5675370270E+00,
            3.1333340687E-02,
            1.4984928198E-02,
            6.5842344623E-03,
        ],
        5.6427082397E+03,
    ),
    (
        "mgh09",
        &[1.9280693458E-01, 1.9128232873E-01, 1.2305650693E-01, 1.3606233068E-01],
        &[1.1435312227E-02, 1.9633220911E-01, 8.0842031232E-02, 9.0025542308E-02],
        3.0750560385E-04,
    ),
    ("boxbod", &[2.1380940889E+02, 5.4723748542E-01], &[1.2354515176E+01, 1.0455993237E-01], 1.1680088766E+03),
];

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn nist_files_reproduce_the_certified_values() {
    for (stem, params, sds, rss) in NIST {
        for start in [1, 2] {
            let name = format!("nist_{stem}_start{start}");
            let dir = out_dir(&name);
            let out = run(&data(&format!("{name}.toml")), &dir, &[]);
            assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
            let s = summary(&dir);
            assert_eq!(s["status"], "converged", "{name}");
            if stem == "boxbod" && start == 1 {
                // The plateau b2 → ∞ (see solvers/tests/nist.rs): b1 = mean(y), RSS = 9771.5,
                // and a b2 sensitivity of ~0.
                assert!((s["f"].as_f64().unwrap() - 9771.5).abs() < 1e-6, "{name}: {s}");
                assert!(s["least_squares"]["sensitivities"]["b2"].as_f64().unwrap() < 1e-30);
                continue;
            }
            let ls = &s["least_squares"];
            assert!(rel(ls["rss"].as_f64().unwrap(), rss) < 5e-7, "{name}: rss {}", ls["rss"]);
            for (j, (&b, &sd)) in params.iter().zip(sds.iter()).enumerate() {
                let key = format!("b{}", j + 1);
                let found = s["x"][&key].as_f64().unwrap();
                assert!(rel(found, b) < 5e-7, "{name}: {key} = {found}, certified {b}");
                let se = ls["std_errors"][&key].as_f64().unwrap();
                assert!(rel(se, sd) < 5e-4, "{name}: sd({key}) = {se}, certified {sd}");
            }
            assert!(ls["identifiability"]["singular_values"].as_array().is_some_and(|v| v.len() == params.len()));
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}

/// Runs `file` uninterrupted, then stopped after `k` iterations and resumed, and checks that
/// the resumed run ends where the uninterrupted one does without re-evaluating any recorded
/// point.
fn stop_and_resume(file: &str, k: usize, tag: &str) {
    let reference_dir = out_dir(&format!("{tag}-reference"));
    let out = run(file, &reference_dir, &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reference = summary(&reference_dir);
    assert!(reference["iterations"].as_u64().unwrap() > k as u64);

    let dir = out_dir(tag);
    let stopped = run(file, &dir, &["--stop-after-iterations", &k.to_string()]);
    assert_eq!(stopped.status.code(), Some(3), "a stopped run has not converged");
    let first = summary(&dir);
    assert_eq!(first["status"], "iteration_limit");
    assert_eq!(first["iterations"].as_u64(), Some(k as u64));
    assert_eq!(history(&dir).len(), k + 1);

    let resumed = run(file, &dir, &["--resume"]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    let last = summary(&dir);
    for key in ["status", "x", "f", "n_fev", "n_gev", "iterations"] {
        assert_eq!(last[key], reference[key], "{tag}: {key} differs from the uninterrupted run");
    }
    // Every evaluation of the stopped run was replayed; only the rest ran on the model.
    if let Some(replayed) = last.get("n_fev_replayed") {
        assert_eq!(replayed, &first["n_fev"]);
        assert_eq!(last["n_gev_replayed"], first["n_gev"]);
    }
    let h = history(&dir);
    assert_eq!(h.len(), history(&reference_dir).len(), "{tag}: no history line lost or doubled");
    let live: usize = h[k + 1..].iter().map(|l| l["evaluations"].as_array().unwrap().len()).sum();
    let fresh = (last["n_fev"].as_u64().unwrap() + last["n_gev"].as_u64().unwrap())
        - (first["n_fev"].as_u64().unwrap() + first["n_gev"].as_u64().unwrap());
    assert_eq!(live as u64, fresh, "{tag}: the resumed run evaluated only what the first run had not");
    // No recorded point is evaluated again: every (kind, x) of the history is distinct.
    let mut seen = std::collections::HashSet::new();
    for line in &h {
        for e in line["evaluations"].as_array().unwrap() {
            assert!(seen.insert((e["kind"].to_string(), e["x"].to_string())), "{tag}: {e} evaluated twice");
        }
    }

    // A history whose last line was cut off mid-write resumes too.
    let text = std::fs::read_to_string(dir.join("history.jsonl")).unwrap();
    let cut = text.trim_end().rfind('\n').unwrap() + 25;
    std::fs::write(dir.join("history.jsonl"), &text[..cut]).unwrap();
    let again = run(file, &dir, &["--resume"]);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    let s = summary(&dir);
    for key in ["status", "x", "f", "n_fev", "n_gev", "iterations"] {
        assert_eq!(s[key], reference[key], "{tag}: {key} after a truncated history");
    }
    assert_eq!(history(&dir).len(), h.len());
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&reference_dir).unwrap();
}

#[test]
fn sqp_stop_and_resume() {
    stop_and_resume(&data("hs046.toml"), 7, "resume-hs046");
}

#[test]
fn least_squares_stop_and_resume() {
    stop_and_resume(&data("nist_thurber_start2.toml"), 5, "resume-thurber");
}

#[test]
fn resume_without_a_history_starts_afresh() {
    let dir = out_dir("resume-fresh");
    let out = run(&data("hs071.toml"), &dir, &["--resume"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(summary(&dir)["status"], "converged");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn not_converging_exits_3_with_a_summary() {
    let dir = out_dir("exit3");
    let files = out_dir("exit3-files");
    // The model fails at the start: sqrt of a negative.
    let file = write(&files, "bad_start.toml", "[variables]\nx = { start = -1.0 }\n[objective]\nexpr = \"sqrt(x)\"\n");
    let out = run(&file, &dir, &[]);
    assert_eq!(out.status.code(), Some(3));
    let s = summary(&dir);
    assert_eq!(s["status"], "model_failure");
    assert!(s["message"].as_str().unwrap().contains("sqrt"), "{s}");
    // An infeasible problem.
    let file = write(
        &files,
        "infeasible.toml",
        "[variables]\nx = { start = 0.0 }\ny = { start = 0.0 }\n[objective]\nexpr = \"x^2 + 2*y^2\"\n\
         [[constraints]]\nexpr = \"x^2 + y^2\"\nupper = 1.0\n[[constraints]]\nexpr = \"x + y\"\nlower = 3.0\n",
    );
    let out = run(&file, &dir, &[]);
    assert_eq!(out.status.code(), Some(3));
    assert_eq!(summary(&dir)["status"], "infeasible");
    // The iteration limit.
    let file = write(
        &files,
        "limit.toml",
        &format!("{}[options]\nmax_iterations = 3\n", std::fs::read_to_string(data("hs001.toml")).unwrap()),
    );
    let out = run(&file, &dir, &[]);
    assert_eq!(out.status.code(), Some(3));
    assert_eq!(summary(&dir)["status"], "iteration_limit");
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&files).unwrap();
}

#[test]
fn bad_files_add_only_error_txt_and_name_line_and_column() {
    let files = out_dir("bad-files");
    let cases: [(&str, &str, &str); 10] = [
        (
            "unknown_variable",
            "[variables]\nx1 = { start = 1.0 }\n[objective]\nexpr = \"x1^2 + x3\"\n",
            ":4:16: unknown variable 'x3'",
        ),
        (
            "lower_above_upper",
            "[variables]\nx = { start = 1.0, lower = 3.0, upper = 2.0 }\n[objective]\nexpr = \"x\"\n",
            ":2:28: x: lower bound 3 exceeds upper bound 2",
        ),
        (
            "unparsable",
            "[variables]\nx = { start = 1.0 }\n[objective]\nexpr = \"x^2 + * 2\"\n",
            ":4:15: expected an operand, found '*'",
        ),
        (
            "unknown_key",
            "[variables]\nx = { start = 1.0, bogus = 2 }\n[objective]\nexpr = \"x\"\n",
            ":2:20: unknown field `bogus`",
        ),
        (
            "unknown_option",
            "[variables]\nx = { start = 1.0 }\n[objective]\nexpr = \"x^2\"\n[options]\nmax_iter = 3\n",
            ":6:1: unknown field `max_iter`",
        ),
        ("toml_syntax", "[variables]\nx = { start = 1.0\n", ":2:"),
        (
            "constraint_without_bounds",
            "[variables]\nx = { start = 1.0 }\n[objective]\nexpr = \"x^2\"\n[[constraints]]\nexpr = \"x\"\n",
            ":5:1: c1: a constraint needs equals, lower or upper",
        ),
        (
            "vector_objective",
            "[variables]\nx = { start = [1.0, 2.0] }\n[objective]\nexpr = \"x^2\"\n",
            ":4:8: the objective must be one number",
        ),
        (
            "bad_number",
            "[variables]\nx = { start = \"a\" }\n[objective]\nexpr = \"x\"\n",
            "expected a number or an array of numbers",
        ),
        ("no_objective", "[variables]\nx = { start = 1.0 }\n", "neither [objective] nor [least_squares]"),
    ];
    for (name, text, expected) in cases {
        let file = write(&files, &format!("{name}.toml"), text);
        let dir = out_dir(&format!("bad-{name}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("summary.json"), "stale").unwrap();
        let out = run(&file, &dir, &[]);
        assert_eq!(out.status.code(), Some(1), "{name}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.lines().count(), 1, "{name}: one line on stderr: {stderr}");
        assert!(stderr.contains(&format!("{name}.toml")), "{name}: the message names the file: {stderr}");
        assert!(stderr.contains(expected), "{name}: expected '{expected}' in: {stderr}");
        // The directory is left as it was found, plus error.txt.
        assert_eq!(names(&dir), ["error.txt", "summary.json"], "{name}: only error.txt is added");
        assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), "stale", "{name}: left as it was");
        let error = std::fs::read_to_string(dir.join("error.txt")).unwrap();
        assert!(stderr.contains(error.trim()), "{name}: error.txt has the message");
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::remove_dir_all(&files).unwrap();
}

#[test]
fn resume_with_a_history_of_another_problem() {
    let dir = out_dir("resume-other");
    let files = out_dir("resume-other-files");
    // A history of HS071 (4 variables) …
    let out = run(&data("hs071.toml"), &dir, &["--stop-after-iterations", "2"]);
    assert_eq!(out.status.code(), Some(3));
    let recorded = std::fs::read_to_string(dir.join("history.jsonl")).unwrap();
    // … cannot be resumed by a 2-variable problem: exit 1, the history and summary kept.
    let recorded_summary = std::fs::read(dir.join("summary.json")).unwrap();
    let out = run(&data("hs001.toml"), &dir, &["--resume"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("history.jsonl:1:") && stderr.contains("does not fit"), "{stderr}");
    assert_eq!(names(&dir), ["error.txt", "history.jsonl", "summary.json"]);
    assert_eq!(std::fs::read_to_string(dir.join("history.jsonl")).unwrap(), recorded);
    assert_eq!(std::fs::read(dir.join("summary.json")).unwrap(), recorded_summary);
    // A problem of the same sizes that asks for other points leaves the recorded path at once:
    // the history is rewritten from the first line and the run ends as a fresh one would.
    let text = std::fs::read_to_string(data("hs071.toml")).unwrap().replace("x2 = { start = 5.0", "x2 = { start = 4.0");
    let changed = write(&files, "hs071_changed.toml", &text);
    let fresh_dir = out_dir("resume-other-fresh");
    assert!(run(&changed, &fresh_dir, &[]).status.success());
    let out = run(&changed, &dir, &["--resume"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (s, fresh) = (summary(&dir), summary(&fresh_dir));
    for key in ["status", "x", "f", "n_fev", "n_gev", "iterations"] {
        assert_eq!(s[key], fresh[key], "{key}");
    }
    assert_eq!(s["n_fev_replayed"], 0);
    assert_eq!(history(&dir).len(), history(&fresh_dir).len());
    for d in [dir, files, fresh_dir] {
        std::fs::remove_dir_all(d).unwrap();
    }
}
