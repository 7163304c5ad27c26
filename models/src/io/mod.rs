//! File formats: VTK XML unstructured grids (.vtu) for ParaView, Gmsh .msh 4.1 import, SVG
//! plots, CSV records, and atomic file writing.
//!
//! - `vtk`: [`UnstructuredGrid`], [`write_vtu`] and [`read_vtu`] (ASCII, any mix of cells).
//! - `gmsh`: [`read_msh`], nodes, elements and physical tags of a .msh 4.1 ASCII file.
//! - `svg`: [`LinePlot`], SVG line plots (cross-sections, curves) drawn with `plotters`.
//! - `csv`: [`read_csv_records`], the records of a measured-data CSV through the `csv` crate.
//! - `progress`: [`progress_bar`] and [`progress_spinner`], on stderr and hidden off a terminal.
//! - `error`: [`IoError`].

mod csv;
mod error;
mod gmsh;
mod progress;
mod svg;
mod vtk;

pub use csv::{CsvRecord, read_csv_records};
pub use error::IoError;
pub use gmsh::{GmshElement, GmshElementKind, GmshMesh, parse_msh, read_msh};
pub use indicatif::ProgressBar;
pub use progress::{progress_bar, progress_spinner};
pub use svg::{LinePlot, Series};
pub use vtk::{CellType, DataArray, DataValues, UnstructuredGrid, parse_vtu, read_vtu, write_vtu};

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `contents` to `path` atomically: a temporary file beside it (named for this process
/// and call, so concurrent writers never share one), synced, then renamed over `path`. The one
/// atomic writer of the workspace: the CLI's results, checkpoints, plots and meshes all go
/// through it.
///
/// # Errors
/// [`IoError::Io`] naming the path; the temporary file is removed.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), IoError> {
    static CALLS: AtomicU64 = AtomicU64::new(0);
    let io = |e: std::io::Error| IoError::Io { path: path.display().to_string(), message: e.to_string() };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let call = CALLS.fetch_add(1, Ordering::Relaxed);
    let tmp = path.with_file_name(format!(".{name}.tmp-{}-{call}", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(io)
}
