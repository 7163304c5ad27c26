//! VTK XML unstructured grids (.vtu, ASCII): points, any mix of vertex/line/triangle/quad/
//! tetrahedron/hexahedron cells, and point and cell data arrays (Float64 or Int32, any number
//! of components). The reader takes ASCII files as this module and ParaView's ASCII option
//! write them; binary and appended data are refused with a message.

use super::error::IoError;
use std::fmt::Write as _;
use std::path::Path;

/// A VTK cell type (the codes of `vtkCellType.h`).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum CellType {
    /// `VTK_VERTEX` (1), 1 node.
    Vertex,
    /// `VTK_LINE` (3), 2 nodes.
    Line,
    /// `VTK_TRIANGLE` (5), 3 nodes.
    Triangle,
    /// `VTK_QUAD` (9), 4 nodes.
    Quad,
    /// `VTK_TETRA` (10), 4 nodes.
    Tetra,
    /// `VTK_HEXAHEDRON` (12), 8 nodes.
    Hexahedron,
}

impl CellType {
    /// The VTK code.
    pub fn code(self) -> u8 {
        match self {
            CellType::Vertex => 1,
            CellType::Line => 3,
            CellType::Triangle => 5,
            CellType::Quad => 9,
            CellType::Tetra => 10,
            CellType::Hexahedron => 12,
        }
    }

    /// The type of a VTK code, if supported.
    pub fn from_code(code: u8) -> Option<CellType> {
        Some(match code {
            1 => CellType::Vertex,
            3 => CellType::Line,
            5 => CellType::Triangle,
            9 => CellType::Quad,
            10 => CellType::Tetra,
            12 => CellType::Hexahedron,
            _ => return None,
        })
    }

    /// Nodes per cell.
    pub fn n_nodes(self) -> usize {
        match self {
            CellType::Vertex => 1,
            CellType::Line => 2,
            CellType::Triangle => 3,
            CellType::Quad | CellType::Tetra => 4,
            CellType::Hexahedron => 8,
        }
    }
}

/// Values of a data array.
#[derive(Clone, Debug, PartialEq)]
pub enum DataValues {
    /// Floating point (`Float64`).
    Float64(Vec<f64>),
    /// Integers (`Int32`).
    Int32(Vec<i32>),
}

impl DataValues {
    fn len(&self) -> usize {
        match self {
            DataValues::Float64(v) => v.len(),
            DataValues::Int32(v) => v.len(),
        }
    }
}

/// A named point or cell data array with `components` values per point or cell.
#[derive(Clone, Debug, PartialEq)]
pub struct DataArray {
    /// The array's name.
    pub name: String,
    /// Values per point or cell (1 for scalars, 3 for vectors).
    pub components: usize,
    /// The values, point- or cell-major.
    pub values: DataValues,
}

/// An unstructured grid: points, cells and data.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UnstructuredGrid {
    /// Point coordinates.
    pub points: Vec<[f64; 3]>,
    /// One type per cell.
    pub cell_types: Vec<CellType>,
    /// The cells' point indices, concatenated.
    pub connectivity: Vec<usize>,
    /// Point data arrays.
    pub point_data: Vec<DataArray>,
    /// Cell data arrays.
    pub cell_data: Vec<DataArray>,
}

impl UnstructuredGrid {
    /// Appends a cell.
    ///
    /// # Panics
    /// If the number of nodes does not match the type (a caller bug).
    #[track_caller]
    pub fn push_cell(&mut self, kind: CellType, nodes: &[usize]) {
        assert_eq!(nodes.len(), kind.n_nodes(), "{kind:?} has {} nodes, got {}", kind.n_nodes(), nodes.len());
        self.cell_types.push(kind);
        self.connectivity.extend_from_slice(nodes);
    }

    /// The node lists of all cells.
    pub fn cells(&self) -> Vec<(CellType, &[usize])> {
        let mut out = Vec::with_capacity(self.cell_types.len());
        let mut at = 0;
        for &t in &self.cell_types {
            out.push((t, &self.connectivity[at..at + t.n_nodes()]));
            at += t.n_nodes();
        }
        out
    }

