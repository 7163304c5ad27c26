//! `anguilla calibrate`, `discover` and `predict` on actuator-bending data through the module
//! finite elements (coarsest mesh): E_s recovered from noise-free bending curves (one design and
//! two heights), the shipped worn-actuator data set explained, and bad bending input answered
//! with one clear line and only `error.txt` added to `--out`.

use anguilla::models::eel::{BendingOptions, MODULE_HEIGHT_M, simulate_bending};
use anguilla::models::structure::Material;
use cli_common::{bin, files, json, run};
use std::path::Path;

mod cli_common;

fn tmp(name: &str) -> std::path::PathBuf {
    cli_common::tmp("bending", name)
}

/// Noise-free module angles (deg) of a neo-Hookean soft material at `pressures_pa`, at the
/// design (`height_m`, `width_deltas_m`).
fn angles_deg(e_pa: f64, height_m: f64, width_deltas_m: [f64; 4], pressures_pa: &[f64]) -> Vec<f64> {
    let options = BendingOptions {
        pressures_pa: pressures_pa.to_vec(),
        soft: (Material::NEO_HOOKEAN, vec![e_pa, 0.499]),
        height_m,
        width_deltas_m,
        refine: 0,
        ..BendingOptions::default()
    };
    simulate_bending(&options).unwrap().points.iter().map(|p| p.angle_rad.to_degrees()).collect()
}

const PRESSURES_PA: [f64; 5] = [2e3, 4e3, 6e3, 8e3, 10e3];

#[test]
fn calibrate_recovers_e_s_from_noise_free_fem_bending_data() {
    let d = tmp("recover");
    let e_true = 0.25e6;
    let started = std::time::Instant::now();
    let theta = angles_deg(e_true, MODULE_HEIGHT_M, [0.0; 4], &PRESSURES_PA);
    let mut csv = String::from("# noise-free module bending, E_s = 0.25 MPa\npressure_kpa,angle_deg\n");
    for (p, t) in PRESSURES_PA.iter().zip(&theta) {
        csv.push_str(&format!("{},{t}\n", p / 1e3));
    }
    let data = d.join("bend.csv");
    std::fs::write(&data, csv).unwrap();
    let out = d.join("out");
    let o = run(bin()
        .arg("calibrate")
        .arg(&data)
        .args(["--material", "neo_hookean", "--fix", "nu=0.499", "--out"])
        .arg(&out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = json(&out.join("calibration.json"));
    let e = c["params"]["E"].as_f64().unwrap();
    eprintln!(
        "E_s recovered {e} (truth {e_true}, relative error {:.2e}), rmse {} deg, {:.1} s",
        (e - e_true).abs() / e_true,
        c["rmse"],
        started.elapsed().as_secs_f64()
    );
    assert!((e - e_true).abs() <= 1e-4 * e_true, "E = {e}");
    assert!(c["rmse"].as_f64().unwrap() < 1e-4, "rmse {} deg", c["rmse"]);
    assert_eq!(c["bending_model"]["refine"], 0);
    assert!(out.join("fit.svg").exists());
}

#[test]
fn calibrate_through_two_designs_of_different_height_and_width() {
    let d = tmp("designs");
    let e_true = 0.2e6;
    let tall = 1.2 * MODULE_HEIGHT_M;
    let widths = [0.002, 0.0, -0.001, 0.001];
    let pressures = [3e3, 6e3, 9e3];
    let mut csv = String::from("pressure_kpa,angle_deg,design\n");
    for (name, h, w) in [("base", MODULE_HEIGHT_M, [0.0; 4]), ("tall", tall, widths)] {
        for (p, t) in pressures.iter().zip(angles_deg(e_true, h, w, &pressures)) {
            csv.push_str(&format!("{},{t},{name}\n", p / 1e3));
        }
    }
    let data = d.join("bend.csv");
    std::fs::write(&data, csv).unwrap();
    let designs = d.join("designs.toml");
    std::fs::write(
        &designs,
        format!("[designs.base]\nheight_m = {MODULE_HEIGHT_M}\n\n[designs.tall]\nheight_m = {tall}\nwidth_deltas_m = {widths:?}\n"),
    )
    .unwrap();
    let out = d.join("out");
    let o = run(bin()
        .arg("calibrate")
        .arg(&data)
        .args(["--material", "neo_hookean", "--fix", "nu=0.499", "--designs"])
        .arg(&designs)
        .arg("--out")
        .arg(&out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = json(&out.join("calibration.json"));
    let e = c["params"]["E"].as_f64().unwrap();
    assert!((e - e_true).abs() <= 1e-4 * e_true, "E = {e}");
    assert_eq!(c["bending_model"]["designs"]["tall"]["height_m"].as_f64(), Some(tall));
    assert_eq!(c["bending_model"]["designs"]["tall"]["width_deltas_m"][0].as_f64(), Some(widths[0]));

    // A width delta outside the geometry's bounds: a message naming the design, only error.txt.
    std::fs::write(
        &designs,
        "[designs.base]\nheight_m = 0.06667\n[designs.tall]\nheight_m = 0.08\nwidth_deltas_m = [0.5, 0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    std::fs::write(out.join("calibration.json"), "{}").unwrap();
    let o = run(bin()
        .arg("calibrate")
        .arg(&data)
        .args(["--material", "neo_hookean", "--designs"])
        .arg(&designs)
        .arg("--out")
        .arg(&out));
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("design 'tall': --width-deltas-m[1] = 0.5") && stderr.contains("outside"), "{stderr}");
    // The earlier results are left as they were; only error.txt is added.
    let earlier = ["calibration.json", "error.txt", "fit.svg"].map(String::from).to_vec();
    assert_eq!(files(&out), earlier);
    assert_eq!(std::fs::read_to_string(out.join("calibration.json")).unwrap(), "{}");
    // A design the file does not define names its line.
    std::fs::write(&designs, "[designs.base]\nheight_m = 0.06667\n").unwrap();
    let o = run(bin().arg("discover").arg(&data).arg("--designs").arg(&designs).arg("--out").arg(&out));
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("bend.csv:5: column 'design': design 'tall' is not defined"), "{stderr}");
    assert_eq!(files(&out), earlier);
}

#[test]
#[ignore = "load stepping to the module's limit takes ~4-5 min per command in the dev profile; run with --ignored"]
fn a_pressure_the_module_cannot_carry_is_one_clear_line_and_only_error_txt() {
    let d = tmp("carry");
    let mut csv = String::from("pressure_kpa,angle_deg\n");
    for k in 1..=13 {
        csv.push_str(&format!("{},{}\n", 0.75 * k as f64, 1.5 * k as f64));
    }
    csv.push_str("400,90\n");
    let data = d.join("bend.csv");
    std::fs::write(&data, csv).unwrap();
    for args in [vec!["calibrate", "--material", "neo_hookean", "--fix", "nu=0.499"], vec!["discover"]] {
        let out = d.join(format!("out-{}", args[0]));
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join(if args[0] == "discover" { "report.json" } else { "calibration.json" }), "{}").unwrap();
        let started = std::time::Instant::now();
        let o = run(bin().args(&args).arg(&data).arg("--out").arg(&out));
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&o.stderr).to_string();
        eprintln!("{}: {:.1} s: {stderr}", args[0], started.elapsed().as_secs_f64());
        assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains("bend.csv:15:") && stderr.contains("cannot carry 4.000000e5 Pa"), "{stderr}");
        // The earlier result is left as it was; only error.txt is added.
        let earlier = if args[0] == "discover" { "report.json" } else { "calibration.json" };
        let mut expected = vec!["error.txt".to_string(), earlier.to_string()];
        expected.sort();
        assert_eq!(files(&out), expected, "only error.txt is added");
        assert_eq!(std::fs::read_to_string(out.join(earlier)).unwrap(), "{}");
    }
    // Mullins softening needs a coupon history.
    let out = d.join("out-mullins");
    let o = run(bin().arg("calibrate").arg(&data).args(["--material", "mullins", "--out"]).arg(&out));
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("coupon experiments only"));
    assert_eq!(files(&out), vec!["error.txt".to_string()]);
}

