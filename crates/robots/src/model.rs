//! The kinematic tree: links, joints, limits, geometry descriptions, forward kinematics and Jacobians.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use crate::error::{Result, RobotError};

/// A rigid transform in f64: rotation and translation (no scale).
pub type Pose = DAffine3;

/// Kind of a joint the tree models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rigid connection.
    Fixed,
    /// Rotation about the axis with position limits.
    Revolute,
    /// Rotation about the axis without position limits.
    Continuous,
    /// Translation along the axis with position limits.
    Prismatic,
}

impl JointKind {
    /// True for revolute, continuous and prismatic joints.
    pub fn is_movable(self) -> bool {
        !matches!(self, JointKind::Fixed)
    }
}

/// Joint limits as written in `<limit>` (radians or metres; rad/s or m/s; N·m or N).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JointLimits {
    /// Lower position limit (`-inf` for continuous joints).
    pub lower: f64,
    /// Upper position limit (`+inf` for continuous joints).
    pub upper: f64,
    /// Velocity limit; `inf` when not given.
    pub velocity: f64,
    /// Effort limit; `inf` when not given.
    pub effort: f64,
}

impl JointLimits {
    /// No position, velocity or effort limit.
    pub const UNLIMITED: JointLimits = JointLimits {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
    };

    /// Clamps a position into `[lower, upper]`.
    pub fn clamp(&self, q: f64) -> f64 {
        q.max(self.lower).min(self.upper)
    }

    /// True when `q` lies within the position limits (inclusive).
    pub fn contains(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }
}

/// `<mimic>`: this joint's position is `multiplier * q[joint] + offset`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Mimic {
    /// Index (into [`Robot::joints`]) of the independent joint followed.
    pub joint: usize,
    /// Multiplier (URDF default 1).
    pub multiplier: f64,
    /// Offset (URDF default 0).
    pub offset: f64,
}

/// A geometric primitive (or a mesh, described but never loaded).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Geometry {
    /// Box with full edge lengths along x, y, z.
    Box {
        /// Full edge lengths.
        size: [f64; 3],
    },
    /// Cylinder along the local z axis, centred on the origin.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length along z.
        length: f64,
    },
    /// Sphere centred on the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Capsule along local z: a cylinder of `length` capped by two hemispheres of `radius`.
    Capsule {
        /// Radius.
        radius: f64,
        /// Length of the cylindrical part along z.
        length: f64,
    },
    /// A mesh file reference (not loaded; see [`Shape::require_primitive`]).
    Mesh {
        /// The `filename` attribute as written.
        filename: String,
        /// Scale (default 1 1 1).
        scale: [f64; 3],
    },
}

/// A visual or collision element of a link: geometry placed in the link frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Shape {
    /// The element's `name` attribute, if any.
    pub name: Option<String>,
    /// Pose of the geometry in the link frame (`<origin>`).
    pub origin: Pose,
    /// What it is.
    pub geometry: Geometry,
    /// RGBA colour of a visual's material when given inline or by a named top-level material.
    pub rgba: Option<[f64; 4]>,
}

impl Shape {
    /// Returns an error naming the link when the geometry is a mesh (for users that need primitives).
    pub fn require_primitive(&self, link: &str, what: &'static str) -> Result<&Geometry> {
        match &self.geometry {
            Geometry::Mesh { filename, .. } => {
                Err(RobotError::MeshUnsupported { link: link.to_string(), what, filename: filename.clone() })
            }
            g => Ok(g),
        }
    }
}

/// Mass properties (`<inertial>`), kept for users that simulate dynamics.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Inertial {
    /// Pose of the centre of mass and inertia axes in the link frame.
    pub origin: Pose,
    /// Mass in kg.
    pub mass: f64,
    /// Inertia tensor `[ixx, ixy, ixz, iyy, iyz, izz]` in kg·m² about the centre of mass.
    pub inertia: [f64; 6],
}

/// A link of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Link name.
    pub name: String,
    /// Index of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Indices of the joints whose parent this link is.
    pub child_joints: Vec<usize>,
    /// Visual elements.
    pub visuals: Vec<Shape>,
    /// Collision elements.
    pub collisions: Vec<Shape>,
    /// Mass properties, if the URDF gives a non-zero mass.
    pub inertial: Option<Inertial>,
}

