//! URDF loading: urdf-rs parses the XML, a light pre-scan names the element behind bad numbers and
//! unknown joint types, and the result is checked and turned into a [`Robot`] tree.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use glam::DVec3;

use crate::error::{Result, RobotError};
use crate::model::{
    Geometry, Inertial, Joint, JointKind, JointLimits, Link, Mimic, Robot, Shape, pose_from_xyz_rpy,
};

impl Robot {
    /// Loads a URDF file.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Robot> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| RobotError::Io { path: path.to_path_buf(), source })?;
        load(&text, &path.display().to_string())
    }

    /// Loads URDF text; `origin` names it in error messages.
    pub fn from_urdf_str(text: &str, origin: &str) -> Result<Robot> {
        load(text, origin)
    }
}

fn load(text: &str, origin: &str) -> Result<Robot> {
    prescan(text, origin)?;
    let urdf = urdf_rs::read_from_string(text)
        .map_err(|e| RobotError::Parse { origin: origin.to_string(), message: e.to_string() })?;
    build(&urdf, origin)
}

fn shape_geometry(g: &urdf_rs::Geometry) -> Geometry {
    match g {
        urdf_rs::Geometry::Box { size } => Geometry::Box { size: size.0 },
        urdf_rs::Geometry::Cylinder { radius, length } => {
            Geometry::Cylinder { radius: *radius, length: *length }
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            Geometry::Capsule { radius: *radius, length: *length }
        }
        urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            Geometry::Mesh { filename: filename.clone(), scale: scale.map_or([1.0; 3], |s| s.0) }
        }
    }
}

