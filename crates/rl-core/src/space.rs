//! Observation and action spaces: `Discrete(n)` and `Box(shape, low, high)` of f32.

use std::fmt;

/// A Gymnasium space.
#[derive(Debug, Clone, PartialEq)]
pub enum Space {
    /// Actions or observations `0..n`.
    Discrete(usize),
    /// A box of f32 with a shape and per-element bounds (`low.len() == high.len() == shape.iter().product()`).
    Box { shape: Vec<usize>, low: Vec<f32>, high: Vec<f32> },
}

impl Space {
    /// A box with the same bounds everywhere.
    pub fn uniform_box(shape: &[usize], low: f32, high: f32) -> Self {
        let n = shape.iter().product();
        Space::Box { shape: shape.to_vec(), low: vec![low; n], high: vec![high; n] }
    }

    /// Whether a discrete value lies in the space.
    pub fn contains_discrete(&self, a: usize) -> bool {
        matches!(self, Space::Discrete(n) if a < *n)
    }

    /// Whether a flat f32 vector lies in the space (right length, inside the bounds, no NaN).
    pub fn contains_f32(&self, x: &[f32]) -> bool {
        match self {
            Space::Discrete(_) => false,
            Space::Box { low, high, .. } => {
                x.len() == low.len() && x.iter().zip(low).zip(high).all(|((v, l), h)| *v >= *l && *v <= *h)
            }
        }
    }

    /// The number of discrete values, if discrete.
    pub fn n(&self) -> Option<usize> {
        match self {
            Space::Discrete(n) => Some(*n),
            Space::Box { .. } => None,
        }
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Discrete(n) => write!(f, "Discrete({n})"),
            Space::Box { shape, .. } => write!(f, "Box({shape:?})"),
        }
    }
}
