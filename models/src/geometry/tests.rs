//! Tests of the assembled eel geometry: baseline facts, the design chain, meshes.

use super::*;

#[test]
fn baseline_body_facts() {
    let t = std::time::Instant::now();
    let body = eel_body(&EelBodyOptions::default()).unwrap();
    eprintln!("body built in {:?}; fits {:?} {:?}", t.elapsed(), body.profile_fit, body.section_fit);
    let v = &body.volume;
    let nose = v.evaluate([1.0, 0.5, 0.5]);
    let tail = v.evaluate([0.0, 0.5, 0.5]);
    eprintln!("nose {nose:?} tail {tail:?} length {}", nose[0] - tail[0]);
    for x in [-0.06, -0.05, 0.0, 0.04, 0.08, 0.12, 0.2, 0.225] {
        let u = (x + 0.1735) / 0.45059;
        let top = v.evaluate([u, 1.0, 0.5]);
        let bot = v.evaluate([u, 0.0, 0.5]);
        let l = v.evaluate([u, 0.5, 0.0]);
        let r = v.evaluate([u, 0.5, 1.0]);
        eprintln!("x {x}: height {:.5} mm width {:.5} mm", (top[1] - bot[1]) * 1e3, (r[2] - l[2]) * 1e3);
    }
    let t = std::time::Instant::now();
    eprintln!("volume {} m3 in {:?}", v.volume_m3(), t.elapsed());
}

#[test]
fn section_fit_error_map() {
    let body = eel_body(&EelBodyOptions::default()).unwrap();
    let v = &body.volume;
    let u = (0.08 + 0.1735) / 0.45059;
    let mut worst = Vec::new();
    for i in 0..=40 {
        for j in 0..=40 {
            let (a, b) = (i as f64 / 40.0, j as f64 / 40.0);
            let x = v.evaluate([u, a, b]);
            let [e, z] = unit_section(a, b, body.band);
            let err = ((x[1] - 0.03335 * e).powi(2) + (x[2] - 0.0201 * z).powi(2)).sqrt();
            worst.push((err, a, b));
        }
    }
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    eprintln!("{:?}", &worst[..10]);
}

#[test]
fn module_mesh_levels() {
    let d = ModuleDimensions::default();
    for level in 0..=2 {
        let t = std::time::Instant::now();
        let m = module_mesh(&d, level, DEFAULT_MESH_BUDGET_BYTES).unwrap();
        let vl = m.enclosed_volume_m3_at(&m.nodes, FacetTag::LeftChamber);
        let vr = m.enclosed_volume_m3_at(&m.nodes, FacetTag::RightChamber);
        let vs = m.volume_m3_at(&m.nodes);
        eprintln!(
            "level {level}: {} nodes {} cells {} facets {} clamp nodes, jac {:?}, chambers {vl:.6e} {vr:.6e} (analytic {:.6e}), solid {vs:.6e} (analytic {:.6e}) in {:?}",
            m.n_nodes(),
            m.n_cells(),
            m.facets.len(),
            m.clamp_nodes.len(),
            m.min_corner_jacobian(),
            d.chamber_volume_m3(),
            d.solid_volume_m3(),
            t.elapsed()
        );
    }
}
