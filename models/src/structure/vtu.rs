//! A minimal VTK unstructured-grid writer (ASCII `.vtu`) for solutions: reference mesh,
//! displacement as point data, region and largest principal stretch as cell data. (The
//! geometry model's `io/vtk` writer replaces it when it lands.)

use super::StructureError;
use super::assemble::Assembly;
use super::element::CellShape;
use super::outputs::max_principal_stretch;
use std::fmt::Write as _;

/// The `.vtu` document of a solution `u_free` of `asm`.
///
/// # Errors
/// [`StructureError::Domain`] for an inverted cell.
pub fn solution_vtu(asm: &Assembly, u_free: &[f64]) -> Result<String, StructureError> {
    let mesh = &asm.problem().mesh;
    let mut u = vec![0.0; 3 * mesh.n_nodes()];
    asm.expand(u_free, &mut u);
    let stretch = max_principal_stretch(asm, u_free)?;
    let (vtk_type, n) = match mesh.shape {
        CellShape::Hex8 => (12, 8),
        CellShape::Tet4 => (10, 4),
    };
    let mut s = String::new();
    let nc = mesh.n_cells();
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>"
    );
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{nc}\">", mesh.n_nodes());
    s.push_str("<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for x in &mesh.nodes_m {
        let _ = writeln!(s, "{:e} {:e} {:e}", x[0], x[1], x[2]);
    }
    s.push_str("</DataArray></Points>\n<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for c in 0..nc {
        let ids: Vec<String> = mesh.cell(c).iter().map(|v| v.to_string()).collect();
        let _ = writeln!(s, "{}", ids.join(" "));
    }
    s.push_str("</DataArray><DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    for c in 0..nc {
        let _ = write!(s, "{} ", n * (c + 1));
    }
    s.push_str("\n</DataArray><DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for _ in 0..nc {
        let _ = write!(s, "{vtk_type} ");
    }
    s.push_str("\n</DataArray></Cells>\n<PointData Vectors=\"displacement_m\"><DataArray type=\"Float64\" Name=\"displacement_m\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for k in 0..mesh.n_nodes() {
        let _ = writeln!(s, "{:e} {:e} {:e}", u[3 * k], u[3 * k + 1], u[3 * k + 2]);
    }
    s.push_str("</DataArray></PointData>\n<CellData><DataArray type=\"Int32\" Name=\"region\" format=\"ascii\">\n");
    for r in &mesh.regions {
        let _ = write!(s, "{r} ");
    }
    s.push_str("\n</DataArray><DataArray type=\"Float64\" Name=\"max_principal_stretch\" format=\"ascii\">\n");
    for v in &stretch {
        let _ = write!(s, "{v:e} ");
    }
    s.push_str("\n</DataArray></CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    Ok(s)
}
