//! The faer linear solvers against dense references: plain and transposed solves,
//! refactorization with a reused analysis, the lower-triangle contract of Cholesky, and every
//! failure mode.

#![allow(clippy::needless_range_loop, reason = "CSC loops over columns and their entries read best indexed")]

mod common;

use anguilla_graph::{Factorization, LinearError, LinearKind, LinearSolver, SparsityPattern};
use anguilla_solvers::{DENSE_FILL_MAX_N, DENSE_THRESHOLD, FaerLinearSolver, linear_solver};
use common::SplitMix;
use common::bratu::Bratu;

/// A random unsymmetric sparse matrix: a diagonal, the two off-diagonals at distance 1 and 7,
/// and a few random entries; diagonally dominant so it is well conditioned.
fn random_matrix(n: usize, seed: u64) -> (SparsityPattern, Vec<f64>) {
    let mut rng = SplitMix(seed);
    let mut entries = Vec::new();
    for k in 0..n {
        entries.push((k, k));
        for d in [1, 7] {
            if k + d < n {
                entries.push((k + d, k));
                entries.push((k, k + d));
            }
        }
        let r = (rng.next_u64() % n as u64) as usize;
        entries.push((r, k));
    }
    let pattern = SparsityPattern::from_entries(n, n, &entries);
    let mut values: Vec<f64> = (0..pattern.nnz()).map(|_| rng.uniform()).collect();
    for k in 0..n {
        values[pattern.position(k, k).unwrap()] = 8.0 + rng.uniform();
    }
    (pattern, values)
}

fn dense(pattern: &SparsityPattern, values: &[f64]) -> Vec<Vec<f64>> {
    let mut a = vec![vec![0.0; pattern.ncols]; pattern.nrows];
    for c in 0..pattern.ncols {
        for k in pattern.col_starts[c]..pattern.col_starts[c + 1] {
            a[pattern.row_indices[k]][c] = values[k];
        }
    }
    a
}

fn mat_vec(a: &[Vec<f64>], x: &[f64], transpose: bool) -> Vec<f64> {
    let n = a.len();
    (0..n).map(|i| (0..n).map(|j| if transpose { a[j][i] } else { a[i][j] } * x[j]).sum()).collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn rhs(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix(seed);
    (0..n).map(|_| rng.uniform()).collect()
}

#[test]
fn plain_and_transposed_solves_match_dense_references() {
    for kind in [LinearKind::DenseLu, LinearKind::SparseLu, LinearKind::Auto] {
        for n in [5, 60, 200] {
            let (pattern, values) = random_matrix(n, 7 + n as u64);
            let a = dense(&pattern, &values);
            let mut f = linear_solver(kind).analyze(&pattern).unwrap();
            f.factor(&values).unwrap();
            let b = rhs(n, 3);
            let mut x = b.clone();
            f.solve_in_place(&mut x).unwrap();
            assert!(max_abs_diff(&mat_vec(&a, &x, false), &b) < 1e-13, "{kind:?} n={n}");
            let mut xt = b.clone();
            f.solve_transpose_in_place(&mut xt).unwrap();
            assert!(max_abs_diff(&mat_vec(&a, &xt, true), &b) < 1e-13, "{kind:?} n={n} transposed");
            assert!(max_abs_diff(&x, &xt) > 1e-6, "the matrix should be unsymmetric");
        }
    }
}

#[test]
fn refactorization_reuses_the_analysis_and_counts() {
    let n = 80;
    let (pattern, values) = random_matrix(n, 11);
    let solver = FaerLinearSolver::new(LinearKind::SparseLu);
    let mut f = solver.analyze(&pattern).unwrap();
    let mut g = solver.clone().analyze(&pattern).unwrap();
    for k in 0..3 {
        let scaled: Vec<f64> = values.iter().enumerate().map(|(i, v)| v * (1.0 + 0.1 * ((i + k) % 5) as f64)).collect();
        let a = dense(&pattern, &scaled);
        f.factor(&scaled).unwrap();
        let b = rhs(n, k as u64);
        let mut x = b.clone();
        f.solve_in_place(&mut x).unwrap();
        assert!(max_abs_diff(&mat_vec(&a, &x, false), &b) < 1e-13, "refactorization {k}");
    }
    g.factor(&values).unwrap();
    assert_eq!(f.n_factorizations(), 3);
    assert_eq!(g.n_factorizations(), 1);
    assert_eq!(solver.total_factorizations(), 4);
}

#[test]
fn cholesky_reads_only_the_lower_triangle() {
    // The Bratu matrix −J is SPD; spoil the stored upper triangle: the solution must not change.
    let mut bratu = Bratu::new(12, 3.0, LinearKind::SparseLlt);
    let u = vec![0.1; 144];
    bratu.assemble(&u);
    let pattern = bratu.pattern.clone();
    let values = bratu.values().to_vec();
    let mut spoiled = values.clone();
    for c in 0..pattern.ncols {
        for k in pattern.col_starts[c]..pattern.col_starts[c + 1] {
            if pattern.row_indices[k] < c {
                spoiled[k] = 1e3;
            }
        }
    }
    let a = dense(&pattern, &values);
    let b = rhs(144, 5);
    let solver = linear_solver(LinearKind::SparseLlt);
    for v in [&values, &spoiled] {
        let mut f = solver.analyze(&pattern).unwrap();
        f.factor(v).unwrap();
        let mut x = b.clone();
        f.solve_in_place(&mut x).unwrap();
        let scale = b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(max_abs_diff(&mat_vec(&a, &x, false), &b) < 1e-11 * scale * 1e3);
        let mut xt = b.clone();
        f.solve_transpose_in_place(&mut xt).unwrap();
        assert_eq!(x, xt);
    }
    // A pattern with only the lower triangle gives the same answer.
    let lower: Vec<(usize, usize)> = (0..pattern.ncols)
        .flat_map(|c| {
            pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]]
                .iter()
                .filter(move |&&r| r >= c)
                .map(move |&r| (r, c))
        })
        .collect();
    let lower_pattern = SparsityPattern::from_entries(144, 144, &lower);
    let lower_values: Vec<f64> = lower.iter().map(|&(r, c)| values[pattern.position(r, c).unwrap()]).collect();
    let mut f = solver.analyze(&lower_pattern).unwrap();
    f.factor(&lower_values).unwrap();
    let mut x_lower = b.clone();
    f.solve_in_place(&mut x_lower).unwrap();
    let mut full = solver.analyze(&pattern).unwrap();
    full.factor(&values).unwrap();
    let mut x_full = b.clone();
    full.solve_in_place(&mut x_full).unwrap();
    assert!(max_abs_diff(&x_lower, &x_full) < 1e-14);
}

