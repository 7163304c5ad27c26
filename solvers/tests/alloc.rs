//! Refactorizations and solves reuse their storage: after the first numeric factorization,
//! `factor` and the solves perform no heap allocation.

mod common;

use anguilla_graph::LinearKind;
use common::bratu::Bratu;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn refactorization_and_solves_do_not_allocate() {
    // m = 5 and 20 use faer's simplicial kernels; Cholesky at m = 200 its supernodal kernel.
    // faer 0.24's supernodal LU (chosen from m ≈ 100 on) allocates its per-supernode
    // contribution blocks inside `factorize_numeric_lu`, which its API does not let a caller
    // preallocate, so it is not listed here.
    for (kind, sizes) in [
        (LinearKind::DenseLu, &[5usize][..]),
        (LinearKind::SparseLu, &[5, 20][..]),
        (LinearKind::SparseLlt, &[5, 20, 200][..]),
    ] {
        for &m in sizes {
            let mut bratu = Bratu::new(m, 1.0, LinearKind::SparseLlt);
            bratu.assemble(&vec![0.1; m * m]);
            let values = bratu.values().to_vec();
            let mut f = anguilla_solvers::linear_solver(kind).analyze(&bratu.pattern).unwrap();
            f.factor(&values).unwrap();
            let mut rhs = vec![1.0; m * m];
            let scaled: Vec<f64> = values.iter().map(|v| 1.5 * v).collect();
            let count = allocations_during(|| {
                f.factor(&scaled).unwrap();
                f.solve_in_place(&mut rhs).unwrap();
                f.solve_transpose_in_place(&mut rhs).unwrap();
            });
            assert_eq!(count, 0, "{kind:?} m = {m}: {count} allocations in a refactorization and two solves");
        }
    }
}
