//! Measures where sparse LU overtakes dense LU for one refactorization plus one solve (the cost
//! of a Newton iteration's linear algebra), on three pattern families. Run in release mode:
//!
//! ```text
//! cargo run --release -p anguilla-solvers --example linear_crossover
//! ```
//!
//! The result sets `DENSE_THRESHOLD` (the size below which `LinearKind::Auto` uses dense LU).

use anguilla_graph::{LinearKind, LinearSolver, SparsityPattern};
use anguilla_solvers::FaerLinearSolver;
use std::hint::black_box;
use std::time::Instant;

fn grid(n: usize) -> SparsityPattern {
    let k = (n as f64).sqrt().round() as usize;
    let mut e = Vec::new();
    for j in 0..k {
        for i in 0..k {
            let c = i + k * j;
            e.push((c, c));
            if i > 0 {
                e.push((c - 1, c));
                e.push((c, c - 1));
            }
            if j > 0 {
                e.push((c - k, c));
                e.push((c, c - k));
            }
        }
    }
    SparsityPattern::from_entries(k * k, k * k, &e)
}

fn chain(n: usize) -> SparsityPattern {
    let mut e = Vec::new();
    for c in 0..n {
        e.push((c, c));
        if c > 0 {
            e.push((c - 1, c));
            e.push((c, c - 1));
        }
    }
    SparsityPattern::from_entries(n, n, &e)
}

/// A fully coupled block (a small implicit operation whose residuals all see all states).
fn full(n: usize) -> SparsityPattern {
    SparsityPattern::dense(n, n)
}

/// A random pattern with about half of the entries stored (and the diagonal).
fn half(n: usize) -> SparsityPattern {
    let mut seed = 0x9e37_79b9_u64 ^ n as u64;
    let mut e = Vec::new();
    for c in 0..n {
        for r in 0..n {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            if r == c || (seed >> 63) == 1 {
                e.push((r, c));
            }
        }
    }
    SparsityPattern::from_entries(n, n, &e)
}

fn values(p: &SparsityPattern) -> Vec<f64> {
    let mut v = vec![0.0; p.nnz()];
    let mut seed = 0x1234_5678_u64;
    for c in 0..p.ncols {
        let range = p.col_starts[c]..p.col_starts[c + 1];
        for (value, &row) in v[range.clone()].iter_mut().zip(&p.row_indices[range]) {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            *value = if row == c { p.ncols as f64 } else { u };
        }
    }
    v
}

/// Median time in microseconds of factor + solve.
fn time_us(kind: LinearKind, p: &SparsityPattern, vals: &[f64]) -> f64 {
    let mut f = FaerLinearSolver::new(kind).analyze(p).unwrap();
    let mut rhs = vec![1.0; p.ncols];
    let reps = (200_000 / (p.nnz() + 10)).clamp(20, 5000);
    let mut samples = Vec::new();
    for _ in 0..7 {
        let t = Instant::now();
        for _ in 0..reps {
            f.factor(black_box(vals)).unwrap();
            rhs.fill(1.0);
            f.solve_in_place(&mut rhs).unwrap();
        }
        samples.push(t.elapsed().as_secs_f64() * 1e6 / reps as f64);
    }
    samples.sort_by(f64::total_cmp);
    samples[3]
}

/// A pattern family: its name, its generator by size, and the sizes to measure.
type Family = (&'static str, fn(usize) -> SparsityPattern, &'static [usize]);

fn main() {
    let families: [Family; 4] = [
        ("2-D five-point grid", grid, &[4, 9, 16, 25, 36, 49, 64, 81, 100, 144, 196, 256]),
        ("tridiagonal chain", chain, &[4, 8, 16, 24, 32, 48, 64, 96, 128, 192, 256]),
        ("fully coupled", full, &[4, 8, 16, 24, 32, 48, 64, 96, 128, 256, 512]),
        ("random, half filled", half, &[16, 32, 64, 128, 256, 512]),
    ];
    println!("numeric factorization + one solve, median of 7 batches (release, Par::Seq)");
    for (name, make, sizes) in families {
        println!("\n{name}");
        println!("{:>6}  {:>8}  {:>12}  {:>12}  {:>7}", "n", "nnz", "dense_lu us", "sparse_lu us", "ratio");
        let mut crossover = None;
        for &n in sizes {
            let p = make(n);
            let v = values(&p);
            let dense = time_us(LinearKind::DenseLu, &p, &v);
            let sparse = time_us(LinearKind::SparseLu, &p, &v);
            if crossover.is_none() && sparse < dense {
                crossover = Some(p.ncols);
            }
            println!("{:>6}  {:>8}  {dense:>12.2}  {sparse:>12.2}  {:>7.2}", p.ncols, p.nnz(), sparse / dense);
        }
        match crossover {
            Some(n) => println!("sparse LU first faster at n = {n}"),
            None => println!("dense LU faster at every size measured"),
        }
    }
}