    /// The point data array named `name`.
    pub fn point_array(&self, name: &str) -> Option<&DataArray> {
        self.point_data.iter().find(|a| a.name == name)
    }

    /// The cell data array named `name`.
    pub fn cell_array(&self, name: &str) -> Option<&DataArray> {
        self.cell_data.iter().find(|a| a.name == name)
    }

    /// Checks sizes: connectivity against cell types and points, data arrays against counts.
    ///
    /// # Errors
    /// [`IoError::Parse`] (line 0) describing the first inconsistency.
    pub fn validate(&self) -> Result<(), IoError> {
        let bad = |m: String| Err(IoError::Parse { path: "<grid>".into(), line: 0, message: m });
        let need: usize = self.cell_types.iter().map(|t| t.n_nodes()).sum();
        if need != self.connectivity.len() {
            return bad(format!("connectivity has {} entries, the cell types need {need}", self.connectivity.len()));
        }
        if let Some(&n) = self.connectivity.iter().find(|&&n| n >= self.points.len()) {
            return bad(format!("a cell uses point {n} of {}", self.points.len()));
        }
        for (arrays, count, what) in
            [(&self.point_data, self.points.len(), "point"), (&self.cell_data, self.cell_types.len(), "cell")]
        {
            for a in arrays.iter() {
                if a.components == 0 || a.values.len() != a.components * count {
                    return bad(format!(
                        "{what} array {} has {} values for {count} {what}s of {} components",
                        a.name,
                        a.values.len(),
                        a.components
                    ));
                }
            }
        }
        Ok(())
    }

    /// The grid as VTK XML text.
    ///
    /// # Errors
    /// As [`validate`](Self::validate).
    pub fn to_vtu_string(&self) -> Result<String, IoError> {
        self.validate()?;
        let mut s = String::new();
        s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n");
        let _ = writeln!(
            s,
            "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
            self.points.len(),
            self.cell_types.len()
        );
        for (tag, arrays) in [("PointData", &self.point_data), ("CellData", &self.cell_data)] {
            let _ = writeln!(s, "      <{tag}>");
            for a in arrays.iter() {
                write_array(&mut s, &a.name, a.components, &a.values);
            }
            let _ = writeln!(s, "      </{tag}>");
        }
        s.push_str("      <Points>\n");
        let coords: Vec<f64> = self.points.iter().flatten().copied().collect();
        write_array(&mut s, "Points", 3, &DataValues::Float64(coords));
        s.push_str("      </Points>\n      <Cells>\n");
        write_ints(&mut s, "connectivity", "Int64", self.connectivity.iter().map(|&v| v as i64));
        let mut offsets = Vec::with_capacity(self.cell_types.len());
        let mut at = 0i64;
        for t in &self.cell_types {
            at += t.n_nodes() as i64;
            offsets.push(at);
        }
        write_ints(&mut s, "offsets", "Int64", offsets.into_iter());
        write_ints(&mut s, "types", "UInt8", self.cell_types.iter().map(|t| t.code() as i64));
        s.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
        Ok(s)
    }
}

fn write_array(s: &mut String, name: &str, components: usize, values: &DataValues) {
    let ty = match values {
        DataValues::Float64(_) => "Float64",
        DataValues::Int32(_) => "Int32",
    };
    let _ = writeln!(
        s,
        "        <DataArray type=\"{ty}\" Name=\"{}\" NumberOfComponents=\"{components}\" format=\"ascii\">",
        escape(name)
    );
    let per_line = components.max(1) * (6 / components.max(1)).max(1);
    match values {
        DataValues::Float64(v) => {
            for chunk in v.chunks(per_line) {
                s.push_str("          ");
                for (k, x) in chunk.iter().enumerate() {
                    if k > 0 {
                        s.push(' ');
                    }
                    // Shortest round-trip representation.
                    let _ = write!(s, "{x:?}");
                }
                s.push('\n');
            }
        }
        DataValues::Int32(v) => {
            for chunk in v.chunks(per_line.max(8)) {
                s.push_str("          ");
                let parts: Vec<String> = chunk.iter().map(|x| x.to_string()).collect();
                s.push_str(&parts.join(" "));
                s.push('\n');
            }
        }
    }
    s.push_str("        </DataArray>\n");
}

