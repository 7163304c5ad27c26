//! Gmsh `.msh` 4.1 ASCII import: nodes, elements (points, lines, triangles, quadrangles,
//! tetrahedra, hexahedra) and the physical tags their entities carry, so a user can bring a
//! CAD mesh (the reference's `module_v1.msh` tags its chamber walls 507–509). Coordinates are
//! kept in the file's units ([`GmshMesh::scaled`] converts, e.g. mm → m with 1e-3).

use super::error::IoError;
use std::collections::HashMap;
use std::path::Path;

/// The element types this reader accepts (Gmsh type codes in brackets).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum GmshElementKind {
    /// A point (15).
    Point,
    /// A 2-node line (1).
    Line,
    /// A 3-node triangle (2).
    Triangle,
    /// A 4-node quadrangle (3).
    Quad,
    /// A 4-node tetrahedron (4).
    Tetra,
    /// An 8-node hexahedron (5).
    Hexahedron,
}

impl GmshElementKind {
    fn from_code(code: i64) -> Option<Self> {
        Some(match code {
            15 => Self::Point,
            1 => Self::Line,
            2 => Self::Triangle,
            3 => Self::Quad,
            4 => Self::Tetra,
            5 => Self::Hexahedron,
            _ => return None,
        })
    }

    /// Nodes per element.
    pub fn n_nodes(self) -> usize {
        match self {
            Self::Point => 1,
            Self::Line => 2,
            Self::Triangle => 3,
            Self::Quad | Self::Tetra => 4,
            Self::Hexahedron => 8,
        }
    }

    /// Topological dimension.
    pub fn dim(self) -> usize {
        match self {
            Self::Point => 0,
            Self::Line => 1,
            Self::Triangle | Self::Quad => 2,
            Self::Tetra | Self::Hexahedron => 3,
        }
    }
}

/// One element with its entity and that entity's physical tags.
#[derive(Clone, Debug, PartialEq)]
pub struct GmshElement {
    /// The element's type.
    pub kind: GmshElementKind,
    /// Its tag in the file.
    pub tag: usize,
    /// Node indices into [`GmshMesh::nodes`] (Gmsh's node order).
    pub nodes: Vec<usize>,
    /// The geometric entity `(dimension, tag)` it belongs to.
    pub entity: (usize, i64),
    /// The physical groups of that entity.
    pub physical_tags: Vec<i64>,
}

/// A mesh read from a .msh 4.1 file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GmshMesh {
    /// Node coordinates (file units).
    pub nodes: Vec<[f64; 3]>,
    /// The file's node tag of each node.
    pub node_tags: Vec<usize>,
    /// All elements, in file order.
    pub elements: Vec<GmshElement>,
    /// Physical group names: `(dimension, tag, name)`.
    pub physical_names: Vec<(usize, i64, String)>,
}

impl GmshMesh {
    /// The elements of one kind.
    pub fn elements_of(&self, kind: GmshElementKind) -> impl Iterator<Item = &GmshElement> {
        self.elements.iter().filter(move |e| e.kind == kind)
    }

    /// The elements in physical group `tag`.
    pub fn in_physical_group(&self, tag: i64) -> impl Iterator<Item = &GmshElement> {
        self.elements.iter().filter(move |e| e.physical_tags.contains(&tag))
    }

    /// A copy with coordinates multiplied by `factor`.
    pub fn scaled(&self, factor: f64) -> GmshMesh {
        let mut m = self.clone();
        for p in &mut m.nodes {
            for c in p.iter_mut() {
                *c *= factor;
            }
        }
        m
    }
}

/// Reads a .msh 4.1 ASCII file.
///
/// # Errors
/// [`IoError::Io`] if it cannot be read; [`IoError::Parse`] naming the line for malformed
/// contents, another version, binary files or unsupported element types.
pub fn read_msh(path: &Path) -> Result<GmshMesh, IoError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| IoError::Io { path: path.display().to_string(), message: e.to_string() })?;
    parse_msh(&text, &path.display().to_string())
}

struct Lines<'a> {
    lines: Vec<&'a str>,
    at: usize,
    source: &'a str,
}

impl<'a> Lines<'a> {
    fn err(&self, line: usize, m: impl Into<String>) -> IoError {
        IoError::Parse { path: self.source.to_string(), line, message: m.into() }
    }
    /// The next non-empty line and its 1-based number.
    fn next(&mut self, what: &str) -> Result<(usize, &'a str), IoError> {
        while self.at < self.lines.len() {
            let l = self.lines[self.at].trim();
            self.at += 1;
            if !l.is_empty() {
                return Ok((self.at, l));
            }
        }
        Err(self.err(self.lines.len(), format!("unexpected end of file, expected {what}")))
    }
    fn numbers<T: std::str::FromStr>(&mut self, what: &str, n: Option<usize>) -> Result<(usize, Vec<T>), IoError> {
        let (line, l) = self.next(what)?;
        let mut out = Vec::new();
        for tok in l.split_whitespace() {
            out.push(tok.parse::<T>().map_err(|_| self.err(line, format!("{what}: {tok:?} is not a number")))?);
        }
        if let Some(n) = n.filter(|&n| out.len() < n) {
            return Err(self.err(line, format!("{what}: expected {n} numbers, found {}", out.len())));
        }
        Ok((line, out))
    }
    fn expect_end(&mut self, section: &str) -> Result<(), IoError> {
        let (line, l) = self.next(&format!("$End{section}"))?;
        if l != format!("$End{section}") {
            return Err(self.err(line, format!("expected $End{section}, found {l:?}")));
        }
        Ok(())
    }
}

