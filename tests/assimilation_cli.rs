//! `anguilla calibrate`, `discover` and `predict` end to end: parameter recovery from
//! noise-free coupon data, a non-identifiable pair reported as such, predictions that
//! reproduce the report's held-out error, and bad input answered with one clear line and
//! nothing but `error.txt` in `--out`.

mod discovery_harness;

use cli_common::{bin, files, json, run};
use discovery_harness::truth::{self, Law, Mode};
use serde_json::Value;
use std::path::Path;

mod cli_common;

fn tmp(name: &str) -> std::path::PathBuf {
    cli_common::tmp("assim", name)
}

/// Noise-free coupon data of `law` in three modes, stress in Pa at full precision.
fn coupon_csv(law: Law) -> String {
    let mut s = String::from("mode,stretch,nominal_stress_pa\n");
    for (mode, lmax) in [(Mode::Uniaxial, 3.5), (Mode::Equibiaxial, 2.0), (Mode::PureShear, 3.0)] {
        for k in 1..=15 {
            let l = 1.0 + (lmax - 1.0) * k as f64 / 15.0;
            s.push_str(&format!("{},{l},{}\n", mode.name(), truth::stress(law, mode, l)));
        }
    }
    s
}

#[test]
fn calibrate_recovers_known_parameters_from_noise_free_coupons() {
    let d = tmp("recover");
    let nu: f64 = 0.499;
    for (material, law, expect) in [
        ("gent", Law::Gent { mu: 0.9e6 / (2.0 * (1.0 + nu)), jm: 40.0 }, vec![("E", 0.9e6), ("Jm", 40.0)]),
        (
            "yeoh",
            Law::Yeoh { c10: 1.2e5, c20: -2.0e3, c30: 90.0 },
            vec![("C10", 1.2e5), ("C20", -2.0e3), ("C30", 90.0)],
        ),
        ("mooney_rivlin", Law::MooneyRivlin { c10: 1.0e5, c01: 2.5e4 }, vec![("C10", 1.0e5), ("C01", 2.5e4)]),
        ("ogden", Law::Ogden { mu1: 2.0e5, alpha: 3.1 }, vec![("mu1", 2.0e5), ("alpha1", 3.1)]),
    ] {
        let data = d.join(format!("{material}.csv"));
        std::fs::write(&data, coupon_csv(law)).unwrap();
        let out = d.join(material);
        let o = run(bin()
            .args(["calibrate"])
            .arg(&data)
            .args(["--material", material, "--fix", "nu=0.499", "--out"])
            .arg(&out));
        assert!(o.status.success(), "{material}: {}", String::from_utf8_lossy(&o.stderr));
        let c = json(&out.join("calibration.json"));
        for (key, want) in expect {
            let got = c["params"][key].as_f64().unwrap();
            assert!((got - want).abs() <= 1e-6 * want.abs(), "{material} {key}: {got} vs {want}");
        }
        assert!(c["rmse"].as_f64().unwrap() < 1e-6, "{material}: rmse {}", c["rmse"]);
        assert!(
            c["identifiability"]["poorly_determined"].as_array().unwrap().is_empty(),
            "{material}: {}",
            c["identifiability"]
        );
        assert!(out.join("fit.svg").exists());
        assert_eq!(c["provenance"]["command"].as_str().unwrap().split(' ').nth(1), Some("calibrate"));
    }
}

