//! The crate's error type.

use crate::scene::SceneError;

/// Anything that can go wrong building a world, an environment or writing a figure.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("robot model: {0}")]
    Robot(#[from] robots::RobotError),
    #[error("stereo vision: {0}")]
    Vision(#[from] stereo_vision::VisionError),
    /// A configuration value is out of range.
    #[error("config field `{field}` = {value}: expected {expected}")]
    Config { field: String, value: String, expected: String },
    #[error("{path}: {message}")]
    Io { path: String, message: String },
}

impl SimError {
    pub fn config(field: &str, value: impl std::fmt::Display, expected: &str) -> Self {
        SimError::Config {
            field: field.to_string(),
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }
}
