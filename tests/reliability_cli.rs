//! The CLI's contract under bad, degenerate, extreme and concurrent input (CLI.md,
//! "Conventions"): an error leaves the `--out` it found byte for byte, plus `error.txt`; a
//! second run on an `--out` in use is refused naming the lock; sizes are checked before
//! anything is allocated; every number written is finite or the run fails naming it;
//! degenerate data get a verdict that says so; one line on stderr, and nothing else when it is
//! not a terminal.

use cli_common::{LOCK_FILE, bin, files, json, run};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

mod cli_common;

fn tmp(name: &str) -> PathBuf {
    cli_common::tmp("rel", name)
}

fn anguilla(args: &[&str]) -> Output {
    run(bin().args(args))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit code 1 (or `code`), exactly one stderr line, containing `want`.
fn assert_fails(o: &Output, code: i32, want: &str) -> String {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(code), "exit code; stderr: {e}");
    assert_eq!(e.lines().count(), 1, "one line: {e}");
    assert!(e.contains(want), "expected '{want}' in: {e}");
    e
}

/// Every file under `dir` (recursively, the lock file included) with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut m = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        if e.file_type().unwrap().is_dir() {
            for (k, v) in snapshot(&e.path()) {
                m.insert(format!("{name}/{k}"), v);
            }
        } else {
            m.insert(name, std::fs::read(e.path()).unwrap());
        }
    }
    m
}

/// `after` is `before` plus `error.txt` holding the stderr line's message.
fn assert_left_as_found_plus_error(before: &BTreeMap<String, Vec<u8>>, out: &Path, line: &str) {
    let mut after = snapshot(out);
    let error = after.remove("error.txt").map(|b| String::from_utf8(b).unwrap()).expect("error.txt written");
    let mut before = before.clone();
    before.remove("error.txt");
    assert_eq!(before.keys().collect::<Vec<_>>(), after.keys().collect::<Vec<_>>(), "the same files");
    assert!(before == after, "every file left byte for byte");
    assert!(line.contains(error.trim()), "error.txt holds the message: {error} / {line}");
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn data(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name).to_string_lossy().into_owned()
}

