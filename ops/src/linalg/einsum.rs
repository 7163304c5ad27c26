//! Einstein summation over one or two operands with an explicit output (`"eai,eqaj->eqij"`),
//! whose derivative rules are einsums again.

use super::einsum_kernel::{Plan, label_stride};
use anguilla_graph::{
    ArrayMut, ArrayRef, Dependence, EvalCtx, EvalError, Graph, GraphError, Op, Shape, ShapeError, Site, Tangent, VarId,
    add_tangents,
};
use std::fmt;
use std::sync::Arc;

/// Sums of products over labelled axes: `y[out] = Σ Π operand[labels]` over every label that is
/// not in the output.
///
/// The specification names the axes of each operand and of the output with ASCII letters,
/// operands separated by commas and the output after `->` (always explicit): `"ij,jk->ik"` is a
/// matrix product, `"eai,eqaj->eqij"` a batched contraction, `"ii->"` a trace, `"ij->ji"` a
/// transpose. A label may repeat within an operand (its diagonal is read); each label has one
/// size. Output labels are distinct and appear in some operand. Rules build einsums whose
/// outputs may repeat a label (writing a diagonal, zero elsewhere) or carry a label no operand
/// has (broadcasting along it); those forms only arise inside rules.
///
/// The kernel sorts labels into batch (all three arrays), left-free, right-free and contracted
/// groups once, when the operation is built, then runs one small product per batch with
/// precomputed gather tables and unit-stride inner loops, or one faer product per batch when the
/// per-batch matrices are large. Summation order is fixed, so results are reproducible.
///
/// # Rules
/// - evaluate: `C = einsum(s, A, B)`
/// - jvp: `C_dot = einsum(s, A_dot, B) + einsum(s, A, B_dot)`
/// - vjp: `A_bar = einsum("c,b->a", C_bar, B)` and `B_bar = einsum("c,a->b", C_bar, A)` with
///   `a`, `b`, `c` the label strings of `s`; a label of `A` in neither `C` nor `B` is broadcast
///   back, a repeated one writes the diagonal
/// - local Jacobian: `∂C[c]/∂A[a]` is `B` summed over the labels only `B` has, at the label
///   values `c` and `a` fix (1 for one operand), for the entries of its dependence — so sparse
///   Jacobian assembly of residuals built from `mat_vec`/`matmul` needs no tangent runs
#[derive(Clone)]
pub struct Einsum {
    operands: Vec<Vec<u8>>,
    output: Vec<u8>,
    /// Size of every label, sorted by label.
    sizes: Vec<(u8, usize)>,
    plan: Arc<Plan>,
}

impl PartialEq for Einsum {
    fn eq(&self, other: &Self) -> bool {
        self.operands == other.operands && self.output == other.output && self.sizes == other.sizes
    }
}

impl fmt::Debug for Einsum {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sizes: Vec<String> = self.sizes.iter().map(|&(l, n)| format!("{}={n}", l as char)).collect();
        write!(f, "Einsum({:?}, {})", self.spec(), sizes.join(" "))
    }
}

fn labels_str(l: &[u8]) -> String {
    String::from_utf8_lossy(l).into_owned()
}

fn parse(spec: &str) -> Result<(Vec<Vec<u8>>, Vec<u8>), String> {
    let clean: String = spec.chars().filter(|c| !c.is_whitespace()).collect();
    let bad = |why: String| Err(format!("bad spec {spec:?}: {why}"));
    let Some((lhs, out)) = clean.split_once("->") else {
        return bad("expected an explicit output after \"->\", as in \"ij,jk->ik\"".into());
    };
    if let Some(c) = clean.chars().find(|c| !c.is_ascii_alphabetic() && !",->".contains(*c)) {
        return bad(format!("labels are ASCII letters, found {c:?}"));
    }
    if out.contains("->") || out.contains(',') || lhs.contains('-') || lhs.contains('>') {
        return bad("expected operands, \"->\", then one output".into());
    }
    let operands: Vec<Vec<u8>> = lhs.split(',').map(|s| s.as_bytes().to_vec()).collect();
    if operands.len() > 2 {
        return bad(format!("einsum takes one or two operands, the spec has {}", operands.len()));
    }
    let out = out.as_bytes().to_vec();
    for (i, &l) in out.iter().enumerate() {
        if out[..i].contains(&l) {
            return bad(format!("output label '{}' appears twice", l as char));
        }
        if !operands.iter().any(|o| o.contains(&l)) {
            return bad(format!("output label '{}' is in no operand", l as char));
        }
    }
    Ok((operands, out))
}