#[test]
#[ignore = "a full bending discovery with 7 refits: ~6 CPU-minutes in release, longer in the test profile; run with --ignored"]
fn discover_names_the_cause_of_the_worn_actuator_data() {
    let d = tmp("worn");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/worn_actuator_bending.csv");
    let out = d.join("out");
    let started = std::time::Instant::now();
    let o = run(bin().arg("discover").arg(&data).args(["--noise-sd", "0.2", "--out"]).arg(&out));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&out.join("report.json"));
    eprintln!(
        "worn actuator ({:.1} s): {} {} — baseline E = {} Pa, held-out RMSE {} deg → {} deg (gain {}); candidates {}",
        started.elapsed().as_secs_f64(),
        r["verdict"],
        r["cause"],
        r["baseline"]["params"]["E"],
        r["baseline"]["rmse_heldout"],
        r["extended"]["rmse_heldout"],
        r["gain"],
        r["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| format!("{} {:.1}", c["name"], c["delta_aicc"].as_f64().unwrap()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert_eq!(r["experiment"], "bending");
    // The truth is Gent stiffening; on 3.6–18 kPa sweeps a one-term Ogden law bends the same
    // curve within 2 AICc, so "ambiguous" between stiffening laws that include Gent is as right
    // as the data allow.
    let causes: Vec<&str> = r["cause"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    assert!(causes.contains(&"gent"), "{causes:?}");
    assert!(causes.iter().all(|c| ["gent", "ogden", "yeoh", "mooney_rivlin"].contains(c)), "{causes:?}");
    assert!(r["verdict"] == "explained" || r["verdict"] == "ambiguous", "{}", r["verdict"]);
    assert!(r["extended"]["rmse_heldout"].as_f64().unwrap() <= 1.15 * 0.2, "{}", r["extended"]["rmse_heldout"]);
    // predict rebuilds the model from the report and reproduces the held-out error.
    let o = run(bin().arg("predict").arg("--report").arg(out.join("report.json")).arg(&data));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&data).unwrap();
    let observed: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    let predicted: Vec<f64> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    let held: Vec<usize> = (0..observed.len()).filter(|i| i % 4 == 3).collect();
    let rmse = (held.iter().map(|&i| (observed[i] - predicted[i]).powi(2)).sum::<f64>() / held.len() as f64).sqrt();
    let reported = r["extended"]["rmse_heldout"].as_f64().unwrap();
    assert!((rmse - reported).abs() <= 1e-6 * reported.max(1e-12) + 1e-9, "{rmse} vs {reported}");
}
