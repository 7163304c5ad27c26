//! `Program::run` allocates nothing (STYLE B8): repeated runs of a compiled 10⁴-node program —
//! the B0 workload, and its reverse-mode gradient — counted with this test binary's own
//! counting global allocator.
//!
//! The counter is per thread, so allocations of the test harness or of other tests running in
//! parallel do not count.

use anguilla::graph::{Program, derivative};
use anguilla::models::bench::{B0Options, build_b0, run_b0};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: a thread being torn down may still free and allocate.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// Allocations made by the current thread so far.
fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

struct PerThreadCounting;

// SAFETY: every method forwards to `System` unchanged; counting touches a const-initialized
// thread-local `Cell`, which neither allocates nor has a destructor.
unsafe impl GlobalAlloc for PerThreadCounting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: PerThreadCounting = PerThreadCounting;

const NODES: usize = 10_000;

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![0u8; 64]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}

/// Runs `program` `runs` times with new input values and returns the allocations made,
/// counting from the first run on.
fn allocations_over_runs(program: &mut Program, inputs: &[anguilla::graph::VarId], elements: usize) -> u64 {
    let points = [vec![0.9; elements], vec![0.55; elements], vec![0.7; elements]];
    let before = allocations();
    for r in 0..30 {
        for (k, &v) in inputs.iter().enumerate() {
            program.set(v, &points[(r + k) % points.len()]).unwrap();
        }
        program.run().unwrap();
    }
    allocations() - before
}

#[test]
fn runs_of_a_compiled_10k_node_program_do_not_allocate() {
    for elements in [1, 4] {
        let b = build_b0(NODES, elements).unwrap();
        let mut program = Program::compile(&b.graph, &[b.output]).unwrap();
        assert_eq!(program.n_steps(), NODES);
        assert_eq!(allocations_over_runs(&mut program, &[b.x, b.y], elements), 0, "{elements} elements");
        assert!(program.get(b.output).unwrap().iter().all(|v| v.is_finite()));
    }
}

#[test]
fn runs_of_a_compiled_gradient_program_do_not_allocate() {
    let mut b = build_b0(NODES, 1).unwrap();
    let grad = derivative(&mut b.graph, b.output, &[b.x, b.y]).unwrap();
    let mut program = Program::compile(&b.graph, &[b.output, grad[0], grad[1]]).unwrap();
    assert!(program.n_steps() > 2 * NODES, "{} steps", program.n_steps());
    assert_eq!(allocations_over_runs(&mut program, &[b.x, b.y], 1), 0);
}

#[test]
fn the_b0_workload_reports_zero_allocations_per_run() {
    let options = B0Options { runs: 20, batches: 4, ..B0Options::default() };
    let report = run_b0(&options, allocations).unwrap();
    assert_eq!((report.nodes, report.runs), (NODES, 20));
    assert_eq!(report.allocations_per_run, 0.0);
}
