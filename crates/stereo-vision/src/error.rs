//! The crate's error type: every bad input names the file, field or value and what was expected.

use std::path::PathBuf;

/// Errors raised by image I/O, camera geometry, matching and segmentation.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// An I/O error while reading or writing `path`.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A PNG could not be decoded or encoded.
    #[error("{path}: PNG error: {message}")]
    Png {
        /// The file concerned.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A PNG had a bit depth or colour type other than the one required.
    #[error("{path}: expected {expected}, found {found}")]
    PngFormat {
        /// The file concerned.
        path: PathBuf,
        /// What the caller required.
        expected: String,
        /// What the file holds.
        found: String,
    },
    /// A PFM file had a bad header or too little data.
    #[error("{path}: bad PFM: {message}")]
    Pfm {
        /// The file concerned.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Two images that must have the same size (and channel count) do not.
    #[error("{what}: size mismatch: {left_w}x{left_h}x{left_c} vs {right_w}x{right_h}x{right_c}")]
    SizeMismatch {
        /// Which inputs.
        what: String,
        /// First image width.
        left_w: usize,
        /// First image height.
        left_h: usize,
        /// First image channels.
        left_c: usize,
        /// Second image width.
        right_w: usize,
        /// Second image height.
        right_h: usize,
        /// Second image channels.
        right_c: usize,
    },
    /// A parameter outside its valid range.
    #[error("invalid parameter `{name}` = {value}: expected {expected}")]
    InvalidParameter {
        /// The parameter's name.
        name: String,
        /// The value given.
        value: String,
        /// What would have been valid.
        expected: String,
    },
    /// Geometry that cannot be solved (degenerate point sets, singular matrices).
    #[error("degenerate input: {0}")]
    Degenerate(String),
}

impl VisionError {
    /// Shorthand for [`VisionError::InvalidParameter`].
    pub fn param(name: &str, value: impl std::fmt::Display, expected: &str) -> Self {
        VisionError::InvalidParameter {
            name: name.to_string(),
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, VisionError>;
