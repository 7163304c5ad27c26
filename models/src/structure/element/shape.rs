//! Reference elements: trilinear hexahedra (8 nodes, VTK order, 2×2×2 Gauss points) and linear
//! tetrahedra (4 nodes, one point), and their boundary facets (bilinear quadrilaterals with
//! 2×2 Gauss points, linear triangles with one point).

/// The most nodes an element has.
pub(crate) const MAX_NODES: usize = 8;
/// The most quadrature points an element has.
pub(crate) const MAX_QP: usize = 8;

/// Cell shapes.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum CellShape {
    /// 8-node trilinear hexahedron, VTK node order.
    Hex8,
    /// 4-node linear tetrahedron, VTK node order (positive volume).
    Tet4,
}

impl CellShape {
    /// Nodes per cell.
    pub fn n_nodes(self) -> usize {
        match self {
            CellShape::Hex8 => 8,
            CellShape::Tet4 => 4,
        }
    }

    /// The cell's faces as outward-oriented local node lists (counter-clockwise seen from
    /// outside, so `∂x/∂s × ∂x/∂t` is the outward normal); triangles repeat no node and use the
    /// first three entries.
    pub fn faces(self) -> &'static [[usize; 4]] {
        match self {
            CellShape::Hex8 => &[[0, 3, 2, 1], [4, 5, 6, 7], [0, 4, 7, 3], [1, 2, 6, 5], [0, 1, 5, 4], [3, 7, 6, 2]],
            CellShape::Tet4 => &[[0, 2, 1, 0], [0, 1, 3, 0], [1, 2, 3, 0], [0, 3, 2, 0]],
        }
    }

    /// Nodes per face.
    pub fn face_nodes(self) -> usize {
        match self {
            CellShape::Hex8 => 4,
            CellShape::Tet4 => 3,
        }
    }
}

/// One quadrature point of a reference element: weight, shape values and reference gradients.
#[derive(Clone, Debug)]
pub(crate) struct QuadPoint {
    pub(crate) weight: f64,
    pub(crate) n: [f64; MAX_NODES],
    pub(crate) dn: [[f64; 3]; MAX_NODES],
}

/// The quadrature rule of a cell shape.
pub(crate) fn cell_rule(shape: CellShape) -> Vec<QuadPoint> {
    match shape {
        CellShape::Hex8 => {
            let g = 1.0 / 3f64.sqrt();
            let corners = hex_corners();
            let mut pts = Vec::with_capacity(8);
            for &z in &[-g, g] {
                for &y in &[-g, g] {
                    for &x in &[-g, g] {
                        let mut q = QuadPoint { weight: 1.0, n: [0.0; 8], dn: [[0.0; 3]; 8] };
                        for (a, c) in corners.iter().enumerate() {
                            let (fx, fy, fz) = (1.0 + x * c[0], 1.0 + y * c[1], 1.0 + z * c[2]);
                            q.n[a] = 0.125 * fx * fy * fz;
                            q.dn[a] = [0.125 * c[0] * fy * fz, 0.125 * fx * c[1] * fz, 0.125 * fx * fy * c[2]];
                        }
                        pts.push(q);
                    }
                }
            }
            pts
        }
        CellShape::Tet4 => {
            let mut q = QuadPoint { weight: 1.0 / 6.0, n: [0.0; 8], dn: [[0.0; 3]; 8] };
            q.n[..4].copy_from_slice(&[0.25; 4]);
            q.dn[0] = [-1.0, -1.0, -1.0];
            q.dn[1] = [1.0, 0.0, 0.0];
            q.dn[2] = [0.0, 1.0, 0.0];
            q.dn[3] = [0.0, 0.0, 1.0];
            vec![q]
        }
    }
}

/// Corners of the reference hexahedron `[−1, 1]³` in VTK order.
pub(crate) fn hex_corners() -> [[f64; 3]; 8] {
    [
        [-1.0, -1.0, -1.0],
        [1.0, -1.0, -1.0],
        [1.0, 1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
        [1.0, -1.0, 1.0],
        [1.0, 1.0, 1.0],
        [-1.0, 1.0, 1.0],
    ]
}

/// One quadrature point of a facet: weight, shape values and the two in-plane derivatives.
#[derive(Clone, Debug)]
pub(crate) struct FacetPoint {
    pub(crate) weight: f64,
    pub(crate) n: [f64; 4],
    pub(crate) ds: [f64; 4],
    pub(crate) dt: [f64; 4],
}

/// The quadrature rule of a facet with `nodes` nodes (3 or 4).
pub(crate) fn facet_rule(nodes: usize) -> Vec<FacetPoint> {
    if nodes == 3 {
        return vec![FacetPoint {
            weight: 0.5,
            n: [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 0.0],
            ds: [-1.0, 1.0, 0.0, 0.0],
            dt: [-1.0, 0.0, 1.0, 0.0],
        }];
    }
    let g = 1.0 / 3f64.sqrt();
    let c = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
    let mut pts = Vec::with_capacity(4);
    for &t in &[-g, g] {
        for &s in &[-g, g] {
            let mut p = FacetPoint { weight: 1.0, n: [0.0; 4], ds: [0.0; 4], dt: [0.0; 4] };
            for (a, ca) in c.iter().enumerate() {
                let (fs, ft) = (1.0 + s * ca[0], 1.0 + t * ca[1]);
                p.n[a] = 0.25 * fs * ft;
                p.ds[a] = 0.25 * ca[0] * ft;
                p.dt[a] = 0.25 * fs * ca[1];
            }
            pts.push(p);
        }
    }
    pts
}