/// A joint of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name.
    pub name: String,
    /// Kind.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Child frame in the parent frame at joint position 0 (`<origin>`).
    pub origin: Pose,
    /// Unit axis in the joint (child) frame.
    pub axis: DVec3,
    /// Limits (unlimited for fixed and continuous joints unless given).
    pub limits: JointLimits,
    /// Mimic relation, if honoured.
    pub mimic: Option<Mimic>,
    /// Index in the configuration vector for independent movable joints.
    pub dof: Option<usize>,
}

impl Joint {
    /// Transform from parent link frame to child link frame at joint position `q`.
    pub fn transform(&self, q: f64) -> Pose {
        match self.kind {
            JointKind::Fixed => self.origin,
            JointKind::Revolute | JointKind::Continuous => {
                self.origin * DAffine3::from_mat3(DMat3::from_axis_angle(self.axis, q))
            }
            JointKind::Prismatic => self.origin * DAffine3::from_translation(self.axis * q),
        }
    }
}

/// A kinematic tree loaded from URDF (see [`crate::urdf`]).
///
/// Configurations are slices with one value per independent movable joint (its [`Joint::dof`]),
/// in the order the joints appear in the URDF. Mimic joints follow their leader; fixed joints have
/// no value. Every pose returned is the URDF link frame expressed in the root link's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// `<robot name>`.
    pub name: String,
    /// Links in URDF order.
    pub links: Vec<Link>,
    /// Joints in URDF order.
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
    /// Joint indices in a parent-before-child order (breadth first from the root).
    pub order: Vec<usize>,
    /// Joint index of each degree of freedom (`dofs[i]` is the joint driven by `q[i]`).
    pub dofs: Vec<usize>,
}

/// A 6 × n geometric Jacobian: rows 0–2 linear velocity, rows 3–5 angular velocity, both in the root
/// frame, of a point fixed to a link; column `i` is degree of freedom `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Jacobian {
    /// Columns, one per degree of freedom: `[vx, vy, vz, wx, wy, wz]`.
    pub columns: Vec<[f64; 6]>,
}

impl Jacobian {
    /// Number of columns (degrees of freedom).
    pub fn ncols(&self) -> usize {
        self.columns.len()
    }
    /// Entry at row `r` (0..6), column `c`.
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.columns[c][r]
    }
}

impl Robot {
    /// Number of degrees of freedom (independent movable joints).
    pub fn num_dofs(&self) -> usize {
        self.dofs.len()
    }

    /// The all-zero configuration.
    pub fn zero_config(&self) -> Vec<f64> {
        vec![0.0; self.dofs.len()]
    }

    /// Names of the degrees of freedom, in configuration order.
    pub fn dof_names(&self) -> Vec<&str> {
        self.dofs.iter().map(|&j| self.joints[j].name.as_str()).collect()
    }

    /// Limits of each degree of freedom, in configuration order.
    pub fn dof_limits(&self) -> Vec<JointLimits> {
        self.dofs.iter().map(|&j| self.joints[j].limits).collect()
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .ok_or_else(|| RobotError::UnknownLink { robot: self.name.clone(), name: name.to_string() })
    }