/// Uniaxial coupon rows of an incompressible neo-Hookean law (μ = 1e5 Pa).
fn neo_hookean_rows(n: usize) -> String {
    let mut s = String::from("mode,stretch,nominal_stress_pa\n");
    for k in 1..=n {
        let l = 1.0 + 2.0 * k as f64 / n as f64;
        s.push_str(&format!("uniaxial,{l},{}\n", 1e5 * (l - l.powi(-2))));
    }
    s
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

// ---- data lost -------------------------------------------------------------------------------

#[test]
fn an_error_into_a_finished_runs_out_leaves_it_byte_identical() {
    let d = tmp("finished");
    let out = d.join("out");
    let o = anguilla(&["optimize", &data("hs071.toml"), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = snapshot(&out);
    assert!(before.contains_key("summary.json") && before.contains_key("history.jsonl"));
    let bad = write(&d, "bad.toml", "[variables]\nx = { start = 1.0 }\n[objective]\nexpr = \"x + y\"\n");
    let line = assert_fails(&anguilla(&["optimize", s(&bad), "--out", s(&out)]), 1, "bad.toml:4:");
    assert_left_as_found_plus_error(&before, &out, &line);
    // A refused --resume (a history of another problem) keeps summary.json too.
    let before = snapshot(&out);
    let line =
        assert_fails(&anguilla(&["optimize", &data("hs001.toml"), "--resume", "--out", s(&out)]), 1, "does not fit");
    assert_left_as_found_plus_error(&before, &out, &line);
    // The same for a coupon curve: a bad parameter leaves the finished curve alone.
    let coupon = d.join("coupon");
    let o =
        anguilla(&["simulate", "uniaxial", "--param", "E=1e5,nu=0.45", "--stretch", "1:2:0.5", "--out", s(&coupon)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = snapshot(&coupon);
    let line = assert_fails(
        &anguilla(&["simulate", "uniaxial", "--param", "E=-1,nu=0.45", "--stretch", "1:2:0.5", "--out", s(&coupon)]),
        1,
        "E = -1",
    );
    assert_left_as_found_plus_error(&before, &coupon, &line);
    // And a later success clears error.txt.
    let o =
        anguilla(&["simulate", "uniaxial", "--param", "E=1e5,nu=0.45", "--stretch", "1:2:0.5", "--out", s(&coupon)]);
    assert!(o.status.success());
    assert_eq!(files(&coupon), ["uniaxial.csv"]);
}

#[test]
fn an_out_in_use_is_refused_naming_the_lock_and_left_alone() {
    let d = tmp("locked");
    let out = d.join("out");
    let o = anguilla(&["optimize", &data("hs071.toml"), "--out", s(&out)]);
    assert!(o.status.success());
    let before = snapshot(&out);
    // Another run holds the lock (this process, as a running `anguilla` would).
    let lock = std::fs::OpenOptions::new().write(true).open(out.join(LOCK_FILE)).unwrap();
    lock.try_lock().unwrap();
    for args in [
        vec!["optimize", &data("hs001.toml"), "--out", s(&out)],
        vec!["simulate", "uniaxial", "--stretch", "1:2:0.5", "--out", s(&out)],
        vec!["geometry", "--refine", "0", "--out", s(&out)],
    ] {
        let e = assert_fails(&anguilla(&args), 1, LOCK_FILE);
        assert!(e.contains("in use by another run"), "{e}");
        assert!(snapshot(&out) == before, "{args:?}: nothing written, not even error.txt");
    }
    drop(lock);
    assert!(anguilla(&["optimize", &data("hs001.toml"), "--out", s(&out)]).status.success());
}

#[test]
fn two_concurrent_runs_on_one_out_one_refused_the_others_result_intact() {
    let d = tmp("concurrent");
    for trial in 0..4 {
        let out = d.join(format!("out{trial}"));
        let spawn = || {
            bin()
                .args(["optimize", &data("hs071.toml"), "--out", s(&out)])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn(), spawn());
        let outputs = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
        let mut succeeded = 0;
        for o in &outputs {
            if o.status.success() {
                succeeded += 1;
            } else {
                assert_fails(o, 1, LOCK_FILE);
            }
        }
        assert!(succeeded >= 1, "trial {trial}: one run finishes");
        // The finished run's files are whole: the summary parses, every history line parses and
        // the lines count up from 0.
        let summary = json(&out.join("summary.json"));
        assert_eq!(summary["status"], "converged");
        let history = std::fs::read_to_string(out.join("history.jsonl")).unwrap();
        for (k, line) in history.lines().enumerate() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("line {k}: {e}"));
            assert_eq!(v["iteration"], k);
        }
        assert_eq!(summary["iterations"].as_u64().unwrap() as usize + 1, history.lines().count());
        let names = files(&out);
        assert!(names.iter().all(|n| ["summary.json", "history.jsonl"].contains(&n.as_str())), "{names:?}");
    }
}

// ---- aborts and runaway memory --------------------------------------------------------------

/// Runs `args` under a 4 GB address-space limit (the abort of the issue allocated 23.6 GB).
fn anguilla_limited(args: &[&str]) -> Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    let script = format!("ulimit -v 4000000; exec '{}' {}", env!("CARGO_BIN_EXE_anguilla"), quoted.join(" "));
    run(std::process::Command::new("sh").args(["-c", &script]))
}

#[test]
fn discover_of_constant_data_ends_in_a_report_or_one_line_within_normal_memory() {
    let d = tmp("constant");
    let rows: String = (0..30).map(|_| "uniaxial,1.5,100000\n").collect();
    let csv = write(&d, "constant.csv", &format!("mode,stretch,nominal_stress_pa\n{rows}"));
    let out = d.join("out");
    let o = anguilla_limited(&["discover", s(&csv), "--out", s(&out)]);
    let e = stderr(&o);
    match o.status.code() {
        Some(0) => {
            assert!(e.is_empty(), "{e}");
            let report = json(&out.join("report.json"));
            assert!(report["verdict"].is_string());
            assert!(!files(&out).contains(&"error.txt".to_string()));
        }
        Some(1) => {
            assert_eq!(e.lines().count(), 1, "{e}");
            assert_eq!(files(&out), ["error.txt"]);
        }
        other => panic!("exit {other:?}: {e}"),
    }
}

#[test]
fn sizes_are_checked_against_memory_before_allocating() {
    let d = tmp("sizes");
    let out = d.join("out");
    assert_fails(
        &anguilla_limited(&[
            "simulate",
            "uniaxial",
            "--param",
            "E=1e5,nu=0.45",
            "--stretch",
            "1:2:1e-9",
            "--out",
            s(&out),
        ]),
        1,
        "--stretch: '1:2:1e-9' has",
    );
    assert_eq!(files(&out), ["error.txt"]);
    assert_fails(
        &anguilla_limited(&["simulate", "bending", "--pressures-kpa", "0:10:1e-7", "--out", s(&out)]),
        1,
        "--pressures-kpa",
    );
    for (bench, size) in [("B0", "100000000000"), ("B1", "100000x100000x100000"), ("B3", "3000000000")] {
        let o = anguilla_limited(&["bench", bench, "--size", size]);
        assert_fails(&o, 1, "GiB of memory");
        assert!(o.stdout.is_empty());
    }
    // A memory budget beyond the machine does not let a huge mesh through to the allocator.
    assert_fails(
        &anguilla_limited(&["geometry", "--max-memory-mib", "1e308", "--refine", "12", "--out", s(&out)]),
        1,
        "more than this machine's",
    );
    // A negative start is the stretch's error, not a usage error.
    assert_fails(
        &anguilla(&["simulate", "uniaxial", "--param", "E=1e5,nu=0.45", "--stretch", "-1:2:0.5", "--out", s(&out)]),
        1,
        "stretch -1 is not positive",
    );
    let e = assert_fails(&anguilla(&["geometry", "--refine", "99", "--out", s(&out)]), 1, "refinement level 99");
    assert!(!e.chars().collect::<Vec<_>>().windows(13).any(|w| w.iter().all(char::is_ascii_digit)), "readable: {e}");
}

// ---- non-finite results ---------------------------------------------------------------------

#[test]
fn non_finite_stresses_are_refused_naming_the_point() {
    let d = tmp("finite");
    let out = d.join("out");
    for (material, param, stretch, incompressible) in [
        ("neo_hookean", "E=1e308,nu=0.49", "1:2:0.5", false),
        ("neo_hookean", "E=1e308,nu=0.49", "1:2:0.5", true),
        ("ogden", "mu1=1e5,alpha1=200,nu=0.45", "1:1e6:1e5", true),
    ] {
        let mut args = vec!["simulate", "uniaxial", "--material", material, "--param", param, "--stretch", stretch];
        if incompressible {
            args.push("--incompressible");
        }
        args.extend(["--out", s(&out)]);
        let o = anguilla(&args);
        if o.status.success() {
            let csv = std::fs::read_to_string(out.join("uniaxial.csv")).unwrap();
            for line in csv.lines().skip(1) {
                for v in line.split(',') {
                    assert!(v.parse::<f64>().unwrap().is_finite(), "{param}: {line}");
                }
            }
        } else {
            let e = assert_fails(&o, 1, "not finite");
            assert!(e.contains("stretch"), "names the point: {e}");
        }
    }
    // E = 1e308 in particular is refused.
    assert_fails(
        &anguilla(&["simulate", "uniaxial", "--param", "E=1e308,nu=0.49", "--stretch", "1:2:0.5", "--out", s(&out)]),
        1,
        "not finite",
    );
}

// ---- silent wrong answers -------------------------------------------------------------------

#[test]
fn duplicate_keys_in_param_and_fix_are_refused() {
    let d = tmp("dupes");
    let out = d.join("out");
    assert_fails(
        &anguilla(&["simulate", "uniaxial", "--param", "E=1e5,E=2e5", "--stretch", "1:2:0.5", "--out", s(&out)]),
        1,
        "--param: E is given twice",
    );
    let csv = write(&d, "nh.csv", &neo_hookean_rows(12));
    assert_fails(
        &anguilla(&["calibrate", s(&csv), "--material", "neo_hookean", "--fix", "nu=0.499,nu=0.3", "--out", s(&out)]),
        1,
        "--fix: nu is given twice",
    );
}

#[test]
fn calibrate_on_zero_or_negative_stresses_does_not_say_converged() {
    let d = tmp("zero");
    for (name, sign) in [("zero", 0.0), ("negative", -1.0)] {
        let mut text = String::from("mode,stretch,nominal_stress_pa\n");
        for k in 1..=12 {
            text.push_str(&format!("uniaxial,{},{}\n", 1.0 + 0.1 * k as f64, sign * 1000.0 * k as f64));
        }
        let csv = write(&d, &format!("{name}.csv"), &text);
        let out = d.join(name);
        let o = anguilla(&["calibrate", s(&csv), "--material", "neo_hookean", "--fix", "nu=0.499", "--out", s(&out)]);
        if o.status.success() {
            let c = json(&out.join("calibration.json"));
            assert_eq!(c["converged"], false, "{name}: {c}");
            assert!(c["ci95"]["E"].is_null(), "{name}: no interval for E: {c}");
        } else {
            assert_fails(&o, 1, "");
        }
    }
}

#[test]
fn calibrate_neo_hookean_without_fix_never_pins_nu_silently() {
    let d = tmp("pin");
    let csv = write(&d, "nh.csv", &neo_hookean_rows(20));
    let out = d.join("out");
    let o = anguilla(&["calibrate", s(&csv), "--material", "neo_hookean", "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = json(&out.join("calibration.json"));
    for (k, ci) in c["ci95"].as_object().unwrap() {
        if let Some([a, b]) = ci.as_array().map(|v| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()]) {
            assert!(b > a, "{k}: a zero-width interval [{a}, {b}]");
        }
    }
    // As --help says: the pair (or ν alone, on its bound) is reported as poorly determined.
    let pd = c["identifiability"]["poorly_determined"].as_array().unwrap();
    assert!(pd.iter().any(|p| p["combination"].get("nu").is_some()), "{}", c["identifiability"]);
}

#[test]
fn predict_refuses_a_report_whose_readable_fields_were_edited() {
    let d = tmp("predict");
    let csv = write(&d, "nh.csv", &neo_hookean_rows(16));
    let out = d.join("out");
    let o = anguilla(&["discover", s(&csv), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report_path = out.join("report.json");
    let o = anguilla(&["predict", "--report", s(&report_path), s(&csv), "--baseline"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = json(&report_path);
    let mut edited = report.clone();
    let e = edited["baseline"]["params"]["E"].as_f64().unwrap();
    edited["baseline"]["params"]["E"] = serde_json::json!(2.0 * e);
    let p = write(&d, "edited.json", &edited.to_string());
    assert_fails(
        &anguilla(&["predict", "--report", s(&p), s(&csv), "--baseline"]),
        1,
        "params differ from its model_state",
    );
    let mut edited = report.clone();
    edited["baseline"]["model"] = serde_json::json!("gent");
    let p = write(&d, "model.json", &edited.to_string());
    assert_fails(&anguilla(&["predict", "--report", s(&p), s(&csv), "--baseline"]), 1, "model is 'gent'");
    let p = write(&d, "empty.json", "{}");
    let e = assert_fails(&anguilla(&["predict", "--report", s(&p), s(&csv)]), 1, "not a report.json");
    assert!(!e.contains('?'), "{e}");
}

// ---- contract drift -------------------------------------------------------------------------

#[test]
fn bending_defaults_to_the_geometrys_baseline_and_geometry_writes_the_solved_frame() {
    let d = tmp("baseline");
    let geo = d.join("geo");
    let o = anguilla(&["geometry", "--refine", "0", "--out", s(&geo)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stderr.is_empty(), "no log line when stderr is not a terminal");
    let g = json(&geo.join("geometry.json"));
    assert!(g["provenance"]["command"].as_str().unwrap().starts_with("anguilla geometry"), "{}", g["provenance"]);
    let baseline_h = g["baseline_measures_m"][1].as_f64().unwrap();
    let bend = d.join("bend");
    let o = anguilla(&[
        "simulate",
        "bending",
        "--pressures-kpa",
        "0:0:1",
        "--refine",
        "0",
        "--checkpoint",
        "--out",
        s(&bend),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stderr.is_empty(), "no progress lines when stderr is not a terminal: {}", stderr(&o));
    let ck = json(&bend.join("checkpoint.json"));
    assert_eq!(ck["height_m"].as_f64().unwrap(), baseline_h, "one baseline, from the geometry");
    assert!(ck["provenance"]["command"].as_str().unwrap().starts_with("anguilla simulate bending"));
    // module.vtu and peak.vtu (at 0 kPa the reference mesh) share the module frame.
    let x_range = |path: &Path| {
        let grid = anguilla::models::io::read_vtu(path).unwrap();
        let xs = grid.points.iter().map(|p| p[0]);
        (xs.clone().fold(f64::INFINITY, f64::min), xs.fold(f64::NEG_INFINITY, f64::max))
    };
    let (a, b) = (x_range(&geo.join("module.vtu")), x_range(&bend.join("peak.vtu")));
    assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6, "module.vtu {a:?}, peak.vtu {b:?}");
}

#[test]
fn flags_that_do_not_apply_to_the_data_are_refused() {
    let d = tmp("flags");
    let out = d.join("out");
    let coupon = write(&d, "nh.csv", &neo_hookean_rows(12));
    for (flag, extra) in [("--refine", vec!["--refine", "2"]), ("--one-chamber", vec!["--one-chamber"])] {
        let mut args = vec!["calibrate", s(&coupon), "--material", "neo_hookean", "--out", s(&out)];
        args.extend(extra);
        assert_fails(&anguilla(&args), 1, &format!("{flag}: applies to bending experiments only"));
    }
    let bending = write(&d, "bend.csv", "pressure_kpa,angle_deg\n2,1\n4,2\n6,3\n8,4\n");
    for cmd in [vec!["calibrate", "--material", "neo_hookean"], vec!["discover"]] {
        let mut args = cmd.clone();
        args.extend([s(&bending), "--compressible", "--out", s(&out)]);
        assert_fails(&anguilla(&args), 1, "--compressible: applies to coupon experiments only");
    }
}

#[test]
fn discover_checks_out_before_computing() {
    let d = tmp("out-first");
    let csv = write(&d, "nh.csv", &neo_hookean_rows(16));
    let not_a_dir = write(&d, "file", "x");
    let started = std::time::Instant::now();
    assert_fails(&anguilla(&["discover", s(&csv), "--out", s(&not_a_dir)]), 1, "--out");
    // Refused before the fits: this is a file check, not minutes of computing (no threshold is
    // asserted; the elapsed time is printed for the record).
    eprintln!("refused in {:.2} s", started.elapsed().as_secs_f64());
}

#[test]
fn messages_are_one_readable_line() {
    let d = tmp("messages");
    let out = d.join("out");
    // A 10 MB cell is not echoed whole.
    let huge = "9".repeat(10_000_000);
    let csv = write(&d, "huge.csv", &format!("mode,stretch,nominal_stress_pa\nuniaxial,{huge}x,3\n"));
    let e =
        assert_fails(&anguilla(&["calibrate", s(&csv), "--material", "neo_hookean", "--out", s(&out)]), 1, "huge.csv");
    assert!(e.len() < 2000, "{} bytes", e.len());
    assert!(std::fs::metadata(out.join("error.txt")).unwrap().len() < 2000);
    // A duplicate key in a designs file is reported at its own line.
    let designs = write(&d, "designs.toml", "[designs.a]\nheight_m = 0.07\nheight_m = 0.08\n");
    let bending = write(&d, "bend.csv", "pressure_kpa,angle_deg,design\n2,1,a\n4,2,a\n6,3,a\n");
    assert_fails(
        &anguilla(&["calibrate", s(&bending), "--material", "neo_hookean", "--designs", s(&designs), "--out", s(&out)]),
        1,
        "designs.toml:3:",
    );
}

#[test]
fn usage_errors_are_one_line_exit_2_and_error_txt_when_out_is_known() {
    let d = tmp("usage");
    let out = d.join("out");
    let e = assert_fails(
        &anguilla(&["simulate", "uniaxial", "--stretch", "1:2:0.5", "--bogus", "--out", s(&out)]),
        2,
        "--bogus",
    );
    assert!(!e.contains("Usage"), "{e}");
    assert_eq!(files(&out), ["error.txt"]);
    assert_fails(&anguilla(&["calibrate", "--out", s(&out)]), 2, "required");
    assert_fails(&anguilla(&["simulate"]), 2, "subcommand");
}

#[test]
fn every_command_takes_threads() {
    let d = tmp("threads");
    let out = d.join("out");
    let csv = write(&d, "nh.csv", &neo_hookean_rows(12));
    let o = anguilla(&["expr", "x^2", "--at", "x=3", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = anguilla(&["bench", "B0", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = anguilla(&["optimize", &data("hs001.toml"), "--threads", "2", "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = anguilla(&[
        "simulate",
        "uniaxial",
        "--param",
        "E=1e5,nu=0.45",
        "--stretch",
        "1:2:0.5",
        "--threads",
        "2",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = anguilla(&[
        "calibrate",
        s(&csv),
        "--material",
        "neo_hookean",
        "--fix",
        "nu=0.499",
        "--threads",
        "2",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_fails(
        &anguilla(&["simulate", "uniaxial", "--stretch", "1:2:0.5", "--threads", "0", "--out", s(&out)]),
        1,
        "--threads",
    );
}

/// Every subcommand with stderr redirected (not a terminal): a success prints nothing there, a
/// failure exactly its one error line.
#[test]
fn nothing_but_the_final_error_line_reaches_a_redirected_stderr() {
    let d = tmp("quiet");
    let o = |name: &str| d.join(name).to_string_lossy().into_owned();
    let coupon = write(&d, "nh.csv", &neo_hookean_rows(16));
    let c = s(&coupon).to_string();
    let successes: Vec<Vec<String>> = vec![
        vec!["expr".into(), "x^2".into(), "--at".into(), "x=3".into()],
        vec!["bench".into(), "B0".into()],
        vec!["geometry".into(), "--refine".into(), "0".into(), "--out".into(), o("geo")],
        vec!["optimize".into(), data("hs071.toml"), "--out".into(), o("opt")],
        vec![
            "simulate".into(),
            "uniaxial".into(),
            "--param".into(),
            "E=1e5,nu=0.45".into(),
            "--stretch".into(),
            "1:2:0.5".into(),
            "--out".into(),
            o("uni"),
        ],
        vec![
            "simulate".into(),
            "equibiaxial".into(),
            "--param".into(),
            "E=1e5,nu=0.45".into(),
            "--stretch".into(),
            "1:2:0.5".into(),
            "--out".into(),
            o("equi"),
        ],
        vec![
            "simulate".into(),
            "pure-shear".into(),
            "--param".into(),
            "E=1e5,nu=0.45".into(),
            "--stretch".into(),
            "1:2:0.5".into(),
            "--out".into(),
            o("ps"),
        ],
        vec![
            "simulate".into(),
            "bending".into(),
            "--pressures-kpa".into(),
            "0:4:4".into(),
            "--refine".into(),
            "0".into(),
            "--out".into(),
            o("bend"),
        ],
        vec!["calibrate".into(), c.clone(), "--material".into(), "neo_hookean".into(), "--out".into(), o("cal")],
        vec!["discover".into(), c.clone(), "--out".into(), o("disc")],
        vec!["predict".into(), "--report".into(), o("disc/report.json"), c.clone()],
    ];
    for args in &successes {
        let out = run(bin().args(args));
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        assert!(out.stderr.is_empty(), "{args:?} printed to a redirected stderr: {}", stderr(&out));
    }
    let failures: Vec<Vec<String>> = vec![
        vec!["expr".into(), "log(x)".into(), "--at".into(), "x=-1".into()],
        vec!["bench".into(), "B3".into(), "--size".into(), "0".into()],
        vec!["geometry".into(), "--height-m".into(), "5".into(), "--out".into(), o("geo-bad")],
        vec!["optimize".into(), c.clone(), "--out".into(), o("opt-bad")],
        vec!["simulate".into(), "uniaxial".into(), "--stretch".into(), "0:2:0.5".into(), "--out".into(), o("uni-bad")],
        // A pressure the module cannot carry: the failed bending run is one line, not its log.
        vec![
            "simulate".into(),
            "bending".into(),
            "--pressures-kpa".into(),
            "0:400:400".into(),
            "--refine".into(),
            "0".into(),
            "--max-newton-iterations".into(),
            "1".into(),
            "--out".into(),
            o("bend-bad"),
        ],
        vec!["calibrate".into(), c.clone(), "--material".into(), "nope".into(), "--out".into(), o("cal-bad")],
        vec!["discover".into(), c.clone(), "--noise-sd".into(), "0".into(), "--out".into(), o("disc-bad")],
        vec!["predict".into(), "--report".into(), c.clone(), c.clone()],
    ];
    for args in &failures {
        let out = run(bin().args(args));
        assert_eq!(out.status.code(), Some(1), "{args:?}: {}", stderr(&out));
        let e = stderr(&out);
        assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
        assert!(e.starts_with("error: "), "{args:?}: {e}");
    }
}