impl Einsum {
    /// An einsum for `spec` on operands of the given shapes.
    ///
    /// # Errors
    /// A [`ShapeError`] when the spec is malformed (no explicit `->`, non-letter labels, more
    /// than two operands, a repeated or unknown output label), when the number of shapes or an
    /// operand's rank differs from the spec, or when one label has two sizes.
    pub fn new(spec: &str, shapes: &[Shape]) -> Result<Einsum, ShapeError> {
        let (operands, output) = parse(spec).map_err(ShapeError::new)?;
        Self::with_parts(operands, output, shapes, &[])
    }

    /// An einsum from label lists, where output labels may repeat and labels in no operand take
    /// their size from `extra` (the forms derivative rules need).
    fn with_parts(
        operands: Vec<Vec<u8>>,
        output: Vec<u8>,
        shapes: &[Shape],
        extra: &[(u8, usize)],
    ) -> Result<Einsum, ShapeError> {
        let sizes = label_sizes(&operands, &output, shapes, extra)
            .map_err(|e| ShapeError::new(format!("spec {:?}: {e}", spec_string(&operands, &output))))?;
        let size = |l: u8| sizes.iter().find(|p| p.0 == l).map_or(0, |p| p.1);
        let plan = Arc::new(Plan::new(&operands, &output, size));
        Ok(Einsum { operands, output, sizes, plan })
    }

    /// The specification, as in `"ij,jk->ik"`.
    pub fn spec(&self) -> String {
        spec_string(&self.operands, &self.output)
    }

    fn size(&self, l: u8) -> usize {
        self.sizes.iter().find(|p| p.0 == l).map_or(0, |p| p.1)
    }

    fn output_shape(&self) -> Shape {
        Shape::new(self.output.iter().map(|&l| self.size(l)).collect::<Vec<_>>())
    }

    /// Whether this is `einsum(s, A, A)` with the same labels for both operands (a square).
    fn squares_one_operand(&self, at: &Site) -> bool {
        self.operands.len() == 2 && self.operands[0] == self.operands[1] && at.input(0) == at.input(1)
    }

    /// Whether this einsum returns its single operand unchanged (`"ij->ij"`).
    fn is_identity(&self) -> bool {
        self.operands.len() == 1
            && self.operands[0] == self.output
            && (1..self.output.len()).all(|i| !self.output[..i].contains(&self.output[i]))
    }

    /// Builds `einsum(operands -> output)` on `inputs` in `g`, with the label sizes of `self`.
    fn build(
        &self,
        g: &mut Graph,
        operands: Vec<Vec<u8>>,
        output: Vec<u8>,
        inputs: &[VarId],
    ) -> Result<VarId, GraphError> {
        let shapes: Vec<Shape> = inputs.iter().map(|&v| g.shape(v).clone()).collect();
        let extra: Vec<(u8, usize)> =
            output.iter().filter(|l| !operands.iter().any(|o| o.contains(l))).map(|&l| (l, self.size(l))).collect();
        let op = Einsum::with_parts(operands, output, &shapes, &extra)
            .map_err(|e| GraphError::Invalid(format!("einsum rule: {e}")))?;
        if op.is_identity() {
            return Ok(inputs[0]);
        }
        g.apply1(op, inputs)
    }
}

fn spec_string(operands: &[Vec<u8>], output: &[u8]) -> String {
    let ins: Vec<String> = operands.iter().map(|o| labels_str(o)).collect();
    format!("{}->{}", ins.join(","), labels_str(output))
}

/// The size of every label, checked across operands; `extra` sizes output-only labels.
fn label_sizes(
    operands: &[Vec<u8>],
    output: &[u8],
    shapes: &[Shape],
    extra: &[(u8, usize)],
) -> Result<Vec<(u8, usize)>, String> {
    if shapes.len() != operands.len() {
        return Err(format!("expected {} operands, got {}", operands.len(), shapes.len()));
    }
    let mut sizes: Vec<(u8, usize, usize)> = Vec::new(); // (label, size, operand it came from)
    for (k, (labels, shape)) in operands.iter().zip(shapes).enumerate() {
        if labels.len() != shape.rank() {
            return Err(format!(
                "operand {k} has {} labels \"{}\" but shape {shape} (rank {})",
                labels.len(),
                labels_str(labels),
                shape.rank()
            ));
        }
        for (&l, &d) in labels.iter().zip(shape.iter()) {
            match sizes.iter().find(|p| p.0 == l) {
                Some(&(_, n, from)) if n != d => {
                    return Err(format!(
                        "label '{}' has size {n} in operand {from} (shape {}) but {d} in operand {k} (shape {shape})",
                        l as char, shapes[from]
                    ));
                }
                Some(_) => {}
                None => sizes.push((l, d, k)),
            }
        }
    }
    for &l in output {
        if !sizes.iter().any(|p| p.0 == l) {
            match extra.iter().find(|p| p.0 == l) {
                Some(&(_, n)) => sizes.push((l, n, usize::MAX)),
                None => return Err(format!("output label '{}' is in no operand", l as char)),
            }
        }
    }
    let mut sizes: Vec<(u8, usize)> = sizes.into_iter().map(|(l, n, _)| (l, n)).collect();
    sizes.sort();
    Ok(sizes)
}