    /// Index of a joint by name (any kind).
    pub fn joint_index(&self, name: &str) -> Result<usize> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .ok_or_else(|| RobotError::UnknownJoint { robot: self.name.clone(), name: name.to_string() })
    }

    /// Link by name.
    pub fn link(&self, name: &str) -> Result<&Link> {
        Ok(&self.links[self.link_index(name)?])
    }

    /// Joint by name.
    pub fn joint(&self, name: &str) -> Result<&Joint> {
        Ok(&self.joints[self.joint_index(name)?])
    }

    /// Configuration index of an independent movable joint by name.
    pub fn dof_index(&self, joint: &str) -> Result<usize> {
        self.joints
            .iter()
            .find(|j| j.name == joint)
            .and_then(|j| j.dof)
            .ok_or_else(|| RobotError::UnknownJoint { robot: self.name.clone(), name: joint.to_string() })
    }

    /// A configuration from `(joint name, value)` pairs; joints not named stay at 0. A joint given
    /// twice ([`RobotError::RepeatedJoint`]) or a value that is not finite or lies outside the
    /// joint's position limits ([`RobotError::JointOutOfLimits`]) is refused, not clamped.
    pub fn config_from_named<S: AsRef<str>>(&self, values: &[(S, f64)]) -> Result<Vec<f64>> {
        let mut q = self.zero_config();
        let mut seen = vec![false; q.len()];
        for (name, v) in values {
            let name = name.as_ref();
            let i = self.dof_index(name)?;
            if std::mem::replace(&mut seen[i], true) {
                return Err(RobotError::RepeatedJoint { robot: self.name.clone(), name: name.to_string() });
            }
            let l = self.joints[self.dofs[i]].limits;
            if !(v.is_finite() && l.contains(*v)) {
                return Err(RobotError::JointOutOfLimits {
                    robot: self.name.clone(),
                    name: name.to_string(),
                    value: *v,
                    lower: l.lower,
                    upper: l.upper,
                });
            }
            q[i] = *v;
        }
        Ok(q)
    }

    /// Clamps every degree of freedom into its position limits.
    pub fn clamp_config(&self, q: &mut [f64]) {
        for (v, &j) in q.iter_mut().zip(&self.dofs) {
            *v = self.joints[j].limits.clamp(*v);
        }
    }

    /// True when every degree of freedom lies within its position limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dofs.len()
            && q.iter().zip(&self.dofs).all(|(v, &j)| self.joints[j].limits.contains(*v))
    }

    fn check_len(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dofs.len() {
            return Err(RobotError::ConfigLength {
                robot: self.name.clone(),
                expected: self.dofs.len(),
                got: q.len(),
            });
        }
        Ok(())
    }

    /// Position of joint `j` (0 for fixed joints, the mimic relation for mimic joints).
    pub fn joint_position(&self, q: &[f64], j: usize) -> Result<f64> {
        self.check_len(q)?;
        if j >= self.joints.len() {
            return Err(RobotError::UnknownJoint { robot: self.name.clone(), name: format!("#{j}") });
        }
        Ok(self.joint_value(q, j))
    }

    /// Joint position without checks (`q` has been length-checked by the caller).
    fn joint_value(&self, q: &[f64], j: usize) -> f64 {
        let joint = &self.joints[j];
        if let Some(d) = joint.dof {
            q[d]
        } else if let Some(m) = joint.mimic {
            self.joints[m.joint].dof.map_or(0.0, |d| m.multiplier * q[d] + m.offset)
        } else {
            0.0
        }
    }

    fn check_link(&self, link: usize) -> Result<()> {
        if link >= self.links.len() {
            return Err(RobotError::UnknownLink { robot: self.name.clone(), name: format!("#{link}") });
        }
        Ok(())
    }

    /// Forward kinematics of every link: `out[link]` is the link frame in the root frame.
    pub fn forward_kinematics_into(&self, q: &[f64], out: &mut Vec<Pose>) -> Result<()> {
        self.check_len(q)?;
        out.clear();
        out.resize(self.links.len(), DAffine3::IDENTITY);
        for &j in &self.order {
            let joint = &self.joints[j];
            out[joint.child] = out[joint.parent] * joint.transform(self.joint_value(q, j));
        }
        Ok(())
    }

    /// Forward kinematics of every link, indexed like [`Robot::links`].
    pub fn forward_kinematics(&self, q: &[f64]) -> Result<Vec<Pose>> {
        let mut out = Vec::with_capacity(self.links.len());
        self.forward_kinematics_into(q, &mut out)?;
        Ok(out)
    }

    /// Pose of one link (by index) in the root frame, walking only its chain.
    pub fn link_pose_by_index(&self, q: &[f64], link: usize) -> Result<Pose> {
        self.check_len(q)?;
        self.check_link(link)?;
        let mut pose = DAffine3::IDENTITY;
        let mut cur = link;
        while let Some(j) = self.links[cur].parent_joint {
            pose = self.joints[j].transform(self.joint_value(q, j)) * pose;
            cur = self.joints[j].parent;
        }
        Ok(pose)
    }

    /// Pose of one link (by name) in the root frame.
    pub fn link_pose(&self, q: &[f64], link: &str) -> Result<Pose> {
        self.link_pose_by_index(q, self.link_index(link)?)
    }

    /// Joint indices from the root down to `link` (inclusive of its parent joint); empty for an
    /// index that is not a link.
    pub fn chain(&self, link: usize) -> Vec<usize> {
        let mut chain = Vec::new();
        if link >= self.links.len() {
            return chain;
        }
        let mut cur = link;
        while let Some(j) = self.links[cur].parent_joint {
            chain.push(j);
            cur = self.joints[j].parent;
        }
        chain.reverse();
        chain
    }

    /// Geometric Jacobian of the point `point` (given in `link`'s frame) of link `link`.
    pub fn jacobian_by_index(&self, q: &[f64], link: usize, point: DVec3) -> Result<Jacobian> {
        self.check_len(q)?;
        self.check_link(link)?;
        let chain = self.chain(link);
        let mut frames = Vec::with_capacity(chain.len());
        let mut pose = DAffine3::IDENTITY;
        for &j in &chain {
            // Joint frame (child frame) after the joint motion: axis and origin are expressed there.
            pose *= self.joints[j].transform(self.joint_value(q, j));
            frames.push(pose);
        }
        let p = pose.transform_point3(point);
        let mut columns = vec![[0.0; 6]; self.dofs.len()];
        for (&j, frame) in chain.iter().zip(&frames) {
            let joint = &self.joints[j];
            let (dof, scale) = match (joint.dof, joint.mimic) {
                (Some(d), _) => (d, 1.0),
                (None, Some(m)) => match self.joints[m.joint].dof {
                    Some(d) => (d, m.multiplier),
                    None => continue,
                },
                _ => continue,
            };
            let axis = frame.matrix3 * joint.axis;
            let col = match joint.kind {
                JointKind::Fixed => continue,
                JointKind::Revolute | JointKind::Continuous => {
                    let v = axis.cross(p - frame.translation);
                    [v.x, v.y, v.z, axis.x, axis.y, axis.z]
                }
                JointKind::Prismatic => [axis.x, axis.y, axis.z, 0.0, 0.0, 0.0],
            };
            for (c, x) in columns[dof].iter_mut().zip(col) {
                *c += scale * x;
            }
        }
        Ok(Jacobian { columns })
    }

    /// Geometric Jacobian of the origin of link `link` (by name).
    pub fn jacobian(&self, q: &[f64], link: &str) -> Result<Jacobian> {
        self.jacobian_by_index(q, self.link_index(link)?, DVec3::ZERO)
    }

    /// Every link frame at `q` as the JSON of the `fk` example (INTERFACES.md):
    /// `{"links": {"<link>": {"xyz": [x, y, z], "quat_xyzw": [x, y, z, w]}}}`, root-link frame.
    pub fn fk_json(&self, q: &[f64]) -> Result<serde_json::Value> {
        let poses = self.forward_kinematics(q)?;
        let mut links = serde_json::Map::new();
        for (link, pose) in self.links.iter().zip(&poses) {
            let r = DQuat::from_mat3(&pose.matrix3).normalize();
            let t = pose.translation;
            links.insert(
                link.name.clone(),
                serde_json::json!({"xyz": [t.x, t.y, t.z], "quat_xyzw": [r.x, r.y, r.z, r.w]}),
            );
        }
        Ok(serde_json::json!({ "links": links }))
    }

    /// Names of every link, in URDF order.
    pub fn link_names(&self) -> Vec<&str> {
        self.links.iter().map(|l| l.name.as_str()).collect()
    }
}

