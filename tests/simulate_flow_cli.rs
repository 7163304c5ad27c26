//! `anguilla simulate flow` end to end on coarse meshes: the files CLI.md fixes and their
//! columns, summary.json's fields, the ParaView series read back, the sphere's surface
//! pressure against the exact `1 − (9/4) sin²θ`, a 6:1 spheroid's added mass against Lamb's
//! coefficient, a wing's lift at incidence, the boundary layer's columns and separation, and
//! bad input as one-line errors with only `error.txt` left in `--out`.

use anguilla::models::io::{DataValues, read_vtu};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("anguilla-flow-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn anguilla(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anguilla")).args(args).output().expect("the binary runs")
}

fn flow(dir: &Path, args: &[&str]) -> Output {
    let mut all = vec!["simulate", "flow", "--out", dir.to_str().unwrap()];
    all.extend_from_slice(args);
    let t = std::time::Instant::now();
    let out = anguilla(&all);
    eprintln!("anguilla {} took {:?}", all.join(" "), t.elapsed());
    out
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The CSV's header and rows (every cell a number).
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap_or_else(|_| panic!("{path:?}: cell '{c}'"))).collect())
        .collect();
    for r in &rows {
        assert_eq!(r.len(), header.len());
        assert!(r.iter().all(|v| v.is_finite()), "{path:?}: a non-finite cell in {r:?}");
    }
    (header, rows)
}