impl Op for Einsum {
    fn name(&self) -> &'static str {
        "einsum"
    }
    fn infer(&self, inputs: &[Shape]) -> Result<Vec<Shape>, ShapeError> {
        let extra: Vec<(u8, usize)> = self.sizes.clone();
        let sizes = label_sizes(&self.operands, &self.output, inputs, &extra)
            .map_err(|e| ShapeError::new(format!("spec {:?}: {e}", self.spec())))?;
        if sizes != self.sizes {
            let show = |s: &[(u8, usize)]| s.iter().map(|&(l, n)| format!("{}={n}", l as char)).collect::<Vec<_>>();
            return Err(ShapeError::new(format!(
                "spec {:?}: built for label sizes {} but the operands give {}",
                self.spec(),
                show(&self.sizes).join(" "),
                show(&sizes).join(" ")
            )));
        }
        Ok(vec![self.output_shape()])
    }
    fn scratch_len(&self, _inputs: &[Shape]) -> usize {
        self.plan.scratch_len()
    }
    fn evaluate(&self, x: &[ArrayRef<'_>], y: &mut [ArrayMut<'_>], ctx: &mut EvalCtx<'_>) -> Result<(), EvalError> {
        let b = x.get(1).map_or(&[][..], |v| v.data);
        self.plan.run(x[0].data, b, y[0].data, ctx.scratch);
        Ok(())
    }
    fn jvp(&self, g: &mut Graph, at: &Site, x_dot: &[Tangent]) -> Result<Vec<Tangent>, GraphError> {
        if self.squares_one_operand(at) && x_dot[0].is_some() && x_dot[0] == x_dot[1] {
            let mut ins = at.inputs().to_vec();
            ins[0] = x_dot[0].expect("checked");
            let term = self.build(g, self.operands.clone(), self.output.clone(), &ins)?;
            return Ok(vec![Some(anguilla_graph::scale(g, term, 2.0)?)]);
        }
        let mut total: Tangent = None;
        for (k, t) in x_dot.iter().enumerate() {
            let Some(t) = *t else { continue };
            let mut ins = at.inputs().to_vec();
            ins[k] = t;
            let term = self.build(g, self.operands.clone(), self.output.clone(), &ins)?;
            total = add_tangents(g, total, Some(term))?;
        }
        Ok(vec![total])
    }
    fn vjp(&self, g: &mut Graph, at: &Site, y_bar: &[Tangent], wanted: &[bool]) -> Result<Vec<Tangent>, GraphError> {
        let Some(c_bar) = y_bar[0] else { return Ok(vec![None; wanted.len()]) };
        if self.squares_one_operand(at) && wanted[0] {
            // einsum(s, A, A) with one label string for both: both cotangents are the same
            // einsum, so build it once on 2·C_bar (the output is never larger than A).
            let twice = anguilla_graph::scale(g, c_bar, 2.0)?;
            let a_bar = self.build(
                g,
                vec![self.output.clone(), self.operands[1].clone()],
                self.operands[0].clone(),
                &[twice, at.input(1)],
            )?;
            return Ok(vec![Some(a_bar), None]);
        }
        let mut out = Vec::with_capacity(wanted.len());
        for (k, &w) in wanted.iter().enumerate() {
            if !w {
                out.push(None);
                continue;
            }
            let mut operands = vec![self.output.clone()];
            let mut ins = vec![c_bar];
            if self.operands.len() == 2 {
                operands.push(self.operands[1 - k].clone());
                ins.push(at.input(1 - k));
            }
            out.push(Some(self.build(g, operands, self.operands[k].clone(), &ins)?));
        }
        Ok(out)
    }
    fn dependence(&self, _output: usize, input: usize, inputs: &[Shape]) -> Dependence {
        self.pattern(input, inputs).unwrap_or(Dependence::Dense)
    }
    fn local_jacobian(
        &self,
        _output: usize,
        input: usize,
        x: &[ArrayRef<'_>],
        _y: &[ArrayRef<'_>],
        values: &mut [f64],
    ) -> Option<Result<(), EvalError>> {
        let shapes: Vec<Shape> = x.iter().map(|a| Shape::from(a.shape)).collect();
        let dependence = self.dependence(0, input, &shapes);
        super::einsum_jacobian::local_values(
            &self.operands,
            &self.output,
            |l| self.size(l),
            input,
            x,
            &dependence,
            values,
        );
        Some(Ok(()))
    }
    fn describe(&self) -> String {
        self.spec()
    }
}

impl Einsum {
    /// Output element `c` depends on the elements of operand `input` that agree with `c` on the
    /// labels both share, whatever that operand's other labels are. `None` when that is (close
    /// to) dense or the operand is unknown.
    fn pattern(&self, input: usize, inputs: &[Shape]) -> Option<Dependence> {
        let labels = self.operands.get(input)?;
        let shape = inputs.get(input)?;
        let out_shape = self.output_shape();
        let (n_out, n_in) = (out_shape.size(), shape.size());
        let mut distinct: Vec<u8> = Vec::new();
        for &l in labels {
            if !distinct.contains(&l) {
                distinct.push(l);
            }
        }
        let (shared, own): (Vec<u8>, Vec<u8>) = distinct.iter().partition(|l| self.output.contains(l));
        let own_count: usize = own.iter().map(|&l| self.size(l)).product();
        if n_out == 0 || n_in == 0 || own_count.saturating_mul(4) > n_in {
            return None;
        }
        let stride_in = |l: u8| label_stride(labels, shape, l);
        // Offsets over the operand's own labels, ascending (strides of distinct labels are
        // distinct sums of row-major strides, so the offsets are distinct).
        let mut offsets = vec![0usize];
        for &l in &own {
            let st = stride_in(l);
            offsets = offsets.iter().flat_map(|&o| (0..self.size(l)).map(move |i| o + i * st)).collect();
        }
        offsets.sort_unstable();
        // Base offset in the operand for every output position the einsum writes.
        let mut out_labels: Vec<u8> = Vec::new();
        for &l in &self.output {
            if !out_labels.contains(&l) {
                out_labels.push(l);
            }
        }
        let mut base: Vec<Option<usize>> = vec![None; n_out];
        let sizes: Vec<usize> = out_labels.iter().map(|&l| self.size(l)).collect();
        let mut idx = vec![0usize; out_labels.len()];
        'walk: loop {
            let mut pos = 0;
            let mut at = 0;
            for (k, &l) in out_labels.iter().enumerate() {
                pos += idx[k] * label_stride(&self.output, &out_shape, l);
                if shared.contains(&l) {
                    at += idx[k] * stride_in(l);
                }
            }
            base[pos] = Some(at);
            for k in (0..idx.len()).rev() {
                idx[k] += 1;
                if idx[k] < sizes[k] {
                    continue 'walk;
                }
                idx[k] = 0;
            }
            break;
        }
        let mut row_starts = Vec::with_capacity(n_out + 1);
        let mut cols = Vec::with_capacity(n_out * offsets.len());
        row_starts.push(0);
        for b in base {
            if let Some(b) = b {
                cols.extend(offsets.iter().map(|&o| b + o));
            }
            row_starts.push(cols.len());
        }
        Some(Dependence::Pattern { row_starts, cols })
    }
}