/// Rotation matrix of URDF roll-pitch-yaw: `Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn rpy_to_mat3(rpy: [f64; 3]) -> DMat3 {
    DMat3::from_rotation_z(rpy[2]) * DMat3::from_rotation_y(rpy[1]) * DMat3::from_rotation_x(rpy[0])
}

/// URDF pose from `xyz` and `rpy`.
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    DAffine3 { matrix3: rpy_to_mat3(rpy), translation: DVec3::from_array(xyz) }
}

/// Roll-pitch-yaw (URDF convention) of a rotation matrix; at gimbal lock roll is set to 0.
pub fn mat3_to_rpy(m: DMat3) -> [f64; 3] {
    // m = Rz(y) Ry(p) Rx(r): m[col][row]; r20 = -sin p, r21 = cos p sin r, r22 = cos p cos r.
    let r20 = m.x_axis.z;
    let pitch = (-r20).clamp(-1.0, 1.0).asin();
    if r20.abs() < 1.0 - 1e-12 {
        let roll = m.y_axis.z.atan2(m.z_axis.z);
        let yaw = m.x_axis.y.atan2(m.x_axis.x);
        [roll, pitch, yaw]
    } else {
        // cos p = 0: only yaw - sign(pitch)·roll is determined; take roll = 0.
        let yaw = (-m.y_axis.x).atan2(m.y_axis.y);
        [0.0, pitch, yaw]
    }
}

/// Rotation error vector (axis × angle, root frame) that turns `current` into `target`.
pub fn rotation_error(target: DMat3, current: DMat3) -> DVec3 {
    let r = target * current.transpose();
    let q = DQuat::from_mat3(&r).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let n = v.length();
    if n < 1e-12 { 2.0 * v } else { v * (2.0 * n.atan2(q.w) / n) }
}