#[test]
fn cholesky_rejects_indefinite_matrices_naming_the_column() {
    // diag(2, -1, 3): not positive definite at column 1.
    let pattern = SparsityPattern::from_entries(3, 3, &[(0, 0), (1, 1), (2, 2)]);
    let mut f = linear_solver(LinearKind::SparseLlt).analyze(&pattern).unwrap();
    let err = f.factor(&[2.0, -1.0, 3.0]).unwrap_err();
    match &err {
        LinearError::Singular(m) => assert!(m.contains("not positive definite") && m.contains("column 1"), "{m}"),
        other => panic!("{other:?}"),
    }
    let mut x = vec![1.0; 3];
    assert!(matches!(f.solve_in_place(&mut x), Err(LinearError::Singular(m)) if m.contains("no usable factorization")));
    // −J of Bratu with one diagonal entry spoiled; faer factorizes m = 8 with its simplicial
    // kernel and m = 200 (40 000 unknowns) with its supernodal one.
    for (m, column) in [(8, 27), (200, 20_123)] {
        let mut bratu = Bratu::new(m, 1.0, LinearKind::SparseLlt);
        bratu.assemble(&vec![0.0; m * m]);
        let mut values = bratu.values().to_vec();
        values[bratu.pattern.position(column, column).unwrap()] = -1e6;
        let mut f = linear_solver(LinearKind::SparseLlt).analyze(&bratu.pattern).unwrap();
        let err = f.factor(&values).unwrap_err();
        assert!(err.to_string().contains(&format!("pivot for column {column} ")), "m = {m}: {err}");
    }
    // The missing diagonal is caught by the analysis.
    let no_diagonal = SparsityPattern::from_entries(2, 2, &[(0, 0), (1, 0), (0, 1)]);
    let err = linear_solver(LinearKind::SparseLlt).analyze(&no_diagonal).unwrap_err();
    assert_eq!(
        err.to_string(),
        "singular matrix: sparse_llt: diagonal entry (1, 1) is not in the pattern, so the matrix cannot be positive definite"
    );
}

#[test]
fn structurally_singular_patterns_fail_in_analyze() {
    for kind in [LinearKind::DenseLu, LinearKind::SparseLu] {
        let solver = linear_solver(kind);
        let empty_column = SparsityPattern::from_entries(3, 3, &[(0, 0), (1, 0), (2, 2)]);
        assert!(
            matches!(solver.analyze(&empty_column), Err(LinearError::Singular(m)) if m.contains("column 1 has no stored entries"))
        );
        // Rows 1 and 2 are only touched by column 0: structural rank 2.
        let deficit = SparsityPattern::from_entries(3, 3, &[(0, 0), (1, 0), (2, 0), (0, 1), (0, 2)]);
        assert!(
            matches!(solver.analyze(&deficit), Err(LinearError::Singular(m)) if m.contains("structural rank 2 of 3"))
        );
        let rectangular = SparsityPattern::from_entries(2, 3, &[(0, 0), (1, 1), (1, 2)]);
        assert!(matches!(solver.analyze(&rectangular), Err(LinearError::Dimension(_))));
    }
}