#[test]
fn calibrate_reports_a_combination_the_data_cannot_see() {
    // Incompressible coupons see E and ν only through μ = E/(2(1 + ν)).
    let d = tmp("ident");
    let data = d.join("nh.csv");
    std::fs::write(&data, coupon_csv(Law::NeoHookean { mu: 0.3e6 })).unwrap();
    let out = d.join("out");
    let o = run(bin().arg("calibrate").arg(&data).args(["--material", "neo_hookean", "--out"]).arg(&out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = json(&out.join("calibration.json"));
    let pd = c["identifiability"]["poorly_determined"].as_array().unwrap();
    assert_eq!(pd.len(), 1, "{}", c["identifiability"]);
    let w = &pd[0]["combination"];
    let (we, wn) = (w["E"].as_f64().unwrap(), w["nu"].as_f64().unwrap());
    assert!(we.abs() > 0.3 && wn.abs() > 0.3, "both parameters take part: {w}");
    assert!(pd[0]["singular_value"].as_f64().unwrap() < 1e-3);
    assert!(c["ci95"]["E"].is_null(), "no interval for a non-identifiable parameter: {}", c["ci95"]);
    // The identifiable combination is still recovered: μ.
    let mu = c["params"]["E"].as_f64().unwrap() / (2.0 * (1.0 + c["params"]["nu"].as_f64().unwrap()));
    assert!((mu - 0.3e6).abs() < 1e-6 * 0.3e6, "μ = {mu}");
}

fn expect_error(args: &[&str], data: Option<(&str, &str)>, out: &Path, want: &str) {
    // The outputs of an earlier run survive a failed one byte for byte; only error.txt is added.
    let _ = std::fs::remove_dir_all(out);
    std::fs::create_dir_all(out).unwrap();
    let stale = if args[0] == "discover" {
        ["report.json", "report.md", "residuals_order.svg"]
    } else {
        ["calibration.json", "fit.svg", "fit.svg"]
    };
    for f in stale {
        std::fs::write(out.join(f), "{}").unwrap();
    }
    let mut cmd = bin();
    cmd.args(args);
    if let Some((path, text)) = data {
        std::fs::write(path, text).unwrap();
        cmd.arg(path);
    }
    cmd.arg("--out").arg(out);
    let o = run(&mut cmd);
    assert_eq!(o.status.code(), Some(1), "{args:?}");
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(want), "{args:?}: expected '{want}' in: {stderr}");
    let mut expected: Vec<String> = stale.iter().map(|s| s.to_string()).collect();
    expected.push("error.txt".into());
    expected.sort();
    expected.dedup();
    assert_eq!(files(out), expected, "only error.txt is added");
    for f in stale {
        assert_eq!(std::fs::read_to_string(out.join(f)).unwrap(), "{}", "{f} is left as it was");
    }
    assert!(std::fs::read_to_string(out.join("error.txt")).unwrap().contains(want));
}

#[test]
fn bad_input_is_one_clear_line_and_only_error_txt() {
    let d = tmp("bad");
    let p = |n: &str| d.join(n).to_string_lossy().into_owned();
    let out = d.join("out");
    let good_rows: String =
        (1..=20).map(|k| format!("uniaxial,{},{}\n", 1.0 + 0.1 * k as f64, 1000.0 * k as f64)).collect();
    for cmd in [vec!["discover"], vec!["calibrate", "--material", "neo_hookean"]] {
        let f = p("units.csv");
        expect_error(
            &cmd,
            Some((&f, &format!("mode,stretch,nominal_stress_gpa\n{good_rows}"))),
            &out,
            "units.csv:1: column 'nominal_stress_gpa': unknown or missing unit",
        );
        let f = p("missing.csv");
        expect_error(
            &cmd,
            Some((&f, "mode,nominal_stress_pa\nuniaxial,3\n")),
            &out,
            "missing.csv: missing column 'stretch'",
        );
        let f = p("nan.csv");
        expect_error(
            &cmd,
            Some((&f, &format!("mode,stretch,nominal_stress_pa\n{good_rows}uniaxial,1.5,NaN\n"))),
            &out,
            "nan.csv:22: column 'nominal_stress_pa': 'NaN' is not a finite number",
        );
        let f = p("single.csv");
        expect_error(&cmd, Some((&f, "mode,stretch,nominal_stress_pa\nuniaxial,1.5,1000\n")), &out, "single.csv");
    }
    // A stretch the law cannot carry: Gent locks at I₁ − 3 = Jm.
    let f = p("locking.csv");
    expect_error(
        &["calibrate", "--material", "gent", "--fix", "nu=0.499,Jm=2"],
        Some((
            &f,
            &format!(
                "mode,stretch,nominal_stress_pa\nuniaxial,1.2,1000\n{}",
                (1..=6)
                    .map(|k| format!("uniaxial,{},{}\n", 1.2 + 0.4 * k as f64, 5000.0 * k as f64))
                    .collect::<String>()
            ),
        )),
        &out,
        "reached the limit Jm",
    );
    let o = run(bin()
        .args(["calibrate"])
        .arg(&f)
        .args(["--material", "gent", "--fix", "nu=0.499,Jm=2", "--out"])
        .arg(&out));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("locking.csv:4:"), "the first row beyond the limit is named by its line: {stderr}");
    // Bad options.
    let f = p("ok.csv");
    expect_error(
        &["discover", "--noise-sd=-1"],
        Some((&f, &format!("mode,stretch,nominal_stress_pa\n{good_rows}"))),
        &out,
        "--noise-sd",
    );
    expect_error(
        &["calibrate", "--material", "gent", "--fix", "Q=1"],
        Some((&f, &format!("mode,stretch,nominal_stress_pa\n{good_rows}"))),
        &out,
        "--fix Q",
    );
    expect_error(
        &["calibrate", "--material", "rubber"],
        Some((&f, &format!("mode,stretch,nominal_stress_pa\n{good_rows}"))),
        &out,
        "unknown material 'rubber'",
    );
    // Bending data go through the module's finite elements, which have no load history for
    // Mullins softening.
    let f = p("bending.csv");
    expect_error(
        &["calibrate", "--material", "mullins"],
        Some((
            &f,
            &(0..20).map(|k| format!("{},{}\n", k, 2 * k)).fold("pressure_kpa,angle_deg\n".to_string(), |a, b| a + &b),
        )),
        &out,
        "coupon experiments only",
    );
}