/// Parses .msh 4.1 ASCII text (`source` names it in errors).
///
/// # Errors
/// As [`read_msh`].
pub fn parse_msh(text: &str, source: &str) -> Result<GmshMesh, IoError> {
    let mut ls = Lines { lines: text.lines().collect(), at: 0, source };
    let mut mesh = GmshMesh::default();
    let mut entity_tags: HashMap<(usize, i64), Vec<i64>> = HashMap::new();
    let mut node_index: HashMap<usize, usize> = HashMap::new();
    let mut saw_format = false;
    while ls.at < ls.lines.len() {
        let Ok((line, header)) = ls.next("a section") else { break };
        match header {
            "$MeshFormat" => {
                let (l, fmt) = ls.next("the format line")?;
                let parts: Vec<&str> = fmt.split_whitespace().collect();
                if parts.first() != Some(&"4.1") {
                    return Err(ls.err(l, format!("only format 4.1 is supported, found {:?}", parts.first())));
                }
                if parts.get(1) != Some(&"0") {
                    return Err(ls.err(l, "binary .msh files are not supported; save as ASCII"));
                }
                ls.expect_end("MeshFormat")?;
                saw_format = true;
            }
            "$PhysicalNames" => {
                let (_, n) = ls.numbers::<usize>("the number of physical names", Some(1))?;
                for _ in 0..n[0] {
                    let (l, s) = ls.next("a physical name")?;
                    let mut it = s.splitn(3, char::is_whitespace);
                    let dim = it.next().and_then(|t| t.parse::<usize>().ok());
                    let tag = it.next().and_then(|t| t.parse::<i64>().ok());
                    let name = it.next().map(|t| t.trim().trim_matches('"').to_string());
                    match (dim, tag, name) {
                        (Some(d), Some(t), Some(nm)) => mesh.physical_names.push((d, t, nm)),
                        _ => return Err(ls.err(l, format!("expected `dim tag \"name\"`, found {s:?}"))),
                    }
                }
                ls.expect_end("PhysicalNames")?;
            }
            "$Entities" => {
                let (_, counts) = ls.numbers::<usize>("entity counts", Some(4))?;
                for (dim, &count) in counts.iter().enumerate().take(4) {
                    for _ in 0..count {
                        let (l, v) = ls.numbers::<f64>("an entity", None)?;
                        // Points: tag x y z nPhys tags...; others: tag 6 box values nPhys tags... nBound bounds...
                        let first_phys = if dim == 0 { 4 } else { 7 };
                        let n_phys = v.get(first_phys).copied().ok_or_else(|| ls.err(l, "entity line is too short"))?;
                        let n_phys = n_phys as usize;
                        if v.len() < first_phys + 1 + n_phys {
                            return Err(ls.err(l, format!("entity lists {n_phys} physical tags but has fewer values")));
                        }
                        let tags = v[first_phys + 1..first_phys + 1 + n_phys].iter().map(|&t| t as i64).collect();
                        entity_tags.insert((dim, v[0] as i64), tags);
                    }
                }
                ls.expect_end("Entities")?;
            }
            "$Nodes" => {
                let (_, h) = ls.numbers::<usize>("the nodes header", Some(4))?;
                let n_blocks = h[0];
                for _ in 0..n_blocks {
                    let (l, b) = ls.numbers::<i64>("a node block header", Some(4))?;
                    let (parametric, n) = (b[2], b[3] as usize);
                    if parametric != 0 {
                        return Err(ls.err(l, "parametric node coordinates are not supported"));
                    }
                    let mut tags = Vec::with_capacity(n);
                    for _ in 0..n {
                        let (_, t) = ls.numbers::<usize>("a node tag", Some(1))?;
                        tags.push(t[0]);
                    }
                    for &t in &tags {
                        let (l, x) = ls.numbers::<f64>("node coordinates", Some(3))?;
                        if node_index.insert(t, mesh.nodes.len()).is_some() {
                            return Err(ls.err(l, format!("node tag {t} appears twice")));
                        }
                        mesh.nodes.push([x[0], x[1], x[2]]);
                        mesh.node_tags.push(t);
                    }
                }
                ls.expect_end("Nodes")?;
            }
            "$Elements" => {
                let (_, h) = ls.numbers::<usize>("the elements header", Some(4))?;
                for _ in 0..h[0] {
                    let (l, b) = ls.numbers::<i64>("an element block header", Some(4))?;
                    let (dim, etag, code, n) = (b[0] as usize, b[1], b[2], b[3] as usize);
                    let kind = GmshElementKind::from_code(code)
                        .ok_or_else(|| ls.err(l, format!("element type {code} is not supported (points, lines, triangles, quadrangles, tetrahedra, hexahedra)")))?;
                    let phys = entity_tags.get(&(dim, etag)).cloned().unwrap_or_default();
                    for _ in 0..n {
                        let (l, v) = ls.numbers::<usize>("an element", Some(1 + kind.n_nodes()))?;
                        let mut nodes = Vec::with_capacity(kind.n_nodes());
                        for &t in &v[1..=kind.n_nodes()] {
                            nodes.push(
                                *node_index
                                    .get(&t)
                                    .ok_or_else(|| ls.err(l, format!("element {} uses unknown node {t}", v[0])))?,
                            );
                        }
                        mesh.elements.push(GmshElement {
                            kind,
                            tag: v[0],
                            nodes,
                            entity: (dim, etag),
                            physical_tags: phys.clone(),
                        });
                    }
                }
                ls.expect_end("Elements")?;
            }
            other if other.starts_with('$') => {
                // Skip sections this reader does not use ($Periodic, $NodeData, ...).
                let end = format!("$End{}", &other[1..]);
                loop {
                    let (_, l) = ls.next(&end)?;
                    if l == end {
                        break;
                    }
                }
            }
            other => return Err(ls.err(line, format!("expected a section header, found {other:?}"))),
        }
    }
    if !saw_format {
        return Err(ls.err(1, "no $MeshFormat section: not a .msh file"));
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two tetrahedra of a unit cube corner (volume "solid", tag 1) and the triangle between
    /// them tagged as a chamber wall (tag 507).
    const FIXTURE: &str = "$MeshFormat
4.1 0 8
$EndMeshFormat
$PhysicalNames
2
2 507 \"left chamber\"
3 1 \"solid\"
$EndPhysicalNames
$Entities
0 0 1 1
5 0 0 0 1 1 0 1 507 0
9 0 0 0 1 1 1 1 1 1 5
$EndEntities
$Nodes
2 5 1 5
2 5 0 3
1
2
3
0 0 0
1 0 0
0 1 0
3 9 0 2
4
5
0 0 1
1 1 1
$EndNodes
$Elements
2 3 1 3
2 5 2 1
1 1 2 3
3 9 4 2
2 1 2 3 4
3 2 3 4 5
$EndElements
";

    #[test]
    fn tetrahedra_and_tags_are_imported() {
        let m = parse_msh(FIXTURE, "fixture.msh").unwrap();
        assert_eq!(m.nodes.len(), 5);
        assert_eq!(m.elements_of(GmshElementKind::Tetra).count(), 2);
        let tets: Vec<_> = m.elements_of(GmshElementKind::Tetra).collect();
        assert_eq!(tets[0].nodes, vec![0, 1, 2, 3]);
        assert_eq!(tets[1].physical_tags, vec![1]);
        let wall: Vec<_> = m.in_physical_group(507).collect();
        assert_eq!(wall.len(), 1);
        assert_eq!(wall[0].kind, GmshElementKind::Triangle);
        assert_eq!(m.physical_names[0], (2, 507, "left chamber".to_string()));
        assert_eq!(m.scaled(1e-3).nodes[4], [1e-3, 1e-3, 1e-3]);
    }

    #[test]
    fn malformed_files_name_the_line() {
        let bad = FIXTURE.replace("0 1 0\n", "0 one 0\n");
        let e = parse_msh(&bad, "f.msh").unwrap_err();
        assert_eq!(e.to_string(), "f.msh:22: node coordinates: \"one\" is not a number");
        let bad = FIXTURE.replace("3 2 3 4 5", "3 2 3 4 9");
        let e = parse_msh(&bad, "f.msh").unwrap_err();
        assert!(e.to_string().starts_with("f.msh:35: element 3 uses unknown node 9"), "{e}");
        let bad = FIXTURE.replace("4.1 0 8", "2.2 0 8");
        assert!(parse_msh(&bad, "f.msh").unwrap_err().to_string().contains("only format 4.1"));
        let bad = FIXTURE.replace("3 9 4 2", "3 9 11 2");
        assert!(parse_msh(&bad, "f.msh").unwrap_err().to_string().contains("element type 11 is not supported"));
        let truncated = &FIXTURE[..FIXTURE.find("$EndElements").unwrap()];
        assert!(parse_msh(truncated, "f.msh").unwrap_err().to_string().contains("unexpected end of file"));
        assert!(parse_msh("hello", "f.msh").is_err());
    }
}
