//! Typed ids for variables and operations, and tables indexed by them.

use std::fmt;
use std::marker::PhantomData;

/// A value in a [`Graph`](crate::Graph). Displays as `v12`.
///
/// Ids are handed out only by a graph, in creation order, so an operation's inputs always have
/// smaller ids than its outputs and id order is a valid evaluation order.
#[derive(Copy, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarId(pub(crate) u32);

/// An operation node in a [`Graph`](crate::Graph). Displays as `op7`.
#[derive(Copy, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct OpId(pub(crate) u32);

impl VarId {
    /// The position of this variable in creation order (for side tables and messages).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl OpId {
    /// The position of this operation in creation order (for side tables and messages).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for VarId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "v{}", self.0)
    }
}
impl fmt::Debug for VarId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "v{}", self.0)
    }
}
impl fmt::Display for OpId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "op{}", self.0)
    }
}
impl fmt::Debug for OpId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "op{}", self.0)
    }
}

/// An id type usable as an [`IdVec`] index.
pub trait Id: Copy {
    /// The table position of this id.
    fn position(self) -> usize;
}
impl Id for VarId {
    fn position(self) -> usize {
        self.index()
    }
}
impl Id for OpId {
    fn position(self) -> usize {
        self.index()
    }
}

/// A dense side table keyed by an id type, so that the index spaces cannot be mixed.
#[derive(Clone, Debug)]
pub struct IdVec<I: Id, T> {
    items: Vec<T>,
    _id: PhantomData<I>,
}

impl<I: Id, T> Default for IdVec<I, T> {
    fn default() -> Self {
        Self { items: Vec::new(), _id: PhantomData }
    }
}

impl<I: Id, T: Clone> IdVec<I, T> {
    /// A table of `len` copies of `value`.
    pub fn filled(len: usize, value: T) -> Self {
        Self { items: vec![value; len], _id: PhantomData }
    }

    /// Grows the table with copies of `value` so that `id` is a valid index.
    pub fn ensure(&mut self, id: I, value: T) {
        if id.position() >= self.items.len() {
            self.items.resize(id.position() + 1, value);
        }
    }
}

impl<I: Id, T> IdVec<I, T> {
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.items.len()
    }
    /// Whether the table is empty.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
    /// The entry for `id`, if the table reaches that far.
    pub fn get(&self, id: I) -> Option<&T> {
        self.items.get(id.position())
    }
    pub(crate) fn push(&mut self, item: T) {
        self.items.push(item);
    }
    /// Iterates over entries in id order.
    pub fn values(&self) -> std::slice::Iter<'_, T> {
        self.items.iter()
    }
}

impl<I: Id, T> std::ops::Index<I> for IdVec<I, T> {
    type Output = T;
    fn index(&self, id: I) -> &T {
        &self.items[id.position()]
    }
}
impl<I: Id, T> std::ops::IndexMut<I> for IdVec<I, T> {
    fn index_mut(&mut self, id: I) -> &mut T {
        &mut self.items[id.position()]
    }
}