#[test]
fn numerically_singular_matrices_fail_in_factor() {
    // A 5-point Laplacian pattern whose values make two columns equal.
    let pattern = Bratu::pattern(4);
    let n = 16;
    let mut values = vec![0.0; pattern.nnz()];
    for c in 0..n {
        for k in pattern.col_starts[c]..pattern.col_starts[c + 1] {
            values[k] = if pattern.row_indices[k] == c { 4.0 } else { -1.0 };
        }
    }
    // Make column 5 a copy of column 5's pattern with values of a rank-deficient 2×2 block:
    // set the 2×2 block on unknowns {0, 1} to [[1, 1], [1, 1]] and clear their other entries.
    for c in [0, 1] {
        for k in pattern.col_starts[c]..pattern.col_starts[c + 1] {
            let r = pattern.row_indices[k];
            values[k] = if r < 2 { 1.0 } else { 0.0 };
        }
    }
    for kind in [LinearKind::DenseLu, LinearKind::SparseLu] {
        let mut f = linear_solver(kind).analyze(&pattern).unwrap();
        let err = f.factor(&values).unwrap_err();
        assert!(
            matches!(&err, LinearError::Singular(m) if m.contains("singular") || m.contains("pivot")),
            "{kind:?}: {err}"
        );
        let mut x = vec![1.0; n];
        assert!(f.solve_in_place(&mut x).is_err());
    }
}

#[test]
fn bad_values_and_right_hand_sides_are_reported() {
    let (pattern, mut values) = random_matrix(30, 1);
    for kind in [LinearKind::DenseLu, LinearKind::SparseLu] {
        let mut f = linear_solver(kind).analyze(&pattern).unwrap();
        assert!(matches!(f.factor(&values[1..]), Err(LinearError::Dimension(_))));
        f.factor(&values).unwrap();
        let mut short = vec![1.0; 29];
        assert!(matches!(f.solve_in_place(&mut short), Err(LinearError::Dimension(_))));
        let mut with_nan = vec![1.0; 30];
        with_nan[4] = f64::NAN;
        let err = f.solve_transpose_in_place(&mut with_nan).unwrap_err();
        assert!(matches!(&err, LinearError::NonFinite(m) if m.contains("right-hand side entry 4 = NaN")), "{err}");
        let k = pattern.position(3, 3).unwrap();
        let saved = values[k];
        values[k] = f64::INFINITY;
        let err = f.factor(&values).unwrap_err();
        assert!(matches!(&err, LinearError::NonFinite(m) if m.contains("(3, 3) = inf")), "{err}");
        values[k] = saved;
    }
}

#[test]
fn auto_picks_dense_for_small_or_filled_patterns() {
    let solver = FaerLinearSolver::new(LinearKind::Auto);
    let chain = |n: usize| {
        let e: Vec<(usize, usize)> = (0..n).flat_map(|c| [(c, c), (c, (c + 1) % n)]).collect();
        SparsityPattern::from_entries(n, n, &e)
    };
    assert_eq!(solver.resolve(&chain(DENSE_THRESHOLD - 1)), LinearKind::DenseLu);
    assert_eq!(solver.resolve(&chain(DENSE_THRESHOLD)), LinearKind::SparseLu);
    assert_eq!(solver.resolve(&SparsityPattern::dense(100, 100)), LinearKind::DenseLu);
    assert_eq!(
        solver.resolve(&SparsityPattern::dense(DENSE_FILL_MAX_N + 1, DENSE_FILL_MAX_N + 1)),
        LinearKind::DenseLu,
        "a dense pattern stays dense above the measured crossover range"
    );
    assert_eq!(solver.resolve(&SparsityPattern::dense(1500, 1500)), LinearKind::DenseLu);
    assert_eq!(solver.clone().with_dense_threshold(10).resolve(&chain(20)), LinearKind::SparseLu);
    assert_eq!(FaerLinearSolver::new(LinearKind::SparseLlt).resolve(&chain(3)), LinearKind::SparseLlt);
    assert_eq!(solver.name(), "auto");
    assert_eq!(linear_solver(LinearKind::SparseLu).name(), "sparse_lu");
    let f: Box<dyn Factorization> = solver.analyze(&SparsityPattern::dense(4, 4)).unwrap();
    assert!(format!("{f:?}").starts_with("DenseLu"));
    let f = solver.analyze(&Bratu::pattern(8)).unwrap();
    assert!(format!("{f:?}").starts_with("SparseLu"));
}