#[test]
fn predict_recomputes_the_reported_heldout_error() {
    let d = tmp("predict");
    let data = d.join("gent.csv");
    let mut text = coupon_csv(Law::Gent { mu: 0.3e6, jm: 30.0 });
    // Deterministic small perturbation so the fit is not exact.
    text = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return l.to_string();
            }
            let mut f: Vec<String> = l.split(',').map(String::from).collect();
            let v: f64 = f[2].parse().unwrap();
            f[2] = format!("{}", v + 2000.0 * ((i * 7919) % 13) as f64 / 13.0 - 1000.0);
            f.join(",")
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&data, text).unwrap();
    let out = d.join("out");
    let o = run(bin().arg("discover").arg(&data).arg("--out").arg(&out));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // A piped run draws no progress bar (indicatif redraws with carriage returns and escapes).
    assert!(!err.contains('\r') && !err.contains('\u{1b}'), "{err:?}");
    let report = json(&out.join("report.json"));
    assert_eq!(report["verdict"], "explained");
    assert_eq!(report["cause"], serde_json::json!(["gent"]));
    for f in ["report.md", "fit.svg", "residuals_stretch.svg", "residuals_order.svg", "residuals_predicted.svg"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let o = run(bin().arg("predict").arg("--report").arg(out.join("report.json")).arg(&data));
    assert!(o.status.success());
    let csv = String::from_utf8(o.stdout).unwrap();
    let rows: Vec<(f64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[2].parse().unwrap(), f[3].parse().unwrap())
        })
        .collect();
    let ho: Vec<&(f64, f64)> = rows.iter().enumerate().filter(|(i, _)| i % 4 == 3).map(|(_, r)| r).collect();
    let rmse = (ho.iter().map(|(y, p)| (y - p).powi(2)).sum::<f64>() / ho.len() as f64).sqrt();
    let reported = report["extended"]["rmse_heldout"].as_f64().unwrap();
    assert!((rmse - reported).abs() <= 1e-9 * reported, "{rmse} vs {reported}");
    // Bitwise-reproducible reports.
    let out2 = d.join("out2");
    assert!(run(bin().arg("discover").arg(&data).arg("--out").arg(&out2)).status.success());
    let strip = |v: &Value| {
        let mut v = v.clone();
        v["provenance"] = Value::Null;
        v.to_string()
    };
    assert_eq!(strip(&report), strip(&json(&out2.join("report.json"))));
    assert_eq!(std::fs::read(out.join("fit.svg")).unwrap(), std::fs::read(out2.join("fit.svg")).unwrap());
}

