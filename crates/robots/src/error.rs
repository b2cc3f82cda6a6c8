//! Typed errors of the robots crate: every variant names the file, element or value at fault.

use std::path::PathBuf;

/// Everything that can go wrong when loading a robot description or using its kinematics.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// The file that was asked for.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The XML could not be turned into a URDF model (urdf-rs error, with our diagnosis if we found one).
    #[error("{origin}: malformed URDF: {message}")]
    Parse {
        /// File name or `<string>`.
        origin: String,
        /// What was wrong.
        message: String,
    },
    /// An attribute that must hold numbers does not (details boxed to keep the error small).
    #[error("{0}")]
    BadNumber(Box<BadNumber>),
    /// A joint names a parent or child link that does not exist.
    #[error("{origin}: joint {joint:?} names {role} link {link:?}, which is not defined by any <link>")]
    MissingLink {
        /// File name or `<string>`.
        origin: String,
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The missing link name.
        link: String,
    },
    /// Two links or two joints share one name.
    #[error("{origin}: duplicate {kind} name {name:?}")]
    Duplicate {
        /// File name or `<string>`.
        origin: String,
        /// `link` or `joint`.
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A link is the child of more than one joint.
    #[error(
        "{origin}: link {link:?} is the child of two joints ({first:?} and {second:?}); a URDF must be a tree"
    )]
    TwoParents {
        /// File name or `<string>`.
        origin: String,
        /// The link.
        link: String,
        /// First joint naming it as child.
        first: String,
        /// Second joint naming it as child.
        second: String,
    },
    /// More than one link has no parent joint.
    #[error("{origin}: the URDF has {} root links ({}), expected exactly one", roots.len(), roots.join(", "))]
    MultipleRoots {
        /// File name or `<string>`.
        origin: String,
        /// Every link without a parent.
        roots: Vec<String>,
    },
    /// The joints form a cycle (some links are unreachable from any root).
    #[error("{origin}: the joints form a cycle through links {}", links.join(" -> "))]
    Cycle {
        /// File name or `<string>`.
        origin: String,
        /// Links on or behind the cycle.
        links: Vec<String>,
    },
    /// The URDF has no links.
    #[error("{origin}: the URDF defines no <link>")]
    Empty {
        /// File name or `<string>`.
        origin: String,
    },
    /// The joint `type` attribute is not a URDF joint type.
    #[error(
        "{origin}: joint {joint:?} has unknown type {kind:?}, expected revolute, continuous, prismatic or fixed"
    )]
    UnknownJointType {
        /// File name or `<string>`.
        origin: String,
        /// The joint.
        joint: String,
        /// The type found.
        kind: String,
    },
    /// A valid URDF joint type that this crate does not model (floating, planar, spherical).
    #[error(
        "{origin}: joint {joint:?} has type {kind:?}, which is not supported (only revolute, continuous, prismatic and fixed are)"
    )]
    UnsupportedJointType {
        /// File name or `<string>`.
        origin: String,
        /// The joint.
        joint: String,
        /// The type found.
        kind: String,
    },
    /// A moving joint with a zero-length or non-finite axis.
    #[error("{origin}: joint {joint:?} has axis {axis:?}, expected a finite non-zero vector")]
    BadAxis {
        /// File name or `<string>`.
        origin: String,
        /// The joint.
        joint: String,
        /// The axis found.
        axis: [f64; 3],
    },
    /// A joint limit that makes no sense (lower above upper, NaN).
    #[error("{origin}: joint {joint:?} has limits lower={lower} upper={upper}, expected lower <= upper")]
    BadLimits {
        /// File name or `<string>`.
        origin: String,
        /// The joint.
        joint: String,
        /// Lower limit found.
        lower: f64,
        /// Upper limit found.
        upper: f64,
    },
    /// A `<mimic>` tag that cannot be honoured.
    #[error("{origin}: joint {joint:?} mimics {target:?}: {reason}")]
    BadMimic {
        /// File name or `<string>`.
        origin: String,
        /// The mimicking joint.
        joint: String,
        /// The joint it names.
        target: String,
        /// Why it is refused.
        reason: String,
    },
    /// A link name that the robot does not have.
    #[error("robot {robot:?} has no link named {name:?}")]
    UnknownLink {
        /// Robot name.
        robot: String,
        /// The name asked for.
        name: String,
    },
    /// A named configuration gives one joint twice.
    #[error("robot {robot:?}: joint {name:?} is given twice")]
    RepeatedJoint {
        /// The robot.
        robot: String,
        /// The joint.
        name: String,
    },
    /// A joint value is not finite or lies outside the joint's position limits.
    #[error("robot {robot:?}: joint {name:?} = {value}: expected a finite value in [{lower}, {upper}]")]
    JointOutOfLimits {
        /// The robot.
        robot: String,
        /// The joint.
        name: String,
        /// The value given.
        value: f64,
        /// Lower position limit.
        lower: f64,
        /// Upper position limit.
        upper: f64,
    },
    /// A joint name that the robot does not have (or that is not a degree of freedom).
    #[error("robot {robot:?} has no movable, independent joint named {name:?}")]
    UnknownJoint {
        /// Robot name.
        robot: String,
        /// The name asked for.
        name: String,
    },
    /// A configuration vector of the wrong length or with non-finite entries.
    #[error(
        "robot {robot:?}: configuration has {got} values, expected {expected} (one per degree of freedom)"
    )]
    ConfigLength {
        /// Robot name.
        robot: String,
        /// Number of degrees of freedom.
        expected: usize,
        /// Length supplied.
        got: usize,
    },
    /// Geometry that the caller cannot use (meshes are described, never loaded).
    #[error(
        "link {link:?}: {what} geometry is a mesh ({filename:?}); meshes are not loaded, use box, cylinder, sphere or capsule"
    )]
    MeshUnsupported {
        /// The link.
        link: String,
        /// `visual` or `collision`.
        what: &'static str,
        /// The mesh file named.
        filename: String,
    },
    /// Inverse kinematics did not reach the target; the configuration was left unchanged.
    #[error(
        "inverse kinematics for link {link:?} did not converge: best position error {position_error:.3e} m, orientation error {orientation_error:.3e} rad after {iterations} iterations"
    )]
    IkNoConvergence {
        /// The end-effector link.
        link: String,
        /// Best position error reached.
        position_error: f64,
        /// Best orientation error reached (0 for position-only targets).
        orientation_error: f64,
        /// Iterations spent over all restarts.
        iterations: usize,
    },
    /// The chain from the root to the end-effector has no movable joint.
    #[error("link {link:?} has no movable joint between it and the root")]
    NoDof {
        /// The link.
        link: String,
    },
    /// A DH table or other builder input that is not usable.
    #[error("invalid input: {0}")]
    Invalid(String),
}

/// Where and what a bad number is.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{origin}: bad number in <{element}> of {owner}: attribute `{attribute}` = {value:?}, expected {expected}"
)]
pub struct BadNumber {
    /// File name or `<string>`.
    pub origin: String,
    /// The XML element, e.g. `origin`, `limit`, `box`.
    pub element: String,
    /// The enclosing named element, e.g. `joint "elbow"`.
    pub owner: String,
    /// The attribute name.
    pub attribute: String,
    /// The text found.
    pub value: String,
    /// What was expected, e.g. `3 finite numbers separated by spaces`.
    pub expected: String,
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, RobotError>;
