//! The structural operations (reductions, layout, indexing, concatenation) evaluate without
//! allocating: a compiled program using all of them, and their derivatives, runs with zero
//! allocations after the first run.

use anguilla_graph::{Array, Graph, Program, jvp, vjp};
use anguilla_ops::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts allocations of the current thread (tests run on several threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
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
fn structural_programs_run_without_allocating() {
    let mut g = Graph::new();
    let data: Vec<f64> = (0..60).map(|k| 0.1 * k as f64 + 0.05).collect();
    let x = g.input_with("x", Array::new([3, 4, 5], data));
    let p = permute(&mut g, x, &[2, 0, 1]).unwrap();
    let t = transpose(&mut g, p).unwrap();
    let r = reshape(&mut g, t, [5, 12]).unwrap();
    let spans = [AxisSlice::new(0, 1, 5, 2), AxisSlice::range(1, 2, 10)];
    let s = slice_axes(&mut g, r, &spans).unwrap();
    let padded = pad(&mut g, s, [5, 12], &spans).unwrap();
    let v = slice(&mut g, r, 0, 0, 1, 1).unwrap();
    let u = slice_update(&mut g, padded, v, &[AxisSlice::range(0, 4, 5)]).unwrap();
    let idx = Indices::new([2, 3], vec![0, 4, 4, 1, 2, 3]);
    let gth = gather(&mut g, u, 0, &idx).unwrap();
    let sc = scatter_add(&mut g, gth, 0, &idx, 5).unwrap();
    let parts = split(&mut g, sc, 1, &[5, 7]).unwrap();
    let c = concat(&mut g, &[parts[1], parts[0]], 1).unwrap();
    let st = stack(&mut g, &[c, u], 1).unwrap();
    let m = mean(&mut g, st, &[1]).unwrap();
    let n = norm(&mut g, m, &[0]).unwrap();
    let pr = prod(&mut g, x, &[1]).unwrap();
    let ps = sum(&mut g, pr, &[0]).unwrap();
    let out = concat(&mut g, &[n, ps], 0).unwrap();
    // Seeds are inputs, so no derivative node is folded into a constant at compile time.
    let y_bar = g.input_with("y_bar", Array::new([17], vec![0.5; 17]));
    let x_dot = g.input_with("x_dot", Array::new([3, 4, 5], vec![0.25; 60]));
    let x_bar = vjp(&mut g, &[out], &[y_bar], &[x]).unwrap()[0].unwrap();
    let y_dot = jvp(&mut g, &[out], &[x], &[x_dot]).unwrap()[0].unwrap();
    let mut program = Program::compile(&g, &[out, x_bar, y_dot]).unwrap();
    program.run().unwrap();
    let count = allocations_during(|| program.run().unwrap());
    assert_eq!(count, 0, "a run allocated {count} times");
}
