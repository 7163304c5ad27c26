//! The model-author layer: operator overloading and method chaining on variables tied to a
//! builder scope, so a model reads like its math — `(x * y).sin().sum()`.
//!
//! [`build`] lends the graph to a [`Model`] for the duration of a closure; [`Var`] handles
//! borrow the model. Shape errors here panic with the operation, the shapes and the caller's
//! line (`#[track_caller]`); the core builders return them as `Result` instead, and operation
//! rules use only those.

use anguilla_graph::{Array, Graph, GraphError, Shape, VarId};
use std::cell::RefCell;
use std::ops;

/// A builder scope over a graph; see [`build`].
pub struct Model {
    g: RefCell<Graph>,
}

/// A variable of the graph being built, with arithmetic operators and math methods.
#[derive(Copy, Clone)]
pub struct Var<'m> {
    id: VarId,
    m: &'m Model,
}

impl std::fmt::Debug for Var<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Var({})", self.id)
    }
}

/// Lends `g` to a [`Model`] while `f` builds on it, and returns what `f` returns.
///
/// # Examples
/// ```
/// use anguilla_graph::{Graph, Program, Array, derivative};
/// let mut g = Graph::new();
/// let (x, f) = anguilla_ops::build(&mut g, |m| {
///     let x = m.input_with("x", Array::vector(vec![1.0, 2.0]));
///     let f = ((x * x + 1.0).log() * 0.5).sum();
///     (x.id(), f.id())
/// });
/// let dfdx = derivative(&mut g, f, &[x]).unwrap();
/// let mut p = Program::compile(&g, &dfdx).unwrap();
/// p.run().unwrap();
/// assert!((p.get(dfdx[0]).unwrap()[1] - 2.0 / 5.0).abs() < 1e-15);
/// ```
pub fn build<R>(g: &mut Graph, f: impl FnOnce(&Model) -> R) -> R {
    let model = Model { g: RefCell::new(std::mem::take(g)) };
    let result = f(&model);
    *g = model.g.into_inner();
    result
}

#[track_caller]
fn unwrap<T>(r: Result<T, GraphError>) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

impl Model {
    /// Runs a core builder on the graph (for operations without a method here).
    #[track_caller]
    pub fn with<T>(&self, f: impl FnOnce(&mut Graph) -> Result<T, GraphError>) -> T {
        unwrap(f(&mut self.g.borrow_mut()))
    }

    /// Wraps an existing variable.
    pub fn var(&self, id: VarId) -> Var<'_> {
        Var { id, m: self }
    }

    /// Adds an input leaf.
    #[track_caller]
    pub fn input(&self, name: &str, shape: impl Into<Shape>) -> Var<'_> {
        let id = self.g.borrow_mut().input(name, shape);
        self.var(id)
    }

    /// Adds an input leaf with a default value.
    #[track_caller]
    pub fn input_with(&self, name: &str, value: Array) -> Var<'_> {
        let id = self.g.borrow_mut().input_with(name, value);
        self.var(id)
    }

    /// Adds a constant array.
    #[track_caller]
    pub fn constant(&self, value: Array) -> Var<'_> {
        let id = self.g.borrow_mut().constant(value);
        self.var(id)
    }

    /// Adds a constant scalar.
    #[track_caller]
    pub fn scalar(&self, value: f64) -> Var<'_> {
        let id = self.g.borrow_mut().scalar(value);
        self.var(id)
    }
}

