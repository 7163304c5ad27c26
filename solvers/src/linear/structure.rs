//! Checks shared by every factorization: pattern validity, structural rank, finite values and
//! solutions, and the `catch_unwind` boundary around faer.

use anguilla_graph::{LinearError, SparsityPattern};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Checks that `pattern` is a well-formed square CSC pattern (offsets consistent, rows sorted,
/// unique and in range).
///
/// # Errors
/// [`LinearError::Dimension`] naming the first inconsistency.
pub(crate) fn validate_pattern(name: &str, pattern: &SparsityPattern) -> Result<(), LinearError> {
    let n = pattern.ncols;
    if pattern.nrows != n {
        return Err(LinearError::Dimension(format!(
            "{name}: the matrix must be square, found {} rows and {} columns",
            pattern.nrows, pattern.ncols
        )));
    }
    if pattern.col_starts.len() != n + 1 {
        return Err(LinearError::Dimension(format!(
            "{name}: col_starts has {} entries, expected ncols + 1 = {}",
            pattern.col_starts.len(),
            n + 1
        )));
    }
    if pattern.col_starts[0] != 0 || pattern.col_starts[n] != pattern.row_indices.len() {
        return Err(LinearError::Dimension(format!(
            "{name}: col_starts must run from 0 to nnz = {}, found {} to {}",
            pattern.row_indices.len(),
            pattern.col_starts[0],
            pattern.col_starts[n]
        )));
    }
    for c in 0..n {
        let (a, b) = (pattern.col_starts[c], pattern.col_starts[c + 1]);
        if a > b {
            return Err(LinearError::Dimension(format!("{name}: col_starts decreases at column {c}")));
        }
        let rows = &pattern.row_indices[a..b];
        if let Some(&r) = rows.iter().find(|&&r| r >= n) {
            return Err(LinearError::Dimension(format!(
                "{name}: row index {r} in column {c} is out of range for {n} rows"
            )));
        }
        if rows.windows(2).any(|w| w[0] >= w[1]) {
            return Err(LinearError::Dimension(format!(
                "{name}: row indices of column {c} are not strictly increasing"
            )));
        }
    }
    Ok(())
}

/// Checks that a square pattern has full structural rank (a perfect matching of rows to
/// columns exists), so that some choice of values makes it nonsingular.
///
/// Uses depth-first augmenting paths with an explicit stack (no recursion), after a greedy
/// first pass; `O(n · nnz)` in the worst case and close to `O(nnz)` on finite-element and
/// stencil patterns.
///
/// # Errors
/// [`LinearError::Singular`] naming an empty column or row, or the structural rank.
pub(crate) fn check_structural_rank(name: &str, pattern: &SparsityPattern) -> Result<(), LinearError> {
    let n = pattern.ncols;
    let col = |c: usize| &pattern.row_indices[pattern.col_starts[c]..pattern.col_starts[c + 1]];
    if let Some(c) = (0..n).find(|&c| col(c).is_empty()) {
        return Err(LinearError::Singular(format!("{name}: column {c} has no stored entries")));
    }
    let mut row_used = vec![false; n];
    for &r in &pattern.row_indices {
        row_used[r] = true;
    }
    if let Some(r) = row_used.iter().position(|&u| !u) {
        return Err(LinearError::Singular(format!("{name}: row {r} has no stored entries")));
    }

    const NONE: usize = usize::MAX;
    let mut row_match = vec![NONE; n];
    let mut col_match = vec![NONE; n];
    for (c, matched) in col_match.iter_mut().enumerate() {
        if let Some(&r) = col(c).iter().find(|&&r| row_match[r] == NONE) {
            row_match[r] = c;
            *matched = r;
        }
    }
    // Augmenting-path search: `visited[r] == stamp` marks rows seen in the current search;
    // the stack holds (column, next position in its row list).
    let mut visited = vec![NONE; n];
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut rank = col_match.iter().filter(|&&r| r != NONE).count();
    for start in 0..n {
        if col_match[start] != NONE {
            continue;
        }
        stack.clear();
        stack.push((start, 0));
        let mut found = false;
        while let Some(top) = stack.last_mut() {
            let rows = col(top.0);
            if top.1 >= rows.len() {
                stack.pop();
                continue;
            }
            let r = rows[top.1];
            top.1 += 1;
            if visited[r] == start {
                continue;
            }
            visited[r] = start;
            if row_match[r] == NONE {
                // Flip the path: every column on the stack takes the row it reached through.
                let mut row = r;
                while let Some((c, _)) = stack.pop() {
                    let previous = col_match[c];
                    col_match[c] = row;
                    row_match[row] = c;
                    row = previous;
                }
                found = true;
                break;
            }
            stack.push((row_match[r], 0));
        }
        if found {
            rank += 1;
        }
    }
    if rank < n {
        let c = col_match.iter().position(|&r| r == NONE).unwrap_or(0);
        return Err(LinearError::Singular(format!(
            "{name}: the pattern is structurally singular (structural rank {rank} of {n}; column {c} cannot be matched to a row)"
        )));
    }
    Ok(())
}

/// Checks that every diagonal entry is stored (a Cholesky factorization needs all of them).
///
/// # Errors
/// [`LinearError::Singular`] naming the first missing diagonal entry.
pub(crate) fn check_diagonal(name: &str, pattern: &SparsityPattern) -> Result<(), LinearError> {
    match (0..pattern.ncols).find(|&c| pattern.position(c, c).is_none()) {
        Some(c) => Err(LinearError::Singular(format!(
            "{name}: diagonal entry ({c}, {c}) is not in the pattern, so the matrix cannot be positive definite"
        ))),
        None => Ok(()),
    }
}

/// Checks the value array of a factorization: its length and that every entry is finite.
///
/// # Errors
/// [`LinearError::Dimension`] for a wrong length, [`LinearError::NonFinite`] naming the first
/// non-finite entry by (row, column).
pub(crate) fn check_values(name: &str, pattern: &SparsityPattern, values: &[f64]) -> Result<(), LinearError> {
    if values.len() != pattern.nnz() {
        return Err(LinearError::Dimension(format!(
            "{name}: {} values given for a pattern with {} stored entries",
            values.len(),
            pattern.nnz()
        )));
    }
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        let c = pattern.col_starts.partition_point(|&s| s <= k) - 1;
        let r = pattern.row_indices[k];
        return Err(LinearError::NonFinite(format!(
            " in the input: {name} was given the matrix entry ({r}, {c}) = {}",
            values[k]
        )));
    }
    Ok(())
}

