//! `anguilla simulate` end to end: coupon CSV columns and values, and refused input (exit 1,
//! one line on stderr, only `error.txt` left in `--out`).

use std::process::{Command, Output};

fn anguilla(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anguilla")).args(args).output().expect("the binary runs")
}

fn out_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("anguilla-structure-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn incompressible_uniaxial_coupon_matches_neo_hookean_closed_form() {
    let dir = out_dir("uniaxial");
    let o = anguilla(&[
        "simulate",
        "uniaxial",
        "--material",
        "neo-hookean",
        "--param",
        "E=300000,nu=0.45",
        "--stretch",
        "1:2:0.5",
        "--incompressible",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.join("uniaxial.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("stretch,nominal_stress_pa"));
    let mu = 3e5 / (2.0 * 1.45);
    let rows: Vec<(f64, f64)> = lines
        .map(|l| {
            let (a, b) = l.split_once(',').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    assert_eq!(rows.len(), 3);
    for (l, p) in rows {
        let want = mu * (l - 1.0 / (l * l));
        assert!((p - want).abs() < 1e-9 * mu, "stretch {l}: {p} vs {want}");
    }
}

#[test]
fn invalid_parameters_exit_1_with_one_line_and_error_txt() {
    let dir = out_dir("bad");
    let o = anguilla(&[
        "simulate",
        "pure-shear",
        "--material",
        "gent",
        "--param",
        "E=1e5,nu=0.3,Jm=-1",
        "--stretch",
        "1:1.5:0.1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("Jm") && err.contains("-1"), "{err}");
    let files: Vec<_> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).filter(|n| n != ".anguilla.lock").collect();
    assert_eq!(files, vec![std::ffi::OsString::from("error.txt")]);
}

#[test]
fn bending_refuses_out_of_range_width_deltas_naming_the_parameter() {
    let dir = out_dir("bad-deltas");
    let o = anguilla(&[
        "simulate",
        "bending",
        "--pressures-kpa",
        "0:5:5",
        "--refine",
        "0",
        "--width-deltas-m",
        "0,-0.0100,0,0",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--width-deltas-m[2]") && err.contains("outside its bounds"), "{err}");
    let o = anguilla(&[
        "simulate",
        "bending",
        "--pressures-kpa",
        "0:5:5",
        "--width-deltas-m",
        "0,0,0",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("four values"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn bending_runs_a_design_through_the_geometry_model() {
    let dir = out_dir("design");
    let o = anguilla(&[
        "simulate",
        "bending",
        "--pressures-kpa",
        "0:4:2",
        "--refine",
        "0",
        "--height-m",
        "0.0793",
        "--width-deltas-m",
        "0.0057,-0.0067,-0.0080,-0.0080",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // Progress lines and the progress bar go to stderr only when it is a terminal; here it is
    // a pipe, so nothing is printed (no bar redraws with carriage returns or escapes).
    assert!(err.is_empty(), "{err}");
    let csv = std::fs::read_to_string(dir.join("bending.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 3);
    assert_eq!(csv.lines().next(), Some("pressure_kpa,angle_deg,work_j,angle_volume_weighted_deg"));
    assert!(rows.iter().all(|r| r.len() == 4), "{csv}");
    assert_eq!((rows[0][1], rows[0][3]), (0.0, 0.0));
    assert!(rows[1][1] > 0.0 && rows[2][1] > rows[1][1], "{csv}");
    // The volume-weighted fit measures the same bending: within 10 % of the paper's fit here,
    // below it, as on every module mesh measured.
    for r in &rows[1..] {
        assert!(r[3] < r[1] && r[3] > 0.9 * r[1], "volume-weighted angle {} against {} ({csv})", r[3], r[1]);
    }
    assert!(dir.join("peak.vtu").exists() && dir.join("bending.svg").exists());
    let svg = std::fs::read_to_string(dir.join("bending.svg")).unwrap();
    assert!(svg.contains(">pressure (kPa)<") && svg.contains(">bending angle (deg)<"), "axis labels with units");
    assert!(svg.contains(">simulated<"), "the legend");
}

#[test]
fn bending_resumes_from_its_checkpoint_to_the_same_csv() {
    let (through, first, resumed) = (out_dir("through"), out_dir("first-half"), out_dir("resumed"));
    let bending = |pressures: &str, dir: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["simulate", "bending", "--pressures-kpa", pressures, "--refine", "0"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", dir.to_str().unwrap()]);
        anguilla(&args)
    };
    assert!(bending("2:6:2", &through, &[]).status.success());
    let o = bending("2:4:2", &first, &["--checkpoint", "--max-newton-iterations", "30"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let checkpoint = first.join("checkpoint.json");
    let o = bending("2:6:2", &resumed, &["--resume", checkpoint.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = |dir: &std::path::Path| std::fs::read_to_string(dir.join("bending.csv")).unwrap();
    assert_eq!(csv(&resumed), csv(&through));
    assert_eq!(csv(&resumed).lines().count(), 4);

    let o = bending("2:6:2", &out_dir("other-loading"), &["--one-chamber", "--resume", checkpoint.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("push-pull loading is true there, false here"), "{err}");
    let o = bending("2:6:2", &out_dir("no-file"), &["--resume", "no-such-checkpoint.json"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--resume") && err.contains("no-such-checkpoint.json"), "{err}");
    let o = bending("2:6:2", &out_dir("zero-iterations"), &["--max-newton-iterations", "0"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--max-newton-iterations"));
}

#[test]
fn bending_with_stability_checks_or_two_threads_reports_the_same_stable_curve() {
    let bending = |dir: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["simulate", "bending", "--pressures-kpa", "2:6:2", "--refine", "0"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", dir.to_str().unwrap()]);
        anguilla(&args)
    };
    let csv = |dir: &std::path::Path| std::fs::read_to_string(dir.join("bending.csv")).unwrap();
    let (plain, checked, threaded) = (out_dir("plain"), out_dir("seek-stable"), out_dir("two-threads"));
    assert!(bending(&plain, &[]).status.success());
    // Every state of this path is stable, so checking only adds factorizations: the same bits.
    let o = bending(&checked, &["--seek-stable"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(csv(&checked), csv(&plain));
    // Two threads may change the last bits of the factor, not the curve.
    let o = bending(&threaded, &["--threads", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let values = |text: String| -> Vec<f64> {
        text.lines().skip(1).flat_map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect::<Vec<_>>()).collect()
    };
    let (a, b) = (values(csv(&plain)), values(csv(&threaded)));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-8 * x.abs().max(1e-12), "{x} against {y}");
    }
    let o = bending(&out_dir("zero-threads"), &["--threads", "0"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--threads"));
}

#[test]
fn bending_on_divided_meshes_matches_the_levels_and_refuses_bad_divisions() {
    let bending = |dir: &std::path::Path, mesh: &[&str]| {
        let mut args = vec!["simulate", "bending", "--pressures-kpa", "2:4:2"];
        args.extend_from_slice(mesh);
        args.extend_from_slice(&["--out", dir.to_str().unwrap()]);
        anguilla(&args)
    };
    let csv = |dir: &std::path::Path| std::fs::read_to_string(dir.join("bending.csv")).unwrap();
    let (level, divided) = (out_dir("level-0"), out_dir("one-division"));
    assert!(bending(&level, &["--refine", "0"]).status.success());
    // One division per block edge is level 0's mesh: the same curve, bit for bit.
    let o = bending(&divided, &["--divisions", "1", "--checkpoint"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(csv(&divided), csv(&level));
    for bad in ["0", "9"] {
        let o = bending(&out_dir(&format!("divisions-{bad}")), &["--divisions", bad]);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&format!("{bad} divisions per block edge")), "{err}");
    }
    // A checkpoint of one mesh is refused on another, naming the mesh.
    let checkpoint = divided.join("checkpoint.json");
    let o = bending(&out_dir("other-mesh"), &["--divisions", "2", "--resume", checkpoint.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("the mesh (divisions per block edge) is 1 there, 2 here"), "{err}");
}