fn build(urdf: &urdf_rs::Robot, origin: &str) -> Result<Robot> {
    let org = || origin.to_string();
    if urdf.links.is_empty() {
        return Err(RobotError::Empty { origin: org() });
    }
    let materials: HashMap<&str, [f64; 4]> =
        urdf.materials.iter().filter_map(|m| m.color.as_ref().map(|c| (m.name.as_str(), c.rgba.0))).collect();
    let mut link_ids: HashMap<&str, usize> = HashMap::new();
    let mut links = Vec::with_capacity(urdf.links.len());
    for (i, l) in urdf.links.iter().enumerate() {
        if link_ids.insert(l.name.as_str(), i).is_some() {
            return Err(RobotError::Duplicate { origin: org(), kind: "link", name: l.name.clone() });
        }
        let visuals = l
            .visual
            .iter()
            .map(|v| Shape {
                name: v.name.clone(),
                origin: pose_from_xyz_rpy(v.origin.xyz.0, v.origin.rpy.0),
                geometry: shape_geometry(&v.geometry),
                rgba: v.material.as_ref().and_then(|m| {
                    m.color.as_ref().map(|c| c.rgba.0).or_else(|| materials.get(m.name.as_str()).copied())
                }),
            })
            .collect();
        let collisions = l
            .collision
            .iter()
            .map(|c| Shape {
                name: c.name.clone(),
                origin: pose_from_xyz_rpy(c.origin.xyz.0, c.origin.rpy.0),
                geometry: shape_geometry(&c.geometry),
                rgba: None,
            })
            .collect();
        let inr = &l.inertial;
        let inertial = (inr.mass.value > 0.0).then(|| Inertial {
            origin: pose_from_xyz_rpy(inr.origin.xyz.0, inr.origin.rpy.0),
            mass: inr.mass.value,
            inertia: [
                inr.inertia.ixx,
                inr.inertia.ixy,
                inr.inertia.ixz,
                inr.inertia.iyy,
                inr.inertia.iyz,
                inr.inertia.izz,
            ],
        });
        links.push(Link {
            name: l.name.clone(),
            parent_joint: None,
            child_joints: Vec::new(),
            visuals,
            collisions,
            inertial,
        });
    }

    let mut joint_ids: HashMap<&str, usize> = HashMap::new();
    let mut joints = Vec::with_capacity(urdf.joints.len());
    for (i, j) in urdf.joints.iter().enumerate() {
        if joint_ids.insert(j.name.as_str(), i).is_some() {
            return Err(RobotError::Duplicate { origin: org(), kind: "joint", name: j.name.clone() });
        }
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(RobotError::UnsupportedJointType {
                    origin: org(),
                    joint: j.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        };
        let find = |name: &str, role: &'static str| {
            link_ids.get(name).copied().ok_or_else(|| RobotError::MissingLink {
                origin: org(),
                joint: j.name.clone(),
                role,
                link: name.to_string(),
            })
        };
        let parent = find(&j.parent.link, "parent")?;
        let child = find(&j.child.link, "child")?;
        let axis_raw = DVec3::from_array(j.axis.xyz.0);
        let axis = if kind.is_movable() {
            let n = axis_raw.length();
            if !n.is_finite() || n < 1e-12 {
                return Err(RobotError::BadAxis { origin: org(), joint: j.name.clone(), axis: j.axis.xyz.0 });
            }
            axis_raw / n
        } else {
            DVec3::X
        };
        let l = &j.limit;
        // An absent <limit> reads as all zeros in URDF 1.0; treat it as "no limit".
        let absent = l.lower == 0.0 && l.upper == 0.0 && l.effort == 0.0 && l.velocity == 0.0;
        let pos_inf = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
        let limits = match kind {
            JointKind::Revolute | JointKind::Prismatic if !absent => {
                if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper {
                    return Err(RobotError::BadLimits {
                        origin: org(),
                        joint: j.name.clone(),
                        lower: l.lower,
                        upper: l.upper,
                    });
                }
                JointLimits {
                    lower: l.lower,
                    upper: l.upper,
                    velocity: pos_inf(l.velocity),
                    effort: pos_inf(l.effort),
                }
            }
            JointKind::Continuous => JointLimits {
                velocity: pos_inf(l.velocity),
                effort: pos_inf(l.effort),
                ..JointLimits::UNLIMITED
            },
            _ => JointLimits::UNLIMITED,
        };
        joints.push(Joint {
            name: j.name.clone(),
            kind,
            parent,
            child,
            origin: pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0),
            axis,
            limits,
            mimic: None,
            dof: None,
        });
    }

    // Mimic relations: the leader must be an independent movable joint.
    for (i, j) in urdf.joints.iter().enumerate() {
        let Some(m) = &j.mimic else { continue };
        let refuse = |reason: &str| RobotError::BadMimic {
            origin: org(),
            joint: j.name.clone(),
            target: m.joint.clone(),
            reason: reason.to_string(),
        };
        let Some(&leader) = joint_ids.get(m.joint.as_str()) else {
            return Err(refuse("no joint of that name"));
        };
        if leader == i {
            return Err(refuse("a joint cannot mimic itself"));
        }
        if !joints[i].kind.is_movable() || !joints[leader].kind.is_movable() {
            return Err(refuse("both joints must be movable"));
        }
        if urdf.joints[leader].mimic.is_some() {
            return Err(refuse("the leader is itself a mimic joint (chains of mimics are not supported)"));
        }
        let (multiplier, offset) = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
        if !multiplier.is_finite() || !offset.is_finite() {
            return Err(refuse("multiplier and offset must be finite"));
        }
        joints[i].mimic = Some(Mimic { joint: leader, multiplier, offset });
    }

    // Tree structure.
    for (i, j) in joints.iter().enumerate() {
        if let Some(prev) = links[j.child].parent_joint {
            return Err(RobotError::TwoParents {
                origin: org(),
                link: links[j.child].name.clone(),
                first: joints[prev].name.clone(),
                second: j.name.clone(),
            });
        }
        links[j.child].parent_joint = Some(i);
        links[j.parent].child_joints.push(i);
    }
    let roots: Vec<usize> = (0..links.len()).filter(|&l| links[l].parent_joint.is_none()).collect();
    let mut reached = vec![false; links.len()];
    let mut order = Vec::with_capacity(joints.len());
    let mut queue: VecDeque<usize> = roots.iter().copied().collect();
    for &r in &roots {
        reached[r] = true;
    }
    while let Some(l) = queue.pop_front() {
        for &j in &links[l].child_joints {
            let c = joints[j].child;
            if !reached[c] {
                reached[c] = true;
                order.push(j);
                queue.push_back(c);
            }
        }
    }
    if reached.iter().any(|r| !r) {
        // Every unreached link has a parent, so following parents from one must loop.
        let start = (0..links.len()).find(|&l| !reached[l]).unwrap_or(0);
        let mut seen = vec![false; links.len()];
        let mut cur = start;
        while !seen[cur] {
            seen[cur] = true;
            cur = links[cur].parent_joint.map_or(cur, |j| joints[j].parent);
        }
        let mut cycle = vec![links[cur].name.clone()];
        let mut c = links[cur].parent_joint.map_or(cur, |j| joints[j].parent);
        while c != cur {
            cycle.push(links[c].name.clone());
            c = links[c].parent_joint.map_or(cur, |j| joints[j].parent);
        }
        cycle.push(links[cur].name.clone());
        cycle.reverse();
        return Err(RobotError::Cycle { origin: org(), links: cycle });
    }
    if roots.len() != 1 {
        return Err(RobotError::MultipleRoots {
            origin: org(),
            roots: roots.iter().map(|&r| links[r].name.clone()).collect(),
        });
    }
    let mut dofs = Vec::new();
    for (i, j) in joints.iter_mut().enumerate() {
        if j.kind.is_movable() && j.mimic.is_none() {
            j.dof = Some(dofs.len());
            dofs.push(i);
        }
    }
    Ok(Robot { name: urdf.name.clone(), links, joints, root: roots[0], order, dofs })
}

// ---------------------------------------------------------------------------------------------
// Pre-scan: a minimal XML tag reader that checks joint types and numeric attributes, so that errors
// name the element (urdf-rs reports serde positions, and silently skips unparsable vector entries).

struct Tag<'a> {
    name: &'a str,
    attrs: Vec<(&'a str, &'a str)>,
    closing: bool,
    self_closing: bool,
}