fn write_ints(s: &mut String, name: &str, ty: &str, values: impl Iterator<Item = i64>) {
    let _ = writeln!(s, "        <DataArray type=\"{ty}\" Name=\"{name}\" format=\"ascii\">");
    let v: Vec<String> = values.map(|x| x.to_string()).collect();
    for chunk in v.chunks(16) {
        s.push_str("          ");
        s.push_str(&chunk.join(" "));
        s.push('\n');
    }
    s.push_str("        </DataArray>\n");
}

fn escape(name: &str) -> String {
    name.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;").replace('>', "&gt;")
}

fn unescape(name: &str) -> String {
    name.replace("&quot;", "\"").replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")
}

/// Writes `grid` to `path` (atomically).
///
/// # Errors
/// [`IoError`] from validation or the file system.
pub fn write_vtu(path: &Path, grid: &UnstructuredGrid) -> Result<(), IoError> {
    let text = grid.to_vtu_string()?;
    super::write_atomic(path, text.as_bytes())
}

/// Reads an ASCII .vtu file.
///
/// # Errors
/// [`IoError::Io`] if it cannot be read, [`IoError::Parse`] with the line for malformed
/// contents.
pub fn read_vtu(path: &Path) -> Result<UnstructuredGrid, IoError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| IoError::Io { path: path.display().to_string(), message: e.to_string() })?;
    parse_vtu(&text, &path.display().to_string())
}

struct Tag<'a> {
    name: &'a str,
    attrs: Vec<(&'a str, &'a str)>,
    closing: bool,
    self_closing: bool,
    start: usize,
    end: usize,
}

fn next_tag(text: &str, from: usize) -> Option<Tag<'_>> {
    let mut at = from;
    loop {
        let open = text[at..].find('<')? + at;
        if text[open..].starts_with("<?") || text[open..].starts_with("<!--") {
            let close = if text[open..].starts_with("<!--") { "-->" } else { "?>" };
            at = text[open..].find(close)? + open + close.len();
            continue;
        }
        let close = text[open..].find('>')? + open;
        let inner = &text[open + 1..close];
        let closing = inner.starts_with('/');
        let self_closing = inner.ends_with('/');
        let inner = inner.trim_start_matches('/').trim_end_matches('/').trim();
        let name_end = inner.find(char::is_whitespace).unwrap_or(inner.len());
        let name = &inner[..name_end];
        let mut attrs = Vec::new();
        let mut rest = &inner[name_end..];
        while let Some(eq) = rest.find('=') {
            let key = rest[..eq].trim();
            let after = rest[eq + 1..].trim_start();
            let quote = after.chars().next()?;
            let body = &after[1..];
            let endq = body.find(quote)?;
            attrs.push((key, &body[..endq]));
            rest = &body[endq + 1..];
        }
        return Some(Tag { name, attrs, closing, self_closing, start: open, end: close + 1 });
    }
}

