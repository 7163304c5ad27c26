//! Owned n-d `f64` arrays and the borrowed views operations evaluate on.

use crate::shape::Shape;

/// An owned n-d `f64` array in row-major order.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    /// The elements, row-major.
    pub data: Vec<f64>,
    /// The shape; `data.len() == shape.size()`.
    pub shape: Shape,
}

impl Array {
    /// An array from its shape and row-major data.
    ///
    /// # Panics
    /// If `data.len()` differs from the shape's size (a caller bug).
    #[track_caller]
    pub fn new(shape: impl Into<Shape>, data: Vec<f64>) -> Self {
        let shape = shape.into();
        assert_eq!(data.len(), shape.size(), "array data length does not match shape {shape}");
        Array { data, shape }
    }
    /// A scalar (shape `[]`).
    pub fn scalar(value: f64) -> Self {
        Array { data: vec![value], shape: Shape::scalar() }
    }
    /// A 1-d array.
    pub fn vector(data: Vec<f64>) -> Self {
        let n = data.len();
        Array { data, shape: Shape::from([n]) }
    }
    /// An array of zeros.
    pub fn zeros(shape: impl Into<Shape>) -> Self {
        Self::filled(shape, 0.0)
    }
    /// An array with every element equal to `value`.
    pub fn filled(shape: impl Into<Shape>, value: f64) -> Self {
        let shape = shape.into();
        Array { data: vec![value; shape.size()], shape }
    }
    /// A borrowed view.
    pub fn view(&self) -> ArrayRef<'_> {
        ArrayRef { data: &self.data, shape: &self.shape }
    }
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// The single value of a one-element array.
    ///
    /// # Panics
    /// If the array has more than one element.
    #[track_caller]
    pub fn item(&self) -> f64 {
        assert_eq!(self.data.len(), 1, "item() on an array of shape {}", self.shape);
        self.data[0]
    }
}

/// A read-only view of an operation input: row-major data and its shape.
#[derive(Copy, Clone, Debug)]
pub struct ArrayRef<'a> {
    /// The elements, row-major.
    pub data: &'a [f64],
    /// The dimensions.
    pub shape: &'a [usize],
}

/// A writable view of an operation output: row-major data and its shape.
#[derive(Debug)]
pub struct ArrayMut<'a> {
    /// The elements, row-major; their previous contents are unspecified.
    pub data: &'a mut [f64],
    /// The dimensions.
    pub shape: &'a [usize],
}

impl ArrayRef<'_> {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// Whether the view has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// An owned copy.
    pub fn to_array(&self) -> Array {
        Array { data: self.data.to_vec(), shape: Shape::from(self.shape) }
    }
}

impl ArrayMut<'_> {
    /// A shorter-lived reborrow.
    pub fn rb_mut(&mut self) -> ArrayMut<'_> {
        ArrayMut { data: self.data, shape: self.shape }
    }
}
