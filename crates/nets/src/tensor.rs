//! A row-major f32 tensor: a shape and a flat data vector.

use crate::NetError;
use serde::{Deserialize, Serialize};

/// A dense, row-major f32 tensor. Images are NCHW (`[batch, channels, height, width]`), sequences
/// `[batch, time, features]`, flat batches `[batch, features]`.
///
/// The fields are public for convenience; every function of the crate that takes a tensor checks
/// that `data.len()` equals the product of `shape`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Tensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Values, row-major (last dimension contiguous).
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor of the given shape and data; fails when `data.len()` is not the product of `shape`.
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Result<Self, NetError> {
        let expected = shape.iter().product::<usize>();
        if expected != data.len() {
            return Err(NetError::DataLength { shape, expected, got: data.len() });
        }
        Ok(Self { shape, data })
    }

    /// A tensor of zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Self { shape: shape.to_vec(), data: vec![0.0; shape.iter().product()] }
    }

    /// A tensor filled with `value`.
    pub fn full(shape: &[usize], value: f32) -> Self {
        Self { shape: shape.to_vec(), data: vec![value; shape.iter().product()] }
    }

    /// The dimensions.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The values, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The values, row-major, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Number of elements (product of the shape).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// Size of the first dimension (the batch), 0 for a 0-d tensor.
    pub fn batch(&self) -> usize {
        self.shape.first().copied().unwrap_or(0)
    }

    /// The same data under another shape with the same number of elements.
    pub fn reshape(self, shape: Vec<usize>) -> Result<Self, NetError> {
        Self::new(shape, self.data)
    }

    /// Row `i` of a tensor seen as `[shape[0], rest]`.
    pub fn row(&self, i: usize) -> Option<&[f32]> {
        let n = self.shape.first()?;
        if i >= *n {
            return None;
        }
        let w = self.data.len() / n;
        self.data.get(i * w..(i + 1) * w)
    }

    /// Checks that `data.len()` matches the shape.
    pub fn validate(&self) -> Result<(), NetError> {
        let expected = self.shape.iter().product::<usize>();
        if expected != self.data.len() {
            return Err(NetError::DataLength { shape: self.shape.clone(), expected, got: self.data.len() });
        }
        Ok(())
    }

    /// Reshapes in place, reusing the allocation; contents are unspecified afterwards.
    pub(crate) fn set_shape(&mut self, shape: &[usize]) {
        if self.shape != shape {
            self.shape.clear();
            self.shape.extend_from_slice(shape);
        }
        let n = shape.iter().product();
        self.data.resize(n, 0.0);
    }

    /// Copies `other` into `self`, reusing the allocation.
    pub(crate) fn assign(&mut self, other: &Tensor) {
        self.set_shape(&other.shape);
        self.data.copy_from_slice(&other.data);
    }
}