/// Parses VTK XML text (`source` names it in errors).
///
/// # Errors
/// [`IoError::Parse`] with the line of the first problem.
pub fn parse_vtu(text: &str, source: &str) -> Result<UnstructuredGrid, IoError> {
    let line_of = |pos: usize| text[..pos.min(text.len())].matches('\n').count() + 1;
    let err = |pos: usize, m: String| IoError::Parse { path: source.to_string(), line: line_of(pos), message: m };
    let mut grid = UnstructuredGrid::default();
    let mut section: Vec<&str> = Vec::new();
    let (mut n_points, mut n_cells) = (None, None);
    let mut conn: Option<Vec<i64>> = None;
    let mut offsets: Option<Vec<i64>> = None;
    let mut types: Option<Vec<i64>> = None;
    let mut saw_file = false;
    let mut at = 0;
    while let Some(tag) = next_tag(text, at) {
        at = tag.end;
        let attr = |k: &str| tag.attrs.iter().find(|(a, _)| *a == k).map(|(_, v)| *v);
        if tag.closing {
            if section.last() == Some(&tag.name) {
                section.pop();
            }
            continue;
        }
        match tag.name {
            "VTKFile" => {
                saw_file = true;
                if attr("type") != Some("UnstructuredGrid") {
                    return Err(err(
                        tag.start,
                        format!("expected type=\"UnstructuredGrid\", found {:?}", attr("type")),
                    ));
                }
            }
            "AppendedData" => {
                return Err(err(tag.start, "appended data is not supported; write the file as ASCII".into()));
            }
            "Piece" => {
                let parse = |k: &str| -> Result<usize, IoError> {
                    attr(k)
                        .and_then(|v| v.trim().parse().ok())
                        .ok_or_else(|| err(tag.start, format!("Piece needs an integer {k}")))
                };
                if n_points.is_some() {
                    return Err(err(tag.start, "only one Piece is supported".into()));
                }
                n_points = Some(parse("NumberOfPoints")?);
                n_cells = Some(parse("NumberOfCells")?);
            }
            "DataArray" => {
                let format = attr("format").unwrap_or("ascii");
                if format != "ascii" {
                    return Err(err(tag.start, format!("DataArray format \"{format}\" is not supported; write ASCII")));
                }
                let ty = attr("type").ok_or_else(|| err(tag.start, "DataArray without a type".into()))?;
                let name = unescape(attr("Name").unwrap_or(""));
                let components: usize = match attr("NumberOfComponents") {
                    Some(c) => c.trim().parse().map_err(|_| err(tag.start, format!("bad NumberOfComponents {c:?}")))?,
                    None => 1,
                };
                let body_end = if tag.self_closing {
                    tag.end
                } else {
                    text[tag.end..]
                        .find("</DataArray>")
                        .map(|p| p + tag.end)
                        .ok_or_else(|| err(tag.start, "DataArray is not closed".into()))?
                };
                let body = if tag.self_closing { "" } else { &text[tag.end..body_end] };
                at = body_end;
                let is_float = matches!(ty, "Float32" | "Float64");
                let mut floats = Vec::new();
                let mut ints = Vec::new();
                let mut pos = tag.end;
                for tok in body.split_whitespace() {
                    let off = text[pos..].find(tok).map(|o| o + pos).unwrap_or(pos);
                    pos = off + tok.len();
                    if is_float {
                        floats.push(
                            tok.parse::<f64>().map_err(|_| err(off, format!("{name}: {tok:?} is not a number")))?,
                        );
                    } else {
                        ints.push(
                            tok.parse::<i64>().map_err(|_| err(off, format!("{name}: {tok:?} is not an integer")))?,
                        );
                    }
                }
                let here = section.last().copied().unwrap_or("");
                match here {
                    "Points" => {
                        if components != 3 || !is_float || floats.len() % 3 != 0 {
                            return Err(err(tag.start, "Points need a float array with 3 components".into()));
                        }
                        grid.points = floats.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
                    }
                    "Cells" => match name.as_str() {
                        "connectivity" => conn = Some(ints),
                        "offsets" => offsets = Some(ints),
                        "types" => types = Some(ints),
                        other => return Err(err(tag.start, format!("unknown Cells array {other:?}"))),
                    },
                    "PointData" | "CellData" => {
                        let values = if is_float {
                            DataValues::Float64(floats)
                        } else {
                            let mut v = Vec::with_capacity(ints.len());
                            for x in ints {
                                v.push(
                                    i32::try_from(x)
                                        .map_err(|_| err(tag.start, format!("{name}: {x} overflows Int32")))?,
                                );
                            }
                            DataValues::Int32(v)
                        };
                        let arr = DataArray { name, components, values };
                        if here == "PointData" { grid.point_data.push(arr) } else { grid.cell_data.push(arr) }
                    }
                    _ => return Err(err(tag.start, "DataArray outside Points, Cells, PointData or CellData".into())),
                }
            }
            other => {
                if !tag.self_closing {
                    section.push(other);
                }
            }
        }
    }
    if !saw_file {
        return Err(err(0, "not a VTK XML file (no VTKFile element)".into()));
    }
    let (np, nc) = (n_points.ok_or_else(|| err(0, "no Piece".into()))?, n_cells.unwrap_or(0));
    if grid.points.len() != np {
        return Err(err(0, format!("Piece declares {np} points, the Points array has {}", grid.points.len())));
    }
    let (conn, offsets, types) = (
        conn.ok_or_else(|| err(0, "no connectivity array".into()))?,
        offsets.ok_or_else(|| err(0, "no offsets array".into()))?,
        types.ok_or_else(|| err(0, "no types array".into()))?,
    );
    if types.len() != nc || offsets.len() != nc {
        return Err(err(
            0,
            format!("Piece declares {nc} cells, found {} types and {} offsets", types.len(), offsets.len()),
        ));
    }
    let mut start = 0i64;
    for (k, (&t, &o)) in types.iter().zip(&offsets).enumerate() {
        let kind = u8::try_from(t)
            .ok()
            .and_then(CellType::from_code)
            .ok_or_else(|| err(0, format!("cell {k} has unsupported VTK type {t}")))?;
        if o - start != kind.n_nodes() as i64 {
            return Err(err(0, format!("cell {k} ({kind:?}) has {} nodes", o - start)));
        }
        start = o;
        grid.cell_types.push(kind);
    }
    if start as usize != conn.len() {
        return Err(err(0, format!("offsets end at {start}, connectivity has {} entries", conn.len())));
    }
    grid.connectivity = conn
        .iter()
        .map(|&c| usize::try_from(c).map_err(|_| err(0, format!("negative point index {c}"))))
        .collect::<Result<_, _>>()?;
    grid.validate().map_err(|e| match e {
        IoError::Parse { message, .. } => IoError::Parse { path: source.to_string(), line: 0, message },
        other => other,
    })?;
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> UnstructuredGrid {
        let mut g = UnstructuredGrid::default();
        for k in 0..12 {
            g.points.push([k as f64 * 0.1, (k as f64).sin(), 1.0 / (k as f64 + 3.0)]);
        }
        g.push_cell(CellType::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7]);
        g.push_cell(CellType::Tetra, &[8, 9, 10, 11]);
        g.push_cell(CellType::Quad, &[0, 1, 2, 3]);
        g.push_cell(CellType::Triangle, &[4, 5, 6]);
        g.point_data.push(DataArray {
            name: "displacement \"u\"".into(),
            components: 3,
            values: DataValues::Float64((0..36).map(|k| k as f64 / 7.0).collect()),
        });
        g.cell_data.push(DataArray {
            name: "tag".into(),
            components: 1,
            values: DataValues::Int32(vec![1, 2, 11, -20]),
        });
        g
    }

    #[test]
    fn round_trip_is_exact() {
        let g = sample();
        let text = g.to_vtu_string().unwrap();
        let back = parse_vtu(&text, "<string>").unwrap();
        assert_eq!(back, g);
        let dir = std::env::temp_dir().join(format!("anguilla-vtk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("grid.vtu");
        write_vtu(&path, &g).unwrap();
        assert_eq!(read_vtu(&path).unwrap(), g);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn malformed_files_are_errors_with_lines() {
        let text = sample().to_vtu_string().unwrap();
        let bad = text.replacen("0.1 ", "0.1x ", 1);
        let e = parse_vtu(&bad, "f.vtu").unwrap_err();
        assert!(matches!(e, IoError::Parse { line, .. } if line > 5), "{e}");
        assert!(e.to_string().contains("not a number"), "{e}");
        let e = parse_vtu(&text.replace("format=\"ascii\"", "format=\"binary\""), "f.vtu").unwrap_err();
        assert!(e.to_string().contains("not supported"), "{e}");
        let e = parse_vtu("<foo/>", "f.vtu").unwrap_err();
        assert!(e.to_string().contains("not a VTK XML file"), "{e}");
        let mut g = sample();
        g.connectivity[0] = 99;
        assert!(g.to_vtu_string().is_err());
    }
}