/// The table in docs/studies.md of what `discover` says about the shipped data sets.
#[test]
fn shipped_data_sets_give_the_documented_verdicts() {
    let d = tmp("shipped");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    for (file, cause, key, want, rel) in [
        ("coupon_stiffening.csv", "gent", "Jm", 34.6, 0.01),
        ("coupon_cyclic_mullins.csv", "mullins", "r", 1.80, 0.01),
        ("treloar_1944_uniaxial.csv", "gent", "Jm", 80.3, 0.01),
    ] {
        let out = d.join(file);
        let o = run(bin().arg("discover").arg(root.join(file)).arg("--out").arg(&out));
        assert!(o.status.success(), "{file}: {}", String::from_utf8_lossy(&o.stderr));
        let r = json(&out.join("report.json"));
        assert_eq!(r["verdict"], "explained", "{file}");
        assert_eq!(r["cause"], serde_json::json!([cause]), "{file}");
        let got = r["extended"]["params"][key].as_f64().unwrap();
        assert!((got - want).abs() <= rel * want, "{file}: {key} = {got}, docs/studies.md says {want}");
        assert!(r["gain"].as_f64().unwrap() > 0.8, "{file}: gain {}", r["gain"]);
    }
    // Treloar's three modes of one rubber: no single extension leaves noise-like residuals, a
    // stiffening law with a second-invariant term does.
    let file = "treloar_1944_multimode.csv";
    let out = d.join(file);
    let o = run(bin().arg("discover").arg(root.join(file)).arg("--out").arg(&out));
    assert!(o.status.success(), "{file}: {}", String::from_utf8_lossy(&o.stderr));
    let r = json(&out.join("report.json"));
    assert_eq!(r["verdict"], "explained", "{file}: {}", r["notes"]);
    let cause: Vec<&str> = r["cause"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    assert_eq!(cause.len(), 2, "{file}: {cause:?}");
    assert!(cause.contains(&"mooney_rivlin"), "{file}: {cause:?}");
    assert!(r["gain"].as_f64().unwrap() >= 0.8, "{file}: gain {}", r["gain"]);
    // Each cause's share of the removed misfit is reported, and the shares add up to it.
    let shares = r["extended"]["contributions"].as_object().unwrap();
    let removed = r["baseline"]["rmse_train"].as_f64().unwrap() - r["extended"]["rmse_train"].as_f64().unwrap();
    let total: f64 = shares.values().map(|v| v.as_f64().unwrap()).sum();
    assert!((total - removed).abs() <= 1e-9 * removed.abs(), "{file}: shares {total} against {removed}");
    assert!(shares.values().all(|v| v.as_f64().unwrap() > 0.0), "{file}: {shares:?}");
}

#[test]
fn calibrate_recovers_ogden_roxburgh_softening_from_noise_free_cycles() {
    let d = tmp("mullins");
    let points = discovery_harness::cyclic_design();
    let (mu, r, m) = (0.25e6, 1.7, 6.0e4);
    let y = truth::mullins_stresses(mu, r, m, &points);
    let mut s = String::from("mode,stretch,cycle,direction,time_s,nominal_stress_pa\n");
    for (p, v) in points.iter().zip(&y) {
        s.push_str(&format!(
            "uniaxial,{},{},{},{},{v}\n",
            p.stretch,
            p.cycle,
            if p.unloading { "unload" } else { "load" },
            p.time_s
        ));
    }
    let data = d.join("cycles.csv");
    std::fs::write(&data, s).unwrap();
    let out = d.join("out");
    let o = run(bin()
        .arg("calibrate")
        .arg(&data)
        .args(["--material", "mullins", "--fix", "nu=0.499,beta=0", "--out"])
        .arg(&out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = json(&out.join("calibration.json"));
    for (key, want) in [("E", 2.0 * 1.499 * mu), ("r", r), ("m", m)] {
        let got = c["params"][key].as_f64().unwrap();
        assert!((got - want).abs() <= 1e-6 * want, "{key}: {got} vs {want}");
    }
}