macro_rules! unary_methods {
    ($($(#[$m:meta])* $name:ident => $f:path;)*) => {
        $(
            $(#[$m])*
            #[track_caller]
            pub fn $name(self) -> Var<'m> {
                self.apply(|g, x| $f(g, x))
            }
        )*
    };
}

impl<'m> Var<'m> {
    /// The variable's id in the graph.
    pub fn id(self) -> VarId {
        self.id
    }

    /// The variable's shape.
    pub fn shape(self) -> Shape {
        self.m.g.borrow().shape(self.id).clone()
    }

    /// Names the variable (inside the current namespace).
    pub fn named(self, name: &str) -> Var<'m> {
        self.m.g.borrow_mut().set_name(self.id, name);
        self
    }

    /// Applies a core builder to this variable.
    #[track_caller]
    pub fn apply(self, f: impl FnOnce(&mut Graph, VarId) -> Result<VarId, GraphError>) -> Var<'m> {
        let id = unwrap(f(&mut self.m.g.borrow_mut(), self.id));
        Var { id, m: self.m }
    }

    /// Applies a core builder to this variable and another.
    #[track_caller]
    pub fn apply2(
        self,
        other: Var<'m>,
        f: impl FnOnce(&mut Graph, VarId, VarId) -> Result<VarId, GraphError>,
    ) -> Var<'m> {
        let id = unwrap(f(&mut self.m.g.borrow_mut(), self.id, other.id));
        Var { id, m: self.m }
    }

    fn lift(self, value: f64) -> Var<'m> {
        self.m.scalar(value)
    }

    unary_methods! {
        /// Elementwise sine.
        sin => crate::sin;
        /// Elementwise cosine.
        cos => crate::cos;
        /// Elementwise tangent.
        tan => crate::tan;
        /// Elementwise exponential.
        exp => crate::exp;
        /// Elementwise natural logarithm.
        log => crate::log;
        /// Elementwise square root.
        sqrt => crate::sqrt;
        /// Elementwise hyperbolic tangent.
        tanh => crate::tanh;
        /// Elementwise arctangent.
        atan => crate::atan;
        /// Elementwise absolute value.
        abs => crate::abs;
        /// Elementwise square.
        square => crate::square;
        /// Elementwise logistic function.
        sigmoid => crate::sigmoid;
        /// Elementwise `ln(1 + eˣ)`.
        softplus => crate::softplus;
        /// Sum of all elements (a scalar).
        sum => crate::sum_all;
        /// Mean of all elements (a scalar).
        mean => crate::mean_all;
    }

    /// Elementwise integer power.
    #[track_caller]
    pub fn powi(self, n: i32) -> Var<'m> {
        self.apply(|g, x| crate::powi(g, x, n))
    }

    /// Elementwise real power with a fixed exponent.
    #[track_caller]
    pub fn powf(self, p: f64) -> Var<'m> {
        self.apply(|g, x| crate::powf(g, x, p))
    }

    /// Elementwise power with a variable exponent.
    #[track_caller]
    pub fn pow(self, e: Var<'m>) -> Var<'m> {
        self.apply2(e, crate::pow)
    }

    /// Elementwise `atan2(self, x)`.
    #[track_caller]
    pub fn atan2(self, x: Var<'m>) -> Var<'m> {
        self.apply2(x, crate::atan2)
    }

    /// Smooth maximum with sharpness `k` (see [`crate::smooth_max`]).
    #[track_caller]
    pub fn smooth_max(self, other: Var<'m>, k: f64) -> Var<'m> {
        let k = self.lift(k);
        let id = unwrap(crate::smooth_max(&mut self.m.g.borrow_mut(), self.id, other.id, k.id));
        Var { id, m: self.m }
    }

    /// Smooth minimum with sharpness `k` (see [`crate::smooth_min`]).
    #[track_caller]
    pub fn smooth_min(self, other: Var<'m>, k: f64) -> Var<'m> {
        let k = self.lift(k);
        let id = unwrap(crate::smooth_min(&mut self.m.g.borrow_mut(), self.id, other.id, k.id));
        Var { id, m: self.m }
    }

    /// Sum over the given axes (removed).
    #[track_caller]
    pub fn sum_axes(self, axes: &[usize]) -> Var<'m> {
        self.apply(|g, x| crate::sum(g, x, axes))
    }

    /// Reshape to `shape` (same number of elements).
    #[track_caller]
    pub fn reshape(self, shape: impl Into<Shape>) -> Var<'m> {
        let shape = shape.into();
        self.apply(|g, x| crate::reshape(g, x, shape))
    }
}

macro_rules! binary_operator {
    ($trait:ident, $method:ident, $builder:path) => {
        impl<'m> ops::$trait<Var<'m>> for Var<'m> {
            type Output = Var<'m>;
            #[track_caller]
            fn $method(self, rhs: Var<'m>) -> Var<'m> {
                self.apply2(rhs, $builder)
            }
        }
        impl<'m> ops::$trait<f64> for Var<'m> {
            type Output = Var<'m>;
            #[track_caller]
            fn $method(self, rhs: f64) -> Var<'m> {
                let rhs = self.lift(rhs);
                self.apply2(rhs, $builder)
            }
        }
        impl<'m> ops::$trait<Var<'m>> for f64 {
            type Output = Var<'m>;
            #[track_caller]
            fn $method(self, rhs: Var<'m>) -> Var<'m> {
                let lhs = rhs.lift(self);
                lhs.apply2(rhs, $builder)
            }
        }
    };
}

binary_operator!(Add, add, crate::add);
binary_operator!(Sub, sub, crate::sub);
binary_operator!(Mul, mul, crate::mul);
binary_operator!(Div, div, crate::div);

impl<'m> ops::Neg for Var<'m> {
    type Output = Var<'m>;
    #[track_caller]
    fn neg(self) -> Var<'m> {
        self.apply(crate::neg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::{CheckOptions, Program, check_derivatives};

    #[test]
    fn operators_build_the_same_graph_as_the_core_builders() {
        let mut g = Graph::new();
        let (x, y, f) = build(&mut g, |m| {
            let x = m.input_with("x", Array::vector(vec![0.5, 1.5]));
            let y = m.input_with("y", Array::vector(vec![2.0, -1.0]));
            let f = (x * y).sin() + 2.0 * x / (y * y + 1.0) - (-x).exp();
            (x.id(), y.id(), f.id())
        });
        let mut p = Program::compile(&g, &[f]).unwrap();
        p.run().unwrap();
        let v = p.get(f).unwrap();
        let exact = |x: f64, y: f64| (x * y).sin() + 2.0 * x / (y * y + 1.0) - (-x).exp();
        assert!((v[0] - exact(0.5, 2.0)).abs() < 1e-15);
        assert!((v[1] - exact(1.5, -1.0)).abs() < 1e-15);
        let r = check_derivatives(&g, &[f], &[x, y], &[], &CheckOptions::default()).unwrap();
        assert!(r.passed, "{r}");
    }

    #[test]
    #[should_panic(expected = "do not broadcast")]
    fn shape_errors_panic_with_the_operation_and_shapes() {
        let mut g = Graph::new();
        build(&mut g, |m| {
            let a = m.input("a", [2, 3]);
            let b = m.input("b", [4]);
            let _ = a + b;
        });
    }
}