fn tags(text: &str) -> impl Iterator<Item = Tag<'_>> {
    let mut rest = text;
    std::iter::from_fn(move || {
        loop {
            let start = rest.find('<')?;
            rest = &rest[start..];
            for (open, close) in [("<!--", "-->"), ("<![CDATA[", "]]>"), ("<?", "?>"), ("<!", ">")] {
                if rest.starts_with(open) {
                    let end =
                        rest[open.len()..].find(close).map_or(rest.len(), |e| e + open.len() + close.len());
                    rest = &rest[end..];
                    break;
                }
            }
            if !rest.starts_with('<') || rest.starts_with("<!") || rest.starts_with("<?") {
                continue;
            }
            // Find the end of the tag, honouring quotes.
            let bytes = rest.as_bytes();
            let mut i = 1;
            let mut quote = None;
            while i < bytes.len() {
                match (quote, bytes[i]) {
                    (None, b'"' | b'\'') => quote = Some(bytes[i]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                i += 1;
            }
            let inner = &rest[1..i.min(rest.len())];
            rest = &rest[(i + 1).min(rest.len())..];
            let closing = inner.starts_with('/');
            let self_closing = inner.ends_with('/');
            let inner = inner.trim_start_matches('/').trim_end_matches('/');
            let name_end = inner.find(|c: char| c.is_whitespace()).unwrap_or(inner.len());
            let name = &inner[..name_end];
            let mut attrs = Vec::new();
            let mut a = &inner[name_end..];
            while let Some(eq) = a.find('=') {
                let key = a[..eq].trim();
                let after = a[eq + 1..].trim_start();
                let Some(q) = after.chars().next().filter(|c| *c == '"' || *c == '\'') else { break };
                let Some(end) = after[1..].find(q) else { break };
                attrs.push((key, &after[1..1 + end]));
                a = &after[end + 2..];
            }
            return Some(Tag { name, attrs, closing, self_closing });
        }
    })
}

fn prescan(text: &str, origin: &str) -> Result<()> {
    // Stack of (element name, its name attribute).
    let mut stack: Vec<(&str, Option<&str>)> = Vec::new();
    for tag in tags(text) {
        if tag.closing {
            if let Some(pos) = stack.iter().rposition(|(n, _)| *n == tag.name) {
                stack.truncate(pos);
            }
            continue;
        }
        let get = |k: &str| tag.attrs.iter().find(|(n, _)| *n == k).map(|(_, v)| *v);
        let owner = || {
            stack
                .iter()
                .rev()
                .find(|(n, name)| (*n == "joint" || *n == "link") && name.is_some())
                .map_or_else(|| "robot".to_string(), |(n, name)| format!("{n} {:?}", name.unwrap_or("")))
        };
        let parent = stack.last().map(|(n, _)| *n).unwrap_or("");
        let known = ["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical"];
        if tag.name == "joint"
            && parent == "robot"
            && let Some(kind) = get("type")
            && !known.contains(&kind)
        {
            return Err(RobotError::UnknownJointType {
                origin: origin.to_string(),
                joint: get("name").unwrap_or("").to_string(),
                kind: kind.to_string(),
            });
        }
        let specs: &[(&str, usize, bool)] = match tag.name {
            "origin" => &[("xyz", 3, false), ("rpy", 3, false)],
            "axis" => &[("xyz", 3, false)],
            "limit" => &[("lower", 1, true), ("upper", 1, true), ("effort", 1, true), ("velocity", 1, true)],
            "box" => &[("size", 3, false)],
            "cylinder" | "capsule" => &[("radius", 1, false), ("length", 1, false)],
            "sphere" => &[("radius", 1, false)],
            "mesh" => &[("scale", 3, false)],
            "mass" => &[("value", 1, false)],
            "inertia" => &[
                ("ixx", 1, false),
                ("ixy", 1, false),
                ("ixz", 1, false),
                ("iyy", 1, false),
                ("iyz", 1, false),
                ("izz", 1, false),
            ],
            "mimic" => &[("multiplier", 1, false), ("offset", 1, false)],
            "color" => &[("rgba", 4, false)],
            _ => &[],
        };
        for &(attr, count, allow_inf) in specs {
            let Some(value) = get(attr) else { continue };
            let parts: Vec<&str> = value.split_whitespace().collect();
            let ok = parts.len() == count
                && parts.iter().all(|p| {
                    p.parse::<f64>().is_ok_and(|v| if allow_inf { !v.is_nan() } else { v.is_finite() })
                });
            if !ok {
                let expected = if count == 1 {
                    "one finite number".to_string()
                } else {
                    format!("{count} finite numbers separated by spaces")
                };
                return Err(RobotError::BadNumber(Box::new(crate::error::BadNumber {
                    origin: origin.to_string(),
                    element: tag.name.to_string(),
                    owner: owner(),
                    attribute: attr.to_string(),
                    value: value.to_string(),
                    expected,
                })));
            }
        }
        if !tag.self_closing {
            stack.push((tag.name, get("name")));
        }
    }
    Ok(())
}
