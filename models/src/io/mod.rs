//! File formats: VTK XML unstructured grids (.vtu) for ParaView, Gmsh .msh 4.1 import, SVG
//! plots, and atomic file writing.
//!
//! - `vtk`: [`UnstructuredGrid`], [`write_vtu`] and [`read_vtu`] (ASCII, any mix of cells).
//! - `gmsh`: [`read_msh`], nodes, elements and physical tags of a .msh 4.1 ASCII file.
//! - `svg`: [`LinePlot`], hand-written SVG line plots (cross-sections, curves).
//! - `error`: [`IoError`].

mod error;
mod gmsh;
mod svg;
mod vtk;

pub use error::IoError;
pub use gmsh::{GmshElement, GmshElementKind, GmshMesh, parse_msh, read_msh};
pub use svg::{LinePlot, Series};
pub use vtk::{CellType, DataArray, DataValues, UnstructuredGrid, parse_vtu, read_vtu, write_vtu};

use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` atomically: a temporary file beside it, then a rename.
///
/// # Errors
/// [`IoError::Io`] naming the path.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), IoError> {
    let io = |e: std::io::Error| IoError::Io { path: path.display().to_string(), message: e.to_string() };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(contents).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
}