/// Checks the length of a right-hand side and that it is finite.
///
/// # Errors
/// [`LinearError::Dimension`] or [`LinearError::NonFinite`].
pub(crate) fn check_rhs(name: &str, n: usize, rhs: &[f64]) -> Result<(), LinearError> {
    if rhs.len() != n {
        return Err(LinearError::Dimension(format!(
            "{name}: right-hand side has {} entries, the matrix has {n} rows",
            rhs.len()
        )));
    }
    if let Some(i) = rhs.iter().position(|v| !v.is_finite()) {
        return Err(LinearError::NonFinite(format!(
            " in the input: {name} was given the right-hand side entry {i} = {}",
            rhs[i]
        )));
    }
    Ok(())
}

/// Checks a solution for non-finite entries (faer reports a numerically singular factor by
/// returning `NaN`/`inf`, not an error).
///
/// # Errors
/// [`LinearError::NonFinite`] naming the first non-finite entry and how many there are.
pub(crate) fn check_solution(name: &str, x: &[f64]) -> Result<(), LinearError> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => {
            let count = x.iter().filter(|v| !v.is_finite()).count();
            Err(LinearError::NonFinite(format!(
                " in the {name} solution: {count} of {} entries, first x[{i}] = {} (the matrix is numerically singular)",
                x.len(),
                x[i]
            )))
        }
    }
}

/// Runs `f`, turning a panic inside faer into [`LinearError::Singular`] with its message.
pub(crate) fn guarded<T>(name: &str, what: &str, f: impl FnOnce() -> Result<T, LinearError>) -> Result<T, LinearError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(result) => result,
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(LinearError::Singular(format!("{name}: faer panicked during {what}: {message}")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn structural_rank_detects_matching_deficit() {
        // Columns 0 and 1 both only touch row 0: rank 2 of 3.
        let p = SparsityPattern::from_entries(3, 3, &[(0, 0), (0, 1), (1, 2), (2, 2)]);
        let err = check_structural_rank("t", &p).unwrap_err();
        assert!(matches!(&err, LinearError::Singular(m) if m.contains("structural rank 2 of 3")), "{err}");
    }

    #[test]
    fn structural_rank_accepts_permuted_diagonal_needing_augmentation() {
        // Greedy matches column 0 to row 0, then column 1 needs the path 1 -> row 0 -> column 0 -> row 1.
        let p = SparsityPattern::from_entries(3, 3, &[(0, 0), (1, 0), (0, 1), (2, 2)]);
        assert_eq!(check_structural_rank("t", &p), Ok(()));
    }

    #[test]
    fn empty_row_and_column_are_named() {
        let p = SparsityPattern::from_entries(2, 2, &[(0, 0), (1, 0)]);
        let err = check_structural_rank("t", &p).unwrap_err();
        assert_eq!(err, LinearError::Singular("t: column 1 has no stored entries".into()));
        let p = SparsityPattern::from_entries(2, 2, &[(0, 0), (0, 1)]);
        let err = check_structural_rank("t", &p).unwrap_err();
        assert_eq!(err, LinearError::Singular("t: row 1 has no stored entries".into()));
    }

    #[test]
    fn bad_patterns_are_dimension_errors() {
        let mut p = SparsityPattern::from_entries(2, 2, &[(0, 0), (1, 1)]);
        p.row_indices[1] = 5;
        assert!(matches!(validate_pattern("t", &p), Err(LinearError::Dimension(m)) if m.contains("out of range")));
        let p = SparsityPattern::from_entries(2, 3, &[(0, 0)]);
        assert!(matches!(validate_pattern("t", &p), Err(LinearError::Dimension(m)) if m.contains("square")));
    }

    #[test]
    fn non_finite_value_is_located() {
        let p = SparsityPattern::from_entries(2, 2, &[(0, 0), (1, 0), (1, 1)]);
        let err = check_values("t", &p, &[1.0, 2.0, f64::NAN]).unwrap_err();
        assert!(matches!(&err, LinearError::NonFinite(m) if m.contains("(1, 1) = NaN")), "{err}");
    }

    #[test]
    fn panics_become_errors() {
        let err = guarded::<()>("t", "testing", || panic!("boom")).unwrap_err();
        assert_eq!(err, LinearError::Singular("t: faer panicked during testing: boom".into()));
    }
}