fn column(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

fn float_cells(grid: &anguilla::models::io::UnstructuredGrid, name: &str) -> Vec<f64> {
    match &grid.cell_array(name).unwrap_or_else(|| panic!("no cell array {name}")).values {
        DataValues::Float64(v) => v.clone(),
        DataValues::Int32(_) => panic!("{name} is not Float64"),
    }
}

#[test]
fn sphere_steady_files_columns_and_exact_surface_pressure() {
    let dir = out_dir("sphere");
    let out = flow(&dir, &["--body", "sphere:1", "--panels", "200", "--speed-m-s", "2"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["surface.csv", "forces.csv", "summary.json", "flow.pvd", "forces.svg", "frames/flow_0000.vtu"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    assert!(!dir.join("error.txt").exists());
    let (h, rows) = csv(&dir.join("surface.csv"));
    let fixed = ["x_m", "y_m", "z_m", "nx", "ny", "nz", "area_m2", "cp", "mu", "sigma", "ue_m_s"];
    assert_eq!(&h[..fixed.len()], &fixed.map(String::from));
    let s = summary(&dir);
    let n = s["panels"].as_u64().unwrap() as usize;
    assert_eq!(rows.len(), n);
    assert!((150..=260).contains(&n), "{n} panels for 200 aimed at");
    // Cp against 1 − (9/4) sin²θ, θ from the x axis at the panel centre; the surface speed
    // against (3/2) U sin θ.
    let (x, cp, ue) = (column(&h, "x_m"), column(&h, "cp"), column(&h, "ue_m_s"));
    let (mut sq, mut sq_ue) = (0.0, 0.0);
    for r in &rows {
        let rad = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let sin2 = 1.0 - (r[x] / rad).powi(2);
        sq += (r[cp] - (1.0 - 2.25 * sin2)).powi(2);
        sq_ue += (r[ue] - 1.5 * 2.0 * sin2.sqrt()).powi(2);
    }
    let rms = (sq / n as f64).sqrt();
    let rms_ue = (sq_ue / n as f64).sqrt();
    eprintln!("sphere, {n} panels: Cp RMS error {rms:.4}, surface speed RMS error {rms_ue:.4} m/s");
    assert!(rms < 0.05, "Cp RMS error {rms}");
    assert!(rms_ue < 0.1, "surface speed RMS error {rms_ue}");
    // Outward normals: n·(centre) > 0 on a sphere about the origin.
    let nx = column(&h, "nx");
    assert!(rows.iter().all(|r| r[nx] * r[0] + r[nx + 1] * r[1] + r[nx + 2] * r[2] > 0.0));
    // Closed body, steady potential flow: no drag (d'Alembert) to the mesh's accuracy.
    let (fh, frows) = csv(&dir.join("forces.csv"));
    assert_eq!(&fh[..8], &["t_s", "fx_n", "fy_n", "fz_n", "drag_n", "lift_n", "cd", "cl"].map(String::from));
    assert_eq!(frows.len(), 1);
    for key in [
        "body",
        "motion",
        "panels",
        "steps",
        "speed_m_s",
        "reference_area_m2",
        "reference_length_m",
        "drag_mean_n",
        "lift_mean_n",
        "cd_mean",
        "cl_mean",
        "added_mass_kg",
        "separation",
        "t_solve_s",
    ] {
        assert!(s.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(s["body"], "sphere:1");
    assert_eq!(s["motion"], "steady");
    assert_eq!(s["steps"], 1);
    assert!(s["added_mass_kg"].is_null() && s["separation"].is_null());
    assert!((s["reference_area_m2"].as_f64().unwrap() - std::f64::consts::PI / 4.0).abs() < 1e-12);
    assert!(s["cd_mean"].as_f64().unwrap().abs() < 0.02, "cd {}", s["cd_mean"]);
    assert_eq!(s["provenance"]["seed"], 0);
    assert!(s["provenance"]["command"].as_str().unwrap().contains("simulate flow"));
    // The ParaView series: one frame with the per-panel fields, no wake.
    let pvd = std::fs::read_to_string(dir.join("flow.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 1);
    assert!(pvd.contains("file=\"frames/flow_0000.vtu\""));
    let grid = read_vtu(&dir.join("frames/flow_0000.vtu")).unwrap();
    assert_eq!(grid.cell_types.len(), n);
    let vtu_cp = float_cells(&grid, "cp");
    for (a, r) in vtu_cp.iter().zip(&rows) {
        assert!((a - r[cp]).abs() <= 1e-12 * (1.0 + a.abs()));
    }
    assert_eq!(float_cells(&grid, "velocity_m_s").len(), 3 * n);
    assert!(grid.cell_array("mu").is_some() && grid.cell_array("part").is_some());
    let svg = std::fs::read_to_string(dir.join("forces.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("drag"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Lamb's axial added-mass coefficient of a prolate spheroid of length/diameter `ratio`.
fn lamb_k1(ratio: f64) -> f64 {
    let e = (1.0 - 1.0 / (ratio * ratio)).sqrt();
    let alpha0 = 2.0 * (1.0 - e * e) / e.powi(3) * (0.5 * ((1.0 + e) / (1.0 - e)).ln() - e);
    alpha0 / (2.0 - alpha0)
}

#[test]
fn spheroid_acceleration_gives_lambs_added_mass() {
    let dir = out_dir("spheroid");
    let out = flow(&dir, &["--body", "spheroid:6:1", "--motion", "accelerate:2", "--panels", "300", "--steps", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let volume = std::f64::consts::PI / 6.0 * 6.0;
    let exact = lamb_k1(6.0) * 1000.0 * volume;
    let m = s["added_mass_kg"].as_f64().unwrap();
    eprintln!(
        "6:1 spheroid, {} panels: added mass {m:.3} kg, Lamb {exact:.3} kg ({:+.2} %), k = {}",
        s["panels"],
        100.0 * (m / exact - 1.0),
        s["added_mass_coefficient"]
    );
    assert!((lamb_k1(6.0) - 0.04518).abs() < 5e-5);
    // −1.9 % at 300 panels against the exact volume (the panels enclose 2.8 % less).
    assert!((m / exact - 1.0).abs() < 0.03, "added mass {m} kg against Lamb's {exact} kg");
    let (_, rows) = csv(&dir.join("forces.csv"));
    assert_eq!(rows.len(), 3);
    let pvd = std::fs::read_to_string(dir.join("flow.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 3);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wing_at_incidence_lifts_and_sheds_a_wake() {
    let dir = out_dir("wing");
    let out = flow(&dir, &["--body", "wing:4:12", "--motion", "alpha:5", "--panels", "100", "--chord-m", "0.5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let cl = s["cl_mean"].as_f64().unwrap();
    let alpha = 5f64.to_radians();
    // Lifting-surface slope at AR 4 is 3.63 per radian; a coarse thick wing is near it.
    eprintln!("wing AR 4, {} panels: C_L {cl:.4} at 5° ({:.3} per radian)", s["panels"], cl / alpha);
    assert!(s["lift_mean_n"].as_f64().unwrap() > 0.0);
    assert!(cl / alpha > 0.7 * 3.63 && cl / alpha < 1.3 * 3.63, "C_L slope {}", cl / alpha);
    assert!((s["reference_area_m2"].as_f64().unwrap() - 4.0 * 0.25).abs() < 1e-12);
    assert!((s["reference_length_m"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    let grid = read_vtu(&dir.join("frames/flow_0000.vtu")).unwrap();
    let Some(DataValues::Int32(part)) = grid.cell_array("part").map(|a| a.values.clone()) else { panic!("no part") };
    let n_wake = part.iter().filter(|&&p| p == 1).count();
    assert!(n_wake > 0, "no wake cells");
    // The wake's cells carry the shed strength (the circulation, positive lift: nonzero).
    let mu = float_cells(&grid, "mu");
    assert!(mu.iter().zip(&part).filter(|(_, p)| **p == 1).any(|(m, _)| m.abs() > 1e-6));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn viscous_wing_heave_writes_the_boundary_layer_and_a_growing_wake() {
    let dir = out_dir("heave");
    let out = flow(
        &dir,
        &[
            "--body",
            "wing:6:12",
            "--motion",
            "heave:0.05:0.5",
            "--panels",
            "64",
            "--cycles",
            "1",
            "--steps-per-cycle",
            "8",
            "--viscous",
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (h, rows) = csv(&dir.join("surface.csv"));
    for c in ["theta_m", "cf", "separated"] {
        column(&h, c);
    }
    let (theta, cf, line) = (column(&h, "theta_m"), column(&h, "cf"), column(&h, "bl_line"));
    let covered: Vec<&Vec<f64>> = rows.iter().filter(|r| r[line] >= 0.0).collect();
    assert!(!covered.is_empty());
    assert!(covered.iter().all(|r| r[theta] > 0.0 && r[cf] >= 0.0));
    let s = summary(&dir);
    let sep = s["separation"].as_array().unwrap();
    assert!(!sep.is_empty());
    for e in sep {
        assert!(e["side"] == "upper" || e["side"] == "lower", "{e}");
        assert!(e.get("strip").is_some() && e.get("separated").is_some());
    }
    assert_eq!(s["steps"], 8);
    assert!(s["friction_drag_mean_n"].as_f64().unwrap() > 0.0, "friction drags");
    let (fh, frows) = csv(&dir.join("forces.csv"));
    let t = column(&fh, "t_s");
    assert!(frows.windows(2).all(|w| w[1][t] > w[0][t]));
    // Frame k has k + 1 shed wake rows.
    let parts = |k: usize| {
        let g = read_vtu(&dir.join(format!("frames/flow_{k:04}.vtu"))).unwrap();
        let Some(DataValues::Int32(part)) = g.cell_array("part").map(|a| a.values.clone()) else { panic!() };
        part.iter().filter(|&&p| p == 1).count()
    };
    let (first, last) = (parts(0), parts(7));
    assert!(first > 0 && last == 8 * first, "wake cells: {first} in frame 0, {last} in frame 7");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sphere_boundary_layer_separates_past_the_equator() {
    let dir = out_dir("sphere-bl");
    let out = flow(&dir, &["--body", "sphere:0.1", "--panels", "400", "--viscous"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let sep = s["separation"].as_array().unwrap();
    let angles: Vec<f64> = sep
        .iter()
        .map(|e| {
            assert_eq!(e["side"], "meridian");
            180.0 * e["arc_fraction"].as_f64().expect("every meridian separates")
        })
        .collect();
    let mean = angles.iter().sum::<f64>() / angles.len() as f64;
    eprintln!("sphere laminar separation (planar Thwaites on the panel speeds): {mean:.1}° from the front");
    // Thwaites on Ue ∝ sin φ separates near 104.5°; a coarse panel speed moves it a little.
    assert!((95.0..115.0).contains(&mean), "separation at {mean}°");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs a failing command and checks: exit code, one line on stderr naming `flag`, and
/// nothing in `--out` but error.txt (and the run lock).
fn fails(name: &str, args: &[&str], code: i32, flag: &str) {
    let dir = out_dir(name);
    let out = flow(&dir, args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{name}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{name}: {stderr}");
    assert!(stderr.contains(flag), "{name}: '{stderr}' does not name {flag}");
    let error = std::fs::read_to_string(dir.join("error.txt")).unwrap();
    assert_eq!(error.lines().count(), 1);
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().all(|n| n == "error.txt" || n == ".anguilla.lock"), "{name}: left {names:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_one_line_naming_the_flag_and_leaves_only_error_txt() {
    fails("unknown-body", &["--body", "cube:1"], 1, "--body");
    fails("malformed-body", &["--body", "sphere:1x"], 1, "--body");
    fails("wing-args", &["--body", "wing:6"], 1, "--body");
    fails("unknown-motion", &["--body", "sphere:1", "--motion", "wobble:3"], 1, "--motion");
    fails("malformed-motion", &["--body", "wing:6:12", "--motion", "heave:0.1:k"], 1, "--motion");
    fails("negative-size", &["--body", "sphere:-1"], 1, "--body");
    fails("zero-thickness", &["--body", "wing:6:0"], 1, "--body");
    fails("zero-speed", &["--body", "sphere:1", "--speed-m-s", "0"], 1, "--speed-m-s");
    fails("alpha-on-sphere", &["--body", "sphere:1", "--motion", "alpha:5"], 1, "--motion");
    fails("accelerate-on-wing", &["--body", "wing:6:12", "--motion", "accelerate:1"], 1, "--motion");
    fails("chord-on-sphere", &["--body", "sphere:1", "--chord-m", "2"], 1, "--chord-m");
    fails("too-many-panels", &["--body", "sphere:1", "--panels", "100000000000"], 1, "--panels");
    fails(
        "too-many-steps",
        &["--body", "wing:6:12", "--motion", "heave:0.1:1", "--cycles", "1000000000"],
        1,
        "--panels",
    );
    fails("panels-not-a-number", &["--body", "sphere:1", "--panels", "many"], 2, "--panels");
}

#[test]
fn a_failed_run_keeps_an_earlier_result_and_a_rerun_replaces_the_frames() {
    let dir = out_dir("rerun");
    let ok =
        flow(&dir, &["--body", "wing:4:12", "--motion", "impulsive:4", "--panels", "36", "--chords-travelled", "0.5"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let frames = |d: &Path| std::fs::read_dir(d.join("frames")).unwrap().count();
    assert_eq!(frames(&dir), 4);
    let before = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let bad = flow(&dir, &["--body", "wing:4:12", "--motion", "accelerate:1"]);
    assert_eq!(bad.status.code(), Some(1));
    assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), before);
    assert!(dir.join("error.txt").exists());
    let again = flow(&dir, &["--body", "wing:4:12", "--motion", "alpha:4", "--panels", "36"]);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert_eq!(frames(&dir), 1, "the earlier run's frames are replaced");
    assert!(!dir.join("error.txt").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
