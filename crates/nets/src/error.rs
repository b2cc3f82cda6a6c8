//! The error type of the crate.

use std::path::PathBuf;

/// Everything that can go wrong in `nets`; messages name the layer, tensor, field or file involved.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// A tensor's data length does not match the product of its shape.
    #[error("tensor of shape {shape:?} needs {expected} values, got {got}")]
    DataLength { shape: Vec<usize>, expected: usize, got: usize },
    /// A layer specification is invalid (zero sizes, dropout p outside [0, 1), ...).
    #[error("layer {layer} ({kind}): invalid spec: {msg}")]
    InvalidSpec { layer: usize, kind: &'static str, msg: String },
    /// An input reaching a layer has the wrong shape.
    #[error("layer {layer} ({kind}): input shape {got:?}, expected {expected}")]
    InputShape { layer: usize, kind: &'static str, got: Vec<usize>, expected: String },
    /// A gradient passed to `backward` or a loss argument has the wrong shape or length.
    #[error("{what}: shape {got:?}, expected {expected:?}")]
    ShapeMismatch { what: String, got: Vec<usize>, expected: Vec<usize> },
    /// An argument is out of range (action index, tau, ...).
    #[error("{0}")]
    InvalidArgument(String),
    /// `backward` was called without a preceding `forward`.
    #[error("backward called before forward")]
    NoForward,
    /// A named parameter has a different shape in the file / source than in the network.
    #[error("tensor '{name}': network has shape {expected:?}, source has shape {found:?}")]
    ParamShape { name: String, expected: Vec<usize>, found: Vec<usize> },
    /// A parameter of the network is absent from the file / source.
    #[error("tensor '{name}' (shape {expected:?}) missing from the source")]
    MissingParam { name: String, expected: Vec<usize> },
    /// The file / source has a tensor the network does not have.
    #[error("tensor '{name}' (shape {found:?}) in the source is not a parameter of the network")]
    UnexpectedParam { name: String, found: Vec<usize> },
    /// Two networks (or a network and an optimiser state) have different parameter layouts.
    #[error("parameter layout mismatch: {0}")]
    LayoutMismatch(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// A configuration would need more memory than the machine has.
    #[error(transparent)]
    TooLarge(#[from] crate::mem::TooLarge),
    /// A configuration value lies outside its range.
    #[error("{key} = {value}: expected {expected}")]
    OutOfRange { key: String, value: String, expected: String },
    /// A file is not valid safetensors / has the wrong dtype.
    #[error("{path}: {msg}")]
    Format { path: String, msg: String },
}
