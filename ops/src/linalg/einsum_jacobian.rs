//! Local Jacobians of einsums: `∂y[c]/∂operand_k[e]` for the entries an einsum declares in its
//! dependence, so implicit operations on residuals built from `mat_vec`, `matmul` or any other
//! einsum assemble `∂R/∂y` by local accumulation instead of one forward run per column color
//! (a dense residual `A·y − b` would otherwise cost one tangent run per unknown).
//!
//! An einsum is linear in each operand, so the entry is the sum, over the labels only the other
//! operand has, of that operand's element at the label values fixed by `c` and `e` — or 1 for a
//! single-operand einsum — and 0 where `c` and `e` disagree on a shared label, where a label
//! repeated in `e` (a diagonal read) or in `c` (a diagonal write) takes two values.

use anguilla_graph::{ArrayRef, Dependence};

/// Row-major strides of an array of dimensions `dims`.
fn strides(dims: &[usize]) -> Vec<usize> {
    let mut s = vec![1usize; dims.len()];
    for k in (0..dims.len().saturating_sub(1)).rev() {
        s[k] = s[k + 1] * dims[k + 1];
    }
    s
}

/// The axes of an array with labels `labels` and dimensions `dims`, with their strides.
struct Axes {
    labels: Vec<u8>,
    dims: Vec<usize>,
    strides: Vec<usize>,
}

impl Axes {
    fn new(labels: &[u8], dims: &[usize]) -> Self {
        Axes { labels: labels.to_vec(), dims: dims.to_vec(), strides: strides(dims) }
    }

    /// Writes the label values of flat index `at` into `value` (`usize::MAX` = unset); false
    /// when a label already has another value.
    fn assign(&self, at: usize, value: &mut [usize; 128]) -> bool {
        for ((&l, &d), &s) in self.labels.iter().zip(&self.dims).zip(&self.strides) {
            let i = (at / s) % d;
            let v = &mut value[l as usize];
            if *v == usize::MAX {
                *v = i;
            } else if *v != i {
                return false;
            }
        }
        true
    }
}

/// Values of `∂y/∂x[input]` in the order of `dependence` (row by row), for the einsum with
/// operand labels `operands` and output labels `output`, whose label sizes are `size(l)`.
pub(super) fn local_values(
    operands: &[Vec<u8>],
    output: &[u8],
    size: impl Fn(u8) -> usize,
    input: usize,
    x: &[ArrayRef<'_>],
    dependence: &Dependence,
    values: &mut [f64],
) {
    let dims = |labels: &[u8]| labels.iter().map(|&l| size(l)).collect::<Vec<usize>>();
    let out = Axes::new(output, &dims(output));
    let own = Axes::new(&operands[input], &dims(&operands[input]));
    let other =
        (operands.len() == 2).then(|| (Axes::new(&operands[1 - input], &dims(&operands[1 - input])), x[1 - input]));
    // Labels only the other operand has are summed over; the rest are fixed by (c, e).
    let mut summed: Vec<(u8, usize, usize)> = Vec::new(); // (label, size, stride in the other operand)
    if let Some((axes, _)) = &other {
        for (k, &l) in axes.labels.iter().enumerate() {
            if output.contains(&l) || own.labels.contains(&l) {
                continue;
            }
            match summed.iter_mut().find(|s| s.0 == l) {
                Some(s) => s.2 += axes.strides[k], // a repeated label walks the diagonal
                None => summed.push((l, size(l), axes.strides[k])),
            }
        }
    }
    let n_summed: usize = summed.iter().map(|s| s.1).product();
    let mut touched: Vec<u8> = output.to_vec();
    touched.extend(&own.labels);
    let n_out: usize = out.dims.iter().product();
    let n_in: usize = own.dims.iter().product();
    let mut value = [usize::MAX; 128];
    let mut counter = vec![0usize; summed.len()];
    let mut entry = 0;
    for c in 0..n_out {
        let cols: &mut dyn Iterator<Item = usize> = match dependence {
            Dependence::Pattern { row_starts, cols } => &mut cols[row_starts[c]..row_starts[c + 1]].iter().copied(),
            Dependence::Dense => &mut (0..n_in),
            Dependence::Diagonal => &mut (c..c + 1),
            Dependence::Independent => &mut (0..0),
        };
        for e in cols {
            for &l in &touched {
                value[l as usize] = usize::MAX;
            }
            let consistent = out.assign(c, &mut value) && own.assign(e, &mut value);
            values[entry] = match (&other, consistent) {
                (_, false) => 0.0,
                (None, true) => 1.0,
                (Some((axes, data)), true) => {
                    // Every label of the other operand is fixed by (c, e) or summed over.
                    let mut base = 0;
                    for (&l, &s) in axes.labels.iter().zip(&axes.strides) {
                        let v = value[l as usize];
                        if v != usize::MAX {
                            base += v * s;
                        }
                    }
                    if summed.is_empty() {
                        data.data[base]
                    } else {
                        counter.fill(0);
                        let mut offset = base;
                        let mut total = 0.0;
                        for _ in 0..n_summed {
                            total += data.data[offset];
                            for (k, s) in summed.iter().enumerate().rev() {
                                counter[k] += 1;
                                offset += s.2;
                                if counter[k] < s.1 {
                                    break;
                                }
                                offset -= s.1 * s.2;
                                counter[k] = 0;
                            }
                        }
                        total
                    }
                }
            };
            entry += 1;
        }
    }
    debug_assert_eq!(entry, values.len(), "one value per declared entry");
}
