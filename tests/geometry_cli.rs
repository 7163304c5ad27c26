//! `anguilla geometry` end to end: the files CLI.md fixes, their contents re-read (VTK round
//! trip against the JSON counts and tags), and bad input as clean errors with `error.txt`.

use anguilla::models::io::{CellType, DataValues, read_vtu};
use std::path::PathBuf;
use std::process::Command;

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("anguilla-geometry-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn anguilla(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_anguilla")).args(args).output().expect("the binary runs")
}

#[test]
fn writes_the_fixed_files_and_they_read_back() {
    let dir = out_dir("ok");
    let d = dir.to_str().unwrap();
    let t = std::time::Instant::now();
    let out = anguilla(&[
        "geometry",
        "--out",
        d,
        "--height-m",
        "0.0793",
        "--width-deltas-m",
        "5.731e-3,-6.657e-3,-7.965e-3,-8.003e-3",
        "--refine",
        "0",
    ]);
    eprintln!("anguilla geometry --refine 0 took {:?}", t.elapsed());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("geometry.json")).unwrap()).unwrap();
    for key in [
        "body_length_m",
        "mid_height_m",
        "mid_width_m",
        "width_deltas_m",
        "module_length_m",
        "module_solid_volume_m3",
        "chamber_volumes_m3",
        "n_fem_nodes",
        "n_fem_elements",
        "n_fem_dofs",
        "n_panels",
        "refine",
    ] {
        assert!(json.get(key).is_some(), "geometry.json lacks {key}");
    }
    assert_eq!(json["provenance"]["seed"], 0);
    assert!(json["provenance"]["command"].as_str().unwrap().contains("geometry"));
    assert!((json["mid_height_m"].as_f64().unwrap() - 0.0793).abs() < 1e-10);
    assert!((json["body_length_m"].as_f64().unwrap() - 0.45059).abs() < 5e-4);
    assert_eq!(json["width_deltas_m"][3].as_f64().unwrap(), -8.003e-3);
    assert_eq!(json["n_panels"], 456);
    assert_eq!(json["refine"], 0);
    let levels = json["refine_levels"].as_array().unwrap();
    assert!(levels.len() >= 3);
    assert_eq!(levels[0]["n_fem_nodes"], json["n_fem_nodes"]);

    let module = read_vtu(&dir.join("module.vtu")).unwrap();
    let n_nodes = json["n_fem_nodes"].as_u64().unwrap() as usize;
    let n_cells = json["n_fem_elements"].as_u64().unwrap() as usize;
    assert_eq!(module.points.len(), n_nodes);
    assert_eq!(module.cell_types.iter().filter(|&&t| t == CellType::Hexahedron).count(), n_cells);
    let Some(DataValues::Int32(tags)) = module.cell_array("tag").map(|a| a.values.clone()) else {
        panic!("module.vtu has no integer tag array")
    };
    for code in [1, 2, 3, 11, 12, 20] {
        assert!(tags.contains(&code), "tag {code} missing");
    }
    assert!(module.point_array("displacement_m").is_some());
    let panels = read_vtu(&dir.join("body_panels.vtu")).unwrap();
    assert_eq!(panels.cell_types.len(), 456);
    assert_eq!(panels.points.len(), 39 * 13);
    let svg = std::fs::read_to_string(dir.join("cross_sections.svg")).unwrap();
    assert!(svg.contains(">baseline<") && svg.contains(">design<"));
    assert!(!dir.join("error.txt").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_is_a_clean_error() {
    let dir = out_dir("bad");
    let d = dir.to_str().unwrap();
    let out = anguilla(&["geometry", "--out", d, "--height-m", "5.0"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--height-m = 5 is outside its bounds"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let entries: Vec<_> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).filter(|n| n != ".anguilla.lock").collect();
    assert_eq!(entries, vec![std::ffi::OsString::from("error.txt")]);
    assert!(std::fs::read_to_string(dir.join("error.txt")).unwrap().contains("--height-m"));

    let out = anguilla(&["geometry", "--out", d, "--width-deltas-m", "0,0,0.03,0"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--width-deltas-m[3]"));

    let out = anguilla(&["geometry", "--out", d, "--refine", "12"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("refinement level 12") && err.contains("budget"), "{err}");

    let out = anguilla(&["geometry", "--out", d, "--width-deltas-m", "0,0,0"]);
    assert_eq!(out.status.code(), Some(2), "a wrong count is a usage error");
    std::fs::remove_dir_all(&dir).unwrap();
}