/// Adds `y = einsum(spec, operands)` (one or two operands, explicit output; see [`Einsum`]).
/// An identity spec such as `"ij->ij"` returns the operand itself.
///
/// # Errors
/// [`GraphError::Shape`] naming the spec and the shapes when the spec is malformed or the
/// operands do not fit it (rank differs from the number of labels, a label with two sizes).
#[track_caller]
pub fn einsum(g: &mut Graph, spec: &str, operands: &[VarId]) -> Result<VarId, GraphError> {
    for &v in operands {
        if !g.contains(v) {
            return Err(GraphError::UnknownVar(v));
        }
    }
    let shapes: Vec<Shape> = operands.iter().map(|&v| g.shape(v).clone()).collect();
    let op = Einsum::new(spec, &shapes).map_err(|e| g.shape_error("einsum", e.0))?;
    if op.is_identity() {
        return Ok(operands[0]);
    }
    g.apply1(op, operands)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squaring_one_operand_has_correct_derivatives() {
        use anguilla_graph::{Array, CheckOptions, Graph, check_derivatives, derivative};
        let mut g = Graph::new();
        let x = g.input_with("x", Array::new([2, 3], vec![0.5, -1.0, 2.0, 0.3, 0.7, -0.2]));
        let y = einsum(&mut g, "ij,ij->i", &[x, x]).unwrap();
        let r = check_derivatives(&g, &[y], &[x], &[], &CheckOptions::default()).unwrap();
        assert!(r.passed, "{r}");
        let s = einsum(&mut g, "i,i->", &[y, y]).unwrap();
        let d = derivative(&mut g, s, &[x]).unwrap();
        let r = check_derivatives(&g, &d, &[x], &[], &CheckOptions::default()).unwrap();
        assert!(r.passed, "{r}");
    }
    use anguilla_graph::testing::{Tol, check_op, random_values};
    use anguilla_graph::{Array, Program};
    use proptest::prelude::*;

    fn arr(shape: &[usize], seed: u64) -> Array {
        Array::new(shape, random_values(shape.iter().product(), seed))
    }

    /// Brute force over every assignment of the labels.
    fn reference(e: &Einsum, inputs: &[Array]) -> Array {
        let labels: Vec<u8> = e.sizes.iter().map(|p| p.0).collect();
        let dims: Vec<usize> = e.sizes.iter().map(|p| p.1).collect();
        let out_shape = e.output_shape();
        let mut out = Array::zeros(out_shape.clone());
        let offset = |ls: &[u8], shape: &[usize], idx: &[usize]| {
            let mut o = 0;
            for (&l, &d) in ls.iter().zip(shape) {
                o = o * d + idx[labels.iter().position(|&x| x == l).unwrap()];
            }
            o
        };
        let total: usize = dims.iter().product();
        let mut idx = vec![0; dims.len()];
        for t in 0..total {
            let mut r = t;
            for a in (0..dims.len()).rev() {
                idx[a] = r % dims[a];
                r /= dims[a];
            }
            let mut v = 1.0;
            for (ls, x) in e.operands.iter().zip(inputs) {
                v *= x.data[offset(ls, &x.shape, &idx)];
            }
            out.data[offset(&e.output, &out_shape, &idx)] += v;
        }
        // A repeated output label writes only its diagonal: positions where the repeated
        // labels agree are the ones visited above, everything else stays zero.
        out
    }

    fn run(e: &Einsum, inputs: &[Array]) -> Vec<f64> {
        let settings = anguilla_graph::RunSettings::default();
        let mut scratch = vec![f64::NAN; e.scratch_len(&[])];
        let mut y = Array::filled(e.output_shape(), f64::NAN);
        let views: Vec<ArrayRef<'_>> = inputs.iter().map(|a| a.view()).collect();
        let mut outs = [ArrayMut { data: &mut y.data, shape: &y.shape }];
        e.evaluate(&views, &mut outs, &mut EvalCtx::detached(&settings, &mut scratch)).unwrap();
        y.data
    }

    fn assert_close(got: &[f64], want: &[f64], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}");
        for (k, (a, b)) in got.iter().zip(want).enumerate() {
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{what}: element {k}: {a} vs {b}");
        }
    }

    fn case(spec: &str, shapes: &[&[usize]], seed: u64) -> (Einsum, Vec<Array>) {
        let shapes_owned: Vec<Shape> = shapes.iter().map(|s| Shape::from(*s)).collect();
        let e = Einsum::new(spec, &shapes_owned).unwrap();
        let inputs = shapes.iter().enumerate().map(|(k, s)| arr(s, seed + k as u64)).collect();
        (e, inputs)
    }

    const CASES: &[(&str, &[&[usize]])] = &[
        ("ij,jk->ik", &[&[3, 4], &[4, 2]]),
        ("ji,jk->ik", &[&[4, 3], &[4, 2]]),
        ("ij,kj->ik", &[&[3, 4], &[2, 4]]),
        ("ij,j->i", &[&[3, 4], &[4]]),
        ("i,i->", &[&[5], &[5]]),
        ("i,j->ij", &[&[3], &[2]]),
        ("eai,eqaj->eqij", &[&[4, 8, 3], &[4, 2, 8, 3]]),
        ("eqij,eqaj->eai", &[&[4, 2, 3, 3], &[4, 2, 8, 3]]),
        ("bij,bjk->bik", &[&[2, 3, 4], &[2, 4, 3]]),
        ("ij,jk->ki", &[&[3, 4], &[4, 2]]),
        ("ij,kl->ijkl", &[&[2, 3], &[2, 2]]),
        ("ij,jk->", &[&[3, 4], &[4, 2]]),
        ("ab,b->", &[&[3, 4], &[4]]),
        ("ij,ij->ij", &[&[3, 4], &[3, 4]]),
        ("ijk,k->ji", &[&[2, 3, 4], &[4]]),
        ("ij->ji", &[&[3, 4]]),
        ("ij->i", &[&[3, 4]]),
        ("ij->", &[&[3, 4]]),
        ("ii->", &[&[3, 3]]),
        ("ii->i", &[&[3, 3]]),
        ("iij,jk->ik", &[&[3, 3, 2], &[2, 4]]),
        ("i,->i", &[&[3], &[]]),
        ("ij,jk->ik", &[&[40, 50], &[50, 30]]),
        ("ji,kj->ki", &[&[50, 40], &[30, 50]]),
        ("bij,bkj->bki", &[&[2, 30, 40], &[2, 50, 40]]),
        ("ij,jk->ik", &[&[0, 3], &[3, 2]]),
        ("ij,jk->ik", &[&[2, 0], &[0, 2]]),
    ];

    #[test]
    fn values_match_brute_force() {
        for (n, (spec, shapes)) in CASES.iter().enumerate() {
            let (e, inputs) = case(spec, shapes, 10 * n as u64);
            assert_close(&run(&e, &inputs), &reference(&e, &inputs).data, spec);
        }
    }

    #[test]
    fn hand_computed_matrix_product_and_trace() {
        let a = Array::new([2, 2], vec![1.0, 2.0, 3.0, 4.0]);
        let b = Array::new([2, 2], vec![5.0, 6.0, 7.0, 8.0]);
        let e = Einsum::new("ij,jk->ik", &[a.shape.clone(), b.shape.clone()]).unwrap();
        assert_eq!(run(&e, &[a.clone(), b]), vec![19.0, 22.0, 43.0, 50.0]);
        let t = Einsum::new("ii->", std::slice::from_ref(&a.shape)).unwrap();
        assert_eq!(run(&t, &[a]), vec![5.0]);
    }

    #[test]
    fn every_case_passes_check_op() {
        for (n, (spec, shapes)) in CASES.iter().enumerate() {
            if shapes.iter().map(|s| s.iter().product::<usize>()).sum::<usize>() > 200 {
                continue; // large cases are covered by value tests; finite differences are slow
            }
            let (e, inputs) = case(spec, shapes, 100 + n as u64);
            check_op(e, &inputs, Tol::default()).unwrap_or_else(|m| panic!("{spec}: {m}"));
        }
    }

    #[test]
    fn rule_forms_broadcast_and_diagonal_pass_check_op() {
        // Output-only labels (broadcast) and repeated output labels (diagonal) only come from
        // rules; check them directly too.
        let s = |d: &[usize]| Shape::from(d);
        let e = Einsum::with_parts(vec![b"i".to_vec()], b"ij".to_vec(), &[s(&[3])], &[(b'j', 2)]).unwrap();
        assert_eq!(e.output_shape(), s(&[3, 2]));
        check_op(e.clone(), &[arr(&[3], 1)], Tol::default()).unwrap();
        let d = Einsum::with_parts(vec![b"i".to_vec()], b"ii".to_vec(), &[s(&[3])], &[]).unwrap();
        let x = arr(&[3], 2);
        let y = run(&d, std::slice::from_ref(&x));
        assert_eq!(y, vec![x.data[0], 0.0, 0.0, 0.0, x.data[1], 0.0, 0.0, 0.0, x.data[2]]);
        check_op(d, &[x], Tol::default()).unwrap();
        let b =
            Einsum::with_parts(vec![b"e".to_vec(), b"eij".to_vec()], b"eij".to_vec(), &[s(&[2]), s(&[2, 3, 3])], &[])
                .unwrap();
        check_op(b, &[arr(&[2], 3), arr(&[2, 3, 3], 4)], Tol::default()).unwrap();
    }

    #[test]
    fn bad_specs_and_shapes_are_clear_errors() {
        let mut g = Graph::new();
        let a = g.input("a", [2, 3]);
        let b = g.input("b", [4, 5]);
        let err = |g: &mut Graph, spec: &str, ops: &[VarId]| einsum(g, spec, ops).unwrap_err().to_string();
        let e = err(&mut g, "ij,jk->ik", &[a, b]);
        assert!(e.starts_with("einsum (op0, built at") && e.contains("label 'j' has size 3 in operand 0"), "{e}");
        let e = err(&mut g, "ij,jk", &[a, b]);
        assert!(e.contains("explicit output"), "{e}");
        let e = err(&mut g, "ijk->i", &[a]);
        assert!(e.contains("operand 0 has 3 labels \"ijk\" but shape (2, 3)"), "{e}");
        let e = err(&mut g, "ij->ii", &[a]);
        assert!(e.contains("output label 'i' appears twice"), "{e}");
        let e = err(&mut g, "ij->k", &[a]);
        assert!(e.contains("output label 'k' is in no operand"), "{e}");
        let e = err(&mut g, "i1->i", &[a]);
        assert!(e.contains("labels are ASCII letters"), "{e}");
        let e = err(&mut g, "ij,jk,kl->il", &[a, b, b]);
        assert!(e.contains("one or two operands"), "{e}");
        let e = err(&mut g, "ij,jk->ik", &[a]);
        assert!(e.contains("expected 2 operands, got 1"), "{e}");
        let sq = g.input("sq", [2, 3]);
        let e = err(&mut g, "ii->", &[sq]);
        assert!(e.contains("label 'i' has size 2 in operand 0 (shape (2, 3)) but 3"), "{e}");
    }

    #[test]
    fn dependence_matches_the_jacobian_nonzeros() {
        for (spec, shapes) in [
            ("eai,eqaj->eqij", &[&[5, 4, 3][..], &[5, 2, 4, 3]][..]),
            ("eqij,eqaj->eai", &[&[5, 2, 3, 3], &[5, 2, 4, 3]]),
            ("ii->i", &[&[6, 6]]),
            ("e,eij->eij", &[&[8], &[8, 3, 3]]),
        ] {
            let (e, inputs) = case(spec, shapes, 3);
            let in_shapes: Vec<Shape> = inputs.iter().map(|a| a.shape.clone()).collect();
            for k in 0..inputs.len() {
                let Dependence::Pattern { row_starts, cols } = e.dependence(0, k, &in_shapes) else {
                    panic!("{spec}: operand {k} should be sparse")
                };
                // Perturb each input element and see which outputs move.
                let base = run(&e, &inputs);
                for j in 0..inputs[k].len() {
                    let mut moved = inputs.clone();
                    moved[k].data[j] += 1.0;
                    let y = run(&e, &moved);
                    for (i, (a, b)) in y.iter().zip(&base).enumerate() {
                        let declared = cols[row_starts[i]..row_starts[i + 1]].contains(&j);
                        assert!(a == b || declared, "{spec}: output {i} depends on operand {k}[{j}]");
                    }
                }
            }
        }
        let (e, inputs) = case("ij,jk->ik", &[&[3, 4], &[4, 2]], 1);
        let shapes: Vec<Shape> = inputs.iter().map(|a| a.shape.clone()).collect();
        assert_eq!(e.dependence(0, 0, &shapes), Dependence::Dense);
    }

    /// The local Jacobian of every operand, against the exact derivative of a multilinear map
    /// (`y(x + e_j) − y(x)`), and zero outside the declared entries.
    fn assert_local_jacobian_exact(e: &Einsum, inputs: &[Array], what: &str) {
        let shapes: Vec<Shape> = inputs.iter().map(|a| a.shape.clone()).collect();
        let base = run(e, inputs);
        for k in 0..inputs.len() {
            let dep = e.dependence(0, k, &shapes);
            let (n_out, n_in) = (base.len(), inputs[k].len());
            let rows: Vec<Vec<usize>> = match &dep {
                Dependence::Pattern { row_starts, cols } => {
                    (0..n_out).map(|i| cols[row_starts[i]..row_starts[i + 1]].to_vec()).collect()
                }
                Dependence::Dense => (0..n_out).map(|_| (0..n_in).collect()).collect(),
                other => panic!("{what}: unexpected dependence {other:?}"),
            };
            let mut values = vec![f64::NAN; rows.iter().map(Vec::len).sum()];
            let views: Vec<ArrayRef<'_>> =
                inputs.iter().map(|a| ArrayRef { data: &a.data, shape: a.shape.dims() }).collect();
            let y = ArrayRef { data: &base, shape: &[] };
            e.local_jacobian(0, k, &views, &[y], &mut values).expect("einsums provide local jacobians").unwrap();
            let mut dense = vec![0.0; n_out * n_in];
            let mut at = 0;
            for (i, cols) in rows.iter().enumerate() {
                for &j in cols {
                    dense[i * n_in + j] += values[at];
                    at += 1;
                }
            }
            for j in 0..n_in {
                let mut moved = inputs.to_vec();
                moved[k].data[j] += 1.0;
                let yj = run(e, &moved);
                for i in 0..n_out {
                    let want = yj[i] - base[i];
                    let got = dense[i * n_in + j];
                    assert!(
                        (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
                        "{what}: d y[{i}] / d x{k}[{j}] = {got}, expected {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn local_jacobians_are_exact() {
        for (n, (spec, shapes)) in CASES.iter().enumerate() {
            if shapes.iter().map(|s| s.iter().product::<usize>()).sum::<usize>() > 200 {
                continue;
            }
            let (e, inputs) = case(spec, shapes, 300 + n as u64);
            assert_local_jacobian_exact(&e, &inputs, spec);
        }
        let s = |d: &[usize]| Shape::from(d);
        let broadcast = Einsum::with_parts(vec![b"i".to_vec()], b"ij".to_vec(), &[s(&[3])], &[(b'j', 2)]).unwrap();
        assert_local_jacobian_exact(&broadcast, &[arr(&[3], 1)], "i->ij");
        let diagonal = Einsum::with_parts(vec![b"i".to_vec()], b"ii".to_vec(), &[s(&[3])], &[]).unwrap();
        assert_local_jacobian_exact(&diagonal, &[arr(&[3], 2)], "i->ii");
        let (e, inputs) = case("iij,jkk->ik", &[&[3, 3, 2], &[2, 4, 4]], 9);
        assert_local_jacobian_exact(&e, &inputs, "iij,jkk->ik");
    }

    #[test]
    fn identity_spec_adds_no_node() {
        let mut g = Graph::new();
        let a = g.input("a", [2, 3]);
        assert_eq!(einsum(&mut g, "ij->ij", &[a]).unwrap(), a);
        assert_eq!(g.n_ops(), 0);
    }

    #[test]
    fn program_evaluates_a_chain_of_einsums() {
        let mut g = Graph::new();
        let a = g.input_with("a", Array::new([2, 2], vec![1.0, 2.0, 3.0, 4.0]));
        let ab = einsum(&mut g, "ij,jk->ik", &[a, a]).unwrap();
        let tr = einsum(&mut g, "ii->", &[ab]).unwrap();
        let mut p = Program::compile(&g, &[tr]).unwrap();
        p.run().unwrap();
        assert_eq!(p.get(tr).unwrap(), &[7.0 + 22.0]);
    }

    /// A random einsum: labels with random sizes, two operands drawing from them, and an
    /// output of distinct labels present in the operands.
    fn random_case() -> impl Strategy<Value = (String, Vec<Vec<usize>>, u64)> {
        (
            prop::collection::vec(1usize..4, 6),
            prop::collection::vec(0usize..6, 0..4),
            prop::collection::vec(0usize..6, 0..4),
            prop::collection::vec(any::<bool>(), 6),
            any::<u64>(),
        )
            .prop_map(|(sizes, la, lb, keep, seed)| {
                let name = |i: usize| (b'a' + i as u8) as char;
                let mut out: Vec<usize> = Vec::new();
                for &l in la.iter().chain(&lb) {
                    if keep[l] && !out.contains(&l) {
                        out.push(l);
                    }
                }
                let spec = format!(
                    "{},{}->{}",
                    la.iter().map(|&i| name(i)).collect::<String>(),
                    lb.iter().map(|&i| name(i)).collect::<String>(),
                    out.iter().map(|&i| name(i)).collect::<String>()
                );
                let shapes = vec![la.iter().map(|&i| sizes[i]).collect(), lb.iter().map(|&i| sizes[i]).collect()];
                (spec, shapes, seed)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(64), ..ProptestConfig::default() })]
        #[test]
        fn random_einsums_match_brute_force((spec, shapes, seed) in random_case()) {
            let refs: Vec<&[usize]> = shapes.iter().map(|s| &s[..]).collect();
            let (e, inputs) = case(&spec, &refs, seed % 1000);
            let got = run(&e, &inputs);
            let want = reference(&e, &inputs).data;
            for (a, b) in got.iter().zip(&want) {
                prop_assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{}: {} vs {}", spec, a, b);
            }
        }

        #[test]
        fn random_einsum_local_jacobians_are_exact((spec, shapes, seed) in random_case()) {
            let refs: Vec<&[usize]> = shapes.iter().map(|s| &s[..]).collect();
            let (e, inputs) = case(&spec, &refs, seed % 1000);
            assert_local_jacobian_exact(&e, &inputs, &spec);
        }

        #[test]
        fn random_einsum_derivatives_pass(( spec, shapes, seed) in random_case()) {
            let refs: Vec<&[usize]> = shapes.iter().map(|s| &s[..]).collect();
            let (e, inputs) = case(&spec, &refs, seed % 1000);
            let checked = check_op(e, &inputs, Tol::default());
            prop_assert!(checked.is_ok(), "{}: {:?}", spec, checked);
        }
    }
}
